"""Per-step cost of SAPSController.step, the call every plant makes every
control sample: the LQG (DiscreteLQG.step) plus the damper update, for the
ideal damper of the paper (Eq. 2-3) and the MR damper (modified Bouc-Wen,
issue 13), side by side in one process, alternating.

Rows:
  controller only            DiscreteLQG.step
  + ideal dampers            SAPSController.step, actuator "semi-active"
  ideal damper update        SemiActiveDampers.update alone
  + MR dampers (inverse)     SAPSController.step, actuator "mr", inverse law
  + MR dampers (clipped)     the same with Dyke's clipped-optimal law
  + MR dampers (lead)        the same with the inverse-lead law (where REF has it)
  MR damper update           MRDampers.update alone (model, driver, inverse law)
  + MR dampers, monitored    with the fault monitors on (no fault)

``--against REF`` (a git commit or branch of this repository) runs the same
rows of the code at REF beside the working copy, alternating in this one
process (REF's ``saps`` exported by ``git archive`` into a temporary folder
and imported as ``saps_ref``), and prints how far the forces of the two
differ over the same inputs (0 = bit-identical).

The issue-13 check: the MR step costs the controller plus the MR damper
update, nothing more ("overhead" line).  Goal of issue 3 for the ideal
damper: < 20 us per step.
Run:  .venv/bin/python benchmarks/controller_step.py [--against main]
"""

import argparse
import importlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _import_ref(ref: str, folder: Path):
    """The ``saps`` package of git ``ref`` as ``saps_ref``."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "saps"], check=True,
                         capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=tar, check=True)
    (folder / "saps").rename(folder / "saps_ref")
    (folder / "models").symlink_to(ROOT / "models")       # the default vehicle file
    sys.path.insert(0, str(folder))
    return importlib.import_module("saps_ref")


def cases(pkg, n, h=1e-3):
    """The rows of the table for one saps package, with their inputs."""
    control = importlib.import_module(f"{pkg}.control")
    damper = importlib.import_module(f"{pkg}.damper")
    mr = importlib.import_module(f"{pkg}.mr_damper")
    p = importlib.import_module(f"{pkg}.params").load_vehicle()
    design = control.design_lqg(p, control.PAPER_PRESETS["Q2"], name="Q2")
    rng = np.random.default_rng(0)
    ys = rng.standard_normal((n, 7)) * 0.1
    # damper speeds of the 8-16 Hz operating point: 12 Hz, 0.05 m/s, plus noise
    t = np.arange(n) * h
    v = 0.05 * np.sin(2 * np.pi * 12 * t)[:, None] + rng.standard_normal((n, 8)) * 0.01
    fref = rng.standard_normal((n, 8)) * 2e3
    u = np.zeros(4)
    S = damper.SAPSController
    rows = {
        "controller only": (control.DiscreteLQG(design, h), lambda o, k: o.step(ys[k], u)),
        "+ ideal dampers": (S(design, p, h), lambda o, k: o.step(ys[k], v[k])),
        "ideal damper update": (damper.SemiActiveDampers.from_params(p, h),
                                lambda o, k: o.update(fref[k], v[k])),
        "+ MR dampers (inverse)": (S(design, p, h, actuator="mr"),
                                   lambda o, k: o.step(ys[k], v[k])),
        "+ MR dampers (clipped)": (S(design, p, h, actuator="mr", mr_command="clipped"),
                                   lambda o, k: o.step(ys[k], v[k])),
        "MR damper update": (mr.MRDampers.from_params(p, h), lambda o, k: o.update(fref[k], v[k])),
        "+ MR dampers, monitored": (S(design, p, h, actuator="mr", monitor=True),
                                    lambda o, k: o.step(ys[k], v[k])),
    }
    if "inverse-lead" in mr.COMMAND_LAWS:
        rows["+ MR dampers (lead)"] = (S(design, p, h, actuator="mr", mr_command="inverse-lead"),
                                       lambda o, k: o.step(ys[k], v[k]))
    return rows


def time_rows(sets, n, repeats):
    best = {(tag, label): np.inf for tag, rows in sets.items() for label in rows}
    best.update({(tag, label): np.nan for tag in sets for label in sets["working copy"]
                 if label not in sets[tag]})
    for _ in range(repeats):                       # alternate: the machine is noisy
        for tag, rows in sets.items():
            for label, (obj, call) in rows.items():
                obj.reset()
                t0 = time.perf_counter()
                for k in range(n):
                    call(obj, k)
                best[tag, label] = min(best[tag, label], (time.perf_counter() - t0) / n)
    return best


def differences(sets, n_check=5000):
    """max |f_new - f_ref| / max |f_ref| of each row over the same inputs."""
    out = {}
    for label in sets["working copy"]:
        if not all(label in rows for rows in sets.values()):
            continue
        res = []
        for tag in sets:
            obj, call = sets[tag][label]
            obj.reset()
            res.append(np.array([np.asarray(call(obj, k), float) for k in range(n_check)]))
        a, b = res
        out[label] = float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", metavar="REF", help="git commit/branch to compare with")
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    n = args.steps
    with tempfile.TemporaryDirectory() as tmp:
        sets = {"working copy": cases("saps", n)}
        if args.against:
            _import_ref(args.against, Path(tmp))
            sets[args.against] = cases("saps_ref", n)
        best = time_rows(sets, n, args.repeats)
        diff = differences(sets) if args.against else {}
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores "
          "(measure on a quiet machine)")
    tags = list(sets)
    print(f"{'us per step':>26}: " + "  ".join(f"{t:>14}" for t in tags)
          + ("  max rel. force difference" if diff else ""))
    for label in sets["working copy"]:
        row = "  ".join(f"{best[t, label] * 1e6:14.2f}" for t in tags)
        print(f"{label:>26}: {row}" + (f"  {diff[label]:.1e}" if label in diff else ""))
    print(f"(best of {args.repeats} x {n} steps each)")
    w = "working copy"
    extra = best[w, "+ MR dampers (inverse)"] - best[w, "controller only"] - best[w, "MR damper update"]
    print(f"{'overhead of the MR step':>26}: {extra * 1e6:+6.1f} us beyond controller + MR update")
    ok = best[w, "+ ideal dampers"] < 20e-6
    print(f"goal (ideal damper): < 20 us per step -> {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
