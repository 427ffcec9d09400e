"""The lead command law of the MR dampers (``--mr-command inverse-lead``):
the predictor against the closed form of its transfer function and of the
continuous lead it samples, the phase it gives back in series with a
first-order chain, the whole chain (driver and Bouc-Wen damper) following a
12 Hz reference, and the refusal of bad options."""

import numpy as np
import pytest

from saps.errors import SapsInputError
from saps.mr_damper import COMMAND_LAWS, LeadPredictor, MRDampers, chain_delay
from saps.params import load_vehicle


def sampled_response(f_hz, h, tau, roll_off, T, periods=30):
    """Gain and phase [rad] at ``f_hz`` of predictor -> first-order lag T
    (exact ZOH step ``s+ = a s + (1 - a) p``, output s at the next sample,
    as the MR driver states are read), from a simulated sinusoid: the
    complex amplitude of the last 10 periods by projection."""
    n = int(round(periods / (f_hz * h)))
    t = np.arange(n) * h
    x = np.sin(2 * np.pi * f_hz * t)
    lead = LeadPredictor(tau, h, roll_off)
    a = np.exp(-h / T)
    s, y = 0.0, np.empty(n)
    for k in range(n):
        y[k] = s
        s = a * s + (1 - a) * float(lead(x[k]))
    last = slice(n - int(round(10 / (f_hz * h))), n)          # the last 10 whole periods
    e = np.exp(-2j * np.pi * f_hz * t[last])
    H = (y[last] @ e) / (x[last] @ e)
    return abs(H), np.angle(H)


@pytest.mark.parametrize("roll_off", [0.0, 2e-3])
def test_predictor_matches_its_z_transform(roll_off):
    """The simulated filter against its transfer function written out by hand:
    P(z) = 1 + tau (1 - a) (1 - 1/z) / (h (1 - a/z)), lag (1 - a_T) / (z - a_T)."""
    h, tau, T, f = 1e-3, 0.0113, 0.0113, 12.5    # (80 samples a period)
    z = np.exp(2j * np.pi * f * h)
    a = np.exp(-h / roll_off) if roll_off > 0 else 0.0
    P = 1 + tau * (1 - a) * (1 - 1 / z) / (h * (1 - a / z))
    aT = np.exp(-h / T)
    H = P * (1 - aT) / (z - aT)
    gain, phase = sampled_response(f, h, tau, roll_off, T)
    assert gain == pytest.approx(abs(H), rel=1e-6)
    assert phase == pytest.approx(np.angle(H), abs=1e-6)


def test_lead_recovers_the_phase_of_a_first_order_chain():
    """Continuous closed form: (1 + tau s)/(1 + T s) with tau = T is 1, so the
    compensated chain has no phase lag; the sampled one keeps what the
    sampling adds (the lag read one sample late and the backward difference
    half a sample late: 1.5 omega h).  At 12.5 Hz, T = 11.3 ms (the driver's
    mean delay), the uncompensated lag is atan(omega T) + omega h / 2 ...:
    the lead gives back at least 85 % of it and the gain stays within 5 %."""
    h, T, f = 1e-3, 0.0113, 12.5
    w = 2 * np.pi * f
    _, lag0 = sampled_response(f, h, 0.0, 0.0, T)
    gain, lag1 = sampled_response(f, h, T, 0.0, T)
    assert -lag0 == pytest.approx(np.arctan(w * T) + w * h / 2, abs=0.02)    # ~41 degrees
    assert abs(lag1) <= 1.5 * w * h + 1e-3                # what sampling leaves (~6.5 degrees)
    assert abs(lag1) <= 0.15 * abs(lag0)
    assert gain == pytest.approx(1.0, abs=0.05)


def test_roll_off_phase_follows_the_continuous_lead_at_low_frequency():
    """With a roll-off T_r the continuous lead is (1 + (tau + T_r) s)/(1 + T_r s);
    at 1 Hz the sampled filter's phase advance is within 2 % of its closed form."""
    h, tau, Tr, f = 1e-3, 0.0113, 0.004, 1.0
    w = 2 * np.pi * f
    n = int(20 / (f * h))
    t = np.arange(n) * h
    x = np.sin(w * t)
    lead = LeadPredictor(tau, h, Tr)
    p = np.array([float(lead(v)) for v in x])
    last = slice(n - int(round(10 / (f * h))), n)
    e = np.exp(-1j * w * t[last])
    phase = np.angle((p[last] @ e) / (x[last] @ e))
    closed = np.arctan(w * (tau + Tr)) - np.arctan(w * Tr)
    assert phase == pytest.approx(closed, rel=0.02)


def test_chain_delay_is_the_mean_delay_of_the_driver():
    """sum T_i = -d(phase)/d(omega) at omega -> 0 of 1/prod(1 + T_i s)."""
    m = load_vehicle().mr_damper
    taus = [m.current_time_constant, m.field_time_constant, 1 / m.eta]
    w = 1e-3
    phase = -sum(np.arctan(w * t) for t in taus)
    assert chain_delay(m) == pytest.approx(-phase / w, rel=1e-6)


def _follow(command, periods=12, f=12.0, c_ref=60e3):
    """MR dampers (the vehicle's, with driver) at a 12 Hz, 0.05 m/s stroke
    speed, asked for a viscous force c_ref v (inside the usable range):
    RMS error of the force on the bogie against the reference, last 6 periods."""
    m = load_vehicle().mr_damper
    h = 1e-3
    d = MRDampers(m, n=2, step=h, command=command)
    n = int(periods / (f * h))
    err, ref = [], []
    for k in range(n):
        v = np.full(2, 0.05 * np.sin(2 * np.pi * f * k * h))
        f_ref = -c_ref * v
        force = d.update(f_ref, v)
        if k >= n // 2:
            # the force returned at sample k answers the reference of sample k
            err.append(force[0] - f_ref[0])
            ref.append(f_ref[0])
    return np.sqrt(np.mean(np.square(err))) / np.sqrt(np.mean(np.square(ref)))


def test_lead_law_follows_a_reference_closer_than_the_inverse():
    """Through the whole chain (driver lags, Bouc-Wen hysteresis): the lead
    law's force follows a 12 Hz viscous reference with a smaller error than
    the plain inverse, which answers it one driver lag late."""
    e_inv, e_lead = _follow("inverse"), _follow("inverse-lead")
    assert e_lead < 0.8 * e_inv


def test_bad_lead_settings_and_law_are_refused(capsys):
    m = load_vehicle().mr_damper
    assert "inverse-lead" in COMMAND_LAWS
    with pytest.raises(SapsInputError, match="lead_horizon"):
        MRDampers(m, 8, 1e-3, command="inverse-lead", lead_horizon=-0.01)
    with pytest.raises(SapsInputError, match="lead_roll_off"):
        LeadPredictor(0.01, 1e-3, float("nan"))
    with pytest.raises(SapsInputError, match="mr_command"):
        MRDampers(m, 8, 1e-3, command="inverse-lag")
    from saps.cli import main
    with pytest.raises(SystemExit) as exc:
        main(["run", "--speed", "230", "--duration", "5", "--controller", "Q2",
              "--dampers", "mr", "--mr-command", "inverse-lag"])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert "--mr-command" in err and "inverse-lead" in err and "clipped" in err


@pytest.mark.parametrize("law", ["inverse", "inverse-lead"])
def test_linear_command_chain_is_the_series_of_its_parts(law):
    """The composite controller of the stability check against the parts
    stepped one after the other: DiscreteLQG.step, the LeadPredictor, and the
    driver lags discretised by scipy (the force held from sample k: the chain output at k, driven by the
    command of k-1)."""
    from saps.control import PAPER_PRESETS, DiscreteLQG, design_lqg
    from saps.mr_damper import linear_command_chain
    p = load_vehicle()
    m = p.mr_damper
    h = 1e-3
    lqg = DiscreteLQG(design_lqg(p, PAPER_PRESETS["Q2"], name="Q2"), h)
    comp = linear_command_chain(lqg.as_linear(), m, law)
    lead = LeadPredictor(chain_delay(m), h) if law == "inverse-lead" else None
    if lead is not None:
        lead(np.zeros(4))                 # the composite starts from uref[-1] = 0
    # the three lags in series, ZOH on the command (scipy), state [current, field, u]
    from scipy.signal import cont2discrete
    t1, t2, t3 = m.current_time_constant, m.field_time_constant, 1 / m.eta
    A = np.array([[-1 / t1, 0, 0], [1 / t2, -1 / t2, 0], [0, 1 / t3, -1 / t3]])
    B = np.array([[1 / t1], [0], [0]])
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(3), np.zeros((3, 1))), h, method="zoh")
    rng = np.random.default_rng(3)
    xc, lags = np.zeros(comp.order), np.zeros((3, 4))
    out_c, out_p = [], []
    for _ in range(200):
        ys, u = rng.standard_normal(7), rng.standard_normal(4) * 1e3
        w = np.concatenate([ys, u])
        out_c.append(comp.Cc @ xc + comp.Dc @ w)
        xc = comp.Ac @ xc + comp.Bc @ w
        out_p.append(lags[-1].copy())
        uref = lqg.step(ys, u)
        cmd = lead(uref) if lead is not None else uref
        lags = Ad @ lags + Bd @ cmd[None, :]
    np.testing.assert_allclose(np.array(out_c), np.array(out_p), rtol=1e-9, atol=1e-9 * 1e3)
