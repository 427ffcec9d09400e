"""Resident memory of one sweep worker over many jobs, with and without the
allocator keeping what it frees (``saps.sweep.keep_freed_memory``).

Runs in this one process, as a worker would, 4 rounds of: a lockstep batch
of MR fault cases on the linearised detailed plant (20 or 13 cases of 60 s,
230 km/h) and 3 nonlinear detailed cases (Q2, passive, Q1), through
``saps.sweep.run_cases``; prints after each job the resident memory, its
maximum so far and the elapsed time.  ``--keep`` calls
``keep_freed_memory`` first (what every sweep worker does).  Run both side
by side, one per core, and compare:

  OMP_NUM_THREADS=1 taskset -c 0 .venv/bin/python benchmarks/worker_memory.py --keep &
  OMP_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/worker_memory.py
"""

import argparse
import resource
import time
import tomllib
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def resident_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * 4096 / 2**20


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--keep", action="store_true", help="call keep_freed_memory first")
    ap.add_argument("--rounds", type=int, default=4)
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    from saps.mr_study import settings, study_faults
    from saps.run import Case
    from saps.sweep import keep_freed_memory, run_cases
    kept = keep_freed_memory() if a.keep else False
    cfg = tomllib.loads((ROOT / "studies" / "mr_faults.toml").read_text())
    faults = study_faults(settings(cfg))
    jobs = []
    for r in range(a.rounds):
        jobs.append([Case(model="detailed-linear", controller=cfg["controller"], speed_kmh=230,
                          duration=60, dampers="mr", mr_command=cfg["mr_commands"][0],
                          faults=(faults[(i + r) % len(faults)],), seed=1 + r)
                     for i in range(20 if r % 2 == 0 else 13)])
        jobs += [[Case(model="detailed", controller=c, speed_kmh=200 + 20 * r, duration=60,
                       seed=1 + s)] for s, c in enumerate(("Q2", "passive", "Q1"))]
    print(f"memory kept: {kept}")
    t0 = time.perf_counter()
    for job in jobs:
        out = run_cases(job)
        bad = [o["record"]["status"] for o in out if o["record"]["status"] != "ok"]
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"  {len(job):2d} case(s){' FAILED ' + str(bad) if bad else ''}: resident "
              f"{resident_mb():6.0f} MB, max {peak:6.0f} MB, "
              f"{time.perf_counter() - t0:5.0f} s", flush=True)


if __name__ == "__main__":
    main()
