"""The ``saps`` command line.

Every command checks its input; bad input prints one clear message naming
the file/option, the value and what is allowed, and exits with status 2
(no traceback).  A run that cannot give a trustworthy result (NaN,
divergence) exits with status 3 and says when and why.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from . import __version__
from .errors import SapsError, SapsInputError, SimulationError

EXIT_INPUT = 2
EXIT_SIMULATION = 3


# ----------------------------------------------------------------- parsing helpers
def _parse_bands(text: str):
    bands = []
    for part in text.split(","):
        try:
            lo, hi = (float(v) for v in part.split("-"))
        except ValueError:
            raise SapsInputError("bad frequency band", key="--bands", value=part,
                                 allowed="comma-separated LO-HI pairs in Hz, e.g. 1-8,8-16") from None
        if not (0 <= lo < hi):
            raise SapsInputError("band must have 0 <= LO < HI", key="--bands", value=part,
                                 allowed="e.g. 1-8,8-16")
        bands.append((lo, hi))
    return tuple(bands)


def _parse_range(text: str, key: str):
    """``A:B:STEP`` (inclusive) or a comma list of numbers."""
    try:
        if ":" in text:
            a, b, step = (float(v) for v in text.split(":"))
            if step <= 0 or b < a:
                raise ValueError
            vals = np.arange(a, b + step * 1e-9, step)
        else:
            vals = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise SapsInputError("bad list of values", key=key, value=text,
                             allowed="START:STOP:STEP with STEP > 0 and STOP >= START, "
                                     "or a comma list such as 157,230") from None
    return vals


def _vehicle(args):
    from .params import load_vehicle
    return load_vehicle(args.vehicle)


def _emit_json(obj):
    from .io import to_json
    print(to_json(obj))


# ----------------------------------------------------------------- commands
def cmd_modes(args):
    from .modal import reduced_modes
    from .reduced import build_reduced
    p = _vehicle(args)
    modes = reduced_modes(build_reduced(p, args.model), damped=not args.undamped)
    if args.json:
        _emit_json({"model": args.model, "damped": not args.undamped, "vehicle": p.source,
                    "modes": [m.to_json() for m in modes]})
        return 0
    groups = list(modes[0].participation) if modes else []
    short = {"carbody_bounce": "cb bounce", "carbody_pitch": "cb pitch",
             "carbody_bending": "cb bending", "bogie_bounce": "bg bounce", "bogie_pitch": "bg pitch"}
    head = (f"{'f [Hz]':>8} {'zeta':>6}  " + " ".join(f"{short.get(g, g)[:10]:>10}" for g in groups)
            + "  label")
    print(f"{args.model} model, {p.source}" + (" (undamped)" if args.undamped else ""))
    print("participation = share of modal kinetic energy (cb = car-body, bg = bogies)")
    print(head)
    for m in modes:
        parts = " ".join(f"{100 * m.participation[g]:9.0f}%" for g in groups)
        print(f"{m.frequency_hz:8.2f} {m.damping_ratio:6.3f}  {parts}  {m.label}")
    return 0


def cmd_run(args):
    from .simulate import RunSettings, evaluate, run_summary, simulate_passive
    p = _vehicle(args)
    if args.controller != "passive":
        raise SapsInputError("controller not available in this version", key="--controller",
                             value=args.controller, allowed="passive")
    settings = RunSettings(model=args.model, speed=args.speed / 3.6, duration=args.duration,
                           seed=args.seed, track=args.track, dt=args.dt).check()
    result = simulate_passive(p, settings)
    summary = run_summary(result, evaluate(result))
    if args.out:
        _write_run(Path(args.out), result, summary)
    if args.json:
        _emit_json(summary)
        return 0
    print(f"saps run: {settings.model} model, {summary['controller']}, "
          f"{summary['speed_kmh']:.1f} km/h, {settings.duration:g} s, track {settings.track}, "
          f"seed {settings.seed}")
    bands = list(summary["band_rms"]["front"])
    print(f"{'position':>8} {'N_MVz':>7} " + " ".join(f"{'RMS ' + b + ' Hz':>12}" for b in bands))
    for pos in summary["nmvz"]:
        row = " ".join(f"{summary['band_rms'][pos][b]:12.4f}" for b in bands)
        print(f"{pos:>8} {summary['nmvz'][pos]:7.3f} {row}")
    print(f"(band RMS in m/s^2; wall time {summary['wall_time_s']:.2f} s)")
    if args.out:
        print(f"time histories and settings written to {args.out}")
    return 0


def _write_run(out: Path, result, summary):
    from .io import atomic_write_csv, atomic_write_json
    if out.exists() and not out.is_dir():
        raise SapsInputError("output path exists and is not a folder", key="--out",
                             value=str(out), allowed="a folder (created if missing)")
    cols = {"time_s": result.t, **result.channels}
    atomic_write_csv(out / "timeseries.csv", cols)
    header = {**summary, "saps_version": __version__,
              "columns": {"time_s": "s", **{k: _unit(k) for k in result.channels}}}
    atomic_write_json(out / "run.json", header)


def _unit(name: str) -> str:
    if name.startswith(("a_", "sensor_")):
        return "m/s^2"
    if name.startswith("d"):
        return "rad/s" if "th" in name else "m/s"
    return "rad" if "th" in name else "m"


def cmd_track(args):
    from . import track
    spec = args.spectrum
    if args.band:
        spec += f"@{args.band}"
    if args.slab_amplitude is not None:
        if not (args.slab_amplitude >= 0):
            raise SapsInputError("slab amplitude must not be negative", key="--slab-amplitude",
                                 value=args.slab_amplitude, allowed=">= 0 m")
        if args.slab_amplitude > 0:
            spec += f"+slab={args.slab_amplitude:g}"
    profile = track.build_profile(spec, length=args.length, dx=args.dx, seed=args.seed)
    profile.to_csv(args.out)
    rms = float(np.sqrt(np.mean((profile.z - profile.z.mean()) ** 2)))
    print(f"wrote {args.out}: {len(profile.x)} points, {profile.x[-1]:g} m, "
          f"RMS {rms * 1e3:.3f} mm ({profile.source})")
    return 0


def cmd_comfort(args):
    from . import comfort
    bands = _parse_bands(args.bands)
    report = comfort.comfort_of_csv(args.file, bands=bands)
    if args.json:
        _emit_json(report)
        return 0
    print(f"{args.file}: fs = {report.get('fs_hz', float('nan')):g} Hz, "
          f"duration {report.get('duration_s', float('nan')):g} s")
    names = [f"{lo:g}-{hi:g}" for lo, hi in bands]
    print(f"{'column':>16} {'N_MVz':>7} {'RMS':>8} {'Wz':>6} " + " ".join(f"{n + ' Hz':>10}" for n in names))
    for col, r in report["columns"].items():
        b = " ".join(f"{r['band_rms'][n]:10.4f}" for n in names)
        print(f"{col:>16} {r['nmvz']:7.3f} {r['rms']:8.4f} {r['wz']:6.2f} {b}")
    return 0


def cmd_scan(args):
    from .reduced import build_reduced, track_response
    p = _vehicle(args)
    speeds = _parse_range(args.speeds, "--speeds")
    if speeds.min() < 1 or speeds.max() > 400:
        raise SapsInputError("speed out of range", key="--speeds", value=args.speeds,
                             allowed="1..400 km/h")
    if not (args.wavelength > 0 and args.amplitude > 0):
        raise SapsInputError("wavelength and amplitude must be positive", key="--wavelength",
                             value=(args.wavelength, args.amplitude), allowed="> 0 m")
    model = build_reduced(p, args.model)
    rows = []
    for v in speeds:
        a = track_response(model, v / 3.6, args.wavelength, args.amplitude)
        rows.append({"speed_kmh": float(v), "frequency_hz": float(v / 3.6 / args.wavelength),
                     "front": float(a[0]), "centre": float(a[1]), "rear": float(a[2])})
    if args.json:
        _emit_json({"model": args.model, "wavelength_m": args.wavelength,
                    "amplitude_m": args.amplitude, "response": rows})
        return 0
    print(f"{args.model} model, harmonic track lambda = {args.wavelength:g} m, "
          f"amplitude {args.amplitude:g} m: floor acceleration amplitude [m/s^2]")
    print(f"{'km/h':>7} {'f [Hz]':>7} {'front':>9} {'centre':>9} {'rear':>9}")
    for r in rows:
        print(f"{r['speed_kmh']:7.1f} {r['frequency_hz']:7.2f} {r['front']:9.4f} "
              f"{r['centre']:9.4f} {r['rear']:9.4f}")
    peak = max(rows, key=lambda r: r["centre"])
    print(f"centre peak at {peak['speed_kmh']:g} km/h ({peak['frequency_hz']:.2f} Hz)")
    return 0


# ----------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from .track import DEFAULT_TRACK
    ap = argparse.ArgumentParser(prog="saps", description=(
        "Semi-active primary suspensions for high-speed railway vehicles: "
        "reduced and detailed (Exudyn) models, LQG control, ride comfort."))
    ap.add_argument("--version", action="version", version=f"saps {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name, help_, func):
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.add_argument("--vehicle", metavar="FILE", default=None,
                        help="vehicle file (TOML); default models/hs_trailer.toml")
        sp.set_defaults(func=func)
        return sp

    sp = add("modes", "modal analysis: frequencies, damping ratios, participation", cmd_modes)
    sp.add_argument("--model", choices=("classic", "coupling"), default="coupling")
    sp.add_argument("--undamped", action="store_true", help="undamped modes (K, M only)")
    sp.add_argument("--json", action="store_true", help="print one JSON object")

    sp = add("run", "time simulation of one case on a synthesized track", cmd_run)
    sp.add_argument("--model", choices=("classic", "coupling"), default="coupling")
    sp.add_argument("--controller", default="passive")
    sp.add_argument("--speed", type=float, required=True, metavar="KMH", help="1..400 km/h")
    sp.add_argument("--duration", type=float, default=60.0, metavar="S", help=">= 5 s (default 60)")
    sp.add_argument("--seed", type=int, default=1, metavar="N")
    sp.add_argument("--track", default=DEFAULT_TRACK, metavar="SPEC",
                    help=f"track spec (default {DEFAULT_TRACK}); see docs/track.md")
    sp.add_argument("--dt", type=float, default=1e-3, metavar="S", help="time step (default 1 ms)")
    sp.add_argument("--json", action="store_true")
    sp.add_argument("--out", metavar="DIR", help="write time histories (CSV) and settings (JSON)")

    sp = add("track", "synthesize a vertical track profile and write it as CSV", cmd_track)
    sp.add_argument("--spectrum", required=True, metavar="NAME",
                    help="german-low, german-high, chinese-ballastless, fra-1..fra-6")
    sp.add_argument("--slab-amplitude", type=float, default=None, metavar="M",
                    help="first slab harmonic a1 [m] (5.45 m periodicity); 0 for none")
    sp.add_argument("--band", metavar="LMIN:LMAX", help="wavelength band [m]")
    sp.add_argument("--length", type=float, required=True, metavar="M")
    sp.add_argument("--dx", type=float, default=0.05, metavar="M")
    sp.add_argument("--seed", type=int, default=1, metavar="N")
    sp.add_argument("--out", required=True, metavar="FILE.csv")

    sp = add("comfort", "ride comfort (EN 12299 N_MVz, Sperling Wz, band RMS) of a CSV", cmd_comfort)
    sp.add_argument("file", metavar="FILE.csv", help="time column [s] + acceleration columns [m/s^2]")
    sp.add_argument("--bands", default="1-8,8-16", metavar="LO-HI,...")
    sp.add_argument("--json", action="store_true")

    sp = add("scan", "steady-state response to a harmonic track over speed", cmd_scan)
    sp.add_argument("--model", choices=("classic", "coupling"), default="coupling")
    sp.add_argument("--speeds", default="150:350:5", metavar="A:B:STEP")
    sp.add_argument("--wavelength", type=float, default=5.45, metavar="M")
    sp.add_argument("--amplitude", type=float, default=1e-3, metavar="M")
    sp.add_argument("--json", action="store_true")
    return ap


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = args.func(args)
        except SapsInputError as exc:
            print(f"saps {args.command}: error: {exc}", file=sys.stderr)
            code = EXIT_INPUT
        except SimulationError as exc:
            print(f"saps {args.command}: simulation failed: {exc}", file=sys.stderr)
            code = EXIT_SIMULATION
        except SapsError as exc:
            print(f"saps {args.command}: error: {exc}", file=sys.stderr)
            code = EXIT_SIMULATION
    seen = set()
    for w in caught:
        msg = str(w.message)
        if msg not in seen:
            seen.add(msg)
            print(f"saps {args.command}: warning: {msg}", file=sys.stderr)
    return code


def main_entry():  # console script
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    main_entry()
