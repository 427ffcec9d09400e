"""Cost of one run of the linearised detailed plant (issue 15 target: >= 100x
real time for ``saps run --model detailed-linear --speed 230 --controller Q2
--duration 60``, set-up from the cache included), side by side with the code
at a git ref, alternating in one process.

Each row is one run of the plant (``saps.detailed.linear_plant.simulate_case``)
on the case of the target command (the controller designed once before, as
in a sweep;
the linear plant's in-memory copies are cleared before every run, so the
plant and its discretisation are read from the disk cache as in a fresh
``saps run``).  Printed: the run's own wall time (``meta["wall_time_s"]``,
what ``saps run`` reports), its set-up part (``meta["setup_time_s"]``: plant
from the cache, rail input), the process CPU time, the real-time factor on
the simulated 61 s (60 s + the 1 s lead-in), and per controller step; then
the largest difference between the channels of the two codes (relative to
each channel's largest value; 0 = bit-identical).

``--against REF`` exports REF's ``saps`` with ``git archive`` into a
temporary folder and imports it as ``saps_ref`` (as
``benchmarks/controller_step.py``).  Then the CPU time per step of the
closed loop as the run makes it (a step object that is a linear law,
``saps.linear_controller.LinearLaw``, folded into the plant's state
update), of the same loop stepping the step object every sample, and of
the step object alone.  Pin to one core and one BLAS thread:

  OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \\
      taskset -c 0 .venv/bin/python benchmarks/linear_plant_speed.py --against main
"""

import argparse
import importlib
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from controller_step import _import_ref  # noqa: E402  (the same export of a git ref)


def runner(pkg, case_kw):
    """A function that runs the target case once on package ``pkg``."""
    run = importlib.import_module(f"{pkg}.run")
    L = importlib.import_module(f"{pkg}.detailed.linear_plant")
    p = importlib.import_module(f"{pkg}.params").load_vehicle()
    case = run.Case(**case_kw).resolved().check()
    # the plant of this package (the run path's registry names plants by
    # absolute module paths, which would be the working copy's)
    design = run.design_controller(case, p)

    def once():
        L._MEMORY.clear()
        L._DISCRETE.clear()
        c0 = time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = L.simulate_case(case, p, design)
        return res, time.process_time() - c0

    once()                     # the design (memoised by the run path) and the disk caches

    if design is None:                 # passive: no step object, no loop
        return once, lambda: (np.nan, np.nan, np.nan)
    s = case.run_settings()
    lp = L.linear_plant(p, s.speed)
    W, _ = L.rail_inputs(lp, s.track, s.duration, s.dt, s.seed, track=p.track)
    dp = L._discrete(lp, s.dt, passive=False)
    N = W.shape[0] - 1
    rng = np.random.default_rng(0)
    ys, v = 0.1 * rng.standard_normal((N, 7)), 0.02 * rng.standard_normal((N, 8))
    ctrl = importlib.import_module(f"{pkg}.controllers").step_controller(
        design, p, s.dt, speed=s.speed)

    def controller_alone():
        ctrl.reset()
        step = ctrl.step
        c0 = time.process_time()
        for k in range(N):
            step(ys[k], v[k])
        return (time.process_time() - c0) / N

    # (a code without folded loops steps every object: both loops are the same)
    Stepped = getattr(importlib.import_module(f"{pkg}.linear_controller"), "Stepped",
                      lambda c: c)

    def loop(wrap):
        ctrl.reset()
        c0 = time.process_time()
        L.closed_loop_outputs(dp, W, wrap(ctrl))
        return (time.process_time() - c0) / N

    def parts():
        """CPU per step: the loop as the run makes it (a step object that is
        a linear law is folded into the plant's update), the loop stepping
        the object every sample, and the step object alone."""
        return loop(lambda c: c), loop(Stepped), controller_alone()

    return once, parts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--against", metavar="REF", help="git commit/branch to compare with")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--speed", type=float, default=230.0)
    ap.add_argument("--controller", default="Q2")
    ap.add_argument("--duration", type=float, default=60.0)
    args = ap.parse_args()
    case_kw = dict(model="detailed-linear", controller=args.controller, speed_kmh=args.speed,
                   seed=1, duration=args.duration)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; "
          f"affinity {sorted(os.sched_getaffinity(0))}")
    with tempfile.TemporaryDirectory() as tmp:
        codes = {"working copy": runner("saps", case_kw)}
        if args.against:
            _import_ref(args.against, Path(tmp))
            codes[args.against] = runner("saps_ref", case_kw)
        rows = {k: [] for k in codes}
        parts = {k: [] for k in codes}
        last = {}
        for _ in range(args.repeat):
            for name, (once, step_parts) in codes.items():                  # alternating
                res, cpu = once()
                rows[name].append((res.meta["wall_time_s"], res.meta["setup_time_s"], cpu,
                                   res.meta["simulated_time_s"], res.meta["n_steps"]))
                parts[name].append(step_parts())
                last[name] = res
    print(f"\n{args.controller} at {args.speed:g} km/h, {args.duration:g} s + lead-in, "
          f"best of {args.repeat} (median in brackets):")
    print(f"{'code':>14} | {'run wall s':>16} {'set-up s':>8} {'CPU s':>14} | "
          f"{'x real time':>11} {'us/step':>8}")
    for name, r in rows.items():
        a = np.array(r)
        wall, setup, cpu = a[:, 0], a[:, 1], a[:, 2]
        sim, n = a[0, 3], a[0, 4]
        print(f"{name:>14} | {wall.min():7.3f} ({np.median(wall):6.3f}) {setup.min():8.3f} "
              f"{cpu.min():6.3f} ({np.median(cpu):5.3f}) | {sim / wall.min():11.0f} "
              f"{1e6 * (wall.min() - setup.min()) / n:8.2f}")
    print("\nCPU time per step of the closed loop, best of the repeats: as the run makes it "
          "(a linear law folded into the plant update), stepping the step object every "
          "sample, and the step object alone (its step(ys, v) on recorded-size inputs):")
    for name, r in parts.items():
        a = np.array(r)
        print(f"{name:>14} | as run {1e6 * a[:, 0].min():6.2f} us | stepped "
              f"{1e6 * a[:, 1].min():6.2f} us | step object {1e6 * a[:, 2].min():6.2f} us")
    if args.against:
        a, b = last["working copy"], last[args.against]
        common = sorted(set(a.channels) & set(b.channels))
        worst = max(common, key=lambda k: np.max(np.abs(a.channels[k] - b.channels[k]))
                    / max(np.max(np.abs(b.channels[k])), 1e-300))
        d = (np.max(np.abs(a.channels[worst] - b.channels[worst]))
             / max(np.max(np.abs(b.channels[worst])), 1e-300))
        only = sorted(set(a.channels) ^ set(b.channels))
        print(f"largest channel difference: {d:.1e} relative ({worst}); "
              f"channels in one code only: {only or 'none'}")


if __name__ == "__main__":
    main()
