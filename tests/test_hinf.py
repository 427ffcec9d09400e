"""H-infinity on the 7-DOF-Coupling model: weights, the uncertainty LFT, the
small-gain guarantee, order reduction and the checks, against independent
constructions."""

import math
import warnings

import numpy as np
import pytest

from saps.control import ControllerDesignError
from saps.hinf import (U_SCALE, HinfDesign, _peaking_filter, design_hinf, lag_weight,
                       hinf_norm, parametric_lft, synthesise)
from saps.params import load_vehicle
from saps.reduced import build_reduced
from saps.simulate import RunSettings, evaluate, simulate
from saps.uncertainty import payload, perturb

H = 1e-3


@pytest.fixture(scope="module")
def p():
    return load_vehicle()


@pytest.fixture(scope="module")
def hinf(p):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_hinf(p)


def test_lag_weight_covers_every_lag_of_the_range():
    c, tau = lag_weight(0.010, (0.005, 0.030))
    w = 2 * np.pi * np.logspace(-3, 4, 3001)            # another grid than the fit's
    for T in np.linspace(0.005, 0.030, 101):
        err = np.abs((0.010 * 1j * w + 1) / (T * 1j * w + 1) - 1)
        assert np.all(np.abs(c * 1j * w / (tau * 1j * w + 1)) >= err * (1 - 1e-9))
    # tight where it matters: within 40 % of the worst error at 11.5 Hz
    w1 = 2 * np.pi * 11.5
    worst = max(abs((0.010 * 1j * w1 + 1) / (T * 1j * w1 + 1) - 1) for T in (0.005, 0.030))
    assert abs(c * 1j * w1 / (tau * 1j * w1 + 1)) < 1.4 * worst


def test_performance_weight_emphasises_8_to_16_hz():
    A, b, c, d = _peaking_filter(10.0, (8.0, 16.0))
    W = lambda f: abs(c @ np.linalg.solve(2j * np.pi * f * np.eye(2) - A, b) + d)
    assert W(math.sqrt(8 * 16)) == pytest.approx(10.0, rel=1e-12)
    assert W(8.0) == pytest.approx(W(16.0), rel=1e-9)          # geometric symmetry
    assert 6.0 < W(8.0) < 8.0                                   # ~ 10 / sqrt(2) at the band edges
    assert W(0.05) == pytest.approx(1.0, abs=1e-3) and W(2000.0) == pytest.approx(1.0, abs=2e-3)


def _cmp(v, m):
    return max(float(np.abs(getattr(v, k) - getattr(m, k)).max() / np.abs(getattr(m, k)).max())
               for k in ("A", "B", "Cs", "Ds"))


def test_uncertainty_lft_reproduces_the_changed_vehicles(p):
    """delta = +-1 of the yaw channels = the vehicle with Cd, Kd x 1.5 / 0.5 (both
    Kelvin-Voigt equivalents scale with them); delta = -1, 0, +1 of the mass
    channels = the tare, half and full payload vehicles of saps.uncertainty.payload
    themselves, bending damping ratio kept (as the vehicle file keeps it)."""
    lft, centre = parametric_lft(p)
    for dy, f in ((1, 1.5), (-1, 0.5)):
        delta = [dy if n.startswith("yaw") else 0 for n in lft.names]
        ref = perturb(centre, {"yaw_damper.damping": f, "yaw_damper.series_stiffness": f})
        assert _cmp(lft.variant(delta), build_reduced(ref, "coupling", semi_active=True)) < 1e-12
    for dm, share in ((-1, 0.0), (0, 0.5), (1, 1.0)):
        delta = [0 if n.startswith("yaw") else dm for n in lft.names]
        ref = build_reduced(payload(p, share), "coupling", semi_active=True)
        assert _cmp(lft.variant(delta), ref) < 1e-12, share
        for both in (-1, 1):                                 # and the box's corners
            delta = [both if n.startswith("yaw") else dm for n in lft.names]
            q = perturb(payload(p, share), {"yaw_damper.damping": 1 + 0.5 * both,
                                            "yaw_damper.series_stiffness": 1 + 0.5 * both})
            assert _cmp(lft.variant(delta), build_reduced(q, "coupling", semi_active=True)) < 1e-12
    assert len(lft.names) == 8


def test_uncertainty_lft_bending_damping_between_the_corners(p):
    """Inside the payload range the LFT's bending damping coefficient stays on
    c = 2 zeta w1 m with w1 = w1(0) sqrt(m0 / m) (closed form, zeta of the
    vehicle file) within 1e-5; its mass matrix is the payload's exactly."""
    lft, _ = parametric_lft(p)
    c0 = p.carbody
    vel = np.arange(1, 14, 2)
    for share in (0.1, 0.25, 0.4, 0.6, 0.75, 0.9):
        delta = [0 if n.startswith("yaw") else 2 * share - 1 for n in lft.names]
        v = lft.variant(delta)
        ref = build_reduced(payload(p, share), "coupling", semi_active=True)
        C = -ref.M @ v.A[np.ix_(vel, vel)]                  # the variant's damping matrix
        m = c0.mass + share * p.payload.mass
        c_exact = 2 * c0.bending_damping_ratio * 2 * np.pi * c0.bending_frequency \
            * np.sqrt(c0.mass * m)
        elements = ref.C[6, 6] - 2 * c0.bending_damping_ratio * 2 * np.pi \
            * ref.params.carbody.bending_frequency * m       # what the other elements put on q
        assert C[6, 6] - elements == pytest.approx(c_exact, rel=1e-5), share
        off = C.copy()
        off[6, 6] = ref.C[6, 6]
        assert np.abs(off - ref.C).max() < 1e-9 * np.abs(ref.C).max()
        K = -ref.M @ v.A[np.ix_(vel, np.arange(0, 14, 2))]
        assert np.abs(K - ref.K).max() < 1e-9 * np.abs(ref.K).max()


def test_design_is_stable_reduced_and_checked(p, hinf):
    s = hinf.summary()
    assert s["order"] < s["full_order"]
    assert s["closed_loop_hinf_norm"] < 1 and s["lag_robust_by_small_gain"]
    st = s["stability"]
    assert max(st["nominal"].values()) < 1 and st["uncertain_max_radius"] < 1
    assert hinf.checks[H]["cases"] == 27 * 4                  # 3 x 3 x 3 corners/midpoints x 4 lags


def _continuous_loop_abscissa(m, K, T):
    """Largest real part of the continuous loop: plant m, the first-order lag
    1/(T s + 1) on each wheelset force, the continuous controller K (built
    here, without W_T); states [X, u_a, xk], u = Ck xk + Dk y, y = Cs X (the
    Ds u_a part removed)."""
    Ak, Bk, Ck, Dk = K                                       # y = Ys - Ds u_a -> u [N]
    nk = Ak.shape[0]
    A = np.zeros((18 + nk, 18 + nk))
    A[:14, :14], A[:14, 14:18] = m.A, m.B
    A[14:18, :14] = Dk @ m.Cs / T
    A[14:18, 14:18] = -np.eye(4) / T
    A[14:18, 18:] = Ck / T
    A[18:, :14] = Bk @ m.Cs
    A[18:, 18:] = Ak
    return np.linalg.eigvals(A).real.max()


def test_small_gain_guarantee_with_the_real_lags(p, hinf):
    """||T_zw|| < 1 covers every lag 5-30 ms: the continuous loop of the centre
    plant with the true lag is stable for each."""
    for T in (0.005, 0.0075, 0.010, 0.015, 0.020, 0.030):
        assert _continuous_loop_abscissa(hinf.lft.model, hinf.K, T) < 0, T


def test_summary_names_each_gamma(hinf):
    """The built-in design is synthesised at gamma = 1; that is its
    synthesis_gamma, not a minimum: on the same P, SB10AD gives a controller
    that meets gamma = 0.9 (its norm computed; the bisection of
    saps.hinf.minimum_gamma gives 0.85, not run on every design, so the
    summary has no gamma_min).  Its reduced controller's ||T_zw||, by a
    frequency sweep of the lower LFT built with python-control, is the norm
    reported and below 1."""
    import control
    s = hinf.summary()
    assert s["synthesis_gamma"] == 1.0 and "gamma_min" not in s
    P = hinf.plant
    K = synthesise(P, 0.9)
    assert K is not None and hinf_norm(*P.closed_loop(*K)) <= 0.9
    Ak, Bk, Ck, Dk = hinf.K
    T = control.ss(P.A, P.B, P.C, P.D).lft(control.ss(Ak, Bk, Ck / U_SCALE, Dk / U_SCALE),
                                            nu=P.n_u, ny=P.n_y)
    f = np.logspace(-2, 3, 3000)
    H = np.asarray(T.frequency_response(2 * np.pi * f).frdata)
    sweep = max(np.linalg.svd(H[:, :, i], compute_uv=False)[0] for i in range(len(f)))
    assert sweep == pytest.approx(s["closed_loop_hinf_norm"], rel=1e-3) and sweep < 1


def test_lag_margin_is_a_bound_when_no_margin_is_found(hinf):
    """The nominal loop of the built-in design stays stable at every lag up to
    the search limit (0.2 s, the largest T_r a run accepts): the summary gives
    that as a lower bound, not as a margin; the continuous loop on the nominal
    vehicle is indeed stable at 50, 100 and 200 ms."""
    st = hinf.summary()["stability"]
    assert "lag_margin_s" not in st and st["lag_margin_s_at_least"] == 0.2
    for T in (0.05, 0.1, 0.2):
        assert _continuous_loop_abscissa(hinf.model, hinf.K, T) < 0, T


def test_an_unstable_hinf_controller_is_refused(p, hinf):
    Ak, Bk, Ck, Dk = hinf.K
    bad = HinfDesign(name="flipped", model=hinf.model, lft=hinf.lft, plant=hinf.plant,
                     K=(Ak, Bk, -50 * Ck, -50 * Dk), settings=hinf.settings, params=p)
    with pytest.raises(ControllerDesignError, match=r"refused: the H-infinity flipped .*unstable"):
        bad.check(H)


def test_hinf_improves_on_passive_on_the_reduced_plant(p, hinf):
    s = RunSettings(model="coupling", speed=230 / 3.6, duration=20.0, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = evaluate(simulate(p, s))["nmvz"]
        nm = evaluate(simulate(p, s, design=hinf))["nmvz"]
    assert nm["centre"] < 0.95 * ref["centre"] and nm["front"] < 0.95 * ref["front"]


def test_refusals(p):
    with pytest.raises(Exception, match="gain margin"):
        design_hinf(p, gain_margin=1.5)
    with pytest.raises(Exception, match="lag range"):
        lag_weight(0.010, (0.015, 0.030))
    with pytest.raises(Exception, match="payload"):
        parametric_lft(p.model_copy(update={"payload": None}))
    assert U_SCALE == 1e3
