r"""Uncertainty knobs: change the vehicle of one run, not the controller's design.

Three knobs, each returning a new, re-validated :class:`VehicleParams` (the
controller stays designed on the nominal vehicle: pass the changed vehicle
to the plant only):

* :func:`payload` -- a share ``F`` of the full payload of the vehicle file's
  ``[payload]`` section (EN 15663 reference masses: ``F = 0`` the design
  mass in working order, ``F = 1`` the design mass under normal payload);
* :func:`lag_time` -- the damper's time constant T_r of Eq. 3;
* :func:`perturb` -- any numeric vehicle-file value times a factor,
  ``{"section.key": factor}``.

Payload physics.  The payload ``m_p``, ``J_p`` (``[payload]`` mass and
pitch inertia about the car-body centre of gravity) is added to the
car-body: ``m = m_c + F m_p``, ``J = J_c + F J_p``.  It is spread like the
car-body's own mass, so it adds ``F m_p`` to the modal mass of the first
bending mode (Eq. 6 is normalised to modal mass = car-body mass) while the
bending stiffness EI stays the same; the first bending frequency therefore
falls as

.. math:: f_1(F) = f_1 \sqrt{m_c / (m_c + F\, m_p)}

(-8.5 % at F = 1 for +19.6 % mass).  The centre of gravity height is not
changed (the payload of a high-speed car sits about 1 m above the floor,
close to the car-body's own CG).

On the detailed plant the FE car-body takes the heavier ``carbody.mass`` as
more non-structural mass, smeared over floor, roof, walls and underframe by
the fractions of ``models/carbody_fe.toml`` ``[nonstructural]`` (the
builder's rule for the car-body's own equipment), so its bending frequency
falls with the same square root (``saps.detailed.carbody.mesh``); its pitch
inertia follows from that distribution, not from ``[payload]
pitch_inertia``.  The FE modes are cached by a hash of the values they
depend on, ``carbody.mass`` among them: each payload has its own entry.

:func:`changed_vehicle` applies the knobs of one run in a fixed order
(perturbations, then the payload on the perturbed car-body, then T_r); the
run path calls it with a case's ``perturb``, ``payload`` and ``lag_time``
fields (:class:`saps.run.Case`).

Bad knobs raise :class:`saps.errors.SapsInputError` naming the parameter
(``payload``, ``lag_time``, ``perturb``: the CLI maps them to its options),
the value and what is allowed.
"""

from __future__ import annotations

import hashlib
import math
import numbers

from . import validate
from .errors import SapsInputError
from .params import VehicleParams, with_changes

#: T_r the knob accepts [s]: from one controller step at 1 kHz to 20 x the
#: paper's 10 ms (semi-active dampers respond in 10-50 ms; T_r = 0 is the
#: vehicle file's business, not a stress case)
LAG_RANGE = (1e-3, 0.2)
PAYLOAD_ALLOWED = "0..1 (0 = tare, 1 = full payload)"
PERTURB_ALLOWED = "section.key of a real-valued vehicle-file value, e.g. carbody.mass, " \
                  "yaw_damper.damping"


def payload(params: VehicleParams, share: float, *, key: str = "payload") -> VehicleParams:
    """The vehicle with a share ``share`` of its full payload on the car-body.

    Parameters
    ----------
    share : float
        0 = tare (design mass in working order), 1 = full (normal payload).

    Raises
    ------
    SapsInputError
        ``share`` outside 0..1 or not finite, or no ``[payload]`` section.
    """
    F = check_payload(key, share)
    if params.payload is None:
        raise SapsInputError("the vehicle file has no [payload] section (mass, pitch_inertia "
                             "of the full payload)", source=params.source, key="payload")
    if F == 0.0:
        return params
    c, pl = params.carbody, params.payload
    m = c.mass + F * pl.mass
    changes = {"carbody.mass": m, "carbody.pitch_inertia": c.pitch_inertia + F * pl.pitch_inertia,
               "carbody.bending_frequency": c.bending_frequency * math.sqrt(c.mass / m)}
    return _changed(params, changes, f"payload {F:g}", key, share)


def lag_time(params: VehicleParams, time_constant: float, *, key: str = "lag_time") -> VehicleParams:
    """The vehicle with the damper time constant T_r of Eq. 3 set to ``time_constant`` [s]."""
    T = check_lag_time(key, time_constant)
    return _changed(params, {"semi_active_damper.time_constant": T}, f"T_r {T:g} s", key,
                    time_constant)


def perturb(params: VehicleParams, factors: dict, *, key: str = "perturb") -> VehicleParams:
    """The vehicle with ``section.key`` values multiplied by their factors.

    Only real-valued scalars can be scaled (not integers such as
    ``dampers_per_wheelset`` nor lists such as sensor positions), by a finite
    factor > 0 (a factor 0 removes an element: that is a different vehicle
    file, not a perturbation).  The result is validated like a vehicle file.
    ``carbody.mass`` scaled alone keeps ``bending_frequency`` and so scales EI
    with it; :func:`payload` keeps EI.

    Raises
    ------
    SapsInputError
        An unknown key, a value that is not a real scalar, a factor <= 0 or
        not finite, a key of an optional section the vehicle lacks, or a
        result the vehicle validation refuses.
    """
    factors = check_perturb(key, factors)
    data = params.model_dump(exclude={"source", "digest"})
    changes = {}
    for dotted, f in factors:
        section, _, name = dotted.partition(".")
        if not isinstance(data.get(section), dict):
            raise SapsInputError(f"the vehicle file has no [{section}] section",
                                 source=params.source, key=key, value=dotted,
                                 allowed=PERTURB_ALLOWED)
        changes[dotted] = data[section][name] * f
    label = ", ".join(f"{k} x{v:g}" for k, v in factors)
    return _changed(params, changes, label, key, dict(factors))


def changed_vehicle(params: VehicleParams, *, payload_share=None, lag=None,
                    factors=None) -> VehicleParams:
    """The plant's vehicle of one run: ``params`` perturbed by ``factors``
    (:func:`perturb`), then loaded with ``payload_share`` (:func:`payload`),
    then given the damper time constant ``lag`` (:func:`lag_time`); a knob
    left at ``None`` is not applied, so with none the nominal ``params``
    come back unchanged."""
    out = params
    if factors:
        out = perturb(out, dict(factors))
    if payload_share is not None:
        out = payload(out, payload_share)
    if lag is not None:
        out = lag_time(out, lag)
    return out


# ------------------------------------------------------------------ the checks, once
def check_payload(name: str, value) -> float:
    """A payload share, 0..1."""
    return validate.in_range(name, value, 0.0, 1.0, what="payload share out of range",
                             unit="(0 = tare, 1 = full payload)")


def check_lag_time(name: str, value) -> float:
    """A damper time constant T_r [s] in :data:`LAG_RANGE`."""
    return validate.in_range(name, value, *LAG_RANGE, unit="s",
                             what="damper time constant out of range")


def check_perturb_key(name: str, dotted) -> str:
    """``section.key`` naming a real-valued scalar of the vehicle-file schema
    (:class:`saps.params.VehicleParams`), whatever vehicle is loaded."""
    from pydantic import BaseModel
    section, dot, field = str(dotted).partition(".")
    info = VehicleParams.model_fields.get(section) if dot else None
    model = None
    if info is not None:
        model = next((a for a in (info.annotation, *getattr(info.annotation, "__args__", ()))
                      if isinstance(a, type) and issubclass(a, BaseModel)), None)
    if model is None or field not in model.model_fields:
        raise SapsInputError("unknown vehicle-file value", key=name, value=dotted,
                             allowed=PERTURB_ALLOWED)
    ann = model.model_fields[field].annotation
    base = getattr(ann, "__origin__", ann)
    if base is not float:
        raise SapsInputError("only real-valued scalars can be scaled", key=name, value=dotted,
                             allowed="a real-valued key (not an integer, a list or a name)")
    return str(dotted)


def check_perturb(name: str, factors) -> tuple:
    """``{section.key: factor}`` (or pairs) as sorted ``((key, factor), ...)``:
    each key :func:`check_perturb_key`, each factor finite and > 0."""
    items = factors.items() if isinstance(factors, dict) else factors
    try:
        pairs = [(k, f) for k, f in items]
    except (TypeError, ValueError):
        raise SapsInputError("perturbations must be KEY=FACTOR pairs", key=name, value=factors,
                             allowed="e.g. carbody.mass=1.1") from None
    if not pairs:
        raise SapsInputError("no values to perturb", key=name, value=factors,
                             allowed="KEY=FACTOR, e.g. carbody.mass=1.1")
    out = {}
    for k, f in pairs:
        k = check_perturb_key(name, k)
        if k in out:
            raise SapsInputError("value perturbed twice", key=name, value=k,
                                 allowed="each section.key once")
        if isinstance(f, bool) or not isinstance(f, numbers.Real) or not math.isfinite(f) \
                or f <= 0:
            raise SapsInputError("scale factor must be a finite number > 0", key=name,
                                 value=f"{k}={f}", allowed="a finite factor > 0, e.g. 1.1")
        out[k] = float(f)
    return tuple(sorted(out.items()))


def parse_perturb(text: str, key: str = "perturb") -> dict:
    """``"carbody.mass=1.1,yaw_damper.damping=0.5"`` -> ``{key: factor}``."""
    out = {}
    for part in filter(None, (s.strip() for s in str(text).split(","))):
        name, sep, value = part.partition("=")
        if not sep:
            raise SapsInputError("perturbations must be KEY=FACTOR pairs", key=key, value=part,
                                 allowed="e.g. carbody.mass=1.1,yaw_damper.damping=0.5")
        name = name.strip()
        if name in out:
            raise SapsInputError("value perturbed twice", key=key, value=name,
                                 allowed="each section.key once")
        try:
            out[name] = float(value)
        except ValueError:
            raise SapsInputError(f"scale factor of {name} is not a number", key=key,
                                 value=part, allowed="KEY=FACTOR with a number > 0") from None
    if not out:
        raise SapsInputError("no perturbation given", key=key, value=text,
                             allowed="e.g. carbody.mass=1.1")
    return out


def _changed(params: VehicleParams, changes: dict, label: str, key: str, value) -> VehicleParams:
    """Re-validated copy; its source names the change and its digest differs
    from the nominal one (results of a changed vehicle are never mixed up)."""
    try:
        out = with_changes(params, **changes)
    except SapsInputError as exc:
        raise SapsInputError(f"the changed vehicle is not valid: {exc}", key=key,
                             value=value) from None
    digest = hashlib.sha256(f"{params.digest}|{sorted(changes.items())!r}".encode()).hexdigest()
    return out.model_copy(update={"source": f"{params.source} ({label})", "digest": digest[:16]})
