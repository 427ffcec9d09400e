"""Accuracy of the detailed model's fast solver settings (issue 5).

Runs passive and a controller (default Q2) at 230 km/h on the default track
with the production settings (1 ms step, Newton tolerances
saps.detailed.vehicle.NEWTON_TOLERANCE / NEWTON_RELATIVE_TOLERANCE), with
tight tolerances (1e-8 absolute and relative) at 1 ms, and with tight
tolerances at 0.5 ms: the first comparison isolates the tolerance, the
second adds the step size.  The
controller runs at 1 kHz in both.  Prints N_MVz and band RMS at the front
and centre, the largest PSD deviation 0.5-20 Hz (0.5 Hz resolution, so the
deviation is not Welch noise of two nearly equal records) and the wall
times.

Run:  .venv/bin/python benchmarks/detailed_accuracy.py [--duration 20] [--controller Q2]
"""

import argparse
import time
import warnings

import numpy as np

from saps import comfort
from saps.control import design_lqg, resolve_controller
from saps.detailed.closed_loop import simulate_detailed_case
from saps.detailed.vehicle import NEWTON_RELATIVE_TOLERANCE, NEWTON_TOLERANCE
from saps.params import load_vehicle
from saps.simulate import RunSettings, evaluate

TIGHT = dict(newton_tolerance=1e-8, newton_relative_tolerance=1e-8)


def run(p, design, dt, solver):
    s = RunSettings(model="detailed", speed=230 / 3.6, duration=ARGS.duration, seed=1, dt=dt)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate_detailed_case(p, s, design=design, rate=1000.0, **solver)
        e = evaluate(r)                          # (short-record warning for < 60 windows)
    return r, e, time.perf_counter() - t0


def psd(r, pos):
    return comfort.psd(r.channels[f"a_{pos}"], r.fs, resolution=0.5)


def main():
    p = load_vehicle()
    print(f"230 km/h, {ARGS.duration:g} s, seed 1; fast = 1 ms, Newton {NEWTON_TOLERANCE:g} / "
          f"{NEWTON_RELATIVE_TOLERANCE:g}; reference = 0.5 ms, Newton 1e-8 / 1e-8")
    for label in ("passive", ARGS.controller):
        design = None if label == "passive" else design_lqg(p, resolve_controller(label), name=label)
        rf, ef, wf = run(p, design, 1e-3, {})
        runs = {"1 ms tight": run(p, design, 1e-3, TIGHT), "0.5 ms tight": run(p, design, 5e-4, TIGHT)}
        print(f"{label}: wall {wf:.1f} s fast; " +
              "; ".join(f"{k} {w:.1f} s" for k, (_, _, w) in runs.items()))
        for ref, (rr, er, _) in runs.items():
            print(f"  fast vs {ref}:")
            for pos in ("front", "centre"):
                nf, nr = ef["nmvz"][pos], er["nmvz"][pos]
                bf, br = ef["band_rms"][pos], er["band_rms"][pos]
                f1, s1 = psd(rf, pos)
                f2, s2 = psd(rr, pos)
                band = (f1 >= 0.5) & (f1 <= 20.0)
                dev = np.max(np.abs(s1[band] / np.interp(f1[band], f2, s2) - 1))
                bands = ", ".join(f"{k} Hz {bf[k]:.4f} vs {br[k]:.4f} "
                                  f"({100 * (bf[k] / br[k] - 1):+.2f} %)" for k in bf)
                print(f"    {pos:>6}: N_MVz {nf:.4f} vs {nr:.4f} ({100 * (nf / nr - 1):+.2f} %); "
                      f"band RMS {bands}; max PSD deviation 0.5-20 Hz {100 * dev:.1f} %")

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--controller", default="Q2")
    ARGS = ap.parse_args()
    main()
