"""The sweep's workers with and without the allocator keeping freed memory
(``saps.sweep.keep_freed_memory``), side by side on the same cases.

Runs the MR fault cases of the paper study (``studies/mr_faults.toml``: the
linearised detailed plant, 150 cases of 60 s in lockstep batches) through
``saps.sweep.run_sweep`` with ``--jobs`` workers into a temporary store,
alternating:

* ``kept``: the workers as the sweep makes them (the allocator keeps what
  they free);
* ``default``: the same with ``GLIBC_TUNABLES`` set to glibc's own default
  (``glibc.malloc.mmap_max=65536``), which makes ``keep_freed_memory`` leave
  the allocator as it is.

Prints the wall time of each sweep, the ratio, and whether the two stored the
same metrics (the allocator must not change a number).

Run:  .venv/bin/python benchmarks/sweep_memory.py [--jobs 2] [--repeat 1]
      [--speeds 157,230,300]
"""

import argparse
import json
import os
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = "glibc.malloc.mmap_max=65536"


def metrics(store: Path) -> dict:
    out = {}
    for f in sorted((store / "cases").glob("*.json")):
        rec = json.loads(f.read_text())
        out[f.name] = rec.get("metrics")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--speeds", default=None, help="only these speeds [km/h], e.g. 230")
    a = ap.parse_args()

    import warnings

    from saps.mr_study import study_cases
    from saps.params import load_vehicle
    from saps.sweep import plan_jobs, run_sweep
    warnings.simplefilter("ignore")
    cfg = tomllib.loads((ROOT / "studies" / "mr_faults.toml").read_text())
    cases = [c for c in study_cases(cfg, plant="detailed", duration=60.0, seeds=[1],
                                    track="vehicle", dt=1e-3, params=load_vehicle())
             if c.faults and c.model == "detailed-linear"]
    if a.speeds:
        keep = [float(v) for v in a.speeds.split(",")]
        cases = [c for c in cases if any(abs(c.speed_kmh - v) < 1e-9 for v in keep)]
    sizes = [len(b) for b in plan_jobs(list(enumerate(cases)), a.jobs)]
    print(f"{len(cases)} MR fault cases (60 s), {a.jobs} workers, jobs of {sizes} cases; "
          f"load average {os.getloadavg()[0]:.2f}")
    walls = {"kept": [], "default": []}
    stored = {}
    for r in range(a.repeat):
        for name in (("kept", "default") if r % 2 == 0 else ("default", "kept")):
            if name == "default":
                os.environ["GLIBC_TUNABLES"] = DEFAULT
            else:
                os.environ.pop("GLIBC_TUNABLES", None)
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                s = run_sweep(cases, Path(d) / "store", jobs=a.jobs, progress=False)
                walls[name].append(time.perf_counter() - t0)
                stored[name] = metrics(Path(d) / "store")
            os.environ.pop("GLIBC_TUNABLES", None)
            print(f"  {name:>8}: {walls[name][-1]:6.1f} s wall, {s.ok} ok, {s.failed} failed",
                  flush=True)
    best = {k: min(v) for k, v in walls.items()}
    print(f"  best of {a.repeat}: kept {best['kept']:.1f} s, default {best['default']:.1f} s, "
          f"default / kept {best['default'] / best['kept']:.2f}")
    print(f"  same metrics stored: {stored['kept'] == stored['default']}")


if __name__ == "__main__":
    main()
