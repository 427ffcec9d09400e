"""The robustness study's tables as Markdown (for docs/control.md), from its store.

Run:  .venv/bin/python studies/robustness_tables.py [results/robustness]
"""

import json
import math
import sys
from pathlib import Path

from saps.params import load_vehicle
from saps.robustness import collect, mc_statistics, settings, worst_case
from saps.run import vehicle_digest
from saps.store import ResultStore


def pct(x):
    return "–" if x is None or not math.isfinite(x) else f"{100 * (x - 1):+.0f} %"


def main():
    run_dir = Path(sys.argv[1] if len(sys.argv) > 1 else "results/robustness")
    meta = json.loads((run_dir / "robustness.json").read_text())
    s = settings(meta["config"])
    p = load_vehicle()
    res = collect(ResultStore(run_dir / "store", create=False), vehicle_digest(p), s)
    print(f"{meta['n_cases']} cases, wall time {meta['wall_time_s']:.0f} s over "
          f"{len(meta['invocations'])} invocations; missing {res['missing']}, failed "
          f"{res['failed']}, diverged {sum(len(v) for v in res['diverged'].values())}\n")
    for v in s["mc_speeds"]:
        print(f"Monte Carlo, {s['monte_carlo']['vehicles']} vehicles, {v:g} km/h: N_MVz mean "
              "[5-95 %] worst, and vs the same vehicle's passive (mean / worst)\n")
        print("| controller | front | centre | front vs passive | centre vs passive | vehicles "
              "| diverged |")
        print("|---|---|---|---|---|---|---|")
        for c in s["controllers"]:
            st = {pos: mc_statistics(res, s, c, v, pos) for pos in ("front", "centre")}
            cells = []
            for pos in ("front", "centre"):
                x = st[pos]
                cells.append("–" if not x or not x["n"] else
                             f"{x['mean']:.3f} [{x['p5']:.3f}–{x['p95']:.3f}] "
                             + ("diverged" if x["diverged"] else f"{x['worst']:.3f}"))
            for pos in ("front", "centre"):
                x = st[pos]
                cells.append("–" if c == "passive" or not x or not x["n"] else
                             f"{pct(x['ratio_mean'])} / {pct(x['ratio_worst'])}")
            cells.append(str(st["centre"]["n"]) if st["centre"] else "0")
            cells.append(str(st["centre"]["diverged"]) if st["centre"] else "–")
            print(f"| {c} | " + " | ".join(cells) + " |")
        print()
    for v in s["mc_speeds"]:
        if v not in s["speeds"]:
            continue
        print(f"Conditions at {v:g} km/h: N_MVz change vs passive in the same condition, "
              "front / centre\n")
        print("| controller | " + " | ".join(s["conditions"]) + " |")
        print("|---|" + "---|" * len(s["conditions"]))
        for c in s["controllers"]:
            row = []
            for name in s["conditions"]:
                r, r0 = res["cond"].get((name, c, v)), res["cond"].get((name, "passive", v))
                if (name, c, v) in res["diverged"]["cond"]:
                    row.append("diverged")
                elif r is None or r0 is None:
                    row.append("–")
                elif c == "passive":
                    row.append(f"{r['front']:.3f} / {r['centre']:.3f}")
                else:
                    row.append(f"{pct(r['front'] / r0['front'])} / {pct(r['centre'] / r0['centre'])}")
            print(f"| {c} | " + " | ".join(row) + " |")
        print()
    print("Worst case over every condition, speed and vehicle (N_MVz, where)\n")
    print("| controller | front | centre |")
    print("|---|---|---|")
    for c in s["controllers"]:
        cells = []
        for pos in ("front", "centre"):
            w = worst_case(res, s, c, pos)
            cells.append("–" if w is None else
                         (w[1] if math.isinf(w[0]) else f"{w[0]:.3f} ({w[1]})"))
        print(f"| {c} | " + " | ".join(cells) + " |")
    print()
    n_better = {}
    for c in s["controllers"][1:]:
        worse = [(name, v) for (name, cc, v), r in res["cond"].items() if cc == c
                 and (r0 := res["cond"].get((name, "passive", v)))
                 and max(r["front"] / r0["front"], r["centre"] / r0["centre"]) >= 1.0]
        n_better[c] = worse
    print("Conditions x speeds where a controller is not better than passive (front or centre):")
    for c, w in n_better.items():
        div = sorted((k[0], k[2]) for k in res["diverged"]["cond"] if k[1] == c)
        print(f"- {c}: {len(w)} of {len(s['conditions']) * len(s['speeds'])}"
              + (f" (e.g. {', '.join(f'{n} {v:g}' for n, v in sorted(w)[:4])})" if w else "")
              + (f"; diverged: {', '.join(f'{n} {v:g}' for n, v in div)}" if div else ""))
    spot = res["spot"]
    if spot:
        print("\nSpot checks on the nonlinear plant (nominal, "
              f"{s['spot_speed']:g} km/h): N_MVz front / centre, nonlinear vs linear")
        for c, rec in spot.items():
            lin = res["cond"].get(("nominal", c, s["spot_speed"]))
            print(f"- {c}: " + ("–" if rec is None else
                                f"{rec['metrics']['nmvz']['front']:.3f} / "
                                f"{rec['metrics']['nmvz']['centre']:.3f}")
                  + " vs " + ("–" if lin is None else f"{lin['front']:.3f} / {lin['centre']:.3f}"))
    stab = json.loads((run_dir / "stability.json").read_text())
    for model in dict.fromkeys(r.get("model", "coupling") for r in stab["rows"]):
        rows = [r for r in stab["rows"] if r.get("model", "coupling") == model]
        worst = max(rows, key=lambda r: r["spectral_radius"])
        at = f", {worst['speed_kmh']:g} km/h" if worst.get("speed_kmh") is not None else ""
        print(f"\nLinear stability of {sorted({r['controller'] for r in rows})} on the {model} "
              f"model: {len({r['vehicle'] for r in rows})} vehicles, {len(rows)} loops checked, "
              f"{sum(not r['stable'] for r in rows)} unstable, largest spectral radius "
              f"{worst['spectral_radius']:.6f} ({worst['vehicle']}{at}, T_r {1e3 * worst['T_r']:g} ms)")
        keys = stab.get("keys", {}).get(model)
        if keys:
            print(f"  Monte Carlo values it does not read: {', '.join(keys['not_acting']) or 'none'}")


if __name__ == "__main__":
    main()
