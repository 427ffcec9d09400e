"""Speed of the detailed closed loop (issue 5): passive and Q2 at 230 km/h.

Prints the wall time of each run (set-up, static equilibrium and time
integration of the run plus its 1 s lead-in), the real-time factor
(simulated / wall time) and the SAPS / passive ratio.
Goals: real-time factor >= 5; SAPS <= 1.3 x passive.

Run:  .venv/bin/python benchmarks/detailed_closed_loop.py [--duration 10] [--controller Q2]
"""

import argparse
import os
import time
import warnings

from saps.control import design_lqg, resolve_controller
from saps.detailed.closed_loop import simulate_detailed_case
from saps.params import load_vehicle
from saps.simulate import RunSettings, evaluate


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--controller", default="Q2")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    p = load_vehicle()
    s = RunSettings(model="detailed", speed=230 / 3.6, duration=args.duration, seed=1)
    design = design_lqg(p, resolve_controller(args.controller), name=args.controller)
    walls = {}
    for label, d in (("passive", None), (args.controller, design)):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = simulate_detailed_case(p, s, design=d)
            e = evaluate(r)
        wall = time.perf_counter() - t0
        walls[label] = wall
        sim = args.duration + 1.0                                  # run + 1 s lead-in
        print(f"{label:>8}: {sim:g} s simulated in {wall:.2f} s wall (real-time factor "
              f"{sim / wall:.2f}), N_MVz centre {e['nmvz']['centre']:.3f}")
    print(f"SAPS / passive wall-time ratio: {walls[args.controller] / walls['passive']:.2f} "
          "(goal <= 1.3); real-time factor goal >= 5")


if __name__ == "__main__":
    main()
