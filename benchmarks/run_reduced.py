"""Wall time of 60 s reduced-model runs (passive and closed loop) at 230 km/h.

Run:  .venv/bin/python benchmarks/run_reduced.py
"""

import os
import time
import warnings

from saps.control import PAPER_PRESETS, design_lqg
from saps.params import load_vehicle
from saps.simulate import RunSettings, evaluate, simulate


def main():
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    p = load_vehicle()
    s = RunSettings(model="coupling", speed=230 / 3.6, duration=60.0, seed=1)
    cases = [("passive", None), ("Q2 semi-active", design_lqg(p, PAPER_PRESETS["Q2"], name="Q2"))]
    for label, design in cases:
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = simulate(p, s, design=design)
                e = evaluate(r)
            best = min(best, time.perf_counter() - t0)
        print(f"{label:>15}: 60 s simulated (+{s.settle:g} s lead-in) in {best:.2f} s wall "
              f"(real-time factor {60 / best:.0f}), N_MVz centre {e['nmvz']['centre']:.3f}")


if __name__ == "__main__":
    main()
