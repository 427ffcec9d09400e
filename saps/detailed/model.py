"""The assembled detailed model: one Exudyn system, its named items and its maps.

:class:`DetailedModel` is what :func:`saps.detailed.assembly.build_detailed`
returns.  Besides the Exudyn system it holds the names of every item (nodes,
objects, sensors, ODE2 coordinates), the registry of force elements
(:attr:`DetailedModel.elements`, see :mod:`saps.detailed.elements`), the
items each build step made (:attr:`DetailedModel.parts`) and the linear
kinematic maps that the semi-active dampers and the accelerometers are read
with.  The public accessors (:meth:`DetailedModel.point_map`,
:attr:`~DetailedModel.sensor_jacobian`, :attr:`~DetailedModel.contact_law`,
...) are what analyses such as :mod:`saps.detailed.linear` use.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SapsInputError
from ..params import VehicleParams
from .options import RIGID, DetailedOptions
from .rail import RailHolder

_dot = np.dot

#: the rigid bodies (6 coordinates each) the semi-active forces act on, in the
#: order of the generalised force vector J^T f
SEMI_ACTIVE_FORCE_BODIES = ("bogie1", "bogie2", "wheelset1", "wheelset2", "wheelset3",
                            "wheelset4")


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
    elements : dict[str, Element]
        Every force element and constraint by name, with its kind
        (linear, nonlinear, input, measure, constraint; see
        :mod:`saps.detailed.elements`) and its Exudyn objects.
    parts : dict[str, Part]
        The items each build step made (``"carbody"``, ``"bogies"``,
        ``"wheelsets"``, ``"primary"``, ``"secondary"``, ``"converter"``,
        ``"sensors"``), see :class:`saps.detailed.assembly.Part`.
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
    elements: dict = field(default_factory=dict)
    parts: dict = field(default_factory=dict)
    build_time_s: float = 0.0
    #: the creep corrections of a varying-speed model (``build_detailed(varying_speed=True)``)
    creep_corrections: list = field(default_factory=list)
    running_speed: float | None = None
    # internals
    _static_constraints: list = field(default_factory=list, repr=False)
    # The rail input sits in a holder that the contact user functions keep: a
    # closure over the model itself would make a reference cycle through
    # Exudyn's C++ side (model -> mbs -> user function -> model) that Python's
    # garbage collector cannot see, so no model would ever be freed (a sweep
    # worker grew by ~110 MB per 20 s case).
    _rail_holder: Any = field(default_factory=RailHolder, repr=False)
    _hertz: dict = field(default_factory=dict, repr=False)
    _J_damper: Any = field(default=None, repr=False)
    _J_sensor: Any = field(default=None, repr=False)
    _ffrf: dict = field(default_factory=dict, repr=False)
    _damper_force: Any = field(default=None, repr=False)
    _damper_map: Any = field(default=None, repr=False)
    _damper_map_sum: Any = field(default=None, repr=False)    # _damper_map and a row of ones
    _damper_object: Any = field(default=None, repr=False)     # the semi-active force vector
    _damper_sink: Any = field(default=None, repr=False)       # (system, object) in a fast run
    # the fast path (saps.detailed.fastpath.FastPath), None on the reference path
    _fast: Any = field(default=None, repr=False)
    #: during Exudyn's pre-step: ``(q, q_t, q_tt)`` at the start of the step,
    #: read once by the solver (:func:`saps.detailed.solve._solve`) for the
    #: step log and the hook; ``None`` outside a pre-step
    step_state: Any = field(default=None, repr=False)

    @property
    def _rail(self):
        return self._rail_holder.current

    @_rail.setter
    def _rail(self, rail):
        self._rail_holder.current = rail
        if self._fast is not None:            # the contacts read the rail from symbolic Vectors
            self._fast.set_rail(rail, 0.0)

    def set_running_speed(self, speed: float) -> None:
        """The longitudinal creep damping of every wheel at the running speed
        ``speed`` [m/s], ``f11 / speed`` (linearised Kalker creep): the creep
        damper keeps ``f11/V0`` of the build speed, the correction element
        beside it gets ``f11/speed - f11/V0`` (from the next step on)."""
        if not self.creep_corrections:
            raise SapsInputError("the model has no creep corrections: build it with "
                                 "varying_speed=True (and creep on the wheelsets)",
                                 key="varying_speed", value=False, allowed="True")
        from .options import check_speed
        V = check_speed(speed)
        dc = self.params.wheel_rail.longitudinal_creep_coefficient / V - self._hertz["c_creep"]
        for o in self.creep_corrections:
            self.mbs.SetObjectParameter(o, "damping", [dc, 0.0, 0.0])
        self.running_speed = V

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
        """Current ODE2 coordinates (displacements from the reference) of
        :attr:`run_mbs`."""
        return np.asarray(self.run_mbs.systemData.GetODE2Coordinates())

    @property
    def run_mbs(self):
        """The Exudyn system that the time integration runs: on the fast path
        its constant-mass system (:func:`saps.detailed.fastpath.constant_mass_system`;
        same nodes and coordinates), else :attr:`mbs`.  :attr:`mbs` keeps every
        element and the static equilibrium (linearisation, element outputs)."""
        fast = self._fast
        return self.mbs if fast is None or fast.system is None else fast.system

    def point_map(self, body: str, local) -> np.ndarray:
        """3 x n map from the coordinates (or their derivatives) to the small
        displacement ``u + theta x p`` of the point ``local`` (relative to the
        node) of the rigid body ``body`` (``"bogie1"``, ``"carbody"``, ...),
        at the nominal geometry."""
        n = self.n_coordinates
        J = np.zeros((3, n))
        i = [self.coordinate_index(f"{body}.{r}") for r in RIGID]
        px, py, pz = local
        J[0, i[0]] = J[1, i[1]] = J[2, i[2]] = 1.0
        # theta x p = (ry pz - rz py, rz px - rx pz, rx py - ry px)
        J[0, i[4]], J[0, i[5]] = pz, -py
        J[1, i[5]], J[1, i[3]] = px, -pz
        J[2, i[3]], J[2, i[4]] = py, -px
        return J

    @property
    def damper_jacobian(self) -> np.ndarray:
        """8 x n: the damper elongation speeds ``v_P = J q_t`` (:meth:`damper_speeds`)."""
        return self._J_damper

    @property
    def sensor_jacobian(self) -> np.ndarray:
        """7 x n: the accelerometers ``a = J q_tt`` (:meth:`measurements`); rows 0-2
        are the car-body floor front, centre, rear."""
        return self._J_sensor

    @property
    def n_carbody_modes(self) -> int:
        """Number of flexible modal coordinates of the car-body."""
        return int(self._ffrf.get("n_modes", 0))

    @property
    def contact_law(self) -> dict:
        """The wheel-rail contact values: Hertz ``G`` (``delta = G P^(2/3)``),
        ``c_contact`` [N s/m], ``c_creep`` [N s/m] per wheel and the first-guess
        compression ``delta0`` [m] (computed for prescribed wheelsets too, which
        have no contact elements)."""
        return dict(self._hertz)

    def elements_of(self, kind: str | None = None, part: str | None = None) -> list:
        """The :class:`~saps.detailed.elements.Element` s of a kind and/or part,
        in the order they were added."""
        return [e for e in self.elements.values()
                if (kind is None or e.kind == kind) and (part is None or e.part == part)]

    # ---- semi-active dampers: the cheap interface of the pre-step hook
    def state(self) -> tuple:
        """``(q, q_t, q_tt)``, the current coordinates, velocities and
        accelerations (in a pre-step: those at the start of the step, as
        read once by the solver, :attr:`step_state`)."""
        if self.step_state is not None:
            return self.step_state
        sd = self.run_mbs.systemData
        return (np.asarray(sd.GetODE2Coordinates()), np.asarray(sd.GetODE2Coordinates_t()),
                np.asarray(sd.GetODE2Coordinates_tt()))

    def damper_speeds(self, q_t=None) -> np.ndarray:
        """Elongation speeds v_P of the 8 primary dampers [m/s] (bogie minus
        axlebox vertical speed), from the current velocities by the linear
        kinematic map at the nominal geometry."""
        if q_t is None:
            q_t = self.state()[1]
        return self._J_damper @ q_t

    def set_damper_forces(self, forces) -> None:
        """Set the forces of the 8 semi-active dampers [N], on the bogie,
        positive up (the :mod:`saps.damper` convention), held until the
        next call.  Only with ``semi_active=True``."""
        if not self.semi_active:
            raise SapsInputError("damper forces can only be set on a semi-active model",
                                 key="semi_active", value=False, allowed="True")
        f = np.array(forces, float)
        M = self._damper_map_sum
        if M is None:
            M = self._damper_map_sum = np.vstack([self._damper_map,
                                                  np.ones((1, self._damper_map.shape[1]))])
        # virtual power f . v_P with v_P = J q_t: generalised forces J^T f, and
        # in the same product the sum of the forces, finite only if every
        # force is (the cheap test of this hot path)
        Q = _dot(M, f) if f.shape == M.shape[1:] else None
        if Q is None or not math.isfinite(Q[-1]):
            raise SapsInputError("need one finite force per damper", key="forces",
                                 value=f.tolist(), allowed=f"{len(self.dampers)} finite values")
        mbs, o = self._damper_sink or (self.mbs, self._damper_object)
        mbs.SetObjectParameter(o, "forceVector", Q[:-1])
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
            q_tt = self.state()[2]
        return self._J_sensor @ q_tt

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

    def close(self) -> None:
        """Free the model's Exudyn systems; the model cannot run afterwards.

        A model whose items hold symbolic user functions (the fast path's
        contacts) is kept alive by a reference cycle on Exudyn's C++ side
        that Python's collector cannot see: without this, every model built
        stays in memory (measured: 11.4 MB per model of the default vehicle,
        a sweep worker's resident memory growing case by case; 0.0 MB with
        it, ``tests/test_detailed_fastpath.py``).  A function that builds a
        model for one run closes it when the run is over."""
        if self._fast is not None:
            self._fast.close()
        if self.SC is not None:
            self.SC.Reset()

    def total_mass(self) -> float:
        """Mass that rests on the wheels, from the parameters: car-body (with
        converter), bogie frames, wheelsets with axleboxes [kg]."""
        p = self.params
        return p.carbody.mass + 2 * p.bogie.mass + 4 * (p.wheelset.mass + 2 * p.wheelset.axlebox_mass)

    def summary(self) -> dict:
        return {"speed_kmh": self.speed * 3.6, "semi_active": self.semi_active,
                "options": dataclasses.asdict(self.options), "n_ode2": self.n_coordinates,
                "n_carbody_modes": self.n_carbody_modes,
                "carbody": getattr(self.carbody, "description", type(self.carbody).__name__),
                "static": {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                           for k, v in self.static.items()},
                "build_time_s": self.build_time_s}
