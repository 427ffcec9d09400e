r"""Linear analysis of the detailed model about its static equilibrium.

``M x'' + D x' + K x = 0`` over all ODE2 coordinates of the Exudyn model is
obtained at the static equilibrium that
:func:`saps.detailed.assembly.build_detailed` stores as the initial state:
M and the constraint Jacobian from Exudyn's ``ComputeLinearizedSystem``, K
and D as the tangent of Exudyn's ODE2 right-hand side (every element, the
FFRF car-body and the loads included; see :func:`linearize`).
The constraints (held coordinates, planar options, the 7-DOF surge
conditions) are removed by projecting onto the null space of their
Jacobian, ``x = T y``.  The Maxwell yaw dampers' internal points are ODE2
coordinates of (negligible) mass, so their states are part of this
problem; the complex eigenvalues of the first-order form

.. math:: \dot z = \begin{bmatrix} 0 & I \\ -M_r^{-1}K_r & -M_r^{-1}D_r\end{bmatrix} z

give the modes (the Maxwell relaxation states appear as real eigenvalues
``-Kd/Cd`` and a very fast one ``-Cd/m``).

Frequency, damping ratio and participation are defined as in
:mod:`saps.modal` (``|lambda|/2pi``, ``-Re(lambda)/|lambda|``, share of the
modal kinetic energy ``Re(conj(phi_i) (M phi)_i)`` per coordinate group,
evaluated on the full coordinates ``phi = T phi_r``); the groups are those
of :attr:`DetailedModel.groups`:

``carbody_bending``
    the flexible modal coordinates of the car-body (all FE modes);
``carbody_rigid``
    the car-body's rigid-body coordinates (bounce, pitch, surge, lateral,
    roll, yaw);
``bogie_bounce``, ``bogie_pitch``, ``bogie_longitudinal``, ``bogie_lateral``
    z, ry, x and (y, roll, yaw) of the two bogie frames;
``wheelset``, ``converter``, ``yaw_damper_internal``, ``air_spring_internal``
(the massless internal points of the Maxwell elements).

:func:`harmonic_response` gives the steady-state floor accelerations on a
harmonic track (e.g. the 5.45 m slab wavelength) from the same linear
system: resonance speeds without a time run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sl

from ..errors import SapsInputError
from ..modal import Mode

#: readable names for the labels
LABELS = {
    "carbody_bending": "car-body bending",
    "bogie_bounce": "bogie bounce",
    "bogie_pitch": "bogie pitch",
    "bogie_longitudinal": "bogie longitudinal",
    "bogie_lateral": "bogie lateral/roll/yaw",
    "wheelset": "wheelset",
    "converter": "converter",
    "underfloor": "under-floor equipment",
    "yaw_damper_internal": "yaw-damper internal",
    "air_spring_internal": "air-spring reservoir internal",
}
CARBODY_RIGID = {"z": "car-body bounce", "ry": "car-body pitch", "x": "car-body surge",
                 "y": "car-body lateral", "rx": "car-body roll", "rz": "car-body yaw"}

#: the paper's four coupled car-body bending modes of the FMBS (§3.1.1)
PAPER_MODES = ((8.0, "car-body bending + bogie bounce"),
               (8.8, "car-body bending + bogie pitch + longitudinal"),
               (10.9, "car-body bending + bogie pitch"),
               (11.8, "car-body bending + bogie pitch (opposite direction)"))


@dataclass(frozen=True)
class LinearSystem:
    """Linearised detailed model: ``M x'' + D x' + K x = 0`` with ``x = T y``."""

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    T: np.ndarray           # n x r null-space basis of the constraints
    coords: tuple
    groups: dict

    @property
    def reduced(self):
        """(M_r, D_r, K_r) on the independent coordinates y."""
        T = self.T
        return T.T @ self.M @ T, T.T @ self.D @ T, T.T @ self.K @ T


#: central-difference step of the stiffness in :func:`linearize`: converged for
#: the Hertz contacts (1e-5 was 7e-4 low, 1e-6 6e-6), round-off still ~1e-12
LINEARIZATION_STEP = 1e-7


def linearize(model) -> LinearSystem:
    """Linearise a :class:`~saps.detailed.model.DetailedModel` about its
    static equilibrium (the stored initial state).

    M and the constraint Jacobian come from Exudyn's
    ``ComputeLinearizedSystem``; K and D are the tangent of Exudyn's ODE2
    right-hand side (:func:`saps.detailed.fastpath.tangent`, central
    differences), because ``ComputeLinearizedSystem`` leaves out the loads'
    Jacobian: the gravity stiffness ``-m g h`` of the car-body, whose
    coordinates rotate about a point ``h`` = 1.8 m below its centre of
    gravity (without it car-body roll came out at 0.54 Hz instead of the
    0.46 Hz of a free-decay time run, pitch 0.3 % high).  The same for both
    suspension paths."""
    import exudyn as exu
    from .fastpath import tangent
    from .settings import linearization_settings, quiet_console
    mbs = model.mbs
    ss = linearization_settings()
    init = exu.ConfigurationType.Initial
    q_init = np.asarray(mbs.systemData.GetODE2Coordinates(configuration=init), float)
    mbs.systemData.SetODE2Coordinates(q_init, configuration=exu.ConfigurationType.Current)
    with quiet_console():
        out = mbs.ComputeLinearizedSystem(ss, returnConstraintJacobian=True)
    M = np.asarray(out[0], float)
    Cq = np.asarray(out[3], float) if len(out) > 3 and np.size(out[3]) else np.zeros((len(M), 0))
    _, K, D, _ = tangent(mbs, q_init, np.zeros_like(q_init), step=LINEARIZATION_STEP)
    n = M.shape[0]
    if Cq.size:
        U, s, _ = sl.svd(Cq)
        tol = 1e-10 * max(1.0, s.max() if s.size else 1.0)
        r = int((s > tol).sum())
        T = U[:, r:]
    else:
        T = np.eye(n)
    return LinearSystem(M=M, D=D, K=K, T=T, coords=tuple(model.coords), groups=dict(model.groups))


def _label(phi, share, coords, groups, mode_labels=None, threshold=0.15) -> str:
    """'car-body bending + bogie pitch (opposite)': the groups above the
    threshold, largest first, with the phase of the two bogies."""
    ranked = sorted((g for g in groups if groups[g]), key=lambda g: -share[g])
    idx = {c: i for i, c in enumerate(coords)}
    parts = []
    for g in ranked:
        if share[g] < threshold and parts:
            break
        if g == "carbody_rigid":
            e = {c.split(".")[1]: abs(phi[idx[c]]) ** 2 * (1.0 if c.split(".")[1] in ("x", "y", "z")
                                                            else 1.0) for c in groups[g]}
            # weigh rotations by a typical lever arm so that pitch/roll compare with bounce
            for r, arm in (("rx", 1.5), ("ry", 7.0), ("rz", 7.0)):
                if r in e:
                    e[r] *= arm**2
            text = CARBODY_RIGID[max(e, key=e.get)]
        elif g == "carbody_bending":
            qs = [c for c in groups[g]]
            k = int(np.argmax([abs(phi[idx[c]]) for c in qs]))
            text = "car-body bending"
            if mode_labels is not None and len(qs) > 1:
                text = f"car-body {mode_labels[k]}".replace("car-body car-body", "car-body")
            elif len(qs) > 1:
                text = f"car-body flexible (q{k + 1})"
        else:
            text = LABELS.get(g, g.replace("_", " "))
            if g in ("bogie_bounce", "bogie_pitch", "bogie_longitudinal"):
                a, b = (phi[idx[c]] for c in groups[g])
                big = max(abs(a), abs(b))
                if big > 0 and min(abs(a), abs(b)) > 0.2 * big:
                    text += " (in phase)" if np.real(a * np.conj(b)) > 0 else " (opposite)"
                elif big > 0:
                    text += " (bogie 1)" if abs(a) > abs(b) else " (bogie 2)"
        parts.append(text)
    return " + ".join(parts)


def modes_of_linear(lin: LinearSystem, damped: bool = True, fmax: float | None = None,
                    mode_labels=None, min_frequency: float = 1e-3) -> list[Mode]:
    """Modes of a :class:`LinearSystem`, sorted by frequency (``Mode`` of saps.modal).

    Rigid-body modes (``|lambda|/2pi < min_frequency``) are dropped; real
    (overdamped) eigenvalues are kept with damping ratio 1.
    """
    from ..modal import second_order_eigen
    Mr, Dr, Kr = lin.reduced
    lam, phis = second_order_eigen(Mr, Dr, Kr, damped)
    coords, groups = lin.coords, lin.groups
    idx = {c: i for i, c in enumerate(coords)}
    modes = []
    for k in range(len(lam)):
        mag = abs(lam[k])
        f = mag / (2 * np.pi)
        if f < min_frequency or (fmax is not None and f > fmax):
            continue
        phi = lin.T @ phis[:, k]
        phi = phi / phi[np.argmax(np.abs(phi))]
        energy = np.clip(np.real(np.conj(phi) * (lin.M @ phi)), 0, None)
        total = energy.sum() or 1.0
        share = {g: float(sum(energy[idx[c]] for c in cs) / total) for g, cs in groups.items()}
        zeta = float(-lam[k].real / mag) + 0.0
        modes.append(Mode(frequency_hz=f, damping_ratio=zeta,
                          label=_label(phi, share, coords, groups, mode_labels),
                          participation=share, shape=phi))
    modes.sort(key=lambda m: m.frequency_hz)
    return modes


def detailed_modes(model_or_params, *, carbody=None, speed: float | None = None,
                   fmax: float | None = 20.0, damped: bool = True, semi_active: bool = False,
                   options=None, **option_kwargs) -> list[Mode]:
    """Modes of the detailed model linearised about its static equilibrium.

    Parameters
    ----------
    model_or_params : DetailedModel or VehicleParams
        A built model, or parameters to build one (then ``carbody``,
        ``speed`` [m/s, default 230 km/h] and the options are passed to
        :func:`~saps.detailed.assembly.build_detailed`).
    fmax : float or None
        Highest frequency kept [Hz].
    damped : bool
        Complex eigenvalues with all damping (default) or the undamped
        problem ``K phi = w^2 M phi`` (damping ratio 0).

    Returns
    -------
    list of saps.modal.Mode
        Sorted by frequency; participation over the groups of
        :attr:`DetailedModel.groups`.
    """
    from ..params import VehicleParams
    from .assembly import build_detailed
    from .model import DetailedModel
    if isinstance(model_or_params, DetailedModel):
        if carbody is not None or speed is not None or options is not None or option_kwargs:
            raise SapsInputError("a built model takes no carbody/speed/options",
                                 key="detailed_modes", allowed="model alone, or params + options")
        model = model_or_params
    elif isinstance(model_or_params, VehicleParams):
        model = build_detailed(model_or_params, carbody,
                               speed=230 / 3.6 if speed is None else speed,
                               semi_active=semi_active, options=options, **option_kwargs)
    else:
        raise SapsInputError("need a DetailedModel or VehicleParams", key="model_or_params",
                             value=type(model_or_params).__name__)
    own = model is not model_or_params
    try:
        lin = linearize(model)
        return modes_of_linear(lin, damped=damped, fmax=fmax,
                               mode_labels=carbody_mode_labels(model))
    finally:
        if own:
            model.close()              # (Exudyn would keep it: DetailedModel.close)


def carbody_mode_labels(model):
    """Names of the car-body's flexible modal coordinates, when they are
    normal modes with a classification (``CarbodyModes.classification``);
    None otherwise (Craig-Bampton coordinates have no single meaning)."""
    cb = model.carbody
    labels = getattr(cb, "mode_labels", None)
    if labels is not None:
        return list(labels)
    cl = getattr(cb, "classification", None)
    n = model.n_carbody_modes
    if cl is None or getattr(cb, "method", "free-free") != "free-free" or len(cl) != n:
        return None
    out = [None] * n
    for info in cl:
        k = int(getattr(info, "index", -1))
        if 0 <= k < n:
            out[k] = str(info.label)
    return out if all(x is not None for x in out) else None


def mode_table(modes, fmin: float = 0.0, fmax: float = 20.0, min_share: float = 0.05,
               oscillatory_only: bool = True) -> str:
    """Plain-text table: frequency, damping ratio, label, main participations."""
    rows = [f"{'f [Hz]':>7} {'zeta':>6}  {'label':<55} participation"]
    for m in modes:
        if not (fmin <= m.frequency_hz <= fmax):
            continue
        if oscillatory_only and m.damping_ratio >= 0.999:
            continue
        part = ", ".join(f"{g} {v:.2f}" for g, v in sorted(m.participation.items(),
                                                             key=lambda kv: -kv[1])
                         if v >= min_share)
        rows.append(f"{m.frequency_hz:7.2f} {m.damping_ratio:6.3f}  {m.label:<55} {part}")
    return "\n".join(rows)


def harmonic_response(model, speeds, wavelength: float = 5.45, amplitude: float = 1e-3,
                      lin: LinearSystem | None = None) -> np.ndarray:
    """Steady-state vertical floor accelerations [m/s^2] (front, centre, rear)
    of the linearised model on a harmonic track ``z(s) = amplitude cos(2 pi s/wavelength)``.

    Each wheel sees ``amplitude exp(i k (V t + X_j))`` through its linearised
    Hertz spring and contact damper (``k = dP/d delta = 1.5 P^(1/3)/G`` at
    the static load): ``(K - w^2 M + i w D) x = sum_wheels J_w^T (k + i w c) z_j``
    on the constraint null space.  Needs Hertz wheelsets.

    Returns
    -------
    ndarray (len(speeds), 3)
        Amplitudes at the car-body floor sensors.
    """
    if not model.contacts:
        raise SapsInputError("harmonic response needs Hertz wheelsets", key="wheelsets",
                             value=model.options.wheelsets, allowed="hertz")
    if not (wavelength > 0 and amplitude > 0):
        raise SapsInputError("wavelength and amplitude must be > 0", key="wavelength",
                             value=(wavelength, amplitude))
    lin = linearize(model) if lin is None else lin
    T = lin.T
    Mr, Dr, Kr = lin.reduced
    law = model.contact_law
    G, c_c = law["G"], law["c_contact"]
    loads = np.clip(model.static["wheel_loads_n"], 1.0, None)
    k_w = 1.5 * loads ** (1 / 3) / G
    b_c = model.params.wheel_rail.half_contact_distance
    rows = []
    for j in range(len(model.axle_positions)):
        for sy in (1.0, -1.0):
            rows.append(model.point_map(f"wheelset{j + 1}", (0.0, sy * b_c, 0.0))[2])
    Jw = np.array(rows)                                    # 8 x n
    Jf = model.sensor_jacobian[:3]                         # floor rows
    kwave = 2 * np.pi / wavelength
    phase = np.repeat(np.exp(1j * kwave * np.asarray(model.axle_positions)), 2)
    out = []
    for V in np.atleast_1d(np.asarray(speeds, float)):
        w = kwave * V
        f = Jw.T @ ((k_w + 1j * w * c_c) * amplitude * phase)
        y = np.linalg.solve(Kr - w**2 * Mr + 1j * w * Dr, T.T @ f)
        out.append(np.abs(-(w**2) * (Jf @ (T @ y))))
    return np.array(out)
