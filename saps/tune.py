"""Tuning of the LQG weights by the paper's own procedure (§4, §5.1).

1. One at a time: each weight of the preset's structure alone, scanned on a
   log grid around the paper's value (R fixed).
2. Combine: start from the one-at-a-time optima and refine by coordinate
   descent (each weight x/÷ sqrt(10), x/÷ 10 or 0, then x/÷ 2), keeping the
   structure (Q1: car-body weights only).  Q2 is built from Q1 as Eq. 20
   builds it: the Q1 result plus the bogie weights, each scanned on top of
   Q1 and kept at the largest value that costs at most 2 % more than Q1 on
   the tuning plant (see :meth:`Tuner._bogie_weight`), then the car-body
   weights refined again with the bogie weights in place.
3. The paper's own weights (Q1 or Q2 of Eqs. 19-20) are evaluated on the
   same plant; where they cost less than the result of 1-2 (a local optimum
   of the coordinate descent), the car-body weights are refined from them
   and the better of the two is the result.  The tuned preset is therefore
   never worse than the paper's weights on the tuning plant.

Objective: mean over track seeds of the N_MVz ratio to the passive vehicle
at the car-body front and centre, at the tuning speed (230 km/h), with the
peak semi-active damper force kept below ``force_limit`` (5 kN, §5.1) by a
penalty.  The function evaluations are closed-loop runs on the tuning
plant through the one run path (:func:`saps.run.simulate_case`, a
:class:`saps.run.Case` per weight set and seed): a reduced model (it is
then also the design model) or the detailed Exudyn model (the controller
designed on ``design_model``), which is what issue 5 asks of the tuned
presets: re-tuned on the detailed plant if that helps.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from .control import PAPER_PRESETS, ControllerDesignError
from .errors import SapsInputError
from .params import VehicleParams
from .run import Case, damper_statistics, design_controller, evaluate, simulate_case

STRUCTURES = {"Q1": ("cz", "ctheta", "q"), "Q2": ("cz", "ctheta", "q", "tz", "ttheta")}
GRID = 10.0 ** np.arange(-2.0, 2.01, 0.5)        # x paper value, one-at-a-time scan
FORCE_LIMIT = 5000.0                             # N, peak damper force (§5.1)


@dataclass
class TuneSettings:
    preset: str = "Q2"
    model: str = "coupling"                      # tuning plant: coupling, classic, detailed
    design_model: str | None = None              # default: the plant if reduced, else coupling
    speed: float = 230 / 3.6                     # where the objective is evaluated
    design_speed: float = 230 / 3.6              # Kalman noise model; gains fixed over speed
    seeds: tuple = (1, 2, 3)
    duration: float = 30.0
    force_limit: float = FORCE_LIMIT
    passes: int = 2
    q2_tolerance: float = 0.02                   # see Tuner._bogie_weight


@dataclass
class Evaluation:
    weights: dict
    cost: float
    ratio_front: float
    ratio_centre: float
    peak_force: float
    feasible: bool
    note: str = ""

    def to_json(self):
        def num(x):                 # an infeasible design has cost inf: JSON has no inf
            return float(x) if np.isfinite(x) else None
        return {"weights": self.weights, "cost": num(self.cost), "ratio_front": num(self.ratio_front),
                "ratio_centre": num(self.ratio_centre), "peak_force_n": num(self.peak_force),
                "feasible": self.feasible, "note": self.note}


@dataclass
class Tuner:
    """The paper's tuning procedure on a plant of the run registry
    (:func:`saps.run.register_plant`: the reduced models, the detailed one,
    or any plant callable registered under a name).  Subclasses tune other
    controller kinds by overriding :meth:`_case` and :meth:`_centre`
    (:func:`tune_parameters`)."""

    params: VehicleParams
    settings: TuneSettings
    log: list = field(default_factory=list)
    _cache: dict = field(default_factory=dict)
    _passive: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.settings.preset not in STRUCTURES:
            raise SapsInputError("unknown tuning preset", key="preset", value=self.settings.preset,
                                 allowed=", ".join(STRUCTURES))
        from .run import plant_names
        if self.settings.model not in plant_names():
            raise SapsInputError("unknown tuning plant", key="model", value=self.settings.model,
                                 allowed=", ".join(plant_names()))
        dm = self.settings.design_model
        if dm is None:
            dm = self.settings.model if self.settings.model in ("coupling", "classic") else "coupling"
        if dm not in ("coupling", "classic"):
            raise SapsInputError("unknown design model", key="design_model", value=dm,
                                 allowed="coupling, classic")
        self.design_model = dm

    def _case(self, seed, weights=None) -> Case:
        s = self.settings
        ctrl = {} if weights is None else {"controller": "custom", "weights": weights,
                                           "design_model": self.design_model}
        return Case(model=s.model, speed_kmh=s.speed * 3.6, duration=s.duration, seed=seed,
                    design_speed_kmh=s.design_speed * 3.6, **ctrl)

    def _centre(self, name: str) -> float:
        """Where a tuned value restarts from once it was dropped (the paper's Q2)."""
        return PAPER_PRESETS["Q2"][name]

    def _design(self, weights: dict):
        """The trial's controller (raises ControllerDesignError); subclasses
        that design outside the registry override it (:func:`saps.schedule.tune_at_speed`)."""
        return design_controller(self._case(self.settings.seeds[0], weights), self.params)

    def _simulate(self, seed, weights=None):
        ctrl = None if weights is None else self._design(weights)
        return simulate_case(self._case(seed, weights), self.params, controller=ctrl)[0]

    def passive(self, seed):
        if seed not in self._passive:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._passive[seed] = evaluate(self._simulate(seed))["nmvz"]
        return self._passive[seed]

    def evaluate(self, weights: dict, step: str) -> Evaluation:
        key = tuple(sorted((k, float(v)) for k, v in weights.items() if v > 0))
        if key in self._cache:
            ev = self._cache[key]
        else:
            ev = self._evaluate(dict(key))
            self._cache[key] = ev
        self.log.append({"step": step, **ev.to_json()})
        return ev

    def _evaluate(self, weights: dict) -> Evaluation:
        s = self.settings
        if not weights:
            return Evaluation({}, 1.0, 1.0, 1.0, 0.0, True, "passive")
        try:
            self._design(weights)
        except ControllerDesignError as exc:
            return Evaluation(weights, np.inf, np.nan, np.nan, np.nan, False, str(exc))
        rf, rc, peak = [], [], 0.0
        for seed in s.seeds:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = self._simulate(seed, weights)
                nm = evaluate(res)["nmvz"]
            ref = self.passive(seed)
            rf.append(nm["front"] / ref["front"])
            rc.append(nm["centre"] / ref["centre"])
            peak = max(peak, damper_statistics(res, self.params)["max_force_overall_n"])
        ratio_f, ratio_c = float(np.mean(rf)), float(np.mean(rc))
        cost = 0.5 * (ratio_f + ratio_c)
        feasible = peak <= s.force_limit
        if not feasible:
            cost += 10.0 * (peak / s.force_limit - 1.0)
        return Evaluation(weights, float(cost), ratio_f, ratio_c, float(peak), feasible)

    def _scan(self, base: dict, name: str, centre: float, step: str) -> float:
        """One weight on top of ``base`` over the log grid; its best value
        (0 when no grid value improves on ``base``)."""
        ref = self.evaluate(base, step + " (start)")
        trials = [self.evaluate({**base, name: centre * g}, f"{step} {name}") for g in GRID]
        best = min(trials, key=lambda e: e.cost)
        return best.weights.get(name, 0.0) if best.cost < ref.cost - 1e-4 else 0.0

    def _bogie_weight(self, base: dict, base_cost: float, name: str, centre: float) -> float:
        """Q2 keeps its structure: each bogie weight is added on top of Q1 at
        the largest grid value that costs at most ``q2_tolerance`` more than
        Q1 on the tuning plant.  On a plant that *is* the design model the
        bogie weights cannot pay off (the paper's case for Q2 is robustness to
        the model error of the real vehicle), so the best value would be 0."""
        trials = [self.evaluate({**base, name: centre * g}, f"on top of Q1 {name}") for g in GRID]
        ok = [e for e in trials if e.feasible and e.cost <= base_cost * (1 + self.settings.q2_tolerance)]
        return max((e.weights[name] for e in ok), default=centre * GRID[0])

    def _descent(self, current: dict, names, tag: str):
        best = self.evaluate(current, f"{tag} start")
        factors = [(0.1, 10**-0.5, 10**0.5, 10.0), (0.5, 2.0), (0.5, 2.0)]
        for p, fs in enumerate(factors[:self.settings.passes + 1]):
            improved = False
            for name in names:
                base = current.get(name, 0.0)
                options = [base * f for f in fs] + [0.0] if base > 0 else [
                    self._centre(name) * g for g in (0.1, 1.0, 10.0)]
                for val in options:
                    trial = {k: v for k, v in {**current, name: val}.items() if v > 0}
                    ev = self.evaluate(trial, f"{tag} pass {p + 1} {name}")
                    if ev.cost < best.cost - 1e-4:
                        best, current, improved = ev, trial, True
            if not improved and p > 0:
                break
        return current, best

    def run(self) -> dict:
        """Q1: the car-body weights one at a time, combined, then refined.
        Q2 (as Eq. 20 builds Q2 from Q1): the Q1 result plus the bogie
        weights, each scanned on top of it, combined, then all refined."""
        paper = PAPER_PRESETS["Q2"]
        single = {}
        for name in STRUCTURES["Q1"]:
            single[name] = self._scan({}, name, paper[name], "one-at-a-time")
        current = {k: v for k, v in single.items() if v > 0}
        current, best = self._descent(current, STRUCTURES["Q1"], "Q1 combine")
        if self.settings.preset == "Q2":
            q1, q1_cost = dict(current), best.cost
            for name in ("tz", "ttheta"):
                single[name] = self._bogie_weight(q1, q1_cost, name, paper[name])
            current = {**q1, **{k: single[k] for k in ("tz", "ttheta") if single[k] > 0}}
            current, best = self._descent(current, STRUCTURES["Q1"], "Q2 combine (car-body)")
        # the paper's own weights are a candidate too: the procedure can end in a local
        # optimum worse than them on the tuning plant; then refine from the paper's weights
        own = dict(PAPER_PRESETS[self.settings.preset])      # Eqs. 19-20: the structure's weights
        if self.evaluate(own, "paper's weights").cost < best.cost - 1e-4:
            alt, alt_best = self._descent(own, STRUCTURES["Q1"], "from the paper's weights")
            if alt_best.cost < best.cost:
                current, best = alt, alt_best
        return {"preset": self.settings.preset, "weights": dict(sorted(current.items())),
                "result": best.to_json(), "one_at_a_time": single, "steps": self.log,
                "settings": {"model": self.settings.model, "design_model": self.design_model,
                             "speed_kmh": self.settings.speed * 3.6,
                             "seeds": list(self.settings.seeds), "duration_s": self.settings.duration,
                             "force_limit_n": self.settings.force_limit, "R": 1e-4}}

    def check_speeds(self, weights: dict, speeds_kmh=(157, 200, 300)) -> list:
        """N_MVz ratios of the tuned weights at other speeds (the same seeds)."""
        out = []
        for v in speeds_kmh:
            t = Tuner(self.params, replace(self.settings, speed=v / 3.6))
            ev = t.evaluate(weights, f"check {v} km/h")
            out.append({"speed_kmh": v, **ev.to_json()})
        return out


def tune_parameters(params: VehicleParams, settings: TuneSettings, controller: str,
                    centres: dict, *, fixed: dict | None = None,
                    absent: dict | None = None) -> dict:
    """The paper's procedure for a controller kind with named scalar parameters.

    ``controller`` names the kind's preset whose parameters are tuned
    (:mod:`saps.controllers`, e.g. ``"skyhook"``); each trial is a
    :class:`saps.run.Case` of it with ``parameters`` = the trial values, so
    it runs on any registered plant (``settings.model``) and a refused design
    is an infeasible point.  ``centres`` are the tuned parameters and where
    their scans are centred; ``fixed`` parameters go with every trial and the
    result; a parameter left out of a trial (dropped, not yet scanned) takes
    its ``absent`` value (default 0: a gain switched off).

    1. each parameter alone on the log grid :data:`GRID` x centre;
    2. the one-at-a-time optima combined and refined by coordinate descent
       (x/÷ sqrt(10), 10 or 0, then x/÷ 2).

    Returns the ``saps tune`` result (``weights`` = the parameters, ``kind``).
    """
    from .controllers import resolve
    kind = resolve(controller).kind
    absent = {n: 0.0 for n in centres} if absent is None else absent
    fixed = dict(fixed or {})

    class _KindTuner(Tuner):
        def _case(self, seed, values=None):
            case = super()._case(seed)
            if values is None:
                return case
            return replace(case, controller=controller, design_model=self.design_model,
                           parameters={**fixed, **absent, **values})

        def _centre(self, name):
            return centres[name]

    tuner = _KindTuner(params, settings)
    single = {n: tuner._scan({}, n, c, "one-at-a-time") for n, c in centres.items()}
    current = {k: v for k, v in single.items() if v > 0} or dict(centres)
    current, best = tuner._descent(current, tuple(centres), f"{kind} combine")
    values = {n: float(current.get(n, absent[n])) for n in centres}
    return {"preset": controller, "kind": kind, "weights": {**values, **fixed},
            "result": best.to_json(), "one_at_a_time": single, "steps": tuner.log,
            "settings": {"model": settings.model, "design_model": tuner.design_model,
                         "speed_kmh": settings.speed * 3.6, "seeds": list(settings.seeds),
                         "duration_s": settings.duration, "force_limit_n": settings.force_limit}}


#: the controller kinds ``saps tune --controller`` tunes besides the LQG
#: weights (``module:function``, each ``f(params, settings) -> result``)
KIND_TUNERS = {"skyhook": "saps.skyhook:tune_skyhook", "hinf": "saps.hinf:tune_hinf"}


def tune_controller_kind(kind: str, params, settings: TuneSettings) -> dict:
    """The paper's procedure for a non-LQG kind (:data:`KIND_TUNERS`) on
    ``settings.model`` at ``settings.speed``; the ``saps tune`` result."""
    import importlib
    if kind not in KIND_TUNERS:
        raise SapsInputError("no tuner for this controller kind", key="controller", value=kind,
                             allowed="lqg, " + ", ".join(KIND_TUNERS))
    module, func = KIND_TUNERS[kind].split(":")
    return getattr(importlib.import_module(module), func)(params, settings)
