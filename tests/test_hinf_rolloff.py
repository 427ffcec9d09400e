"""The high-frequency weights of the H-infinity design: the effort roll-off
W_r and the model-error weight W_m against their closed forms, their input
checks, and the closed-loop property they exist for (the controller's gain
falls above the corner instead of rising); the gammas such a design (the
tuned preset's) reports."""

import warnings

import numpy as np
import pytest

from saps.errors import SapsInputError
from saps.hinf import (MODEL_ERROR, design_hinf, hinf_norm, model_error_weight, rolloff_weight,
                       synthesise)
from saps.params import load_vehicle


@pytest.fixture(scope="module")
def tuned():
    """The design of the tuned preset's parameters (hinf-tuned-coupling)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_hinf(load_vehicle(), performance_gain=0.01, model_error=MODEL_ERROR)


def _freq(ss, f):
    A, b, c, d = ss
    return complex(c @ np.linalg.solve(2j * np.pi * f * np.eye(len(b)) - A, b) + d)


@pytest.mark.parametrize("corner, gain", [(16.0, 100.0), (20.0, 10.0), (12.0, 1000.0)])
def test_rolloff_weight_is_the_butterworth_ratio(corner, gain):
    """|W_r(j w)| = sqrt((1 + (f/f_r)^4) / (1 + (f/f_h)^4)), f_h = f_r sqrt(g):
    1 at DC, sqrt(2) at the corner (-3 dB point of a Butterworth), g far above."""
    ss = rolloff_weight(corner, gain)
    fh = corner * np.sqrt(gain)
    for f in (0.01, 1.0, 8.0, corner, 25.0, 40.0, fh, 1e4):
        closed = np.sqrt((1 + (f / corner) ** 4) / (1 + (f / fh) ** 4))
        assert abs(_freq(ss, f)) == pytest.approx(closed, rel=1e-9), f
    assert abs(_freq(ss, 1e-6)) == pytest.approx(1.0, rel=1e-12)
    assert abs(_freq(ss, 1e7)) == pytest.approx(gain, rel=1e-6)
    assert np.linalg.eigvals(ss[0]).real.max() < 0                 # a stable weight
    # no roll-off at all with g = 1
    assert abs(_freq(rolloff_weight(corner, 1.0), 31.0)) == pytest.approx(1.0, rel=1e-12)


def test_model_error_weight_is_a_butterworth_high_pass():
    """|W_m(j w)| = e (f/f_r)^2 / sqrt(1 + (f/f_r)^4)."""
    ss = model_error_weight(16.0, 0.1)
    for f in (1.0, 8.0, 16.0, 40.0, 400.0):
        x = f / 16.0
        assert abs(_freq(ss, f)) == pytest.approx(0.1 * x**2 / np.sqrt(1 + x**4), rel=1e-9), f
    assert abs(_freq(ss, 16.0)) == pytest.approx(0.1 / np.sqrt(2), rel=1e-12)


def test_bad_weights_are_refused():
    p = load_vehicle()
    for kw, key in ((dict(rolloff_hz=0.0), "rolloff_hz"), (dict(rolloff_hz=float("nan")), "rolloff_hz"),
                    (dict(rolloff_gain=0.5), "rolloff_gain"), (dict(rolloff_gain=float("inf")), "rolloff_gain"),
                    (dict(rolloff_hz=100.0, rolloff_gain=100.0), "Nyquist"),   # 1000 Hz > 500 Hz
                    (dict(model_error=-0.1), "model_error")):
        with pytest.raises(SapsInputError, match=key):
            design_hinf(p, performance_gain=0.01, **kw)


def _sigma_max(K, f):
    Ak, Bk, Ck, Dk = K
    G = Ck @ np.linalg.solve(2j * np.pi * f * np.eye(Ak.shape[0]) - Ak, Bk) + Dk
    return float(np.linalg.svd(G, compute_uv=False)[0])


def test_controller_gain_falls_above_the_corner(tuned):
    """With the high-frequency weights (the tuned preset's: roll-off from
    16 Hz, model error 0.1 m/s^2 above it) the controller's largest gain from the 7
    accelerometers to the 4 forces at 25, 40 and 60 Hz is below its gain in
    the 8-16 Hz band (11.3 Hz); the same design without them
    (rolloff_gain = 1, model_error = 0) has a gain that grows with frequency
    (measured: 2.2 x its 11.3 Hz gain at 40 Hz) -- the force content above
    16 Hz that made the detailed plant worse than passive."""
    d = tuned
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bare = design_hinf(load_vehicle(), performance_gain=0.01, rolloff_gain=1.0,
                           model_error=0.0)
    band = _sigma_max(d.K, 11.3)
    for f in (25.0, 40.0, 60.0):
        assert _sigma_max(d.K, f) < band, f
    assert _sigma_max(bare.K, 40.0) > 1.5 * _sigma_max(bare.K, 11.3)
    # and the weighted controller's gain above the corner is far below the bare one's
    assert _sigma_max(d.K, 40.0) < 0.2 * _sigma_max(bare.K, 40.0)


def test_a_given_gain_design_reports_its_gammas(tuned):
    """With a given performance gain the design bisects the smallest gamma
    (gamma_min: SB10AD's controller at it meets it, its norm computed; none
    that meets 0.98 gamma_min) and is synthesised a little above it
    (synthesis_gamma, 1.05 x); the reduced controller's norm is within the 5 %
    of the order search of the full one's, which is below synthesis_gamma."""
    s = tuned.summary()
    g0, g = s["gamma_min"], s["synthesis_gamma"]
    assert g == pytest.approx(1.05 * g0, rel=1e-12)
    P = tuned.plant
    K = synthesise(P, g0)
    assert K is not None and hinf_norm(*P.closed_loop(*K)) <= g0 * (1 + 1e-6)
    K = synthesise(P, 0.98 * g0)
    assert K is None or hinf_norm(*P.closed_loop(*K)) > 0.98 * g0
    assert g0 < s["closed_loop_hinf_norm"] <= 1.05 * g
