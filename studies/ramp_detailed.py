"""Issue 14: a speed ramp on the nonlinear detailed plant, against steady runs.

Each controller runs 150 -> 350 km/h over 60 s (``saps run --model detailed
--speed-profile 150:350:60``: the rail at s(t) = int v dt, the creep damping
f11/v(t), a scheduled controller following v(t)), then at the steady speeds
150:350:20 km/h for 60 s each.  The method (saps.schedule): the ramp is cut
into 5 s windows; each window's comfort is 6 a_w,rms of the Wb-weighted
floor acceleration over it (the N_MVz of that one window, EN 12299), at the
window's mean speed; the steady reference is the 60 s N_MVz at that speed,
linear in speed between the steady runs.  A transient caused by the
controller (a schedule switching, the creep changing) would show as a
window above the steady value; the issue asks for no window above +10 %.
(A 5 s window's 6 a_w,rms scatters around the 95th percentile of 12 such
windows that N_MVz is, so a steady run's own windows lie below 1 on average.)

Run:  .venv/bin/python studies/ramp_detailed.py [--controllers Q2-scheduled,Q2] [--out FILE.json]
"""

import argparse
import time

from saps.io import atomic_write_json
from saps.params import load_vehicle
from saps.run import Case, evaluate, simulate_case
from saps.schedule import ramp_transient_ratio, ramp_windows

POSITIONS = ("front", "centre", "rear")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--controllers", default="Q2-scheduled,Q2")
    ap.add_argument("--ramp", default="150:350:60")
    ap.add_argument("--steady", default="150,170,190,210,230,250,270,290,310,330,350")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="results/ramp_detailed.json")
    args = ap.parse_args()
    p = load_vehicle()
    steady_kmh = [float(v) for v in args.steady.split(",")]
    v0, _, T = (float(x) for x in args.ramp.split(":")[:3])
    record = {"ramp": args.ramp, "steady_kmh": steady_kmh, "seed": args.seed, "runs": {}}
    print(f"| ramp {args.ramp} on the detailed plant | max window / steady, front | centre | "
          "rear | wall [s] |")
    print("|---|---|---|---|---|")
    for name in args.controllers.split(","):
        t0 = time.perf_counter()
        ramp, _ = simulate_case(Case(model="detailed", controller=name, speed_kmh=v0,
                                     speed_profile=args.ramp, duration=T, seed=args.seed), p)
        w = ramp_windows(ramp)
        steady = {pos: [] for pos in POSITIONS}
        for kmh in steady_kmh:
            r, _ = simulate_case(Case(model="detailed", controller=name, speed_kmh=kmh,
                                      duration=60.0, seed=args.seed), p)
            nm = evaluate(r)["nmvz"]
            for pos in POSITIONS:
                steady[pos].append(nm[pos])
        ratio = ramp_transient_ratio(w, steady_kmh, steady)
        wall = time.perf_counter() - t0
        record["runs"][name] = {"windows": w, "steady": steady, "ratio": ratio,
                                "ramp_nmvz": evaluate(ramp)["nmvz"], "wall_time_s": wall}
        atomic_write_json(args.out, record)
        print(f"| {name} | " + " | ".join(
            f"{ratio[pos]['max_ratio']:.3f} (at {ratio[pos]['at_kmh']:.0f} km/h)"
            for pos in POSITIONS) + f" | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
