r"""The detailed vehicle model in Exudyn: the stand-in for the paper's FMBS (§3.1).

One flexible car-body (``ObjectFFRFreducedOrder`` from the car-body modes),
two rigid bogie frames, four rigid wheelsets (each with its two axleboxes),
an elastically suspended converter box, and every suspension element of
the vertical/longitudinal plane as a real 3-D force element::

    side view, x forward (left), z up; vehicle frame = global frame, origin at
    the car-body centre at top-of-rail level

                     converter (rigid box on 4 elastic hangers, under the floor)
   ____________________________[=====]______________________________________
  |  car-body: ObjectFFRFreducedOrder (rigid frame Rxyz + flexible modes q)  |
  |___AS__TL__YD_____________________________________________AS__TL__YD______|
      |   |   |  air springs AS (x,y,z stiffness, z damping)  |   |   |
      |  link  Maxwell yaw damper: bogie --Kd-- o --Cd-- car-body (o: 1-D
      |   |   |                            internal point of negligible mass)
   [  bogie 1 (rigid, 6 DOF)  ]                            [  bogie 2  ]
    P    P  primary: springs (x,y,z) + vertical dampers      P     P
   (o)  (o) wheelsets (rigid, x z roll spin; y and yaw held) (o)   (o)
   ~~~~~~~~ Hertz contact per wheel + longitudinal creep ~~~~~~~~~~~~~~~~~~
            rail level z_j(t) = z(s0 + V t + X_j): the track moves, the
            vehicle stays at x = 0

Conventions
-----------
* SI units; x forward, y left, z up; heights above top of rail.  Front
  bogie at X = +Lt, axle j at X_j = [Lt+Lw, Lt-Lw, -Lt+Lw, -Lt-Lw].
* Exudyn's Tait-Bryan rotation coordinates are used for every rigid node
  (``NodeRigidBodyRxyz``; ``ComputeLinearizedSystem`` is not reliable with
  rotation-vector nodes).  A positive ``ry`` turns +z towards +x, i.e. it is
  nose-**down**: the saps pitch (positive nose-up) is ``theta = -ry``.  For
  the wheelsets, ``ry`` is the perturbation of the rolling angle (forward
  rolling positive).
* Damper sign convention as :mod:`saps.damper`: elongation speed
  ``v_P = (bogie point) - (axlebox)`` vertical speed, ``F`` is the force on
  the bogie, positive up (a passive damper gives ``F = -c v_P``).

Wheel-rail
----------
Vertical: a Hertz spring per wheel, ``delta = G P^(2/3)`` with
``G = hertz_coefficient R^-0.149``, i.e. ``P = (delta/G)^(3/2)`` for
``delta > 0`` and ``P = 0`` otherwise (loss of contact, counted and reported
by :func:`simulate_detailed`), plus a small contact damping that stands for
the track damping that a rigid rail does not have.

Longitudinal: linearised Kalker creep, ``F = -f11 v_slip / V`` per wheel.
The wheel spin is a degree of freedom (the wheelset ``ry``): the slip is the
velocity of the wheel's contact point, ``v_slip = x_w' - R ry'``, so a
wheelset can surge by rolling and the creep acts as a damper between surge
and spin (this is what a SIMPACK wheelset with 6 DOF does).  With
``wheelset_spin=False`` the rolling speed is fixed (``ry`` held) and
``v_slip`` is the wheelset surge velocity: the creep becomes a damper of
``2 f11/V`` per wheelset to the ground, which over-restrains the surge at
8-12 Hz (see :mod:`saps.detailed.linear` for the comparison).  Lateral
guidance is not modelled: the wheelset lateral and yaw coordinates are held.

Static equilibrium
------------------
:func:`build_detailed` solves the static problem under gravity, then
preloads every spring (Cartesian offsets) and the Hertz contacts so that
the rigid-body geometry at rest is the nominal one; the car-body keeps its
elastic sag (modal coordinates).  The equilibrium is the initial state of
every run and the linearisation point of :mod:`saps.detailed.linear`.

Only :mod:`saps.detailed` imports exudyn.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import scipy.sparse as sps

from ..errors import SapsInputError, SimulationError
from ..params import VehicleParams
from ..reduced import beam_mode, maxwell_equivalent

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
CONVERTER_BOX = (3.0, 2.2, 0.8)   # [A] converter box length, width, height (m), for its inertia
CONVERTER_HORIZONTAL_RATIO = 1.0  # [A] hanger horizontal/vertical stiffness (rubber mounts)
MAXWELL_INTERNAL_MASS = 1.0       # [A] kg, the negligible mass of a Maxwell element's internal point
CONTACT_DAMPING_RATIO = 0.05      # [A] of the wheel-on-Hertz-spring mode (stands for the track damping)

YAW_DAMPER_MODELS = ("maxwell", "kelvin-voigt")
WHEELSET_MODELS = ("hertz", "prescribed")
LONGITUDINAL_MODELS = ("creep", "fixed")
CONVERTER_MODELS = ("elastic", "stiff", "none")
SURGE_MODELS = ("free", "fixed")
SPEED_RANGE_KMH = (1.0, 400.0)

RIGID = ("x", "y", "z", "rx", "ry", "rz")


@dataclass(frozen=True)
class DetailedOptions:
    """Modelling options of :func:`build_detailed` (the defaults are the full model).

    Attributes
    ----------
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
    """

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

    def check(self) -> "DetailedOptions":
        choices = {"yaw_damper": YAW_DAMPER_MODELS, "wheelsets": WHEELSET_MODELS,
                   "wheelset_longitudinal": LONGITUDINAL_MODELS, "converter": CONVERTER_MODELS,
                   "carbody_surge": SURGE_MODELS, "bogie_surge": SURGE_MODELS}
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
#: issue 4.  Rigid wheelsets on the rail, Kelvin-Voigt yaw dampers, no
#: converter elasticity, vertical-plane motion with no car-body/bogie surge,
#: no horizontal stiffness except the traction links and yaw dampers.
CROSS_CHECK_OPTIONS = dict(yaw_damper="kelvin-voigt", wheelsets="prescribed", converter="none",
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


# ------------------------------------------------------------------ car-body
@dataclass(frozen=True)
class BeamCarbody:
    """A car-body whose single flexible mode is the Euler-beam mode of Eq. 6.

    Same interface as :class:`saps.detailed.carbody.CarbodyModes` (``fem``,
    ``nodes``, ``mounts``), built without any FE mesh: massive nodes carry
    the rigid-body inertia and the modal mass, massless nodes at the mounts
    and sensors carry the beam mode ``w = Y(x) q`` with the longitudinal
    component ``(Hcb - z) dw/dX`` of Eq. 1.  See :func:`beam_carbody`.
    """

    fem: Any
    nodes: np.ndarray
    mounts: dict
    frequencies_hz: np.ndarray
    mass: float
    description: str = ""


BEAM_SEAT_HEIGHT = 1.0       # [A] air-spring seat under the beam car-body, m
BEAM_FLOOR_HEIGHT = 1.25     # [A] floor level of the beam car-body, m
BEAM_CONVERTER_HANGERS = ((1.5, 0.8), (1.5, -0.8), (-1.5, 0.8), (-1.5, -0.8))  # [A] (X, y), m
BEAM_CONVERTER_HANGER_HEIGHT = 1.0  # [A] m
BEAM_MASS_HALF_WIDTH = 1.0   # [A] y of the two lines of mass nodes (roll inertia M b^2)


def beam_carbody(params: VehicleParams, *, mass: float | None = None,
                 pitch_inertia: float | None = None, bending_frequency: float | None = None,
                 n_nodes: int = 41) -> BeamCarbody:
    """The Euler-beam car-body of the 7-DOF models as a car-body for :func:`build_detailed`.

    Parameters
    ----------
    params : VehicleParams
    mass, pitch_inertia, bending_frequency : float, optional
        Default: ``carbody.mass`` (converter included, as in the 7-DOF
        models), ``carbody.pitch_inertia``, ``carbody.bending_frequency``.
        The modal mass of the beam mode is ``mass`` (``int Y^2 dx = L``).
    n_nodes : int
        Mass nodes per line (two lines at y = +-1 m, at the CG height).

    Notes
    -----
    The mass nodes are spread evenly over ``+-a`` with ``a`` chosen so that
    the pitch inertia is exact.  Their vertical mode values are ``Y``
    shifted and scaled so that the mode is mass-orthogonal to the rigid
    motion and its modal mass is ``mass``; these values only carry the
    generalised mass.  The mode seen by the suspension and the sensors is
    exactly Eq. 6 at the massless mount nodes (neutral axis at Hcb).
    """
    from exudyn.FEM import FEMinterface

    c = params.carbody
    M = float(c.mass if mass is None else mass)
    J = float(c.pitch_inertia if pitch_inertia is None else pitch_inertia)
    f1 = float(c.bending_frequency if bending_frequency is None else bending_frequency)
    if M <= 0 or J <= 0 or f1 <= 0 or n_nodes < 3:
        raise SapsInputError("beam car-body needs mass, pitch inertia, frequency > 0 and "
                             ">= 3 nodes", key="beam_carbody", value=(M, J, f1, n_nodes))
    Lc, Lt, Hcb, Hcg = c.length, c.half_pivot_distance, c.neutral_axis_height, c.cg_height
    n = int(n_nodes)
    a = np.sqrt(3 * (n - 1) * J / (M * (n + 1)))
    xs = np.linspace(-a, a, n)
    nodes, psi_z, psi_x, masses = [], [], [], []
    ym, _ = beam_mode(Lc / 2 - xs, Lc)
    m_node = M / (2 * n)
    for side in (1, -1):
        for x, y in zip(xs, ym):
            nodes.append((x, side * BEAM_MASS_HALF_WIDTH, Hcg))
            psi_z.append(y)
            psi_x.append(0.0)
            masses.append(m_node)
    n_mass = len(nodes)
    pz = np.array(psi_z)
    pz -= pz.mean()
    pz *= np.sqrt(M / (m_node * np.sum(pz**2)))
    psi_z[:n_mass] = list(pz)

    mounts: dict[str, list[int]] = {}

    def add(name, x, y, z):
        Y, dY = beam_mode(Lc / 2 - x, Lc)
        nodes.append((x, y, z))
        psi_z.append(float(Y))
        psi_x.append(float((Hcb - z) * (-dY)))     # (Hcb - h) dw/dX, dw/dX = -dY/dx
        masses.append(0.0)
        mounts.setdefault(name, []).append(len(nodes) - 1)

    for i, X in ((1, Lt), (2, -Lt)):
        for s in (1, -1):
            add(f"secondary_{i}", X, s * AIR_SPRING_HALF_SPACING, BEAM_SEAT_HEIGHT)
        add(f"traction_{i}", X, 0.0, params.traction_link.height)
        for s in (1, -1):
            add(f"yaw_{i}", X, s * YAW_DAMPER_HALF_SPACING, params.yaw_damper.height)
    for X, y in BEAM_CONVERTER_HANGERS:
        add("converter", X, y, BEAM_CONVERTER_HANGER_HEIGHT)
    for name, X in zip(("floor_front", "floor_centre", "floor_rear"),
                       params.sensors.carbody_positions):
        add(name, float(X), 0.0, BEAM_FLOOR_HEIGHT)

    nodes = np.array(nodes, float)
    N = len(nodes)
    psi = np.zeros((3 * N, 1))
    psi[0::3, 0] = psi_x
    psi[2::3, 0] = psi_z
    mdiag = np.repeat(np.array(masses), 3)
    Msp = sps.diags(mdiag).tocsr()
    Mpsi = mdiag[:, None] * psi
    m_modal = float(psi[:, 0] @ Mpsi[:, 0])
    w1 = 2 * np.pi * f1
    Ksp = sps.csr_matrix(Mpsi @ Mpsi.T * (w1**2 / m_modal))
    fem = FEMinterface()
    fem.nodes = {"Position": nodes}
    fem.massMatrix = Msp
    fem.stiffnessMatrix = Ksp
    fem.modeBasis = {"matrix": psi, "type": "NormalModes"}
    fem.eigenValues = np.array([w1**2])
    return BeamCarbody(fem=fem, nodes=nodes, mounts={k: np.array(v) for k, v in mounts.items()},
                       frequencies_hz=np.array([f1]), mass=M,
                       description=f"Euler beam, 1 mode {f1:g} Hz, {M:g} kg, Jc {J:g} kg m^2")


# ------------------------------------------------------------------ rail input
class _Rail:
    """Rail level and rate under each axle on a uniform time grid.

    The contact user functions read it by linear interpolation (plain Python
    lists: this runs ~50 times per step); the grid step is the time step, so
    the solver's evaluation times are grid points.  The irregularity is
    faded in by a half-cosine over ``ramp`` seconds.
    """

    def __init__(self, n_axles: int):
        self.h = 1.0
        self.n = 2
        self._set(np.zeros((2, n_axles)), np.zeros((2, n_axles)))

    def _set(self, z, dz):
        self.z, self.dz = np.asarray(z, float), np.asarray(dz, float)
        self._zl = [list(map(float, self.z[:, j])) for j in range(self.z.shape[1])]
        self._dzl = [list(map(float, self.dz[:, j])) for j in range(self.z.shape[1])]
        self._inv_h = 1.0 / self.h
        self._last = self.n - 1

    @classmethod
    def from_profile(cls, profile, speed, axle_positions, t_end, h, ramp):
        from .. import track
        self = cls(len(axle_positions))
        n = int(np.ceil(t_end / h)) + 3
        t = np.arange(n) * h
        zw, dzw = track.wheelset_inputs(profile, speed, t, axle_positions)
        if ramp > 0:
            u = np.clip(t / ramp, 0.0, 1.0)
            w = 0.5 * (1 - np.cos(np.pi * u))
            dw = np.where(u < 1.0, 0.5 * np.pi / ramp * np.sin(np.pi * u), 0.0)
            dzw = dzw * w + zw * dw
            zw = zw * w
        self.h, self.n = h, n
        self._set(zw.T, dzw.T)
        return self

    def at(self, t: float, j: int):
        s = t * self._inv_h
        i = int(s)
        z, dz = self._zl[j], self._dzl[j]
        if i >= self._last:
            return z[-1], dz[-1]
        if i < 0:
            return z[0], dz[0]
        w = s - i
        return z[i] + w * (z[i + 1] - z[i]), dz[i] + w * (dz[i + 1] - dz[i])


#: the rigid bodies (6 coordinates each) the semi-active forces act on, in the
#: order of the generalised force vector J^T f
SEMI_ACTIVE_FORCE_BODIES = ("bogie1", "bogie2", "wheelset1", "wheelset2", "wheelset3",
                            "wheelset4")


class _RailHolder:
    """The current :class:`_Rail` of a model (see ``DetailedModel._rail_holder``)."""

    __slots__ = ("current",)

    def __init__(self):
        self.current = None


# ------------------------------------------------------------------ the model
@dataclass
class DetailedModel:
    """The assembled detailed model: one Exudyn system and its index maps.

    Attributes
    ----------
    SC, mbs : exudyn.SystemContainer, exudyn.MainSystem
    params : VehicleParams
    options : DetailedOptions
    speed : float
        m/s (creep coefficients and track input).
    semi_active : bool
    carbody : object
        The car-body modes object the model was built from.
    nodes, objects, markers, sensors : dict[str, int]
        Named Exudyn indices (see :attr:`dampers`, :attr:`contacts` for
        the ordered element lists).
    coords : tuple[str]
        Name of every ODE2 coordinate, in Exudyn's order (``"bogie1.z"``,
        ``"carbody.q3"``, ``"yaw_damper_1L.s"``, ...).
    groups : dict[str, tuple[str]]
        Participation groups over ``coords`` (see :mod:`saps.detailed.linear`).
    dampers : list[int]
        The 8 primary vertical damper objects, wheelset 1 left, right,
        wheelset 2 left, ... (``ObjectConnectorSpringDamper``).
    contacts : list[tuple[int, int]]
        (Hertz object, creep object) per wheel, same order as the dampers.
    static : dict
        Static equilibrium: wheel loads, Newton iterations, car-body sag.
    """

    SC: Any
    mbs: Any
    params: VehicleParams
    options: DetailedOptions
    speed: float
    semi_active: bool
    carbody: Any
    track_profile: Any = None
    nodes: dict = field(default_factory=dict)
    objects: dict = field(default_factory=dict)
    markers: dict = field(default_factory=dict)
    sensors: dict = field(default_factory=dict)
    coords: tuple = ()
    groups: dict = field(default_factory=dict)
    dampers: list = field(default_factory=list)
    contacts: list = field(default_factory=list)
    axle_positions: np.ndarray = field(default_factory=lambda: np.zeros(4))
    wheel_names: tuple = ()
    static: dict = field(default_factory=dict)
    build_time_s: float = 0.0
    # internals
    _static_constraints: list = field(default_factory=list, repr=False)
    # The rail input sits in a holder that the contact user functions keep: a
    # closure over the model itself would make a reference cycle through
    # Exudyn's C++ side (model -> mbs -> user function -> model) that Python's
    # garbage collector cannot see, so no model would ever be freed (a sweep
    # worker grew by ~110 MB per 20 s case).
    _rail_holder: Any = field(default_factory=lambda: _RailHolder(), repr=False)
    _hertz: dict = field(default_factory=dict, repr=False)
    _J_damper: Any = field(default=None, repr=False)
    _J_sensor: Any = field(default=None, repr=False)
    _ffrf: dict = field(default_factory=dict, repr=False)
    _damper_force: Any = field(default=None, repr=False)
    _damper_map: Any = field(default=None, repr=False)

    @property
    def _rail(self):
        return self._rail_holder.current

    @_rail.setter
    def _rail(self, rail):
        self._rail_holder.current = rail

    # ---- coordinates
    @property
    def n_coordinates(self) -> int:
        return len(self.coords)

    def coordinate_index(self, name: str) -> int:
        try:
            return self.coords.index(name)
        except ValueError:
            raise SapsInputError("unknown coordinate", key="coordinate", value=name,
                                 allowed="one of model.coords") from None

    def q(self):
        """Current ODE2 coordinates (displacements from the reference)."""
        return np.asarray(self.mbs.systemData.GetODE2Coordinates())

    # ---- semi-active dampers: the cheap interface of the pre-step hook
    def damper_speeds(self, q_t=None) -> np.ndarray:
        """Elongation speeds v_P of the 8 primary dampers [m/s] (bogie minus
        axlebox vertical speed), from the current velocities by the linear
        kinematic map at the nominal geometry."""
        if q_t is None:
            q_t = self.mbs.systemData.GetODE2Coordinates_t()
        return self._J_damper @ np.asarray(q_t)

    def set_damper_forces(self, forces) -> None:
        """Set the forces of the 8 semi-active dampers [N], on the bogie,
        positive up (the :mod:`saps.damper` convention), held until the
        next call.  Only with ``semi_active=True``."""
        if not self.semi_active:
            raise SapsInputError("damper forces can only be set on a semi-active model",
                                 key="semi_active", value=False, allowed="True")
        f = np.array(forces, float)
        # (the sum is finite only if every force is: the cheap test of this hot path)
        if f.shape != (len(self.dampers),) or not math.isfinite(f.sum()):
            raise SapsInputError("need one finite force per damper", key="forces",
                                 value=f.tolist(), allowed=f"{len(self.dampers)} finite values")
        # virtual power f . v_P with v_P = J q_t: generalised forces J^T f
        self.mbs.SetObjectParameter(self.objects["semi_active_forces"], "forceVector",
                                    self._damper_map @ f)
        self._damper_force = f

    def damper_forces(self) -> np.ndarray:
        """Forces of the 8 dampers on the bogie [N] (semi-active: as last set;
        passive: ``-c v_P``)."""
        if self.semi_active:
            return np.zeros(len(self.dampers)) if self._damper_force is None else \
                self._damper_force.copy()
        c = self.params.primary.vertical_damping / 2
        return -c * self.damper_speeds()

    def measurements(self, q_tt=None) -> np.ndarray:
        """The 7 accelerometers of Fig. 9 [m/s^2]: car-body floor front,
        centre, rear, bogie 1 front, rear, bogie 2 front, rear (vertical),
        from the current accelerations by the linear map at the nominal
        geometry."""
        if q_tt is None:
            q_tt = self.mbs.systemData.GetODE2Coordinates_tt()
        return self._J_sensor @ np.asarray(q_tt)

    def wheel_loads(self) -> np.ndarray:
        """Vertical wheel-rail forces [N], 8 wheels (order of :attr:`wheel_names`),
        in the current configuration (static equilibrium after building)."""
        if self.options.wheelsets == "prescribed":
            return self._prescribed_wheel_loads()
        out = []
        for o, _ in self.contacts:
            f = self.mbs.GetObjectOutput(o, self._exu.OutputVariableType.Force)
            out.append(-f[2])
        return np.array(out)

    def _prescribed_wheel_loads(self):
        """Constraint forces of the prescribed wheelsets (vertical), split in two."""
        exu = self._exu
        out = []
        for j in range(4):
            o = self.objects[f"wheelset{j + 1}.hold.z"]
            f = float(self.mbs.GetObjectOutput(o, exu.OutputVariableType.Force))
            out += [f / 2, f / 2]
        return np.array(out)

    @property
    def _exu(self):
        import exudyn
        return exudyn

    def total_mass(self) -> float:
        """Mass that rests on the wheels, from the parameters: car-body (with
        converter), bogie frames, wheelsets with axleboxes [kg]."""
        p = self.params
        return p.carbody.mass + 2 * p.bogie.mass + 4 * (p.wheelset.mass + 2 * p.wheelset.axlebox_mass)

    def summary(self) -> dict:
        return {"speed_kmh": self.speed * 3.6, "semi_active": self.semi_active,
                "options": dataclasses.asdict(self.options), "n_ode2": self.n_coordinates,
                "n_carbody_modes": int(self._ffrf.get("n_modes", 0)),
                "carbody": getattr(self.carbody, "description", type(self.carbody).__name__),
                "static": {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                           for k, v in self.static.items()},
                "build_time_s": self.build_time_s}


def _hertz_G(params):
    return params.wheel_rail.hertz_coefficient * params.wheelset.wheel_radius ** (-0.149)


def _check_speed(speed):
    try:
        v = float(speed)
    except (TypeError, ValueError):
        raise SapsInputError("speed must be a number (m/s)", key="speed", value=speed) from None
    lo, hi = SPEED_RANGE_KMH
    if not np.isfinite(v) or not (lo <= v * 3.6 <= hi):
        raise SapsInputError("speed out of range", key="speed", value=speed,
                             allowed=f"{lo / 3.6:.3g}..{hi / 3.6:.4g} m/s ({lo:g}..{hi:g} km/h)")
    return v


def _carbody_nodes(carbody) -> np.ndarray:
    nodes = getattr(carbody, "nodes", None)
    if nodes is None:
        nodes = carbody.fem.GetNodePositionsAsArray()
    return np.asarray(nodes, float)


def _mount_points(carbody, name, nodes):
    """The points of a mount: list of (position, marker node list).

    ``mounts[name]`` holds one node per point (exactly at the point); when
    the car-body provides ``mount_patches[name]`` (one list of face nodes per
    point) the marker spreads the force over that patch.
    """
    idx = [int(i) for i in np.atleast_1d(carbody.mounts[name])]
    patches = getattr(carbody, "mount_patches", None) or {}
    patch = patches.get(name) if hasattr(patches, "get") else None
    out = []
    for k, i in enumerate(idx):
        nodes_k = [i]
        if patch is not None and k < len(patch) and len(np.atleast_1d(patch[k])):
            nodes_k = [int(j) for j in np.atleast_1d(patch[k])]
        # the marker acts at the patch average: the element's other end goes there too
        out.append((nodes[nodes_k].mean(axis=0), nodes_k))
    return out


def _by_side(points):
    """{'L': point, 'R': point, 'C': point} by the sign of y."""
    out = {}
    for pt, nd in points:
        s = "L" if pt[1] > 0.05 else ("R" if pt[1] < -0.05 else "C")
        if s in out:
            raise SapsInputError("two mount points on the same side", source="carbody",
                                 key="mounts", value=s)
        out[s] = (pt, nd)
    return out


FFRF_CACHE_VERSION = "ffrf-rxyz-1"
_FFRF_MEMORY: dict = {}
_FFRF_ARRAYS = ("modeBasis", "massMatrixReduced", "stiffnessMatrixReduced", "infoList", "xRef",
                "inertiaLocal", "Mtt", "totalMass", "chiU", "chiUtilde", "mPsiTildePsi",
                "mPsiTildePsiTilde", "mPhitTPsi", "mPhitTPsiTilde", "mXRefTildePsi",
                "mXRefTildePsiTilde")


def _ffrf_interface(carbody, exu, Interface):
    """``ObjectFFRFreducedOrderInterface(fem)`` with Tait-Bryan (Rxyz) frame node.

    Its constant FFRF matrices take ~4 s for the 25 000-node car-body; they
    are cached in memory and, when the car-body modes come from the disk
    cache of :func:`saps.detailed.carbody.carbody_modes` (attributes
    ``key`` and ``cache_path``), in a file beside it (``ffrf-<key>.npz``,
    numeric arrays only), read back with the interface's own
    ``SetWithDictionary``.
    """
    key = getattr(carbody, "key", "") or ""
    cpath = getattr(carbody, "cache_path", None)
    tag = f"{key}-{FFRF_CACHE_VERSION}" if key else ""
    if tag and tag in _FFRF_MEMORY:
        return _FFRF_MEMORY[tag]
    path = None
    if tag and cpath is not None:
        from pathlib import Path
        path = Path(cpath).parent / f"ffrf-{tag}.npz"
        if path.exists():
            try:
                with np.load(path, allow_pickle=False) as z:
                    data = {k: z[k] for k in _FFRF_ARRAYS}
                    data["trigList"] = z["trigList"]
                    data["rigidBodyNodeType"] = str(z["rigidBodyNodeType"])
                data["totalMass"] = float(data["totalMass"])
                data["postProcessingModes"] = {}
                cms = Interface()
                cms.SetWithDictionary(data)
                if str(cms.rigidBodyNodeType) == str(exu.NodeType.RotationRxyz):
                    _FFRF_MEMORY[tag] = cms
                    return cms
            except Exception:          # damaged or foreign file: rebuild and overwrite
                pass
    cms = Interface(carbody.fem, rigidBodyNodeType=exu.NodeType.RotationRxyz)
    if tag:
        _FFRF_MEMORY[tag] = cms
    if path is not None and not getattr(cms, "postProcessingModes", None):
        import io
        from ..io import atomic_write_bytes
        d = cms.GetDictionary()
        out = {k: np.asarray(d[k]) for k in _FFRF_ARRAYS}
        out["trigList"] = np.asarray(d["trigList"], dtype=np.int64)
        out["rigidBodyNodeType"] = np.array(str(d["rigidBodyNodeType"]))
        buf = io.BytesIO()
        np.savez(buf, **out)
        try:
            atomic_write_bytes(path, buf.getvalue())
        except OSError:
            pass                          # a read-only cache only costs time
    return cms


def add_maxwell(mbs, marker0, marker1, position, stiffness: float, damping: float,
                axis: int = 0, mass: float = MAXWELL_INTERNAL_MASS) -> dict:
    """Add a Maxwell element (spring ``stiffness`` in series with a dashpot
    ``damping``) acting along the global ``axis`` between two position markers.

    The series point is a 1-D body of negligible ``mass`` at ``position``
    moving along ``axis`` (``ObjectMass1D``); its coordinate is the Maxwell
    internal state, so the element needs no ODE1 state and the ODE2
    linearisation/eigenvalue routines see it.  ``marker0 --spring-- o
    --dashpot-- marker1``.  The complex stiffness is
    ``K(iw) = Kd Cd iw / (Kd + Cd iw)`` (plus ``-w^2 mass`` effects, i.e.
    negligible below ``sqrt(Kd/mass)``).

    Returns
    -------
    dict with ``node``, ``body``, ``marker``, ``spring``, ``dashpot`` indices.
    """
    import exudyn.itemInterface as eii
    if axis not in (0, 1, 2):
        raise SapsInputError("axis must be 0, 1 or 2", key="axis", value=axis)
    rot = np.eye(3)[:, [axis, (axis + 1) % 3, (axis + 2) % 3]]   # body x -> global axis
    n1 = mbs.AddNode(eii.Node1D(referenceCoordinates=[0.0]))
    o1 = mbs.AddObject(eii.ObjectMass1D(mass=float(mass), nodeNumber=n1,
                                        referencePosition=list(map(float, position)),
                                        referenceRotation=rot.tolist()))
    mint = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=o1, localPosition=[0.0, 0.0, 0.0]))
    k = [0.0, 0.0, 0.0]
    d = [0.0, 0.0, 0.0]
    k[axis], d[axis] = float(stiffness), float(damping)
    osp = mbs.AddObject(eii.ObjectConnectorCartesianSpringDamper(markerNumbers=[marker0, mint],
                                                                 stiffness=k))
    oda = mbs.AddObject(eii.ObjectConnectorCartesianSpringDamper(markerNumbers=[mint, marker1],
                                                                 damping=d))
    return {"node": n1, "body": o1, "marker": mint, "spring": osp, "dashpot": oda}


def build_detailed(params: VehicleParams, carbody=None, *, speed: float, track_profile=None,
                   semi_active: bool = False, options=None, **option_kwargs) -> DetailedModel:
    """Assemble the detailed vehicle model and solve its static equilibrium.

    Parameters
    ----------
    params : VehicleParams
    carbody : CarbodyModes-like, optional
        Object with ``fem`` (an ``exudyn.FEM.FEMinterface`` holding the mode
        basis), ``nodes`` (n x 3, vehicle frame) and ``mounts`` (name ->
        node indices: ``secondary_1/2``, ``traction_1/2``, ``yaw_1/2``,
        ``converter``, ``floor_front/centre/rear``).  Default:
        ``saps.detailed.carbody.carbody_modes(params)``; see also
        :func:`beam_carbody`.
    speed : float
        Running speed [m/s] (creep damping ``f11/V``, track input).
    track_profile : saps.track.Profile, optional
        The track for :func:`simulate_detailed` (default: a perfect track).
    semi_active : bool
        Replace the passive primary vertical dampers by force elements
        whose forces the pre-step hook sets (:meth:`DetailedModel.set_damper_forces`).
    options : DetailedOptions or dict, optional
        Modelling options; also accepted as keywords (``yaw_damper=...``).
        :data:`CROSS_CHECK_OPTIONS` gives the 7-DOF-Coupling configuration.

    Returns
    -------
    DetailedModel
        At its static equilibrium (initial state of every run).

    Raises
    ------
    SapsInputError
        Bad speed, unknown option or value, incomplete car-body object.
    SimulationError
        The static equilibrium could not be found.
    """
    import exudyn as exu
    import exudyn.itemInterface as eii
    from exudyn.FEM import ObjectFFRFreducedOrderInterface

    wall0 = _time.perf_counter()
    if not isinstance(params, VehicleParams):
        raise SapsInputError("params must be a VehicleParams (saps.params.load_vehicle)",
                             key="params", value=type(params).__name__)
    opt = make_options(options, **option_kwargs)
    V = _check_speed(speed)
    if not isinstance(semi_active, (bool, np.bool_)):
        raise SapsInputError("semi_active must be True or False", key="semi_active",
                             value=semi_active)
    if track_profile is not None:
        from ..track import Profile
        if not isinstance(track_profile, Profile):
            raise SapsInputError("track_profile must be a saps.track.Profile", key="track_profile",
                                 value=type(track_profile).__name__)
    if carbody is None:
        from .carbody import carbody_modes
        carbody = carbody_modes(params)
    for attr in ("fem", "mounts"):
        if not hasattr(carbody, attr):
            raise SapsInputError("car-body object lacks an attribute", key=f"carbody.{attr}",
                                 allowed="fem, mounts (CarbodyModes interface)")
    needed = ["secondary_1", "secondary_2", "traction_1", "traction_2", "yaw_1", "yaw_2",
              "floor_front", "floor_centre", "floor_rear"]
    if opt.converter != "none":
        needed.append("converter")
    missing = [m for m in needed if m not in carbody.mounts]
    if missing:
        raise SapsInputError("car-body has no such mount", key=f"carbody.mounts['{missing[0]}']",
                             allowed=", ".join(needed))

    p = params
    g = opt.gravity
    c, b, ws = p.carbody, p.bogie, p.wheelset
    Lt, Lw, R = c.half_pivot_distance, b.half_wheelbase, ws.wheel_radius
    Hb = b.cg_height
    X_bogie = np.array([Lt, -Lt])
    X_axle = np.array([Lt + Lw, Lt - Lw, -Lt + Lw, -Lt - Lw])
    sides = (("L", 1.0), ("R", -1.0))
    wheel_names = tuple(f"{j + 1}{s}" for j in range(4) for s, _ in sides)

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    model = DetailedModel(SC=SC, mbs=mbs, params=p, options=opt, speed=V,
                          semi_active=bool(semi_active), carbody=carbody,
                          track_profile=track_profile, axle_positions=X_axle,
                          wheel_names=wheel_names)
    model._rail = _Rail(4)
    N, O = model.nodes, model.objects
    coord_names: dict[int, list[str]] = {}       # node -> coordinate names

    ground = mbs.AddObject(eii.ObjectGround())
    O["ground"] = ground
    n_ground = mbs.AddNode(eii.NodePointGround())
    mk_ground_coord = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_ground, coordinate=0))

    def ground_marker(pos):
        return mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=ground, localPosition=list(pos)))

    def hold(name, node, k, static_only=False, offset=0.0, user=0):
        """Hold coordinate k of a node at its reference (+offset / user function)."""
        m = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=node, coordinate=k))
        o = mbs.AddObject(eii.ObjectConnectorCoordinate(markerNumbers=[mk_ground_coord, m],
                                                       offset=offset, offsetUserFunction=user))
        O[name] = o
        if static_only:
            model._static_constraints.append(o)
        return o

    def rigid_body(name, pos, mass, inertia):
        n = mbs.AddNode(eii.NodeRigidBodyRxyz(referenceCoordinates=list(pos) + [0, 0, 0]))
        o = mbs.AddObject(eii.ObjectRigidBody(mass=mass, inertia=list(inertia) + [0, 0, 0],
                                              nodeNumber=n))
        mm = mbs.AddMarker(eii.MarkerBodyMass(bodyNumber=o))
        mbs.AddLoad(eii.LoadMassProportional(markerNumber=mm, loadVector=[0, 0, -g]))
        N[name], O[name] = n, o
        coord_names[n] = [f"{name}.{r}" for r in RIGID]
        if opt.planar:
            for k in (1, 3, 5):
                hold(f"{name}.planar.{RIGID[k]}", n, k)
        return n, o

    def body_marker(o, local):
        return mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=o, localPosition=list(local)))

    def cartesian(name, m0, m1, k=(0, 0, 0), d=(0, 0, 0), uf=0):
        o = mbs.AddObject(eii.ObjectConnectorCartesianSpringDamper(
            markerNumbers=[m0, m1], stiffness=list(map(float, k)), damping=list(map(float, d)),
            springForceUserFunction=uf))
        O[name] = o
        return o

    # ---------------------------------------------------------------- car-body
    cnodes = _carbody_nodes(carbody)
    cms = _ffrf_interface(carbody, exu, ObjectFFRFreducedOrderInterface)
    ffrf = cms.AddObjectFFRFreducedOrder(mbs, positionRef=[0, 0, 0], gravity=[0, 0, -g],
                                         name="carbody")
    # the car-body must carry exactly the mass the vehicle file gives it: with the
    # converter modelled as a body the structure is carbody.mass - converter.mass
    m_expected = c.mass - (p.converter.mass if opt.converter != "none" else 0.0)
    if abs(cms.totalMass - m_expected) > 0.01 * m_expected:
        raise SapsInputError(
            f"car-body FE mass {cms.totalMass:.6g} kg does not match the vehicle file",
            key="carbody.mass", value=c.mass,
            allowed=f"FE mass = {m_expected:.6g} kg +- 1 % (carbody.mass"
                    + (" - converter.mass, the converter being a separate body)"
                       if opt.converter != "none" else ", converter included)"))
    o_cb = ffrf["oFFRFreducedOrder"]
    n_cb, n_q = ffrf["nRigidBody"], ffrf["nGenericODE2"]
    n_modes = int(cms.nModes)
    N["carbody"], N["carbody_modal"], O["carbody"] = n_cb, n_q, o_cb
    coord_names[n_cb] = [f"carbody.{r}" for r in RIGID]
    coord_names[n_q] = [f"carbody.q{i + 1}" for i in range(n_modes)]
    # modal damping of every flexible mode (the FE body has no damping of its own)
    zeta = c.bending_damping_ratio if opt.carbody_damping_ratio is None else opt.carbody_damping_ratio
    Mr, Kr = np.asarray(cms.massMatrixReduced), np.asarray(cms.stiffnessMatrixReduced)
    if opt.carbody_frequency_scale != 1.0:
        Kr = Kr * opt.carbody_frequency_scale**2
        mck = exu.MatrixContainer()
        mck.SetWithDenseMatrix(Kr, useDenseMatrix=False)
        mbs.SetObjectParameter(o_cb, "stiffnessMatrixReduced", mck)
    import scipy.linalg as sl
    w2, Vm = sl.eigh(Kr, Mr)
    wm = np.sqrt(np.clip(w2, 0, None))
    Dr = Mr @ Vm @ np.diag(2 * zeta * wm) @ Vm.T @ Mr
    Dr = 0.5 * (Dr + Dr.T)
    if zeta > 0:
        mc = exu.MatrixContainer()
        mc.SetWithDenseMatrix(Dr, useDenseMatrix=False)
        mbs.SetObjectParameter(o_cb, "dampingMatrixReduced", mc)
    model._ffrf = {"n_modes": n_modes, "frequencies_hz": wm / (2 * np.pi), "mass": cms.totalMass,
                   "cg": np.asarray(cms.chiU, float), "modeBasis": cms.modeBasis,
                   "n_rigid_coords": 6}
    if opt.planar:
        for k in (1, 3, 5):
            hold(f"carbody.planar.{RIGID[k]}", n_cb, k)
    if opt.carbody_surge == "fixed":
        # x of the centre of gravity: x0 + Hcg sin(ry) = 0  ->  x0 = -Hcg ry (linearised)
        m0 = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_cb, coordinate=0))
        m1 = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_cb, coordinate=4))
        O["carbody.surge"] = mbs.AddObject(eii.ObjectConnectorCoordinate(
            markerNumbers=[m0, m1], factor1=-float(cms.chiU[2])))

    # A mount patch acts at the average of its face nodes.  Exudyn evaluates a
    # multi-node MarkerSuperElementPosition node by node in every residual
    # (~0.4 us per node and marker: 14 patches of 9-17 nodes made ~85 % of the
    # residual time), so each patch gets one massless virtual mesh node whose
    # reference position and mode-shape rows are the patch averages.  The marker
    # position x_ref + Psi zeta is linear in the nodal rows, so this is exact;
    # the FFRF inertia invariants were computed from the real mass matrix and
    # do not see the virtual nodes.
    n_real = len(cnodes)
    virtual: dict[tuple, int] = {}
    psi0 = np.asarray(cms.modeBasis, float)

    def cb_marker(idx):
        idx = tuple(int(i) for i in np.atleast_1d(idx))
        if len(idx) == 1:
            node = idx[0]
        elif idx in virtual:
            node = virtual[idx]
        else:
            node = virtual[idx] = n_real + len(virtual)
        return mbs.AddMarker(eii.MarkerSuperElementPosition(
            bodyNumber=o_cb, meshNodeNumbers=[node], weightingFactors=[1.0]))

    # ---------------------------------------------------------------- bogies
    b_inertia = (BOGIE_ROLL_INERTIA, b.pitch_inertia, BOGIE_YAW_INERTIA)
    for i in range(2):
        name = f"bogie{i + 1}"
        n, o = rigid_body(name, (X_bogie[i], 0.0, Hb), b.mass, b_inertia)
        if opt.bogie_surge == "fixed":
            hold(f"{name}.surge", n, 0)

    # ---------------------------------------------------------------- wheelsets
    m_ws = ws.mass + 2 * ws.axlebox_mass
    I_roll = WHEELSET_ROLL_INERTIA + 2 * ws.axlebox_mass * PRIMARY_HALF_SPACING**2
    G = _hertz_G(p)
    b_c = p.wheel_rail.half_contact_distance
    P0 = g * model.total_mass() / 8                      # first guess of the wheel load
    delta0 = G * P0 ** (2 / 3)
    k_lin0 = 1.5 * P0 ** (1 / 3) / G
    c_contact = 2 * opt.contact_damping_ratio * np.sqrt(k_lin0 * m_ws / 2)
    c_creep = p.wheel_rail.longitudinal_creep_coefficient / V
    rail = model._rail_holder          # not the model: see DetailedModel._rail_holder

    def hertz_uf(j, c_ct):
        inv_G = 1.0 / G

        def uf(mbs_, t, item, d, v, k, dmp, off):
            zr, dzr = rail.current.at(t, j)
            delta = zr - d[2]          # d = (p_wheel - p_rail) - offset, offset_z = R + delta_ref
            if delta <= 0.0:
                return [0.0, 0.0, 0.0]
            F = (delta * inv_G) ** 1.5 + c_ct * (dzr - v[2])
            return [0.0, 0.0, -F if F > 0.0 else 0.0]
        return uf

    for j in range(4):
        name = f"wheelset{j + 1}"
        n, o = rigid_body(name, (X_axle[j], 0.0, R), m_ws, (I_roll, WHEELSET_SPIN_INERTIA, I_roll))
        if opt.wheelsets == "prescribed":
            def zfun(mbs_, t, item, off, j=j):
                return rail.current.at(t, j)[0]
            for k in range(6):
                if opt.planar and k in (1, 3, 5):
                    continue
                hold(f"{name}.hold.{RIGID[k]}", n, k, user=zfun if k == 2 else 0)
            continue
        if not opt.planar:
            hold(f"{name}.hold.y", n, 1)
            hold(f"{name}.hold.rz", n, 5)
        if opt.wheelset_longitudinal == "fixed":
            hold(f"{name}.hold.x", n, 0)
        else:
            hold(f"{name}.static.x", n, 0, static_only=True)
        if opt.wheelset_spin and opt.wheelset_longitudinal == "creep":
            hold(f"{name}.static.ry", n, 4, static_only=True)
        else:
            hold(f"{name}.hold.ry", n, 4)
        for s, sy in sides:
            wname = f"{j + 1}{s}"
            mg = ground_marker((X_axle[j], sy * b_c, 0.0))
            mw = body_marker(o, (0.0, sy * b_c, 0.0))
            oh = cartesian(f"contact_{wname}", mg, mw, uf=hertz_uf(j, c_contact))
            mbs.SetObjectParameter(oh, "offset", [0.0, 0.0, R + delta0])
            if opt.wheelset_longitudinal == "creep":
                mcp = body_marker(o, (0.0, sy * b_c, -R))      # contact point (slip velocity)
                ocr = cartesian(f"creep_{wname}", mg, mcp, d=(c_creep, 0, 0))
            else:
                ocr = None
            model.contacts.append((oh, ocr))
    model._hertz = {"G": G, "c_contact": c_contact, "c_creep": c_creep, "delta0": delta0}

    # ---------------------------------------------------------------- primary suspension
    kp = p.primary
    k_prim = (kp.longitudinal_stiffness / 2 if opt.primary_longitudinal else 0.0,
              PRIMARY_LATERAL_STIFFNESS / 2 if opt.primary_lateral else 0.0,
              kp.vertical_stiffness / 2)
    c_prim = 0.0 if semi_active else kp.vertical_damping / 2
    for j in range(4):
        i = j // 2
        ob, ow = O[f"bogie{i + 1}"], O[f"wheelset{j + 1}"]
        for s, sy in sides:
            y = sy * PRIMARY_HALF_SPACING
            mw = body_marker(ow, (0.0, y, 0.0))
            mb = body_marker(ob, (X_axle[j] - X_bogie[i], y, R - Hb))
            cartesian(f"primary_spring_{j + 1}{s}", mw, mb, k=k_prim)
            mbd = body_marker(ob, (X_axle[j] - X_bogie[i], y, R + PRIMARY_DAMPER_LENGTH - Hb))
            od = mbs.AddObject(eii.ObjectConnectorSpringDamper(
                markerNumbers=[mw, mbd], referenceLength=PRIMARY_DAMPER_LENGTH, stiffness=0.0,
                damping=c_prim, force=0.0))
            O[f"primary_damper_{j + 1}{s}"] = od
            model.dampers.append(od)
    if semi_active:
        # The semi-active forces enter as one generalised force vector J^T f on
        # the bogie and wheelset coordinates (J: the damper elongation speeds at
        # the nominal geometry, the map the controller reads the speeds with):
        # one parameter update per step instead of eight (the hook's largest
        # cost after the controller).  The connectors above stay, force-free,
        # for the damper speed sensors.  Tested against the passive connector
        # damper (tests/test_detailed_vehicle.py).
        O["semi_active_forces"] = mbs.AddObject(eii.ObjectGenericODE2(
            nodeNumbers=[N[nm] for nm in SEMI_ACTIVE_FORCE_BODIES],
            forceVector=[0.0] * (6 * len(SEMI_ACTIVE_FORCE_BODIES))))

    # ---------------------------------------------------------------- secondary suspension
    sp = p.secondary
    k_air = (sp.longitudinal_stiffness / 2 if opt.air_spring_horizontal else 0.0,
             sp.lateral_stiffness / 2 if opt.air_spring_horizontal else 0.0,
             sp.vertical_stiffness / 2)
    d_air = (0.0, 0.0, sp.vertical_damping / 2)
    yd = p.yaw_damper
    K_ed, C_ed = maxwell_equivalent(yd.damping, yd.series_stiffness, yd.equivalent_frequency)
    for i in range(2):
        ob = O[f"bogie{i + 1}"]
        Xb = np.array([X_bogie[i], 0.0, Hb])
        sec = _by_side(_mount_points(carbody, f"secondary_{i + 1}", cnodes))
        if set(sec) != {"L", "R"}:
            raise SapsInputError("secondary mount needs one point on each side", source="carbody",
                                 key=f"mounts['secondary_{i + 1}']", value=sorted(sec))
        for s in ("L", "R"):
            pt, nd = sec[s]
            cartesian(f"air_spring_{i + 1}{s}", body_marker(ob, pt - Xb), cb_marker(nd),
                      k=k_air, d=d_air)
        for k, (pt, nd) in enumerate(_mount_points(carbody, f"traction_{i + 1}", cnodes)):
            n_tl = len(np.atleast_1d(carbody.mounts[f"traction_{i + 1}"]))
            cartesian(f"traction_link_{i + 1}" + (f"_{k}" if k else ""), body_marker(ob, pt - Xb),
                      cb_marker(nd), k=(p.traction_link.stiffness / n_tl, 0, 0))
        yaw = _by_side(_mount_points(carbody, f"yaw_{i + 1}", cnodes))
        n_yd = len(yaw)
        for s, (pt, nd) in sorted(yaw.items()):
            name = f"yaw_damper_{i + 1}{s}"
            mbog, mcb = body_marker(ob, pt - Xb), cb_marker(nd)
            if opt.yaw_damper == "kelvin-voigt":
                cartesian(name, mbog, mcb, k=(K_ed / n_yd, 0, 0), d=(C_ed / n_yd, 0, 0))
            else:
                mx = add_maxwell(mbs, mbog, mcb, pt, yd.series_stiffness / n_yd,
                                 yd.damping / n_yd)
                N[name], O[name + ".internal"] = mx["node"], mx["body"]
                O[name + ".spring"], O[name + ".dashpot"] = mx["spring"], mx["dashpot"]
                coord_names[mx["node"]] = [f"{name}.s"]

    # ---------------------------------------------------------------- converter
    if opt.converter != "none":
        cv = p.converter
        hangers = _mount_points(carbody, "converter", cnodes)
        nh = len(hangers)
        xc = float(np.mean([pt[0] for pt, _ in hangers]))
        Lb, Wb, Hbx = CONVERTER_BOX
        m = cv.mass
        I_cv = (m * (Wb**2 + Hbx**2) / 12, m * (Lb**2 + Hbx**2) / 12, m * (Lb**2 + Wb**2) / 12)
        pos_cv = np.array([xc, 0.0, cv.height])
        n, o = rigid_body("converter", pos_cv, m, I_cv)
        f_mount = cv.mount_frequency * (10.0 if opt.converter == "stiff" else 1.0)
        k_tot = m * (2 * np.pi * f_mount) ** 2
        kv = k_tot / nh
        cv_damp = 2 * cv.mount_damping_ratio * np.sqrt(k_tot * m) / nh
        kh = CONVERTER_HORIZONTAL_RATIO * kv
        ch = np.sqrt(CONVERTER_HORIZONTAL_RATIO) * cv_damp
        for k, (pt, nd) in enumerate(hangers):
            cartesian(f"converter_mount_{k + 1}", body_marker(o, pt - pos_cv), cb_marker(nd),
                      k=(kh, kh, kv), d=(ch, ch, cv_damp))

    if virtual:
        rows = [np.mean([psi0[3 * i:3 * i + 3] for i in idx], axis=0) for idx in virtual]
        xref0 = np.asarray(cms.xRef, float).reshape(-1, 3)
        mbs.SetObjectParameter(o_cb, "modeBasis", np.vstack([psi0] + rows))
        mbs.SetObjectParameter(o_cb, "referencePositions", np.concatenate(
            [xref0.ravel()] + [xref0[list(idx)].mean(axis=0) for idx in virtual]))
    model._ffrf["virtual_nodes"] = {v: k for k, v in virtual.items()}

    # ---------------------------------------------------------------- sensors
    floor_nodes = {}
    for pos in ("front", "centre", "rear"):
        idx = [int(i) for i in np.atleast_1d(carbody.mounts[f"floor_{pos}"])]
        floor_nodes[pos] = idx[int(np.argmin(np.abs(cnodes[idx, 1])))]
    model._ffrf["floor_nodes"] = floor_nodes
    S = model.sensors
    for pos, nd in floor_nodes.items():
        S[f"floor_{pos}"] = mbs.AddSensor(eii.SensorSuperElement(
            bodyNumber=o_cb, meshNodeNumber=nd, storeInternal=True,
            outputVariableType=exu.OutputVariableType.Acceleration))
    for i in range(2):
        for k, xb in zip(("front", "rear"), p.sensors.bogie_positions):
            S[f"bogie{i + 1}_{k}"] = mbs.AddSensor(eii.SensorBody(
                bodyNumber=O[f"bogie{i + 1}"], localPosition=[float(xb), 0.0, 0.0],
                storeInternal=True, outputVariableType=exu.OutputVariableType.Acceleration))
    for d, name in zip(model.dampers, wheel_names):
        S[f"damper_{name}_velocity"] = mbs.AddSensor(eii.SensorObject(
            objectNumber=d, storeInternal=True, outputVariableType=exu.OutputVariableType.Velocity))
        if not semi_active:
            S[f"damper_{name}_force"] = mbs.AddSensor(eii.SensorObject(
                objectNumber=d, storeInternal=True, outputVariableType=exu.OutputVariableType.Force))
    for (oh, _), name in zip(model.contacts, wheel_names):
        S[f"contact_{name}"] = mbs.AddSensor(eii.SensorObject(
            objectNumber=oh, storeInternal=True, outputVariableType=exu.OutputVariableType.Force))

    mbs.Assemble()

    # ---------------------------------------------------------------- coordinate names
    names = {}
    for nd, cn in coord_names.items():
        i0 = mbs.GetNodeODE2Index(nd)
        for k, nm in enumerate(cn):
            names[i0 + k] = nm
    n_ode2 = mbs.systemData.ODE2Size()
    if sorted(names) != list(range(n_ode2)):
        raise RuntimeError("internal: unnamed ODE2 coordinates")
    model.coords = tuple(names[i] for i in range(n_ode2))
    model.groups = _groups(model.coords)
    model._J_damper, model._J_sensor = _kinematic_maps(model, cnodes, X_axle, X_bogie)
    if semi_active:
        cols = np.concatenate([mbs.GetNodeODE2Index(N[nm]) + np.arange(6)
                               for nm in SEMI_ACTIVE_FORCE_BODIES])
        outside = np.delete(model._J_damper, cols, axis=1)
        if np.any(outside != 0):
            raise RuntimeError("internal: a damper speed depends on coordinates outside "
                               "the bogies and wheelsets")
        model._damper_map = np.ascontiguousarray(model._J_damper[:, cols].T)   # 36 x 8

    _static_equilibrium(model)
    model.build_time_s = _time.perf_counter() - wall0
    return model


def _groups(coords) -> dict:
    def sel(pred):
        return tuple(cn for cn in coords if pred(cn))
    return {
        "carbody_bending": sel(lambda s: s.startswith("carbody.q")),
        "carbody_rigid": sel(lambda s: s.startswith("carbody.") and s.split(".")[1] in RIGID),
        "bogie_bounce": sel(lambda s: s.startswith("bogie") and s.endswith(".z")),
        "bogie_pitch": sel(lambda s: s.startswith("bogie") and s.endswith(".ry")),
        "bogie_longitudinal": sel(lambda s: s.startswith("bogie") and s.endswith(".x")),
        "bogie_lateral": sel(lambda s: s.startswith("bogie") and s.split(".")[1] in ("y", "rx", "rz")),
        "wheelset": sel(lambda s: s.startswith("wheelset")),
        "converter": sel(lambda s: s.startswith("converter")),
        "yaw_damper_internal": sel(lambda s: s.startswith("yaw_damper")),
    }


def _rigid_rows(model, node_name, local):
    """3 x n map from q (or its derivatives) to the small displacement of a
    body point at ``local`` (relative to the node), u + theta x p."""
    n = model.n_coordinates
    J = np.zeros((3, n))
    i = [model.coordinate_index(f"{node_name}.{r}") for r in RIGID]
    px, py, pz = local
    J[0, i[0]] = J[1, i[1]] = J[2, i[2]] = 1.0
    # theta x p = (ry pz - rz py, rz px - rx pz, rx py - ry px)
    J[0, i[4]], J[0, i[5]] = pz, -py
    J[1, i[5]], J[1, i[3]] = px, -pz
    J[2, i[3]], J[2, i[4]] = py, -px
    return J


def _kinematic_maps(model, cnodes, X_axle, X_bogie):
    """Linear maps (nominal geometry) for the damper speeds and the 7 sensors."""
    p = model.params
    R, Hb = p.wheelset.wheel_radius, p.bogie.cg_height
    rows = []
    for j in range(4):
        i = j // 2
        for sy in (1.0, -1.0):
            y = sy * PRIMARY_HALF_SPACING
            top = _rigid_rows(model, f"bogie{i + 1}",
                              (X_axle[j] - X_bogie[i], y, R + PRIMARY_DAMPER_LENGTH - Hb))[2]
            bot = _rigid_rows(model, f"wheelset{j + 1}", (0.0, y, 0.0))[2]
            rows.append(top - bot)
    J_damper = np.array(rows)
    psi = model._ffrf["modeBasis"]
    iq = [model.coordinate_index(f"carbody.q{k + 1}") for k in range(model._ffrf["n_modes"])]
    sens = []
    for pos in ("front", "centre", "rear"):
        nd = model._ffrf["floor_nodes"][pos]
        r = _rigid_rows(model, "carbody", cnodes[nd])[2]
        r[iq] += psi[3 * nd + 2, :]
        sens.append(r)
    for i in range(2):
        for xb in p.sensors.bogie_positions:
            sens.append(_rigid_rows(model, f"bogie{i + 1}", (float(xb), 0.0, 0.0))[2])
    return J_damper, np.array(sens)


def _quiet_settings(exu):
    ss = exu.SimulationSettings()
    ss.show.statistics = False
    ss.show.computationTime = False
    ss.staticSolver.verboseMode = 0
    ss.timeIntegration.verboseMode = 0
    ss.solution.file.write = False
    ss.solution.file.writeInitialValues = False
    ss.solution.sensors.writePeriod = 1e10
    return ss


class _Console:
    """Silence Exudyn's console output inside library calls."""

    def __init__(self, exu):
        self.exu = exu

    def __enter__(self):
        self.old = self.exu.config.printToConsole
        self.exu.config.printToConsole = False
        return self

    def __exit__(self, *a):
        self.exu.config.printToConsole = self.old
        return False


def _static_equilibrium(model: DetailedModel) -> None:
    """Static equilibrium with preloads that keep the nominal rigid geometry.

    1. Solve the static problem under gravity (wheelset surge and spin held:
       the creep gives them no static stiffness).
    2. Preload: shift every Cartesian spring's offset (and the Hertz
       contacts' reference) by its static elongation, so that at the nominal
       geometry each element carries its static force.
    3. Reset the rigid coordinates to nominal (keep the car-body sag),
       solve again (moment-arm corrections only) and store the result as
       the initial state.
    """
    import exudyn as exu
    mbs = model.mbs
    OVT = exu.OutputVariableType
    ss = _quiet_settings(exu)
    ss.staticSolver.newton.relativeTolerance = 1e-10
    ss.staticSolver.newton.absoluteTolerance = 1e-8
    ss.staticSolver.numberOfLoadSteps = 1
    ss.staticSolver.adaptiveStep = True
    ss.linearSolver.solverType = exu.LinearSolverType.EXUdense
    for o in model._static_constraints:
        mbs.SetObjectParameter(o, "activeConnector", True)

    def solve(stage):
        with _Console(exu):
            try:
                ok = mbs.SolveStatic(ss, updateInitialValues=True)
            except Exception as exc:          # exudyn raises on a failed solve
                raise SimulationError(f"static equilibrium failed ({stage}): {exc}") from None
        q = np.asarray(mbs.systemData.GetODE2Coordinates())
        if not ok or not np.all(np.isfinite(q)):
            raise SimulationError(f"static equilibrium failed ({stage})")
        return q

    solve("gravity")
    # 2. preload.  Exudyn's Displacement output of a Cartesian spring (and the
    #    user function's argument) is d = (p1 - p0) - offset; its force is k d
    #    (the Hertz law for the contacts).  Keep every element's static d at
    #    the nominal state q0 (rigid coordinates nominal, car-body sag kept):
    #    offset_new = offset + d(q0) - d_static.
    cart = [o for o in range(mbs.systemData.NumberOfObjects())
            if mbs.GetObject(o)["objectType"] == "ConnectorCartesianSpringDamper"]
    d_static = {o: np.asarray(mbs.GetObjectOutput(o, OVT.Displacement), float) for o in cart}
    q = np.asarray(mbs.systemData.GetODE2Coordinates())
    sag = {i: q[i] for i, nm in enumerate(model.coords) if nm.startswith("carbody.q")}
    q0 = np.zeros_like(q)
    for i, v in sag.items():
        q0[i] = v
    mbs.systemData.SetODE2Coordinates(list(q0), configuration=exu.ConfigurationType.Initial)
    mbs.systemData.SetODE2Coordinates(list(q0), configuration=exu.ConfigurationType.Current)
    for o in cart:
        d0 = np.asarray(mbs.GetObjectOutput(o, OVT.Displacement), float)
        off = np.asarray(mbs.GetObjectParameter(o, "offset"), float)
        mbs.SetObjectParameter(o, "offset", list(off + d0 - d_static[o]))
    # 3. from the nominal state: only moment-arm corrections remain
    q = solve("preloaded")
    for o in model._static_constraints:
        mbs.SetObjectParameter(o, "activeConnector", False)
    loads = model.wheel_loads()
    rigid = [i for i, nm in enumerate(model.coords) if not nm.startswith("carbody.q")]
    model.static = {
        "wheel_loads_n": loads,
        "total_wheel_load_n": float(loads.sum()),
        "weight_n": float(model.options.gravity * model.total_mass()),
        "max_rigid_offset": float(np.max(np.abs(q[rigid]))) if rigid else 0.0,
        "carbody_sag_q": np.array([q[i] for i in sag]),
    }
    if model.contacts:
        G = model._hertz["G"]
        model.static["contact_compression_m"] = G * np.clip(loads, 0, None) ** (2 / 3)


# ------------------------------------------------------------------ dynamic run
DT_RANGE = (1e-5, 5e-3)


def detailed_track(model: DetailedModel, spec: str, duration: float, seed: int = 1,
                   settle: float = 0.5, dx: float = 0.05):
    """A track profile long enough for a run of ``settle + duration`` seconds
    (``saps.track.build_profile`` of the spec, e.g. the default track)."""
    from .. import track
    length = track.required_length(model.speed, settle + duration + 0.01, model.axle_positions)
    return track.build_profile(spec, length=length, dx=dx, seed=seed)


def constant_damping_hook(c: float) -> Callable:
    """A pre-step hook for a semi-active model: every damper as a passive
    damper ``F = -c v_P`` (held over the step).  For tests and as an example
    of the hook interface ``hook(t, model)``."""
    def hook(t, model):
        model.set_damper_forces(-c * model.damper_speeds())
    return hook


# Newton tolerances of the time integration.  Exudyn's test is on the residual
# of the equations of motion (N, N m and modal units): |r| / n_coordinates <=
# absolute, or |r| <= relative * (residual at the start of the step).  With
# n = 62, 0.1 allows |r| ~ 6 N, i.e. ~2e-4 m/s^2 on the 33 t car-body against
# ~0.1 m/s^2 rms.  Measured (benchmarks/detailed_accuracy.py): the car-body
# accelerations agree with a 1e-8 / 1e-8 run to 1e-5 relative rms, and each
# step takes ~1 Newton iteration instead of 3.7 (Exudyn's defaults 1e-10 /
# 1e-8 make the modified Newton iterate, and rebuild its Jacobian, all the
# time).  The solver still checks convergence and halves the step when a
# Newton iteration fails (e.g. at a loss of wheel-rail contact).
NEWTON_TOLERANCE = 0.1
NEWTON_RELATIVE_TOLERANCE = 1e-2


def simulate_detailed(model: DetailedModel, duration: float, dt: float = 1e-3, *,
                      track_profile=None, settle: float = 0.5, step_hook: Callable | None = None,
                      spectral_radius: float = 0.8, newton_tolerance: float = NEWTON_TOLERANCE,
                      newton_relative_tolerance: float = NEWTON_RELATIVE_TOLERANCE,
                      linear_solver: str = "dense"):
    """Run the detailed model over a track from its static equilibrium.

    Implicit generalised-alpha with modified Newton.  The irregularity is
    faded in over the first ``settle`` seconds (half-cosine); that lead-in
    is simulated but not returned.

    Parameters
    ----------
    model : DetailedModel
    duration : float
        Returned length [s] (after the lead-in).
    dt : float
        Time step = sampling of the results [s], 1e-5 .. 5e-3.
    track_profile : saps.track.Profile, optional
        Default: the model's; ``None`` on both is a perfect track.
    settle : float
        Lead-in [s], >= 0.
    step_hook : callable, optional
        ``hook(t, model)``, called before every step (Exudyn pre-step
        function) with ``t`` the time of the current state (start of the
        step); the forces it sets are held over the step.  A controller
        reads :meth:`DetailedModel.measurements` /
        :meth:`~DetailedModel.damper_speeds` and calls
        :meth:`~DetailedModel.set_damper_forces`.  After a Newton failure
        (e.g. at a loss of contact) Exudyn halves the step, so the hook may
        be called at off-grid times; a sampled controller should hold its
        output between its own sampling instants.
    spectral_radius : float
        Of the generalised-alpha method (numerical damping of the fast
        contact and Maxwell modes).
    newton_tolerance, newton_relative_tolerance : float
        ``newton.absoluteTolerance`` and ``newton.relativeTolerance``
        (:data:`NEWTON_TOLERANCE`, :data:`NEWTON_RELATIVE_TOLERANCE`; see
        there why they are this loose and what it costs in accuracy).
    linear_solver : {"dense", "sparse"}

    Returns
    -------
    saps.simulate.Result
        Channels ``a_front/centre/rear`` (car-body floor vertical
        acceleration, m/s^2), ``sensor_<name>`` for the 7 accelerometers,
        ``damper<d>_velocity`` / ``damper<d>_force`` (d = 1..8, wheelset 1
        left first), ``contact_<wheel>`` (N), ``Zw1..4`` (rail level);
        ``meta["contact_loss"]`` reports every loss of wheel-rail contact.

    Raises
    ------
    SapsInputError
        Bad duration, time step, settle, option, or a profile too short.
    SimulationError
        The solver failed or a result became NaN/inf (time of the first one).
    """
    import exudyn as exu
    from ..simulate import Result, RunSettings
    from ..track import Profile

    if not isinstance(model, DetailedModel):
        raise SapsInputError("need a DetailedModel (build_detailed)", key="model",
                             value=type(model).__name__)
    for key, val, ok, allowed in (
            ("duration", duration, lambda v: 0 < v <= 3600, "0 < duration <= 3600 s"),
            ("dt", dt, lambda v: DT_RANGE[0] <= v <= DT_RANGE[1], "1e-5 .. 5e-3 s"),
            ("settle", settle, lambda v: 0 <= v <= 600, "0 .. 600 s"),
            ("spectral_radius", spectral_radius, lambda v: 0 <= v <= 1, "0 .. 1"),
            ("newton_tolerance", newton_tolerance, lambda v: 0 < v <= 10, "0 < tol <= 10"),
            ("newton_relative_tolerance", newton_relative_tolerance, lambda v: 0 < v < 1,
             "0 < tol < 1")):
        try:
            fv = float(val)
        except (TypeError, ValueError):
            raise SapsInputError("must be a number", key=key, value=val, allowed=allowed) from None
        if not np.isfinite(fv) or not ok(fv):
            raise SapsInputError("value out of range", key=key, value=val, allowed=allowed)
    if linear_solver not in ("dense", "sparse"):
        raise SapsInputError("unknown linear solver", key="linear_solver", value=linear_solver,
                             allowed="dense, sparse")
    if step_hook is not None and not callable(step_hook):
        raise SapsInputError("step_hook must be callable hook(t, model)", key="step_hook",
                             value=type(step_hook).__name__)
    profile = model.track_profile if track_profile is None else track_profile
    if profile is not None and not isinstance(profile, Profile):
        raise SapsInputError("track_profile must be a saps.track.Profile", key="track_profile",
                             value=type(profile).__name__)

    mbs = model.mbs
    wall0 = _time.perf_counter()
    T = float(settle) + float(duration)
    n_steps = int(round(T / dt))
    if profile is not None:
        model._rail = _Rail.from_profile(profile, model.speed, model.axle_positions,
                                         t_end=T + 2 * dt, h=dt, ramp=float(settle))
    else:
        model._rail = _Rail(len(model.axle_positions))
    if model.semi_active:
        model.set_damper_forces(np.zeros(len(model.dampers)))

    f_log = []
    hook_error: list = []          # (time, exception) raised inside the pre-step function
    start_of_step = exu.ConfigurationType.StartOfStep
    if step_hook is not None or model.semi_active:
        def pre_step(mbs_, t):
            # Exudyn passes the time at the END of the coming step; the state is
            # the one at its start: give the hook that time (the sampling instant)
            t0 = mbs_.systemData.GetTime(start_of_step)
            try:
                if step_hook is not None:
                    step_hook(t0, model)
            except BaseException as exc:      # Exudyn would only say "user function failed"
                hook_error.append((t0, exc))
                return False                  # stops the time integration
            if model.semi_active:
                f_log.append((t0, model._damper_force))   # replaced, never changed in place
            return True
        mbs.SetPreStepUserFunction(pre_step)
    else:
        mbs.SetPreStepUserFunction(0)

    ss = _quiet_settings(exu)
    ti = ss.timeIntegration
    ti.endTime = T
    ti.numberOfSteps = n_steps
    ti.generalizedAlpha.spectralRadius = float(spectral_radius)
    ti.generalizedAlpha.computeInitialAccelerations = True
    ti.newton.useModifiedNewton = True
    ti.newton.absoluteTolerance = float(newton_tolerance)
    ti.newton.relativeTolerance = float(newton_relative_tolerance)
    ti.adaptiveStep = True      # recovers a failed Newton (loss of contact) by smaller steps
    ss.solution.sensors.writePeriod = dt
    ss.linearSolver.solverType = (exu.LinearSolverType.EXUdense if linear_solver == "dense"
                                  else exu.LinearSolverType.EigenSparse)
    error = None
    with _Console(exu):
        try:
            ok = mbs.SolveDynamic(ss, solverType=exu.DynamicSolverType.GeneralizedAlpha)
        except Exception as exc:              # exudyn raises when Newton fails for good
            ok, error = False, str(exc).strip().splitlines()[0] if str(exc).strip() else "error"
        finally:
            mbs.SetPreStepUserFunction(0)
    t_fail = float(mbs.systemData.GetTime())
    wall = _time.perf_counter() - wall0
    if hook_error:
        t_err, exc = hook_error[0]
        if not isinstance(exc, Exception):
            raise exc                         # KeyboardInterrupt, SystemExit: not a failure
        raise SimulationError(f"detailed model: the step hook raised {type(exc).__name__}: {exc}",
                              time=t_err) from exc

    S = model.sensors
    data = {k: np.asarray(mbs.GetSensorStoredData(s)) for k, s in S.items()}
    t_raw = data["floor_centre"][:, 0] if data["floor_centre"].size else np.zeros(0)
    for k, arr in data.items():
        bad = ~np.isfinite(arr).all(axis=1) if arr.size else np.zeros(0, bool)
        if bad.any():
            raise SimulationError(f"detailed model: '{k}' became NaN or infinite",
                                  time=float(arr[int(np.argmax(bad)), 0]))
    if not ok:
        raise SimulationError(f"detailed model: the time integration failed ({error or 'no convergence'})",
                              time=t_fail)
    if len(t_raw) == 0 or t_raw[-1] < T - 0.5 * dt:
        raise SimulationError("detailed model: the run stopped early", time=t_fail)

    # loss of contact on the raw solver steps
    loss = {"events": [], "samples": {}}
    for name in model.wheel_names:
        key = f"contact_{name}"
        if key not in data:
            continue
        off = -data[key][:, 3] <= 0.0
        if off.any():
            loss["samples"][name] = int(off.sum())
            starts = np.flatnonzero(off & ~np.concatenate([[False], off[:-1]]))
            loss["events"] += [(float(t_raw[k]), name) for k in starts]
    loss["events"].sort()

    # Exudyn stores no initial row: row k is the end of step k.  After a step
    # reduction (adaptive steps recover a failed Newton, e.g. at a loss of
    # contact) the rows are off the grid: resample them onto t_k = k dt.
    t = np.arange(1, n_steps + 1) * dt
    regular = len(t_raw) == n_steps and np.max(np.abs(t_raw - t)) < 1e-6 * dt

    def col(key, c=3):
        y = data[key][:, c]
        return y if regular else np.interp(t, t_raw, y)

    ch = {}
    for pos in ("front", "centre", "rear"):
        a = col(f"floor_{pos}")
        ch[f"a_{pos}"] = a
        ch[f"sensor_carbody_{pos}"] = a
    for i in range(2):
        for k in ("front", "rear"):
            ch[f"sensor_bogie{i + 1}_{k}"] = col(f"bogie{i + 1}_{k}")
    n_d = len(model.dampers)
    for d, name in enumerate(model.wheel_names):
        ch[f"damper{d + 1}_velocity"] = col(f"damper_{name}_velocity")
    if model.semi_active:
        # the force set by the pre-step hook at t_start is held until the next call
        ts = np.array([e[0] for e in f_log]) if f_log else np.zeros(1)
        F = np.array([e[1] for e in f_log]) if f_log else np.zeros((1, n_d))
        k = np.clip(np.searchsorted(ts, t - 0.5 * dt * 1e-3, side="left") - 1, 0, len(ts) - 1)
        for d in range(n_d):
            ch[f"damper{d + 1}_force"] = F[k, d]
    else:
        for d, name in enumerate(model.wheel_names):
            # ConnectorSpringDamper force vector on its axis (tension positive, marker 0 ->
            # marker 1 = axlebox -> bogie, i.e. +z): the force on the bogie is minus it
            ch[f"damper{d + 1}_force"] = -col(f"damper_{name}_force")
    for name in model.wheel_names:
        if f"contact_{name}" in data:
            ch[f"contact_{name}"] = -col(f"contact_{name}")
    rail_z = np.array([[model._rail.at(tk, j)[0] for j in range(len(model.axle_positions))]
                       for tk in t])
    for j in range(rail_z.shape[1]):
        ch[f"Zw{j + 1}"] = rail_z[:, j]

    keep = t >= float(settle) - 0.5 * dt
    t_out = t[keep] - t[keep][0]
    channels = {k: np.asarray(v)[keep] for k, v in ch.items()}
    loss_kept = {"events": [(te - float(settle), w) for te, w in loss["events"]
                            if te >= float(settle) - 0.5 * dt],
                 "lead_in_events": [(te, w) for te, w in loss["events"] if te < float(settle) - 0.5 * dt],
                 "samples": loss["samples"]}
    loss_kept["count"] = len(loss_kept["events"])
    settings = RunSettings(model="detailed", speed=model.speed, duration=float(duration), seed=0,
                           track=getattr(profile, "source", "perfect track"), dt=float(dt),
                           settle=float(settle),
                           controller="hook" if step_hook is not None else
                           ("semi-active (zero force)" if model.semi_active else "passive"))
    meta = {"wall_time_s": wall, "real_time_factor": T / wall if wall > 0 else float("inf"),
            "simulated_time_s": T, "n_steps": n_steps, "contact_loss": loss_kept,
            "track_source": getattr(profile, "source", "perfect track"),
            "vehicle": model.params.source, "vehicle_digest": model.params.digest,
            "model": model.summary()}
    return Result(t=t_out, channels=channels, settings=settings, meta=meta)
