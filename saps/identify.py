r"""Model updating: fit vehicle-file values to measured modes and resonance speeds.

::

    vehicle file ──► VehicleParams ──┐      targets file (TOML) ──► Targets
                                     ▼                    │ modes, resonance speeds,
       free keys u = ln(v / v0) ──► with_changes ──► build_detailed ──► linearize
             ▲                                            │             │
             │                          modes_of_linear ◄─┘  harmonic_response
             │                                │                    │
             │                  match targets to modes     local maximum over speed
             │                  (frequency + MAC + character)      │
             │                                ▼                    ▼
             └──── scipy.optimize.least_squares ◄──── residuals r(u)

The residuals are, per target mode ``t`` matched to the model mode ``m``,

.. math::

    r_f = w_t \frac{f_m - f_t}{f_t}, \qquad
    r_\zeta = w_{\zeta,t} \frac{\zeta_m - \zeta_t}{\zeta_t}, \qquad
    r_c = w_c\, w_t\, c(t, m),

and per resonance target ``r_v = w (v_\mathrm{peak} - v_t) / v_t``, where
``f = |lambda|/2 pi`` and ``zeta`` are those of :mod:`saps.detailed.linear`,
``c >= 0`` is the violation of the target's character constraints (sum of
the participation shortfalls/excesses, see :func:`character_violation`) and
``v_peak`` is the local maximum of the floor-acceleration amplitude of the
harmonic track response nearest the target speed.  ``least_squares``
(trust-region reflective, with the bounds of the targets file) minimises
``sum r^2`` over the scaled variables ``u = ln(v / v0)`` (``lo > 0``) or
``u = (v - v0) / (hi - lo)`` (``lo = 0``), with a forward-difference
Jacobian of step ``1e-3`` in ``u`` (0.1 % of the value): the model's modal
results carry a numerical noise of ~1e-8 relative (static equilibrium,
Exudyn's numerical linearisation) that spoils steps below ~1e-5, and the
forward difference's truncation error at 1e-3 is ~1e-3 of the derivative.

Mode matching (the same rule at every evaluation, so that ``r(u)`` is a
function of ``u`` alone, piecewise smooth where modes cross): the model's
oscillatory modes (damping ratio < 1) are assigned one-to-one to the
targets by the Hungarian algorithm (``scipy.optimize.linear_sum_assignment``)
on the cost

.. math::

    C(t, m) = \frac{|\ln(f_m/f_t)|}{\ln(1 + W)} + \left(1 - \mathrm{MAC}(\phi_m, \phi_t^0)\right)
              + c(t, m) \; [+\,10^3 \text{ if } |\ln(f_m/f_t)| > \ln(1 + W)],

``W`` the matching window (``fit.match_window``, 0.25), ``MAC`` the
mass-weighted modal assurance criterion
``|phi_a^H M phi_b|^2 / (phi_a^H M phi_a  phi_b^H M phi_b)`` and ``phi_t^0``
the shape of the mode matched to ``t`` in the start model (where the
assignment uses the frequency and character terms only).  The MAC term
follows a mode's shape through crossings and veerings, and tells apart
modes of equal participation (in-phase and opposite bogie motion); the
character term honours what the user said the mode is.  Within the
Jacobian, a difference step whose assignment differs from that at ``u``
is replaced by a step in the opposite direction.

At the solution, :func:`classify_values` says of each value whether the
targets identify it (with its uncertainty at the targets' tolerance
``fit.tolerance``), whether its bound decides it, or whether the targets
cannot fix it; :attr:`IdentifyResult.failures` says why a fit is not an
identification (not converged, a residual beyond the tolerance, a value not
identifiable).

Free keys are the float values of the vehicle file's ``[section] key``
entries (``saps.params.with_changes``).  Values that the car-body FE model
depends on (its geometry, mass and mount heights) are refused: every
evaluation would rebuild the FE modes (15-35 s and an ~80 MB cache entry).

Example
-------
>>> from saps.params import load_vehicle
>>> from saps.identify import format_result, identify, load_targets
>>> r = identify(load_vehicle(), load_targets("studies/identify_paper_modes.toml"),
...              ["bogie.pitch_inertia", "traction_link.stiffness"])   # doctest: +SKIP
>>> print(format_result(r))                                           # doctest: +SKIP
"""

from __future__ import annotations

import datetime
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .errors import SapsError, SapsInputError, SimulationError
from .params import VehicleParams, load_toml_model, vehicle_from_dict, with_changes

#: bogie groups whose dominance ``bogie_motion`` names
BOGIE_MOTIONS = ("bogie_bounce", "bogie_pitch", "bogie_longitudinal", "bogie_lateral")
#: ``bogie_motion``: the named group must also hold at least this share
MIN_DOMINANT_SHARE = 0.05
POSITIONS = ("front", "centre", "rear")
FD_STEP = 1e-3              # forward-difference step in the scaled variables
MISMATCH_COST = 1e3         # added to the matching cost outside the frequency window
DEAD_COLUMN = 1e-6          # |dr/du| below this: the key changes no target
AMBIGUOUS_COST = 0.1        # start match: a second mode this close in cost is noted
                            # (a degenerate pair, within 0.1 % in frequency, is not)

Finite = Annotated[float, Field(allow_inf_nan=False)]
Weight = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Share = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
SpeedKmh = Annotated[float, Field(ge=1.0, le=400.0, allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)


class ModeTarget(_Strict):
    """One measured mode: frequency and, optionally, damping and character."""

    frequency: Annotated[float, Field(gt=0, le=200.0, allow_inf_nan=False)]
    name: str = ""
    weight: Weight = 1.0
    damping_ratio: Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)] | None = None
    damping_weight: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.1
    min_participation: dict[str, Share] = {}
    max_participation: dict[str, Share] = {}
    bogie_motion: Literal[BOGIE_MOTIONS] | None = None
    bogie_phase: Literal["in_phase", "opposite"] | None = None

    @property
    def has_character(self) -> bool:
        return bool(self.min_participation or self.max_participation or self.bogie_motion
                    or self.bogie_phase)


class ResonanceTarget(_Strict):
    """A measured resonance speed: a local maximum of the floor response on
    a harmonic track (wavelength default ``track.slab_length``)."""

    speed_kmh: SpeedKmh
    name: str = ""
    position: Literal["front", "centre", "rear"] = "centre"
    weight: Weight = 1.0
    window_kmh: Annotated[list[SpeedKmh], Field(min_length=2, max_length=2)] | None = None
    wavelength: Annotated[float, Field(gt=0, le=1000.0, allow_inf_nan=False)] | None = None

    @property
    def window(self) -> tuple[float, float]:
        if self.window_kmh is not None:
            return float(self.window_kmh[0]), float(self.window_kmh[1])
        return max(1.0, 0.9 * self.speed_kmh), min(400.0, 1.1 * self.speed_kmh)


class FitSettings(_Strict):
    """How the model is evaluated and the fit is run."""

    speed_kmh: SpeedKmh = 230.0          # speed of the linearisation (creep damping f11/V)
    planar: bool = False                 # vertical-plane model: the same vertical modes, faster
    damped: bool = True                  # complex modes with all damping; False: K, M only
    match_window: Annotated[float, Field(gt=0, le=1.0, allow_inf_nan=False)] = 0.25
    character_weight: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 1.0
    max_evaluations: Annotated[int, Field(ge=5, le=5000)] = 300
    # the error a weight-1 residual may keep (1 % of a frequency or a speed), and the
    # standard deviation of the uncertainty figures (see classify_values)
    tolerance: Annotated[float, Field(gt=0, le=0.5, allow_inf_nan=False)] = 0.01


class Targets(_Strict):
    """A targets file (see ``docs/identify.md``)."""

    fit: FitSettings = FitSettings()
    mode: list[ModeTarget] = []
    resonance: list[ResonanceTarget] = []
    bounds: dict[str, Annotated[list[Finite], Field(min_length=2, max_length=2)]]
    source: str = "<memory>"
    digest: str = ""

    @field_validator("bounds", mode="before")
    @classmethod
    def _flatten(cls, value):
        """``[bounds] bogie.pitch_inertia = [..]`` (a TOML dotted key, i.e. a
        nested table) and ``"bogie.pitch_inertia" = [..]`` both give
        ``{"bogie.pitch_inertia": [..]}``."""
        if not isinstance(value, dict):
            return value
        flat = {}

        def walk(prefix, d):
            for k, v in d.items():
                key = f"{prefix}.{k}" if prefix else str(k)
                if isinstance(v, dict):
                    walk(key, v)
                else:
                    flat[key] = v
        walk("", value)
        return flat

    @model_validator(mode="after")
    def _checks(self):
        # per-entry checks here, where the entry's number is known (the 0-based dotted
        # key of the schema messages, which load_targets renders as mode[n])
        for i, m in enumerate(self.mode):
            for g, lo in m.min_participation.items():
                hi = m.max_participation.get(g)
                if hi is not None and hi < lo:
                    raise ValueError(f"@mode.{i}.max_participation.{g}@{hi!r}@>= "
                                     f"min_participation.{g} = {lo:g}")
        for i, r in enumerate(self.resonance):
            w = r.window_kmh
            if w is not None and not (w[0] < r.speed_kmh < w[1]):
                raise ValueError(f"@resonance.{i}.window_kmh@{w!r}@[LO, HI] with LO < "
                                 f"speed_kmh = {r.speed_kmh:g} < HI")
        for key, (lo, hi) in self.bounds.items():
            if not lo < hi:
                raise ValueError(f"@bounds.{key}@[{lo!r}, {hi!r}]@[LO, HI] with LO < HI")
            if lo < 0:
                raise ValueError(f"@bounds.{key}@[{lo!r}, {hi!r}]@LO >= 0 (vehicle values "
                                 "that may be negative cannot be fitted)")
        if not self.mode and not self.resonance:
            raise ValueError("@mode@[]@at least one [[mode]] or [[resonance]] target")
        return self


def load_targets(path: str | Path) -> Targets:
    """Read and validate a targets file; :class:`SapsInputError` names the
    file, key, value and what is allowed.  An entry of a list of tables is
    named as the file's reader counts it, from 1: ``mode[2].frequency (the
    2nd [[mode]] table)``, as in the messages of the fit."""
    try:
        return load_toml_model(Targets, Path(path), "targets file")
    except SapsInputError as exc:
        if getattr(exc, "_text", None) is None:
            raise
        def quoted(m):
            key, where = _entry_key(m[1])
            return f"key '{key}'" + (f" ({where})" if where else "")
        text = re.sub(r"key '([^']*)'", quoted, exc._text)
        key = _entry_key(exc.key)[0] if exc.key else None
        raise SapsInputError.preformatted(text, source=exc.source, key=key,
                                          value=exc.value) from None


def _entry_key(key: str) -> tuple[str, str | None]:
    """``("mode[2].frequency", "the 2nd [[mode]] table")`` for the schema
    key ``mode.1.frequency`` (pydantic's 0-based location); other keys as
    they are, with None."""
    m = re.match(r"^(mode|resonance)\.(\d+)(\..*)?$", key)
    if not m:
        return key, None
    i = int(m[2])
    return entry(m[1], i) + (m[3] or ""), table(m[1], i)


def entry(kind: str, i: int) -> str:
    """``mode[i + 1]``: the name of the 0-based entry ``i`` of a list of tables."""
    return f"{kind}[{i + 1}]"


def table(kind: str, i: int) -> str:
    """``the 2nd [[mode]] table`` for the 0-based entry 1."""
    n = i + 1
    suffix = "th" if 10 < n % 100 < 14 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"the {n}{suffix} [[{kind}]] table"


# ---------------------------------------------------------------- free keys
def float_keys(params: VehicleParams) -> list[str]:
    """Dotted keys ``section.key`` of every float value of a vehicle."""
    data = params.model_dump(exclude={"source", "digest"})
    return [f"{s}.{k}" for s, sec in data.items() if isinstance(sec, dict)
            for k, v in sec.items() if isinstance(v, float)]


def _value(params: VehicleParams, key: str) -> float:
    section, name = key.split(".")
    return float(getattr(getattr(params, section), name))


@dataclass(frozen=True)
class FreeValue:
    """One fitted value and its scaling ``u = ln(v/v0)`` or ``(v - v0)/(hi - lo)``."""

    key: str
    start: float
    lo: float
    hi: float

    @property
    def log(self) -> bool:
        return self.lo > 0

    def to_u(self, v):
        return np.log(v / self.start) if self.log else (v - self.start) / (self.hi - self.lo)

    def to_v(self, u, clip=True):
        v = self.start * np.exp(u) if self.log else self.start + u * (self.hi - self.lo)
        return float(min(max(v, self.lo), self.hi) if clip else v)   # rounding at the bounds

    @property
    def u_bounds(self):
        return float(self.to_u(self.lo)), float(self.to_u(self.hi))


def check_free(params: VehicleParams, targets: Targets, free) -> list[FreeValue]:
    """Validate the free keys against the vehicle and the targets' bounds."""
    src = targets.source
    free = list(free)
    allowed = float_keys(params)
    if not free:
        raise SapsInputError("no free keys given", key="free", value="",
                             allowed="comma list of vehicle-file values, e.g. "
                                     "bogie.pitch_inertia,primary.vertical_stiffness")
    dup = sorted({k for k in free if free.count(k) > 1})
    if dup:
        raise SapsInputError("free key given twice", key="free", value=dup[0])
    for key in list(targets.bounds) + free:
        if key not in allowed:
            where = "--free" if key in free else f"bounds.{key}"
            raise SapsInputError(f"not a float value of the vehicle file {params.source}",
                                 source=None if key in free else src, key=where, value=key,
                                 allowed=", ".join(allowed))
    n_res = sum(1 + (m.damping_ratio is not None) + m.has_character for m in targets.mode) \
        + len(targets.resonance)
    if len(free) > n_res:
        raise SapsInputError(f"{len(free)} free keys but only {n_res} target residuals",
                             key="free", value=",".join(free),
                             allowed=f"at most {n_res} keys (add targets to {src})")
    out = []
    for key in free:
        if key not in targets.bounds:
            raise SapsInputError("free key without bounds in the targets file", source=src,
                                 key=f"bounds.{key}", allowed=f"{key} = [LO, HI] under [bounds]")
        lo, hi = (float(x) for x in targets.bounds[key])
        v0 = _value(params, key)
        if not lo <= v0 <= hi:
            raise SapsInputError(f"start value {v0:g} from {params.source} is outside the "
                                 "bounds", source=src, key=f"bounds.{key}", value=[lo, hi],
                                 allowed=f"LO <= {v0:g} <= HI")
        for end in (lo, hi):
            try:
                with_changes(params, **{key: end})
            except SapsInputError as exc:
                raise SapsInputError(f"the vehicle is not valid at this bound: {exc}",
                                     source=src, key=f"bounds.{key}", value=[lo, hi]) from None
        out.append(FreeValue(key, v0, lo, hi))
    fe = _carbody_keys(params, {fv.key: fv.hi if fv.start != fv.hi else fv.lo for fv in out})
    if fe:
        every = _carbody_keys(params, {k: 1.01 * _value(params, k) + 1e-3 for k in allowed})
        raise SapsInputError("the car-body FE model depends on this value: every evaluation "
                             "would rebuild its modes (15-35 s, ~80 MB of cache)", key="free",
                             value=fe[0], allowed="float values other than " + ", ".join(every))
    return out


def _carbody_keys(params, trial: dict) -> list[str]:
    """The keys of ``trial`` (key -> another value) that change the car-body
    FE model (its cache key in :func:`saps.detailed.carbody.carbody_modes`)."""
    from .detailed.carbody import load_carbody_config
    from .detailed.carbody.modes import _vehicle_values
    cfg = load_carbody_config()
    base = _vehicle_values(params, cfg)
    out = []
    for key, value in trial.items():
        try:
            other = with_changes(params, **{key: value})
        except SapsInputError:          # not a valid vehicle there: not an FE question
            continue
        if _vehicle_values(other, cfg) != base:
            out.append(key)
    return out


# ---------------------------------------------------------------- character
def _bogie_phase(mode, groups, coords, group) -> float:
    """``2 Re(a b*) / (|a|^2 + |b|^2)`` of the two bogies' coordinates in
    ``group``: +1 in phase, -1 opposite, 0 one bogie only."""
    idx = [coords.index(c) for c in groups[group]]
    if len(idx) != 2:
        return 0.0
    a, b = mode.shape[idx[0]], mode.shape[idx[1]]
    den = abs(a) ** 2 + abs(b) ** 2
    return float(2 * np.real(a * np.conj(b)) / den) if den > 0 else 0.0


def character_violation(target: ModeTarget, mode, groups, coords) -> tuple[float, list[str]]:
    """Violation ``c >= 0`` of a target's character constraints by a mode, and
    the failed checks as text (empty: all met).

    ``c = sum max(0, s_min - s_g) + sum max(0, s_g - s_max)``
    ``+ max(0, max(s_other, 0.05) - s_wanted)`` (``bogie_motion``: the wanted
    bogie group has the largest share of the four bogie groups, and at least
    :data:`MIN_DOMINANT_SHARE`)
    ``+ max(0, -/+ rho)`` (``bogie_phase`` in phase / opposite, ``rho`` of
    :func:`_bogie_phase` in the wanted or the largest bogie group).
    """
    share = mode.participation
    c, fails = 0.0, []
    for g, lo in target.min_participation.items():
        if share[g] < lo:
            c += lo - share[g]
            fails.append(f"{g} {share[g]:.2f} < {lo:g}")
    for g, hi in target.max_participation.items():
        if share[g] > hi:
            c += share[g] - hi
            fails.append(f"{g} {share[g]:.2f} > {hi:g}")
    motion = target.bogie_motion
    if motion is not None:
        other = max((g for g in BOGIE_MOTIONS if g != motion), key=lambda g: share[g])
        need = max(share[other], MIN_DOMINANT_SHARE)
        if share[motion] < need:
            c += need - share[motion]
            fails.append(f"{motion} {share[motion]:.2f} < " + (
                f"{other} {share[other]:.2f}" if share[other] > MIN_DOMINANT_SHARE
                else f"{MIN_DOMINANT_SHARE:g}"))
    if target.bogie_phase is not None:
        g = motion or max(BOGIE_MOTIONS, key=lambda g: share[g])
        rho = _bogie_phase(mode, groups, coords, g)
        bad = -rho if target.bogie_phase == "in_phase" else rho
        if bad >= 0:                 # rho <= 0 (in phase wanted) or rho >= 0 (opposite)
            c += bad
            fails.append(f"{g} phase {rho:+.2f}, not {target.bogie_phase.replace('_', ' ')}")
    return c, fails


def _mac(a, b, M) -> float:
    num = abs(np.conj(a) @ M @ b) ** 2
    den = abs(np.conj(a) @ M @ a) * abs(np.conj(b) @ M @ b)
    return float(num / den) if den > 0 else 0.0


# ---------------------------------------------------------------- evaluation
@dataclass
class Evaluation:
    """The model at one set of values: matched modes, peaks and residuals."""

    values: dict
    residuals: np.ndarray
    match: tuple                     # model-mode index per mode target
    modes: list                      # oscillatory modes of the model
    rows: list                       # one dict per target (see IdentifyResult.rows)
    signature: tuple                 # what must not change within a difference step
    labels: list = field(default_factory=list)   # what each residual is ("mode[1] frequency")


class FitProblem:
    """The residual function of the fit, with the model evaluations cached."""

    def __init__(self, params: VehicleParams, targets: Targets, free: list[FreeValue],
                 carbody=None):
        from .detailed.carbody import carbody_modes
        self.params, self.targets, self.free = params, targets, free
        self.carbody = carbody if carbody is not None else carbody_modes(params)
        self.fit = targets.fit
        fmax_t = max((m.frequency for m in targets.mode), default=1.0)
        self.fmax = fmax_t * (1 + self.fit.match_window) * 1.05
        self.cache: dict[bytes, Evaluation] = {}
        self.n_evaluations = 0
        self.reference = None            # (shapes, coords) of the start match
        self.notes: list[str] = []       # ambiguous start matches
        self.ref_M = None

    # values <-> scaled variables
    def values(self, u) -> dict:
        return {fv.key: fv.to_v(x) for fv, x in zip(self.free, u)}

    def _build(self, params, speed_kmh):
        from .detailed.linear import linearize
        from .detailed.vehicle import build_detailed
        model = build_detailed(params, self.carbody, speed=speed_kmh / 3.6,
                               planar=self.fit.planar)
        return model, linearize(model)

    def evaluate(self, u) -> Evaluation:
        u = np.asarray(u, float)
        key = u.tobytes()
        if key in self.cache:
            return self.cache[key]
        from .detailed.linear import carbody_mode_labels, modes_of_linear
        vals = self.values(u)
        try:
            params = with_changes(self.params, **vals)
        except SapsInputError as exc:
            raise SapsError(f"the fit reached values the vehicle file does not allow "
                            f"({_fmt_values(vals)}): {exc}") from None
        self.n_evaluations += 1
        rows, res, sig, labels = [], [], [], []
        match, modes, by_speed = (), [], {}
        try:
            if self.targets.mode:
                model, lin = by_speed[self.fit.speed_kmh] = self._build(params,
                                                                        self.fit.speed_kmh)
                modes = [m for m in modes_of_linear(lin, damped=self.fit.damped, fmax=self.fmax,
                                                    mode_labels=carbody_mode_labels(model))
                         if m.damping_ratio < 1.0]
                match = self._match(modes, lin)
                sig.append(match)
                for i, (t, k) in enumerate(zip(self.targets.mode, match)):
                    row, r, what = self._mode_residuals(t, modes[k], lin)
                    rows.append(row)
                    res.extend(r)
                    labels.extend(f"{entry('mode', i)} {w}" for w in what)
            for i, t in enumerate(self.targets.resonance):
                if t.speed_kmh not in by_speed:
                    by_speed[t.speed_kmh] = self._build(params, t.speed_kmh)
                model, lin = by_speed[t.speed_kmh]
                row, r, found = self._resonance_residual(t, model, lin)
                sig.append(found)
                rows.append(row)
                res.append(r)
                labels.append(f"{entry('resonance', i)} speed")
        except SimulationError as exc:
            raise SimulationError(f"model evaluation failed at {_fmt_values(vals)}: {exc}") \
                from None
        finally:
            for model, _ in by_speed.values():
                model.close()                # (Exudyn would keep it: DetailedModel.close)
        res = np.array(res, float)
        if not np.all(np.isfinite(res)):
            raise SapsError(f"non-finite residuals at {_fmt_values(vals)}: {res.tolist()}")
        ev = Evaluation(values=vals, residuals=res, match=match, modes=modes, rows=rows,
                        signature=tuple(sig), labels=labels)
        self.cache[key] = ev
        return ev

    # matching
    def _match(self, modes, lin) -> tuple:
        from scipy.optimize import linear_sum_assignment
        targets = self.targets.mode
        if len(modes) < len(targets):
            raise SapsInputError(f"the model has {len(modes)} oscillatory modes below "
                                 f"{self.fmax:.3g} Hz for {len(targets)} mode targets",
                                 source=self.targets.source, key="mode",
                                 allowed="fewer targets, or targets within the model's modes")
        start = self.reference is None
        if start:
            self._check_groups(lin.groups)
        elif lin.coords != self.reference[1]:
            raise SapsError("the model's coordinates changed during the fit; the mode "
                            "shapes cannot be compared")
        win = np.log1p(self.fit.match_window)
        C = np.zeros((len(targets), len(modes)))
        for i, t in enumerate(targets):
            for k, m in enumerate(modes):
                d = abs(np.log(m.frequency_hz / t.frequency)) / win
                C[i, k] = d + character_violation(t, m, lin.groups, lin.coords)[0] \
                    + (MISMATCH_COST if d > 1 else 0.0)
                if not start:
                    C[i, k] += 1.0 - _mac(m.shape, self.reference[0][i], self.ref_M)
        rows, cols = linear_sum_assignment(C)
        match = tuple(int(c) for c in cols[np.argsort(rows)])
        if start:
            for i, (t, k) in enumerate(zip(targets, match)):
                if C[i, k] >= MISMATCH_COST:
                    near = min(modes, key=lambda m: abs(np.log(m.frequency_hz / t.frequency)))
                    raise SapsInputError(
                        f"{table('mode', i)}: no free model mode within "
                        f"+-{100 * self.fit.match_window:g} % of the target (nearest "
                        f"{near.frequency_hz:.3f} Hz, {near.label}) in the start model of "
                        f"{self.params.source}", source=self.targets.source,
                        key=f"{entry('mode', i)}.frequency", value=t.frequency,
                        allowed="a frequency near a model mode, or a larger fit.match_window")
                others = [C[i, j] for j in range(len(modes)) if j != k]
                j2 = [j for j in range(len(modes)) if j != k][int(np.argmin(others))] \
                    if others else None
                if j2 is not None and C[i, j2] - C[i, k] < AMBIGUOUS_COST and \
                        abs(np.log(modes[j2].frequency_hz / modes[k].frequency_hz)) > 1e-3:
                    self.notes.append(
                        f"{entry('mode', i)} ({t.frequency:g} Hz): start match "
                        f"{modes[k].frequency_hz:.3f} Hz ({modes[k].label}) is close to "
                        f"{modes[j2].frequency_hz:.3f} Hz ({modes[j2].label}); if the wrong one "
                        "was taken, give the target's character")
            self.reference = ([modes[k].shape for k in match], lin.coords)
            self.ref_M = lin.M
        return match

    def _check_groups(self, groups):
        for i, t in enumerate(self.targets.mode):
            for name in ("min_participation", "max_participation"):
                for g in getattr(t, name):
                    if g not in groups:
                        raise SapsInputError(f"{table('mode', i)}: unknown participation "
                                             "group", source=self.targets.source,
                                             key=f"{entry('mode', i)}.{name}", value=g,
                                             allowed=", ".join(groups))

    def _mode_residuals(self, t: ModeTarget, m, lin):
        r, what = [t.weight * (m.frequency_hz - t.frequency) / t.frequency], ["frequency"]
        row = {"kind": "mode", "name": t.name, "target": t.frequency,
               "fitted": m.frequency_hz, "error_percent": 100 * (m.frequency_hz / t.frequency - 1),
               "label": m.label, "damping_ratio": m.damping_ratio,
               "participation": dict(m.participation)}
        if t.damping_ratio is not None:
            r.append(t.damping_weight * (m.damping_ratio - t.damping_ratio) / t.damping_ratio)
            what.append("damping ratio")
            row["damping_target"] = t.damping_ratio
            row["damping_error_percent"] = 100 * (m.damping_ratio / t.damping_ratio - 1)
        if t.has_character:
            c, fails = character_violation(t, m, lin.groups, lin.coords)
            r.append(self.fit.character_weight * t.weight * c)
            what.append("character")
            row["character_ok"] = not fails
            row["character"] = "; ".join(fails) if fails else "met"
        return row, r, what

    def _resonance_residual(self, t: ResonanceTarget, model, lin):
        v, found = resonance_speed(model, lin, t, self.params.track.slab_length)
        row = {"kind": "resonance", "name": t.name, "target": t.speed_kmh, "fitted": v,
               "error_percent": 100 * (v / t.speed_kmh - 1), "position": t.position,
               "local_maximum": found,
               "character": "local maximum" if found else
               "no local maximum in the window (edge value)"}
        return row, t.weight * (v - t.speed_kmh) / t.speed_kmh, found

    # the Jacobian, with steps that keep the mode assignment
    def jacobian(self, u) -> np.ndarray:
        u = np.asarray(u, float)
        e0 = self.evaluate(u)
        J = np.zeros((len(e0.residuals), len(u)))
        for j, fv in enumerate(self.free):
            lo, hi = fv.u_bounds
            dirs = (1.0, -1.0) if u[j] + FD_STEP <= hi else (-1.0, 1.0)
            col = None
            for s in dirs:
                if not lo <= u[j] + s * FD_STEP <= hi:
                    continue
                uj = u.copy()
                uj[j] += s * FD_STEP
                e1 = self.evaluate(uj)
                c = (e1.residuals - e0.residuals) / (s * FD_STEP)
                if col is None:
                    col = c
                if e1.signature == e0.signature:
                    col = c
                    break
            J[:, j] = col if col is not None else 0.0
        return J


def local_maxima(y) -> list[int]:
    """Indices of the interior local maxima of ``y``: a sample above its right
    neighbour and not below its left one (the first sample of a plateau-top)."""
    return [i for i in range(1, len(y) - 1) if y[i] >= y[i - 1] and y[i] > y[i + 1]]


def resonance_speed(model, lin, target: ResonanceTarget, slab_length: float):
    """Speed [km/h] of the local maximum of the floor response nearest the
    target speed in its window, and whether it is a local maximum (else the
    window end where the response is largest).

    The response of :func:`saps.detailed.linear.harmonic_response` (unit
    amplitude) is sampled at 1 % of the window, and the maximum refined by
    a bounded Brent search between the neighbouring samples (to 1e-4 km/h).
    """
    from scipy.optimize import minimize_scalar
    from .detailed.linear import harmonic_response
    lam = target.wavelength or slab_length
    col = POSITIONS.index(target.position)
    lo, hi = target.window
    v = np.linspace(lo, hi, 101)

    def a(vk):
        return harmonic_response(model, np.atleast_1d(vk) / 3.6, wavelength=lam,
                                 amplitude=1e-3, lin=lin)[:, col]
    y = a(v)
    peaks = local_maxima(y)
    if not peaks:
        return float(v[0] if y[0] > y[-1] else v[-1]), False
    i = min(peaks, key=lambda i: abs(v[i] - target.speed_kmh))
    opt = minimize_scalar(lambda x: -a(x)[0], bounds=(v[i - 1], v[i + 1]), method="bounded",
                          options={"xatol": 1e-4})
    return float(opt.x), True


# ---------------------------------------------------------------- the verdict
IDENTIFIED = "identified"
AT_LOWER = "at lower bound"
AT_UPPER = "at upper bound"
NOT_IDENTIFIABLE = "not identifiable"
AT_BOUND = FD_STEP          # this close to a bound in u (0.1 % of the value): at the bound
SPAN_SIGMAS = 4.0           # identified: the +-2 sigma interval is narrower than the bounds


@dataclass(frozen=True)
class Verdict:
    """What the targets say about one fitted value (see :func:`classify_values`).

    Attributes
    ----------
    status : str
        :data:`IDENTIFIED`, :data:`AT_LOWER`, :data:`AT_UPPER` or
        :data:`NOT_IDENTIFIABLE`.
    sigma_u : float
        Standard deviation in the scaled variable ``u`` at the targets'
        tolerance (``inf``: the targets do not fix it at all); for a value at
        a bound, the one it would have if it were free.
    uncertainty_percent : float or None
        ``sigma_u`` in % of the value; None at a bound (the bound, not the
        targets, fixes the value there) or when infinite.
    unconstrained : float or None
        At a bound: the value the targets ask for without the bound, from a
        Gauss-Newton step of the linearised residuals (an estimate; None if
        that overflows).
    """

    status: str
    sigma_u: float
    uncertainty_percent: float | None
    unconstrained: float | None = None

    @property
    def at_bound(self) -> bool:
        return self.status in (AT_LOWER, AT_UPPER)


def _sigma_u(J: np.ndarray, tolerance: float) -> np.ndarray:
    """``tolerance * sqrt(diag((J^T J)^-1))`` from the SVD of ``J``: ``inf``
    for a value along a null direction of ``J`` (a singular value below
    numpy's rank tolerance, ``s_max max(m, n) eps``)."""
    if J.shape[1] == 0:
        return np.zeros(0)
    _, s, vt = np.linalg.svd(J, full_matrices=False)
    s = np.where(s > s.max(initial=0.0) * max(J.shape) * np.finfo(float).eps, s, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        var = np.where(vt.T ** 2 > 0, vt.T ** 2 / s ** 2, 0.0).sum(axis=1)
    return tolerance * np.sqrt(var)


def classify_values(J, r, u, free: list[FreeValue], tolerance: float) -> dict[str, Verdict]:
    r"""Identified, at a bound, or not identifiable: what the targets fix.

    At the solution ``u`` (scaled variables, see :class:`FreeValue`) with
    residuals ``r`` and Jacobian ``J = dr/du``, the gradient of the cost
    ``1/2 |r|^2`` is ``g = J^T r``.

    *At a bound* (an active constraint): value ``j`` lies within
    :data:`AT_BOUND` (``1e-3`` in ``u``, 0.1 % of the value) of a bound and
    the cost falls beyond it,

    .. math::

        u_j - u_{\mathrm{lo},j} \le 10^{-3},\ g_j > 0
        \quad\text{or}\quad
        u_{\mathrm{hi},j} - u_j \le 10^{-3},\ g_j < 0 .

    The bound, not the data, then decides the value; it has no uncertainty
    of its own, and the others' is that with it held: with ``F`` the
    values not at a bound,

    .. math::

        \sigma_j = \tau \sqrt{\left[(J_F^T J_F)^{-1}\right]_{jj}},
        \qquad j \in F,

    the linearised standard deviation if every residual had an
    independent error of the targets' tolerance ``tau`` (``fit.tolerance``:
    0.01, a 1 % error of each weight-1 frequency): the change of the value
    that the targets can tell apart from the fitted one.

    *Not identifiable*: the targets fix the value no better than the bounds
    already do. A value is identified when its ``+-2 sigma`` interval (95 %
    for normal errors) is narrower than the bounds' span,

    .. math::

        4\,\sigma_j \le u_{\mathrm{hi},j} - u_{\mathrm{lo},j},

    otherwise it is not identifiable: its fitted value is set by the start
    value, the bounds or the numerical noise, and a one-value fit reduces
    this to a relative sensitivity ``|dr/du_j| < 4 tau / (u_hi - u_lo)``.
    A value at a bound is tested with the ``sigma`` of all values (``J``
    in place of ``J_F``): the bound is active because the targets pull
    there, or only because the fit drifted along a direction they do not see.

    For a value at a bound, ``unconstrained`` is ``u_j + delta_j`` with the
    Gauss-Newton step ``delta = -J^+ r`` of all values: where the linearised
    targets would put it without the bound.

    Parameters
    ----------
    J : (m, n) array
    r : (m,) array
    u : (n,) array
    free : list of FreeValue
    tolerance : float
        ``tau``.

    Returns
    -------
    dict
        :class:`Verdict` per key, in the order of ``free``.

    Examples
    --------
    One value with ``|dr/du| = 2.4e-4`` and bounds [800, 3000] (span
    ``ln(3000/800) = 1.32``): ``sigma = 0.01 / 2.4e-4 = 42 > 1.32 / 4``.

    >>> fv = FreeValue("bogie.pitch_inertia", 1550.0, 800.0, 3000.0)
    >>> v = classify_values(np.array([[2.4e-4]]), np.array([0.0665]), [0.0], [fv], 0.01)
    >>> v[fv.key].status, round(v[fv.key].uncertainty_percent)
    ('not identifiable', 4167)
    """
    J, r, u = np.asarray(J, float), np.asarray(r, float), np.asarray(u, float)
    g = J.T @ r
    at = []
    for j, fv in enumerate(free):
        lo, hi = fv.u_bounds
        at.append(AT_LOWER if u[j] - lo <= AT_BOUND and g[j] > 0 else
                  AT_UPPER if hi - u[j] <= AT_BOUND and g[j] < 0 else None)
    cols = [j for j in range(len(free)) if at[j] is None]
    sigma = np.full(len(free), np.nan)
    sigma[cols] = _sigma_u(J[:, cols], tolerance)
    held = [j for j in range(len(free)) if at[j] is not None]
    if held:
        sigma[held] = _sigma_u(J, tolerance)[held]
        step = -np.linalg.lstsq(J, r, rcond=None)[0]
    out = {}
    for j, fv in enumerate(free):
        lo, hi = fv.u_bounds
        identifiable = SPAN_SIGMAS * sigma[j] <= hi - lo
        if at[j] is not None and identifiable:
            with np.errstate(over="ignore"):
                wanted = fv.to_v(u[j] + step[j], clip=False)
            out[fv.key] = Verdict(at[j], float(sigma[j]), None,
                                  wanted if np.isfinite(wanted) else None)
            continue
        v = fv.to_v(u[j])
        rel = sigma[j] if fv.log else (sigma[j] * (fv.hi - fv.lo) / abs(v) if v else np.inf)
        out[fv.key] = Verdict(IDENTIFIED if identifiable else NOT_IDENTIFIABLE, float(sigma[j]),
                              float(100 * rel) if np.isfinite(rel) else None)
    return out


# ---------------------------------------------------------------- the fit
@dataclass
class IdentifyResult:
    """What :func:`identify` found.

    Attributes
    ----------
    free : list of FreeValue
    values : dict
        Fitted value per key.
    rows : list of dict
        One per target (modes first, then resonance speeds): ``target``,
        ``fitted`` (Hz or km/h), ``error_percent``, the matched mode's
        ``label``, ``damping_ratio``, ``participation``, and the
        ``character`` check.
    start_rows : list of dict
        The same at the start values.
    residuals, residual_labels : ndarray, list of str
        The residuals at the solution and what each is (``mode[1] frequency``).
    jacobian : ndarray
        ``dr/du`` at the solution (scaled variables).
    condition : float
        Condition number of ``jacobian``.
    verdicts : dict
        :class:`Verdict` per key (:func:`classify_values`): identified (with
        its uncertainty), at a bound, or not identifiable.
    """

    vehicle: str
    targets: str
    settings: dict
    free: list
    values: dict
    rows: list
    start_rows: list
    cost: float
    start_cost: float
    residuals: np.ndarray
    residual_labels: list
    jacobian: np.ndarray
    condition: float
    verdicts: dict
    n_evaluations: int
    converged: bool
    status: str
    notes: list = field(default_factory=list)
    date: str = field(default_factory=lambda: datetime.date.today().isoformat())

    @property
    def uncertainty_percent(self) -> dict:
        """Standard deviation of each value [% of it] at the targets'
        tolerance; None at a bound."""
        return {k: v.uncertainty_percent for k, v in self.verdicts.items()}

    @property
    def max_frequency_error(self) -> float:
        """Largest |error| of a target frequency [%] (NaN without mode targets)."""
        e = [abs(r["error_percent"]) for r in self.rows if r["kind"] == "mode"]
        return max(e) if e else float("nan")

    @property
    def max_speed_error(self) -> float:
        e = [abs(r["error_percent"]) for r in self.rows if r["kind"] == "resonance"]
        return max(e) if e else float("nan")

    @property
    def checks_met(self) -> bool:
        return all(r.get("character_ok", True) and r.get("local_maximum", True)
                   for r in self.rows)

    @property
    def within_tolerance(self) -> bool:
        """Every residual within the targets' tolerance: ``|r_i| <= fit.tolerance``."""
        return bool(np.all(np.abs(self.residuals) <= self.settings["tolerance"]))

    @property
    def failures(self) -> list[str]:
        """Why the result is not an identification (empty: it is): the fit
        did not converge, a residual is beyond the targets' tolerance, or a
        value is not identifiable from the targets."""
        out = [] if self.converged else [f"the fit did not converge ({self.status})"]
        tol = self.settings["tolerance"]
        if not self.within_tolerance:
            i = int(np.argmax(np.abs(self.residuals)))
            n = int(np.sum(np.abs(self.residuals) > tol))
            out.append(f"{n} residual(s) beyond the targets' tolerance fit.tolerance = {tol:g} "
                       f"(largest: {self.residual_labels[i]}, {self.residuals[i]:+.4g}, "
                       "weight x relative error)")
        for fv in self.free:
            v = self.verdicts[fv.key]
            if v.status == NOT_IDENTIFIABLE:
                out.append(f"{fv.key} is not identifiable from these targets: they fix it only "
                           f"to +-{_unc(v)} (1 sigma at the tolerance), no better than its "
                           f"bounds [{fv.lo:.6g}, {fv.hi:.6g}]")
        return out

    def to_json(self) -> dict:
        return {"vehicle": self.vehicle, "targets": self.targets, "settings": self.settings,
                "date": self.date, "converged": self.converged, "status": self.status,
                "n_evaluations": self.n_evaluations, "cost": self.cost,
                "start_cost": self.start_cost,
                "values": {fv.key: {"start": fv.start, "fitted": self.values[fv.key],
                                    "change_percent": 100 * (self.values[fv.key] / fv.start - 1),
                                    "bounds": [fv.lo, fv.hi],
                                    "identification": self.verdicts[fv.key].status,
                                    "uncertainty_percent": self.uncertainty_percent[fv.key],
                                    "unconstrained": self.verdicts[fv.key].unconstrained}
                           for fv in self.free},
                "targets_fit": self.rows, "targets_start": self.start_rows,
                "residuals": [{"what": w, "value": float(x)}
                              for w, x in zip(self.residual_labels, self.residuals)],
                "within_tolerance": self.within_tolerance,
                "max_frequency_error_percent": _or_none(self.max_frequency_error),
                "max_speed_error_percent": _or_none(self.max_speed_error),
                "checks_met": self.checks_met, "notes": self.notes,
                "failures": self.failures, "accepted": not self.failures,
                "jacobian_condition": _or_none(self.condition), "jacobian": self.jacobian}


def _or_none(x):
    return None if not np.isfinite(x) else float(x)


def _unc(v: Verdict) -> str:
    u = v.uncertainty_percent
    return "inf" if u is None else f"{u:.2f} %" if u < 100 else f"{u:.0f} %"


def _fmt_values(vals: dict) -> str:
    return ", ".join(f"{k} = {v:.6g}" for k, v in vals.items())


def identify(params: VehicleParams, targets: Targets, free, *, carbody=None) -> IdentifyResult:
    """Fit the ``free`` vehicle values to the targets on the linearised
    detailed model (see the module docstring for the residuals and the
    matching rule), and say for each value whether the targets identify it
    (:func:`classify_values`).

    Parameters
    ----------
    params : VehicleParams
        The start values (the vehicle file).
    targets : Targets
        From :func:`load_targets`.
    free : sequence of str
        Dotted keys (``bogie.pitch_inertia``), each with bounds in ``targets``.
    carbody : CarbodyModes, optional
        The car-body modes (default ``carbody_modes(params)``, from the cache).

    Returns
    -------
    IdentifyResult
        Also when the fit failed: ``IdentifyResult.failures`` says why (not
        converged, a residual beyond ``fit.tolerance``, a value not
        identifiable).

    Raises
    ------
    SapsInputError
        Bad free keys or bounds, a target with no model mode near it, a key
        that changes no target.
    SimulationError, SapsError
        A model evaluation failed or gave non-finite results.
    """
    from scipy.optimize import least_squares
    fvs = check_free(params, targets, free)
    prob = FitProblem(params, targets, fvs, carbody)
    u0 = np.zeros(len(fvs))
    e0 = prob.evaluate(u0)
    J0 = prob.jacobian(u0)
    for j, fv in enumerate(fvs):
        if np.linalg.norm(J0[:, j]) < DEAD_COLUMN:
            raise SapsInputError("this value changes none of the targets on the detailed model "
                                 f"(|dr/du| = {np.linalg.norm(J0[:, j]):.2g}); it cannot be "
                                 "identified from them", key="free", value=fv.key,
                                 allowed="values that the target modes or resonance speeds "
                                         "depend on")
    lb, ub = (np.array(b) for b in zip(*(fv.u_bounds for fv in fvs)))
    n_iter = max(2, targets.fit.max_evaluations // (len(fvs) + 1))
    sol = least_squares(lambda u: prob.evaluate(u).residuals, u0, jac=prob.jacobian,
                        bounds=(lb, ub), method="trf", x_scale=1.0, xtol=1e-10, ftol=1e-12,
                        gtol=1e-10, max_nfev=n_iter)
    e = prob.evaluate(sol.x)
    J = prob.jacobian(sol.x)
    s = np.linalg.svd(J, compute_uv=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    status = {0: "maximum number of evaluations reached", 1: "gradient small (gtol)",
              2: "cost change small (ftol)", 3: "step small (xtol)",
              4: "cost change and step small"}.get(sol.status, sol.message)
    return IdentifyResult(vehicle=params.source, targets=targets.source,
                          settings=targets.fit.model_dump(), free=fvs,
                          values=prob.values(sol.x), rows=e.rows, start_rows=e0.rows,
                          cost=float(np.sum(e.residuals**2)),
                          start_cost=float(np.sum(e0.residuals**2)), residuals=e.residuals,
                          residual_labels=list(e.labels), jacobian=J, condition=cond,
                          verdicts=classify_values(J, e.residuals, sol.x, fvs,
                                                   targets.fit.tolerance),
                          n_evaluations=prob.n_evaluations, converged=sol.status > 0,
                          status=status, notes=list(prob.notes))


# ---------------------------------------------------------------- output
def format_result(r: IdentifyResult) -> str:
    """The residual and value tables as plain text."""
    s = r.settings
    out = [f"saps identify: {r.vehicle}, targets {r.targets}",
           f"detailed model{' (planar)' if s['planar'] else ''}, "
           f"{'damped' if s['damped'] else 'undamped'} modes, linearised at "
           f"{s['speed_kmh']:g} km/h; {r.n_evaluations} model evaluations, "
           f"{'converged' if r.converged else 'NOT converged'} ({r.status})",
           f"{'target':<28} {'target':>10} {'start':>10} {'fitted':>10} {'error':>8}  "
           "character / matched mode"]
    n_modes = sum(row["kind"] == "mode" for row in r.rows)
    for i, (row, row0) in enumerate(zip(r.rows, r.start_rows)):
        unit = "Hz" if row["kind"] == "mode" else "km/h"
        name = row["name"] or (entry("mode", i) if row["kind"] == "mode"
                               else f"{entry('resonance', i - n_modes)} {row['position']}")
        what = row.get("character", "")
        if row["kind"] == "mode":
            what = (f"{what}: " if "character" in row else "") + row["label"]
            if row0["label"] != row["label"]:
                what += f" (start: {row0['label']})"
        out.append(f"{name[:28]:<28} {row['target']:7.3f} {unit:<2} {row0['fitted']:10.3f} "
                   f"{row['fitted']:10.3f} {row['error_percent']:+7.2f}%  {what}")
        if "damping_target" in row:
            out.append(f"{'  damping ratio':<28} {row['damping_target']:10.4f} "
                       f"{row0['damping_ratio']:10.4f} {row['damping_ratio']:10.4f} "
                       f"{row['damping_error_percent']:+7.2f}%")
    out.append(f"{'value':<32} {'start':>11} {'fitted':>11} {'change':>9} {'bounds':>22}  "
               f"what the targets say (+-1 sigma at fit.tolerance = {s['tolerance']:g})")
    for fv in r.free:
        v = r.values[fv.key]
        out.append(f"{fv.key:<32} {fv.start:11.5g} {v:11.5g} {100 * (v / fv.start - 1):+8.2f}% "
                   f"{f'[{fv.lo:.4g}, {fv.hi:.4g}]':>22}  {verdict_text(r.verdicts[fv.key])}")
    out.append(f"cost {r.start_cost:.4g} -> {r.cost:.4g}; Jacobian condition number "
               f"{r.condition:.3g} (scaled values); max frequency error "
               f"{_pct(r.max_frequency_error)}, max speed error {_pct(r.max_speed_error)}, "
               f"checks {'met' if r.checks_met else 'NOT all met'}")
    out += [f"note: {n}" for n in r.notes]
    out += [f"FAILED: {f}" for f in r.failures]
    return "\n".join(out)


def verdict_text(v: Verdict) -> str:
    """``identified: +-2.2 %``, ``at upper bound: the bound decides it, not
    the targets (they ask for 1705)``, ``NOT identifiable: +-4.17e+03 %, ...``."""
    return f"{_verdict_head(v)}: {_verdict_detail(v)}"


def _verdict_head(v: Verdict) -> str:
    return "NOT identifiable" if v.status == NOT_IDENTIFIABLE else v.status


def _verdict_detail(v: Verdict) -> str:
    if v.status == IDENTIFIED:
        return f"+-{_unc(v)}"
    if v.at_bound:
        return "the bound decides it, not the targets" + (
            f" (they ask for {v.unconstrained:.4g})" if v.unconstrained is not None else "")
    return f"+-{_unc(v)}, no better than the bounds"


def _pct(x) -> str:
    return "-" if not np.isfinite(x) else f"{x:.2f} %"


def _toml_float(v: float) -> str:
    """A TOML float literal with 6 significant digits (``2.4e6``, ``1600.0``)."""
    s = f"{v:.6g}"
    if "e" in s:
        mant, exp = s.split("e")
        s = f"{mant}e{int(exp)}"
    elif "." not in s:
        s += ".0"
    return s


_SECTION = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")


def rewrite_values(text: str, changes: dict, note) -> str:
    """The vehicle file text with ``changes`` (dotted key -> literal)
    written in place: the rest of each line (its comment) is kept and
    ``note(key, old_literal)`` appended; a key missing from its section is
    added to it (a missing section at the end; ``old_literal`` None)."""
    lines = text.splitlines()
    section = None
    done = set()
    last_line = {}                     # section -> index of its last key line
    for i, line in enumerate(lines):
        m = _SECTION.match(line)
        if m:
            section = m.group(1).strip()
            last_line.setdefault(section, i)
            continue
        km = re.match(r"^(\s*)([A-Za-z0-9_-]+)(\s*=\s*)([^#]*?)(\s*)(#.*)?$", line)
        if not km or section is None:
            continue
        last_line[section] = i
        key = f"{section}.{km.group(2)}"
        if key in changes and key not in done:
            old = km.group(4) + km.group(5)
            new = changes[key]
            pad = " " * max(1, len(old) - len(new)) if km.group(6) else "  "
            comment = (km.group(6) or "#") + " " + note(key, km.group(4).strip())
            lines[i] = f"{km.group(1)}{km.group(2)}{km.group(3)}{new}{pad}{comment}"
            done.add(key)
    extra_sections = []
    for key in changes:
        if key in done:
            continue
        sec, name = key.split(".")
        entry = f"{name} = {changes[key]}  # {note(key, None)}"
        if sec in last_line:
            idx = last_line[sec] + 1
            lines.insert(idx, entry)
            last_line = {s: (j + 1 if j >= idx else j) for s, j in last_line.items()}
            last_line[sec] = idx
        else:
            extra_sections += ["", f"[{sec}]", entry]
    return "\n".join(lines + extra_sections) + "\n"


def check_output_path(source: str | Path, target: str | Path) -> Path:
    """The output vehicle file must not be the input one."""
    if Path(target).resolve() == Path(source).resolve():
        raise SapsInputError("refusing to overwrite the input vehicle file", key="out",
                             value=str(target), allowed="a new file name")
    return Path(target)


def write_identified_vehicle(source: str | Path, target: str | Path, result: IdentifyResult,
                             command: str | None = None) -> Path:
    """Write a copy of the vehicle file ``source`` with the fitted values
    replaced (its comments and layout kept), a note on each changed line and
    a header block saying what was fitted and how well; atomically, and only
    after the new text has been validated as a vehicle file whose values
    are the old ones except the fitted ones."""
    from .io import atomic_write_text
    source, target = Path(source), check_output_path(source, target)
    text = source.read_text(encoding="utf-8")
    tname = Path(result.targets).name
    quality = (f"max freq. error {_pct(result.max_frequency_error)}"
               if np.isfinite(result.max_frequency_error) else
               f"max speed error {_pct(result.max_speed_error)}")
    changes = {fv.key: _toml_float(result.values[fv.key]) for fv in result.free}
    start = {fv.key: fv.start for fv in result.free}

    def note(key, old):
        was = old if old is not None else f"{start[key]:.6g} (default)"
        v = result.verdicts[key]
        return (f"[{_verdict_head(v)} {result.date} from {tname}: was {was}, "
                f"{_verdict_detail(v)}, {quality}]")
    new = rewrite_values(text, changes, note)
    s = result.settings
    n_m = sum(r["kind"] == "mode" for r in result.rows)
    n_r = len(result.rows) - n_m
    header = [f"# [saps identify {result.date}] fitted {', '.join(changes)}",
              f"#   from {result.vehicle}",
              f"#   to {result.targets} ({n_m} mode(s), {n_r} resonance speed(s))",
              f"#   on the detailed model{' (planar)' if s['planar'] else ''} linearised at "
              f"{s['speed_kmh']:g} km/h, {'damped' if s['damped'] else 'undamped'} modes:",
              f"#   max frequency error {_pct(result.max_frequency_error)}, max speed error "
              f"{_pct(result.max_speed_error)}, character checks "
              f"{'met' if result.checks_met else 'NOT all met'},",
              f"#   Jacobian condition {result.condition:.3g}, "
              f"{'converged' if result.converged else 'NOT converged'} ({result.status}), "
              f"residuals {'within' if result.within_tolerance else 'NOT within'} "
              f"fit.tolerance = {s['tolerance']:g};"]
    header += [f"#   {fv.key}: {verdict_text(result.verdicts[fv.key])}" for fv in result.free]
    header += [f"#   NOT an identification: {f}" for f in result.failures]
    if command:
        header.append(f"#   command: {command}")
    new = "\n".join(header) + "\n#\n" + new
    # the new file must parse, validate and differ from the old only in the fitted values
    old_data, new_data = tomllib.loads(text), tomllib.loads(new)
    vehicle_from_dict(new_data, source=str(target))
    for key, lit in changes.items():
        sec, name = key.split(".")
        if new_data.get(sec, {}).get(name) != float(lit):
            raise SapsError(f"internal: {key} was not written as {lit} in {target}")
        old_data.setdefault(sec, {})[name] = float(lit)
    if old_data != new_data:
        raise SapsError(f"internal: rewriting {source} changed values other than the fitted ones")
    atomic_write_text(target, new)
    return target
