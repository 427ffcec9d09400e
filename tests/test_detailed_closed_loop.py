"""LQG + semi-active dampers in the Exudyn pre-step hook (issue 5), short runs."""

import warnings

import numpy as np
import pytest

from saps import comfort
from saps.control import design_lqg, resolve_controller
from saps.errors import SimulationError
from saps.params import load_vehicle
from saps.simulate import RunSettings, simulate


@pytest.fixture(scope="module")
def p():
    return load_vehicle()


@pytest.fixture(scope="module")
def sa_run(p):
    from saps.detailed.closed_loop import simulate_detailed_case
    d = design_lqg(p, resolve_controller("Q2-tuned"), name="Q2-tuned")
    s = RunSettings(model="detailed", speed=230 / 3.6, duration=6.0, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate_detailed_case(p, s, design=d)


def test_hook_forces_dissipate_energy(sa_run):
    ch = sa_run.channels
    F = np.array([ch[f"damper{d}_force"] for d in range(1, 9)])
    v = np.array([ch[f"damper{d}_velocity"] for d in range(1, 9)])
    Fd = np.array([ch[f"damper{d}_demand"] for d in range(1, 9)])
    assert np.abs(F).max() > 100.0                      # the dampers do work
    assert np.mean(F * v) < 0                            # net power into the dampers
    assert np.mean(Fd * v <= 1e-9) > 0.98                # the Eq. 2 demand opposes v_P


def test_estimator_tracks_the_true_rigid_coordinates(sa_run):
    """The Kalman filter (designed on the 7-DOF model) against the detailed
    model's true car-body and bogie bounce velocities."""
    ch = sa_run.channels
    for name in ("dZc", "dZt1", "dZt2"):
        est, true = ch[f"est_{name}"][1000:], ch[f"true_{name}"][1000:]
        err = np.sqrt(np.mean((est - true) ** 2)) / np.sqrt(np.mean(true**2))
        assert err < 0.5, (name, err)
        assert np.corrcoef(est, true)[0, 1] > 0.85, name


def test_passive_detailed_vs_reduced_low_frequency(p):
    """0.5-5 Hz PSDs of the floor accelerations within a factor of 2.

    At the centre both reduced models agree.  At the front (car-body pitch)
    only the classic one does: the 7-DOF-Coupling model has no car-body
    surge, so its traction-link/yaw-damper terms add pitch stiffness (pitch
    1.7 Hz instead of the detailed model's 1.1 Hz; parameters.md §2.4.4) and
    its front PSD is ~3x the detailed one at 1.5-5 Hz (docs/status.md)."""
    from saps.detailed.closed_loop import simulate_detailed_case
    s = RunSettings(model="detailed", speed=230 / 3.6, duration=12.0, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        det = simulate_detailed_case(p, s)
        red = {m: simulate(p, RunSettings(model=m, speed=230 / 3.6, duration=12.0, seed=3))
               for m in ("classic", "coupling")}
    for model, positions in (("classic", ("front", "centre")), ("coupling", ("centre",))):
        for pos in positions:
            f, Sd = comfort.psd(det.channels[f"a_{pos}"], det.fs, resolution=0.5)
            _, Sr = comfort.psd(red[model].channels[f"a_{pos}"], det.fs, resolution=0.5)
            for lo, hi in ((0.5, 1.5), (1.5, 3.0), (3.0, 5.0)):
                band = (f >= lo) & (f < hi)
                ratio = Sd[band].mean() / Sr[band].mean()
                assert 0.5 <= ratio <= 2.0, (model, pos, lo, hi, ratio)


def test_the_force_channels_are_the_forces_the_hook_set(p, monkeypatch):
    """With the controller at 500 Hz on 1 ms steps each force is held over
    two steps, and the damper force channels read from the hook's own record
    (its ``force_log``) are the ones the solver records at every step when a
    hook offers none, to the last bit."""
    from saps.detailed import closed_loop
    d = design_lqg(p, resolve_controller("Q2"), name="Q2")
    s = RunSettings(model="detailed", speed=230 / 3.6, duration=5.0, seed=2)

    class WithoutLog(closed_loop.SampledSAPSHook):
        force_log = None

    runs = []
    for hook in (closed_loop.SampledSAPSHook, WithoutLog):
        monkeypatch.setattr(closed_loop, "SampledSAPSHook", hook)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            runs.append(closed_loop.simulate_detailed_case(p, s, design=d, rate=500.0,
                                                           settle=0.2))
    own, solver = runs
    F = np.array([own.channels[f"damper{k}_force"] for k in range(1, 9)])
    assert np.abs(F).max() > 10.0
    # the step that ends at t started at t - dt and holds the force of the
    # last sampling instant (every 2 ms) at or before its start
    sample = np.floor((own.t + 0.2 - 1e-3) / 2e-3 + 1e-6)
    same = sample[1:] == sample[:-1]
    assert 0.45 < same.mean() < 0.55
    np.testing.assert_array_equal(F[:, 1:][:, same], F[:, :-1][:, same])
    assert np.mean(F[:, 1:][:, ~same] != F[:, :-1][:, ~same]) > 0.9
    # the sampling instants 0, 2 ms, ..., 5.2 s (the end of the run included)
    assert own.meta["controller_samples"] == solver.meta["controller_samples"] == 2601
    for name, x in solver.channels.items():
        np.testing.assert_array_equal(own.channels[name], x, err_msg=name)


def test_divergence_is_reported_with_time(p):
    from saps.detailed.vehicle import build_detailed, detailed_track, simulate_detailed
    m = build_detailed(p, speed=230 / 3.6, semi_active=True)

    def bad_hook(t, model):
        model.set_damper_forces(np.full(8, np.nan if t > 0.2 else 0.0))

    with pytest.raises(SimulationError) as exc:
        simulate_detailed(m, 0.5, track_profile=detailed_track(m, "chinese-ballastless", 0.5),
                          step_hook=bad_hook)
    assert exc.value.time is not None and 0.2 <= exc.value.time <= 1.1


def test_tuner_on_the_detailed_plant_scores_detailed_runs(p):
    """`saps tune --model detailed`: the objective is the N_MVz ratio of
    closed-loop runs on the detailed plant with the LQG designed on the
    coupling model, computed here independently of the tuner."""
    from saps.detailed.closed_loop import simulate_detailed_case
    from saps.errors import SapsInputError
    from saps.simulate import evaluate
    from saps.tune import Tuner, TuneSettings
    w = {"q": 3e6}
    t = Tuner(p, TuneSettings(preset="Q1", model="detailed", seeds=(2,), duration=5.0))
    assert t.design_model == "coupling"
    ev = t.evaluate(w, "test")
    s = RunSettings(model="detailed", speed=230 / 3.6, duration=5.0, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = evaluate(simulate_detailed_case(p, s))["nmvz"]
        sa = evaluate(simulate_detailed_case(p, s, design=design_lqg(p, w, design_model="coupling")))["nmvz"]
    assert ev.ratio_front == pytest.approx(sa["front"] / ref["front"], rel=1e-9)
    assert ev.ratio_centre == pytest.approx(sa["centre"] / ref["centre"], rel=1e-9)
    with pytest.raises(SapsInputError):
        Tuner(p, TuneSettings(model="detailed", design_model="detailed"))


def test_the_stepped_law_runs_the_controller_as_its_step_object(p, monkeypatch):
    """The hook steps an LQG on the ideal dampers as its linear law
    (saps.stepped_law.SteppedLaw, records made from z_k after the run); the
    same run with the controller's own step must give every channel within
    rounding (1e-9 of the channel's spread), and leave the controller in the
    same state."""
    from saps.detailed import closed_loop
    d = design_lqg(p, resolve_controller("Q2"), name="Q2")
    s = RunSettings(model="detailed", speed=230 / 3.6, duration=5.0, seed=4)

    class StepObject(closed_loop.SampledSAPSHook):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            self.law = None

    runs, hooks = [], []
    for hook in (closed_loop.SampledSAPSHook, StepObject):
        class Kept(hook):
            def __init__(self, *a, **k):
                super().__init__(*a, **k)
                hooks.append(self)
        monkeypatch.setattr(closed_loop, "SampledSAPSHook", Kept)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            runs.append(closed_loop.simulate_detailed_case(p, s, design=d, settle=0.5))
    law, obj = runs
    assert hooks[0].law is not None and hooks[1].law is None
    F = np.array([law.channels[f"damper{k}_force"] for k in range(1, 9)])
    v = np.array([law.channels[f"damper{k}_velocity"] for k in range(1, 9)])
    assert np.abs(F).max() > 100.0 and np.mean(np.abs(F) < 1e-6) < 0.5   # clipped, not zero
    assert np.mean(F * v < -1e-9) > 0.5
    assert set(law.channels) == set(obj.channels)
    for name, x in obj.channels.items():
        spread = max(np.std(x), 1e-300)
        assert np.max(np.abs(law.channels[name] - x)) <= 1e-9 * spread, name
    c_law, c_obj = hooks[0].c, hooks[1].c
    for a, b in ((c_law.lqg.x, c_obj.lqg.x), (c_law.u, c_obj.u),
                 (c_law.dampers.force, c_obj.dampers.force)):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())


def test_the_controller_samples_on_its_own_grid_below_the_solver_rate(p):
    """A 1 kHz controller on a 0.5 ms solver step: it samples at every second
    step, on the grid k h, over the whole run (the solver's time drifts off
    k dt by round-off; a schedule that summed h sampled off the grid at 21 % of
    the instants of this 20 s run), and holds its force in between."""
    from saps.detailed.closed_loop import simulate_detailed_case
    d = design_lqg(p, resolve_controller("Q2"), name="Q2")
    s = RunSettings(model="detailed", speed=230 / 3.6, duration=20.0, seed=1, dt=5e-4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate_detailed_case(p, s, design=d, rate=1000.0)
    h, settle = 1e-3, 1.0
    u = r.channels["u_ref1"]
    changes = np.flatnonzero(np.diff(u) != 0) + 1          # a new sample acts from here
    t = r.t[changes] + settle
    assert len(changes) > 0.9 * 20.0 / h
    np.testing.assert_allclose(t / h, np.round(t / h), atol=1e-6)


@pytest.mark.parametrize("plant, noise, settle", [("detailed", 0.0, 0.2),
                                                  ("detailed", 0.0, 0.0),
                                                  ("detailed-linear", 0.0, 0.2),
                                                  ("detailed-linear", 0.05, 0.2),
                                                  ("detailed-linear", 0.0, 0.0)])
def test_the_last_sample_is_the_controller_at_the_end_of_the_run(p, plant, noise, settle,
                                                                 monkeypatch):
    """Row k of every channel is the value at t_k, the last row too (the
    reduced plant's convention): the controller's u_ref, damper demand and
    estimate in the last row are what the controller gives when it is
    stepped once more, from its state after the sample t_{N-1}, with the
    plant's recorded accelerometers (plus that sample's noise) and damper
    speeds at t_N; and the true rigid coordinates of the last row move from
    the row before as their speeds say (trapezoidal rule, to the accuracy
    it has over the run).  Before the fix the run ended before the
    controller sampled t_N: the last row repeated t_{N-1}'s; and without a
    lead-in the nonlinear plant's controller rows were one sample late
    (its first row is t_1, not t_0).  The controller is stepped as itself
    here; the folded and stepped laws give the same rows as it, the last
    one included (test_the_stepped_law_runs_the_controller_as_its_step_object,
    tests/test_linear_plant.py)."""
    import copy

    from saps import controllers
    from saps.detailed import closed_loop
    from saps.detailed.linear_plant import simulate_linear_case
    from saps.linear_controller import Stepped, estimate_view
    dt = 1e-3
    # (without a lead-in the full track from t = 0: the slab term alone, small,
    # keeps the wheels on the rail)
    s = RunSettings(model=plant, speed=230 / 3.6, duration=5.0, seed=2,
                    **({} if settle else {"track": "slab=2e-5"}))
    N = round((settle + s.duration) / dt)                 # steps of the run: samples t_0..t_N
    kept = []

    class KeptBeforeLast(Stepped):
        """The controller stepped as itself, with a copy of it after its N-th
        step (the sample t_{N-1})."""

        def step(self, ys, v):
            f = self._obj.step(ys, v)
            k = self.__dict__["k"] = self.__dict__.get("k", 0) + 1
            if k == N:
                kept.append(copy.deepcopy(self._obj))
            return f

    made = controllers.step_controller
    keep = lambda *a, **k: KeptBeforeLast(made(*a, **k))             # noqa: E731
    monkeypatch.setattr(closed_loop, "step_controller", keep)
    monkeypatch.setattr(controllers, "step_controller", keep)
    d = design_lqg(p, resolve_controller("Q2"), name="Q2")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = (closed_loop.simulate_detailed_case if plant == "detailed" else
               simulate_linear_case)(p, s, design=d, settle=settle, sensor_noise=noise)
    ch = run.channels
    # rows t_k from the end of the lead-in on (from t_1 without one: the solver
    # stores no initial row); one run (no rerun after a loss of contact)
    assert len(run.t) == N - max(round(settle / dt), 1) + 1
    assert len(kept) == 1 and "newton_rerun" not in run.meta
    c = kept[0]
    names, estimate = estimate_view(c)
    # the copy is the controller of the row before the last (a check of the copy)
    prev = np.concatenate([c.uref, c.dampers.demand, estimate()])
    ys = np.array([ch[f"sensor_{n}"][-1] for n in ("carbody_front", "carbody_centre",
                                                   "carbody_rear", "bogie1_front", "bogie1_rear",
                                                   "bogie2_front", "bogie2_rear")])
    if noise:
        ys = ys + noise * np.random.default_rng([s.seed, 7919]).standard_normal((N + 1, 7))[N]
    c.step(ys, np.array([ch[f"damper{k}_velocity"][-1] for k in range(1, 9)]))
    ref = np.concatenate([c.uref, c.dampers.demand, estimate()])
    keys = ([f"u_ref{j}" for j in range(1, 5)] + [f"damper{k}_demand" for k in range(1, 9)]
            + [f"est_{n}" for n in names])
    spread = np.array([np.std(ch[k]) for k in keys])
    rows = np.array([[ch[k][-2], ch[k][-1]] for k in keys])
    assert np.max(np.abs(rows[:, 0] - prev) / spread) < 1e-10
    assert np.max(np.abs(rows[:, 1] - ref) / spread) < 1e-10
    # the true rigid coordinates: the displacement over the last step against
    # the trapezoidal rule on the speeds, the residual no larger than over the
    # run (a repeated row moves by 0 against dt |v|, far beyond that here)
    beyond = 0
    for x in ("Zc", "thc", "Zt1", "tht1", "Zt2", "tht2"):
        X, V = ch[f"true_{x}"], ch[f"true_d{x}"]
        r = np.diff(X) - 0.5 * dt * (V[1:] + V[:-1])
        bound = 2 * np.abs(r[:-1]).max()
        assert abs(r[-1]) <= bound, (x, r[-1], bound)
        beyond += dt * abs(V[-2]) > bound
    assert beyond >= 3
