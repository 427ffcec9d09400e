"""The detailed Exudyn vehicle as a plant: passive runs and the LQG + semi-active
dampers in Exudyn's pre-step hook (paper §5, done in one process).

The controller (:class:`saps.damper.SAPSController`, designed on a reduced
model) is sampled at its own rate: the hook calls it when the solver time
reaches the next sampling instant, with the 7 accelerometer signals of the
flexible car-body and the bogie frames (:meth:`DetailedModel.measurements`)
and the elongation speeds of the 8 dampers, and the damper forces it
returns are held until the next instant (also across step-size cuts of the
solver).  The hook keeps its history in the run's one recorder
(:class:`saps.run.Recorder`).  Results have the same channels as the
reduced-model runs (:func:`saps.run.channel`), so :func:`saps.run.evaluate`,
:func:`~saps.run.run_summary` and :func:`~saps.run.damper_statistics` apply
unchanged.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from .. import validate
from ..controllers import step_controller
from ..damper import SAPSController
from ..errors import SapsInputError, SimulationError
from ..params import VehicleParams
from ..run import Recorder, Result, RunSettings, channel
from .settings import NEWTON_MODES


_TRUE_STATE = (("carbody.z", 1), ("carbody.ry", -1), ("bogie1.z", 1), ("bogie1.ry", -1),
               ("bogie2.z", 1), ("bogie2.ry", -1))


def _true_state_map(model):
    """(coordinate indices, signs) of :func:`true_reduced_state`, cached on the model."""
    m = getattr(model, "_true_state_map", None)
    if m is None:
        idx = np.array([model.coordinate_index(n) for n, _ in _TRUE_STATE])
        sign = np.array([float(s) for _, s in _TRUE_STATE])
        m = model._true_state_map = (idx, sign)
    return m


def true_reduced_state(model, q=None, q_t=None) -> np.ndarray:
    """The detailed model's rigid coordinates in the reduced models' state
    order (Eq. 11) with the bending pair q, q' set to NaN (the FE car-body has
    no single beam coordinate).  Pitch: the reduced models take nose-up
    positive, a rotation about +y (y to the left) is nose-down, so theta = -ry.
    ``q``, ``q_t``: the current coordinates and velocities, if already read."""
    sd = model.run_mbs.systemData
    q = np.asarray(sd.GetODE2Coordinates() if q is None else q)
    v = np.asarray(sd.GetODE2Coordinates_t() if q_t is None else q_t)
    idx, sign = _true_state_map(model)
    return _reduced_layout(q[idx], v[idx], sign)


def _reduced_layout(q_sub, v_sub, sign):
    """Rigid coordinates and speeds (last axis: the order of ``_TRUE_STATE``,
    any leading axes) interleaved into the reduced state order, q, q' = NaN."""
    q_sub, v_sub = np.asarray(q_sub, float), np.asarray(v_sub, float)
    out = np.full(q_sub.shape[:-1] + (2 * q_sub.shape[-1] + 2,), np.nan)
    out[..., 0:-2:2] = sign * q_sub
    out[..., 1:-2:2] = sign * v_sub
    return out


class SampledSAPSHook:
    """``hook(t, model)`` for :func:`simulate_detailed`: LQG + dampers at rate 1/h.

    Each sampling instant is recorded in :attr:`rec` (a :class:`saps.run.Recorder`),
    the end of the run ``T`` too when it is one (:func:`simulate_detailed`
    calls the hook once more after the last step, so that the last output
    row ``t_N`` has its own sample, as every other row):
    ``u_ref``, ``f_demand``, ``x_hat``, the raw rigid coordinates ``q``,
    ``v`` of :func:`true_reduced_state` (laid out by :meth:`true_states`) and
    the damper forces set, ``force``.  That makes :attr:`rec` the run's force
    log too (:attr:`force_log`, see ``step_hook`` of
    :func:`saps.detailed.solve.simulate_detailed`): one record per step.

    A controller whose law is linear up to Eq. 2 on the ideal semi-active
    dampers (:func:`saps.linear_controller.linear_law`: no faults, no MR
    damper, no speed schedule) is stepped as that law
    (:class:`saps.stepped_law.SteppedLaw`: two products and a clip per
    sample instead of the step object's dozen array calls), and each sample
    records the law's vector ``z_k`` and the forces set, from which
    :attr:`rec` makes the other names after the run; the controller is left
    in the state its own steps would have left it (:meth:`SteppedLaw.finish`).
    The same numbers to the rounding of the order of the sums
    (``tests/test_detailed_closed_loop.py``).
    """

    def __init__(self, controller: SAPSController, h: float, sensor_noise: float = 0.0,
                 seed: int = 1, speed_profile=None):
        from ..linear_controller import estimate_view, linear_law
        self.c, self.h = controller, h
        # a varying-speed run: a scheduled controller follows v(t) at each sample
        self.speed_profile = speed_profile if hasattr(controller, "set_speed") else None
        self.estimate_names, self._estimate = estimate_view(controller)
        law = linear_law(controller) if self.speed_profile is None else None
        self.law = None
        if law is not None:
            from ..stepped_law import SteppedLaw
            self.law = SteppedLaw(law)
        self._k = 0                              # the next sampling instant is k h
        # the solver's time drifts off k dt by round-off (2e-12 s after 12 s); a
        # sampling instant this close is due (far below any solver step)
        self._tol = 1e-6 * h
        self.noise = sensor_noise
        self.rng = np.random.default_rng([seed, 7919])
        self._rec = Recorder()                   # the law's z_k per sample (or every name)
        self._made = None                        # (samples, rec made from z) of the law

    def __call__(self, t, model):
        h = self.h
        if t < self._k * h - self._tol:
            return                                   # hold between sampling instants
        if self.speed_profile is not None:
            self.c.set_speed(float(self.speed_profile.speed(t)))
        q, q_t, q_tt = model.state()                 # read once per step by the solver
        ys = model.measurements(q_tt)
        if self.noise > 0:
            ys = ys + self.noise * self.rng.standard_normal(ys.shape)
        idx = _true_state_map(model)[0]
        law = self.law
        if law is not None:
            f = law.step(ys, model.damper_speeds(q_t))
            model.set_damper_forces(f)
            self._rec.record(t, z=law.z, q=q[idx], v=q_t[idx], force=f)
        else:
            c = self.c
            f = c.step(ys, model.damper_speeds(q_t))
            model.set_damper_forces(f)
            self._rec.record(t, u_ref=c.uref, f_demand=c.dampers.demand, x_hat=self._estimate(),
                             q=q[idx], v=q_t[idx], force=f)
        # the first sampling instant after t (also after a step-size cut), counted
        # in samples: a sum of h would drift from the solver's sum of dt
        self._k = math.floor((t + self._tol) / h) + 1

    @property
    def rec(self) -> Recorder:
        """The record of every sample (for a stepped law: made from its
        ``z_k`` rows when asked, after the run)."""
        raw = self._rec
        if self.law is None or not len(raw):
            return raw
        if self._made is None or self._made[0] != len(raw):
            out = self.law.outputs(raw.array("z"))
            n = len(raw)
            self._made = (n, Recorder.from_arrays(
                raw.times, u_ref=out["u_ref"], f_demand=out["demand"],
                x_hat=out.get("estimate", np.zeros((n, 0))), q=raw.array("q"),
                v=raw.array("v"), force=raw.array("force")))         # (as set, to the bit)
            self.law.finish()
        return self._made[1]

    @property
    def force_log(self):
        """The forces this hook set (``force``) at the times it set them: the
        solver's damper force channels read them from here."""
        return self.rec

    def true_states(self, model) -> np.ndarray:
        """:func:`true_reduced_state` at every sample (rows), from the raw record."""
        idx, sign = _true_state_map(model)
        rec = self.rec
        if not len(rec):
            return np.full((0, 2 * len(idx) + 2), np.nan)
        return _reduced_layout(rec.array("q"), rec.array("v"), sign)


def simulate_detailed_case(params: VehicleParams, settings: RunSettings, design=None, *,
                           dampers: str = "semi-active", sensor_noise: float = 0.0,
                           lag: str = "force", carbody=None, rate: float | None = None,
                           settle: float = 1.0, controller_options: dict | None = None,
                           options=None, newton: str = "auto", **solver) -> Result:
    """One run of the detailed model, passive (``design=None``) or with SAPS.

    ``settings.dt`` is the solver step and the sampling of the results;
    ``rate`` the controller rate (default ``1/settings.dt``); ``settle`` the
    lead-in over which the track is faded in; ``controller_options``: more
    keywords of :class:`saps.damper.SAPSController` (``mr_command``, ``faults``, ...);
    ``options`` the model's :class:`~saps.detailed.options.DetailedOptions` (or a
    dict, e.g. ``{"suspension": "connectors"}`` for the reference path);
    ``newton``: ``"iterate"``, ``"one-step"`` or ``"auto"`` (default): one
    Newton step per time step on the fast path (the reference path iterates),
    and a run that loses wheel-rail contact or fails made again from scratch
    with Newton iterations (:data:`saps.detailed.settings.NEWTON_MODES`;
    ``meta["newton"]`` says which, ``meta["newton_rerun"]`` why).
    """
    from .solve import run_track
    from .vehicle import build_detailed, detailed_track, simulate_detailed
    settings = settings.check()
    sensor_noise = validate.non_negative("sensor_noise", sensor_noise, "m/s^2")
    validate.choice("newton", newton, ("auto",) + NEWTON_MODES)
    wall0 = _time.perf_counter()
    h = 1.0 / rate if rate else settings.dt
    if not (settings.dt <= h * (1 + 1e-9)):
        raise SapsInputError("controller rate above the solver rate", key="rate",
                             value=1.0 / h, allowed=f"<= {1 / settings.dt:g} Hz (1/dt)")
    # a speed profile (t = 0 after the lead-in, which runs at its first speed)
    ramp = None if settings.speed_profile is None else settings.speed_profile.delayed(settle)
    v0 = settings.speed if ramp is None else float(ramp.speed(0.0))
    model = build_detailed(params, carbody, speed=v0, semi_active=design is not None,
                           options=options, varying_speed=ramp is not None)
    try:
        if newton == "auto":
            mode = "one-step" if model._fast is not None else "iterate"
        else:
            mode = newton
        if ramp is None:
            profile = detailed_track(model, settings.track, settings.duration, seed=settings.seed,
                                     settle=settle)
        else:
            profile = run_track(settings.track, ramp, model.axle_positions, settings.duration,
                                seed=settings.seed, settle=settle, track=params.track)
        hook = None
        if design is not None:
            ctrl = step_controller(design, params, h, actuator=dampers, lag=lag, speed=v0,
                                   **(controller_options or {}))
            hook = SampledSAPSHook(ctrl, h, sensor_noise=sensor_noise, seed=settings.seed,
                                   speed_profile=ramp)
        retry = newton == "auto" and mode == "one-step"
        try:
            res = simulate_detailed(model, settings.duration, dt=settings.dt, track_profile=profile,
                                    settle=settle, step_hook=hook, speed_profile=ramp, newton=mode,
                                    **solver)
            why = (f"the one-step run lost wheel-rail contact {res.meta['contact_loss']['count']} "
                   "times" if retry and res.meta["contact_loss"]["count"] else None)
        except SimulationError as exc:
            if not retry:
                raise
            why = f"the one-step run failed ({exc})"
        if why is not None:
            # a wheel left the rail (the one-step solution of the contact's kink is
            # not checked) or the run failed: the whole run again (fresh model and
            # controller) with Newton iterations and step halving; its error, if it
            # fails too, is the case's
            again = simulate_detailed_case(params, settings, design, dampers=dampers,
                                           sensor_noise=sensor_noise, lag=lag, carbody=carbody,
                                           rate=rate, settle=settle,
                                           controller_options=controller_options, options=options,
                                           newton="iterate", **solver)
            again.meta["newton_rerun"] = why
            again.meta["wall_time_s"] = _time.perf_counter() - wall0
            return again
        t_abs = res.t + res.meta["start_time_s"]         # the solver's time of each row
        if ramp is not None:
            res.channels["speed"] = np.asarray(ramp.speed(t_abs), float)
        if hook is not None and len(hook.rec):
            rec = hook.rec
            # the sample held at each output time: the solver's time drifts off the grid
            # k dt by more than round-off over a long run, hence half a thousandth of a step
            held = rec.sample_index(t_abs, tol=0.5e-3 * settings.dt)
            uref, demand, xhat = (rec.array(k)[held] for k in ("u_ref", "f_demand", "x_hat"))
            n_d = demand.shape[1]
            F = np.array([res.channels[channel("damper_force", d + 1)] for d in range(n_d)]).T
            uapp = F.reshape(len(res.t), 4, -1).sum(axis=2)
            for j in range(4):
                res.channels[channel("u_ref", j + 1)] = uref[:, j]
                res.channels[channel("u_applied", j + 1)] = uapp[:, j]
            for d in range(n_d):
                res.channels[channel("damper_demand", d + 1)] = demand[:, d]
            true = hook.true_states(model)[held]
            for i, name in enumerate(hook.estimate_names):
                res.channels[channel("estimate", name)] = xhat[:, i]
            for i, name in enumerate(design.model.states):
                if np.isfinite(true[:, i]).all():
                    res.channels[channel("true", name)] = true[:, i]
            res.meta["design"] = design.summary()
            res.meta["controller_samples"] = len(rec)
            res.meta.update(faults=ctrl.fault_spec, fault_events=ctrl.fault_events)
        res.settings = settings
        res.meta.update({"wall_time_s": _time.perf_counter() - wall0, "vehicle": params.source,
                         "vehicle_digest": params.digest, "plant": "detailed",
                         "dampers": dampers if design is not None else "passive",
                         "sensor_noise": sensor_noise, "lag": lag,
                         "track_source": profile.source})
        return res
    finally:
        model.close()                 # (Exudyn would keep it: DetailedModel.close)
