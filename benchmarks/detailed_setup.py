"""Set-up time and real-time factor of the detailed (Exudyn) vehicle model.

Prints
  * the set-up time: car-body FE modes (from the cache) + assembly + static
    equilibrium (target < 5 s);
  * the real-time factor (simulated time / wall time; > 1 is faster than
    real time) of a passive run of 5 s (+0.5 s lead-in) at 230 km/h on the
    default track, dt = 1 ms.

Run::

    .venv/bin/python benchmarks/detailed_setup.py            # FE car-body
    .venv/bin/python benchmarks/detailed_setup.py --beam     # Euler-beam car-body

The first call of ``carbody_modes`` fills the cache and is not timed.
"""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--beam", action="store_true", help="Euler-beam car-body instead of the FE")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--speed-kmh", type=float, default=230.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    args = ap.parse_args(argv)

    t_import = time.perf_counter()
    from saps.params import load_vehicle
    from saps.track import DEFAULT_TRACK
    from saps.detailed import vehicle as dv
    import exudyn  # noqa: F401  (import cost is part of the set-up)
    t_import = time.perf_counter() - t_import

    p = load_vehicle()
    if args.beam:
        def modes():
            return dv.beam_carbody(p, mass=p.carbody.mass - p.converter.mass,
                                   bending_frequency=12.0)
    else:
        from saps.detailed.carbody import carbody_modes

        def modes():
            return carbody_modes(p)
        modes()                                   # fill the cache (not timed)

    t0 = time.perf_counter()
    cm = modes()
    t1 = time.perf_counter()
    model = dv.build_detailed(p, cm, speed=args.speed_kmh / 3.6)
    t2 = time.perf_counter()
    n_modes = model.summary()["n_carbody_modes"]
    print(f"car-body: {getattr(cm, 'description', '') or type(cm).__name__}, "
          f"{n_modes} flexible modes; model: {model.n_coordinates} ODE2 coordinates")
    print(f"set-up: import {t_import:.2f} s (not counted), car-body modes {t1 - t0:.2f} s, "
          f"assembly + static equilibrium {t2 - t1:.2f} s, total {t2 - t0:.2f} s "
          f"(target < 5 s)")

    settle = 0.5
    prof = dv.detailed_track(model, DEFAULT_TRACK, duration=args.duration, seed=1, settle=settle)
    r = dv.simulate_detailed(model, args.duration, args.dt, track_profile=prof, settle=settle)
    m = r.meta
    print(f"passive run {args.duration:g} s + {settle:g} s lead-in at {args.speed_kmh:g} km/h, "
          f"dt {args.dt:g} s: wall {m['wall_time_s']:.2f} s, real-time factor "
          f"{m['real_time_factor']:.2f} (simulated/wall), contact losses "
          f"{m['contact_loss']['count']}")
    a = r.channels["a_centre"]
    print(f"car-body centre acceleration rms {a.std():.3f} m/s^2")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
