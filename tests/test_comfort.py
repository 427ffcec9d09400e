"""Tests of saps.comfort against independent references.

References used (never the module's own earlier output):
* the |W| check table of parameters.md §4.1 (EN 12299 values, 3 digits);
* closed-form results for sines (RMS = A/√2, Parseval, numpy.percentile);
* hand arithmetic for the Sperling sinusoidal form;
* the variance of seeded white noise for the PSD.
"""

import math
import warnings

import numpy as np
import pytest
from scipy import signal

from saps import comfort as cf
from saps.comfort import ShortRecordWarning
from saps.errors import SapsInputError

# parameters.md §4.1, |W| check values
CHECK_F = [0.5, 1, 2, 4, 8, 11.8, 16, 31.5, 80]
CHECK = {
    "Wb": [0.335, 0.391, 0.437, 0.822, 1.056, 1.023, 0.918, 0.531, 0.174],
    "Wd": [0.853, 1.011, 0.890, 0.512, 0.253, 0.171, 0.125, 0.063, 0.021],
    "Wc": [0.843, 0.991, 1.012, 1.024, 0.891, 0.680, 0.512, 0.256, 0.084],
}
TABLE = {name: dict(zip(CHECK_F, vals)) for name, vals in CHECK.items()}


def sine(amplitude, f, fs, duration, phase=0.0):
    t = np.arange(int(round(duration * fs))) / fs
    return amplitude * np.sin(2 * np.pi * f * t + phase)


def fitted_amplitude(y, f, fs, start):
    """Amplitude of the f-Hz component of y[start:], by least squares."""
    t = np.arange(y.size)[start:] / fs
    basis = np.column_stack([np.sin(2 * np.pi * f * t),
                             np.cos(2 * np.pi * f * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, y[start:], rcond=None)
    return math.hypot(coef[0], coef[1])


# ---------------------------------------------------------------------------
# weightings
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["Wb", "Wd", "Wc"])
def test_analogue_response_matches_check_table(name):
    got = np.abs(cf.weighting_response(name, np.array(CHECK_F)))
    ref = np.array(CHECK[name])
    # table has 3 decimals: allow half a unit of the last digit (+ margin)
    # or 0.5 %, whichever is larger
    tol = np.maximum(0.005 * ref, 0.0006)
    assert np.all(np.abs(got - ref) <= tol), (got, ref)


def test_wb_plateau_and_low_frequency_gain():
    # 0.4 at low frequency (below the 0.4 Hz high-pass it falls), 1.024 above
    # 4 Hz where the step filter is flat: compare with the block formulas'
    # asymptote K·(f6/f5)² evaluated in the middle of the plateau region.
    assert abs(cf.weighting_response("Wb", 6.0)) == pytest.approx(
        0.4 * (4.0 / 2.5) ** 2, rel=0.05)


def test_weighting_name_is_checked():
    with pytest.raises(SapsInputError, match="Wb, Wd, Wc, Wp"):
        cf.weighting_response("wb", 1.0)
    with pytest.raises(SapsInputError, match="Wb, Wd, Wc, Wp"):
        cf.weighting_sos("Wk", 1000.0)


@pytest.mark.parametrize("fs", [500.0, 1000.0, 2000.0])
@pytest.mark.parametrize("name", ["Wb", "Wd", "Wc"])
def test_digital_filter_steady_sine_matches_check_table(name, fs):
    start = int(8.0 * fs)              # the 0.4 Hz high-pass has decayed
    for f in CHECK_F:
        x = sine(1.0, f, fs, 14.0)
        y = cf.apply_weighting(x, fs, name)
        ratio = fitted_amplitude(y, f, fs, start)
        assert ratio == pytest.approx(TABLE[name][f], rel=0.01), (f, ratio)


@pytest.mark.parametrize("fs", [200.0, 250.0, 300.0, 500.0, 1000.0, 2000.0,
                                4000.0])
@pytest.mark.parametrize("name", ["Wb", "Wd", "Wc", "Wp"])
def test_digital_magnitude_within_1_percent_up_to_80hz(name, fs):
    f = np.geomspace(0.1, 80.0, 400)
    _, h = signal.sosfreqz(cf.weighting_sos(name, fs), worN=f, fs=fs)
    err = np.abs(h) / np.abs(cf.weighting_response(name, f)) - 1.0
    assert np.max(np.abs(err)) < 0.01


def test_low_sampling_rate_rule():
    # 100 Hz: accurate to 0.4·fs = 40 Hz
    fs = 100.0
    f = np.geomspace(0.1, 40.0, 200)
    _, h = signal.sosfreqz(cf.weighting_sos("Wb", fs), worN=f, fs=fs)
    assert np.max(np.abs(np.abs(h) / np.abs(cf.weighting_response("Wb", f))
                         - 1)) < 0.01
    with pytest.raises(SapsInputError, match="40"):
        cf.weighting_sos("Wb", 30.0)
    with pytest.raises(SapsInputError):
        cf.weighting_sos("Wb", -1.0)


def test_apply_weighting_is_causal_and_keeps_length():
    fs = 500.0
    x = np.zeros(2000)
    x[1000] = 1.0
    y = cf.apply_weighting(x, fs, "Wb")
    assert y.shape == x.shape
    assert np.all(y[:1000] == 0.0)
    assert np.max(np.abs(y[1000:])) > 0.0


def test_apply_weighting_constant_offset_gives_no_transient():
    # the 0.4 Hz high-pass blocks DC; a gravity offset must not ring
    fs = 500.0
    x = np.full(5000, 9.81) + sine(0.1, 8.0, fs, 10.0)
    y = cf.apply_weighting(x, fs, "Wb")
    assert np.max(np.abs(y)) < 0.1 * 1.1


def test_continuous_comfort_of_a_sine():
    fs, amp, f = 500.0, 2.0, 4.0
    x = sine(amp, f, fs, 12.0)
    t, cc = cf.continuous_comfort(x, fs, "Wb")
    n = int(5.0 * fs)
    assert t.size == cc.size == x.size - n + 1
    assert t[0] == pytest.approx((n - 1) / fs)
    assert t[-1] == pytest.approx((x.size - 1) / fs)
    assert cc[-1] == pytest.approx(TABLE["Wb"][4] * amp / math.sqrt(2),
                                   rel=0.01)


# ---------------------------------------------------------------------------
# 5 s RMS, N_MVz, N_MV
# ---------------------------------------------------------------------------

AMPS = [1.0, 0.6, 0.8, 1.2, 0.7, 0.9, 2.0, 1.1, 0.5, 1.0, 0.8, 1.3]


def stepped_sine(amps, f, fs, window=5.0):
    # f·window is an integer, so every window starts at a zero crossing
    return np.concatenate([sine(a, f, fs, window) for a in amps])


def test_window_rms_of_stepped_sine_is_exact():
    fs = 500.0
    x = stepped_sine(AMPS, 8.0, fs)
    x = np.concatenate([x, np.ones(100)])          # partial window: ignored
    r = cf.window_rms(x, fs)
    assert r.shape == (len(AMPS),)
    np.testing.assert_allclose(r, np.array(AMPS) / math.sqrt(2), rtol=1e-9)


def test_nmvz_of_8hz_sine():
    fs, amp = 500.0, 0.8
    with pytest.warns(ShortRecordWarning, match="12"):
        value = cf.nmvz(sine(amp, 8.0, fs, 60.0), fs)
    assert value == pytest.approx(6 * amp / math.sqrt(2) * 1.056, rel=0.01)


def test_nmvz_uses_95th_percentile_of_window_rms():
    fs = 500.0
    x = stepped_sine(AMPS, 8.0, fs)
    rms_w = TABLE["Wb"][8] * np.array(AMPS) / math.sqrt(2)
    expected = 6 * np.percentile(rms_w, 95)
    # the percentile is well away from the maximum, so the test tells them apart
    assert expected < 0.9 * 6 * rms_w.max()
    with pytest.warns(ShortRecordWarning):
        value = cf.nmvz(x, fs)
    assert value == pytest.approx(expected, rel=0.01)


def test_nmv_three_axes():
    fs = 500.0
    ax = sine(0.3, 1.0, fs, 30.0)
    ay = sine(0.5, 2.0, fs, 30.0)
    az = sine(0.8, 8.0, fs, 30.0)
    expected = 6 * math.sqrt((0.3 / math.sqrt(2) * TABLE["Wd"][1]) ** 2
                             + (0.5 / math.sqrt(2) * TABLE["Wd"][2]) ** 2
                             + (0.8 / math.sqrt(2) * TABLE["Wb"][8]) ** 2)
    with pytest.warns(ShortRecordWarning):
        value = cf.nmv(ax, ay, az, fs)
    assert value == pytest.approx(expected, rel=0.01)
    with pytest.raises(SapsInputError, match="same length"):
        cf.nmv(ax, ay[:-10], az, fs)


def test_record_shorter_than_5s_is_an_error():
    fs = 200.0
    x = sine(1.0, 8.0, fs, 4.5)
    for call in (lambda: cf.nmvz(x, fs), lambda: cf.window_rms(x, fs),
                 lambda: cf.nmv(x, x, x, fs), lambda: cf.evaluate(x, fs),
                 lambda: cf.continuous_comfort(x, fs)):
        with pytest.raises(SapsInputError) as exc:
            call()
        assert "4.5 s" in str(exc.value)
        assert "at least 5 s" in str(exc.value)


def test_short_record_warning_text_and_no_warning_for_5_min():
    fs = 200.0
    with pytest.warns(ShortRecordWarning,
                      match=r"only 6 consecutive 5 s windows.*5 min.*60"):
        cf.nmvz(sine(1.0, 8.0, fs, 30.0), fs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cf.nmvz(sine(1.0, 8.0, fs, 300.0), fs)


# ---------------------------------------------------------------------------
# Sperling
# ---------------------------------------------------------------------------

def test_sperling_sine_hand_values():
    # a = 1 m/s² = 100 cm/s², f = 4 Hz, vertical F = 0.325·f²
    assert cf.sperling_wz_sine(1.0, 4.0) == pytest.approx(
        0.896 * (100**3 * 0.325 * 16 / 4) ** 0.1, rel=1e-12)
    # = 3.662 (0.896 · 1.3e6^0.1)
    assert cf.sperling_wz_sine(1.0, 4.0) == pytest.approx(3.662, abs=1e-3)
    # vertical 10 Hz: F = 400/f²
    assert cf.sperling_wz_sine(0.5, 10.0) == pytest.approx(
        0.896 * (50**3 * 400 / 100 / 10) ** 0.1, rel=1e-12)
    # vertical 25 Hz: F = 1
    assert cf.sperling_wz_sine(0.5, 25.0) == pytest.approx(
        0.896 * (50**3 / 25) ** 0.1, rel=1e-12)
    # lateral 3 Hz: F = 0.8 f²; lateral 10 Hz: F = 650/f²
    assert cf.sperling_wz_sine(0.5, 3.0, "lateral") == pytest.approx(
        0.896 * (50**3 * 0.8 * 9 / 3) ** 0.1, rel=1e-12)
    assert cf.sperling_wz_sine(0.5, 10.0, "lateral") == pytest.approx(
        0.896 * (50**3 * 6.5 / 10) ** 0.1, rel=1e-12)
    # several sines: (Σ Wz_i^10)^(1/10)
    w1 = 0.896 * (100**3 * 0.325 * 16 / 4) ** 0.1
    w2 = 0.896 * (50**3 * 4.0 / 10) ** 0.1
    assert cf.sperling_wz_sine([1.0, 0.5], [4.0, 10.0]) == pytest.approx(
        (w1**10 + w2**10) ** 0.1, rel=1e-12)


def test_sperling_sine_input_checks():
    with pytest.raises(SapsInputError, match="0.5 Hz"):
        cf.sperling_wz_sine(1.0, 0.2)
    with pytest.raises(SapsInputError, match="vertical, lateral"):
        cf.sperling_wz_sine(1.0, 4.0, "z")
    with pytest.raises(SapsInputError):
        cf.sperling_wz_sine(-1.0, 4.0)


# The piecewise F(f) table and the smooth B_z differ most at the 5.9 Hz
# corner of the table: 2.2 % at 6 Hz (2.5 % at 5.9 Hz) -- documented.
@pytest.mark.parametrize("f,tol", [(2.0, 0.02), (3.0, 0.02), (4.0, 0.02),
                                   (5.0, 0.02), (6.0, 0.025), (7.0, 0.02),
                                   (8.0, 0.02)])
def test_sperling_spectral_form_reproduces_sinusoidal_form(f, tol):
    fs, amp = 500.0, 0.7
    wz = cf.sperling_wz(sine(amp, f, fs, 64.0), fs)
    ref = 0.896 * ((100 * amp) ** 3 * (0.325 * f**2 if f < 5.9
                                       else 400 / f**2) / f) ** 0.1
    # without the factor 2 the spectral form would be 2^0.15 = 11 % low
    assert wz == pytest.approx(ref, rel=tol)


@pytest.mark.parametrize("f", [3.0, 8.0])
def test_sperling_spectral_lateral(f):
    fs, amp = 500.0, 0.4
    wz = cf.sperling_wz(sine(amp, f, fs, 64.0), fs, direction="lateral")
    ref = 0.896 * ((100 * amp) ** 3 * (0.8 * f**2 if f < 5.4
                                       else 650 / f**2) / f) ** 0.1
    assert wz == pytest.approx(ref, rel=0.035)


# ---------------------------------------------------------------------------
# band RMS and PSD
# ---------------------------------------------------------------------------

def test_band_rms_separates_two_sines():
    fs = 500.0
    x = sine(0.7, 5.0, fs, 10.0) + sine(0.3, 12.0, fs, 10.0, phase=0.4) + 2.0
    out = cf.band_rms(x, fs)
    assert list(out) == ["1-8", "8-16"]
    assert out["1-8"] == pytest.approx(0.7 / math.sqrt(2), rel=1e-9)
    assert out["8-16"] == pytest.approx(0.3 / math.sqrt(2), rel=1e-9)
    # whole band 0..fs/2 = standard deviation (mean removed); key format :g
    out = cf.band_rms(x, fs, bands=((0.5, 1.5), (0, 250)))
    assert out["0.5-1.5"] == pytest.approx(0.0, abs=1e-12)
    assert out["0-250"] == pytest.approx(np.std(x), rel=1e-9)


@pytest.mark.parametrize("bands", [((-1.0, 8.0),), ((8.0, 8.0),),
                                   ((10.0, 5.0),), ((1.0, 300.0),),
                                   ((1.0, 2.0, 3.0),), "ab", (),
                                   ((1.0, float("nan")),)])
def test_band_rms_rejects_bad_bands(bands):
    with pytest.raises(SapsInputError):
        cf.band_rms(np.ones(1000), 500.0, bands=bands)


def test_psd_of_white_noise_integrates_to_variance():
    rng = np.random.default_rng(12299)
    sigma, fs = 0.3, 500.0
    x = rng.normal(0.0, sigma, int(120 * fs))
    f, s = cf.psd(x, fs)
    assert f[0] == 0.0 and f[-1] == pytest.approx(fs / 2)
    assert f[1] - f[0] == pytest.approx(cf.PSD_RESOLUTION)
    assert np.trapezoid(s, f) == pytest.approx(sigma**2, rel=0.05)


def test_psd_peak_and_resolution_options():
    fs = 400.0
    x = sine(1.0, 7.0, fs, 40.0)
    f, s = cf.psd(x, fs)
    assert f[np.argmax(s)] == pytest.approx(7.0, abs=cf.PSD_RESOLUTION)
    f, s = cf.psd(x, fs, resolution=0.5)
    assert f[1] - f[0] == pytest.approx(0.5)
    f, s = cf.psd(x, fs, nperseg=800)
    assert f[1] - f[0] == pytest.approx(0.5)
    # record shorter than one default segment: one segment of N samples
    f, s = cf.psd(x[:1000], fs)
    assert f[1] - f[0] == pytest.approx(fs / 1000)
    with pytest.raises(SapsInputError):
        cf.psd(x, fs, resolution=0.5, nperseg=800)
    with pytest.raises(SapsInputError):
        cf.psd(x, fs, nperseg=x.size + 1)
    with pytest.raises(SapsInputError):
        cf.psd(x, fs, resolution=-1.0)


def test_evaluate_summary():
    fs, amp = 500.0, 0.8
    x = sine(amp, 8.0, fs, 60.0)
    with pytest.warns(ShortRecordWarning):
        res = cf.evaluate(x, fs)
    assert set(res) == {"nmvz", "rms", "wz", "band_rms", "n_windows"}
    assert res["n_windows"] == 12
    assert res["rms"] == pytest.approx(amp / math.sqrt(2), rel=1e-9)
    assert res["nmvz"] == pytest.approx(6 * amp / math.sqrt(2) * 1.056,
                                        rel=0.01)
    assert res["band_rms"]["8-16"] == pytest.approx(amp / math.sqrt(2),
                                                    rel=1e-9)
    assert res["band_rms"]["1-8"] == pytest.approx(0.0, abs=1e-9)
    assert res["wz"] == pytest.approx(
        0.896 * ((100 * amp) ** 3 * (400 / 64) / 8) ** 0.1, rel=0.02)


def test_signal_checks():
    with pytest.raises(SapsInputError, match="non-finite"):
        cf.apply_weighting(np.array([0.0, np.nan, 1.0]), 500.0)
    with pytest.raises(SapsInputError):
        cf.apply_weighting(np.zeros((3, 3)), 500.0)
    with pytest.raises(SapsInputError):
        cf.apply_weighting([], 500.0)


# ---------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------

def write(tmp_path, text, name="acc.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def csv_text(fs, columns, header=None, nrows=None):
    names = ["time"] + list(columns)
    n = len(next(iter(columns.values()))) if nrows is None else nrows
    lines = [",".join(header or names)]
    for i in range(n):
        cells = [f"{i / fs:.6f}"] + [repr(float(c[i])) for c in columns.values()]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def assert_error(path, match_parts):
    with pytest.raises(SapsInputError) as exc:
        cf.read_acceleration_csv(path)
    msg = str(exc.value)
    assert str(path) in msg
    for part in match_parts:
        assert part in msg, (part, msg)
    return msg


def test_csv_missing_file(tmp_path):
    assert_error(tmp_path / "nope.csv", ["not found"])


def test_csv_empty_file(tmp_path):
    assert_error(write(tmp_path, ""), ["empty"])
    assert_error(write(tmp_path, "\n\n", "blank.csv"), ["empty"])


def test_csv_missing_time_column(tmp_path):
    p = write(tmp_path, "x,az\n0,1\n1,2\n")
    assert_error(p, ["no time column", "'time'", "'t'", "'time_s'"])


def test_csv_non_numeric_cell(tmp_path):
    p = write(tmp_path, "time,az,ay\n0,0.1,0.2\n0.01,0.1,0.2\n0.02,abc,0.2\n")
    assert_error(p, ["'az'", "line 4", "abc", "not a number"])


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf", "NaN"])
def test_csv_non_finite_value(tmp_path, bad):
    p = write(tmp_path, f"t,az\n0,0.1\n0.01,{bad}\n0.02,0.1\n")
    assert_error(p, ["'az'", "line 3", "NaN/inf", bad])


def test_csv_non_uniform_time_step(tmp_path):
    rows = [f"{t:.4f},0.0" for t in (0.0, 0.01, 0.02, 0.03, 0.045, 0.055)]
    p = write(tmp_path, "time_s,az\n" + "\n".join(rows) + "\n")
    assert_error(p, ["'time_s'", "line 6", "non-uniform", "dt = 0.01 s",
                     "0.015"])


def test_csv_non_increasing_time(tmp_path):
    p = write(tmp_path, "time,az\n0,0\n0.01,0\n0.01,0\n0.03,0\n")
    assert_error(p, ["'time'", "line 4", "not greater"])
    p = write(tmp_path, "time,az\n0,0\n0.01,0\n0.005,0\n", "back.csv")
    assert_error(p, ["line 4", "not greater"])


def test_csv_too_few_rows_and_bad_shapes(tmp_path):
    assert_error(write(tmp_path, "time,az\n0,1\n"), ["at least 2 data rows"])
    assert_error(write(tmp_path, "time,az\n", "hdr.csv"),
                 ["at least 2 data rows"])
    assert_error(write(tmp_path, "time\n0\n0.1\n", "only_t.csv"),
                 ["no acceleration column"])
    assert_error(write(tmp_path, "time,az\n0,1\n0.1,2,3\n", "cells.csv"),
                 ["line 3", "3 cells"])
    assert_error(write(tmp_path, "time,az,az\n0,1,1\n0.1,2,2\n", "dup.csv"),
                 ["'az'", "twice"])


def test_csv_round_trip(tmp_path):
    fs = 200.0
    az = sine(0.5, 8.0, fs, 2.0)
    ay = sine(0.2, 3.0, fs, 2.0)
    p = write(tmp_path, "# exported by a test\n" + csv_text(fs, {"az": az,
                                                                 "ay": ay}))
    got_fs, cols = cf.read_acceleration_csv(p)
    assert got_fs == pytest.approx(fs, rel=1e-9)
    assert list(cols) == ["az", "ay"]
    np.testing.assert_array_equal(cols["az"], az)
    np.testing.assert_array_equal(cols["ay"], ay)


def test_comfort_of_csv(tmp_path):
    fs = 200.0
    az = sine(0.8, 8.0, fs, 20.0)
    ay = sine(0.4, 12.0, fs, 20.0)
    p = write(tmp_path, csv_text(fs, {"az": az, "ay": ay}))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = cf.comfort_of_csv(p)
    short = [w for w in caught if issubclass(w.category, ShortRecordWarning)]
    assert len(short) == 1 and "4 consecutive" in str(short[0].message)
    assert res["fs_hz"] == pytest.approx(fs)
    assert res["duration_s"] == pytest.approx(20.0)
    assert res["n_windows"] == 4
    assert set(res["columns"]) == {"az", "ay"}
    col = res["columns"]["az"]
    assert set(col) == {"nmvz", "rms", "wz", "band_rms"}
    assert col["nmvz"] == pytest.approx(6 * 0.8 / math.sqrt(2) * 1.056,
                                        rel=0.01)
    assert col["rms"] == pytest.approx(0.8 / math.sqrt(2), rel=1e-6)
    assert res["columns"]["ay"]["band_rms"]["8-16"] == pytest.approx(
        0.4 / math.sqrt(2), rel=1e-6)
    # a file shorter than 5 s: error that names the file
    p2 = write(tmp_path, csv_text(fs, {"az": az[:600]}), "short.csv")
    with pytest.raises(SapsInputError) as exc:
        cf.comfort_of_csv(p2)
    assert str(p2) in str(exc.value) and "at least 5 s" in str(exc.value)


def test_comfort_of_csv_low_sampling_rate(tmp_path):
    fs = 20.0
    p = write(tmp_path, csv_text(fs, {"az": sine(0.5, 2.0, fs, 10.0)}))
    with pytest.raises(SapsInputError) as exc:
        cf.comfort_of_csv(p)
    assert str(p) in str(exc.value) and "20 Hz" in str(exc.value)


def test_csv_rounded_times_are_uniform_but_dropped_sample_is_not(tmp_path):
    """Times written with 6 decimals at 300 Hz (step not a short decimal) are a
    uniform record; one dropped sample (a 2*dt step) is not."""
    t = np.arange(3000) / 300.0
    rows = "\n".join(f"{x:.6f},{np.sin(2 * np.pi * 4 * x):.6f}" for x in t)
    p = write(tmp_path, "time_s,az\n" + rows + "\n")
    fs, cols = cf.read_acceleration_csv(p)
    assert fs == pytest.approx(300.0, rel=1e-6) and list(cols) == ["az"]
    rows = "\n".join(f"{x:.6f},0.0" for i, x in enumerate(t) if i != 1500)
    p = write(tmp_path, "time_s,az\n" + rows + "\n", name="dropped.csv")
    with pytest.raises(SapsInputError, match="non-uniform"):
        cf.read_acceleration_csv(p)
