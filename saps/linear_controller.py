r"""Discrete linear controllers on the SAPS loop, and the one closed-loop check.

Every controller kind of saps (LQG, gain-scheduled LQG at a frozen speed,
modal skyhook, H-infinity) is a discrete linear system stepped at the
controller period h::

    xc[k+1] = Ac xc[k] + Bc w[k]
    uref[k] = Cc xc[k] + Dc w[k],          w[k] = [ys[k]; u[k-1]]

``ys[k]`` are the 7 accelerometer signals of sample k (they feel the force
held since k-1: ``Ys = Cs X + Ds U``) and ``u[k-1]`` the 4 applied wheelset
forces held over the last period (what the dampers really gave, both sides
summed).  ``uref[k]`` are the 4 wheelset reference forces; the semi-active
dampers turn them into the forces held over the coming period (Eq. 2 and 3,
:class:`saps.damper.SemiActiveDampers`).  The loop, and what the check
below linearises::

            ys[k], u[k-1]                  uref[k]                 u[k] held over h
    plant ───────────────►┌────────────┐ ─────────►┌──────────────┐ ───────────┐
      ▲                   │ controller │           │ Eq. 2 clip   │            │
      │                   │ Ac Bc Cc Dc│           │ Eq. 3 lag T_r│            │
      │                   └────────────┘           └──────────────┘            │
      └────────────── X' = A X + B U + G W  (ZOH over h) ◄─────────────────────┘

:func:`closed_loop_matrix` is the state matrix of that loop on a reduced
design model with the *linear* actuator: no clipping, Eq. 3 lag with time
constant ``T_r`` discretised exactly as the dampers step it (``T_r = 0``:
the reference force is applied as it is).  Its state is
``[X[k], xc[k], u[k-1], F_a[k]]``.  :func:`check_closed_loop` is the check
every kind runs before it runs: spectral radius < 1, or a
:class:`saps.control.ControllerDesignError` with the reason.

Why the ideal actuator is what is required for LQG and skyhook: they are
designed for it, and with the semi-active law the force is bounded by the
damper speed (``|F| <= d_max |v_P|``, dissipative up to the lag), so the
lagged *linear* loop is not the loop that runs.  The lag margin
(:func:`lag_margin`, the largest T_r for which the linear loop stays
stable) is reported beside the check; the paper's Q2 keeps it above 50 ms,
the presets tuned by ``saps tune`` lose linear stability between 4.7 and
7.8 ms (docs/control.md).  H-infinity is designed with the lag and is
checked over its whole lag range.

:class:`LinearSAPSController` is the step object for these controllers, with
the interface of :class:`saps.damper.SAPSController` (``step(ys, v)``,
``reset()``, ``u``, ``uref``, ``force``, ``dampers``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sl

from .errors import SapsInputError

N_SENSORS = 7      # accelerometers of Fig. 9 (3 car-body, 4 bogie frame)
N_INPUTS = 4       # wheelset forces (both dampers of a wheelset summed)


def _design_error(message, **kw):
    from .control import ControllerDesignError
    return ControllerDesignError(message, **kw)


@dataclass(frozen=True)
class DiscreteController:
    """A discrete linear controller ``(Ac, Bc, Cc, Dc)`` at period ``h``.

    Inputs ``w = [ys (7); u_prev (4)]``, output ``uref`` (4); see the module
    docstring.  ``estimate_names`` / ``estimate_matrix`` name what the state
    estimates after a step (``E @ xc[k+1]``), for the recorder; ``K``, when
    given, is a state feedback ``uref = -K x`` on the plant state (the
    ``estimator="true"`` diagnostic of LQG kinds).
    """

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    h: float
    estimate_names: tuple = ()
    estimate_matrix: np.ndarray | None = None
    K: np.ndarray | None = None

    def __post_init__(self):
        n = self.Ac.shape[0]
        nw = N_SENSORS + N_INPUTS
        shapes = {"Ac": (n, n), "Bc": (n, nw), "Cc": (N_INPUTS, n), "Dc": (N_INPUTS, nw)}
        for name, shape in shapes.items():
            a = getattr(self, name)
            if a.shape != shape:
                raise _design_error(f"controller matrix {name} has shape {a.shape}",
                                    key=name, allowed=str(shape))
            if not np.isfinite(a).all():
                raise _design_error(f"controller matrix {name} is not finite", key=name)
        if not (self.h > 0):
            raise _design_error("controller period must be > 0", key="h", value=self.h,
                                allowed="> 0 s")
        if self.estimate_names and (self.estimate_matrix is None or
                                    self.estimate_matrix.shape != (len(self.estimate_names), n)):
            raise _design_error("estimate matrix does not match the estimate names",
                                key="estimate_matrix")

    @property
    def order(self) -> int:
        return self.Ac.shape[0]

    @classmethod
    def from_continuous(cls, Ak, Bk, Ck, Dk, Ds, h, method="bilinear", prewarp_hz=None):
        """A continuous controller ``y -> uref`` on the feedthrough-free
        measurement ``y = ys - Ds u``, discretised at h (Tustin by default:
        the controller input is a sampled signal, not a held one) and
        written on ``w = [ys; u_prev]``."""
        import control
        sysc = control.ss(Ak, Bk, Ck, Dk)
        kw = {"prewarp_frequency": 2 * np.pi * prewarp_hz} if prewarp_hz else {}
        sysd = control.c2d(sysc, h, method=method, **kw)
        Ad, Bd, Cd, Dd = (np.asarray(sysd.A), np.asarray(sysd.B), np.asarray(sysd.C),
                          np.asarray(sysd.D))
        T = np.hstack([np.eye(N_SENSORS), -Ds])           # y = T w
        return cls(Ad, Bd @ T, Cd, Dd @ T, h)


def _plant_zoh(model, h):
    n, m = model.A.shape[0], model.B.shape[1]
    E = sl.expm(np.block([[model.A, model.B], [np.zeros((m, n + m))]]) * h)
    return E[:n, :n], E[:n, n:]


def lag_factors(time_constant: float, h: float):
    """``(a, m)`` of the exact Eq. 3 step (as :class:`SemiActiveDampers`):
    ``F_a+ = a F_a + (1 - a) F_d`` and the held force ``(1 - m) F_d + m F_a``."""
    if time_constant < 0:
        raise SapsInputError("lag time constant must be >= 0", key="time_constant",
                             value=time_constant, allowed=">= 0 s")
    if time_constant == 0:
        return 0.0, 0.0
    a = float(np.exp(-h / time_constant))
    return a, float(time_constant / h * (1 - a))


def closed_loop_matrix(model, ctrl: DiscreteController, time_constant: float = 0.0,
                       plant_zoh=None) -> np.ndarray:
    """State matrix of the sampled loop (module docstring), state
    ``[X[k], xc[k], u[k-1], F_a[k]]`` (F_a only when ``time_constant > 0``).

    ``model`` is a :class:`saps.reduced.ReducedModel` with SAPS fitted;
    ``plant_zoh`` optionally its ``(Ad, Bd)`` at ``ctrl.h``."""
    h = ctrl.h
    Ad, Bd = plant_zoh if plant_zoh is not None else _plant_zoh(model, h)
    n, nc, m = Ad.shape[0], ctrl.order, N_INPUTS
    lagged = time_constant > 0
    a, mf = lag_factors(time_constant, h)
    Wx = np.vstack([model.Cs, np.zeros((m, n))])          # w = Wx X + Wu u_prev
    Wu = np.vstack([model.Ds, np.eye(m)])
    nz = n + nc + m + (m if lagged else 0)
    # uref = R z
    R = np.zeros((m, nz))
    R[:, :n] = ctrl.Dc @ Wx
    R[:, n:n + nc] = ctrl.Cc
    R[:, n + nc:n + nc + m] = ctrl.Dc @ Wu
    U = (1 - mf) * R                                      # held force u[k]
    if lagged:
        U[:, n + nc + m:] += mf * np.eye(m)
    M = np.zeros((nz, nz))
    M[:n] = Bd @ U
    M[:n, :n] += Ad
    M[n:n + nc, :n] = ctrl.Bc @ Wx
    M[n:n + nc, n:n + nc] = ctrl.Ac
    M[n:n + nc, n + nc:n + nc + m] = ctrl.Bc @ Wu
    M[n + nc:n + nc + m] = U
    if lagged:
        M[n + nc + m:] = (1 - a) * R
        M[n + nc + m:, n + nc + m:] += a * np.eye(m)
    return M


def spectral_radius(model, ctrl: DiscreteController, time_constant: float = 0.0,
                    plant_zoh=None) -> float:
    """Spectral radius of :func:`closed_loop_matrix` (< 1: stable)."""
    M = closed_loop_matrix(model, ctrl, time_constant, plant_zoh)
    return float(np.abs(np.linalg.eigvals(M)).max())


def check_closed_loop(model, ctrl: DiscreteController, *, what: str,
                      time_constants=(0.0,), tol: float = 1e-9) -> dict:
    """The check every controller runs before it runs.

    Raises
    ------
    ControllerDesignError
        ``refused: ...`` naming the controller, the design model, the rate,
        the lag and the spectral radius, when the linear loop on the design
        model is not stable at every ``time_constants`` (T_r of the linear
        actuator, 0 = ideal).

    Returns
    -------
    dict
        ``{T_r: spectral radius}``.
    """
    zoh = _plant_zoh(model, ctrl.h)
    out = {}
    for T in time_constants:
        r = spectral_radius(model, ctrl, T, zoh)
        if not np.isfinite(r) or r > 1 + tol:
            lag = "ideal actuator" if T == 0 else f"actuator lag T_r = {1e3 * T:g} ms"
            raise _design_error(
                f"refused: the {what} closed loop on its own {model.kind} design model at "
                f"{1 / ctrl.h:g} Hz with the {lag} would be unstable (spectral radius {r:.6f})")
        out[float(T)] = r
    return out


def lag_margin(model, ctrl: DiscreteController, t_max: float = 0.05,
               resolution: float = 2.5e-4) -> float:
    """Largest actuator lag T_r in ``[0, t_max]`` up to which the linear loop
    stays stable (scan, then bisection to ``resolution``); ``t_max`` if it
    stays stable over the whole range, 0 if it is not stable without lag."""
    zoh = _plant_zoh(model, ctrl.h)
    stable = lambda T: spectral_radius(model, ctrl, T, zoh) < 1
    if not stable(0.0):
        return 0.0
    grid = np.linspace(0.0, t_max, 21)
    lo = 0.0
    for T in grid[1:]:
        if not stable(T):
            hi = T
            while hi - lo > resolution:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if stable(mid) else (lo, mid)
            return float(lo)
        lo = T
    return float(t_max)


def lag_margin_entry(margin: float, t_max: float) -> dict:
    """A :func:`lag_margin` result under what it is: ``lag_margin_s`` (unstable
    just above it) or, when the loop stayed stable over the whole search,
    ``lag_margin_s_at_least`` = the search limit ``t_max`` (no margin found)."""
    return {"lag_margin_s": margin} if margin < t_max else {"lag_margin_s_at_least": t_max}


@dataclass(frozen=True)
class LinearLaw:
    r"""A step object's whole law when it is linear up to Eq. 2, as data.

    For a linear controller (``uref = Cc xc + Dc w``, ``xc+ = Ac xc + Bc w``,
    ``w = [ys; u_prev]``) on the ideal semi-active dampers with the force
    lag of Eq. 3 (``F_a+ = a F_a + (1 - a) F_d``, the force held over the
    step ``f = F_d + (F_a - F_d) m``), the only operation that is not a
    matrix product is Eq. 2's clip of ``F_d``.  A plant that can fold the
    rest into its own state update (the linearised detailed plant,
    :func:`saps.detailed.linear_plant.closed_loop_outputs`) asks the step
    object for this with :func:`linear_law`, steps the law itself, and hands
    the end state back with ``finish``.

    Attributes
    ----------
    Ac, Bc, Cc, Dc : ndarray
        The controller as it is stepped (see the module docstring).
    E : ndarray or None
        What the state estimates after a step, ``E @ xc[k+1]``.
    dampers : saps.damper.SemiActiveDampers
        Eq. 2 bounds, Eq. 3 factors (``alpha``, ``mean_factor``), sharing.
    finish : callable
        ``finish(xc, u, uref, f, held, demand)``: the step object's state
        after the last step, as if it had made every step itself.
    """

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    E: np.ndarray | None
    dampers: object
    finish: object


def linear_law(step_obj) -> LinearLaw | None:
    """The :class:`LinearLaw` of a step object, or ``None`` when its step is
    not that law (MR dampers, faults, an active actuator, the coefficient
    lag, a state that is not the reset state) or it does not say."""
    get = getattr(step_obj, "linear_law", None)
    return None if get is None else get()


class Stepped:
    """A step object as it is, without its :class:`LinearLaw`: a plant that
    would fold the law into its update steps the object every sample (the
    reference of the folded loop, for checks and benchmarks)."""

    def __init__(self, step_obj):
        self.__dict__["_obj"] = step_obj

    def __getattr__(self, name):
        if name == "linear_law":
            raise AttributeError(name)
        return getattr(self._obj, name)


def _fresh_dampers(d) -> bool:
    """Ideal semi-active dampers with the force lag, at their reset state."""
    from .damper import SemiActiveDampers
    return (type(d) is SemiActiveDampers and d._force_lag
            and not np.any(d.force) and not np.any(d.demand))


class LinearSAPSController:
    """A :class:`DiscreteController` plus the semi-active dampers: a step object
    with the interface of :class:`saps.damper.SAPSController`.

    At each sample the plant hands over the 7 accelerations ``ys`` and the
    elongation speeds ``v`` of all dampers; :meth:`step` returns the damper
    forces to hold until the next sample (Eq. 2 clipping and Eq. 3 lag by
    :class:`saps.damper.SemiActiveDampers`, or the reference itself with
    ``actuator="active"``).

    Parameters
    ----------
    ctrl : DiscreteController
    params : VehicleParams
        For the damper range, T_r and dampers per wheelset.
    actuator : {"semi-active", "active"}
    lag : {"force", "coefficient"}
    time_constant : float, optional
        Override of T_r.
    """

    def __init__(self, ctrl: DiscreteController, params, actuator: str = "semi-active",
                 lag: str = "force", time_constant: float | None = None):
        from .damper import SemiActiveDampers
        if actuator not in ("semi-active", "active"):
            raise SapsInputError("damper model not available for this controller kind",
                                 key="dampers", value=actuator,
                                 allowed="semi-active, active (the MR damper runs with LQG only)")
        sad = SemiActiveDampers.from_params(params, step=ctrl.h, lag=lag)
        if time_constant is not None:
            sad = dataclasses.replace(sad, time_constant=time_constant)   # re-validated
        self.dampers = sad
        self.active = actuator == "active"
        self.estimate_names = ctrl.estimate_names
        self.set_controller(ctrl)
        self.xc = np.zeros(ctrl.order)
        self.reset()

    def set_controller(self, ctrl: DiscreteController):
        """Use new controller matrices from the next step on, keeping the state
        (gain scheduling: the state keeps its meaning across the schedule)."""
        self.ctrl = ctrl
        # [uref; xc+] = F [xc; w]: one matrix-vector product per step
        self._F = np.block([[ctrl.Cc, ctrl.Dc], [ctrl.Ac, ctrl.Bc]])
        self._nc = ctrl.order
        self._E = ctrl.estimate_matrix
        self._K = ctrl.K

    def reset(self):
        self.dampers.reset()
        self.xc = np.zeros(self._nc)
        self._z = np.zeros(self._nc + N_SENSORS + N_INPUTS)
        self.u = np.zeros(N_INPUTS)      # applied wheelset forces, held since the last step
        self.uref = np.zeros(N_INPUTS)
        self.force = np.zeros(self.dampers.n)

    #: no fault injection or monitoring here (saps.faults runs with the LQG)
    fault_spec: list = []
    fault_events: list = []

    def estimate(self) -> np.ndarray:
        """What the controller state estimates after the last step (named by
        ``estimate_names``; empty for controllers without a physical state)."""
        if self._E is None:
            return np.zeros(0)
        return self._E @ self.xc

    def linear_law(self) -> LinearLaw | None:
        """This step object as a :class:`LinearLaw` (``None``: the active
        actuator, the coefficient lag, or a state other than the reset one).
        The matrices are those stepped now (a scheduled controller's at its
        current speed)."""
        if self.active or not _fresh_dampers(self.dampers) or np.any(self.xc) or np.any(self.u):
            return None
        nc, F = self._nc, self._F
        return LinearLaw(Ac=F[N_INPUTS:, :nc], Bc=F[N_INPUTS:, nc:], Cc=F[:N_INPUTS, :nc],
                         Dc=F[:N_INPUTS, nc:], E=self._E, dampers=self.dampers,
                         finish=self._finish)

    def _finish(self, xc, u, uref, f, held, demand):
        self.xc, self.u, self.uref, self.force = xc, u, uref, f
        self.dampers.force, self.dampers.demand = held, demand

    def step(self, ys, v, x_true=None):
        """One control sample; ``x_true`` replaces the estimate by the true
        plant state (diagnostic, only for controllers with a state feedback K)."""
        nc = self._nc
        z = self._z
        z[:nc] = self.xc
        z[nc:nc + N_SENSORS] = ys
        z[nc + N_SENSORS:] = self.u
        out = self._F @ z
        uref, self.xc = out[:N_INPUTS], out[N_INPUTS:]
        if x_true is not None:
            if self._K is None:
                raise SapsInputError("this controller has no state feedback to feed the "
                                     "true state", key="estimator", value="true",
                                     allowed="kalman")
            uref = -(self._K @ x_true)
        d = self.dampers
        if self.active:
            f = d.share_reference(uref)
            d.demand = f
            self.u = d.wheelset_forces(f)
        else:
            f, self.u = d.update_wheelsets(uref, v)
        self.uref, self.force = uref, f
        return f


class LinearDesign:
    """Mixin of the designs whose controller is one :class:`DiscreteController`
    (``discrete(h)``) checked by ``check(h)``: their step object."""

    def step_controller(self, params, h, *, actuator="semi-active", lag="force",
                        time_constant=None):
        """:class:`LinearSAPSController` at period h, after the check at h."""
        if h not in self.checks:
            self.check(h)
        return LinearSAPSController(self.discrete(h), params, actuator=actuator, lag=lag,
                                    time_constant=time_constant)


def estimate_view(step_obj):
    """``(names, get)`` of what a step object estimates, for the recorder:
    ``get()`` returns the current values.  Works for
    :class:`LinearSAPSController` (its named estimate), for
    :class:`saps.damper.SAPSController` (the 14 Kalman states) and for any
    object with an ``lqg.x`` (states numbered when it has no design model)."""
    names = getattr(step_obj, "estimate_names", None)        # a LinearSAPSController
    if names is not None:
        return names, step_obj.estimate
    lqg = step_obj.lqg
    model = getattr(getattr(lqg, "design", None), "model", None)
    names = tuple(model.states) if model is not None else tuple(
        f"x{i}" for i in range(len(lqg.x)))
    return names, lambda: step_obj.lqg.x           # a fault fallback may replace the observer
