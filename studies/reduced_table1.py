"""Table 1 of the paper on the reduced 7-DOF-Coupling plant (issue 3 check).

Band-RMS changes (1-8 and 8-16 Hz) at front, centre and rear, and N_MVz
changes, for the one-at-a-time and multi-mode LQG controllers at 230 km/h,
semi-active dampers (Eq. 2-3), averaged over track seeds.  Prints a Markdown
table with the paper's values (Table 1, centre and rear rows; §5.1 N_MVz)
beside saps's.  The plant is the reduced model, not the FMBS: see docs/status.md.

Run:  .venv/bin/python studies/reduced_table1.py [--seeds 1,2,3] [--duration 60]
"""

import argparse
import warnings

import numpy as np

from saps.control import design_lqg, resolve_controller
from saps.params import load_vehicle
from saps.simulate import RunSettings, damper_statistics, evaluate, simulate

CONTROLLERS = ("cz", "ctheta", "q", "tz", "ttheta", "Q1", "Q2", "Q1-tuned-coupling",
               "Q2-tuned-coupling", "Q1-tuned", "Q2-tuned")
# Table 1 of the paper (FMBS plant), as printed: the row order is
# 1-8 Hz for cz, ctheta, q, tz, ttheta, Q1, Q2, then 8-16 Hz for the same
# (our reading of the garbled text row; the car-front row is missing).
PAPER_T1 = {
    "centre": dict(zip(("cz", "ctheta", "q", "tz", "ttheta", "Q1", "Q2"),
                       zip((-71, 32, 13, -32, 7, -65, -59), (39, 43, -71, 86, -72, -78, -80)))),
    "rear": dict(zip(("cz", "ctheta", "q", "tz", "ttheta", "Q1", "Q2"),
                     zip((0, -24, 13, -17, 19, -35, -38), (24, 35, -37, 79, -69, -72, -79)))),
}
PAPER_NMVZ = {"Q1": (-68, -74), "Q2": (-75, -76)}   # front, centre (§5.1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--speed", type=float, default=230.0)
    args = ap.parse_args()
    p = load_vehicle()
    seeds = [int(s) for s in args.seeds.split(",")]
    warnings.simplefilter("ignore")
    res = {}
    for seed in seeds:
        s = RunSettings(model="coupling", speed=args.speed / 3.6, duration=args.duration, seed=seed)
        res.setdefault("passive", []).append((evaluate(simulate(p, s)), None))
        for name in CONTROLLERS:
            r = simulate(p, s, design=design_lqg(p, resolve_controller(name), name=name))
            res.setdefault(name, []).append((evaluate(r), damper_statistics(r, p)))

    def change(name, pos, band=None):
        vals = []
        for (e, _), (e0, _) in zip(res[name], res["passive"]):
            a = e["nmvz"][pos] if band is None else e["band_rms"][pos][band]
            b = e0["nmvz"][pos] if band is None else e0["band_rms"][pos][band]
            vals.append(100 * (a / b - 1))
        return np.mean(vals)

    print(f"Reduced coupling plant, {args.speed:g} km/h, {args.duration:g} s, seeds {seeds}, "
          "semi-active dampers, T_r = 10 ms. saps value (paper FMBS value).\n")
    print("| controller | front 1-8 | front 8-16 | centre 1-8 | centre 8-16 | rear 1-8 | rear 8-16 "
          "| N_MVz front | N_MVz centre | peak force |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in CONTROLLERS:
        cells = []
        for pos in ("front", "centre", "rear"):
            for k, band in enumerate(("1-8", "8-16")):
                ref = PAPER_T1.get(pos, {}).get(name)
                txt = f"{change(name, pos, band):+.0f}%"
                cells.append(txt + (f" ({ref[k]:+d}%)" if ref else ""))
        pn = PAPER_NMVZ.get(name)
        nf, nc = change(name, "front"), change(name, "centre")
        cells.append(f"{nf:+.0f}%" + (f" ({pn[0]:+d}%)" if pn else ""))
        cells.append(f"{nc:+.0f}%" + (f" ({pn[1]:+d}%)" if pn else ""))
        peak = max(st["max_force_overall_n"] for _, st in res[name])
        cells.append(f"{peak / 1e3:.2f} kN")
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
