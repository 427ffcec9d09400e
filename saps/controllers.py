"""Controller registry: a name -> a controller kind and its parameters -> a design
-> the step object every plant calls.  The one place a controller is designed.

Kinds
-----
``lqg``
    The paper's LQG (:func:`saps.control.design_lqg`): Q1, Q2, the
    one-at-a-time presets, the tuned presets, ``--weights``.
``scheduled``
    Gain-scheduled LQG over speed (:mod:`saps.schedule`).  ``NAME-scheduled``
    schedules what a study showed to pay: a ``scheduled`` preset of that
    name, with weights per grid speed (``weight_table``,
    :class:`saps.schedule.WeightTable`), where one exists (``Q2-scheduled``);
    else NAME's weights at every grid speed (yaw equivalents and Kalman
    scheduled).  ``NAME-scheduled-fixed`` is always the latter, for any LQG
    name (``Q2-scheduled-fixed``: the paper's Q2 weights at every speed).
``skyhook``
    Modal skyhook on the 4 bogie accelerometers (:mod:`saps.skyhook`):
    ``skyhook`` (untuned defaults) and the tuned presets.
``hinf``
    H-infinity on the 7-DOF-Coupling model (:mod:`saps.hinf`): ``hinf``.

Presets of every kind live in ``models/controllers.toml``
(:func:`saps.control.controller_presets`; entries without ``kind`` are LQG
weights), never under a name this module gives to something else
(:func:`check_preset_name`: a built-in is never shadowed).

Every design object has ``name``, ``kind``, ``model`` (its reduced design
model), ``summary()``, and is turned into a step object by
:func:`step_controller`: ``step(ys, v) -> damper forces``, ``reset()``,
``u``, ``uref``, ``force``, ``dampers``; a scheduled one also
``set_speed(v)``.  Every kind has checked its closed loop on its design
model before it is returned (:func:`saps.linear_controller.check_closed_loop`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from .control import (PAPER_PRESETS, NoiseModel, controller_presets, design_lqg,
                      parse_weights)
from .errors import SapsInputError
from .params import VehicleParams

KINDS = ("lqg", "scheduled", "skyhook", "hinf")
#: the kinds whose parameters are LQG weights (a Case holds them as weights)
LQG_KINDS = ("lqg", "scheduled")
SCHEDULED_SUFFIX = "-scheduled"
#: NAME's own weights at every grid speed, even where NAME-scheduled is a preset
FIXED_WEIGHTS_SUFFIX = "-scheduled-fixed"


@dataclass(frozen=True)
class ControllerSpec:
    """What a controller name stands for: its kind and parameters."""

    name: str
    kind: str
    parameters: dict = field(default_factory=dict)


def _builtin() -> dict:
    from .hinf import HINF_DEFAULT
    from .skyhook import SKYHOOK_DEFAULT
    return {"skyhook": ControllerSpec("skyhook", "skyhook", dict(SKYHOOK_DEFAULT)),
            "hinf": ControllerSpec("hinf", "hinf", dict(HINF_DEFAULT))}


def reserved_names() -> tuple:
    """Names that are never a stored preset: the passive vehicle, ``custom``
    (what a case calls ``--weights``), the paper's presets and the built-in
    controllers of the other kinds."""
    return ("passive", "custom", *PAPER_PRESETS, *_builtin())


PRESET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")
PRESET_NAME_RULE = "letters, digits, _ . + - (up to 64)"


def check_preset_name(name: str, kind: str = "lqg", *, key: str = "name",
                      source: str | None = None) -> str:
    """``name`` if a preset of ``kind`` may be stored under it, else
    :class:`SapsInputError` (naming ``key`` and ``source``).

    Refused: a name :func:`resolve` gives to something else, which a stored
    preset would shadow or be shadowed by: :func:`reserved_names`, and the
    derived forms, ``NAME-scheduled-fixed`` always and ``NAME-scheduled``
    unless the preset is itself ``scheduled`` (``Q2-scheduled``: the weights a
    study tuned per speed, which replaces Q2's fixed weights at every speed).
    """
    reserved = reserved_names()
    allowed = (f"{PRESET_NAME_RULE}; not {', '.join(reserved)}, nor ending in "
               f"{FIXED_WEIGHTS_SUFFIX} (or in {SCHEDULED_SUFFIX}, except for a "
               "scheduled preset)")
    if not isinstance(name, str) or not PRESET_NAME.fullmatch(name):
        problem = "not made of " + PRESET_NAME_RULE
    elif name in reserved:
        problem = "the name of a built-in controller (a preset may not replace it)"
    elif name.endswith(FIXED_WEIGHTS_SUFFIX) or (name.endswith(SCHEDULED_SUFFIX)
                                                 and kind != "scheduled"):
        suffix = FIXED_WEIGHTS_SUFFIX if name.endswith(FIXED_WEIGHTS_SUFFIX) else SCHEDULED_SUFFIX
        problem = (f"the name of a derived controller (NAME{suffix}: the gain-scheduled "
                   "form of an LQG NAME)")
    else:
        return name
    raise SapsInputError(f"bad preset name: {problem}", source=source, key=key, value=name,
                         allowed=allowed)


def stored_presets() -> dict:
    """The presets of models/controllers.toml (:func:`saps.control.controller_presets`),
    each name checked by :func:`check_preset_name`: an entry named like a
    built-in controller is an error naming the file and the key, never a
    silent replacement of the built-in (or of the entry by it)."""
    from . import control
    presets = controller_presets()
    for name, e in presets.items():
        check_preset_name(name, e["kind"], key=f"preset.{name}", source=str(control.TUNED_FILE))
    return presets


def controller_names() -> list[str]:
    """Every name :func:`resolve` knows (``NAME-scheduled`` for the LQG ones;
    ``NAME-scheduled-fixed`` is left out of the list)."""
    lqg = [*PAPER_PRESETS]
    other = []
    for name, e in stored_presets().items():
        (lqg if e["kind"] == "lqg" else other).append(name)
    sched = [n + SCHEDULED_SUFFIX for n in lqg if n + SCHEDULED_SUFFIX not in other]
    return ["passive", *lqg, *sched, *_builtin(), *other]


def resolve(name: str, weights: str | None = None) -> ControllerSpec | None:
    """The spec of a controller name (``None`` for passive); ``weights``
    (``"cz=1e7,q=2e5"``) gives a custom LQG.

    Raises
    ------
    SapsInputError
        An unknown name, listing the known ones.
    """
    if weights:
        return ControllerSpec("custom", "lqg", parse_weights(weights))
    if name == "passive":
        return None
    presets = stored_presets()            # (checked: none has a built-in's name)
    if name in PAPER_PRESETS:
        return ControllerSpec(name, "lqg", dict(PAPER_PRESETS[name]))
    builtin = _builtin()
    if name in builtin:
        return builtin[name]
    if name in presets:
        return ControllerSpec(name, presets[name]["kind"], dict(presets[name]["parameters"]))
    for suffix in (FIXED_WEIGHTS_SUFFIX, SCHEDULED_SUFFIX):
        if name.endswith(suffix):
            base = name[:-len(suffix)]
            try:
                spec = resolve(base)
            except SapsInputError:
                raise _unknown(name, f"no controller {base!r} to schedule") from None
            if spec is None or spec.kind != "lqg":
                raise _unknown(name, f"NAME{suffix} schedules an LQG controller NAME; {base!r} is "
                               + ("the passive vehicle" if spec is None
                                  else f"a {spec.kind} controller"))
            return ControllerSpec(name, "scheduled", dict(spec.parameters))
    raise _unknown(name)


def _unknown(name: str, why: str = "") -> SapsInputError:
    """The error of a controller name :func:`resolve` does not know, listing those it does."""
    return SapsInputError("unknown controller" + (f": {why}" if why else ""), key="controller",
                          value=name, allowed=", ".join(controller_names())
                          + " (or NAME-scheduled-fixed for an LQG NAME, or --weights NAME=VALUE,...)")


def design(params: VehicleParams, controller, *, design_model: str = "coupling",
           speed: float = 230 / 3.6, noise: NoiseModel = NoiseModel(),
           controller_rate: float = 1000.0):
    """Design a controller by name or :class:`ControllerSpec` (``None`` for passive).

    ``speed`` is the design speed of the fixed-speed kinds (the Kalman noise
    model of LQG, the H-infinity disturbance model); the scheduled kind
    designs on its own speed grid.
    """
    spec = resolve(controller) if isinstance(controller, str) else controller
    if spec is None:
        return None
    if spec.kind not in KINDS:
        raise SapsInputError("unknown controller kind", key=spec.name, value=spec.kind,
                             allowed=", ".join(KINDS))
    common = dict(design_model=design_model, noise=noise, name=spec.name,
                  controller_rate=controller_rate)
    if spec.kind == "lqg":
        return design_lqg(params, spec.parameters, speed=speed, **common)
    if spec.kind == "scheduled":
        from .schedule import design_scheduled, split_weights
        weights, table = split_weights(spec.parameters)
        return design_scheduled(params, weights, weights_at=table, **common)
    if spec.kind == "skyhook":
        from .skyhook import design_skyhook
        return design_skyhook(params, **spec.parameters, name=spec.name,
                              design_model=design_model, controller_rate=controller_rate)
    from .hinf import design_hinf
    return design_hinf(params, **spec.parameters, speed=speed, **common)


def step_controller(design, params: VehicleParams, h: float, *, actuator: str = "semi-active",
                    lag: str = "force", time_constant: float | None = None,
                    speed: float | None = None, **options):
    """The step object of a design at control period h (see the module docstring).

    ``speed`` [m/s] is the running speed at the start: a scheduled controller
    needs it (it starts from its design at that speed); the others ignore it.
    ``options`` are the further keywords of :class:`saps.damper.SAPSController`
    (MR command law, faults, fallback, off-state), and the MR damper: a
    fixed-speed LQG only so far (refused for the others naming the option
    the caller chose).
    """
    from .control import LQGDesign
    kw = dict(actuator=actuator, lag=lag, time_constant=time_constant)
    if isinstance(design, LQGDesign):
        from .damper import SAPSController
        return SAPSController(design, params, h, **kw, **options)
    # the MR damper, faults, fallback and off-state are SAPSController's (the
    # fixed-speed LQG's); refused naming what the caller chose: the MR command
    # law comes with the MR dampers, a fallback with the faults
    kind = getattr(design, "kind", type(design).__name__)
    only = "a fixed-speed LQG controller"
    if actuator == "mr":
        raise SapsInputError(f"the MR damper runs with {only} only, not with a {kind} one",
                             key="dampers", value=actuator,
                             allowed=f"semi-active, active (mr with {only})")
    given = {k: v for k, v in options.items() if v not in (None, [], (), {})}
    if "faults" in given:
        given.pop("fallback", None)
    if given:
        key = sorted(given)[0]
        raise SapsInputError(f"runs with {only} only, not with a {kind} one", key=key,
                             value=given[key], allowed=only)
    if getattr(design, "kind", None) == "scheduled":
        if speed is None:
            raise SapsInputError("a gain-scheduled controller needs the running speed",
                                 key="speed", value=None, allowed="> 0 m/s")
        return design.step_controller(params, h, speed=speed, **kw)
    return design.step_controller(params, h, **kw)
