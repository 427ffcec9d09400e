"""Tests of the detailed (Exudyn) vehicle model: saps.detailed.vehicle / .linear.

Each test compares with a reference that does not come from the code under
test: the weight of the vehicle from the parameter file, the 7-DOF-Coupling
model of saps.reduced (a different code, numpy only), the closed-form
complex stiffness and characteristic equation of a Maxwell element, and
physical bounds of a run.
"""

import numpy as np
import pytest

exu = pytest.importorskip("exudyn")

from saps.errors import SapsInputError  # noqa: E402
from saps.modal import modes_from_second_order  # noqa: E402
from saps.params import load_vehicle  # noqa: E402
from saps.reduced import build_reduced, maxwell_equivalent  # noqa: E402
from saps.track import DEFAULT_TRACK  # noqa: E402
from saps.detailed import vehicle as dv  # noqa: E402
from saps.detailed.linear import detailed_modes  # noqa: E402

V230 = 230 / 3.6


@pytest.fixture(scope="module")
def params():
    return load_vehicle()


@pytest.fixture(scope="module")
def ref_params():
    """The reference set: the cross-check also compares with its independent
    7-DOF reference frequencies (the default vehicle is tuned for issue 4)."""
    from saps.params import REFERENCE_VEHICLE
    return load_vehicle(REFERENCE_VEHICLE)


@pytest.fixture(scope="module")
def carbody(params):
    """The car-body FE modes (from the cache) if the FE module is usable,
    otherwise the Euler-beam stand-in with the converter mass taken out."""
    try:
        from saps.detailed.carbody import carbody_modes
        return carbody_modes(params)
    except (ImportError, AttributeError):
        return dv.beam_carbody(params, mass=params.carbody.mass - params.converter.mass,
                               bending_frequency=12.0)


@pytest.fixture(scope="module")
def model(params, carbody):
    return dv.build_detailed(params, carbody, speed=V230)


# ---------------------------------------------------------------- static equilibrium
def test_static_wheel_loads_carry_the_weight(params, model):
    p = params
    mass = (p.carbody.mass + 2 * p.bogie.mass
            + 4 * (p.wheelset.mass + 2 * p.wheelset.axlebox_mass))
    weight = 9.81 * mass
    loads = model.wheel_loads()
    assert loads.shape == (8,)
    assert np.all(loads > 0)
    assert loads.sum() == pytest.approx(weight, rel=1e-6)
    # each bogie carries half of the car-body and its own weight (+/- the pitch
    # asymmetry of the real FE body: small)
    front, rear = loads[:4].sum(), loads[4:].sum()
    assert front == pytest.approx(weight / 2, rel=0.02)
    assert rear == pytest.approx(weight / 2, rel=0.02)
    # the preloads keep the nominal geometry: rigid coordinates ~ 0
    assert model.static["max_rigid_offset"] < 1e-5


def test_static_beam_prescribed_wheelsets(params):
    """The 7-DOF configuration (rigid wheelsets, constraint forces)."""
    m = dv.build_detailed(params, dv.beam_carbody(params), speed=V230, **dv.CROSS_CHECK_OPTIONS)
    p = params
    # the held wheelsets keep their mass and weight: the constraints carry all
    weight = 9.81 * (p.carbody.mass + 2 * p.bogie.mass
                     + 4 * (p.wheelset.mass + 2 * p.wheelset.axlebox_mass))
    assert m.wheel_loads().sum() == pytest.approx(weight, rel=1e-6)


# ---------------------------------------------------------------- cross-check with 7-DOF
def _reduced_modes(params, damped):
    r = build_reduced(params, "coupling")
    return modes_from_second_order(r.M, r.C, r.K, damped=damped)


@pytest.mark.parametrize("damped", [False, True])
def test_cross_check_7dof_coupling(ref_params, damped):
    """Beam car-body + CROSS_CHECK_OPTIONS reproduces the 7-DOF-Coupling model."""
    params = ref_params
    ref = _reduced_modes(params, damped)
    m = dv.build_detailed(params, dv.beam_carbody(params), speed=V230, **dv.CROSS_CHECK_OPTIONS)
    got = detailed_modes(m, damped=damped, fmax=30.0)
    got = [x for x in got if x.damping_ratio < 0.999]
    assert len(got) == len(ref) == 7
    f_ref = np.array([x.frequency_hz for x in ref])
    f_got = np.array([x.frequency_hz for x in got])
    np.testing.assert_allclose(f_got, f_ref, rtol=0.01)
    if not damped:
        np.testing.assert_allclose(f_ref, [0.92, 1.78, 7.33, 7.33, 10.61, 11.07, 12.36], atol=0.006)
    else:
        np.testing.assert_allclose([x.damping_ratio for x in got],
                                   [x.damping_ratio for x in ref], atol=0.01)
    # the coupled bending mode: bending dominant, bogie pitch second, in both
    top = got[-1]
    assert top.participation["carbody_bending"] > 0.6
    assert top.participation["bogie_pitch"] > 0.05


def test_cross_check_without_preload_is_exact(params):
    """Without gravity the only difference (geometric stiffness of the
    preloaded suspension, which the 7-DOF model ignores) vanishes."""
    ref = np.array([x.frequency_hz for x in _reduced_modes(params, False)])
    m = dv.build_detailed(params, dv.beam_carbody(params), speed=V230, gravity=1e-4,
                          **dv.CROSS_CHECK_OPTIONS)
    got = np.array([x.frequency_hz for x in detailed_modes(m, damped=False, fmax=30.0)])
    np.testing.assert_allclose(got, ref, rtol=2e-4)


# ---------------------------------------------------------------- Maxwell element
def _maxwell_two_bodies(Kd, Cd, M, Kp, axis=0):
    """Ground --[Maxwell]-- mass M, plus a parallel spring Kp (statics)."""
    import exudyn.itemInterface as eii
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    g = mbs.AddObject(eii.ObjectGround())
    n = mbs.AddNode(eii.NodePoint(referenceCoordinates=[1.0, 0.0, 0.0]))
    b = mbs.AddObject(eii.ObjectMassPoint(mass=M, nodeNumber=n))
    mg = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=g, localPosition=[1.0, 0.0, 0.0]))
    mb = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=b, localPosition=[0.0, 0.0, 0.0]))
    kp = [0.0, 0.0, 0.0]
    kp[axis] = Kp
    other = [1e6 if i != axis else 0.0 for i in range(3)]
    mbs.AddObject(eii.ObjectConnectorCartesianSpringDamper(
        markerNumbers=[mg, mb], stiffness=[kp[i] + other[i] for i in range(3)]))
    mx = dv.add_maxwell(mbs, mg, mb, [1.0, 0.0, 0.0], Kd, Cd, axis=axis)
    mbs.Assemble()
    M_, K_, D_ = (np.asarray(a) for a in mbs.ComputeLinearizedSystem())
    i_int = mbs.GetNodeODE2Index(mx["node"])
    i_m = mbs.GetNodeODE2Index(n) + axis
    return M_, K_, D_, i_m, i_int


@pytest.mark.parametrize("axis", [0, 2])
def test_maxwell_complex_stiffness(params, axis):
    """Condensing the internal point gives K(iw) = Kd Cd iw/(Kd + Cd iw),
    whose real part / (imag/w) are Eq. 4 (with w = 2 pi f)."""
    yd = params.yaw_damper
    Kd, Cd = yd.series_stiffness / 2, yd.damping / 2
    M_, K_, D_, i_m, i_int = _maxwell_two_bodies(Kd, Cd, 100.0, 0.0, axis)
    for f in (2.0, 8.0, 11.0, 20.0):
        w = 2 * np.pi * f
        Z = K_ + 1j * w * D_ - w**2 * M_
        # dynamic stiffness of the mass coordinate with the internal point condensed
        # (the internal point's own inertia included: negligible)
        kdyn = Z[i_m, i_m] - Z[i_m, i_int] * Z[i_int, i_m] / Z[i_int, i_int] + w**2 * M_[i_m, i_m]
        m = dv.MAXWELL_INTERNAL_MASS
        # exact: dashpot i w Cd in series with (spring Kd | internal mass m to ground)
        ka, kb = 1j * w * Cd, Kd - w**2 * m
        closed = ka * kb / (ka + kb)
        assert kdyn == pytest.approx(closed, rel=1e-9)
        # and, the internal mass being negligible, Eq. 4 (with w = 2 pi f)
        K_ed, C_ed = maxwell_equivalent(Cd, Kd, f)
        assert kdyn.real == pytest.approx(K_ed, rel=3e-3)
        assert kdyn.imag / w == pytest.approx(C_ed, rel=3e-3)


def test_maxwell_decay_roots():
    """Mass M on a spring Kp in parallel with a Maxwell element: the roots of
    M Cd s^3 + M Kd s^2 + (Kp + Kd) Cd s + Kp Kd = 0 (closed form, internal mass 0)."""
    Kd, Cd, M, Kp = 2.0e7, 5.0e5, 2000.0, 4.0e6
    M_, K_, D_, i_m, i_int = _maxwell_two_bodies(Kd, Cd, M, Kp)
    keep = [i_m, i_int]
    Mr, Kr, Dr = (A[np.ix_(keep, keep)] for A in (M_, K_, D_))
    n = 2
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -np.linalg.solve(Mr, Kr)
    A[n:, n:] = -np.linalg.solve(Mr, Dr)
    lam = np.linalg.eigvals(A)
    lam = lam[np.abs(lam) < 1e4]                      # drop the fast -Cd/m root
    ref = np.roots([M * Cd, M * Kd, (Kp + Kd) * Cd, Kp * Kd])
    assert len(lam) == 3
    for r in ref:
        assert np.min(np.abs(lam - r)) < 1e-3 * abs(r)


# ---------------------------------------------------------------- dynamic run
@pytest.fixture(scope="module")
def short_run(model):
    prof = dv.detailed_track(model, DEFAULT_TRACK, duration=0.4, seed=3, settle=0.2)
    return dv.simulate_detailed(model, 0.4, 1e-3, track_profile=prof, settle=0.2)


def test_short_run_finite_and_in_contact(model, short_run):
    r = short_run
    assert len(r.t) == pytest.approx(401, abs=1)
    for k, v in r.channels.items():
        assert np.all(np.isfinite(v)), k
    static = model.static["wheel_loads_n"]
    for j, name in enumerate(model.wheel_names):
        Fc = r.channels[f"contact_{name}"]
        assert np.all(Fc > 0), name
        assert np.mean(Fc) == pytest.approx(static[j], rel=0.02)
    assert r.meta["contact_loss"]["count"] == 0
    # the car-body moves, a little: floor accelerations of the order of 0.01-1 m/s^2
    a = np.std(r.channels["a_centre"])
    assert 1e-4 < a < 2.0
    # passive primary dampers: F = -c v_P
    c = model.params.primary.vertical_damping / 2
    # (the element acts on the rate of its length, the sensor gives the vertical
    # relative velocity: equal to first order)
    F = r.channels["damper1_force"]
    np.testing.assert_allclose(F, -c * r.channels["damper1_velocity"], rtol=0,
                               atol=2e-3 * np.abs(F).max())


def test_semi_active_hook_reproduces_passive(params, carbody, model, short_run):
    """Force elements set by the pre-step hook to F = -c v_P (one step late)
    give the passive run."""
    sa = dv.build_detailed(params, carbody, speed=V230, semi_active=True)
    prof = dv.detailed_track(model, DEFAULT_TRACK, duration=0.4, seed=3, settle=0.2)
    c = params.primary.vertical_damping / 2
    r = dv.simulate_detailed(sa, 0.4, 1e-3, track_profile=prof, settle=0.2,
                             step_hook=dv.constant_damping_hook(c))
    a_p, a_s = short_run.channels["a_centre"], r.channels["a_centre"]
    assert np.std(a_s - a_p) < 0.1 * np.std(a_p)       # one step (1 ms) late
    v = sa.damper_speeds()
    assert v.shape == (8,)
    # the force held over (t_k, t_k+1] is -c v_P(t_k): sample k+1 against sample k
    F, v = r.channels["damper3_force"], r.channels["damper3_velocity"]
    np.testing.assert_allclose(F[1:], -c * v[:-1], rtol=0, atol=2e-3 * np.abs(F).max())


def test_time_run_matches_linear_harmonic_response(model):
    """Two independent routes: the nonlinear time integration on a harmonic
    track (generalised-alpha, Hertz contact, FFRF body) and the frequency
    response of the linearised system (saps.detailed.linear)."""
    from saps.detailed.linear import harmonic_response
    from saps.track import harmonic_profile, required_length
    V, lam, amp, settle, dur = model.speed, 5.45, 0.5e-3, 1.0, 1.5
    prof = harmonic_profile(required_length(V, settle + dur + 0.1, model.axle_positions),
                            0.05, lam, amp)
    r = dv.simulate_detailed(model, dur, 1e-3, track_profile=prof, settle=settle)
    w = 2 * np.pi * V / lam
    t = r.t + settle
    A = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
    got = []
    for pos in ("front", "centre", "rear"):
        c = np.linalg.lstsq(A, r.channels[f"a_{pos}"], rcond=None)[0]
        got.append(np.hypot(c[0], c[1]))
    ref = harmonic_response(model, [V], wavelength=lam, amplitude=amp)[0]
    np.testing.assert_allclose(got, ref, rtol=0.03)


def test_loss_of_contact_is_counted_and_reported(model):
    """Without the fade-in the whole irregularity hits the wheels at t = 0: the
    wheels jump off the rail; the force is then zero (never pulling), and
    every loss is reported with its time and wheel."""
    prof = dv.detailed_track(model, DEFAULT_TRACK, duration=0.1, seed=3, settle=0.0)
    r = dv.simulate_detailed(model, 0.06, 1e-3, track_profile=prof, settle=0.0)
    loss = r.meta["contact_loss"]
    assert loss["count"] > 0 and loss["count"] == len(loss["events"])
    t_ev, wheel = loss["events"][0]
    assert 0 <= t_ev <= 0.06 and wheel in model.wheel_names
    forces = np.array([r.channels[f"contact_{w}"] for w in model.wheel_names])
    assert forces.min() >= 0.0
    assert (forces == 0.0).any()
    assert sum(loss["samples"].values()) > 0


# ---------------------------------------------------------------- bad input
def test_bad_input(params, carbody, model):
    with pytest.raises(SapsInputError):
        dv.build_detailed(params, carbody, speed=-10.0)
    with pytest.raises(SapsInputError):
        dv.build_detailed(params, carbody, speed=V230, no_such_option=True)
    with pytest.raises(SapsInputError):
        dv.build_detailed(params, carbody, speed=V230, yaw_damper="bouncy")
    with pytest.raises(SapsInputError):
        dv.build_detailed(params, carbody, speed=V230, planar=True, wheelsets="rigid")
    with pytest.raises(SapsInputError):        # converter counted twice
        dv.build_detailed(params, dv.beam_carbody(params), speed=V230)
    with pytest.raises(SapsInputError):
        dv.simulate_detailed(model, 1.0, dt=0.1)
    with pytest.raises(SapsInputError):
        dv.simulate_detailed(model, -1.0)
    with pytest.raises(SapsInputError):
        model.set_damper_forces(np.zeros(8))          # passive model
    with pytest.raises(SapsInputError):
        detailed_modes(model, speed=V230)


def test_virtual_mount_nodes_are_the_patch_averages(params, carbody):
    """Each multi-node mount patch acts through one virtual mesh node: in any
    configuration (rigid motion + deformation) its position must equal the
    average of the patch's real nodes, as Exudyn computes them itself."""
    m = dv.build_detailed(params, carbody, speed=V230)
    virtual = m._ffrf["virtual_nodes"]
    if not virtual:
        pytest.skip("this car-body has single-node mounts only")
    sd = m.mbs.systemData
    q = np.array(sd.GetODE2Coordinates())
    rng = np.random.default_rng(5)
    for name in ("carbody.x", "carbody.z", "carbody.rx", "carbody.ry", "carbody.rz"):
        q[m.coordinate_index(name)] += rng.normal(0, 0.05)
    for k in range(m._ffrf["n_modes"]):
        q[m.coordinate_index(f"carbody.q{k + 1}")] += rng.normal(0, 0.02)
    sd.SetODE2Coordinates(list(q))
    o = m.objects["carbody"]
    pos = m._exu.OutputVariableType.Position
    cur = m._exu.ConfigurationType.Current

    def p(node):
        return np.array(m.mbs.GetObjectOutputSuperElement(o, pos, node, cur))
    for vnode, patch in virtual.items():
        assert len(patch) > 1
        avg = np.mean([p(i) for i in patch], axis=0)
        assert np.allclose(p(vnode), avg, rtol=0, atol=1e-12 * (1 + np.abs(avg).max()))


def test_a_finished_model_is_freed(params, carbody):
    """Nothing of Exudyn's (user functions, the pre-step hook) may keep a
    model alive after a run: a sweep worker runs hundreds of cases."""
    import gc
    import weakref
    m = dv.build_detailed(params, carbody, speed=V230, semi_active=True)
    dv.simulate_detailed(m, 0.05, settle=0.0, step_hook=dv.constant_damping_hook(1e4))
    ref = weakref.ref(m)
    del m
    gc.collect()
    assert ref() is None


def test_an_error_in_the_step_hook_is_reported_with_its_cause_and_time(params, carbody):
    from saps.errors import SimulationError
    m = dv.build_detailed(params, carbody, speed=V230, semi_active=True)

    def hook(t, model):                       # a controller that goes NaN after 20 ms
        model.set_damper_forces(np.full(8, np.nan if t > 0.0205 else 0.0))
    with pytest.raises(SimulationError) as e:
        dv.simulate_detailed(m, 0.1, settle=0.0, step_hook=hook)
    assert "finite force" in str(e.value) and e.value.time == pytest.approx(0.021, abs=1e-9)
