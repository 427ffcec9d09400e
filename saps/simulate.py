"""Time simulation of the reduced models on a track, and its evaluation.

The plant is linear, so runs use the exact discretisation of
``X' = A X + B U + G W`` (:func:`discretise`, a Van Loan block exponential):
a zero-order hold on the damper forces U (held between control samples)
and a first-order hold on the track input W (piecewise linear between
samples, exactly as a profile interpolated at the sample rate).

A run has a lead-in of ``settle`` seconds that is simulated but not
evaluated, so the start-up transient from the zero initial state does not
enter the comfort figures.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from . import track, validate
from .errors import SimulationError
from .params import VehicleParams
from .reduced import ReducedModel, build_reduced
from .speed_profile import SpeedProfile
# the run's types live in saps.run; importable from here as before
from .run import (ESTIMATORS, POSITIONS, Recorder, Result, RunSettings,  # noqa: F401
                  channel, damper_statistics, evaluate, run_summary)


def track_inputs(model: ReducedModel, settings: RunSettings):
    """Wheelset displacements and velocities (4 x N each) over lead-in + run."""
    n = int(round((settings.settle + settings.duration) / settings.dt)) + 1
    t = np.arange(n) * settings.dt
    speed = run_speed(settings)
    mean_speed = speed if not isinstance(speed, SpeedProfile) else float(speed.position(t[-1])) / t[-1]
    length = track.required_length(mean_speed, t[-1], model.axle_positions)
    profile = track.build_profile(settings.track, length=length, dx=settings.track_dx,
                                  seed=settings.seed, track=model.params.track)
    zw, dzw = track.wheelset_inputs(profile, speed, t, model.axle_positions)
    return t, zw, dzw, profile


def run_speed(settings: RunSettings):
    """The speed of a run over simulated time (lead-in included, from t = 0):
    ``settings.speed`` or the speed profile delayed by the lead-in."""
    if settings.speed_profile is None:
        return settings.speed
    return settings.speed_profile.delayed(settings.settle)


def _check_finite(x: np.ndarray, t: np.ndarray, what: str):
    bad = ~np.isfinite(x)
    if bad.any():
        k = int(np.argmax(bad.reshape(len(t), -1).any(axis=1)))
        raise SimulationError(f"{what} became NaN or infinite", time=float(t[k]))


def discretise(A, Bu, G, h, rate_pairs=None):
    r"""Exact discretisation: ZOH on the control input, FOH or cubic Hermite
    on the track input.

    ``x[k+1] = Phi x[k] + Gu u[k] + Gw0 w[k] + Gw1 w[k+1]`` (Van Loan block
    exponential, with the moments :math:`R_m = \int_0^h e^{A(h-s)}(s/h)^m ds\,G`).
    Without ``rate_pairs`` the track input is held first-order (exact for an
    input linear between samples).  ``rate_pairs`` = ``[(rate column, level
    column), ...]`` covering every column of ``G``: each level ``z`` is the
    cubic Hermite polynomial through ``z`` and its rate ``z'`` at both ends of
    the step, and its rate column the derivative of that cubic (exact for a
    cubic level between samples: a stiff contact fed a piecewise-linear rail
    would feel a kink at every sample).
    """
    import scipy.linalg as sl
    n, m, p = A.shape[0], Bu.shape[1], G.shape[1]
    order = 1 if rate_pairs is None else 3
    size = n + m + (order + 1) * p
    M = np.zeros((size, size))
    M[:n, :n] = A * h
    M[:n, n:n + m] = Bu * h
    M[:n, n + m:n + m + p] = G * h
    for j in range(order):                         # the chain s^j / j!
        r0 = n + m + j * p
        M[r0:r0 + p, r0 + p:r0 + 2 * p] = np.eye(p)
    E = sl.expm(M)
    Phi, Gu = E[:n, :n], E[:n, n:n + m]
    R = [math.factorial(j) * E[:n, n + m + j * p:n + m + (j + 1) * p] for j in range(order + 1)]
    if rate_pairs is None:
        return Phi, Gu, R[0] - R[1], R[1]
    cols = sorted(c for pair in rate_pairs for c in pair)
    if cols != list(range(p)):
        raise ValueError("internal: rate_pairs must pair every track input column once")

    def poly(c, col):                              # sum_m c_m R_m[:, col]
        return sum(cm * R[j][:, col] for j, cm in enumerate(c))
    Gw0, Gw1 = np.zeros((n, p)), np.zeros((n, p))
    for d, z in rate_pairs:
        # z(s) = h00 Z_k + h h10 D_k + h01 Z_k+1 + h h11 D_k+1 (sigma = s/h), z' its derivative
        Gw0[:, z] = poly((1, 0, -3, 2), z) + poly((0, -6, 6, 0), d) / h
        Gw0[:, d] = h * poly((0, 1, -2, 1), z) + poly((1, -4, 3, 0), d)
        Gw1[:, z] = poly((0, 0, 3, -2), z) + poly((0, 6, -6, 0), d) / h
        Gw1[:, d] = h * poly((0, 0, -1, 1), z) + poly((0, -2, 3, 0), d)
    return Phi, Gu, Gw0, Gw1


def simulate(params: VehicleParams, settings: RunSettings, design=None,
             dampers: str = "semi-active", sensor_noise: float = 0.0,
             lag: str = "force", estimator: str = "kalman",
             time_constant: float | None = None, controller_options: dict | None = None) -> Result:
    """Run a reduced model (``settings.model``) passive or in closed loop.

    Parameters
    ----------
    design : optional
        The controller, any kind of :func:`saps.controllers.design` (LQG,
        scheduled LQG, skyhook, H-infinity); ``None`` runs the passive
        vehicle (with C_pz).  With ``settings.speed_profile`` a scheduled
        controller follows the running speed (``set_speed`` every sample).
    dampers : {"semi-active", "active"}
        ``"active"`` applies the reference forces directly (ideal actuator),
        for reference only.
    sensor_noise : float
        Standard deviation of white accelerometer noise [m/s^2].
    estimator : {"kalman", "true"}
        ``"true"`` feeds the LQR with the plant's true state (a diagnostic:
        what the Kalman filter costs).
    time_constant : float, optional
        Override of the damper lag T_r [s] (diagnostic; 0 = no lag).
    controller_options : dict, optional
        More keywords of :class:`saps.damper.SAPSController` (``mr_command``,
        ``faults``, ``fallback``, ...).

    The controller, the dampers and the plant all step at ``settings.dt``.
    At sample k the sensors see the force held since k-1; the controller
    gives the reference forces, the dampers (Eq. 2-3, per damper, with their
    own elongation speeds) give the force held until k+1.

    Raises
    ------
    SimulationError
        The run diverged: a state NaN or infinite, or a car-body floor
        acceleration beyond :data:`saps.validate.FLOOR_ACCELERATION_MAX`
        (:meth:`Result.check_finite`): an unstable loop on this linear plant
        grows for a long time before it overflows, and what it gives is never
        a result.
    """
    from .controllers import step_controller
    from .linear_controller import estimate_view
    settings = settings.check()
    validate.choice("estimator", estimator, ESTIMATORS)
    sensor_noise = validate.non_negative("sensor_noise", sensor_noise, "m/s^2")
    wall0 = _time.perf_counter()
    controlled = design is not None
    model = build_reduced(params, settings.model, semi_active=controlled)
    t, zw, dzw, profile = track_inputs(model, settings)
    W = np.vstack([dzw, zw]).T                                  # N x 8, Eq. 13 order
    h = settings.dt
    Phi, Gu, Gw0, Gw1 = discretise(model.A, model.B, model.G, h)
    Wterm = W @ Gw0.T
    Wterm[:-1] += W[1:] @ Gw1.T
    Wterm[-1] += W[-1] @ Gw1.T
    n, N = model.A.shape[0], len(t)
    X = np.empty((N, n))
    x = np.zeros(n)
    rec = Recorder()
    if not controlled:
        for k in range(N):
            X[k] = x
            x = Phi @ x + Wterm[k]
    else:
        speed = run_speed(settings)
        varying = isinstance(speed, SpeedProfile)
        sapsc = step_controller(design, params, h, actuator=dampers, lag=lag,
                                time_constant=time_constant,
                                speed=float(speed.speed(0.0)) if varying else speed,
                                **(controller_options or {}))
        sad = sapsc.dampers
        est_names, estimate = estimate_view(sapsc)
        set_speed = getattr(sapsc, "set_speed", None) if varying else None
        v_run = speed.speed(t) if set_speed is not None else None
        true_state = estimator == "true"
        Lw = params.bogie.half_wheelbase
        # elongation speed of wheelset j's dampers: bogie point minus axle
        V = np.zeros((4, n))
        for j in range(4):
            i = j // 2
            V[j, 5 + 4 * i] = 1.0
            V[j, 7 + 4 * i] = Lw if j % 2 == 0 else -Lw
        rng = np.random.default_rng([settings.seed, 7919])
        noise = sensor_noise * rng.standard_normal((N, 7)) if sensor_noise > 0 else None
        Cs, Ds, Hs = model.Cs, model.Ds, model.Hs
        HsW = W @ Hs.T
        k_rep = sad.per_wheelset
        for k in range(N):
            X[k] = x
            if set_speed is not None:
                set_speed(v_run[k])
            ys = Cs @ x + Ds @ sapsc.u + HsW[k]
            if noise is not None:
                ys = ys + noise[k]
            v = np.repeat(V @ x - dzw[:, k], k_rep)
            f = sapsc.step(ys, v, x_true=x if true_state else None)
            rec.record(t[k], u_ref=sapsc.uref, f_demand=sad.demand, f_applied=f, v_damper=v,
                       x_hat=estimate())
            x = Phi @ x + Gu @ sapsc.u + Wterm[k]
            if not np.isfinite(x).all():
                raise SimulationError("the closed-loop state became NaN or infinite",
                                      time=float(t[k]))
    _check_finite(X, t, "the reduced-model response")
    # the force channels hold, at t_k, the force held over the step that ends there (set
    # at t_k-1; zero before the first sample), as on the detailed plants; the bogie
    # accelerometers then read what the controller measured at t_k
    f_applied = None
    if controlled:
        f_set = rec.array("f_applied")
        f_applied = np.vstack([np.zeros((1, f_set.shape[1])), f_set[:-1]])
    u_applied = (f_applied.reshape(N, 4, -1).sum(axis=2) if controlled else np.zeros((N, 4)))
    acc_x, acc_u, acc_w = model.accelerations()
    keep = t >= settings.settle - 1e-12
    t_out = t[keep] - t[keep][0]
    A_floor = X @ acc_x.T + u_applied @ acc_u.T + W @ acc_w.T
    S = X @ model.Cs.T + u_applied @ model.Ds.T + W @ model.Hs.T
    channels = {name: X[keep, i] for i, name in enumerate(model.states)}
    for i, pos in enumerate(POSITIONS):
        channels[channel("floor", pos)] = A_floor[keep, i]
    for i, name in enumerate(model.sensors):
        channels[channel("sensor", name)] = S[keep, i]
    for j in range(4):
        channels[channel("rail", j + 1)] = zw[j, keep]
    if controlled:
        u_ref, f_demand = rec.array("u_ref"), rec.array("f_demand")
        v_damper, x_hat = rec.array("v_damper"), rec.array("x_hat")
        for j in range(4):
            channels[channel("u_ref", j + 1)] = u_ref[keep, j]
            channels[channel("u_applied", j + 1)] = u_applied[keep, j]
        for d in range(f_applied.shape[1]):
            channels[channel("damper_force", d + 1)] = f_applied[keep, d]
            channels[channel("damper_demand", d + 1)] = f_demand[keep, d]
            channels[channel("damper_velocity", d + 1)] = v_damper[keep, d]
        for i, name in enumerate(est_names):
            channels[channel("estimate", name)] = x_hat[keep, i]
    if settings.speed_profile is not None:
        channels["speed"] = np.asarray(run_speed(settings).speed(t[keep]), float)
    meta = {"wall_time_s": _time.perf_counter() - wall0, "track_source": profile.source,
            "vehicle": params.source, "vehicle_digest": params.digest,
            "dampers": dampers if controlled else "passive", "sensor_noise": sensor_noise,
            "lag": lag, "estimator": estimator}
    if controlled:
        meta["design"] = design.summary()
        meta.update(faults=sapsc.fault_spec, fault_events=sapsc.fault_events)
    return Result(t=t_out, channels=channels, settings=settings,
                  meta=meta).check_finite(f"the {settings.model} plant")


def simulate_passive(params: VehicleParams, settings: RunSettings) -> Result:
    """Passive reduced-model run (``settings.model`` in {classic, coupling})."""
    return simulate(params, settings, design=None)
