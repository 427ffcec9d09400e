"""Semi-active damper: Eq. 2 (clipped law) and Eq. 3 (lag), against closed forms."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from saps.damper import SemiActiveDampers, clipped_force
from saps.errors import SapsInputError

D_MIN, D_MAX = 5e3, 100e3
finite = st.floats(min_value=-1e5, max_value=1e5, allow_nan=False)
speed = st.floats(min_value=-2.0, max_value=2.0, allow_nan=False)


@settings(max_examples=500, deadline=None)
@given(f_ref=finite, v=speed, d_min=st.floats(0, 5e4), span=st.floats(0, 2e5))
def test_clipped_force_is_always_dissipative_and_in_band(f_ref, v, d_min, span):
    d_max = d_min + span
    if d_max <= 0:
        return
    f = float(clipped_force(f_ref, v, d_min, d_max))
    assert f * v <= 0                                          # only dissipates
    assert d_min * abs(v) * (1 - 1e-12) <= abs(f) <= d_max * abs(v) * (1 + 1e-12)


@settings(max_examples=200, deadline=None)
@given(f_ref=st.lists(finite, min_size=8, max_size=8), v=st.lists(speed, min_size=8, max_size=8),
       steps=st.integers(1, 30))
def test_coefficient_lag_keeps_applied_force_dissipative(f_ref, v, steps):
    d = SemiActiveDampers(n=8, d_min=D_MIN, d_max=D_MAX, time_constant=0.01, step=1e-3,
                          lag="coefficient")
    v = np.array(v)
    for _ in range(steps):
        f = d.update(np.array(f_ref), v)
    assert np.all(f * v <= 0)
    assert np.all(np.abs(f) >= D_MIN * np.abs(v) * (1 - 1e-9))
    assert np.all(np.abs(f) <= D_MAX * np.abs(v) * (1 + 1e-9))


def test_clipped_law_cases_of_eq2():
    v = 0.1
    # force opposing the motion within the band: passed through
    assert clipped_force(-3000.0, v, D_MIN, D_MAX) == pytest.approx(-3000.0)
    # too small: d_min |v|; too large: d_max |v|
    assert clipped_force(-100.0, v, D_MIN, D_MAX) == pytest.approx(-D_MIN * v)
    assert clipped_force(-1e6, v, D_MIN, D_MAX) == pytest.approx(-D_MAX * v)
    # a reference that would add energy gets d_min
    assert clipped_force(+3000.0, v, D_MIN, D_MAX) == pytest.approx(-D_MIN * v)
    assert clipped_force(-3000.0, -v, D_MIN, D_MAX) == pytest.approx(+D_MIN * v)
    assert clipped_force(+3000.0, -v, D_MIN, D_MAX) == pytest.approx(+3000.0)


def test_lag_matches_analytic_step_response():
    """Eq. 3 discretised exactly: F(t) = F_d (1 - exp(-t/T_r)) at every sample,
    for any step h, and the held (mean) value integrates the analytic impulse."""
    Tr, v = 0.01, -0.05           # damper compressing, demand +2 kN on the bogie
    fd = D_MAX * 0.05 * 0.4
    for h in (1e-4, 1e-3, 4e-3):
        d = SemiActiveDampers(n=2, d_min=D_MIN, d_max=D_MAX, time_constant=Tr, step=h)
        impulse, t = 0.0, 0.0
        for _ in range(int(round(0.05 / h))):
            held = d.update(np.full(2, fd), np.full(2, v))
            impulse += held[0] * h
            t += h
            assert d.force[0] == pytest.approx(fd * (1 - np.exp(-t / Tr)), rel=1e-12)
        exact = fd * (t - Tr * (1 - np.exp(-t / Tr)))
        assert impulse == pytest.approx(exact, rel=1e-10)


def test_no_lag_and_sharing():
    d = SemiActiveDampers(n=8, d_min=D_MIN, d_max=D_MAX, time_constant=0.0, step=1e-3)
    ref = d.share_reference([4000.0, -2000.0, 0.0, 1000.0])
    np.testing.assert_allclose(ref, [2000, 2000, -1000, -1000, 0, 0, 500, 500])
    v = np.repeat([-0.1, 0.1, 0.1, -0.1], 2)
    f = d.update(ref, v)
    np.testing.assert_allclose(f, clipped_force(ref, v, D_MIN, D_MAX))
    np.testing.assert_allclose(d.wheelset_forces(), f.reshape(4, 2).sum(axis=1))


@pytest.mark.parametrize("kwargs", [dict(d_min=2e5), dict(time_constant=-1.0),
                                    dict(lag="magic"), dict(n=7)])
def test_bad_damper_settings(kwargs):
    base = dict(n=8, d_min=D_MIN, d_max=D_MAX, time_constant=0.01, step=1e-3)
    with pytest.raises(SapsInputError):
        SemiActiveDampers(**{**base, **kwargs})


@settings(max_examples=200, deadline=None)
@given(refs=st.lists(st.lists(finite, min_size=4, max_size=4), min_size=1, max_size=6),
       speeds=st.lists(st.lists(st.one_of(speed, st.sampled_from([0.0, -0.0])), min_size=8,
                                max_size=8), min_size=6, max_size=6),
       per_wheelset=st.sampled_from([1, 2, 4]), time_constant=st.sampled_from([0.0, 0.01]),
       d_min=st.sampled_from([0.0, D_MIN, D_MAX]))
def test_update_wheelsets_is_the_three_array_methods_bit_for_bit(refs, speeds, per_wheelset,
                                                                 time_constant, d_min):
    """The scalar path (share, Eq. 2, Eq. 3, wheelset sums in one loop) gives
    exactly the numbers of share_reference + update + wheelset_forces, signed
    zeros included, step after step (the lag state carried over)."""
    n = 4 * per_wheelset
    kw = dict(n=n, d_min=d_min, d_max=D_MAX, time_constant=time_constant, step=1e-3,
              per_wheelset=per_wheelset)
    a, b = SemiActiveDampers(**kw), SemiActiveDampers(**kw)
    for k, v8 in enumerate(speeds):
        ref = np.array(refs[k % len(refs)][:4])
        v = np.resize(np.array(v8), n)
        f_a, u_a = a.update_wheelsets(ref, v)
        f_b = b.update(b.share_reference(ref), v)
        u_b = b.wheelset_forces(f_b)
        for x, y in ((f_a, f_b), (u_a, u_b), (a.force, b.force), (np.asarray(a.demand), b.demand)):
            assert x.dtype == y.dtype and x.shape == y.shape
            assert np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y))


def test_update_wheelsets_keeps_numpys_nan_rules():
    """A NaN reference gives the NaN forces of the array code (never a number)."""
    a = SemiActiveDampers(n=8, d_min=D_MIN, d_max=D_MAX, time_constant=0.01, step=1e-3)
    f, u = a.update_wheelsets(np.array([np.nan, 0.0, 0.0, 0.0]), np.full(8, 0.1))
    assert np.isnan(f[:2]).all() and np.isnan(u[0]) and np.isfinite(f[2:]).all()
