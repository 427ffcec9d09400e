"""LQG design against closed forms and independent constructions."""

import numpy as np
import pytest
import scipy.linalg as sl

from saps.control import (PAPER_PRESETS, ControllerDesignError, DiscreteLQG, NoiseModel,
                          design_lqg, lqr_on_outputs, parse_weights, q_matrix,
                          resolve_controller)
from saps.errors import SapsInputError
from saps.params import load_vehicle


@pytest.fixture(scope="module")
def p():
    return load_vehicle()


@pytest.mark.parametrize("a, b, q, r", [(-1.0, 1.0, 1.0, 1.0), (2.0, 0.5, 10.0, 0.1),
                                        (0.0, 3.0, 1e7, 1e-4)])
def test_scalar_lqr_closed_form(a, b, q, r):
    """x' = a x + b u, J = int q x^2 + r u^2:  P = r (a + sqrt(a^2 + q b^2 / r)) / b^2,
    K = b P / r (python-control's check_LQR reference)."""
    K, P, E = lqr_on_outputs(np.array([[a]]), np.array([[b]]), np.array([[1.0]]),
                             np.array([[0.0]]), np.array([[q]]), np.array([[r]]))
    P_ref = r * (a + np.sqrt(a**2 + q * b**2 / r)) / b**2
    assert P[0, 0] == pytest.approx(P_ref, rel=1e-9)
    assert K[0, 0] == pytest.approx(b * P_ref / r, rel=1e-9)
    assert E[0].real == pytest.approx(-np.sqrt(a**2 + q * b**2 / r), rel=1e-9)


def test_cross_term_lqr_equals_transformed_problem(p):
    """With outputs that feel U directly (bogie accelerations: Dt != 0) the cost has a
    cross term.  Reference: remove it by the change of input u = v - Reff^-1 N' x,
    solve the plain ARE with scipy, and map the gain back."""
    from saps.reduced import build_reduced
    m = build_reduced(p, "coupling", semi_active=True)
    acc = np.arange(1, 14, 2)
    Ct = np.vstack([m.A[acc[2]], m.A[acc[4]], m.Ct[:3]])        # bogie accelerations + car-body
    Dt = np.vstack([m.B[acc[2]], m.B[acc[4]], m.Dt[:3]])
    assert np.abs(Dt).max() > 0
    Q = np.diag([1e3, 1e3, 1e7, 1e6, 2e5])
    R = 1e-4 * np.eye(4)
    K, P, _ = lqr_on_outputs(m.A, m.B, Ct, Dt, Q, R)
    Qx, N, Reff = Ct.T @ Q @ Ct, Ct.T @ Q @ Dt, R + Dt.T @ Q @ Dt
    Ri = np.linalg.inv(Reff)
    Abar = m.A - m.B @ Ri @ N.T
    Qbar = Qx - N @ Ri @ N.T
    Pref = sl.solve_continuous_are(Abar, m.B, (Qbar + Qbar.T) / 2, Reff)
    Kref = Ri @ (m.B.T @ Pref + N.T)
    np.testing.assert_allclose(K, Kref, rtol=1e-6, atol=1e-6 * np.abs(Kref).max())
    # ... and the paper's outputs have no cross term
    assert np.abs(m.Dt).max() == 0


def test_kalman_converges_from_wrong_state_noise_free(p):
    """Noise-free plant, free response from an initial state the filter does not know."""
    d = design_lqg(p, PAPER_PRESETS["Q2"], name="Q2")
    m = d.model
    h = 1e-3
    ctrl = DiscreteLQG(d, h)
    E = sl.expm(np.block([[m.A, m.B], [np.zeros((4, 18))]]) * h)
    Ad, Bd = E[:14, :14], E[:14, 14:]
    x = np.zeros(14)
    x[[0, 2, 4, 12]] = [5e-3, 1e-3, 2e-3, 1e-3]                    # true, unknown to the filter
    x[[1, 13]] = [0.02, 0.05]
    u = np.array([300.0, -200.0, 100.0, 50.0])                    # known applied forces
    err0 = None
    for k in range(12000):                  # slowest observer pole ~1.7 1/s: 12 s
        ys = m.Cs @ x + m.Ds @ u
        ctrl.step(ys, u)
        x = Ad @ x + Bd @ u
        e = np.linalg.norm(ctrl.x - x) / max(np.linalg.norm(x), 1e-12)
        err0 = err0 or e
    assert err0 > 0.5 and e < 1e-3


def test_paper_presets_and_weights():
    assert resolve_controller("Q2") == {"cz": 1e7, "ctheta": 1e6, "q": 2e5, "tz": 1e7, "ttheta": 1e7}
    assert resolve_controller("passive") is None
    np.testing.assert_allclose(np.diag(q_matrix(PAPER_PRESETS["Q2"])),
                               [1e7, 1e6, 2e5, 1e7, 1e7, 1e7, 1e7])
    np.testing.assert_allclose(np.diag(q_matrix(PAPER_PRESETS["Q1"])), [1e7, 1e6, 2e5, 0, 0, 0, 0])
    assert parse_weights("cz=1e7, q=2e5") == {"cz": 1e7, "q": 2e5}
    with pytest.raises(SapsInputError, match="unknown weight name.*allowed: cz, ctheta, q, tz, ttheta"):
        parse_weights("cz=1e7,bounce=3")
    with pytest.raises(SapsInputError, match="not a number"):
        parse_weights("cz=big")
    with pytest.raises(SapsInputError, match="unknown controller"):
        resolve_controller("Q3")


def test_design_refusals(p):
    with pytest.raises(ControllerDesignError, match=">= 0"):
        design_lqg(p, {"cz": -1.0})
    with pytest.raises(ControllerDesignError, match="R weight"):
        design_lqg(p, {"cz": 1e7}, r_weight=0.0)
    with pytest.raises(ControllerDesignError, match="noise"):
        design_lqg(p, {"cz": 1e7}, noise=NoiseModel(sensor_sigma=0.0))


def test_unstabilisable_pair_is_explained():
    A = np.diag([1.0, -1.0])                     # unstable mode 1, input reaches mode 2 only
    B = np.array([[0.0], [1.0]])
    with pytest.raises(ControllerDesignError, match="not stabilisable"):
        lqr_on_outputs(A, B, np.eye(2), np.zeros((2, 1)), np.eye(2), np.eye(1))


def test_design_is_stable_and_discrete_loop_checked(p):
    for name in ("cz", "q", "ttheta", "Q1", "Q2"):
        d = design_lqg(p, PAPER_PRESETS[name], name=name)
        assert d.poles_closed_loop.real.max() < 0
        assert d.poles_observer.real.max() < 0
        assert DiscreteLQG(d, 1e-3).closed_loop_spectral_radius() < 1
    # the classic design model works too
    d = design_lqg(p, PAPER_PRESETS["Q1"], design_model="classic")
    assert d.model.kind == "classic"


def test_tuned_presets_round_trip(tmp_path, monkeypatch):
    """`saps tune --write` stores weights that `--controller NAME-tuned` reads back."""
    import argparse
    import saps.control as ctl
    from saps.cli import _store_tuned
    f = tmp_path / "controllers.toml"
    monkeypatch.setattr(ctl, "TUNED_FILE", f)
    result = {"weights": {"ctheta": 2.5e5, "q": 3.16e6},
              "result": {"ratio_front": 0.43, "ratio_centre": 0.24, "peak_force_n": 3049.0}}
    args = argparse.Namespace(preset="Q1", model="coupling", seeds="1,2,3", duration=30.0)
    _store_tuned(result, args)
    result2 = {**result, "weights": {"ctheta": 2.5e5, "q": 3.16e6, "tz": 1e6, "ttheta": 1e6}}
    _store_tuned(result2, argparse.Namespace(**{**vars(args), "preset": "Q2"}))
    presets = ctl.tuned_presets(f)
    assert presets == {"Q1-tuned": result["weights"], "Q2-tuned": result2["weights"]}
    assert "saps tune --preset Q2" in f.read_text()
