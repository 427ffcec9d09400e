"""Speed of the detailed closed loop (issue 5): passive and Q2 at 230 km/h.

Prints the wall time of each run (set-up, static equilibrium and time
integration of the run plus its 1 s lead-in), the real-time factor
(simulated / wall time) and the SAPS / passive ratio.
Goals: real-time factor >= 5; SAPS <= 1.3 x passive.

Run:  .venv/bin/python benchmarks/detailed_closed_loop.py [--duration 10] [--controller Q2] [--repeat 3]
"""

import argparse
import os
import time
import warnings

import numpy as np

from saps.control import design_lqg, resolve_controller
from saps.detailed.closed_loop import simulate_detailed_case
from saps.params import load_vehicle
from saps.simulate import RunSettings, evaluate


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--controller", default="Q2")
    ap.add_argument("--repeat", type=int, default=3,
                    help="alternating passive / SAPS runs; the medians are reported "
                         "(single runs vary by +-10 %% on this machine)")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    p = load_vehicle()
    s = RunSettings(model="detailed", speed=230 / 3.6, duration=args.duration, seed=1)
    design = design_lqg(p, resolve_controller(args.controller), name=args.controller)
    walls = {"passive": [], args.controller: []}
    cpus = {"passive": [], args.controller: []}
    nmvz = {}
    for _ in range(max(1, args.repeat)):
        for label, d in (("passive", None), (args.controller, design)):
            t0, c0 = time.perf_counter(), time.process_time()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = simulate_detailed_case(p, s, design=d)
                e = evaluate(r)
            walls[label].append(time.perf_counter() - t0)
            cpus[label].append(time.process_time() - c0)
            nmvz[label] = e["nmvz"]["centre"]
    sim = args.duration + 1.0                                      # run + 1 s lead-in
    med = {k: float(np.median(v)) for k, v in walls.items()}
    cpu = {k: float(np.median(v)) for k, v in cpus.items()}
    for label, w in med.items():
        print(f"{label:>8}: {sim:g} s simulated in {w:.2f} s wall, median of "
              f"{', '.join(f'{x:.2f}' for x in walls[label])} (real-time factor {sim / w:.2f}); "
              f"CPU time {cpu[label]:.2f} s; N_MVz centre {nmvz[label]:.3f}")
    print(f"SAPS / passive ratio: wall time {med[args.controller] / med['passive']:.2f}, "
          f"CPU time {cpu[args.controller] / cpu['passive']:.2f} (goal <= 1.3); "
          "real-time factor goal >= 5")

if __name__ == "__main__":
    main()
