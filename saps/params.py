"""Vehicle parameter files: load, validate, and return one typed object in SI.

A vehicle file is TOML (see ``models/hs_trailer.toml``).  Validation is done
by pydantic (strict types, unknown keys forbidden, inf and nan refused
everywhere, bounds on every value)
and by the cross-field checks of :meth:`VehicleParams._geometry`.  Every
problem is reported as :class:`saps.errors.SapsInputError` naming the file,
the dotted key, the value and what is allowed.

Example
-------
>>> from saps.params import load_vehicle
>>> p = load_vehicle()                   # the default vehicle
>>> p.carbody.mass
36000.0
"""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path
from typing import Annotated, get_args

from pydantic import (BaseModel, ConfigDict, Field, ValidationError, model_serializer,
                      model_validator)

from .errors import SapsInputError

#: The default vehicle file shipped with saps.
DEFAULT_VEHICLE = Path(__file__).resolve().parent.parent / "models" / "hs_trailer.toml"
#: The reference parameter set of parameters.md §2, never tuned (tests use it).
REFERENCE_VEHICLE = DEFAULT_VEHICLE.with_name("reference_trailer.toml")

Pos = Annotated[float, Field(gt=0)]          # strictly positive
NonNeg = Annotated[float, Field(ge=0)]
Ratio = Annotated[float, Field(ge=0, lt=1)]  # damping ratio of an underdamped element
Height = Annotated[float, Field(ge=0, le=5.0)]  # above top of rail, m


class _Section(BaseModel):
    # allow_inf_nan=False: TOML has inf and nan, and neither is a vehicle value
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)


class Carbody(_Section):
    length: Annotated[float, Field(gt=0, le=40.0)]
    mass: Pos
    pitch_inertia: Pos
    half_pivot_distance: Pos
    cg_height: Height
    bending_frequency: Annotated[float, Field(gt=0, le=50.0)]
    bending_damping_ratio: Ratio
    neutral_axis_height: Height


def _box_size(section, name: str):
    """The check of a rigid equipment box's ``size``, written once."""
    if len(section.size) != 3:
        raise ValueError(f"@{name}.size@{section.size!r}@[length, width, height] in m")
    return section


class Converter(_Section):
    mass: Pos
    mount_frequency: Pos
    mount_damping_ratio: Ratio
    height: Height
    size: list[Pos] = [3.0, 2.2, 0.8]     # box length, width, height (inertia) [m]

    @model_validator(mode="after")
    def _box(self):
        return _box_size(self, "converter")


class Underfloor(_Section):
    """One item of under-floor equipment on its own elastic mounts (an
    auxiliary converter, a water tank, a brake or air-supply module; detailed
    model only).  Its mass is part of ``carbody.mass``: the car-body FE takes
    it out of the underframe's smeared non-structural mass and the equipment
    hangs, as a rigid box, on 4 hangers at ``x +- hanger_spacing/2`` on the
    converter's hanger lines under the floor.  ``mount_frequency`` is the
    vertical frequency of the box on its mounts on a rigid car-body,
    ``f = sqrt(k_z / mass) / 2 pi`` (``k_z`` the sum of the 4 hangers)."""

    name: str
    mass: Pos
    mount_frequency: Pos
    mount_damping_ratio: Ratio
    x: float                  # box centre, from the car-body centre, forward positive [m]
    height: Height            # box centre above rail [m]
    size: list[Pos] = [2.0, 2.0, 0.6]     # box length, width, height (inertia) [m]
    hanger_spacing: Pos = 1.8             # hangers at x +- hanger_spacing/2 [m]

    @model_validator(mode="after")
    def _box(self):
        return _box_size(self, "underfloor")


class Bogie(_Section):
    mass: Pos
    pitch_inertia: Pos
    half_wheelbase: Pos
    cg_height: Height


class Wheelset(_Section):
    mass: Pos
    axlebox_mass: NonNeg
    wheel_radius: Annotated[float, Field(gt=0, le=1.0)]


class WheelRail(_Section):
    hertz_coefficient: Pos
    longitudinal_creep_coefficient: Pos
    half_contact_distance: Pos


class Primary(_Section):
    """Per axle, both sides.  ``longitudinal_stiffness`` is the axlebox
    guidance; with ``arm_length > 0`` it is a rotating-arm guidance: the arm's
    rubber pivot sits ``arm_length`` from the axle towards the bogie centre and
    ``arm_pivot_height`` above the axle centre, and the guidance stiffness acts
    along the arm (the arm turns freely about the axle and the pivot), which
    ties the axlebox's vertical motion to its longitudinal one."""

    vertical_stiffness: Pos
    vertical_damping: NonNeg
    longitudinal_stiffness: Pos
    arm_length: NonNeg = 0.0
    arm_pivot_height: float = 0.0

    @model_validator(mode="after")
    def _arm(self):
        if abs(self.arm_pivot_height) >= max(self.arm_length, 1e-9) or self.arm_length > 1.0:
            raise ValueError(f"@primary.arm_pivot_height@{self.arm_pivot_height!r}@|height| < "
                             f"primary.arm_length = {self.arm_length:g} m <= 1 m (0 with no arm)")
        return self


class Secondary(_Section):
    """Per bogie, both air springs.  The vertical air spring is the static
    (low-frequency) stiffness ``vertical_stiffness`` in parallel with an
    auxiliary-reservoir branch: ``reservoir_stiffness`` (the extra stiffness
    with the orifice blocked) in series with the orifice damping
    ``orifice_damping`` (a Maxwell element), plus an optional separate
    viscous damper ``vertical_damping``.  The reduced models use the
    Kelvin-Voigt equivalent of the branch at ``equivalent_frequency``."""

    vertical_stiffness: Pos
    vertical_damping: NonNeg
    longitudinal_stiffness: Pos
    lateral_stiffness: Pos
    reservoir_stiffness: NonNeg = 0.0
    orifice_damping: NonNeg = 0.0
    equivalent_frequency: Pos = 1.0

    @model_validator(mode="after")
    def _reservoir(self):
        if (self.reservoir_stiffness > 0) != (self.orifice_damping > 0):
            raise ValueError(f"@secondary.orifice_damping@{self.orifice_damping!r}@> 0 together "
                             "with secondary.reservoir_stiffness > 0, or both 0 (no reservoir "
                             "branch)")
        return self


class TractionLink(_Section):
    stiffness: NonNeg
    height: Height


class YawDamper(_Section):
    damping: NonNeg
    series_stiffness: Pos
    height: Height
    equivalent_frequency: Pos


class SemiActiveDamper(_Section):
    dampers_per_wheelset: Annotated[int, Field(ge=1, le=8)]
    d_min: NonNeg
    d_max: Pos
    time_constant: Annotated[float, Field(ge=0, le=1.0)]

    @model_validator(mode="after")
    def _band(self):
        if self.d_min > self.d_max:
            raise ValueError(f"@semi_active_damper.d_min@{self.d_min!r}@<= semi_active_damper."
                             f"d_max = {self.d_max:g} N s/m (d_min must not exceed d_max)")
        return self


class MRDamper(_Section):
    """Modified Bouc-Wen MR damper of Spencer et al. (1997), one damper, SI
    (``saps.mr_damper``).  The force parameters are the published set times
    ``force_scale``; ``gamma >= |beta|`` and ``gamma + beta > 0`` keep z
    bounded by (A/(gamma+beta))^(1/n) and the implicit z update unique."""

    c0a: Pos                  # N s/m
    c0b: NonNeg               # N s/(m V)
    k0: NonNeg                # N/m
    c1a: Pos                  # N s/m
    c1b: NonNeg               # N s/(m V)
    k1: NonNeg                # N/m
    alpha_a: NonNeg           # N/m
    alpha_b: NonNeg           # N/(m V)
    gamma: float              # m^-n
    beta: float               # m^-n
    A: Pos
    n: Annotated[float, Field(ge=1.0, le=10.0)]
    eta: Annotated[float, Field(gt=0, le=1e5)]          # 1/s, command filter
    u_max: Annotated[float, Field(gt=0, le=100.0)]      # V, largest coil command
    force_scale: Annotated[float, Field(gt=0, le=1e4)]
    current_time_constant: Annotated[float, Field(ge=0, le=0.1)]   # s, driver current loop
    field_time_constant: Annotated[float, Field(ge=0, le=0.1)]     # s, field + eddy currents

    @model_validator(mode="after")
    def _bounded(self):
        if not (self.gamma + self.beta > 0 and self.gamma >= abs(self.beta)):
            raise ValueError(f"@mr_damper.gamma, mr_damper.beta@({self.gamma!r}, {self.beta!r})@"
                             "gamma + beta > 0 and gamma >= |beta| (bounded hysteretic state z)")
        return self


class Track(_Section):
    """The default track of the vehicle (``--track vehicle``): a broadband
    random profile of a named spectrum, its PSD scaled by ``spectrum_scale``,
    plus the periodic slab component with harmonic amplitudes
    ``slab_amplitudes`` [m] at n = m / ``slab_length`` and a per-slab
    relative amplitude jitter ``slab_jitter`` (saps.track.build_profile)."""

    slab_length: Pos
    spectrum: str = "chinese-ballastless"
    spectrum_scale: Pos = 1.0
    slab_amplitudes: list[NonNeg] = [1e-4, 1e-4 / 3.0, 1e-4 / 6.0]
    slab_jitter: NonNeg = 0.2

    @model_validator(mode="after")
    def _known(self):
        from .track import SPECTRA
        if self.spectrum not in SPECTRA:
            raise ValueError(f"@track.spectrum@{self.spectrum!r}@one of {', '.join(SPECTRA)}")
        if not 1 <= len(self.slab_amplitudes) <= 6:
            raise ValueError(f"@track.slab_amplitudes@{self.slab_amplitudes!r}@1 to 6 "
                             "amplitudes a_1 .. a_M [m]")
        return self


class Payload(_Section):
    """Full payload of the car-body (EN 15663 load cases), added by
    :func:`saps.uncertainty.payload` in a share F (0 = tare, 1 = full)."""

    mass: Pos
    pitch_inertia: NonNeg


class Sensors(_Section):
    """Accelerometer positions of Fig. 9 (car-body floor X from the car-body
    centre, bogie-frame x from the bogie centre; forward positive)."""

    carbody_positions: list[float] = [8.75, 0.0, -8.75]
    bogie_positions: list[float] = [1.25, -1.25]


class VehicleParams(_Section):
    """All parameters of one vehicle, validated, in SI units.

    Reduced models use the car-body, bogie, primary, secondary, traction
    link, yaw damper and semi-active damper sections; the detailed Exudyn
    model uses all of them.
    """

    carbody: Carbody
    converter: Converter
    bogie: Bogie
    wheelset: Wheelset
    wheel_rail: WheelRail
    primary: Primary
    secondary: Secondary
    traction_link: TractionLink
    yaw_damper: YawDamper
    semi_active_damper: SemiActiveDamper
    track: Track
    sensors: Sensors = Sensors()
    #: the MR damper of ``--dampers mr`` (optional: vehicles without it run the ideal damper)
    mr_damper: MRDamper | None = None
    #: under-floor equipment on its own mounts besides the converter (detailed model only)
    underfloor: list[Underfloor] = []
    #: the full payload of saps.uncertainty.payload (optional; EN 15663 load cases)
    payload: Payload | None = None
    #: where the parameters came from (file path), and a hash of the file
    source: str = "<memory>"
    digest: str = ""

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        # a vehicle without under-floor equipment dumps (and hashes: caches, run
        # provenance) exactly as before the section existed
        data = handler(self)
        if isinstance(data, dict) and not data.get("underfloor", True):
            del data["underfloor"]
        return data

    @model_validator(mode="after")
    def _geometry(self):
        c, b = self.carbody, self.bogie
        checks = [
            (b.half_wheelbase < c.half_pivot_distance, "bogie.half_wheelbase",
             b.half_wheelbase, f"< carbody.half_pivot_distance = {c.half_pivot_distance:g} m "
             "(the wheelbase must be shorter than the bogie distance)"),
            (c.half_pivot_distance < c.length / 2, "carbody.half_pivot_distance",
             c.half_pivot_distance, f"< carbody.length/2 = {c.length / 2:g} m "
             "(the bogie pivots must lie under the car-body)"),
            (self.converter.mass < c.mass, "converter.mass", self.converter.mass,
             f"< carbody.mass = {c.mass:g} kg (the converter is part of the car-body mass)"),
            (self.converter.height < c.cg_height + 2.0, "converter.height",
             self.converter.height, "below the roof"),
        ]
        m_eq = self.converter.mass + sum(e.mass for e in self.underfloor)
        if self.underfloor:
            checks.append((m_eq < c.mass, "underfloor.mass", [e.mass for e in self.underfloor],
                           f"converter.mass + sum < carbody.mass = {c.mass:g} kg "
                           "(the equipment is part of the car-body mass)"))
        for e in self.underfloor:
            checks.append((abs(e.x) + e.hanger_spacing / 2 < c.half_pivot_distance,
                           "underfloor.x", e.x, f"|x| + hanger_spacing/2 < "
                           f"carbody.half_pivot_distance = {c.half_pivot_distance:g} m "
                           "(between the bogies)"))
            checks.append((e.height < c.cg_height, "underfloor.height", e.height,
                           f"< carbody.cg_height = {c.cg_height:g} m (under the floor)"))
        for pos in self.sensors.carbody_positions:
            checks.append((abs(pos) <= c.length / 2, "sensors.carbody_positions", pos,
                           f"|X| <= carbody.length/2 = {c.length / 2:g} m"))
        for pos in self.sensors.bogie_positions:
            checks.append((abs(pos) <= 3.0, "sensors.bogie_positions", pos,
                           "|x| <= 3 m from the bogie centre"))
        for ok, key, value, allowed in checks:
            if not ok:
                raise ValueError(f"@{key}@{value!r}@{allowed}")
        if len(self.sensors.carbody_positions) != 3 or len(self.sensors.bogie_positions) != 2:
            raise ValueError("@sensors@"
                             f"{self.sensors.carbody_positions}, {self.sensors.bogie_positions}"
                             "@3 car-body positions (front, centre, rear) and 2 bogie "
                             "positions (front, rear end)")
        return self


def _format_errors(err: ValidationError, source: str, root=None) -> SapsInputError:
    """One SapsInputError listing every problem: file, dotted key, value, allowed."""
    root = root or VehicleParams
    lines = []
    first = None
    for e in err.errors():
        key = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if msg.startswith("@"):                      # cross-field checks: @key@value@allowed
            _, key, value, allowed = msg.split("@", 3)
            text = f"{source}: key '{key}': value {value} is not allowed; allowed: {allowed}"
        elif e["type"] == "missing":
            text = f"{source}: key '{key}' is missing; it is required"
        elif e["type"] == "extra_forbidden":
            allowed = _allowed_keys(root, e["loc"][:-1])
            text = (f"{source}: key '{key}' is not known (value {e['input']!r}); "
                    f"allowed keys here: {allowed}")
        else:
            text = f"{source}: key '{key}': value {e['input']!r}: {msg}"
        lines.append(text)
        first = first or (key, e.get("input"))
    key, value = first if first else (None, None)
    return SapsInputError.preformatted("\n".join(lines), source=source, key=key, value=value)


def _allowed_keys(root, loc) -> str:
    model = root
    for part in loc:
        if isinstance(part, int):                 # an item of a list of tables
            continue
        field = model.model_fields.get(str(part))
        ann = field.annotation if field is not None else None
        # list[Model] and Model | None name their model in the type arguments
        ann = next((a for a in (ann, *get_args(ann)) if isinstance(a, type)
                    and issubclass(a, BaseModel)), None)
        if ann is None:
            break
        model = ann
    names = [n for n in model.model_fields if n not in ("source", "digest")]
    return ", ".join(names)


def validate_model(cls, data: dict, source: str = "<memory>"):
    """Validate a parsed dict into the pydantic model ``cls`` (with fields
    ``source`` and ``digest``); raise :class:`SapsInputError` on any problem."""
    for k in ("source", "digest"):
        if k in data:
            raise SapsInputError(f"key '{k}' is reserved", source=source, key=k)
    try:
        return cls(**data, source=source)
    except ValidationError as err:
        raise _format_errors(err, source, root=cls) from None


def load_toml_model(cls, path: Path, what: str):
    """Read a TOML file and validate it into ``cls``; the digest is a hash of the file."""
    src = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise SapsInputError(f"{what} not found", source=src) from None
    except OSError as exc:
        raise SapsInputError(f"cannot read {what}: {exc.strerror}", source=src) from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SapsInputError(f"not a valid TOML file: {exc}", source=src) from None
    obj = validate_model(cls, data, source=src)
    return obj.model_copy(update={"digest": hashlib.sha256(raw).hexdigest()[:16]})


def vehicle_from_dict(data: dict, source: str = "<memory>") -> VehicleParams:
    """Validate a parsed vehicle dict; raise :class:`SapsInputError` on any problem."""
    return validate_model(VehicleParams, data, source)


def load_vehicle(path: str | Path | None = None) -> VehicleParams:
    """Load and validate a vehicle file (TOML); ``None`` gives the default vehicle."""
    return load_toml_model(VehicleParams, Path(path) if path is not None else DEFAULT_VEHICLE,
                           "vehicle file")


def with_changes(params: VehicleParams, **changes: float) -> VehicleParams:
    """Return a re-validated copy with dotted-key changes, e.g.
    ``with_changes(p, **{"traction_link.stiffness": 0.0})``;
    ``underfloor.<i>.<key>`` changes item i (from 0) of the list of tables.
    """
    data = params.model_dump(exclude={"source", "digest"})
    for dotted, value in changes.items():
        parts = dotted.split(".")
        table = data.get(parts[0])
        if len(parts) == 3 and isinstance(table, list) and parts[1].isdigit() \
                and int(parts[1]) < len(table):
            table, key = table[int(parts[1])], parts[2]
        elif len(parts) == 2:
            key = parts[1]
        else:
            raise SapsInputError("unknown parameter", key=dotted)
        if not isinstance(table, dict) or key not in table:
            raise SapsInputError("unknown parameter", key=dotted)
        table[key] = value
    return vehicle_from_dict(data, source=params.source + " (modified)")
