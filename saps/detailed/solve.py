"""A time run of the detailed model over a track: settings, solve, channels.

:func:`simulate_detailed` checks its inputs, lays the rail input under the
axles, installs the pre-step hook, integrates with the settings of
:func:`saps.detailed.settings.dynamic_settings`, checks the stored sensor
data and turns it into the named channels of a :class:`saps.simulate.Result`
(lead-in removed).  Each of these is a function below.
"""

from __future__ import annotations

import time as _time
from typing import Callable

import numpy as np

from .. import validate
from ..errors import SapsInputError, SimulationError
from ..run import Recorder
from .model import DetailedModel
from .rail import Rail
from .settings import (NEWTON_MODES, NEWTON_RELATIVE_TOLERANCE, NEWTON_TOLERANCE,
                       dynamic_settings, quiet_console)

DT_RANGE = validate.TIME_STEP


def run_track(spec: str, speed: float, axle_positions, duration: float, seed: int = 1,
              settle: float = 0.5, dx: float = 0.05, track=None):
    """A track profile long enough for a run of ``settle + duration`` seconds at
    ``speed`` (``saps.track.build_profile`` of the spec; ``track``: the vehicle
    file's ``[track]`` section, needed for the default spec ``vehicle``).  With
    a :class:`saps.speed_profile.SpeedProfile` (lead-in included) the length
    is the distance it travels."""
    from .. import track as _track
    from ..speed_profile import SpeedProfile
    T = settle + duration + 0.01
    if isinstance(speed, SpeedProfile):                  # as at the mean speed over [0, T]
        speed = float(speed.position(T)) / T
    length = _track.required_length(speed, T, axle_positions)
    return _track.build_profile(spec, length=length, dx=dx, seed=seed, track=track)


def detailed_track(model: DetailedModel, spec: str, duration: float, seed: int = 1,
                   settle: float = 0.5, dx: float = 0.05):
    """:func:`run_track` for a model (its speed, axles and vehicle file's track)."""
    return run_track(spec, model.speed, model.axle_positions, duration, seed=seed,
                     settle=settle, dx=dx, track=model.params.track)


def constant_damping_hook(c: float) -> Callable:
    """A pre-step hook for a semi-active model: every damper as a passive
    damper ``F = -c v_P`` (held over the step).  For tests and as an example
    of the hook interface ``hook(t, model)``."""
    def hook(t, model):
        model.set_damper_forces(-c * model.damper_speeds())
    return hook


def simulate_detailed(model: DetailedModel, duration: float, dt: float = 1e-3, *,
                      track_profile=None, settle: float = 0.5, step_hook: Callable | None = None,
                      spectral_radius: float = 0.8, newton_tolerance: float = NEWTON_TOLERANCE,
                      newton_relative_tolerance: float = NEWTON_RELATIVE_TOLERANCE,
                      linear_solver: str | None = None, speed_profile=None,
                      newton: str = "iterate"):
    """Run the detailed model over a track from its static equilibrium.

    With ``speed_profile`` (a :class:`saps.speed_profile.SpeedProfile` over
    the run's time, lead-in included; the model built with
    ``varying_speed=True``) the rail is read at ``s(t) = int v`` and the
    creep damping follows ``f11/v(t)``, re-set whenever the speed has moved
    by :data:`SPEED_RESOLUTION` (0.1 km/h: 0.05 % of the creep at 200 km/h).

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
        step); the forces it sets are held over the step.  After the last
        step it is called once more, at ``t = T`` with the final state
        (the sampling instant of the last output row; what it sets there
        acts on no step), so that a controller's record has a sample at
        every ``t_k = k dt`` of the output, the last one included.  A
        controller reads :meth:`DetailedModel.measurements` /
        :meth:`~DetailedModel.damper_speeds` and calls
        :meth:`~DetailedModel.set_damper_forces`.  After a Newton failure
        (e.g. at a loss of contact) Exudyn halves the step, so the hook may
        be called at off-grid times; a sampled controller should hold its
        output between its own sampling instants.  A hook that sets every
        damper force itself and records each under ``force`` (with the time
        it was given) in a :class:`saps.run.Recorder` may offer that as its
        ``force_log``: the damper force channels are then read from it
        instead of from a second record per step
        (:class:`saps.detailed.closed_loop.SampledSAPSHook` does).
    spectral_radius : float
        Of the generalised-alpha method (numerical damping of the fast
        contact and Maxwell modes).
    newton_tolerance, newton_relative_tolerance : float
        ``newton.absoluteTolerance`` and ``newton.relativeTolerance``
        (:data:`~saps.detailed.settings.NEWTON_TOLERANCE`,
        :data:`~saps.detailed.settings.NEWTON_RELATIVE_TOLERANCE`; see there
        why they are this loose and what it costs in accuracy).
    newton : {"iterate", "one-step"}
        Newton iterations with the convergence test (default), or one Newton
        step per time step without it
        (:data:`~saps.detailed.settings.NEWTON_MODES`: why, and what it
        costs); ``meta["newton"]`` records it.
    linear_solver : {"dense", "sparse"}, optional
        Exudyn's dense LU or EigenSparse; default: sparse on the fast path
        (measured faster there, same results to round-off), dense on the
        reference path (``suspension="connectors"``).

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
    profile = _checked_inputs(model, duration, dt, settle, spectral_radius, newton_tolerance,
                              newton_relative_tolerance, linear_solver, step_hook, track_profile)
    validate.choice("newton", newton, NEWTON_MODES)
    wall0 = _time.perf_counter()
    T = float(settle) + float(duration)
    n_steps = int(round(T / dt))
    if speed_profile is not None:
        from ..speed_profile import SpeedProfile
        if not isinstance(speed_profile, SpeedProfile) or not model.creep_corrections:
            raise SapsInputError("a speed profile needs a SpeedProfile and a model built with "
                                 "varying_speed=True", key="speed_profile",
                                 value=type(speed_profile).__name__)
        model.set_running_speed(float(speed_profile.speed(0.0)))
    _lay_rail(model, profile, T, dt, float(settle), speed_profile)
    if model.semi_active:
        model.set_damper_forces(np.zeros(len(model.dampers)))
    if linear_solver is None:
        linear_solver = "dense" if model._fast is None else "sparse"
    ss = dynamic_settings(T, n_steps, dt, spectral_radius=spectral_radius,
                          newton_tolerance=newton_tolerance,
                          newton_relative_tolerance=newton_relative_tolerance,
                          linear_solver=linear_solver, sensors=model._fast is None,
                          newton=newton)
    ok, error, force_log = _solve(model, ss, step_hook, speed_profile)
    wall = _time.perf_counter() - wall0
    data, t_raw = _stored_sensors(model, ok, error, T, dt)
    loss = _contact_loss(model, data, t_raw)
    t, ch = _channels(model, data, t_raw, n_steps, dt, force_log)
    res = _result(model, t, ch, loss, profile, step_hook, duration=float(duration), dt=dt,
                  settle=float(settle), T=T, n_steps=n_steps, wall=wall)
    res.meta["newton"] = newton
    # which system ran: the fast path's constant-mass one ("on"), or why not
    res.meta["constant_mass"] = "reference path" if model._fast is None else \
        model._fast.constant_mass
    return res


def _checked_inputs(model, duration, dt, settle, spectral_radius, newton_tolerance,
                    newton_relative_tolerance, linear_solver, step_hook, track_profile):
    """Check the run's inputs; the track profile of the run (or None)."""
    from ..track import Profile
    if not isinstance(model, DetailedModel):
        raise SapsInputError("need a DetailedModel (build_detailed)", key="model",
                             value=type(model).__name__)
    for key, val, ok, allowed in (
            ("duration", duration, lambda v: 0 < v <= validate.DURATION[1], "0 < duration <= 3600 s"),
            ("dt", dt, lambda v: DT_RANGE[0] <= v <= DT_RANGE[1], "1e-5 .. 5e-3 s"),
            ("settle", settle, lambda v: 0 <= v <= validate.SETTLE[1], "0 .. 600 s"),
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
    if linear_solver is not None and linear_solver not in ("dense", "sparse"):
        raise SapsInputError("unknown linear solver", key="linear_solver", value=linear_solver,
                             allowed="dense, sparse")
    if step_hook is not None and not callable(step_hook):
        raise SapsInputError("step_hook must be callable hook(t, model)", key="step_hook",
                             value=type(step_hook).__name__)
    profile = model.track_profile if track_profile is None else track_profile
    if profile is not None and not isinstance(profile, Profile):
        raise SapsInputError("track_profile must be a saps.track.Profile", key="track_profile",
                             value=type(profile).__name__)
    return profile


def _lay_rail(model, profile, T, dt, settle, speed_profile=None):
    """The rail input of the run on the time grid (faded in over ``settle``)."""
    if profile is not None:
        speed = model.speed if speed_profile is None else speed_profile
        model._rail = Rail.from_profile(profile, speed, model.axle_positions,
                                        t_end=T + 2 * dt, h=dt, ramp=settle)
    else:
        model._rail = Rail(len(model.axle_positions))


#: the speed change [m/s] after which a varying-speed run re-sets the creep damping
SPEED_RESOLUTION = 0.1 / 3.6


def _solve(model, ss, step_hook, speed_profile=None):
    """Integrate with the pre-step hook installed (and removed afterwards).

    Returns ``(ok, error message or None, force log)``; the force log (a
    :class:`saps.run.Recorder`) holds the ``force`` set at every hook call on
    a semi-active model (the hook's own ``force_log`` if it has one).  An
    exception in the hook is re-raised as :class:`SimulationError` with its
    time (a KeyboardInterrupt or SystemExit as itself).  On the fast path the
    pre-step also logs the state and sets the rail under the contacts
    (:meth:`saps.detailed.fastpath.FastPath.pre_step`).
    """
    import exudyn as exu
    mbs = model.run_mbs
    sd = mbs.systemData
    # the damper forces set at each step: the hook's record of them, or one here
    hook_log = getattr(step_hook, "force_log", None) if model.semi_active else None
    f_log = Recorder() if hook_log is None else hook_log
    hook_error: list = []          # (time, exception) raised inside the pre-step function
    start_of_step = exu.ConfigurationType.StartOfStep
    fast, rail = model._fast, model._rail
    if fast is not None:
        fast.start(rail)           # the rail Vectors at t = 0 (stale values corrupt q_tt(0))
    if step_hook is not None or model.semi_active or fast is not None \
            or speed_profile is not None:
        get_time, get_q = sd.GetTime, sd.GetODE2Coordinates
        get_v, get_a = sd.GetODE2Coordinates_t, sd.GetODE2Coordinates_tt
        record_force = f_log.record if model.semi_active and hook_log is None else None
        read_state = step_hook is not None or fast is not None

        def pre_step(mbs_, t):
            # Exudyn passes the time at the END of the coming step; the state is
            # the one at its start: give the hook that time (the sampling instant).
            # The state is read once, for the step log and the hook (model.state()).
            t0 = get_time(start_of_step)
            try:
                if speed_profile is not None:        # creep f11/v over the coming step
                    v = float(speed_profile.speed(0.5 * (t0 + t)))
                    if abs(v - model.running_speed) >= SPEED_RESOLUTION:
                        model.set_running_speed(v)
                if read_state:
                    state = model.step_state = (get_q(), get_v(), get_a())
                    if fast is not None:
                        fast.pre_step(state, rail, t0, t)
                    if step_hook is not None:
                        step_hook(t0, model)
                    model.step_state = None
            except BaseException as exc:      # Exudyn would only say "user function failed"
                model.step_state = None
                hook_error.append((t0, exc))
                return False                  # stops the time integration
            if record_force is not None:
                record_force(t0, force=model._damper_force)
            return True
        mbs.SetPreStepUserFunction(pre_step)
    else:
        mbs.SetPreStepUserFunction(0)
    error = None
    if fast is not None:
        fast.route_dampers(model, True)       # the hook's forces into the system that runs
    with quiet_console():
        try:
            ok = mbs.SolveDynamic(ss, solverType=exu.DynamicSolverType.GeneralizedAlpha)
            if ok and step_hook is not None and not hook_error:
                _sample_end(model, step_hook, ss, hook_error)
        except Exception as exc:              # exudyn raises when Newton fails for good
            ok, error = False, str(exc).strip().splitlines()[0] if str(exc).strip() else "error"
        finally:
            mbs.SetPreStepUserFunction(0)     # the closure holds the model: drop it
            if fast is not None:
                fast.route_dampers(model, False)
    if fast is not None:
        fast.finish(sd, rail)
    if hook_error:
        t_err, exc = hook_error[0]
        if not isinstance(exc, Exception):
            raise exc                         # KeyboardInterrupt, SystemExit: not a failure
        raise SimulationError(f"detailed model: the step hook raised {type(exc).__name__}: {exc}",
                              time=t_err) from exc
    if hook_log is not None:
        f_log = step_hook.force_log            # (a hook may make it from its record now)
    return ok, error, f_log


def _sample_end(model, step_hook, ss, hook_error) -> None:
    """The hook once more after the last step, at ``t = T`` with the final
    state: the sampling instant ``t_N`` of the last output row, which no
    pre-step reaches (a run of N steps calls it at ``t_0 .. t_{N-1}``).  What
    it sets acts on no step; what it records is the row's sample, as at every
    other ``t_k``.  Not called when the run stopped early or its state is not
    finite (:func:`_stored_sensors` reports that, with its time); an
    exception goes to ``hook_error`` as in the pre-step."""
    sd = model.run_mbs.systemData
    t_end, n = ss.timeIntegration.endTime, ss.timeIntegration.numberOfSteps
    t = float(sd.GetTime())
    state = (np.asarray(sd.GetODE2Coordinates()), np.asarray(sd.GetODE2Coordinates_t()),
             np.asarray(sd.GetODE2Coordinates_tt()))
    if t < t_end - 0.5 * t_end / n or not all(np.isfinite(x).all() for x in state):
        return
    model.step_state = state
    try:
        step_hook(t, model)
    except BaseException as exc:
        hook_error.append((t, exc))
    finally:
        model.step_state = None


def _stored_sensors(model, ok, error, T, dt):
    """The sensors' stored rows ``{name: (n, 1 + k)}`` (on the fast path: its
    log, time and the z component) and their times, after checking that
    every value is finite and that the run reached ``T``."""
    mbs = model.mbs
    t_fail = float(mbs.systemData.GetTime())
    if model._fast is not None:
        data = model._fast.sensor_data(model._rail)
    else:
        data = {k: np.asarray(mbs.GetSensorStoredData(s)) for k, s in model.sensors.items()}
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
    return data, t_raw


def _contact_loss(model, data, t_raw) -> dict:
    """Loss of wheel-rail contact on the raw solver steps: ``events`` (time,
    wheel) at each start of a loss, ``samples`` per wheel."""
    loss = {"events": [], "samples": {}}
    for name in model.wheel_names:
        key = f"contact_{name}"
        if key not in data:
            continue
        off = -data[key][:, -1] <= 0.0
        if off.any():
            loss["samples"][name] = int(off.sum())
            starts = np.flatnonzero(off & ~np.concatenate([[False], off[:-1]]))
            loss["events"] += [(float(t_raw[k]), name) for k in starts]
    loss["events"].sort()
    return loss


def _channels(model, data, t_raw, n_steps, dt, f_log):
    """The time grid ``t_k = k dt`` (k = 1..n) and the named channels on it."""
    # Exudyn stores no initial row: row k is the end of step k.  After a step
    # reduction (adaptive steps recover a failed Newton, e.g. at a loss of
    # contact) the rows are off the grid: resample them onto t_k = k dt.
    t = np.arange(1, n_steps + 1) * dt
    regular = len(t_raw) == n_steps and np.max(np.abs(t_raw - t)) < 1e-6 * dt

    def col(key, c=-1):                 # the z component (the sensors' last column)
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
        F = (f_log.held_on(t, "force", before=True, tol=0.5e-3 * dt) if len(f_log)
             else np.zeros((len(t), n_d)))
        for d in range(n_d):
            ch[f"damper{d + 1}_force"] = F[:, d]
    else:
        for d, name in enumerate(model.wheel_names):
            # ConnectorSpringDamper force vector on its axis (tension positive, marker 0 ->
            # marker 1 = axlebox -> bogie, i.e. +z): the force on the bogie is minus it
            ch[f"damper{d + 1}_force"] = -col(f"damper_{name}_force")
    for name in model.wheel_names:
        if f"contact_{name}" in data:
            ch[f"contact_{name}"] = -col(f"contact_{name}")
    for key in sorted(data):
        if key.startswith("yaw_damper_"):              # on the bogie, forward positive
            ch[key] = col(key, 1)                      # (the x component)
    for j in range(len(model.axle_positions)):
        ch[f"Zw{j + 1}"] = model._rail.at_times(t, j)[0]
    return t, ch


def _result(model, t, ch, loss, profile, step_hook, *, duration, dt, settle, T, n_steps, wall):
    """The :class:`saps.simulate.Result` after the lead-in (time from 0)."""
    from ..run import Result, RunSettings
    keep = t >= settle - 0.5 * dt
    t_out = t[keep] - t[keep][0]
    channels = {k: np.asarray(v)[keep] for k, v in ch.items()}
    loss_kept = {"events": [(te - settle, w) for te, w in loss["events"]
                            if te >= settle - 0.5 * dt],
                 "lead_in_events": [(te, w) for te, w in loss["events"] if te < settle - 0.5 * dt],
                 "samples": loss["samples"]}
    loss_kept["count"] = len(loss_kept["events"])
    settings = RunSettings(model="detailed", speed=model.speed, duration=duration, seed=0,
                           track=getattr(profile, "source", "perfect track"), dt=float(dt),
                           settle=settle,
                           controller="hook" if step_hook is not None else
                           ("semi-active (zero force)" if model.semi_active else "passive"))
    meta = {"wall_time_s": wall, "real_time_factor": T / wall if wall > 0 else float("inf"),
            "simulated_time_s": T, "n_steps": n_steps, "contact_loss": loss_kept,
            # the solver time of row 0 (the end of the lead-in; without one, t_1 = dt:
            # the solver stores no initial row)
            "start_time_s": float(t[keep][0]),
            "track_source": getattr(profile, "source", "perfect track"),
            "vehicle": model.params.source, "vehicle_digest": model.params.digest,
            "model": model.summary()}
    return Result(t=t_out, channels=channels, settings=settings, meta=meta)
