r"""Beyond the paper: every controller under payload, damper lag and vehicle scatter (issue 14).

The study config (``studies/robustness.toml``) names the plant, the
controllers, the speeds, the conditions and the Monte Carlo; the cases are
made here from the current default vehicle and presets (:func:`study_cases`),
run through the one run path into a resumable result store
(:func:`run_study`, ``saps study robustness --out DIR``), and read back into
the report section (:func:`robustness_section`)::

    conditions (x speeds x controllers)      Monte Carlo (x mc speeds x controllers)
    ───────────────────────────────────      ───────────────────────────────────────
    nominal vehicle                          vehicle i = nominal with each key of
    full payload        (Case.payload)         [monte_carlo] keys x (1 + s u_ik),
    T_r 5 ms, 30 ms     (Case.lag_time)        u_ik ~ U(-1, 1), rng([seed, i]),
                                               s = spread   (Case.perturb)
    spot checks: the nonlinear detailed plant at one speed, nominal vehicle

Every controller is designed on the nominal vehicle (the design model is the
7-DOF-Coupling model of the vehicle file); only the plant gets the changed
vehicle (:meth:`saps.run.Case.plant_vehicle`).  The passive vehicle runs on
the same changed vehicle, so ``N_MVz / N_MVz(passive, same vehicle)`` is the
controller's own effect.

Statistics over the Monte Carlo vehicles: the mean, the 5 % and 95 %
percentiles (``numpy.percentile``, linear interpolation between order
statistics) and the worst (largest) value.

Linear stability (issue 14: "hinf is stable for every Monte Carlo vehicle
and every payload and lag case"): for every controller of the ``hinf``
kind, the sampled loop of its discrete controller with each changed
vehicle's T_r as the actuator lag and no clipping
(:func:`saps.linear_controller.spectral_radius`); stable when the spectral
radius is < 1.  On two plants (:func:`linear_stability`): the
7-DOF-Coupling model of each vehicle (the check every design passes on its
nominal design model, repeated; it does not read every Monte Carlo value,
and the report lists which of them it covers), and, when the study runs the
detailed plant, that plant linearised at each case's speed, which reads
every value the runs read.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from pathlib import Path

import numpy as np

from .errors import SapsInputError, in_file

POSITIONS = ("front", "centre")
CONFIG = Path(__file__).resolve().parent.parent / "studies" / "robustness.toml"
_KNOBS = ("payload", "lag_time")
_DEFAULTS = {"plant": "detailed-linear", "duration": 60.0, "seed": 1, "dt": 1e-3,
             "conditions": {"nominal": {}}, "spot_checks": {}}


# ------------------------------------------------------------------ the config
def load_config(path=None) -> dict:
    """The study config (TOML), checked by :func:`settings`."""
    path = Path(path) if path is not None else CONFIG
    try:
        cfg = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SapsInputError("study config not found", source=str(path)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SapsInputError(f"not a valid TOML file: {exc}", source=str(path)) from None
    cfg["_source"] = str(path)
    settings(cfg)
    return cfg


def _speeds(spec) -> list[float]:
    from . import validate
    text = spec if isinstance(spec, str) else ",".join(f"{float(v):g}" for v in spec)
    return [validate.speed_kmh("speeds", v) for v in validate.value_list("speeds", text)]


def settings(cfg: dict) -> dict:
    """The study's settings: the config over the defaults, checked (errors name
    the config file and the key)."""
    from .run import Case
    from .uncertainty import check_perturb_key
    s = {**_DEFAULTS, **{k: v for k, v in cfg.items()}}
    src = cfg.get("_source", str(CONFIG))

    def bad(key, value, allowed, what="not allowed"):
        raise SapsInputError(what, source=src, key=key, value=value, allowed=allowed)

    for key in ("controllers", "speeds", "monte_carlo"):
        if key not in cfg:
            bad(key, None, "see studies/robustness.toml", "key is missing")
    ctrls = s["controllers"]
    if not isinstance(ctrls, list) or not ctrls or ctrls[0] != "passive":
        bad("controllers", ctrls, "a list of controller names, passive first")
    with in_file(src):
        s["speeds"] = _speeds(s["speeds"])
        for name, knobs in s["conditions"].items():
            if not isinstance(knobs, dict) or set(knobs) - set(_KNOBS):
                bad(f"conditions.{name}", knobs, "a table of payload and/or lag_time")
            Case(controller="passive", **knobs).check()
        mc = s["monte_carlo"]
        for key, typ in (("vehicles", int), ("seed", int), ("spread", float), ("keys", list),
                         ("speeds", (list, str))):
            if not isinstance(mc.get(key), typ) or isinstance(mc.get(key), bool):
                bad(f"monte_carlo.{key}", mc.get(key), f"a {typ}", "missing or of the wrong type")
        if not (0 < mc["vehicles"] <= 10_000 and 0 < mc["spread"] < 1):
            bad("monte_carlo", {"vehicles": mc["vehicles"], "spread": mc["spread"]},
                "1..10000 vehicles, 0 < spread < 1")
        for k in mc["keys"]:
            check_perturb_key("monte_carlo.keys", k)
        if len(set(mc["keys"])) != len(mc["keys"]):
            bad("monte_carlo.keys", mc["keys"], "each key once")
        s["mc_speeds"] = _speeds(mc["speeds"])
        spot = s["spot_checks"]
        if spot:
            s["spot_speed"] = _speeds([spot["speed"]])[0]
            if not set(spot["controllers"]) <= set(ctrls):
                bad("spot_checks.controllers", spot["controllers"], "controllers of the study")
    return s


def mc_factors(s: dict) -> list[tuple]:
    """The Monte Carlo vehicles: for vehicle i, ``((key, 1 + spread u), ...)`` with
    u ~ U(-1, 1) from ``numpy.random.default_rng([seed, i])`` (vehicle i is
    the same whatever the number of vehicles), rounded to 6 digits."""
    mc = s["monte_carlo"]
    out = []
    for i in range(mc["vehicles"]):
        u = np.random.default_rng([mc["seed"], i]).uniform(-1.0, 1.0, len(mc["keys"]))
        out.append(tuple(sorted((k, round(1.0 + mc["spread"] * float(x), 6))
                                for k, x in zip(mc["keys"], u))))
    return out


# ------------------------------------------------------------------ the cases
def _base(s: dict) -> dict:
    return {"model": s["plant"], "duration": float(s["duration"]), "seed": int(s["seed"]),
            "dt": float(s["dt"])}


def condition_cases(s: dict) -> dict:
    """``{(condition, controller, speed): Case}``."""
    from .run import Case
    return {(name, c, v): Case(**_base(s), controller=c, speed_kmh=v, **knobs)
            for name, knobs in s["conditions"].items() for v in s["speeds"]
            for c in s["controllers"]}


def monte_carlo_cases(s: dict) -> dict:
    """``{(vehicle index, controller, speed): Case}``."""
    from .run import Case
    return {(i, c, v): Case(**_base(s), controller=c, speed_kmh=v, perturb=f)
            for i, f in enumerate(mc_factors(s)) for v in s["mc_speeds"]
            for c in s["controllers"]}


def spot_cases(s: dict) -> dict:
    """``{controller: Case}`` on the spot-check plant, nominal vehicle."""
    from .run import Case
    spot = s["spot_checks"]
    if not spot:
        return {}
    return {c: Case(**{**_base(s), "model": spot.get("plant", "detailed")}, controller=c,
                    speed_kmh=s["spot_speed"]) for c in spot["controllers"]}


def study_cases(s: dict) -> list:
    """Every case, the Monte Carlo grouped by vehicle (a worker then reuses
    the linear plant of one vehicle and speed for every controller)."""
    cases = [*condition_cases(s).values(), *monte_carlo_cases(s).values(),
             *spot_cases(s).values()]
    return list(dict.fromkeys(c.resolved() for c in cases))


# ------------------------------------------------------------------ linear stability
#: plants whose linearisation is the detailed-linear plant
_DETAILED = ("detailed", "detailed-linear")


def detailed_linear_loop(params, speed: float, label: str = ""):
    """The linearised detailed plant of a vehicle at ``speed`` [m/s]
    (:func:`saps.detailed.linear_plant.linear_plant`, the plant the
    ``detailed-linear`` runs step) in the form
    :func:`saps.linear_controller.closed_loop_matrix` takes a design model:
    the 4 wheelset forces ``u`` shared by their dampers as the step object
    shares them (``f = S_h u``), so ``B = B_f S_h``, and the 7 accelerometers
    with their feedthrough from the held force, ``Ys = C_s x + D_s S_h u``."""
    from .damper import SemiActiveDampers
    from .detailed.linear_plant import linear_plant
    from .hinf import PlantVariant
    from .linear_controller import N_INPUTS
    lp = linear_plant(params, speed)
    d = SemiActiveDampers.from_params(params, step=1e-3)          # (only its sharing)
    Sh = np.column_stack([d.share_reference(e) for e in np.eye(N_INPUTS)])
    so = lp.rows("sensor")
    return PlantVariant("detailed-linear", lp.A, lp.Bu @ Sh, lp.C[so], lp.Du[so] @ Sh, label)


def keys_acting_on(params, keys, design_model: str, spread: float) -> dict:
    """Which of the Monte Carlo ``keys`` change the reduced ``design_model``
    with SAPS fitted (its loop matrices A, B, Cs, Ds) when scaled by
    ``1 - spread`` or ``1 + spread``: ``{"acting": [...], "not_acting": [...]}``.
    A key the reduced model does not read (a converter, wheelset or creep
    value, the primary damping SAPS replaces) leaves its check unchanged."""
    from .reduced import build_reduced
    from .uncertainty import perturb
    m0 = build_reduced(params, design_model, semi_active=True)
    out = {"acting": [], "not_acting": []}
    for k in keys:
        moved = False
        for f in (1 - spread, 1 + spread):
            m = build_reduced(perturb(params, {k: f}), design_model, semi_active=True)
            moved |= any(not np.array_equal(getattr(m, a), getattr(m0, a))
                         for a in ("A", "B", "Cs", "Ds"))
        out["acting" if moved else "not_acting"].append(k)
    return out


def linear_stability(s: dict, params, h: float | None = None) -> dict:
    """The linear closed-loop check of every ``hinf`` controller of the study on
    every vehicle of the study (each condition, each Monte Carlo vehicle), with
    that vehicle's T_r (:func:`saps.linear_controller.spectral_radius`, the
    sampled loop with the Eq. 3 lag, no clipping), on two plants:

    * its reduced design model (7-DOF-Coupling) of each vehicle: the check
      every design passes on its nominal model, repeated; speed-independent;
      the Monte Carlo keys it does not read do not change it
      (:func:`keys_acting_on`, in ``keys``);
    * when the study runs the detailed plant (``detailed-linear`` or
      ``detailed``), its linearisation at each case's speed
      (:func:`detailed_linear_loop`: conditions at the study speeds, Monte
      Carlo vehicles at the Monte Carlo speeds), which reads every value
      the runs read.

    Returns ``{"rows": [{controller, model, speed_kmh, vehicle, T_r,
    spectral_radius, stable}], "keys": {reduced model: {"acting",
    "not_acting"}}}`` (``speed_kmh`` None for the reduced model)."""
    from .controllers import resolve
    from .linear_controller import spectral_radius
    from .reduced import build_reduced
    from .run import Case, design_controller
    h = float(s["dt"]) if h is None else h
    mc = s["monte_carlo"]
    vehicles = [(f"condition {name}", Case(controller="passive", **knobs), s["speeds"])
                for name, knobs in s["conditions"].items()]
    vehicles += [(f"Monte Carlo vehicle {i}", Case(controller="passive", perturb=f),
                  s["mc_speeds"]) for i, f in enumerate(mc_factors(s))]
    detailed = s["plant"] in _DETAILED
    rows, keys = [], {}
    for c in s["controllers"][1:]:
        spec = resolve(c)
        if spec is None or spec.kind != "hinf":
            continue
        design = design_controller(Case(controller=c, dt=h).resolved().check(), params)
        ctrl = design.discrete(h)
        kind = design.model.kind
        if kind not in keys:
            keys[kind] = keys_acting_on(params, mc["keys"], kind, mc["spread"])
        for label, case, speeds in vehicles:
            p = case.plant_vehicle(params)
            T = p.semi_active_damper.time_constant
            model = build_reduced(p, kind, semi_active=True)
            checks = [(kind, None, model)]
            if detailed:               # (linear_plant caches each vehicle and speed)
                checks += [("detailed-linear", v, detailed_linear_loop(p, v / 3.6))
                           for v in speeds]
            for name, v, m in checks:
                r = spectral_radius(m, ctrl, T)
                rows.append({"controller": c, "model": name, "speed_kmh": v, "vehicle": label,
                             "T_r": T, "spectral_radius": r,
                             "stable": bool(np.isfinite(r) and r < 1.0)})
    return {"rows": rows, "keys": keys}


# ------------------------------------------------------------------ running
def run_study(out, cfg: dict | None = None, *, vehicle=None, jobs=None, scheduler=None,
              progress: bool = True) -> dict:
    """Run (or resume) the study into ``out/store``, then the linear stability
    checks into ``out/stability.json`` and the description, with the wall
    time of this invocation added to the earlier ones, into
    ``out/robustness.json``."""
    from .io import atomic_write_json
    from .params import load_vehicle
    from .run import vehicle_digest
    from .sweep import run_sweep
    t0 = time.perf_counter()
    out = Path(out)
    cfg = cfg or load_config()
    s = settings(cfg)
    params = load_vehicle(vehicle)
    cases = study_cases(s)
    summary = run_sweep(cases, out / "store", vehicle=vehicle, jobs=jobs, scheduler=scheduler,
                        progress=progress, description={"study": "robustness",
                                                        "plant": s["plant"]})
    stab = linear_stability(s, params)
    atomic_write_json(out / "stability.json", {**stab, "vehicle_digest": vehicle_digest(params)})
    meta_file = out / "robustness.json"
    old = json.loads(meta_file.read_text()) if meta_file.exists() else {}
    wall = time.perf_counter() - t0
    runs = [*old.get("invocations", []),
            {"wall_time_s": wall, "cases_run": summary.ok, "cases_failed": summary.failed,
             "cases_skipped": summary.skipped, "jobs": jobs}]
    meta = {"config": {k: v for k, v in cfg.items() if not k.startswith("_")},
            "config_file": cfg.get("_source"), "vehicle": params.source,
            "vehicle_digest": vehicle_digest(params), "n_cases": len(cases),
            "invocations": runs, "wall_time_s": sum(r["wall_time_s"] for r in runs)}
    atomic_write_json(meta_file, meta)
    return {"sweep": summary, "n_cases": len(cases), "wall_time_s": wall, "meta": meta}


# ------------------------------------------------------------------ reading back
def _lookup(store, digest, case):
    """``(state, record)``: ``("ok", rec)``, ``("failed", rec)`` or ``(None, None)``."""
    from .sweep import stored
    return stored(store, digest, case)


def _diverged(rec) -> bool:
    err = (rec or {}).get("error") or {}
    return err.get("type") == "SimulationError" and "diverged" in str(err.get("message"))


def _nmvz(rec, pos):
    return None if rec is None else rec["metrics"]["nmvz"][pos]


def collect(store, digest, s: dict) -> dict:
    """N_MVz of every stored case: ``cond[(name, ctrl, v)][pos]``,
    ``mc[(i, ctrl, v)][pos]``, ``spot[ctrl]`` (record); the cases whose closed
    loop diverged (:meth:`saps.run.Result.check_finite`) in
    ``diverged[kind]`` (a set of keys), the other failed and the missing ones
    counted in ``failed`` and ``missing``."""
    res = {"cond": {}, "mc": {}, "spot": {}, "missing": 0, "failed": 0,
           "diverged": {"cond": set(), "mc": set()}}
    for kind, cases in (("cond", condition_cases(s)), ("mc", monte_carlo_cases(s))):
        for key, case in cases.items():
            state, rec = _lookup(store, digest, case)
            if state == "failed":
                if _diverged(rec):
                    res["diverged"][kind].add(key)
                else:
                    res["failed"] += 1
                continue
            if rec is None:
                res["missing"] += 1
                continue
            res[kind][key] = {p: _nmvz(rec, p) for p in POSITIONS}
            res[kind][key]["peak"] = (rec.get("dampers") or {}).get("max_force_overall_n")
    for c, case in spot_cases(s).items():
        state, rec = _lookup(store, digest, case)
        res["spot"][c] = rec if state == "ok" else None
        res["missing"] += state is None
        res["failed"] += state == "failed"
    return res


def mc_statistics(res: dict, s: dict, controller: str, speed: float, pos: str) -> dict | None:
    """Over the Monte Carlo vehicles: N_MVz mean, P5, P95, worst, and the ratio
    to the passive vehicle of the same vehicle (mean, P95, worst)."""
    found, ratios = [], []
    for i in range(s["monte_carlo"]["vehicles"]):
        r, r0 = res["mc"].get((i, controller, speed)), res["mc"].get((i, "passive", speed))
        if r is None:
            continue
        found.append((r[pos], i))
        if r0 is not None:
            ratios.append(r[pos] / r0[pos])
    diverged = sum((i, controller, speed) in res["diverged"]["mc"]
                   for i in range(s["monte_carlo"]["vehicles"]))
    if not found:
        return None if not diverged else {"n": 0, "diverged": diverged}
    v = np.array([x for x, _ in found])
    q = np.asarray(ratios) if ratios else np.array([np.nan])
    return {"n": len(v), "diverged": diverged,
            "mean": float(v.mean()), "p5": float(np.percentile(v, 5)),
            "p95": float(np.percentile(v, 95)), "worst": float(v.max()),
            "worst_vehicle": max(found)[1],
            "ratio_mean": float(np.mean(q)), "ratio_p95": float(np.percentile(q, 95)),
            "ratio_worst": float(np.max(q))}


def worst_case(res: dict, s: dict, controller: str, pos: str) -> tuple | None:
    """The largest N_MVz of a controller over every condition, speed and Monte
    Carlo vehicle: ``(value, where)``; ``(inf, where)`` if a run diverged
    (the first such case)."""
    where = {"cond": lambda k: f"{k[0]}, {k[2]:g} km/h",
             "mc": lambda k: f"Monte Carlo vehicle {k[0]}, {k[2]:g} km/h"}
    for kind in ("cond", "mc"):
        bad = sorted(k for k in res["diverged"][kind] if k[1] == controller)
        if bad:
            n = sum(k[1] == controller for kd in ("cond", "mc") for k in res["diverged"][kd])
            return math.inf, f"diverged in {n} case(s), e.g. {where[kind](bad[0])}"
    cands = [(r[pos], where[kind](k)) for kind in ("cond", "mc")
             for k, r in res[kind].items() if k[1] == controller]
    return max(cands) if cands else None


# ------------------------------------------------------------------ the report section
def _pm(st, key="mean"):
    return "–" if st is None or not st["n"] else f"{st[key]:.3f}"


def _band(st):
    return "–" if st is None or not st["n"] else f"{st['p5']:.3f}–{st['p95']:.3f}"


def _worst(st):
    if st is None:
        return "–"
    return "diverged" if st["diverged"] else _pm(st, "worst")


def _pct(x):
    return "–" if x is None or not math.isfinite(x) else f"{100 * (x - 1):+.0f} %"


def robustness_section(rep, run_dir, params, cfg: dict | None = None):
    """The "Beyond the paper: robustness" section from a study folder
    (``out`` of :func:`run_study`): what was run, the Monte Carlo table, the
    conditions, the worst cases, the linear stability of H-infinity, the
    spot checks on the nonlinear plant, and one Fig. 15-style plot per
    controller."""
    from .plots import plot_robustness
    from .run import vehicle_digest
    from .store import ResultStore
    run_dir = Path(run_dir)
    meta = json.loads((run_dir / "robustness.json").read_text(encoding="utf-8"))
    cfg = cfg or meta["config"]
    s = settings(cfg)
    digest = vehicle_digest(params)
    if digest != meta["vehicle_digest"]:
        raise SapsInputError("the study was run on another vehicle", source=str(run_dir),
                             key="vehicle_digest", value=meta["vehicle_digest"],
                             allowed=f"{digest} ({params.source})")
    store = ResultStore(run_dir / "store", create=False)
    res = collect(store, digest, s)
    mc, ctrls = s["monte_carlo"], s["controllers"]
    sa = params.semi_active_damper
    spot = s["spot_checks"].get("plant", "detailed")
    rep.section(cfg.get("title", "Beyond the paper: robustness"))
    rep.paragraph(
        f"Plant: {s['plant']} ({_PLANT_TEXT.get(s['plant'], 'a registered plant')}) for "
        "every condition and Monte Carlo vehicle"
        + (f"; spot checks on the {spot} plant ({_PLANT_TEXT.get(spot, 'a registered plant')}) "
           f"at {s['spot_speed']:g} km/h. " if s["spot_checks"] else " (no spot checks). ")
        + f"Every controller designed on the nominal vehicle ({params.source}); only the plant "
        f"gets the changed vehicle. {s['duration']:g} s per case after the lead-in, track seed "
        f"{s['seed']} (the same track for every vehicle: the spread is the vehicles'). "
        f"Wall time of the study: {meta['wall_time_s']:.0f} s over "
        f"{len(meta['invocations'])} invocation(s) (the cases and the linear stability checks; "
        f"the report is not counted), {meta['n_cases']} cases.")
    rep.paragraph(
        f"Conditions at {', '.join(f'{v:g}' for v in s['speeds'])} km/h: "
        + "; ".join(f"{n} ({', '.join(f'{k} {v:g}' for k, v in kn.items()) or 'vehicle file'})"
                    for n, kn in s["conditions"].items())
        + f". Tare (payload 0) is the vehicle file itself, and so is T_r = "
          f"{1e3 * sa.time_constant:g} ms (the file's T_r): both are the nominal row. "
          f"Monte Carlo: {mc['vehicles']} vehicles at {', '.join(f'{v:g}' for v in s['mc_speeds'])} "
          f"km/h, each of the {len(mc['keys'])} values {', '.join(mc['keys'])} times "
          f"1 + {mc['spread']:g} u, u uniform in [-1, 1], seed {mc['seed']} "
          f"(saps.robustness.mc_factors). Statistics: mean, 5-95 % band "
          f"(numpy.percentile, linear) and the worst (largest) N_MVz over the vehicles; "
          f"'vs passive' is the ratio to the passive run of the same vehicle.")
    if res["missing"] or res["failed"]:
        rep.paragraph(f"PARTIAL: {res['missing']} case(s) of the study are not in the store "
                      f"and {res['failed']} failed for another reason than a divergence; "
                      "rerun the study command to complete it.")
    n_div = {c: sum(k[1] == c for kd in ("cond", "mc") for k in res["diverged"][kd])
             for c in ctrls}
    if any(n_div.values()):
        rep.paragraph(
            "Diverged runs (the car-body floor acceleration passed 10 g: an unstable closed "
            f"loop on the {s['plant']} plant; left out of every mean and band and counted "
            "as the worst case): " + ", ".join(f"{c} {n}" for c, n in n_div.items() if n) + ".")
    for v in s["mc_speeds"]:
        rows = []
        for c in ctrls:
            st = {p: mc_statistics(res, s, c, v, p) for p in POSITIONS}
            rows.append([c] + [x for p in POSITIONS for x in (
                _pm(st[p]), _band(st[p]), _worst(st[p]),
                "–" if c == "passive" or st[p] is None or not st[p]["n"] else
                f"{_pct(st[p]['ratio_mean'])} / {_pct(st[p]['ratio_worst'])}")]
                + [str(st["centre"]["n"]) if st["centre"] else "0",
                   str(st["centre"]["diverged"]) if st["centre"] else "0"])
        rep.table(["controller", "front mean", "front 5-95 %", "front worst",
                   "front vs passive mean / worst", "centre mean", "centre 5-95 %",
                   "centre worst", "centre vs passive mean / worst", "vehicles",
                   "diverged"], rows,
                  f"Monte Carlo of {mc['vehicles']} vehicles, N_MVz at {v:g} km/h ({s['plant']}); "
                  "mean and band over the vehicles whose run did not diverge")
    # conditions at the Monte Carlo speeds
    for v in s["mc_speeds"]:
        if v not in s["speeds"]:
            continue
        rows = []
        for c in ctrls:
            row = [c]
            for name in s["conditions"]:
                r, r0 = res["cond"].get((name, c, v)), res["cond"].get((name, "passive", v))
                if (name, c, v) in res["diverged"]["cond"]:
                    row.append("diverged")
                    continue
                row += ["–" if r is None else f"{r['front']:.3f} / {r['centre']:.3f}"
                        + ("" if c == "passive" or r0 is None else
                           f" ({_pct(r['front'] / r0['front'])} / {_pct(r['centre'] / r0['centre'])})")]
            rows.append(row)
        rep.table(["controller", *s["conditions"]], rows,
                  f"N_MVz front / centre at {v:g} km/h by condition (change vs passive in the "
                  "same condition)")
    rows = []
    for c in ctrls:
        row = [c]
        for p in POSITIONS:
            w = worst_case(res, s, c, p)
            row += ["–", "–"] if w is None else [
                "diverged" if math.isinf(w[0]) else f"{w[0]:.3f}", w[1]]
        rows.append(row)
    rep.table(["controller", "worst front", "where", "worst centre", "where"], rows,
              "Worst case of each controller over every condition, speed and Monte Carlo vehicle",
              left_columns=1)
    _stability_part(rep, run_dir)
    _spot_part(rep, res, s)
    for c in ctrls:
        rep.figure(plot_robustness(c, s, res, mc_statistics),
                   f"Fig. 15-style: N_MVz of {c} over speed, by condition, with the Monte Carlo "
                   f"mean and 5-95 % band ({s['plant']} plant)")


#: what the report says a plant is
_PLANT_TEXT = {"detailed-linear": "the detailed model linearised at its static equilibrium at "
                                  "each speed, docs/linear_plant.md",
               "detailed": "the nonlinear detailed Exudyn model",
               "coupling": "the 7-DOF-Coupling model", "classic": "the 7-DOF-Classic model"}
#: how the report names the models of the linear checks
_MODEL_NAMES = {"coupling": "7-DOF-Coupling", "classic": "7-DOF-Classic",
                "detailed-linear": "detailed-linear"}


def _stability_part(rep, run_dir):
    f = Path(run_dir) / "stability.json"
    if not f.exists():
        rep.paragraph("No linear stability checks stored (stability.json missing).")
        return
    stored = json.loads(f.read_text(encoding="utf-8"))
    rows = stored["rows"]
    if not rows:
        rep.paragraph("No H-infinity controller in the study: no linear stability checks.")
        return
    by = {}
    for r in rows:             # (a study stored before the detailed check: the reduced model)
        by.setdefault((r["controller"], r.get("model", "coupling")), []).append(r)
    table = []
    for (c, model), rs in by.items():
        worst = max(rs, key=lambda r: r["spectral_radius"])
        speeds = sorted({r["speed_kmh"] for r in rs if r.get("speed_kmh") is not None})
        table.append([c, _MODEL_NAMES.get(model, model),
                      ", ".join(f"{v:g}" for v in speeds) or "(speed-independent)",
                      len({r["vehicle"] for r in rs}), len(rs), sum(not r["stable"] for r in rs),
                      f"{worst['spectral_radius']:.6f}",
                      f"{worst['vehicle']}{_at(worst)}, T_r {1e3 * worst['T_r']:g} ms"])
    rep.table(["controller", "model", "km/h", "vehicles", "loops", "unstable",
               "largest spectral radius", "where"], table,
              "Linear closed-loop stability of the H-infinity controllers on every study vehicle "
              "with its T_r (sampled loop, Eq. 3 lag, no clipping; < 1 = stable)",
              left_columns=3)
    for model, k in stored.get("keys", {}).items():
        name = _MODEL_NAMES.get(model, model)
        rep.paragraph(
            f"The {name} check follows each vehicle's payload and T_r and {len(k['acting'])} "
            f"of the {len(k['acting']) + len(k['not_acting'])} Monte Carlo values "
            f"({', '.join(k['acting']) or 'none'}); the other {len(k['not_acting'])} "
            f"({', '.join(k['not_acting']) or 'none'}) do not act on that model, so it covers "
            "the Monte Carlo scatter of the former only."
            + (" The detailed-linear check is on the plant the cases ran on, linearised at each "
               "case's speed: it reads every value the runs read."
               if any(r.get("model") == "detailed-linear" for r in rows) else ""))
    bad = [r for r in rows if not r["stable"]]
    rep.paragraph("Unstable linear loops: none." if not bad else
                  f"Unstable linear loops: {len(bad)} (bounded in the runs, where they are, only "
                  "by the semi-active clipping): " + "; ".join(_where(r) for r in bad[:20])
                  + ("; ..." if len(bad) > 20 else ""))


def _at(r) -> str:
    """``, V km/h`` of a stability row at a speed (none for the reduced model's)."""
    return f", {r['speed_kmh']:g} km/h" if r.get("speed_kmh") is not None else ""


def _where(r) -> str:
    model = r.get("model", "coupling")
    return (f"{r['controller']} on {r['vehicle']} ({_MODEL_NAMES.get(model, model)}{_at(r)}, "
            f"radius {r['spectral_radius']:.6f})")


def _spot_part(rep, res, s):
    if not res["spot"]:
        return
    v = s["spot_speed"]
    rows = []
    for c, rec in res["spot"].items():
        lin = res["cond"].get(("nominal", c, v))
        rows.append([c] + [x for p in POSITIONS for x in (
            "–" if rec is None else f"{rec['metrics']['nmvz'][p]:.3f}",
            "–" if lin is None else f"{lin[p]:.3f}")])
    spot = s["spot_checks"].get("plant", "detailed")
    rep.table(["controller", f"front, {spot}", f"front, {s['plant']}", f"centre, {spot}",
               f"centre, {s['plant']}"], rows,
              f"Spot checks: N_MVz of the nominal vehicle at {v:g} km/h on the {spot} plant "
              f"beside the {s['plant']} plant")


def study_gaps(run_dir, vehicle=None) -> dict:
    """``{"missing", "failed", "diverged"}`` case counts of a study folder (a
    diverged run is a result of the study, the others are gaps)."""
    from .params import load_vehicle
    from .run import vehicle_digest
    from .store import ResultStore
    params = load_vehicle(vehicle)
    meta = json.loads((Path(run_dir) / "robustness.json").read_text(encoding="utf-8"))
    res = collect(ResultStore(Path(run_dir) / "store", create=False), vehicle_digest(params),
                  settings(meta["config"]))
    return {"missing": res["missing"], "failed": res["failed"],
            "diverged": sum(len(v) for v in res["diverged"].values())}


def build_study_report(run_dir, out, vehicle=None):
    """The study's own report (HTML and PDF beside it) from its folder."""
    import warnings

    import matplotlib
    matplotlib.use("Agg")
    from .params import load_vehicle
    from .report import HtmlReport
    params = load_vehicle(vehicle)
    rep = HtmlReport("saps: robustness of the SAPS controllers (issue 14)",
                     f"vehicle {params.source}")
    robustness_section(rep, run_dir, params)
    out = Path(out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep.write(out)
        rep.write_pdf(out.with_suffix(".pdf"))
    return out
