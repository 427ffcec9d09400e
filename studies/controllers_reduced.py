"""Issue 14 controllers beside the paper's LQG on the reduced 7-DOF-Coupling plant.

* ``table``: N_MVz change against passive, front and centre, and the peak damper
  force, at 157, 230 and 300 km/h (mean over the seeds, 60 s each), for the
  paper's Q2, the tuned presets, the gain-scheduled Q2, skyhook and H-infinity;
* ``ramp``: 150 -> 350 km/h over 60 s with the scheduled (and the fixed) Q2:
  each 5 s window's comfort against the steady N_MVz at that speed;
* ``robustness``: the same controllers at 230 km/h on changed vehicles
  (tare/full payload, T_r 5/30 ms, yaw-damper equivalents x0.5/x1.5), each
  controller designed on the nominal vehicle;
* ``corner``: the tuned skyhook with other corner frequencies of its leaky
  integrators (0.25-4 Hz);
* ``schedule``: fixed against scheduled LQG (Q2 and Q2-tuned-coupling) at the
  14 grid speeds, and what each scheduled part (yaw equivalents, Kalman gain)
  gives alone at 157/230/300 km/h, on the nominal plant and on a
  speed-consistent one (its yaw equivalents at v / 5.45 m, as the scheduled
  design model assumes);
* ``hinf-gain``: why H-infinity stays behind the tuned LQG: H-infinity
  controllers with larger performance gains, *not* refused for failing the
  uncertainty box (a diagnostic: built here without the check), their worst
  spectral radius over the box and their N_MVz at 230 km/h.

The controllers are designed as ``saps run`` designs them (:func:`saps.controllers.design`).
Prints Markdown tables; ``--out FILE.json`` keeps every number.

Run:  .venv/bin/python studies/controllers_reduced.py [table] [ramp] [robustness] [corner] [schedule] [hinf-gain]
      [--seeds 1,2,3] [--duration 60] [--out results/controllers_reduced.json]
"""

import argparse
import time
import warnings

import numpy as np

from saps.controllers import design
from saps.errors import SimulationError
from saps.io import atomic_write_json
from saps.params import load_vehicle
from saps.schedule import SCHEDULE_SPEEDS_KMH, ramp_transient_ratio, ramp_windows
from saps.simulate import RunSettings, damper_statistics, evaluate, simulate
from saps.speed_profile import SpeedProfile
from saps.uncertainty import lag_time, payload, perturb

CONTROLLERS = ("Q2", "Q2-tuned", "Q2-tuned-coupling", "Q2-scheduled-fixed",
               "Q2-tuned-coupling-scheduled", "skyhook", "skyhook-tuned-coupling", "hinf",
               "hinf-tuned-coupling")
SPEEDS = (157, 230, 300)
CONDITIONS = {
    "nominal (tare)": lambda p: p,
    "full payload": lambda p: payload(p, 1.0),
    "T_r 5 ms": lambda p: lag_time(p, 0.005),
    "T_r 30 ms": lambda p: lag_time(p, 0.030),
    "yaw equivalents x0.5": lambda p: perturb(p, {"yaw_damper.damping": 0.5,
                                                  "yaw_damper.series_stiffness": 0.5}),
    "yaw equivalents x1.5": lambda p: perturb(p, {"yaw_damper.damping": 1.5,
                                                  "yaw_damper.series_stiffness": 1.5}),
}


def run(plant_params, d, kmh, seed, duration):
    s = RunSettings(model="coupling", speed=kmh / 3.6, duration=duration, seed=seed)
    res = simulate(plant_params, s, design=d)
    stats = damper_statistics(res, plant_params)
    return evaluate(res)["nmvz"], (stats["max_force_overall_n"] if stats else 0.0)


def changes(p, designs, names, speeds, seeds, duration, condition=lambda p: p):
    """N_MVz change against passive [%] (mean over the seeds) and the peak
    force of each controller and speed; a run that diverges (``simulate``
    raises :class:`SimulationError`) gives ``{"diverged": why}`` instead,
    never a number."""
    plant = condition(p)
    out = {}
    for kmh in speeds:
        ref = [run(plant, None, kmh, s, duration)[0] for s in seeds]
        for name in names:
            rf, rc, peak = [], [], 0.0
            try:
                for s, r in zip(seeds, ref):
                    nm, f = run(plant, designs[name], kmh, s, duration)
                    rf.append(nm["front"] / r["front"])
                    rc.append(nm["centre"] / r["centre"])
                    peak = max(peak, f)
            except SimulationError as exc:
                out[(name, kmh)] = {"diverged": f"seed {s}: {exc}"}
                continue
            out[(name, kmh)] = {"front": 100 * (np.mean(rf) - 1), "centre": 100 * (np.mean(rc) - 1),
                                "peak_kn": peak / 1e3,
                                "passive_front": float(np.mean([r["front"] for r in ref])),
                                "passive_centre": float(np.mean([r["centre"] for r in ref]))}
    return out


def cell(r, digits=0, pct="", peak=False):
    """``front / centre`` of a :func:`changes` entry (with the peak force), or
    the divergence."""
    if "diverged" in r:
        return "diverges"
    s = f"{r['front']:+.{digits}f}{pct} / {r['centre']:+.{digits}f}{pct}"
    return s + (f" ({r['peak_kn']:.1f} kN)" if peak else "")


def schedule_study(p, seeds, duration):
    from saps.control import resolve_controller
    from saps.schedule import design_scheduled, params_at_speed
    out = {"grid": {}, "parts": {}}
    print("\n| km/h | " + " | ".join(f"{b} fixed / scheduled, front; centre" for b in ("Q2", "Q2-tuned-coupling"))
          + " |")
    print("|---|---|---|")
    bases = {b: (design(p, b), design(p, b + "-scheduled")) for b in ("Q2", "Q2-tuned-coupling")}
    for kmh in SCHEDULE_SPEEDS_KMH:
        cells = []
        for b, (fixed, sched) in bases.items():
            r = changes(p, {"fixed": fixed, "sched": sched}, ["fixed", "sched"], (kmh,), seeds, duration)
            out["grid"][f"{b}@{kmh}"] = {k: r[(k, kmh)] for k in ("fixed", "sched")}
            a, b = r[("fixed", kmh)], r[("sched", kmh)]
            cells.append("diverges" if "diverged" in a or "diverged" in b else
                         f"{a['front']:+.1f} / {b['front']:+.1f}; {a['centre']:+.1f} / {b['centre']:+.1f}")
        print(f"| {kmh} | " + " | ".join(cells) + " |", flush=True)
    w = resolve_controller("Q2")
    variants = {"fixed": design(p, "Q2"), "scheduled": bases["Q2"][1],
                "Kalman only": design_scheduled(p, w, name="kalman only", yaw=False),
                "yaw only": design_scheduled(p, w, name="yaw only", kalman=False)}
    print("\n| Q2, plant | km/h | " + " | ".join(variants) + " |")
    print("|---|---|" + "---|" * len(variants))
    for label, cond in (("nominal", None), ("speed-consistent", "yaw")):
        for kmh in SPEEDS:
            c = (lambda q, v=kmh / 3.6: params_at_speed(q, v)) if cond else (lambda q: q)
            r = changes(p, variants, list(variants), (kmh,), seeds, duration, c)
            out["parts"][f"{label}@{kmh}"] = {k: r[(k, kmh)] for k in variants}
            print(f"| {label} | {kmh} | " + " | ".join(
                cell(r[(k, kmh)], 1) for k in variants) + " |",
                flush=True)
    return out


class _Unchecked:
    """A diagnostic wrapper: runs an H-infinity controller without its box check."""

    def __init__(self, d):
        self.d, self.model = d, d.model

    def summary(self):
        return {"controller": self.d.name, "kind": "hinf (unchecked diagnostic)"}

    def step_controller(self, params, h, **kw):
        from saps.linear_controller import LinearSAPSController
        return LinearSAPSController(self.d.discrete(h), params, **kw)


def hinf_gain(p, seeds, duration, gains=(0.003, 0.01, 0.03, 0.1)):
    from saps.hinf import HinfDesign, U_SCALE, generalised_plant, synthesise_near_optimal
    from saps.linear_controller import spectral_radius
    from saps.reduced import build_reduced
    nominal = build_reduced(p, "coupling", semi_active=True)
    out = {}
    print("\n| H-infinity gain k | gamma | worst radius over the box (case) | 230 km/h nominal | T_r 30 ms |")
    print("|---|---|---|---|---|")
    for k in gains:
        P, lft, _ = generalised_plant(p, performance_gain=k)
        K, gamma = synthesise_near_optimal(P)
        d = HinfDesign(name=f"hinf k={k:g}", model=nominal, lft=lft, plant=P,
                       K=(K[0], K[1], U_SCALE * K[2], U_SCALE * K[3]), params=p,
                       settings={"lag_range": (0.005, 0.03), "payload_range": (0.0, 1.0),
                                 "yaw_uncertainty": 0.5})
        ctrl = d.discrete(1e-3)
        worst = max((spectral_radius(v, ctrl, T), label, T) for label, v, lags in d.uncertainty_cases()
                    for T in lags)
        nom = changes(p, {"x": _Unchecked(d)}, ["x"], (230,), seeds, duration)[("x", 230)]
        slow = changes(p, {"x": _Unchecked(d)}, ["x"], (230,), seeds, duration,
                       CONDITIONS["T_r 30 ms"])[("x", 230)]
        out[f"{k:g}"] = {"gamma": gamma, "worst_radius": worst[0], "worst_case": worst[1],
                         "worst_lag_s": worst[2], "nominal": nom, "T_r 30 ms": slow}
        print(f"| {k:g} | {gamma:.2f} | {worst[0]:.5f} ({worst[1]}, {1e3 * worst[2]:g} ms) | "
              f"{cell(nom)} | {cell(slow)} |")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", default=["table"], choices=("table", "ramp", "robustness", "corner", "schedule", "hinf-gain"))
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--vehicle", default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    p = load_vehicle(args.vehicle)
    seeds = [int(s) for s in args.seeds.split(",")]
    names = args.controllers.split(",")
    t0 = time.perf_counter()
    designs = {n: design(p, n) for n in names}
    print(f"designs: {time.perf_counter() - t0:.0f} s")
    record = {"seeds": seeds, "duration_s": args.duration, "vehicle": p.source}
    if "table" in args.parts:
        res = changes(p, designs, names, SPEEDS, seeds, args.duration)
        record["table"] = {f"{n}@{v}": r for (n, v), r in res.items()}
        print("\n| controller | " + " | ".join(f"{v} km/h front / centre (peak)" for v in SPEEDS) + " |")
        print("|---|" + "---|" * len(SPEEDS))
        for n in names:
            cells = [cell(res[(n, v)], pct=" %", peak=True) for v in SPEEDS]
            print(f"| {n} | " + " | ".join(cells) + " |")
        print("| passive N_MVz | " + " | ".join(next(
            (f"{r['passive_front']:.2f} / {r['passive_centre']:.2f}" for r in
             (res[(n, v)] for n in names) if "diverged" not in r), "-") for v in SPEEDS) + " |")
    if "ramp" in args.parts:
        record["ramp"] = {}
        prof = SpeedProfile.ramp(150 / 3.6, 350 / 3.6, 60.0)
        print("\n| ramp 150 -> 350 km/h, 60 s | max window / steady, front | centre | rear |")
        print("|---|---|---|---|")
        for n in [x for x in ("Q2-scheduled-fixed", "Q2") if x in designs]:
            d = designs[n]
            res = simulate(p, RunSettings(model="coupling", speed=150 / 3.6, duration=60.0,
                                          seed=seeds[0], speed_profile=prof), design=d)
            w = ramp_windows(res)
            steady = {pos: [] for pos in ("front", "centre", "rear")}
            for kmh in SCHEDULE_SPEEDS_KMH:
                nm = evaluate(simulate(p, RunSettings(model="coupling", speed=kmh / 3.6,
                                                      duration=60.0, seed=seeds[0]), design=d))["nmvz"]
                for pos in steady:
                    steady[pos].append(nm[pos])
            ratio = ramp_transient_ratio(w, SCHEDULE_SPEEDS_KMH, steady)
            record["ramp"][n] = {"windows": w, "steady": steady, "ratio": ratio}
            print(f"| {n} | " + " | ".join(f"{ratio[pos]['max_ratio']:.3f} (at {ratio[pos]['at_kmh']:.0f} km/h)"
                                           for pos in ("front", "centre", "rear")) + " |")
    if "robustness" in args.parts:
        record["robustness"] = {}
        print("\n| 230 km/h, designed on the nominal vehicle | " + " | ".join(names) + " |")
        print("|---|" + "---|" * len(names))
        for label, cond in CONDITIONS.items():
            res = changes(p, designs, names, (230,), seeds, args.duration, cond)
            record["robustness"][label] = {n: res[(n, 230)] for n in names}
            print(f"| {label} | " + " | ".join(cell(res[(n, 230)]) for n in names) + " |")
    if "corner" in args.parts:
        from saps.controllers import resolve
        from saps.skyhook import design_skyhook
        g = resolve("skyhook-tuned-coupling").parameters
        corners = (0.25, 0.5, 1.0, 2.0, 4.0)
        sky = {f"{fc:g} Hz": design_skyhook(p, c_z=g["c_z"], c_theta=g["c_theta"], corner_hz=fc)
               for fc in corners}
        res = changes(p, sky, list(sky), SPEEDS, seeds, args.duration)
        record["corner"] = {f"{n}@{v}": r for (n, v), r in res.items()}
        print("\n| skyhook-tuned-coupling, corner | " + " | ".join(f"{v} km/h" for v in SPEEDS) + " |")
        print("|---|" + "---|" * len(SPEEDS))
        for n in sky:
            print(f"| {n} | " + " | ".join(cell(res[(n, v)]) for v in SPEEDS) + " |")
    if "schedule" in args.parts:
        record["schedule"] = schedule_study(p, seeds, args.duration)
    if "hinf-gain" in args.parts:
        record["hinf_gain"] = hinf_gain(p, seeds, args.duration)
    record["wall_time_s"] = time.perf_counter() - t0
    print(f"\nwall time {record['wall_time_s']:.0f} s")
    if args.out:
        atomic_write_json(args.out, record)


if __name__ == "__main__":
    main()
