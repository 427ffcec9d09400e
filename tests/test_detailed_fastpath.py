"""The detailed model's fast path (saps.detailed.fastpath) against its reference.

References independent of the fast path: the reference path itself
(``suspension="connectors"``: every element its own Exudyn connector,
Python contact law, Exudyn sensors), the vehicle file's stiffness and
damping values, the car-body's FE modal matrices, the Hertz law in closed
form, the static equilibrium, and a free-decay time run for the gravity
stiffness of the linearisation.
"""

import json
import warnings

import numpy as np
import pytest

exu = pytest.importorskip("exudyn")

from saps.errors import SapsInputError  # noqa: E402
from saps.params import load_vehicle  # noqa: E402
from saps.track import DEFAULT_TRACK  # noqa: E402
from saps.detailed import vehicle as dv  # noqa: E402
from saps.detailed import assembly, fastpath  # noqa: E402
from saps.detailed.ffrf import ffrf_interface  # noqa: E402
from saps.detailed.rail import RailHolder  # noqa: E402

V230 = 230 / 3.6
DURATION, SETTLE = 3.0, 0.5
CLOSED_LOOP_DURATION = 5.0          # the shortest run of simulate_detailed_case
#: largest allowed rms difference of a channel, relative to its standard
#: deviation (measured: 1e-3 for the front floor, 1e-4 for the rest, 3 s)
DRIFT = 5e-3
#: the same in closed loop.  The rotating arms are line springs: their length
#: changes to second order with the axlebox's vertical motion relative to the
#: frame (dz^2 / 2 l, l = 0.5 m), a longitudinal force at twice the frequency
#: that the fast path's linear part leaves out (measured, 5 s, Q2: 6e-3 of the
#: centre floor's std with the arms, 2e-4 with an axle-centre spring instead,
#: 4e-3 with a 1 m arm); N_MVz agrees to 0.1 % (benchmarks/detailed_fast_path.py)
DRIFT_CLOSED_LOOP = 1e-2
CHANNELS = ("a_front", "a_centre", "a_rear", "sensor_bogie1_front", "sensor_bogie2_rear",
            "damper1_velocity", "damper8_velocity", "damper1_force", "contact_1L", "contact_4R",
            "yaw_damper_1L_force", "yaw_damper_2R_force")


@pytest.fixture(scope="module")
def params():
    return load_vehicle()


@pytest.fixture(scope="module")
def carbody(params):
    from saps.detailed.carbody import carbody_modes
    return carbody_modes(params)


def _run(params, carbody, suspension, semi_active=False, hook=None, track_seed=3):
    m = dv.build_detailed(params, carbody, speed=V230, semi_active=semi_active,
                          suspension=suspension)
    prof = dv.detailed_track(m, DEFAULT_TRACK, duration=DURATION, seed=track_seed, settle=SETTLE)
    return m, dv.simulate_detailed(m, DURATION, 1e-3, track_profile=prof, settle=SETTLE,
                                   step_hook=hook)


def _drift(ref, fast, channels):
    return {k: float(np.sqrt(np.mean((fast.channels[k] - ref.channels[k]) ** 2))
                     / np.std(ref.channels[k])) for k in channels}


# ---------------------------------------------------------------- the two paths
@pytest.fixture(scope="module")
def passive_runs(params, carbody):
    return {s: _run(params, carbody, s) for s in ("connectors", "fast")}


def test_passive_fast_path_follows_the_reference(passive_runs):
    (_, ref), (_, fast) = passive_runs["connectors"], passive_runs["fast"]
    assert set(fast.channels) == set(ref.channels)
    np.testing.assert_array_equal(fast.t, ref.t)
    drift = _drift(ref, fast, CHANNELS)
    assert max(drift.values()) < DRIFT, drift
    for k in ("Zw1", "Zw4"):                         # the same rail, bit for bit
        np.testing.assert_array_equal(fast.channels[k], ref.channels[k])


def test_closed_loop_fast_path_follows_the_reference(params, carbody):
    """The LQG (Q2) + semi-active dampers in the pre-step hook on both paths."""
    from saps.control import design_lqg, resolve_controller
    from saps.detailed.closed_loop import simulate_detailed_case
    from saps.simulate import RunSettings
    design = design_lqg(params, resolve_controller("Q2"), name="Q2")
    # the round-1 track (slab a1 = 0.1 mm): the comparison of the two paths, not of
    # the default track, whose larger slab line drives the clipped dampers harder
    s = RunSettings(model="detailed", speed=V230, duration=CLOSED_LOOP_DURATION, seed=3,
                    track="chinese-ballastless+slab")
    runs = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for path in ("connectors", "fast"):
            runs[path] = simulate_detailed_case(params, s, design=design, carbody=carbody,
                                                options={"suspension": path})
    ref, fast = runs["connectors"], runs["fast"]
    drift = _drift(ref, fast, CHANNELS + ("u_applied1", "u_ref4", "damper5_force"))
    assert max(drift.values()) < DRIFT_CLOSED_LOOP, drift
    # the comfort figures of issue 12 (within 0.5 %)
    from saps import comfort
    for pos in ("front", "centre"):
        a_ref, a_fast = ref.channels[f"a_{pos}"], fast.channels[f"a_{pos}"]
        assert comfort.nmvz(a_fast, fast.fs) == pytest.approx(comfort.nmvz(a_ref, ref.fs), rel=5e-3)
    # the controller acted (not a passive run in disguise)
    assert np.std(fast.channels["damper1_force"]) > 100.0


def test_one_newton_step_per_time_step_follows_the_iterated_solution(params, carbody):
    """``newton="one-step"`` (the fast path's default) against Newton iterations with
    the convergence test: the same N_MVz within 0.05 % (measured, 60 s at 230 km/h:
    0.0013 % passive, 0.0058 % with Q2); and it is a different computation."""
    from saps import comfort
    from saps.control import design_lqg, resolve_controller
    from saps.detailed.closed_loop import simulate_detailed_case
    from saps.simulate import RunSettings
    s = RunSettings(model="detailed", speed=V230, duration=CLOSED_LOOP_DURATION, seed=1)
    design = design_lqg(params, resolve_controller("Q2"), name="Q2")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for d in (None, design):
            runs = {m: simulate_detailed_case(params, s, design=d, carbody=carbody, newton=m)
                    for m in ("auto", "iterate")}
            assert runs["auto"].meta["newton"] == "one-step"
            assert runs["iterate"].meta["newton"] == "iterate"
            assert runs["auto"].meta["constant_mass"] == "on"
            assert not np.array_equal(runs["auto"].channels["a_centre"],
                                      runs["iterate"].channels["a_centre"])
            for pos in ("front", "centre", "rear"):
                a, b = (runs[m].channels[f"a_{pos}"] for m in ("auto", "iterate"))
                fs = runs["auto"].fs
                assert comfort.nmvz(a, fs) == pytest.approx(comfort.nmvz(b, fs), rel=5e-4)


def test_a_run_that_loses_contact_is_made_again_with_newton_iterations(params, carbody):
    """No fade-in: the whole irregularity at t = 0 lifts the wheels; the one-step run
    is replaced by a fresh run with Newton iterations, the same as asking for one."""
    from saps.detailed.closed_loop import simulate_detailed_case
    from saps.simulate import RunSettings
    s = RunSettings(model="detailed", speed=V230, duration=CLOSED_LOOP_DURATION, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        auto = simulate_detailed_case(params, s, carbody=carbody, settle=0.0)
        it = simulate_detailed_case(params, s, carbody=carbody, settle=0.0, newton="iterate")
    assert auto.meta["newton"] == "iterate" and "lost wheel-rail contact" in auto.meta["newton_rerun"]
    assert auto.meta["contact_loss"]["count"] == it.meta["contact_loss"]["count"] > 0
    np.testing.assert_array_equal(auto.channels["a_centre"], it.channels["a_centre"])
    with pytest.raises(SapsInputError):
        simulate_detailed_case(params, s, carbody=carbody, newton="twice")


def test_a_one_step_run_that_fails_is_made_again_with_newton_iterations(params, carbody,
                                                                       monkeypatch):
    """A one-step run that fails (here made to fail) is run again with Newton
    iterations; an iterated run's own failure is the case's error."""
    from saps.detailed import closed_loop, vehicle
    from saps.errors import SimulationError
    from saps.simulate import RunSettings
    real = vehicle.simulate_detailed

    def failing_one_step(*a, newton="iterate", **k):
        if newton == "one-step":
            raise SimulationError("made to fail", time=0.5)
        return real(*a, newton=newton, **k)
    monkeypatch.setattr(vehicle, "simulate_detailed", failing_one_step)
    s = RunSettings(model="detailed", speed=V230, duration=CLOSED_LOOP_DURATION, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = closed_loop.simulate_detailed_case(params, s, carbody=carbody)
    assert r.meta["newton"] == "iterate" and "made to fail" in r.meta["newton_rerun"]
    monkeypatch.setattr(vehicle, "simulate_detailed",
                        lambda *a, **k: (_ for _ in ()).throw(SimulationError("both fail")))
    with pytest.raises(SimulationError, match="both fail"):
        closed_loop.simulate_detailed_case(params, s, carbody=carbody)


def test_a_new_linear_element_is_covered_without_extra_work(params, carbody, monkeypatch):
    """A linear element with an internal coordinate added by a build step (a
    Maxwell element between bogie 1 and the car-body, like an air-spring
    reservoir branch) is in the fast path's linear part: the stiffness at its
    internal coordinate is its own, and the two paths agree."""
    k_s, c_s = 2.0e6, 5.0e4
    step = assembly.add_converter

    def with_extra_element(b):
        part = step(b)
        ob = b.model.objects["bogie1"]
        Xb = np.array([b.X_bogie[0], 0.0, b.Hb])
        pt, nd = b.mount_points("secondary_1")[0]
        mx = dv.add_maxwell(b.mbs, b.body_marker(ob, pt - Xb), b.carbody_marker(nd), pt, k_s, c_s,
                            axis=2)
        b.add_node("extra_branch", mx["node"], ("s",))
        b.element("extra_branch", "linear", mx["spring"], mx["dashpot"])
        return part
    monkeypatch.setattr(assembly, "add_converter", with_extra_element)
    m_ref, ref = _run(params, carbody, "connectors")
    m_fast, fast = _run(params, carbody, "fast")
    lin = m_fast._fast.linear
    assert "extra_branch" in lin.elements
    i = m_fast.coordinate_index("extra_branch.s")
    assert lin.K[i, i] == pytest.approx(k_s, rel=1e-9)
    assert lin.D[i, i] == pytest.approx(c_s, rel=1e-9)
    drift = _drift(ref, fast, CHANNELS)
    assert max(drift.values()) < DRIFT, drift


# ---------------------------------------------------------------- the linear part
@pytest.fixture(scope="module")
def fast_model(params, carbody):
    return dv.build_detailed(params, carbody, speed=V230)


def test_linear_part_carries_the_vehicle_file_values(params, fast_model):
    """Translational diagonal entries of K and D are the sums of the
    elements' coefficients (the preloads' geometric stiffness acts on
    rotations only); the Maxwell internal point sees its series spring and
    dashpot; the car-body's inertia is in, with its FE modal mass matrix."""
    m, p = fast_model, params
    lin = m._fast.linear
    K, D, M = lin.K.toarray(), lin.D.toarray(), lin.M.toarray()
    iz = m.coordinate_index("wheelset1.z")
    # coil springs, plus the rotating arm's vertical share k h^2 / (l^2 + h^2)
    l, h = p.primary.arm_length, p.primary.arm_pivot_height
    k_arm = p.primary.longitudinal_stiffness * h**2 / (l**2 + h**2) if l > 0 else 0.0
    assert K[iz, iz] == pytest.approx(p.primary.vertical_stiffness + k_arm, rel=1e-3)
    assert D[iz, iz] == pytest.approx(p.primary.vertical_damping, rel=1e-9)
    ix = m.coordinate_index("wheelset1.x")
    c_creep = 2 * p.wheel_rail.longitudinal_creep_coefficient / m.speed
    assert D[ix, ix] == pytest.approx(c_creep, rel=1e-9)        # creep dampers are linear
    n_yd = 2                                                  # yaw dampers per bogie
    s = m.coordinate_index("yaw_damper_1L.s")
    assert K[s, s] == pytest.approx(p.yaw_damper.series_stiffness / n_yd, rel=1e-9)
    assert D[s, s] == pytest.approx(p.yaw_damper.damping / n_yd, rel=1e-9)
    # the car-body's inertia is in the linear part (its FE modal mass, its
    # mass), the rigid bodies' is not
    iq = [m.coordinate_index(f"carbody.q{k + 1}") for k in range(m.n_carbody_modes)]
    Mr = np.asarray(ffrf_interface(m.carbody).massMatrixReduced, float)
    np.testing.assert_allclose(M[np.ix_(iq, iq)], Mr, rtol=1e-12, atol=1e-12 * np.abs(Mr).max())
    ib = m.coordinate_index("bogie1.z")
    assert M[iz, iz] == 0.0 and M[ib, ib] == 0.0
    assert M[m.coordinate_index("carbody.z"), m.coordinate_index("carbody.z")] == \
        pytest.approx(m._ffrf["mass"], rel=1e-12)


def test_linear_part_is_in_static_equilibrium_with_the_contacts(params, fast_model):
    """At q0 the linear part's force, the wheelset's weight and the two
    static contact forces balance on every wheelset."""
    m, p = fast_model, params
    f = m._fast.linear.force
    m_ws = p.wheelset.mass + 2 * p.wheelset.axlebox_mass
    loads = m.static["wheel_loads_n"]
    for j in range(4):
        total = f[m.coordinate_index(f"wheelset{j + 1}.z")] - m_ws * 9.81 + loads[2 * j:2 * j + 2].sum()
        assert abs(total) < 1e-6 * loads.sum()
    # and the car-body carries its weight on the air springs (preloads) alone
    assert abs(f[m.coordinate_index("carbody.z")]) < 1e-6 * loads.sum()


@pytest.mark.parametrize("suspension", ["fast", "connectors"])
def test_the_initial_state_is_an_equilibrium_of_the_free_rolling_vehicle(params, carbody,
                                                                          suspension):
    """At rest on a perfect rail the initial state needs no force: the ODE2
    right-hand side f(q0, 0) is zero in every coordinate once the static-only
    holds are released (an equilibrium has M q_tt = f = 0).  The creep gives the
    wheelset surge no static stiffness, so the statics may hold the vehicle's
    longitudinal position at one point only; with every wheelset's surge held the
    car-body's sag, which moves the traction-link mounts by 0.23 mm, left 594 N on
    each wheelset (1141 N in each traction link) and every run began with a
    transient (the bogies drifted 0.19 mm)."""
    m = dv.build_detailed(params, carbody, speed=V230, suspension=suspension)
    try:
        q0 = np.asarray(m.mbs.systemData.GetODE2Coordinates(
            configuration=exu.ConfigurationType.Initial))
        f0, *_ = fastpath.tangent(m.mbs, q0, np.zeros_like(q0))
        weight = 9.81 * m.total_mass()
        worst = int(np.argmax(np.abs(f0)))
        assert abs(f0[worst]) < 1e-6 * weight, (m.coords[worst], f0[worst])
    finally:
        m.close()


def test_gravity_stiffness_of_the_linearisation_matches_a_free_decay(params, carbody):
    """Car-body roll: the frequency of the linearised model (saps.detailed.linear,
    both paths) against a free-decay time run of the reference path.  Without
    the car-body's gravity stiffness -m g h (left out by Exudyn's
    ComputeLinearizedSystem) the linear roll was 0.54 Hz against 0.46 Hz."""
    from saps.detailed.linear import detailed_modes
    m = dv.build_detailed(params, carbody, speed=V230, suspension="connectors")
    i = m.coordinate_index("carbody.rx")
    v0 = np.zeros(m.n_coordinates)
    v0[i] = 0.01
    m.mbs.systemData.SetODE2Coordinates_t(v0, configuration=exu.ConfigurationType.Initial)
    rec = []
    dv.simulate_detailed(m, 9.0, settle=0.0,
                         step_hook=lambda t, mod: rec.append((t, mod.q()[i])))
    t, x = np.array(rec).T
    up = t[1:][(x[1:] > 0) & (x[:-1] <= 0) & (t[1:] > 0.5)]
    f_decay = (len(up) - 1) / (up[-1] - up[0])
    for path in ("connectors", "fast"):
        modes = detailed_modes(dv.build_detailed(params, carbody, speed=V230, suspension=path),
                               fmax=2.0)
        roll = [md for md in modes if md.label.startswith("car-body roll")]
        assert roll, [md.label for md in modes]
        # a free decay oscillates at the damped frequency |lambda| sqrt(1 - zeta^2)
        # (the air springs' orifice damps the roll, zeta ~0.2)
        f_d = roll[0].frequency_hz * np.sqrt(1 - roll[0].damping_ratio ** 2)
        assert f_d == pytest.approx(f_decay, rel=0.01), path


# ---------------------------------------------------------------- contacts, log, rail
def test_symbolic_contact_law_is_the_hertz_law(fast_model):
    """The solver's symbolic contact force, the channels' numpy law and the
    reference path's Python user function against P = (delta/G)^1.5 + c rate
    (zero in loss of contact, never pulling)."""
    m = fast_model
    law = m.contact_law
    G, c = law["G"], law["c_contact"]
    holder = RailHolder()
    holder.current = _Flat()
    uf_py = assembly._hertz_force(holder, 0, G, c)
    uf_sym = m._fast._symbolic[0]                    # wheel 1L, axle 0
    assert m._fast.contacts[0][1] == 0
    m._fast.set_rail(_Flat(), 0.0)
    for delta, rate in ((1e-4, 0.0), (2e-4, 0.01), (1e-4, -0.3), (-1e-5, 0.0), (1e-6, -5.0)):
        closed = max((delta / G) ** 1.5 + c * rate, 0.0) if delta > 0 else 0.0
        # displacement d = rail - delta (the rail at 0), velocity v = -rate
        d, v = [0.0, 0.0, -delta], [0.0, 0.0, -rate]
        got_sym = -uf_sym.Evaluate(m.mbs, 0.0, 0, d, v, [0, 0, 0], [0, 0, 0], [0, 0, 0])[2]
        got_py = -uf_py(m.mbs, 0.0, 0, d, v, 0, 0, 0)[2]
        got_np = float(fastpath.hertz_law(np.array(delta), np.array(rate), 1 / G, c, np.where,
                                          np.maximum))
        for got in (got_sym, got_py, got_np):
            assert got == pytest.approx(closed, rel=1e-12, abs=1e-9), (delta, rate)


class _Flat:
    """A rail at level 0, at rest, under every axle."""

    def at(self, t, j):
        return 0.0, 0.0


def test_logged_channels_are_the_sensor_values(fast_model):
    """The fast path's log against Exudyn's own sensors switched on for once:
    the same times, and the same values to the accuracy of the linear
    kinematic maps (accelerations) or exactly (contacts).  (The damper
    connectors are inactive on the fast path, their sensors read zero; the
    damper channels are compared with the reference path above.)  The sensors
    are items of ``m.mbs``: this run is of the Exudyn items (the constant-mass
    system off), which ``test_constant_mass_run_follows_the_exudyn_items``
    compares with the constant-mass system."""
    from saps.detailed import solve
    m = fast_model
    prof = dv.detailed_track(m, DEFAULT_TRACK, duration=1.0, seed=3, settle=0.5)
    solve._lay_rail(m, prof, 1.5, 1e-3, 0.5)
    ss = solve.dynamic_settings(1.5, 1500, 1e-3, spectral_radius=0.8, linear_solver="sparse",
                                sensors=True)
    system, m._fast.system = m._fast.system, None
    try:
        ok, _, _ = solve._solve(m, ss, None)
    finally:
        m._fast.system = system
    assert ok
    log = m._fast.sensor_data(m._rail)
    assert set(log) == set(m.sensors)
    for name, s in m.sensors.items():
        if name.startswith(("damper", "yaw_damper")):      # inactive connectors
            continue
        exu_data = np.asarray(m.mbs.GetSensorStoredData(s))
        np.testing.assert_array_equal(log[name][:, 0], exu_data[:, 0])
        err = np.sqrt(np.mean((log[name][:, -1] - exu_data[:, -1]) ** 2)) / np.std(exu_data[:, -1])
        assert err < (1e-9 if name.startswith("contact") else 1e-4), (name, err)


def test_yaw_damper_channel_is_the_force_on_the_bogie(params, fast_model):
    """The yaw-damper force channel against Exudyn's own equations: moving the
    Maxwell element's internal point 0.1 mm forward stretches its series spring
    (stiffness series_stiffness / 2 per damper) and pulls the bogie forward by
    k 0.1 mm; the channel's row of the fast path's log gives that force, and so
    does the bogie's generalised force in the system's right-hand side."""
    from saps.detailed.fastpath import evaluate_rhs
    m = fast_model
    k = params.yaw_damper.series_stiffness / 2
    q0 = m.q().copy()
    q1 = q0.copy()
    q1[m.coordinate_index("yaw_damper_1L.s")] += 1e-4
    v0 = np.zeros_like(q0)
    (f1, f0), _ = evaluate_rhs(m.mbs, [(q1, v0), (q0, v0)])     # (leaves the model at q0)
    ib = m.coordinate_index("bogie1.x")
    assert f1[ib] - f0[ib] == pytest.approx(k * 1e-4, rel=1e-6)
    kind, row, a = m._fast._outputs["yaw_damper_1L_force"]
    G, y0 = m._fast.log.maps[0], m._fast.log.y0
    F0, F1 = (a * (G @ q + y0)[row] for q in (q0, q1))
    assert F1 - F0 == pytest.approx(k * 1e-4, rel=1e-9)
    assert abs(F0) < 1e-6 * k * 1e-4 + 1e-6          # no longitudinal preload at rest


# ---------------------------------------------------------------- constant mass
def _rhs(mbs, q, v):
    from saps.detailed.fastpath import evaluate_rhs
    (f,), M = evaluate_rhs(mbs, [(q, v)])
    return f, M


def test_constant_mass_system_has_the_forces_and_mass_of_the_exudyn_items(fast_model):
    """The constant-mass system (``run_mbs``) against the model's Exudyn items
    (``mbs``: rigid bodies on Tait-Bryan nodes, the contacts as Cartesian
    spring-dampers on the wheel points, the holds as constraints): the same
    ODE2 right-hand side on every free coordinate at states off the
    equilibrium (wheelset roll and pitch of 2e-3 rad, rail levels under the
    axles, speeds), zero on the held ones, and the same mass matrix as the
    items' at the static equilibrium."""
    m = fast_model
    fast = m._fast
    assert fast.constant_mass == "on" and m.run_mbs is not m.mbs
    held = sorted(m.coordinate_index(f"wheelset{j}.{c}") for j in range(1, 5) for c in ("y", "rz"))
    free = np.setdiff1d(np.arange(m.n_coordinates), held)
    init = exu.ConfigurationType.Initial
    q0 = np.asarray(m.mbs.systemData.GetODE2Coordinates(configuration=init))
    n = m.n_coordinates
    _, M_items = _rhs(m.mbs, q0, np.zeros(n))
    rng = np.random.default_rng(1)
    try:
        fast._set_z([2e-4, -1e-4, 3e-4, 0.0])
        fast._set_dz([0.01, -0.02, 0.0, 0.005])
        for _ in range(3):
            q, v = q0.copy(), np.zeros(n)
            q[free] += rng.normal(0, 1e-5, free.size)
            for j in range(1, 5):
                for c, dq, dv in (("z", 1e-4, 0.05), ("rx", 2e-3, 0.05), ("ry", 2e-3, 0.0)):
                    i = m.coordinate_index(f"wheelset{j}.{c}")
                    q[i] += rng.normal(0, dq)
                    v[i] += rng.normal(0, dv)
            f_items, _ = _rhs(m.mbs, q, v)
            f_run, M_run = _rhs(m.run_mbs, q, v)
            scale = np.abs(f_items[free]).max()
            assert np.abs(f_run[free] - f_items[free]).max() < 1e-12 * scale
            np.testing.assert_array_equal(f_run[held], 0.0)
        np.testing.assert_allclose(M_run[np.ix_(free, free)], M_items[np.ix_(free, free)],
                                   rtol=0, atol=1e-12 * np.abs(M_items).max())
        # a held coordinate moves with nothing: its row is its own mass
        assert np.count_nonzero(M_run[held]) == len(held)
    finally:
        fast.set_rail(m._rail, 0.0)


def test_constant_mass_run_follows_the_exudyn_items(params, carbody):
    """3 s at 230 km/h, passive and with Q2 forces from a closed loop: the
    constant-mass system against the fast path's Exudyn items (the same
    model with ``FastPath.system`` off): channels within 1e-6 of their
    standard deviation, the held coordinates exactly at the static
    equilibrium."""
    from saps.control import design_lqg, resolve_controller
    from saps.controllers import step_controller
    from saps.detailed.closed_loop import SampledSAPSHook
    design = design_lqg(params, resolve_controller("Q2"), name="Q2")
    for semi_active in (False, True):
        runs = []
        for constant in (True, False):
            m = dv.build_detailed(params, carbody, speed=V230, semi_active=semi_active)
            assert m._fast.constant_mass == "on"
            if not constant:
                m._fast.system = m._fast.damper_object = None
            hook = SampledSAPSHook(step_controller(design, params, 1e-3, speed=V230), 1e-3) \
                if semi_active else None
            prof = dv.detailed_track(m, DEFAULT_TRACK, duration=DURATION, seed=3, settle=SETTLE)
            runs.append(dv.simulate_detailed(m, DURATION, 1e-3, track_profile=prof, settle=SETTLE,
                                             step_hook=hook, newton="one-step"))
            if constant and semi_active:
                # the hook's forces went into the system that ran, the last ones back
                # into the model's own (the linear plant's input matrices read them there)
                f_run = m.run_mbs.GetObjectParameter(m._fast.damper_object, "forceVector")
                f_own = m.mbs.GetObjectParameter(m._damper_object, "forceVector")
                np.testing.assert_array_equal(f_own, f_run)
                assert np.abs(f_own).max() > 100.0 and m._damper_sink is None
            if constant:
                q_end = m.q()
                q0 = np.asarray(m.mbs.systemData.GetODE2Coordinates(
                    configuration=exu.ConfigurationType.Initial))
                for j in range(1, 5):
                    for c in ("y", "rz"):
                        i = m.coordinate_index(f"wheelset{j}.{c}")
                        assert q_end[i] == q0[i]
        drift = _drift(runs[1], runs[0], CHANNELS)
        assert max(drift.values()) < 1e-6, (semi_active, drift)


def test_a_model_the_constant_mass_system_cannot_take_runs_as_it_is(params, carbody):
    """Prescribed wheelsets (holds that follow the rail: not a hold at the
    static value) keep the Exudyn items and say why."""
    m = dv.build_detailed(params, carbody, speed=V230, options={"wheelsets": "prescribed"})
    assert m.run_mbs is m.mbs and "coordinate constraint" in m._fast.constant_mass
    prof = dv.detailed_track(m, DEFAULT_TRACK, duration=1.0, seed=3, settle=0.5)
    res = dv.simulate_detailed(m, 1.0, 1e-3, track_profile=prof, settle=0.5)
    assert np.isfinite(res.channels["a_centre"]).all() and np.std(res.channels["a_centre"]) > 0
    assert res.meta["constant_mass"] == m._fast.constant_mass     # the run says why


def test_rail_values_are_reset_before_every_run(params, carbody):
    """The same model run twice gives the same numbers (stale rail values in
    the contacts' Reals would change the initial accelerations), and a run
    on a perfect track after one on a rough track is that of a fresh model."""
    m = dv.build_detailed(params, carbody, speed=V230)
    prof = dv.detailed_track(m, DEFAULT_TRACK, duration=0.3, seed=5, settle=0.0)
    r1 = dv.simulate_detailed(m, 0.3, track_profile=prof, settle=0.0)
    r2 = dv.simulate_detailed(m, 0.3, track_profile=prof, settle=0.0)
    for k in ("a_centre", "contact_2R"):
        np.testing.assert_array_equal(r1.channels[k], r2.channels[k])
    flat = dv.simulate_detailed(m, 0.05, settle=0.0)
    fresh = dv.simulate_detailed(dv.build_detailed(params, carbody, speed=V230), 0.05, settle=0.0)
    for k in ("a_centre", "contact_2R"):
        np.testing.assert_array_equal(flat.channels[k], fresh.channels[k])


def test_bad_suspension_option(params, carbody):
    with pytest.raises(SapsInputError) as e:
        dv.build_detailed(params, carbody, speed=V230, suspension="rigid")
    assert "suspension" in str(e.value) and "connectors" in str(e.value)


def test_cli_suspension_option(capsys):
    """``saps run --suspension`` is an option of the detailed model only;
    ``connectors`` runs the reference path (same comfort numbers as fast to
    well within the issue's 0.5 %)."""
    from saps.cli import main
    assert main(["run", "--model", "coupling", "--speed", "230", "--suspension", "connectors"]) == 2
    err = capsys.readouterr().err
    assert "--suspension" in err and "coupling plant" in err and "Traceback" not in err
    nmvz = {}
    for path in ("connectors", "fast"):
        assert main(["run", "--model", "detailed", "--speed", "230", "--duration", "5",
                     "--suspension", path, "--json"]) == 0
        nmvz[path] = json.loads(capsys.readouterr().out)["nmvz"]
    for pos, v in nmvz["connectors"].items():
        assert nmvz["fast"][pos] == pytest.approx(v, rel=1e-3)


def _in_use_mb() -> float:
    """Memory the C allocator holds for the process (glibc's mallinfo2: the heap
    in use plus the mapped blocks) [MB]: unlike the resident memory, it is not
    hidden by a heap that earlier tests freed and the next allocations reuse."""
    import ctypes

    class Info(ctypes.Structure):                   # struct mallinfo2 (malloc.h)
        _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks",
                    "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
    f = ctypes.CDLL(None).mallinfo2
    f.restype = Info
    i = f()
    return (i.uordblks + i.hblkhd) / 2**20


def _has_mallinfo2() -> bool:
    import ctypes
    import sys
    try:
        return sys.platform.startswith("linux") and hasattr(ctypes.CDLL(None), "mallinfo2")
    except OSError:
        return False


@pytest.mark.skipif(not _has_mallinfo2(), reason="glibc's mallinfo2")
def test_a_closed_model_frees_its_memory(params, carbody):
    """Exudyn keeps a fast-path model (its symbolic contacts) alive through a
    C++ reference cycle; DetailedModel.close frees it, and simulate_detailed_case
    closes the model it builds.  Memory the allocator holds over repeated
    builds (:func:`_in_use_mb`; resident memory missed the growth after tests
    that had freed a large heap): with close no growth; without, the model's
    size per build (which shows that the measurement sees it; if Exudyn drops
    the cycle, close is no longer needed)."""
    import gc

    def build(close):
        m = dv.build_detailed(params, carbody, speed=230 / 3.6)
        assert m._fast is not None and m._fast.system is not None
        if close:
            m.close()
        del m
        gc.collect()

    for _ in range(2):
        build(True)
    r0 = _in_use_mb()
    for _ in range(5):
        build(True)
    closed = _in_use_mb() - r0
    r0 = _in_use_mb()
    for _ in range(5):
        build(False)
    kept = _in_use_mb() - r0
    assert closed < 10.0 and kept > 30.0, (closed, kept)
