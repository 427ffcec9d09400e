r"""The detailed model linearised about its static equilibrium, as a fast plant.

``saps run --model detailed-linear`` (and sweeps) run this state-space model
instead of the nonlinear Exudyn time integration: the same vehicle (FE
car-body, bogies, wheelsets with Hertz contact and creep, Maxwell yaw
dampers, traction links, converter), the same track input, the same
controller and damper step object (:meth:`saps.damper.SAPSController.step`
at the controller rate), the same result channels.

The linear model
----------------
:func:`build_linear_plant` takes the **semi-active** detailed model (primary
dampers as force inputs) at its static equilibrium and speed ``V`` and
writes it as

.. math::

    M \ddot q + D \dot q + K q = B_f f + B_w w, \qquad q = T y

``M, D, K``: Exudyn's linearisation (:func:`saps.detailed.linear.linearize`,
numerical Jacobians of every element; ``D`` holds the creep damping
``f11/V``, so the model is per speed); ``T``: the null space of the
constraints.  The input matrices are the derivatives of Exudyn's ODE2
right-hand side (the generalised forces of every element), taken on the
assembled model, so any element that reads the rail or the damper forces
is covered:

* ``B_f = d rhs / d f`` for the 8 damper forces ``f`` (set through
  :meth:`DetailedModel.set_damper_forces`; it is exactly ``J_d^T``, the
  transpose of the damper-speed map, by virtual power);
* ``B_w = d rhs / d w`` for ``w = [dZ_1..dZ_4, Z_1..Z_4]`` (Eq. 13 order:
  rail rate, then rail level under each axle; both wheels of an axle see the
  same rail).  For the Hertz wheels ``P = (delta/G)^{3/2} + c (dZ - v)``
  this is, per wheel, ``k_w J_w^T`` on ``Z`` and ``c J_w^T`` on ``dZ`` with
  ``k_w = dP/d delta = 1.5 P_0^{1/3}/G`` at the static load ``P_0`` and
  ``J_w`` the vertical row of the wheel point (checked against this closed
  form in ``tests/test_linear_plant.py``).

In first-order form ``x = [y; y']``, ``x' = A x + B_u f + B_w w`` with
``y'' = M_r^{-1}(T^T(B_f f + B_w w) - K_r y - D_r y')``.  The outputs are
linear in ``(x, f, w)``::

    out = C x + D_u f + D_w w

* the 7 accelerometers (:meth:`DetailedModel.measurements` order: car-body
  floor front, centre, rear, bogie 1 front, rear, bogie 2 front, rear),
  ``J_s q''``: **accelerations have a direct feedthrough** ``D_u`` (a
  damper force accelerates the bogie at once) and, for wheelset rows,
  ``D_w``;
* the 8 damper elongation speeds ``J_d q'`` and strokes ``J_d q``;
* the 8 dynamic wheel loads ``dP = dP/dq q + dP/dq' q' + dP/dw w``
  (derivatives of the contact elements' force output; feedthrough from
  the rail);
* the rigid car-body and bogie coordinates of the reduced models' state.

Rigid-body modes.  The vehicle can roll along the track (every body surges,
the wheels spin: no stiffness, no damping) and each wheelset's spin has no
stiffness: six eigenvalues at 0 (a Jordan block).  None of the outputs sees
them (``C`` vanishes on their invariant subspace, checked), so they are
removed exactly: the real Schur form of ``A`` with these eigenvalues first,
``A = Q [[U11, U12], [0, U22]] Q^T``, leaves ``xi_2 = Q_2^T x`` with its own
dynamics ``xi_2' = U22 xi_2 + Q_2^T (B_u f + B_w w)``.  Every other state is
kept: the Maxwell internal points (eigenvalues ``-Cd/m ~ -5e5 /s``) and the
wheel-on-Hertz-spring modes (~165 Hz) are integrated exactly by the
discretisation below, so truncating them would only lose accuracy; the
state count is not what limits the speed (the controller step is).

The passive plant is the same model with ``f = -c v_d`` (``c`` the passive
primary damping per damper): ``A_p = A - c B_u C_v``,
``C_p = C - c D_u C_v``.  That it equals Exudyn's linearisation of the
passive model (dampers as connectors) is tested.

Discretisation (exact, at the controller period ``h``): zero-order hold on
``f`` (held by the controller over a step) and a cubic Hermite hold on the
rail (each level through its sampled level and rate at both ends of a step,
its rate the derivative: a piecewise-linear rail would kink at every sample,
which the stiff contacts feel), by the Van Loan exponential of
:func:`saps.simulate.discretise`::

    x[k+1] = Phi x[k] + G_u f[k] + G_w0 w[k] + G_w1 w[k+1]

Timing as in the Exudyn hook: at ``t_k`` the sensors feel the force held
since ``t_{k-1}``, the controller returns ``f[k]``, held until ``t_{k+1}``.

Limits.  The wheel cannot lose contact (``P_0 + dP`` may go negative where
the nonlinear plant would lift the wheel): every run checks it and records
``meta["contact_check"]``, with a warning when a dynamic wheel load
exceeds the static one.  The static equilibrium is the one of
:func:`~saps.detailed.vehicle.build_detailed`; large-rotation, Hertz and
creep nonlinearities are dropped.

Cache.  The continuous model of a vehicle and speed is stored in
``~/.cache/saps/linear/`` (``$SAPS_CACHE/linear``), keyed by the vehicle
values, the car-body FE file, the speed, the model options, the source of
``saps/detailed`` and :data:`LINEAR_PLANT_VERSION`; written atomically
(:mod:`saps.io`).  A run from the cache builds no Exudyn model.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import time as _time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg as sl

from ..errors import SapsInputError, SimulationError
from ..params import VehicleParams
from ..stepped_law import clip_ufunc as _clip_ufunc, law_terms   # Eq. 2's clip, its terms
from .options import check_speed

#: bump when the linearisation or the stored arrays change meaning
LINEAR_PLANT_VERSION = "linear-plant-1"
#: the lead-in of the detailed plant (``simulate_detailed_case``): the track
#: is faded in over it, then it is dropped
DETAILED_SETTLE = 1.0
#: eigenvalues below this modulus [rad/s] are the rigid-body modes
RIGID_EIGENVALUE = 1e-3
#: output rows whose part on the rigid subspace exceeds this fraction of the
#: row's norm make the rigid modes observable (then they cannot be dropped)
RIGID_OBSERVABILITY = 1e-7
#: the 7 accelerometers in :meth:`DetailedModel.measurements` order (channel
#: ``sensor_<name>`` of the detailed plant's results)
SENSOR_NAMES = ("carbody_front", "carbody_centre", "carbody_rear", "bogie1_front",
                "bogie1_rear", "bogie2_front", "bogie2_rear")
_N_AXLES = 4

_MEMORY: dict = {}


# ------------------------------------------------------------------ the model
@dataclass(frozen=True)
class LinearPlant:
    """Continuous linear model of the semi-active detailed vehicle at a speed.

    ``x' = A x + Bu f + Bw w``, ``out = C x + Du f + Dw w`` on the
    non-rigid Schur coordinates (see the module docstring).  Output rows
    are named in :attr:`outputs`; :meth:`rows` gives the slice of a group.

    Attributes
    ----------
    speed : float
        m/s.
    passive_damping : float
        Primary vertical damping per damper [N s/m] (``-c v`` for passive).
    static_loads : ndarray (8,)
        Static wheel loads P0 [N] (order of :attr:`wheel_names`).
    info : dict
        Dimensions, dropped rigid eigenvalues, cache key, build time.
    """

    A: np.ndarray
    Bu: np.ndarray
    Bw: np.ndarray
    C: np.ndarray
    Du: np.ndarray
    Dw: np.ndarray
    outputs: tuple
    speed: float
    passive_damping: float
    static_loads: np.ndarray
    axle_positions: np.ndarray
    wheel_names: tuple
    true_state_signs: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def rows(self, group: str) -> slice:
        """Slice of the output rows of a group: ``sensor``, ``damper_velocity``,
        ``damper_stroke``, ``contact``, ``true_q``, ``true_v``."""
        idx = [i for i, n in enumerate(self.outputs) if n.split(":")[0] == group]
        if not idx:
            raise SapsInputError("unknown output group", key="group", value=group,
                                 allowed="sensor, damper_velocity, damper_stroke, contact, "
                                         "true_q, true_v")
        return slice(idx[0], idx[-1] + 1)

    def passive(self) -> "LinearPlant":
        """The passive vehicle: every damper ``f = -c v`` (static output feedback)."""
        cv = self.rows("damper_velocity")
        if np.any(self.Du[cv]) or np.any(self.Dw[cv]):
            raise SimulationError("internal: damper speeds with a direct feedthrough")
        c = self.passive_damping
        Cv = self.C[cv]
        return dataclasses.replace(self, A=self.A - c * self.Bu @ Cv, C=self.C - c * self.Du @ Cv,
                                   info={**self.info, "passive": True})

    def discrete(self, h: float) -> "DiscretePlant":
        """Exact discretisation at period ``h``: ZOH on f; on w, each rail level
        the cubic Hermite polynomial through its levels and rates at both ends
        of the step and each rate its derivative (:func:`saps.simulate.discretise`).
        A first-order hold (piecewise-linear rail) put a kink into the rail
        at every sample, which the stiff Hertz contacts (the wheelset mode near
        160 Hz) felt: the contact forces of a 20 Hz harmonic rail came out
        9 % low at 1 ms; the car-body and bogie channels change little (the
        study's N_MVz by at most 0.2 %)."""
        from ..simulate import discretise
        na = self.Bw.shape[1] // 2                    # w = [dZ_1..na, Z_1..na]
        Phi, Gu, Gw0, Gw1 = discretise(self.A, self.Bu, self.Bw, h,
                                       rate_pairs=[(j, na + j) for j in range(na)])
        return DiscretePlant(Phi=Phi, Gu=Gu, Gw0=Gw0, Gw1=Gw1, h=float(h), plant=self)


@dataclass(frozen=True)
class DiscretePlant:
    """``x[k+1] = Phi x[k] + Gu f[k] + Gw0 w[k] + Gw1 w[k+1]`` at period ``h``
    (:meth:`LinearPlant.discrete`: ZOH on f, cubic Hermite rail)."""

    Phi: np.ndarray
    Gu: np.ndarray
    Gw0: np.ndarray
    Gw1: np.ndarray
    h: float
    plant: LinearPlant

    def continuous_eigenvalues(self) -> np.ndarray:
        """``ln(z)/h`` of the eigenvalues ``z`` of ``Phi`` (a mode whose ``z``
        underflows to 0, ``Re(lambda) h`` below about -745, gives ``-inf``)."""
        z = np.linalg.eigvals(self.Phi)
        with np.errstate(divide="ignore"):
            return np.log(z.astype(complex)) / self.h

    def input_terms(self, W: np.ndarray) -> np.ndarray:
        """``Gw0 w[k] + Gw1 w[k+1]`` for every step (the last one holds
        ``w`` constant), as one matrix product: ``(N, n)``."""
        out = W @ self.Gw0.T
        out[:-1] += W[1:] @ self.Gw1.T
        out[-1] += W[-1] @ self.Gw1.T
        return out


# ------------------------------------------------------------------ linearisation
class _ConstantRail:
    """Rail level and rate per axle, constant in time (for the derivatives)."""

    def __init__(self, z, dz):
        self.z, self.dz = list(map(float, z)), list(map(float, dz))

    def at(self, t, j):
        return self.z[j], self.dz[j]


def _maps(model):
    """The model's linear kinematic maps at the nominal geometry: the 7
    accelerometers (rows of q'') and the 8 damper elongations (rows of q, q')."""
    return np.asarray(model.sensor_jacobian, float), np.asarray(model.damper_jacobian, float)


def _ode2_rhs(model) -> np.ndarray:
    """Exudyn's ODE2 right-hand side (generalised forces, ``M q'' = rhs``) at
    the stored initial state (the static equilibrium)."""
    import exudyn as exu
    from .settings import quiet_console, quiet_settings
    solver = exu.MainSolverStatic()
    with quiet_console():
        solver.InitializeSolver(model.mbs, quiet_settings())
        solver.ComputeODE2RHS(model.mbs)
    return np.array(solver.GetSystemResidual())[:model.n_coordinates]


def input_matrices(model, dz_step: float = 1e-3, z_step: float = 1e-7):
    """``B_f`` (n x 8) and ``B_w`` (n x 8, ``w = [dZ_1..4, Z_1..4]``): the
    derivatives of the ODE2 right-hand side of a semi-active
    :class:`~saps.detailed.vehicle.DetailedModel` at its static equilibrium.

    The damper forces enter linearly (one-sided difference of unit forces);
    the rail level by a central difference of ``z_step`` (the Hertz law is
    nonlinear: the error is ``O(z_step^2 / delta_0^2)`` relative, 1e-6 for
    the 80 um static compression), the rail rate by a difference of
    ``dz_step`` (the contact damping is linear in it)."""
    if not model.semi_active:
        raise SapsInputError("the input matrices need the semi-active model", key="semi_active",
                             value=False, allowed="True")
    saved = model._rail
    na = len(model.axle_positions)
    try:
        zero = np.zeros(na)
        model._rail = _ConstantRail(zero, zero)
        model.set_damper_forces(np.zeros(len(model.dampers)))
        r0 = _ode2_rhs(model)
        Bf = np.empty((model.n_coordinates, len(model.dampers)))
        for d in range(len(model.dampers)):
            f = np.zeros(len(model.dampers))
            f[d] = 1.0
            model.set_damper_forces(f)
            Bf[:, d] = _ode2_rhs(model) - r0
        model.set_damper_forces(np.zeros(len(model.dampers)))
        Bw = np.empty((model.n_coordinates, 2 * na))
        for j in range(na):
            e = np.zeros(na)
            e[j] = dz_step
            model._rail = _ConstantRail(zero, e)
            Bw[:, j] = (_ode2_rhs(model) - r0) / dz_step
            e = np.zeros(na)
            e[j] = z_step
            model._rail = _ConstantRail(e, zero)
            rp = _ode2_rhs(model)
            model._rail = _ConstantRail(-e, zero)
            Bw[:, na + j] = (rp - _ode2_rhs(model)) / (2 * z_step)
    finally:
        model._rail = saved
    return Bf, Bw


def contact_derivatives(model, q_step: float = 1e-8, v_step: float = 1e-6, z_step: float = 1e-7):
    """Derivatives of the vertical wheel loads ``P`` (8 wheels, compression
    positive) with respect to q, q' (8 x n each) and w (8 x 8), from the
    contact elements' own force output (central differences about the
    static equilibrium)."""
    import exudyn as exu
    mbs, sd = model.mbs, model.mbs.systemData
    OVT, CUR = exu.OutputVariableType, exu.ConfigurationType.Current
    cfg_init = exu.ConfigurationType.Initial
    q0 = np.asarray(sd.GetODE2Coordinates(configuration=cfg_init), float)
    v0 = np.asarray(sd.GetODE2Coordinates_t(configuration=cfg_init), float)
    objs = [oh for oh, _ in model.contacts]
    na = len(model.axle_positions)
    saved = model._rail

    def loads():
        return np.array([-mbs.GetObjectOutput(o, OVT.Force, configuration=CUR)[2] for o in objs])

    n = model.n_coordinates
    dPdq, dPdv = np.zeros((len(objs), n)), np.zeros((len(objs), n))
    dPdw = np.zeros((len(objs), 2 * na))
    zero = np.zeros(na)
    try:
        model._rail = _ConstantRail(zero, zero)
        sd.SetODE2Coordinates(list(q0), configuration=CUR)
        sd.SetODE2Coordinates_t(list(v0), configuration=CUR)
        for i in range(n):
            for vec, step, out, setter in ((q0, q_step, dPdq, sd.SetODE2Coordinates),
                                           (v0, v_step, dPdv, sd.SetODE2Coordinates_t)):
                e = vec.copy()
                e[i] += step
                setter(list(e), configuration=CUR)
                fp = loads()
                e[i] -= 2 * step
                setter(list(e), configuration=CUR)
                out[:, i] = (fp - loads()) / (2 * step)
                setter(list(vec), configuration=CUR)
        for j in range(na):
            for col, step in ((j, v_step), (na + j, z_step)):     # rail rate, rail level
                e = np.zeros(na)
                e[j] = step
                pm = []
                for s in (1.0, -1.0):
                    model._rail = (_ConstantRail(zero, s * e) if col < na
                                   else _ConstantRail(s * e, zero))
                    pm.append(loads())
                dPdw[:, col] = (pm[0] - pm[1]) / (2 * step)
    finally:
        model._rail = saved
        sd.SetODE2Coordinates(list(q0), configuration=CUR)
        sd.SetODE2Coordinates_t(list(v0), configuration=CUR)
    return dPdq, dPdv, dPdw


def build_linear_plant(model) -> LinearPlant:
    """Linearise a semi-active :class:`~saps.detailed.vehicle.DetailedModel`
    (see the module docstring for the equations).

    Raises
    ------
    SapsInputError
        The model is not semi-active or has no Hertz wheelsets.
    SimulationError
        An output sees a rigid-body mode, or a non-rigid mode is unstable.
    """
    from .closed_loop import _TRUE_STATE
    from .linear import linearize
    wall0 = _time.perf_counter()
    if not model.semi_active:
        raise SapsInputError("the linear plant is built from the semi-active model",
                             key="semi_active", value=False, allowed="True")
    if not model.contacts:
        raise SapsInputError("the linear plant needs Hertz wheelsets (rail input)",
                             key="wheelsets", value=model.options.wheelsets, allowed="hertz")
    lin = linearize(model)
    T = lin.T
    Mr, Dr, Kr = lin.reduced
    r = T.shape[1]
    Bf, Bw = input_matrices(model)
    dPdq, dPdv, dPdw = contact_derivatives(model)
    Js, Jd = _maps(model)
    Minv_T = np.linalg.solve(Mr, T.T)                      # r x n
    Ay = -np.linalg.solve(Mr, np.hstack([Kr, Dr]))         # y'' = Ay [y; y'] + ...
    Byu, Byw = Minv_T @ Bf, Minv_T @ Bw
    A = np.block([[np.zeros((r, r)), np.eye(r)], [Ay]])
    Bu = np.vstack([np.zeros((r, Bf.shape[1])), Byu])
    Bwr = np.vstack([np.zeros((r, Bw.shape[1])), Byw])
    Z = np.zeros
    n_w, n_f, n_d, n_c = Bw.shape[1], Bf.shape[1], Jd.shape[0], dPdq.shape[0]
    idx = [model.coordinate_index(name) for name, _ in _TRUE_STATE]
    sel = np.zeros((len(idx), model.n_coordinates))
    sel[np.arange(len(idx)), idx] = 1.0
    blocks = [  # (group, names, C, Du, Dw)
        ("sensor", SENSOR_NAMES, Js @ T @ Ay, Js @ T @ Byu, Js @ T @ Byw),
        ("damper_velocity", model.wheel_names, np.hstack([Z((n_d, r)), Jd @ T]), Z((n_d, n_f)),
         Z((n_d, n_w))),
        ("damper_stroke", model.wheel_names, np.hstack([Jd @ T, Z((n_d, r))]), Z((n_d, n_f)),
         Z((n_d, n_w))),
        ("contact", model.wheel_names, np.hstack([dPdq @ T, dPdv @ T]), Z((n_c, n_f)), dPdw),
        ("true_q", [n for n, _ in _TRUE_STATE], np.hstack([sel @ T, Z((len(idx), r))]),
         Z((len(idx), n_f)), Z((len(idx), n_w))),
        ("true_v", [n for n, _ in _TRUE_STATE], np.hstack([Z((len(idx), r)), sel @ T]),
         Z((len(idx), n_f)), Z((len(idx), n_w))),
    ]
    outputs = tuple(f"{g}:{nm}" for g, names, *_ in blocks for nm in names)
    C = np.vstack([b[2] for b in blocks])
    Du = np.vstack([b[3] for b in blocks])
    Dw = np.vstack([b[4] for b in blocks])

    # drop the rigid-body modes (eigenvalues ~ 0): real Schur form with them first
    U, Q, n_rigid = sl.schur(A, output="real",
                             sort=lambda re, im: math.hypot(re, im) < RIGID_EIGENVALUE)
    lam_rigid = np.linalg.eigvals(U[:n_rigid, :n_rigid]) if n_rigid else np.zeros(0)
    Q1, Q2 = Q[:, :n_rigid], Q[:, n_rigid:]
    seen = np.linalg.norm(C @ Q1, axis=1) / np.maximum(np.linalg.norm(C, axis=1), 1e-300)
    if n_rigid and seen.max() > RIGID_OBSERVABILITY:
        k = int(np.argmax(seen))
        raise SimulationError(f"linear plant: output {outputs[k]} sees a rigid-body mode "
                              f"(share {seen[k]:.2e}); it cannot be dropped")
    A2 = U[n_rigid:, n_rigid:]
    lam = np.linalg.eigvals(A2)
    if lam.real.max() > 1e-9 * max(1.0, np.abs(lam).max()):
        raise SimulationError("linear plant: an unstable mode at the static equilibrium "
                              f"(eigenvalue {lam[np.argmax(lam.real)]:.4g} /s)")
    signs = np.array([float(s) for _, s in _TRUE_STATE])
    info = {"n_coordinates": model.n_coordinates, "n_independent": r, "n_rigid_dropped": n_rigid,
            "rigid_eigenvalues": [abs(complex(v)) for v in lam_rigid],
            "rigid_observability": float(seen.max()) if n_rigid else 0.0,
            "n_states": int(A2.shape[0]), "fastest_eigenvalue": float(np.abs(lam).max()),
            "build_time_s": _time.perf_counter() - wall0}
    return LinearPlant(A=A2, Bu=Q2.T @ Bu, Bw=Q2.T @ Bwr, C=C @ Q2, Du=Du, Dw=Dw,
                       outputs=outputs, speed=float(model.speed),
                       passive_damping=float(model.params.primary.vertical_damping / 2),
                       static_loads=np.asarray(model.static["wheel_loads_n"], float),
                       axle_positions=np.asarray(model.axle_positions, float),
                       wheel_names=tuple(model.wheel_names), true_state_signs=signs, info=info)


# ------------------------------------------------------------------ cache
_ARRAYS = ("A", "Bu", "Bw", "C", "Du", "Dw", "static_loads", "axle_positions", "true_state_signs")


def _source_digest() -> str:
    """Hash of the source of ``saps/detailed`` (the model the plant linearises)."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_key(params: VehicleParams, speed: float, options=None) -> str:
    """Key of a linearisation: vehicle values, car-body FE file, speed, options,
    the source of ``saps/detailed`` and :data:`LINEAR_PLANT_VERSION`."""
    from .carbody import load_carbody_config
    from .options import make_options
    cfg = load_carbody_config()
    src = {"version": LINEAR_PLANT_VERSION, "source": _source_digest(),
           "vehicle": json.loads(params.model_dump_json(exclude={"source", "digest"})),
           "carbody": json.loads(cfg.model_dump_json(exclude={"source", "digest"})),
           "speed": f"{float(speed):.10g}", "options": dataclasses.asdict(make_options(options))}
    raw = json.dumps(src, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(raw.encode()).hexdigest()[:24]


def default_cache_dir() -> Path:
    """``<saps cache>/linear`` beside the car-body FE modes."""
    from .carbody import default_cache_dir as carbody_dir
    return carbody_dir().parent / "linear"


def _save(plant: LinearPlant, path: Path) -> None:
    from ..io import atomic_write_bytes, to_json
    meta = {"outputs": list(plant.outputs), "speed": plant.speed,
            "passive_damping": plant.passive_damping, "wheel_names": list(plant.wheel_names),
            "info": plant.info, "version": LINEAR_PLANT_VERSION}
    buf = io.BytesIO()
    np.savez(buf, meta=np.array(to_json(meta, indent=None)),
             **{k: getattr(plant, k) for k in _ARRAYS})
    atomic_write_bytes(path, buf.getvalue())


def _load(path: Path) -> LinearPlant:
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        arrays = {k: np.ascontiguousarray(z[k]) for k in _ARRAYS}
    if meta.get("version") != LINEAR_PLANT_VERSION:
        raise ValueError("foreign cache file")
    return LinearPlant(**arrays, outputs=tuple(meta["outputs"]), speed=float(meta["speed"]),
                       passive_damping=float(meta["passive_damping"]),
                       wheel_names=tuple(meta["wheel_names"]), info=meta["info"])


def linear_plant(params: VehicleParams, speed: float, *, options=None, cache: bool = True,
                 cache_dir: str | Path | None = None) -> LinearPlant:
    """The linear plant of a vehicle at a speed [m/s], from the cache or built
    (builds the semi-active :func:`~saps.detailed.vehicle.build_detailed`
    model with the default car-body FE modes, ~1-2 s, then caches it).

    ``info["cache"]`` says ``"memory"``, ``"disk"`` or ``"built"``.
    """
    if not isinstance(params, VehicleParams):
        raise SapsInputError("params must be a VehicleParams (saps.params.load_vehicle)",
                             key="params", value=type(params).__name__)
    V = check_speed(speed)
    key = cache_key(params, V, options)
    if key in _MEMORY:
        plant = _MEMORY[key]
        return _with_info(plant, cache="memory")
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"linear-{key}.npz"
    if cache and path.exists():
        try:
            plant = _with_info(_load(path), cache="disk", key=key)
            _MEMORY[key] = plant
            return plant
        except Exception:          # damaged or foreign file: rebuild and overwrite
            pass
    from .vehicle import build_detailed        # (the Exudyn model: only to build)
    model = build_detailed(params, speed=V, semi_active=True, options=options)
    try:
        plant = _with_info(build_linear_plant(model), cache="built", key=key)
    finally:
        model.close()                  # (Exudyn would keep it: DetailedModel.close)
    if cache:
        try:
            _save(plant, path)
        except OSError:
            pass                   # a read-only cache only costs time
    _MEMORY[key] = plant
    return plant


def _with_info(plant: LinearPlant, **info) -> LinearPlant:
    return dataclasses.replace(plant, info={**plant.info, **info})


# ------------------------------------------------------------------ the plant
_DISCRETE: dict = {}


_DISCRETE_ARRAYS = ("Phi", "Gu", "Gw0", "Gw1")


def _discrete(plant: LinearPlant, h: float, passive: bool) -> DiscretePlant:
    """The discretisation of the semi-active or passive plant, memoised and,
    for a cached plant, kept on disk beside it (its matrix exponentials are
    most of a run's set-up: ~0.2 s against ~0.01 s to read them back; the
    same numbers, a float64 ``.npz`` round trip)."""
    key = (plant.info.get("key"), float(h), passive)
    d = _DISCRETE.get(key) if key[0] else None
    if d is not None:
        return d
    base = plant.passive() if passive else plant
    path = None
    folder = default_cache_dir()
    if key[0] and (folder / f"linear-{key[0]}.npz").exists():     # beside the cached plant
        path = folder / (f"discrete-{key[0]}-{float(h):.12g}-"
                         f"{'passive' if passive else 'semi-active'}.npz")
        try:
            with np.load(path, allow_pickle=False) as z:
                d = DiscretePlant(**{k: np.ascontiguousarray(z[k]) for k in _DISCRETE_ARRAYS},
                                  h=float(h), plant=base)
        except Exception:          # missing, damaged or foreign: compute it
            d = None
    if d is None:
        d = base.discrete(h)
        if path is not None:
            from ..io import atomic_write_bytes
            buf = io.BytesIO()
            np.savez(buf, **{k: getattr(d, k) for k in _DISCRETE_ARRAYS})
            try:
                atomic_write_bytes(path, buf.getvalue())
            except OSError:
                pass               # a read-only cache only costs time
    if key[0]:
        _DISCRETE[key] = d
    return d


def rail_inputs(plant: LinearPlant, spec: str, duration: float, dt: float, seed: int,
                settle: float = DETAILED_SETTLE, track=None):
    """``W`` (N+1, 8) = [dZ_1..4, Z_1..4] at ``t_k = k dt`` over lead-in + run,
    and the profile: exactly the samples the nonlinear plant's contacts
    interpolate (:func:`~saps.detailed.vehicle.detailed_track`, then the
    rail of ``simulate_detailed``: the irregularity faded in by a half-cosine
    ``w(t) = (1 - cos(pi t/settle))/2`` over the lead-in, ``Z w`` and
    ``dZ w + Z w'``; tested equal to it), without the per-axle Python
    lists the contact user functions need.  ``track``: the vehicle file's
    ``[track]`` section (for the default spec ``vehicle``)."""
    from .rail import faded_inputs
    from .solve import run_track
    profile = run_track(spec, plant.speed, plant.axle_positions, duration, seed=seed,
                        settle=settle, track=track)
    n_steps = int(round((settle + duration) / dt))
    t = np.arange(n_steps + 1) * dt
    z, dz = faded_inputs(profile, plant.speed, t, plant.axle_positions, settle)
    return np.ascontiguousarray(np.vstack([dz, z]).T), profile


#: steps per block of the runs (bounds the memory of long runs: the input
#: terms and histories of one block, ~8 MB)
BLOCK = 8192
#: steps per block of the closed loop (its per-step views of the block's
#: history are made once per run: 6 views a step)
STEP_BLOCK = 2048


def _step_pairs(W, c0, c1):
    """``[w_k, w_{k+1}]`` for ``k = c0..c1-1``: the rail input of those steps."""
    return np.hstack([W[c0:c1], W[c0 + 1:c1 + 1]])


def passive_outputs(dplant: DiscretePlant, W: np.ndarray, rows=None) -> np.ndarray:
    """Outputs ``out[0..N]`` (rows; ``rows``: a subset of the output rows) of a
    plant without control input (the passive plant) from ``x[0] = 0``, with
    no per-step Python loop.

    In the eigenvector basis ``A = V diag(lambda) V^-1`` each mode is the
    scalar recursion ``xi[k+1] = z xi[k] + beta[k]``, ``z = exp(lambda h)``,
    ``beta[k] = V^-1 (Gw0 w[k] + Gw1 w[k+1])`` (the exact rail-hold terms in modal
    form), run by :func:`scipy.signal.lfilter` block by block; one mode of
    each complex pair suffices, ``C x = Re(sum 2 C v_i xi_i) + (real modes)``.
    """
    from scipy.signal import lfilter
    plant = dplant.plant
    C = plant.C if rows is None else plant.C[rows]
    Dw = plant.Dw if rows is None else plant.Dw[rows]
    lam, V = np.linalg.eig(plant.A)
    Vinv = np.linalg.inv(V)
    keep = np.flatnonzero(lam.imag >= 0)
    weight = np.where(lam[keep].imag > 0, 2.0, 1.0)
    P = np.vstack([dplant.Gw0.T, dplant.Gw1.T]) @ Vinv[keep].T      # (16, modes)
    z = np.exp(lam[keep] * dplant.h)
    CV = C @ (V[:, keep] * weight)
    CVr, CVi = np.ascontiguousarray(CV.real.T), np.ascontiguousarray(CV.imag.T)
    N = W.shape[0] - 1
    out = W @ Dw.T                                   # + C x below; x[0] = 0
    zi = np.zeros((len(keep), 1), complex)
    for c0 in range(0, N, BLOCK):
        c1 = min(N, c0 + BLOCK)
        beta = np.asfortranarray(_step_pairs(W, c0, c1) @ P)        # columns: one per mode
        xi = np.empty_like(beta)                     # xi[k+1] for k = c0..c1-1
        for i in range(len(keep)):
            xi[:, i], zi[i] = lfilter([1.0], [1.0, -z[i]], beta[:, i], zi=zi[i])
        out[c0 + 1:c1 + 1] += xi.real @ CVr - xi.imag @ CVi
    return out


def _stepped_update(dplant: DiscretePlant):
    """The per-step matrices of a stepped closed loop (:func:`closed_loop_outputs`):
    ``G`` maps ``[f_k, x_k]`` to ``[x_{k+1}, o_{k+1}]`` (``o = [ys; v]``, the
    controller's inputs), ``Gext`` the rail pairs ``[w_k, w_{k+1}]`` to their
    terms; ``Dow`` the rail feedthrough to ``o``; and ``(n_s, n_o, n_f)``."""
    plant = dplant.plant
    so, sv = plant.rows("sensor"), plant.rows("damper_velocity")
    if so.stop != sv.start:
        raise SimulationError("internal: sensor and damper-speed rows must be adjacent")
    o_rows = slice(so.start, sv.stop)
    Co, Dou, Dow = plant.C[o_rows], plant.Du[o_rows], plant.Dw[o_rows]
    n_s, n_o, n_f = so.stop - so.start, o_rows.stop - o_rows.start, plant.Bu.shape[1]
    G = np.ascontiguousarray(np.block([[dplant.Gu, dplant.Phi],
                                       [Co @ dplant.Gu + Dou, Co @ dplant.Phi]]))
    Gw = np.vstack([dplant.Gw0.T, dplant.Gw1.T])                   # (16, n): r_k
    Gext = np.hstack([Gw, Gw @ Co.T + np.vstack([np.zeros_like(Dow.T), Dow.T])])
    return G, Gext, Dow, (n_s, n_o, n_f)


def closed_loop_outputs(dplant: DiscretePlant, W: np.ndarray, controller, noise=None):
    r"""Run the semi-active plant with ``controller.step(ys, v)`` at every step.

    A step object that is a linear law (:func:`saps.linear_controller.linear_law`:
    a linear controller on the ideal dampers with the force lag, from its
    reset state) is not called: :func:`_fused_closed_loop` folds it into the
    plant's update, the same numbers at half the cost per step.  What
    follows is the loop for every other step object.

    At ``t_k`` the 7 accelerometers ``ys`` (feeling the force ``f[k-1]``
    held since ``t_{k-1}``) and the 8 damper speeds ``v`` go to the
    controller; its forces ``f[k]`` are held until ``t_{k+1}``.  One
    matrix-vector product per step gives both the next state and the next
    controller inputs ``o = [ys; v]``:

    .. math::

        \begin{bmatrix} x_{k+1} \\ o_{k+1} \end{bmatrix} =
        \begin{bmatrix} G_u & \Phi \\ C_o G_u + D_{o,u} & C_o\Phi \end{bmatrix}
        \begin{bmatrix} f_k \\ x_k \end{bmatrix} +
        \begin{bmatrix} r_k \\ C_o r_k + D_{o,w} w_{k+1} \end{bmatrix}

    with ``r_k = Gw0 w_k + Gw1 w_{k+1}``; the input terms of a block of steps
    are one matrix product before its loop.  Row ``k`` of the block's history
    array holds ``[f_k, x_k, o_k]``, so the product reads ``[f_k, x_k]`` of
    row ``k`` and writes ``[x_{k+1}, o_{k+1}]`` into row ``k+1`` in place: no
    copies and no allocations in the loop.

    Parameters
    ----------
    dplant : DiscretePlant
        Of the semi-active plant.
    W : ndarray (N+1, 8)
        Rail input at ``t_0..t_N``.
    controller : saps.damper.SAPSController
        Anything with ``step(ys, v) -> forces`` and the attributes
        ``uref``, ``dampers.demand``, ``lqg.x`` (logged after each step).
    noise : ndarray (N+1, 7), optional
        Added to the accelerometers the controller sees.

    Returns
    -------
    out : ndarray (N+1, outputs)
        Every output row of the plant at ``t_0..t_N``.
    F : ndarray (N, 8)
        The forces returned at ``k = 0..N-1`` (held over the step after).
    Uref, Demand, Xhat : ndarray (N+1, ...)
        Per sample ``k = 0..N``: the controller's ``uref``,
        ``dampers.demand`` and estimate after its step; the controller
        samples ``t_N`` too (its forces there act on no step), so that row
        ``k`` of every output is the value at ``t_k`` (:func:`_sample_end`).
    """
    from ..linear_controller import estimate_view, linear_law
    law = linear_law(controller)
    est_names, estimate = estimate_view(controller)
    if law is not None:
        out, F, Uref, Dem, Xh = _fused_closed_loop(dplant, W, law, noise)
        so, sv = dplant.plant.rows("sensor"), dplant.plant.rows("damper_velocity")
        N = W.shape[0] - 1
        ys = out[N, so] if noise is None else out[N, so] + noise[N]
        Uref[N], Dem[N], Xh[N] = _sample_end(controller, ys, out[N, sv], estimate)
        return out, F, Uref, Dem, Xh
    plant = dplant.plant
    n, N = plant.n_states, W.shape[0] - 1
    G, Gext, Dow, (n_s, n_o, n_f) = _stepped_update(dplant)
    Ct, Dut, Dwt = plant.C.T, plant.Du.T, plant.Dw.T
    out = np.empty((N + 1, plant.C.shape[0]))
    F = np.empty((N, n_f))
    Uref = np.empty((N + 1, 4))
    Dem = np.empty((N + 1, n_f))
    Xh = np.empty((N + 1, len(est_names)))
    block = min(STEP_BLOCK, BLOCK, N)
    H = np.zeros((block + 1, n_f + n + n_o))          # row k: [f_k, x_k, o_k]
    Wext = np.empty((block, n + n_o))
    i_x, i_o, i_v = n_f, n_f + n, n_f + n + n_s
    H[0, i_o:] = W[0] @ Dow.T                         # o_0: x_0 = 0, no force yet
    if noise is not None:
        H[0, i_o:i_v] += noise[0]
    f_prev = np.zeros(n_f)
    step, dot = controller.step, np.dot
    # per-step views of H: the controller inputs o_k, the force slot, [f_k, x_k],
    # the slot of [x_{k+1}, o_{k+1}], and the step's input term (made once per
    # run: a slice costs a third of an add)
    rows = [(H[k, i_o:i_v], H[k, i_v:], H[k, :n_f], H[k, :i_o], H[k + 1, i_x:], Wext[k])
            for k in range(block)]
    # the controller's uref, damper demand and estimate after each step, kept
    # by reference as the Exudyn hook's Recorder does (a step object replaces
    # these arrays at every step, never changes them in place): an append
    # costs a sixth of a row copy
    rec_u, rec_d, rec_x = [], [], []
    for c0 in range(0, N, block):
        m = min(N, c0 + block) - c0
        wext = Wext[:m]
        dot(_step_pairs(W, c0, c0 + m), Gext, out=wext)
        if noise is not None:
            wext[:, n:n + n_s] += noise[c0 + 1:c0 + m + 1]
        add_u, add_d, add_x, sad = rec_u.append, rec_d.append, rec_x.append, controller.dampers
        for k in range(m):
            ys, v, f_slot, fx, nxt, w = rows[k]
            f_slot[:] = step(ys, v)
            add_u(controller.uref)
            add_d(sad.demand)
            add_x(estimate())                      # (a fallback may replace the observer)
            dot(G, fx, out=nxt)
            nxt += w
        Uref[c0:c0 + m], Dem[c0:c0 + m], Xh[c0:c0 + m] = rec_u, rec_d, rec_x
        rec_u.clear(), rec_d.clear(), rec_x.clear()
        Fb = H[:m, :n_f]
        F[c0:c0 + m] = Fb
        # out[k] = C x_k + Du f_{k-1} + Dw w_k for the block's rows
        out[c0:c0 + m] = H[:m, i_x:i_o] @ Ct + W[c0:c0 + m] @ Dwt
        out[c0] += f_prev @ Dut
        out[c0 + 1:c0 + m] += Fb[:-1] @ Dut
        f_prev = Fb[-1].copy()
        H[0] = H[m]
        if not np.isfinite(H[0]).all():
            bad = ~np.isfinite(out[c0:c0 + m]).all(axis=1)
            k = c0 + (int(np.argmax(bad)) if bad.any() else m)
            raise SimulationError("linear plant: the closed-loop state became NaN or infinite",
                                  time=k * dplant.h)
    out[N] = H[0, i_x:i_o] @ Ct + f_prev @ Dut + W[N] @ Dwt
    Uref[N], Dem[N], Xh[N] = _sample_end(controller, H[0, i_o:i_v], H[0, i_v:], estimate)
    return out, F, Uref, Dem, Xh


def _sample_end(controller, ys, v, estimate):
    """The controller's sample at ``t_N``, the end of the run: one more
    step on the inputs ``ys``, ``v`` there (what it returns acts on no
    step); its ``uref``, demand and ``estimate()`` after the step.  Without
    it the last row of the controller's channels would repeat ``t_{N-1}``'s."""
    controller.step(ys, v)
    return controller.uref, controller.dampers.demand, estimate()


#: steps per block of the batched closed loop (its history is (block, B, ...))
BATCH_BLOCK = 256


def closed_loop_outputs_batch(dplant: DiscretePlant, W: np.ndarray, controller, noise=None):
    r""":func:`closed_loop_outputs` for B runs in lockstep on the same rail
    input: ``controller`` is a :class:`saps.batch.BatchController`.

    The same update as the single run, every row of the batch at once::

        [x_{k+1}, o_{k+1}]_b = [f_k, x_k]_b G^T + [r_k, C_o r_k + D_{o,w} w_{k+1}]

    one matrix product ``(B, 8 + n) @ (8 + n, n + 15)`` per step, the rail
    term shared by all runs.  A run whose state becomes NaN or infinite is
    reported in ``failed`` (run -> :class:`SimulationError` with the time, as
    the single run raises it) and goes on being stepped without touching the
    others (no operation mixes the rows of two runs).

    Returns
    -------
    out : ndarray (N+1, B, outputs)
    F : ndarray (N, B, 8)
    Uref, Demand, Xhat : ndarray (N+1, B, ...)
        With the controller's sample at ``t_N`` (as the single run).
    failed : dict
    """
    plant = dplant.plant
    B = controller.B
    n, N = plant.n_states, W.shape[0] - 1
    G, Gext, Dow, (n_s, n_o, n_f) = _stepped_update(dplant)
    Gt = np.ascontiguousarray(G.T)
    Ct, Dut, Dwt = plant.C.T, plant.Du.T, plant.Dw.T
    out = np.empty((N + 1, B, plant.C.shape[0]))
    F = np.empty((N, B, n_f))
    Uref = np.empty((N + 1, B) + controller.uref.shape[1:])
    Dem = np.empty((N + 1, B, n_f))
    Xh = np.empty((N + 1, B) + controller.estimate.shape[1:])
    block = min(BATCH_BLOCK, N)
    H = np.zeros((block + 1, B, n_f + n + n_o))       # row k: [f_k, x_k, o_k] of each run
    Wext = np.empty((block, n + n_o))
    i_x, i_o, i_v = n_f, n_f + n, n_f + n + n_s
    H[0, :, i_o:] = W[0] @ Dow.T
    if noise is not None:
        H[0, :, i_o:i_v] += noise[0]
    f_prev = np.zeros((B, n_f))
    failed = {}
    step, matmul = controller.step, np.matmul
    rows = [(H[k, :, i_o:i_v], H[k, :, i_v:], H[k, :, :n_f], H[k, :, :i_o], H[k + 1, :, i_x:],
             Wext[k]) for k in range(block)]
    rec_u, rec_d, rec_x = [], [], []
    with np.errstate(invalid="ignore", over="ignore"):      # a failing run: see ``failed``
        for c0 in range(0, N, block):
            m = min(N, c0 + block) - c0
            wext = Wext[:m]
            np.dot(_step_pairs(W, c0, c0 + m), Gext, out=wext)
            if noise is not None:
                wext[:, n:n + n_s] += noise[c0 + 1:c0 + m + 1]
            add_u, add_d, add_x = rec_u.append, rec_d.append, rec_x.append
            for k in range(m):
                ys, v, f_slot, fx, nxt, w = rows[k]
                f_slot[...] = step(ys, v)
                add_u(controller.uref)
                add_d(controller.demand)
                add_x(controller.estimate)
                matmul(fx, Gt, out=nxt)
                nxt += w
            Uref[c0:c0 + m], Dem[c0:c0 + m], Xh[c0:c0 + m] = rec_u, rec_d, rec_x
            rec_u.clear(), rec_d.clear(), rec_x.clear()
            Fb = H[:m, :, :n_f]
            F[c0:c0 + m] = Fb
            ob = out[c0:c0 + m]
            matmul(H[:m, :, i_x:i_o], Ct, out=ob)
            ob += (W[c0:c0 + m] @ Dwt)[:, None, :]
            ob[0] += f_prev @ Dut
            ob[1:] += Fb[:-1] @ Dut
            f_prev = Fb[-1].copy()
            H[0] = H[m]
            bad = ~np.isfinite(H[0]).all(axis=1)
            for b in np.flatnonzero(bad):
                if b not in failed:
                    rb = ~np.isfinite(ob[:, b]).all(axis=1)
                    k = c0 + (int(np.argmax(rb)) if rb.any() else m)
                    failed[int(b)] = SimulationError(
                        "linear plant: the closed-loop state became NaN or infinite",
                        time=k * dplant.h)
        out[N] = H[0, :, i_x:i_o] @ Ct + f_prev @ Dut + W[N] @ Dwt
        step(H[0, :, i_o:i_v], H[0, :, i_v:])             # the sample at t_N (_sample_end)
        Uref[N], Dem[N], Xh[N] = controller.uref, controller.demand, controller.estimate
    return out, F, Uref, Dem, Xh, failed


def _fused_closed_loop(dplant: DiscretePlant, W: np.ndarray, law, noise=None):
    r""":func:`closed_loop_outputs` for a step object that is a
    :class:`saps.linear_controller.LinearLaw`: the plant, the controller and
    the Eq. 3 lag as one linear state update, Eq. 2's clip the only
    operation outside it.  The same numbers as stepping the object, to the
    rounding of the order of the sums (``tests/test_linear_plant.py``).

    Eq. 2 with the signed bounds ``p = -d_min v``, ``q = -d_max v`` is a clip
    about their mid-point ``c v`` (``c = -(d_min + d_max)/2``) by the
    half-width ``r |v|`` (``r = (d_max - d_min)/2``)::

        F_d = clip(F_ref, min(p, q), max(p, q)) = c v + y,
        y   = clip(g, -|b|, |b|),   g = F_ref - c v,   b = r v

    and ``g``, ``b`` are linear in the loop state.  The state
    ``s_k = [x_k, xc_k, F_a,k, h_k]`` (plant, controller, lag state of
    Eq. 3, and the force held over the last step: ``h = f_{k-1}``, or its
    wheelset sums ``S f_{k-1}`` when the accelerometers feel only those)
    and ``y_k`` give the next state and the next ``[g; b]`` in one
    product::

        [s_{k+1}; g_{k+1}; b_{k+1}] = G [y_k; s_k] + e_k

    from, with ``w_k = [ys_k; S f_{k-1}]`` the controller input and
    ``ys_k, v_k`` the plant's output rows,

        f_k      = (1 - m) F_d,k + m F_a,k                     (Eq. 3, held mean)
        x_{k+1}  = Phi x_k + G_u f_k + G_w0 w_k + G_w1 w_{k+1}
        xc_{k+1} = A_c xc_k + B_c w_k,   u_ref,k = C_c xc_k + D_c w_k
        F_a,k+1  = a F_a,k + (1 - a) F_d,k,   F_ref,k = share(u_ref,k)

    (``e_k``: the rail and sensor-noise terms, one matrix product per
    block).  Per step: three array calls for the clip (``|b|``, ``-|b|``,
    the clip) and one product, against the step object's dozen.  The
    records (``u_ref``, ``F_d``, ``f``, the estimate ``E xc_{k+1}``) are
    computed from each block's rows after its loop (no state history is
    kept), rows ``0..N-1``; :func:`closed_loop_outputs` fills row ``N``.
    """
    plant = dplant.plant
    d = law.dampers
    n, N = plant.n_states, W.shape[0] - 1
    nc, nf = law.Ac.shape[0], d.n
    nu = law.Cc.shape[0]
    nw = W.shape[1]
    so, sv = plant.rows("sensor"), plant.rows("damper_velocity")
    Cs, Dsu, Dsw = plant.C[so], plant.Du[so], plant.Dw[so]
    Cv, Dvw = plant.C[sv], plant.Dw[sv]
    if np.any(plant.Du[sv]):
        raise SimulationError("internal: damper speeds with a direct feedthrough")
    n_s = Cs.shape[0]
    S, Sh, a, m, c, r = law_terms(d, nu)              # (Eq. 2's clip terms: stepped_law)
    # the held force in the state: its wheelset sums when the sensors feel only them
    Dsu_w = Dsu @ S.T / d.per_wheelset
    if np.allclose(Dsu_w @ S, Dsu, rtol=0.0, atol=1e-12 * max(np.abs(Dsu).max(), 1e-300)):
        P, Dsh, Sum = S, Dsu_w, np.eye(nu)            # h = S f, ys feels Dsu_w h, u_prev = h
    else:
        P, Dsh, Sum = np.eye(nf), Dsu, S              # h = f
    nh = P.shape[0]
    Acy, Acu = law.Bc[:, :n_s], law.Bc[:, n_s:]
    Dcy, Dcu = law.Dc[:, :n_s], law.Dc[:, n_s:]
    ix, ic, ia, ih = 0, n, n + nc, n + nc + nf        # s = [x, xc, Fa, h]
    ns, nq = ih + nh, 2 * nf                          # q = [g, b]
    # s -> ys, v, u_ref (the rail and noise terms below)
    Ys = np.zeros((n_s, ns)); Ys[:, ix:ic] = Cs; Ys[:, ih:] = Dsh
    V = np.zeros((nf, ns)); V[:, ix:ic] = Cv
    U = Dcy @ Ys; U[:, ic:ia] += law.Cc; U[:, ih:] += Dcu @ Sum
    Q = np.vstack([Sh @ U - c[:, None] * V, r[:, None] * V])            # s -> [g, b]
    # s_{k+1} = T s_k + Td F_d,k, F_d = y + c v
    T = np.zeros((ns, ns)); Td = np.zeros((ns, nf))
    T[ix:ic, ix:ic] = dplant.Phi
    T[ix:ic, ia:ih] = m * dplant.Gu;        Td[ix:ic] = (1 - m) * dplant.Gu
    T[ic:ia] = Acy @ Ys; T[ic:ia, ic:ia] += law.Ac; T[ic:ia, ih:] += Acu @ Sum
    T[ia:ih, ia:ih] = a * np.eye(nf);       Td[ia:ih] = (1 - a) * np.eye(nf)
    T[ih:, ia:ih] = m * P;                  Td[ih:] = (1 - m) * P
    Tc = T + Td @ (c[:, None] * V)                     # with F_d = y + c V s (+ c Dvw w)
    G = np.ascontiguousarray(np.block([[Td, Tc], [Q @ Td, Q @ Tc]]))
    # the rail terms: w_k -> s_{k+1} (Es0), w_{k+1} -> s_{k+1} (Es1), w_k -> q_k (Qw)
    Qy = np.vstack([Sh @ Dcy, np.zeros((nf, n_s))])                      # ys -> q
    Qw = Qy @ Dsw + np.vstack([-c[:, None] * Dvw, r[:, None] * Dvw])
    Es0 = np.zeros((nw, ns)); Es1 = np.zeros((nw, ns))
    Es0[:, ix:ic] = dplant.Gw0.T; Es1[:, ix:ic] = dplant.Gw1.T
    Es0[:, ic:ia] = (Acy @ Dsw).T
    Es0 += (Td @ (c[:, None] * Dvw)).T
    Gext = np.hstack([np.vstack([Es0, Es1]), np.vstack([Es0 @ Q.T, Es1 @ Q.T + Qw.T])])
    En = np.zeros((n_s, ns)); En[:, ic:ia] = Acy.T                # noise_k -> s_{k+1}
    Gn0 = np.hstack([En, En @ Q.T])
    Gn1 = np.hstack([np.zeros((n_s, ns)), Qy.T])               # noise_{k+1} -> q_{k+1}
    block = min(STEP_BLOCK, BLOCK, N)
    H = np.zeros((block + 1, nf + ns + nq))            # row k: [y_k, s_k, g_k, b_k]
    Wext = np.empty((block, ns + nq))
    i_s, i_g, i_b = nf, nf + ns, nf + ns + nf
    H[0, i_g:] = W[0] @ Qw.T                            # q_0: s_0 = 0
    if noise is not None:
        H[0, i_g:] += noise[0] @ Qy.T
    lo, hi = np.empty(nf), np.empty(nf)
    rows = [(H[k, i_g:i_b], H[k, i_b:], H[k, :nf], H[k, :i_g], H[k + 1, i_s:], Wext[k])
            for k in range(block)]
    absolute, negative, clip, dot = np.absolute, np.negative, _clip_ufunc, np.dot
    Ct, Dut, Dwt, Cvt, Dvwt = plant.C.T, plant.Du.T, plant.Dw.T, Cv.T, Dvw.T
    out = np.empty((N + 1, plant.C.shape[0]))
    # (the records have a row for t_N, the sample closed_loop_outputs adds)
    F, Fd, Uref = np.empty((N, nf)), np.empty((N + 1, nf)), np.empty((N + 1, nu))
    Xh = np.empty((N + 1, 0 if law.E is None else law.E.shape[0]))
    f_prev = np.zeros(nf)                              # f_{k-1} at the block's first row
    for c0 in range(0, N, block):
        mb = min(N, c0 + block) - c0
        c1 = c0 + mb
        wext = Wext[:mb]
        dot(_step_pairs(W, c0, c1), Gext, out=wext)
        if noise is not None:
            wext += noise[c0:c1] @ Gn0 + noise[c0 + 1:c1 + 1] @ Gn1
        for g, b, y, row, nxt, e in (rows if mb == block else rows[:mb]):
            absolute(b, out=hi)                         # Eq. 2: y in [-r|v|, r|v|]
            negative(hi, out=lo)
            clip(g, lo, hi, out=y)
            dot(G, row, out=nxt)
            nxt += e
        if not np.isfinite(H[mb]).all():
            bad = ~np.isfinite(H[:mb + 1]).all(axis=1)
            raise SimulationError("linear plant: the closed-loop state became NaN or infinite",
                                  time=(c0 + int(np.argmax(bad))) * dplant.h)
        # the block's records from its rows (s_k for k = c0..c1, y_k for k < c1)
        S_k = H[:mb, i_s:i_g]
        X = S_k[:, ix:ic]
        Fd[c0:c1] = H[:mb, :nf] + c * (X @ Cvt + W[c0:c1] @ Dvwt)     # F_d,k (Eq. 2)
        Fb = F[c0:c1]
        np.multiply(1 - m, Fd[c0:c1], out=Fb)
        Fb += m * S_k[:, ia:ih]                        # f_k = (1 - m) F_d + m F_a
        Fp = np.vstack([f_prev[None, :], Fb[:-1]])     # f_{k-1}
        ob = out[c0:c1]
        dot(X, Ct, out=ob)
        ob += Fp @ Dut + W[c0:c1] @ Dwt
        ys = ob[:, so] if noise is None else ob[:, so] + noise[c0:c1]
        Uref[c0:c1] = S_k[:, ic:ia] @ law.Cc.T + ys @ Dcy.T + (Fp @ S.T) @ Dcu.T
        if law.E is not None:
            Xh[c0:c1] = H[1:mb + 1, i_s + ic:i_s + ia] @ law.E.T   # E xc_{k+1}
        f_prev = Fb[-1].copy()
        H[0] = H[mb]
    s_N = H[0, i_s:i_g]
    out[N] = s_N[ix:ic] @ Ct + f_prev @ Dut + W[N] @ Dwt
    law.finish(s_N[ic:ia].copy(), f_prev @ S.T, Uref[N - 1].copy(), f_prev.copy(),
               s_N[ia:ih].copy(), Fd[N - 1].copy())
    return out, F, Uref, Fd, Xh


def _run_inputs(params, settings, settle, sensor_noise, plant):
    """The checked lead-in and noise, the plant at the run's speed and its rail
    input ``W`` with the profile (what every run of the linear plant starts from)."""
    if not (settle >= 0 and np.isfinite(settle)):
        raise SapsInputError("lead-in must be >= 0", key="settle", value=settle, allowed=">= 0 s")
    if not (sensor_noise >= 0):
        raise SapsInputError("sensor noise must not be negative", key="sensor_noise",
                             value=sensor_noise, allowed=">= 0 m/s^2")
    lp = linear_plant(params, settings.speed) if plant is None else plant
    if abs(lp.speed - settings.speed) > 1e-9 * settings.speed:
        raise SapsInputError("the linear plant is linearised at another speed", key="plant",
                             value=lp.speed * 3.6, allowed=f"{settings.speed * 3.6:g} km/h")
    W, profile = rail_inputs(lp, settings.track, settings.duration, settings.dt, settings.seed,
                             settle, track=params.track)
    return lp, W, profile


def _sensor_noise(settings, N, sensor_noise):
    """The accelerometers' noise (N+1, 7) at the samples ``t_0..t_N`` of a run
    (seeded by its seed; the nonlinear plant's hook draws the same, one row
    per sample), or None."""
    if not sensor_noise > 0:
        return None
    rng = np.random.default_rng([settings.seed, 7919])
    return sensor_noise * rng.standard_normal((N + 1, 7))


def simulate_linear_case(params: VehicleParams, settings, design=None, *,
                         dampers: str = "semi-active", sensor_noise: float = 0.0,
                         lag: str = "force", settle: float = DETAILED_SETTLE,
                         plant: LinearPlant | None = None, controller_options: dict | None = None):
    """One run of the linearised detailed plant, passive or with SAPS.

    Same protocol and channels as
    :func:`saps.detailed.closed_loop.simulate_detailed_case` (lead-in
    ``settle`` with the track faded in, then ``settings.duration`` seconds
    at ``settings.dt``, the controller at every step), so that
    :func:`saps.simulate.evaluate`, :func:`~saps.simulate.run_summary` and
    :func:`~saps.simulate.damper_statistics` apply; in addition
    ``damper<d>_stroke`` [m].  ``contact_<wheel>`` is the static plus the
    linear dynamic load; ``meta["contact_check"]`` flags a run whose dynamic
    wheel load exceeds the static one (there the nonlinear plant would lose
    contact and this one cannot).

    Parameters
    ----------
    params : VehicleParams
    settings : saps.simulate.RunSettings
        ``dt`` is the controller period and the output sampling.
    design : saps.control.LQGDesign, optional
        ``None``: the passive vehicle (no per-step loop).
    dampers, sensor_noise, lag
        As for the detailed plant.
    plant : LinearPlant, optional
        Default :func:`linear_plant` of ``params`` at ``settings.speed``.
    controller_options : dict, optional
        More keywords of :class:`saps.damper.SAPSController` (``mr_command``,
        ``faults``, ``fallback``, ``d_min``), as for the other plants.
    """
    # the modules a run uses, imported before its clock starts (what a process
    # pays once, as the nonlinear plant's import of exudyn; wall_time_s is the run)
    from .. import controllers, faults, linear_controller, mr_damper, simulate  # noqa: F401
    from . import closed_loop, rail, solve  # noqa: F401
    settings = settings.check()
    wall0 = _time.perf_counter()
    lp, W, profile = _run_inputs(params, settings, settle, sensor_noise, plant)
    h = settings.dt
    N = W.shape[0] - 1
    t_setup = _time.perf_counter() - wall0
    extra = {}
    if design is None:
        dp = _discrete(lp, h, passive=True)
        out = passive_outputs(dp, W, rows=slice(0, lp.rows("contact").stop))
        cv = lp.rows("damper_velocity")
        forces = -lp.passive_damping * out[:, cv]
    else:
        dp = _discrete(lp, h, passive=False)
        from ..controllers import step_controller
        ctrl = step_controller(design, params, h, actuator=dampers, lag=lag, speed=settings.speed,
                               **(controller_options or {}))
        noise = _sensor_noise(settings, N, sensor_noise)
        out, F, Uref, Dem, Xh = closed_loop_outputs(dp, W, ctrl, noise)
        forces = np.vstack([np.zeros((1, F.shape[1])), F])          # held force at t_k
        extra = {"uref": Uref, "demand": Dem, "xhat": Xh}
    if not np.isfinite(out).all():
        k = int(np.argmax(~np.isfinite(out).all(axis=1)))
        raise SimulationError("linear plant: a result became NaN or infinite", time=k * h - settle)
    ctrl_meta = None
    if design is not None:
        from ..linear_controller import estimate_view
        ctrl_meta = {"estimates": estimate_view(ctrl)[0], "faults": ctrl.fault_spec,
                     "fault_events": ctrl.fault_events}
    return _linear_result(lp, params, settings, W, profile, out, forces, extra, design=design,
                          ctrl_meta=ctrl_meta, settle=settle, dampers=dampers,
                          sensor_noise=sensor_noise, lag=lag, t_setup=t_setup, wall0=wall0)


def _linear_result(lp, params, settings, W, profile, out, forces, extra, *, design, ctrl_meta,
                   settle, dampers, sensor_noise, lag, t_setup, wall0, meta=None):
    """The :class:`saps.simulate.Result` of a run of the linear plant from its
    outputs ``out`` (N+1, outputs), held ``forces`` (N+1, 8) and the
    controller's records ``extra`` (``uref``, ``demand``, ``xhat``, per
    sample ``k = 0..N``); ``ctrl_meta``: the estimate names, the fault spec and
    its events (closed loop).  ``wall_time_s`` is the time since ``wall0``
    (``perf_counter``)."""
    from ..simulate import Result
    from .closed_loop import _reduced_layout
    h = settings.dt
    N = W.shape[0] - 1

    # the rows after the lead-in (the nonlinear plant stores no initial row):
    # views, no copies
    t_all = np.arange(N + 1) * h
    keep = slice(max(1, int(np.argmax(t_all >= settle - 0.5 * h))), None)
    t_out = t_all[keep] - t_all[keep][0]
    ch = {}
    out = out[keep]
    S = out[:, lp.rows("sensor")]
    names = [o.split(":")[1] for o in lp.outputs[lp.rows("sensor")]]
    for i, name in enumerate(names):
        ch[f"sensor_{name}"] = S[:, i]
    for pos in ("front", "centre", "rear"):
        ch[f"a_{pos}"] = ch[f"sensor_carbody_{pos}"]
    V = out[:, lp.rows("damper_velocity")]
    X = out[:, lp.rows("damper_stroke")]
    Fk = forces[keep]
    for d in range(V.shape[1]):
        ch[f"damper{d + 1}_velocity"] = V[:, d]
        ch[f"damper{d + 1}_force"] = Fk[:, d]
        ch[f"damper{d + 1}_stroke"] = X[:, d]
    dP = out[:, lp.rows("contact")]
    P = lp.static_loads + dP
    for i, name in enumerate(lp.wheel_names):
        ch[f"contact_{name}"] = P[:, i]
    for j in range(_N_AXLES):
        ch[f"Zw{j + 1}"] = W[keep, _N_AXLES + j]
    meta = dict(meta or {})
    if design is not None:
        extra = {k: v[keep] for k, v in extra.items()}              # the sample at t_k
        uapp = Fk.reshape(len(t_out), 4, -1).sum(axis=2)
        for j in range(4):
            ch[f"u_ref{j + 1}"] = extra["uref"][:, j]
            ch[f"u_applied{j + 1}"] = uapp[:, j]
        for d in range(Fk.shape[1]):
            ch[f"damper{d + 1}_demand"] = extra["demand"][:, d]
        true = _reduced_layout(out[:, lp.rows("true_q")], out[:, lp.rows("true_v")],
                               lp.true_state_signs)
        for i, name in enumerate(ctrl_meta["estimates"]):
            ch[f"est_{name}"] = extra["xhat"][:, i]
            if np.isfinite(true[:, i]).all():
                ch[f"true_{name}"] = true[:, i]
        meta["design"] = design.summary()
        meta["controller_samples"] = N + 1
        meta.update(faults=ctrl_meta["faults"], fault_events=ctrl_meta["fault_events"])
    check = contact_check(lp, dP, t_out)
    if check["exceeded"]:
        warnings.warn(f"linear detailed plant: the dynamic wheel load exceeds the static load "
                      f"({check['max_dynamic_to_static']:.2f} x, wheel {check['worst_wheel']}, "
                      f"{check['samples']} samples): the nonlinear plant would lose wheel-rail "
                      f"contact there, the linear one cannot", stacklevel=2)
    wall = _time.perf_counter() - wall0
    meta.update({"wall_time_s": wall, "setup_time_s": t_setup,
                 "real_time_factor": (settle + settings.duration) / wall if wall > 0 else None,
                 "simulated_time_s": settle + settings.duration, "n_steps": N,
                 "vehicle": params.source, "vehicle_digest": params.digest,
                 "plant": "detailed-linear",
                 "dampers": dampers if design is not None else "passive",
                 "sensor_noise": sensor_noise, "lag": lag, "track_source": profile.source,
                 "contact_check": check,
                 "linear_plant": {k: lp.info.get(k) for k in ("key", "cache", "n_states",
                                                              "n_rigid_dropped")}})
    return Result(t=t_out, channels=ch, settings=settings, meta=meta)


def simulate_linear_batch(params: VehicleParams, settings, design, runs, **options) -> list:
    """:func:`iter_linear_batch` as a list (every run's result at once)."""
    return list(iter_linear_batch(params, settings, design, runs, **options))


def iter_linear_batch(params: VehicleParams, settings, design, runs, *,
                      mr_command: str = "inverse", sensor_noise: float = 0.0,
                      lag: str = "force", settle: float = DETAILED_SETTLE,
                      plant: LinearPlant | None = None):
    """B fault runs of the MR dampers on the linear plant, stepped in lockstep.

    Every run is :func:`simulate_linear_case` with ``dampers="mr"`` and
    ``controller_options`` ``{"mr_command": mr_command, "faults": faults,
    "fallback": fallback}`` for its ``(faults, fallback)`` of ``runs``: the
    same rail, noise, controller design and command law, its own faults and
    fallback (:class:`saps.batch.BatchController`,
    :func:`closed_loop_outputs_batch`).  Its result equals the single run's
    to the rounding of the LQG and plant products (``tests/test_fault_batch.py``).

    Yields one entry per run, in order (each built when it is asked for, so
    that a caller storing them one by one holds one run's records beside the
    batch's outputs): its :class:`saps.simulate.Result` or, for a run
    that failed (its state became NaN or infinite), the
    :class:`~saps.errors.SimulationError` the single run raises.  The other
    runs are not affected.  ``meta["wall_time_s"]`` of a run is its share of
    the batch's set-up and loop (1/B) plus its own records;
    ``meta["batch"]`` gives the batch's size and loop time.
    """
    from ..batch import BatchController
    from .. import faults, mr_damper, simulate  # noqa: F401  (before the clock)
    from . import closed_loop, rail, solve  # noqa: F401
    settings = settings.check()
    wall0 = _time.perf_counter()
    if not runs:
        return
    lp, W, profile = _run_inputs(params, settings, settle, sensor_noise, plant)
    h = settings.dt
    N = W.shape[0] - 1
    t_setup = _time.perf_counter() - wall0
    dp = _discrete(lp, h, passive=False)
    ctrl = BatchController(design, params, h, [f for f, _ in runs], [fb for _, fb in runs],
                           mr_command=mr_command)
    noise = _sensor_noise(settings, N, sensor_noise)
    out, F, Uref, Dem, Xh, failed = closed_loop_outputs_batch(dp, W, ctrl, noise)
    loop = _time.perf_counter() - wall0
    B = len(runs)
    from ..linear_controller import estimate_view
    names = estimate_view(ctrl)[0]
    for b in range(B):
        t0 = _time.perf_counter()
        if b in failed:
            yield failed[b]
            continue
        ob = out[:, b]
        if not np.isfinite(ob).all():
            k = int(np.argmax(~np.isfinite(ob).all(axis=1)))
            yield SimulationError("linear plant: a result became NaN or infinite",
                                  time=k * h - settle)
            continue
        forces = np.vstack([np.zeros((1, F.shape[2])), F[:, b]])
        extra = {"uref": Uref[:, b], "demand": Dem[:, b], "xhat": Xh[:, b]}
        ctrl_meta = {"estimates": names, "faults": ctrl.fault_specs[b],
                     "fault_events": ctrl.supervisor.events[b]}
        yield _linear_result(
            lp, params, settings, W, profile, ob, forces, extra, design=design,
            ctrl_meta=ctrl_meta, settle=settle, dampers="mr", sensor_noise=sensor_noise,
            lag=lag, t_setup=t_setup / B, wall0=t0 - loop / B,
            meta={"batch": {"runs": B, "index": b, "wall_time_s": loop}})


def contact_check(plant: LinearPlant, dP: np.ndarray, t: np.ndarray) -> dict:
    """Where the linear wheel load ``P0 + dP`` reaches zero (the nonlinear
    plant would lift the wheel there).  ``dP``: (samples, 8)."""
    P0 = plant.static_loads
    ratio = np.abs(dP).max(axis=0) / P0                # per wheel
    worst = int(np.argmax(ratio))
    P = P0 + dP
    min_load = float(P.min())
    events, samples = [], 0
    if min_load <= 0.0:                                # (the rare case: then find the events)
        off = P <= 0.0
        starts = off & ~np.vstack([np.zeros((1, off.shape[1]), bool), off[:-1]])
        events = sorted((float(t[k]), plant.wheel_names[w]) for k, w in zip(*np.nonzero(starts)))
        samples = int(off.any(axis=1).sum())
    return {"exceeded": min_load <= 0.0, "samples": samples,
            "max_dynamic_to_static": float(ratio.max()), "worst_wheel": plant.wheel_names[worst],
            "min_load_n": min_load, "events": events[:100], "count": len(events)}


def simulate_case(case, params, design):
    """The plant contract of :mod:`saps.sweep`: ``(case, params, design) -> Result``."""
    if case.estimator != "kalman":
        raise SapsInputError("the detailed plant has no true reduced state", key="estimator",
                             value=case.estimator, allowed="kalman")
    return simulate_linear_case(params, case.run_settings(), design=design,
                                dampers=case.dampers, sensor_noise=case.sensor_noise,
                                lag=case.lag, controller_options=case.controller_options())


def simulate_cases(cases, params, design):
    """The batch contract of :mod:`saps.sweep` (``BATCH_PLANTS``): cases that
    differ only in their faults and fallback -> an iterator of one
    :class:`saps.simulate.Result` or exception per case, in order
    (:func:`iter_linear_batch`)."""
    from ..batch import batch_key
    first = cases[0]
    same = batch_key(first)
    for c in cases:
        key = batch_key(c)
        if key is None:
            raise SapsInputError("a batch runs MR-damper fault cases", key="cases",
                                 value=c.label(), allowed="dampers = mr, with faults, on the "
                                 "vehicle file as it is (saps.batch.batch_key)")
        if key != same:
            raise SapsInputError("a batch of cases may differ only in faults and fallback",
                                 key="cases", value=c.label())
    return iter_linear_batch(params, first.run_settings(), design,
                             [(tuple(c.faults), c.fallback) for c in cases],
                             mr_command=first.mr_command, sensor_noise=first.sensor_noise,
                             lag=first.lag)

