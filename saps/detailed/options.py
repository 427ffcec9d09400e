"""Modelling options of the detailed model and the values the vehicle file does not hold.

:class:`DetailedOptions` switches parts of the model on or off (the default
is the full model); :data:`CROSS_CHECK_OPTIONS` turns it into the
7-DOF-Coupling model.  The module constants are geometry and inertia values
that the vehicle file does not (yet) hold, each an assumption [A] or a
recalled literature value [R].
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import validate
from ..errors import SapsInputError

GRAVITY = 9.81

# ---------------------------------------------------------------- geometry and
# inertia values that the vehicle file does not (yet) hold.  Each one is an
# assumption [A] or a recalled literature value [R]; proposed as optional keys
# of the vehicle file (see the report of issue 4).
PRIMARY_HALF_SPACING = 1.0        # [A] y of axleboxes / primary springs and dampers (2.0 m spacing, usual)
AIR_SPRING_HALF_SPACING = 1.0     # [A] y of the air springs; the car-body FE has its seats at y = +-1.0
YAW_DAMPER_HALF_SPACING = 1.35    # [A] y of the yaw dampers; the car-body FE has its brackets there
PRIMARY_LATERAL_STIFFNESS = 10.0e6  # [A] per axle (5 MN/m per axlebox), HS bogie guidance, N/m
PRIMARY_DAMPER_LENGTH = 0.35      # [A] vertical distance axlebox seat -> bogie damper seat, m (geometry only)
BOGIE_ROLL_INERTIA = 1700.0       # [R] kg m^2, Manchester benchmark bogie frame (Iwnicki 1998): 1722
BOGIE_YAW_INERTIA = 3000.0        # [R] kg m^2, same source: 3067
WHEELSET_ROLL_INERTIA = 1120.0    # [R] kg m^2 (roll = yaw), Manchester benchmark wheelset; axleboxes added
WHEELSET_SPIN_INERTIA = 112.0     # [R] kg m^2 about the axle, Manchester benchmark wheelset
CONVERTER_HORIZONTAL_RATIO = 2.2  # [R] hanger horizontal/vertical stiffness: lateral converter modes above 12 Hz, "preferably close to 14 Hz" (Hindawi S&V 2021, art. 6509950), i.e. (14 / 9.5)^2
MAXWELL_INTERNAL_MASS = 1.0       # [A] kg, the negligible mass of a Maxwell element's internal point
CONTACT_DAMPING_RATIO = 0.05      # [A] of the wheel-on-Hertz-spring mode (stands for the track damping)

YAW_DAMPER_MODELS = ("maxwell", "kelvin-voigt")
AIR_SPRING_MODELS = ("reservoir", "kelvin-voigt")
WHEELSET_MODELS = ("hertz", "prescribed")
LONGITUDINAL_MODELS = ("creep", "fixed")
CONVERTER_MODELS = ("elastic", "stiff", "none")
SURGE_MODELS = ("free", "fixed")
from ..run import SUSPENSIONS as SUSPENSION_MODELS  # noqa: E402  (one list of choices)
SPEED_RANGE_KMH = validate.SPEED_KMH          # the one speed limit of saps

RIGID = ("x", "y", "z", "rx", "ry", "rz")


@dataclass(frozen=True)
class DetailedOptions:
    """Modelling options of :func:`build_detailed` (the defaults are the full model).

    Attributes
    ----------
    air_spring : {"reservoir", "kelvin-voigt"}
        Reservoir: the air spring's auxiliary-reservoir branch as a vertical
        Maxwell element (``secondary.reservoir_stiffness`` in series with
        ``secondary.orifice_damping``, internal point of negligible mass).
        Kelvin-Voigt: its equivalent at ``secondary.equivalent_frequency``
        added to the air spring (the 7-DOF assumption,
        :func:`saps.reduced.secondary_vertical`).
    yaw_damper : {"maxwell", "kelvin-voigt"}
        Maxwell: a real series spring ``series_stiffness`` and dashpot
        ``damping`` with an internal point of negligible mass (its
        coordinate is the Maxwell state).  Kelvin-Voigt: the equivalent
        parallel spring/dashpot of :func:`saps.reduced.maxwell_equivalent`
        at ``yaw_damper.equivalent_frequency`` (the 7-DOF assumption).
    wheelsets : {"hertz", "prescribed"}
        ``"prescribed"``: rigid wheelsets held on the rail in every
        coordinate (vertical = rail level), no contact elements (7-DOF).
    wheelset_longitudinal : {"creep", "fixed"}
        How a Hertz wheelset is held longitudinally.
    wheelset_spin : bool
        Wheel rotation is a DOF (creep on the contact-point slip); if False
        the creep damps the surge velocity to ground.
    converter : {"elastic", "stiff", "none"}
        The converter box on its elastic hangers; on hangers 10x stiffer
        (mount frequency x 10, a rigidly mounted box); or not modelled (its
        mass must then be in the car-body, as in :func:`beam_carbody`).
    planar : bool
        Hold the lateral, roll and yaw coordinates of every rigid body (the
        car-body's flexible modes stay free).
    carbody_surge, bogie_surge : {"free", "fixed"}
        ``"fixed"`` holds the longitudinal position of the car-body centre
        of gravity / of the bogie frames (the 7-DOF models have no surge).
    air_spring_horizontal : bool
        Longitudinal and lateral air-spring stiffness (off: vertical only).
    primary_longitudinal, primary_lateral : bool
        Primary longitudinal / lateral stiffness (off: vertical only).
    carbody_damping_ratio : float or None
        Modal damping of every flexible car-body mode; ``None`` uses
        ``carbody.bending_damping_ratio`` (0.03, the paper's calibration).
    carbody_frequency_scale : float
        Scales every flexible car-body frequency (modal stiffness x scale^2,
        shapes unchanged: a uniform change of the Young's moduli), for
        sensitivity studies without rebuilding the FE modes.
    contact_damping_ratio : float
        See :data:`CONTACT_DAMPING_RATIO`.
    gravity : float
        m/s^2.
    suspension : {"fast", "connectors"}
        How the model is evaluated (the vehicle is the same): ``"fast"``
        collects the linear elements into one generalised force about the
        static equilibrium, evaluates the Hertz contacts in C++ and logs
        the channels without Exudyn sensors (:mod:`saps.detailed.fastpath`);
        ``"connectors"``, the reference path, evaluates every element as its
        own Exudyn connector with its exact geometry.
    """

    air_spring: str = "reservoir"
    yaw_damper: str = "maxwell"
    wheelsets: str = "hertz"
    wheelset_longitudinal: str = "creep"
    wheelset_spin: bool = True
    converter: str = "elastic"
    planar: bool = False
    carbody_surge: str = "free"
    bogie_surge: str = "free"
    air_spring_horizontal: bool = True
    primary_longitudinal: bool = True
    primary_lateral: bool = True
    carbody_damping_ratio: float | None = None
    carbody_frequency_scale: float = 1.0
    contact_damping_ratio: float = CONTACT_DAMPING_RATIO
    gravity: float = GRAVITY
    suspension: str = "fast"

    def check(self) -> "DetailedOptions":
        choices = {"air_spring": AIR_SPRING_MODELS, "yaw_damper": YAW_DAMPER_MODELS,
                   "wheelsets": WHEELSET_MODELS,
                   "wheelset_longitudinal": LONGITUDINAL_MODELS, "converter": CONVERTER_MODELS,
                   "carbody_surge": SURGE_MODELS, "bogie_surge": SURGE_MODELS,
                   "suspension": SUSPENSION_MODELS}
        for key, allowed in choices.items():
            if getattr(self, key) not in allowed:
                raise SapsInputError("unknown option value", key=key, value=getattr(self, key),
                                     allowed=", ".join(allowed))
        for key in ("wheelset_spin", "planar", "air_spring_horizontal", "primary_longitudinal",
                    "primary_lateral"):
            if not isinstance(getattr(self, key), (bool, np.bool_)):
                raise SapsInputError("option must be True or False", key=key,
                                     value=getattr(self, key))
        z = self.carbody_damping_ratio
        if z is not None and not (0 <= z < 1):
            raise SapsInputError("damping ratio out of range", key="carbody_damping_ratio",
                                 value=z, allowed="0 <= value < 1")
        if not (0.2 <= self.carbody_frequency_scale <= 5.0):
            raise SapsInputError("frequency scale out of range", key="carbody_frequency_scale",
                                 value=self.carbody_frequency_scale, allowed="0.2 .. 5")
        if not (0 <= self.contact_damping_ratio < 1):
            raise SapsInputError("damping ratio out of range", key="contact_damping_ratio",
                                 value=self.contact_damping_ratio, allowed="0 <= value < 1")
        if not (0 < self.gravity < 100):
            raise SapsInputError("gravity out of range", key="gravity", value=self.gravity,
                                 allowed="0 < g < 100 m/s^2")
        if not self.planar and not (self.air_spring_horizontal and self.primary_longitudinal
                                    and self.primary_lateral):
            raise SapsInputError("without horizontal air-spring or primary stiffness the lateral "
                                 "and yaw motions have no restoring force; use planar=True",
                                 key="planar", value=self.planar, allowed="True")
        if (not self.primary_longitudinal and self.wheelsets == "hertz"
                and self.wheelset_longitudinal == "creep"):
            raise SapsInputError("a wheelset held only by creep needs the primary longitudinal "
                                 "stiffness", key="primary_longitudinal", value=False,
                                 allowed="True, or wheelset_longitudinal='fixed'")
        return self


#: The options that make the detailed builder describe the 7-DOF-Coupling
#: model (with :func:`beam_carbody` as the car-body): the cross-check of
#: issue 4.  Rigid wheelsets on the rail, Kelvin-Voigt yaw dampers and air
#: springs, no
#: converter elasticity, vertical-plane motion with no car-body/bogie surge,
#: no horizontal stiffness except the traction links and yaw dampers.
CROSS_CHECK_OPTIONS = dict(yaw_damper="kelvin-voigt", air_spring="kelvin-voigt",
                           wheelsets="prescribed", converter="none",
                           planar=True, carbody_surge="fixed", bogie_surge="fixed",
                           air_spring_horizontal=False, primary_longitudinal=False,
                           primary_lateral=False)


def make_options(options=None, **kwargs) -> DetailedOptions:
    """A checked :class:`DetailedOptions` from an instance, a dict and/or keywords."""
    if options is None:
        base = {}
    elif isinstance(options, DetailedOptions):
        base = dataclasses.asdict(options)
    elif isinstance(options, dict):
        base = dict(options)
    else:
        raise SapsInputError("options must be a DetailedOptions or a dict", key="options",
                             value=type(options).__name__)
    base.update(kwargs)
    names = {f.name for f in dataclasses.fields(DetailedOptions)}
    unknown = sorted(set(base) - names)
    if unknown:
        raise SapsInputError("unknown option", key=unknown[0], value=base[unknown[0]],
                             allowed=", ".join(sorted(names)))
    return DetailedOptions(**base).check()




def check_speed(speed) -> float:
    """The running speed [m/s] as a float, within :data:`SPEED_RANGE_KMH`."""
    try:
        v = float(speed)
    except (TypeError, ValueError):
        raise SapsInputError("speed must be a number (m/s)", key="speed", value=speed) from None
    lo, hi = SPEED_RANGE_KMH
    if not np.isfinite(v) or not (lo <= v * 3.6 <= hi):
        raise SapsInputError("speed out of range", key="speed", value=speed,
                             allowed=f"{lo / 3.6:.3g}..{hi / 3.6:.4g} m/s ({lo:g}..{hi:g} km/h)")
    return v

