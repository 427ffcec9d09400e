"""Tune a non-LQG controller kind by the paper's procedure and (optionally) store it.

``saps tune --controller skyhook|hinf`` does the same from the command line
(:func:`saps.tune.tune_controller_kind`); this script made the stored presets
(their ``command``) and keeps the full step log (``--json FILE``):

* ``skyhook``: c_z, c_theta (:func:`saps.skyhook.tune_skyhook`);
* ``hinf``: performance gain and 8-16 Hz peak of the weight
  (:func:`saps.hinf.tune_hinf`), every design checked over the uncertainty box.

The plant is the reduced ``coupling`` (or ``classic``) model here; the
functions take any plant callable, so the detailed plant is one argument
away.  ``--write`` stores the result in models/controllers.toml as
``NAME`` (default ``<kind>-tuned-<model>``).

Run:  .venv/bin/python studies/tune_controllers.py --kind skyhook [--seeds 1,2,3]
      [--duration 30] [--model coupling] [--write] [--json out.json]
"""

import argparse
import json
import time
import warnings

from saps import __version__
from saps.control import store_preset
from saps.controllers import check_preset_name
from saps.errors import SapsInputError
from saps.io import atomic_write_json
from saps.params import load_vehicle
from saps.tune import KIND_TUNERS, TuneSettings, tune_controller_kind


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", choices=sorted(KIND_TUNERS), required=True)
    ap.add_argument("--model", choices=("coupling", "classic"), default="coupling")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--speed", type=float, default=230.0, help="tuning speed, km/h")
    ap.add_argument("--vehicle", default=None)
    ap.add_argument("--name", default=None)
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--json", default=None, help="write the full result (every step) here")
    args = ap.parse_args()
    try:                                     # never a built-in's name (it would shadow it)
        name = check_preset_name(args.name or f"{args.kind}-tuned-{args.model}", args.kind)
    except SapsInputError as exc:
        ap.error(str(exc.for_option("--name")))
    p = load_vehicle(args.vehicle)
    seeds = tuple(int(s) for s in args.seeds.split(","))
    settings = TuneSettings(preset="Q1", model=args.model, seeds=seeds, duration=args.duration,
                            speed=args.speed / 3.6)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = tune_controller_kind(args.kind, p, settings)
    result["wall_time_s"] = time.perf_counter() - t0
    r = result["result"]
    print(f"{name}: {result['weights']}: N_MVz front {100 * (r['ratio_front'] - 1):+.0f}%, "
          f"centre {100 * (r['ratio_centre'] - 1):+.0f}%, peak {r['peak_force_n'] / 1e3:.2f} kN "
          f"({len(result['steps'])} steps, {result['wall_time_s']:.0f} s)")
    if args.json:
        atomic_write_json(args.json, result)
    if args.write:
        command = (f"python studies/tune_controllers.py --kind {args.kind} --model {args.model} "
                   f"--seeds {args.seeds} --duration {args.duration:g} --speed {args.speed:g} "
                   + (f"--name {name} " if args.name else "") + "--write")
        store_preset(name, {"kind": args.kind, "parameters": result["weights"], "command": command,
                            "tuned_on": args.model, "ratio_front": r["ratio_front"],
                            "ratio_centre": r["ratio_centre"], "peak_force_n": r["peak_force_n"],
                            "saps_version": __version__})
        print(f"stored as preset {name!r} in models/controllers.toml")


if __name__ == "__main__":
    main()
