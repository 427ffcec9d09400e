"""Issue 14: the weights of the gain-scheduled Q2, tuned at each grid speed.

For every speed of the schedule's design grid (``saps.schedule.SCHEDULE_SPEEDS_KMH``:
every 20 km/h over 150-350 plus the slab resonances 157, 173, 212, 230) the
grid design of the schedule (yaw-damper equivalents at v / 5.45 m, Kalman
noise model at v, designed on the 7-DOF-Coupling model) has its Q2 weights
tuned by the paper's coordinate descent on the linearised detailed plant at
that speed (``saps.schedule.tune_at_speed``; starting from the paper's Q2,
the fixed ``Q2-tuned`` preset as a candidate refined too where it costs less).
The objective is the tuner's: mean of the front and centre N_MVz ratio to
passive at that speed, peak damper force <= 5 kN.  Only controller design
values change; the plant is the vehicle file's.

Each speed's result is stored in ``--out DIR/<kmh>.json`` (a rerun skips the
speeds already there with the same settings, so two processes can share the
grid).  ``--write`` collects the grid into the weight table
``models/<name>.toml`` and the preset ``NAME`` (kind ``scheduled``,
``weight_table``) of models/controllers.toml.

Run:  .venv/bin/python studies/schedule_weights.py [--speeds 150,157,...]
      [--seeds 2] [--duration 30] [--passes 1] [--out results/schedule_weights]
      [--write] [--name Q2-scheduled]
"""

import argparse
import json
import time
import warnings
from pathlib import Path

from saps import __version__
from saps.control import TUNED_FILE, controller_presets, store_preset
from saps.controllers import check_preset_name
from saps.errors import SapsInputError
from saps.io import atomic_write_json, atomic_write_text
from saps.params import load_vehicle
from saps.schedule import SCHEDULE_SPEEDS_KMH, WeightTable, tune_at_speed


def table_text(name: str, command: str, results: list, settings: dict) -> str:
    lines = [f"# Q2 weights per grid speed of the scheduled LQG {name!r} (issue 14).",
             "# Made by the command below (studies/schedule_weights.py): at each speed the",
             "# schedule's grid design (yaw equivalents at v / 5.45 m, Kalman at v, designed",
             "# on the 7-DOF-Coupling model) tuned by the paper's coordinate descent on the",
             f"# {settings['model']} plant at that speed, seeds {settings['seeds']}, "
             f"{settings['duration_s']:g} s,",
             "# from the paper's Q2 (Q2-tuned as a candidate). ratio_* are the N_MVz ratios",
             "# to passive there (tuned weights), q2_ratio_* those of the paper's Q2.",
             f'command = "{command}"', f'tuned_on = "{settings["model"]}"',
             f'saps_version = "{__version__}"', ""]
    for r in sorted(results, key=lambda r: r["speed_kmh"]):
        res, st = r["result"], r["start"]
        lines += ["[[grid]]", f"speed_kmh = {r['speed_kmh']:g}",
                  f"ratio_front = {res['ratio_front']:.6g}",
                  f"ratio_centre = {res['ratio_centre']:.6g}",
                  f"peak_force_n = {res['peak_force_n']:.6g}",
                  f"q2_ratio_front = {st['ratio_front']:.6g}",
                  f"q2_ratio_centre = {st['ratio_centre']:.6g}", "[grid.weights]"]
        lines += [f"{k} = {v:.6g}" for k, v in r["weights"].items()] + [""]
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", default=",".join(f"{v:g}" for v in SCHEDULE_SPEEDS_KMH))
    ap.add_argument("--model", default="detailed-linear")
    ap.add_argument("--seeds", default="2")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--passes", type=int, default=1)
    ap.add_argument("--out", default="results/schedule_weights")
    ap.add_argument("--name", default="Q2-scheduled")
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args()
    try:                                     # never a built-in's name (it would shadow it)
        check_preset_name(args.name, "scheduled")
    except SapsInputError as exc:
        ap.error(str(exc.for_option("--name")))
    p = load_vehicle()
    seeds = tuple(int(s) for s in args.seeds.split(","))
    settings = {"model": args.model, "design_model": "coupling", "seeds": list(seeds),
                "duration_s": args.duration, "passes": args.passes}
    out = Path(args.out)
    cand = controller_presets()["Q2-tuned"]["parameters"]
    print("| km/h | paper Q2 ratio f/c | tuned ratio f/c | peak kN | weights | steps | wall s |")
    print("|---|---|---|---|---|---|---|")
    results = []
    for kmh in (float(v) for v in args.speeds.split(",")):
        f = out / f"{kmh:g}.json"
        if f.exists():
            r = json.loads(f.read_text())
            if r["settings"] == settings:
                results.append(r)
                continue
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = tune_at_speed(p, kmh, model=args.model, seeds=seeds, duration=args.duration,
                              passes=args.passes, candidates=[cand])
        r["wall_time_s"] = time.perf_counter() - t0
        atomic_write_json(f, r)
        results.append(r)
        res, st = r["result"], r["start"]
        print(f"| {kmh:g} | {st['ratio_front']:.3f}/{st['ratio_centre']:.3f} | "
              f"{res['ratio_front']:.3f}/{res['ratio_centre']:.3f} | "
              f"{res['peak_force_n'] / 1e3:.2f} | "
              + ", ".join(f"{k} {v:.3g}" for k, v in r["weights"].items())
              + f" | {len(r['steps'])} | {r['wall_time_s']:.0f} |", flush=True)
    if args.write:
        speeds = {r["speed_kmh"] for r in results}
        missing = sorted(set(SCHEDULE_SPEEDS_KMH) - speeds)
        if missing:
            raise SystemExit(f"--write needs every grid speed; missing: {missing}")
        command = (f"python studies/schedule_weights.py --model {args.model} --seeds {args.seeds} "
                   f"--duration {args.duration:g} --passes {args.passes} --name {args.name} "
                   "--write")
        fname = args.name.lower().replace("-", "_") + ".toml"
        path = TUNED_FILE.parent / fname
        atomic_write_text(path, table_text(args.name, command, results, settings))
        WeightTable.load(path)                                 # what was written reads back
        store_preset(args.name, {"kind": "scheduled", "weight_table": fname, "command": command,
                                 "tuned_on": args.model, "saps_version": __version__})
        print(f"wrote {path} and preset {args.name!r} in {TUNED_FILE}")


if __name__ == "__main__":
    main()
