"""Per-step cost of the controller (DiscreteLQG.step) plus the damper update
(SemiActiveDampers.update) in Python: SAPSController.step, the call Exudyn's
pre-step hook makes every control sample.

Goal (issue 3): under 20 us per step.  Run:  .venv/bin/python benchmarks/controller_step.py
"""

import os
import time

import numpy as np

from saps.control import PAPER_PRESETS, DiscreteLQG, design_lqg
from saps.damper import SAPSController
from saps.params import load_vehicle


def main(n=50_000, repeats=5):
    p = load_vehicle()
    design = design_lqg(p, PAPER_PRESETS["Q2"], name="Q2")
    ctrl = DiscreteLQG(design, 1e-3)
    sapsc = SAPSController(design, p, 1e-3)
    rng = np.random.default_rng(0)
    ys = rng.standard_normal((n, 7)) * 0.1
    v = rng.standard_normal((n, 8)) * 0.02
    results = {}
    u = np.zeros(4)
    for label, with_damper in (("controller only", False), ("controller + dampers", True)):
        best = np.inf
        for _ in range(repeats):
            ctrl.reset()
            sapsc.reset()
            t0 = time.perf_counter()
            if with_damper:
                for k in range(n):
                    sapsc.step(ys[k], v[k])
            else:
                for k in range(n):
                    ctrl.step(ys[k], u)
            best = min(best, (time.perf_counter() - t0) / n)
        results[label] = best
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (measure on a quiet machine)")
    for label, dt in results.items():
        print(f"{label:>22}: {dt * 1e6:6.1f} us per step (best of {repeats} x {n} steps)")
    print(f"goal: < 20 us per step -> {'met' if results['controller + dampers'] < 20e-6 else 'NOT met'}")


if __name__ == "__main__":
    main()
