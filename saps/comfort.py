"""Ride comfort: EN 12299 weightings and indices, Sperling Wz, band RMS, PSD.

All quantities are SI: accelerations in m/s², frequencies in Hz, times in s
(the Sperling index internally uses cm/s², as its definition requires).
The definitions follow ``/work/shared/reference/parameters.md`` §4.

Contents
--------
* EN 12299 frequency weightings Wb, Wd, Wc, Wp: analogue response
  (:func:`weighting_response`), a digital filter that matches its magnitude
  (:func:`weighting_sos`) and causal filtering (:func:`apply_weighting`).
* Comfort indices: continuous comfort C_c(t) (:func:`continuous_comfort`),
  5 s RMS values (:func:`window_rms`), the mean comfort N_MV
  (:func:`nmv`) and the vertical partial index N_MVz (:func:`nmvz`).
* Sperling ride index Wz, spectral form (:func:`sperling_wz`) and sinusoidal
  form (:func:`sperling_wz_sine`).
* Ideal band-pass RMS (:func:`band_rms`) and a Welch PSD (:func:`psd`).
* :func:`evaluate` (all of the above for one signal) and the CSV reader used
  by ``saps comfort FILE.csv`` (:func:`read_acceleration_csv`,
  :func:`comfort_of_csv`).

Digital weighting filters
-------------------------
The EN 12299 filters are defined in the Laplace domain.  A plain bilinear
transform (as in comfpy / PyRidy) compresses the frequency axis near the
Nyquist frequency: at fs = 500 Hz it is several per cent off at 80 Hz, and
pre-warping cannot help, because the filter has corners from 0.4 Hz to 100 Hz
that cannot all be pre-warped at once.  Oversampling would work but its
interpolation filters are not causal.  This module therefore designs the
digital filter at the requested fs ("magnitude-matched" design):

1. every analogue pole and finite zero s_i is mapped exactly, z_i = exp(s_i/fs)
   (matched z-transform); this places all resonances at the right frequency;
2. the remaining magnitude error R(f) = |W(j2πf)| / |H_mz(e^{j2πf/fs})|, which
   comes from the analogue zeros at infinity, is smooth; |R|² is fitted by
   weighted least squares (relative error) with a cosine polynomial of degree
   4, P(ω) = c0 + 2 Σ_k c_k cos(kω), over 0 … min(100 Hz, 0.9·fs/2), with a
   small weight up to fs/2;
3. P is factorised into a minimum-phase FIR correction C(z), |C|² = P, whose
   four zeros are added to the filter;
4. a one-sample delay is appended: without it the digital filter leads the
   analogue one by about one sample (W has three more poles than zeros).

The result is causal and stable (analogue poles mapped inside the unit
circle).  Measured error against the analogue W up to 80 Hz: magnitude
0.40 % at fs = 200 Hz, 0.32 % at 250 Hz, ≤ 0.04 % for fs ≥ 500 Hz; phase
within 2° for fs ≥ 400 Hz (23° at 80 Hz for fs = 200 Hz).  EN 12299's
indices are RMS values, so only the magnitude matters for them.

Sampling-rate rule: for fs ≥ 200 Hz the filters match |W| within 1 % up to
80 Hz.  For 40 Hz ≤ fs < 200 Hz they still work and match within 1 % up to
0.4·fs only (the band above 0.4·fs is simply not measured).  fs < 40 Hz
(Nyquist below 20 Hz, i.e. not even the 0.5–16 Hz core of Wb) raises
:class:`~saps.errors.SapsInputError`.
"""

from __future__ import annotations

import csv
import functools
import math
import os
import warnings

import numpy as np
from scipy import signal
from scipy.integrate import trapezoid

from saps.errors import SapsInputError
from saps.validate import finite_result, positive

__all__ = [
    "ShortRecordWarning", "WEIGHTINGS", "MIN_FS", "ACCURATE_FS",
    "COMFORT_WINDOW", "EN_PERIOD_WINDOWS", "PSD_RESOLUTION", "DEFAULT_BANDS",
    "TIME_COLUMNS", "weighting_response", "weighting_sos", "apply_weighting",
    "continuous_comfort", "window_rms", "nmvz", "nmv", "sperling_weighting",
    "sperling_wz", "sperling_wz_sine", "band_rms", "psd", "evaluate",
    "read_acceleration_csv", "comfort_of_csv",
]

#: Names of the EN 12299 weightings that :func:`weighting_response` knows.
WEIGHTINGS = ("Wb", "Wd", "Wc", "Wp")
#: Lowest sampling rate accepted by the digital weighting filters [Hz].
MIN_FS = 40.0
#: From this sampling rate on, |W| is matched within 1 % up to 80 Hz [Hz].
ACCURATE_FS = 200.0
#: EN 12299 averaging time for C_c and the N_MV 5 s RMS values [s].
COMFORT_WINDOW = 5.0
#: Number of 5 s windows in the EN 12299 evaluation period of 5 min.
EN_PERIOD_WINDOWS = 60
#: Default frequency resolution of :func:`psd` [Hz].
PSD_RESOLUTION = 0.125
#: Default bands of :func:`band_rms` [Hz].
DEFAULT_BANDS = ((1.0, 8.0), (8.0, 16.0))
#: Accepted names of the time column of a CSV file (case-insensitive).
TIME_COLUMNS = ("time", "t", "time_s")

_Q = 1.0 / math.sqrt(2.0)
# f1, Q1, f2, Q2, f3, f4, Q4, f5, Q5, f6, Q6, K  (parameters.md §4.1)
_PARAMS = {
    "Wb": (0.4, _Q, 100.0, _Q, 16.0, 16.0, 0.63, 2.5, 0.8, 4.0, 0.8, 0.4),
    "Wd": (0.4, _Q, 100.0, _Q, 2.0, 2.0, 0.63, None, None, None, None, 1.0),
    "Wc": (0.4, _Q, 100.0, _Q, 8.0, 8.0, 0.63, None, None, None, None, 1.0),
    "Wp": (None, None, 100.0, _Q, 2.0, 2.0, 0.63, None, None, None, None, 1.0),
}
_CORRECTION_ORDER = 4     # degree of the FIR magnitude correction
_FIT_TOP = 100.0          # upper end of the full-weight fit band [Hz]
_OUT_WEIGHT = 1e-2        # weight of the fit between _FIT_TOP and fs/2
_DT_RTOL = 1e-3           # CSV: allowed relative deviation of a time step
#   (catches dropped or repeated samples and clock jumps, but accepts times
#   written with ~6 significant digits, as loggers and spreadsheets do)


class ShortRecordWarning(UserWarning):
    """The record is shorter than the EN 12299 evaluation period (5 min).

    N_MV / N_MVz are then computed from the available 5 s windows only; the
    warning text says how many.
    """


# ---------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------

def _check_name(name):
    if name not in _PARAMS:
        raise SapsInputError("unknown frequency weighting", key="name",
                             value=name, allowed=", ".join(WEIGHTINGS))
    return name


def _check_fs(fs, minimum=None):
    fs = positive("fs", fs, "Hz")
    if minimum is not None and fs < minimum:
        raise SapsInputError(
            f"sampling rate {fs:g} Hz is too low for the EN 12299 weighting "
            f"filters (Nyquist {fs / 2:g} Hz)", key="fs", value=fs,
            allowed=f">= {minimum:g} Hz (>= {ACCURATE_FS:g} Hz for 1 % "
                    "accuracy up to 80 Hz)")
    return fs


def _check_signal(a, key="a"):
    try:
        x = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise SapsInputError("signal is not numeric", key=key,
                             allowed="1-D array of floats") from None
    if x.ndim != 1 or x.size == 0:
        raise SapsInputError(f"signal must be a non-empty 1-D array, got "
                             f"shape {x.shape}", key=key,
                             allowed="1-D array of floats")
    if not np.all(np.isfinite(x)):
        i = int(np.flatnonzero(~np.isfinite(x))[0])
        raise SapsInputError(f"signal has a non-finite value at index {i}",
                             key=key, value=float(x[i]),
                             allowed="finite numbers")
    return x


def _window_samples(window, fs):
    window = positive("window", window, "s")
    n = int(round(window * fs))
    if n < 1:
        raise SapsInputError("window is shorter than one sample",
                             key="window", value=window,
                             allowed=f">= {1.0 / fs:g} s")
    return n


def _check_length(x, n, fs, window, key="a"):
    if x.size < n:
        raise SapsInputError(
            f"record is {x.size / fs:.4g} s long ({x.size} samples); at least "
            f"{window:g} s ({n} samples, one window) is required", key=key,
            value=x.size / fs, allowed=f">= {window:g} s")


# ---------------------------------------------------------------------------
# EN 12299 weightings
# ---------------------------------------------------------------------------

def weighting_response(name, f):
    r"""Complex analogue frequency response W(j2πf) of an EN 12299 weighting.

    .. math::

        W(s) = H_a(s)\,H_l(s)\,H_t(s)\,H_s(s), \qquad s = j2\pi f,
        \; \omega_i = 2\pi f_i

        H_a = \frac{s^2}{s^2 + \omega_1 s/Q_1 + \omega_1^2}, \quad
        H_l = \frac{\omega_2^2}{s^2 + \omega_2 s/Q_2 + \omega_2^2}, \quad
        H_t = \frac{1 + s/\omega_3}{1 + s/(Q_4\omega_4) + s^2/\omega_4^2}

        H_s = K\,\frac{1 + s/(Q_5\omega_5) + s^2/\omega_5^2}
                      {1 + s/(Q_6\omega_6) + s^2/\omega_6^2}

    ========  ===  =====  ===  =====  ==  ==  ====  ===  ===  ===  ===  ===
    name      f1   Q1     f2   Q2     f3  f4  Q4    f5   Q5   f6   Q6   K
    ========  ===  =====  ===  =====  ==  ==  ====  ===  ===  ===  ===  ===
    Wb        0.4  1/√2   100  1/√2   16  16  0.63  2.5  0.8  4.0  0.8  0.4
    Wd        0.4  1/√2   100  1/√2   2   2   0.63  –    –    –    –    1
    Wc        0.4  1/√2   100  1/√2   8   8   0.63  –    –    –    –    1
    Wp        –    –      100  1/√2   2   2   0.63  –    –    –    –    1
    ========  ===  =====  ===  =====  ==  ==  ====  ===  ===  ===  ===  ===

    ("–": block absent, H = 1.)  With K = 0.4, |Wb| is 0.4 at low frequency
    and 0.4·(4/2.5)² = 1.024 above 4 Hz.

    Parameters
    ----------
    name : {"Wb", "Wd", "Wc", "Wp"}
        Weighting (case-sensitive): Wb vertical, Wd lateral/longitudinal,
        Wc seat back, Wp the EN 12299 P-filter.
    f : float or array_like
        Frequency [Hz], >= 0.

    Returns
    -------
    complex or numpy.ndarray
        W(j2πf), same shape as `f`.

    Raises
    ------
    SapsInputError
        Unknown `name` (the message lists the allowed names) or a negative /
        non-finite frequency.
    """
    _check_name(name)
    f_arr = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(f_arr)) or np.any(f_arr < 0):
        raise SapsInputError("frequencies must be finite and >= 0", key="f",
                             allowed=">= 0 Hz")
    f1, q1, f2, q2, f3, f4, q4, f5, q5, f6, q6, k = _PARAMS[name]
    s = 2j * np.pi * f_arr
    w = lambda fi: 2.0 * np.pi * fi  # noqa: E731
    h = np.ones_like(s)
    if f1 is not None:
        h = h * s**2 / (s**2 + w(f1) * s / q1 + w(f1)**2)
    h = h * w(f2)**2 / (s**2 + w(f2) * s / q2 + w(f2)**2)
    h = h * (1 + s / w(f3)) / (1 + s / (q4 * w(f4)) + s**2 / w(f4)**2)
    if f5 is not None:
        h = h * ((1 + s / (q5 * w(f5)) + s**2 / w(f5)**2)
                 / (1 + s / (q6 * w(f6)) + s**2 / w(f6)**2))
    h = k * h
    return h[()] if h.ndim == 0 else h


def _analogue_zeros_poles(name):
    """Finite zeros and poles (rad/s) of the analogue weighting."""
    f1, q1, f2, q2, f3, f4, q4, f5, q5, f6, q6, _k = _PARAMS[name]
    w = lambda fi: 2.0 * np.pi * fi  # noqa: E731
    zeros, poles = [], []
    if f1 is not None:
        zeros += [0.0, 0.0]
        poles += list(np.roots([1.0, w(f1) / q1, w(f1)**2]))
    poles += list(np.roots([1.0, w(f2) / q2, w(f2)**2]))
    zeros += [-w(f3)]
    poles += list(np.roots([1.0, w(f4) / q4, w(f4)**2]))
    if f5 is not None:
        zeros += list(np.roots([1.0, w(f5) / q5, w(f5)**2]))
        poles += list(np.roots([1.0, w(f6) / q6, w(f6)**2]))
    return np.asarray(zeros, dtype=complex), np.asarray(poles, dtype=complex)


@functools.lru_cache(maxsize=64)
def _design_sos(name, fs):
    s_zeros, s_poles = _analogue_zeros_poles(name)
    zd = np.exp(s_zeros / fs)
    pd = np.exp(s_poles / fs)
    nyq = fs / 2.0
    top = min(_FIT_TOP, 0.9 * nyq)
    f_in = np.unique(np.concatenate([np.geomspace(0.02, top, 400),
                                     np.linspace(top / 400, top, 400)]))
    f_out = np.linspace(top, nyq, 201)[1:]
    f = np.concatenate([f_in, f_out])
    wt = np.concatenate([np.ones(f_in.size), np.full(f_out.size, _OUT_WEIGHT)])
    om = 2.0 * np.pi * f / fs
    _, h_mz = signal.freqz_zpk(zd, pd, 1.0, worN=om)
    target = np.abs(weighting_response(name, f) / h_mz) ** 2     # |R|²
    m = _CORRECTION_ORDER
    basis = np.cos(np.outer(om, np.arange(m + 1)))
    basis[:, 1:] *= 2.0
    rw = np.sqrt(wt) / target                       # relative error weights
    c, *_ = np.linalg.lstsq(basis * rw[:, None], target * rw, rcond=None)
    # P(ω) must be > 0 on the whole unit circle for the spectral factorisation
    om_chk = np.linspace(0.0, np.pi, 4097)
    p_chk = np.cos(np.outer(om_chk, np.arange(m + 1))) @ (c * np.r_[1, 2 * np.ones(m)])
    if not np.all(p_chk > 0):   # pragma: no cover - never seen for fs >= MIN_FS
        raise RuntimeError(f"{name} filter design failed at fs = {fs:g} Hz")
    roots = np.roots(np.concatenate([c[::-1], c[1:]]))
    roots = roots[np.argsort(np.abs(roots))][:m]
    if np.any(np.abs(roots) >= 1.0):  # pragma: no cover
        raise RuntimeError(f"{name} filter design failed at fs = {fs:g} Hz")
    gain = math.sqrt(p_chk[0]) / abs(np.prod(1.0 - roots))
    sos = signal.zpk2sos(np.concatenate([zd, roots]), pd, gain)
    # The design above has b0 != 0 and leads the analogue filter by about one
    # sample (the analogue W has 3 more poles than zeros); a one-sample delay
    # section brings the phase close to the analogue phase.
    return np.vstack([sos, [0.0, 1.0, 0.0, 1.0, 0.0, 0.0]])


def weighting_sos(name, fs):
    r"""Digital EN 12299 weighting filter as second-order sections.

    Magnitude-matched design (see the module docstring):

    .. math::

        H(z) = z^{-1}\,g\,C(z)\,\frac{\prod_i (1 - e^{z_i/f_s} z^{-1})}
                                     {\prod_j (1 - e^{p_j/f_s} z^{-1})}

    with z_i, p_j the finite analogue zeros and poles (rad/s) and C(z) a
    4th-order minimum-phase FIR correction whose |C(e^{jω})|² is the
    least-squares cosine-polynomial fit of |W(j2πf)|² / |H_mz(e^{jω})|²,
    ω = 2πf/fs.  Plain ``scipy.signal.bilinear`` is not used: its frequency
    warping makes |Wb(80 Hz)| 14 % too low at fs = 500 Hz (3.4 % at 1000 Hz,
    0.8 % at 2000 Hz).

    Accuracy rule: for fs >= 200 Hz, |H(e^{j2πf/fs})| matches |W(j2πf)|
    within 1 % for 0 < f <= 80 Hz (measured: 0.40 % at 200 Hz, <= 0.04 %
    for fs >= 500 Hz).  For 40 <= fs < 200 Hz the match holds up to 0.4·fs
    only; below 40 Hz the filter is refused.

    Parameters
    ----------
    name : {"Wb", "Wd", "Wc", "Wp"}
        Weighting, see :func:`weighting_response`.
    fs : float
        Sampling rate [Hz], >= 40.

    Returns
    -------
    numpy.ndarray, shape (n_sections, 6)
        Second-order sections for :func:`scipy.signal.sosfilt`.

    Raises
    ------
    SapsInputError
        Unknown `name`, or fs not finite, <= 0 or below 40 Hz.
    """
    _check_name(name)
    fs = _check_fs(fs, minimum=MIN_FS)
    return _design_sos(name, fs).copy()


def apply_weighting(a, fs, name="Wb"):
    """Frequency-weight an acceleration record with a causal digital filter.

    a_w[n] = (h_W * a)[n], with h_W the filter of :func:`weighting_sos`,
    run forwards only (as a measuring instrument does; no zero-phase
    filtering).  The filter starts in the steady state of a constant input
    equal to a[0], i.e. a constant offset such as gravity does not produce a
    start-up transient; otherwise the output includes the filter's start-up
    (about 3 s for the 0.4 Hz high-pass).

    Parameters
    ----------
    a : array_like, shape (n,)
        Acceleration [m/s²], uniformly sampled.
    fs : float
        Sampling rate [Hz], >= 40 (>= 200 for 1 % accuracy up to 80 Hz).
    name : {"Wb", "Wd", "Wc", "Wp"}, default "Wb"
        Weighting.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Weighted acceleration [m/s²], same time base as `a`.
    """
    x = _check_signal(a)
    sos = weighting_sos(name, fs)
    zi = signal.sosfilt_zi(sos) * x[0]
    y, _ = signal.sosfilt(sos, x, zi=zi)
    return y


# ---------------------------------------------------------------------------
# EN 12299 comfort indices
# ---------------------------------------------------------------------------

def continuous_comfort(a, fs, name="Wb", window=COMFORT_WINDOW):
    r"""EN 12299 continuous comfort C_c(t): running RMS of the weighted signal.

    .. math::

        C_c(t) = \sqrt{\frac{1}{T}\int_{t-T}^{t} a_w^2(\tau)\,d\tau},
        \qquad T = 5\ \mathrm{s}

    Discretely, with n = round(T·fs): C_c(t_i) = sqrt(mean(a_w[i-n+1 … i]²))
    for t_i = i/fs, i = n-1 … N-1 (only times with a full window).

    Parameters
    ----------
    a : array_like, shape (N,)
        Floor acceleration [m/s²].
    fs : float
        Sampling rate [Hz].
    name : {"Wb", "Wd", "Wc", "Wp"}, default "Wb"
        Weighting (Wb for C_cz, Wd for C_cx and C_cy).
    window : float, default 5.0
        Averaging time T [s].

    Returns
    -------
    t : numpy.ndarray, shape (N - n + 1,)
        Times [s] (sample i at i/fs) at the end of each window.
    cc : numpy.ndarray, shape (N - n + 1,)
        C_c(t) [m/s²].

    Raises
    ------
    SapsInputError
        Record shorter than one window.
    """
    x = _check_signal(a)
    fs = _check_fs(fs, minimum=MIN_FS)
    n = _window_samples(window, fs)
    _check_length(x, n, fs, float(window))
    aw = apply_weighting(x, fs, name)
    csum = np.concatenate([[0.0], np.cumsum(aw * aw)])
    ms = (csum[n:] - csum[:-n]) / n
    t = np.arange(n - 1, x.size) / fs
    return t, np.sqrt(np.maximum(ms, 0.0))


def window_rms(aw, fs, window=COMFORT_WINDOW):
    """RMS values of consecutive, non-overlapping windows of a signal.

    r_k = sqrt( (1/n) Σ_{i=kn}^{(k+1)n-1} a_w[i]² ),  n = round(window·fs),
    k = 0 … floor(N/n) - 1.  A trailing partial window is ignored.

    Parameters
    ----------
    aw : array_like, shape (N,)
        (Weighted) acceleration [m/s²].
    fs : float
        Sampling rate [Hz].
    window : float, default 5.0
        Window length [s].

    Returns
    -------
    numpy.ndarray, shape (floor(N/n),)
        RMS of each window [m/s²].

    Raises
    ------
    SapsInputError
        Record shorter than one window.
    """
    x = _check_signal(aw, key="aw")
    fs = _check_fs(fs)
    n = _window_samples(window, fs)
    _check_length(x, n, fs, float(window), key="aw")
    k = x.size // n
    blocks = x[:k * n].reshape(k, n)
    return np.sqrt(np.mean(blocks * blocks, axis=1))


def _short_record_warning(n_windows, duration, stacklevel=3):
    if n_windows < EN_PERIOD_WINDOWS:
        warnings.warn(
            f"record of {duration:.4g} s gives only {n_windows} consecutive "
            f"5 s windows; the EN 12299 evaluation period is 5 min "
            f"(= {EN_PERIOD_WINDOWS} windows). The 95th percentile uses these "
            f"{n_windows} windows.", ShortRecordWarning, stacklevel=stacklevel)


def _p95(a, fs, name):
    aw = apply_weighting(a, fs, name)
    return float(np.percentile(window_rms(aw, fs, COMFORT_WINDOW), 95))


def _prepare_record(a, fs, key="a"):
    x = _check_signal(a, key=key)
    fs = _check_fs(fs, minimum=MIN_FS)
    n = _window_samples(COMFORT_WINDOW, fs)
    _check_length(x, n, fs, COMFORT_WINDOW, key=key)
    return x, fs, x.size // n


def nmvz(a, fs):
    r"""EN 12299 vertical partial mean-comfort index N_MVz.

    .. math::

        N_{MVz} = 6\,a_{ZP95}^{W_b}

    a_ZP95 is the 95th percentile (``numpy.percentile``, linear
    interpolation) of the consecutive, non-overlapping 5 s RMS values of the
    Wb-weighted floor acceleration (:func:`window_rms`).

    Parameters
    ----------
    a : array_like, shape (N,)
        Vertical floor acceleration [m/s²].
    fs : float
        Sampling rate [Hz].

    Returns
    -------
    float
        N_MVz (dimensionless; < 1 very comfortable, 1–2 comfortable,
        2–4 medium, 4–5 uncomfortable, >= 5 very uncomfortable).

    Raises
    ------
    SapsInputError
        Record shorter than 5 s.

    Warns
    -----
    ShortRecordWarning
        Record shorter than 5 min (60 windows); the text gives the number of
        windows used.
    """
    x, fs, k = _prepare_record(a, fs)
    _short_record_warning(k, x.size / fs)
    return 6.0 * _p95(x, fs, "Wb")


def nmv(ax, ay, az, fs):
    r"""EN 12299 mean comfort index, standard method, N_MV.

    .. math::

        N_{MV} = 6\sqrt{(a_{XP95}^{W_d})^2 + (a_{YP95}^{W_d})^2
                        + (a_{ZP95}^{W_b})^2}

    Each a_P95 is the 95th percentile of the consecutive 5 s RMS values of
    the weighted floor acceleration (see :func:`nmvz`).

    Parameters
    ----------
    ax, ay, az : array_like, shape (N,)
        Longitudinal, lateral and vertical floor accelerations [m/s²], same
        length and time base.
    fs : float
        Sampling rate [Hz].

    Returns
    -------
    float
        N_MV.

    Raises
    ------
    SapsInputError
        Records shorter than 5 s or of different lengths.

    Warns
    -----
    ShortRecordWarning
        Records shorter than 5 min (60 windows).
    """
    x, fs, k = _prepare_record(ax, fs, key="ax")
    y, _, _ = _prepare_record(ay, fs, key="ay")
    z, _, _ = _prepare_record(az, fs, key="az")
    if not x.size == y.size == z.size:
        raise SapsInputError(
            f"ax, ay, az must have the same length, got {x.size}, {y.size}, "
            f"{z.size} samples", key="ax/ay/az")
    _short_record_warning(k, x.size / fs)
    return 6.0 * math.sqrt(_p95(x, fs, "Wd") ** 2 + _p95(y, fs, "Wd") ** 2
                           + _p95(z, fs, "Wb") ** 2)


# ---------------------------------------------------------------------------
# Sperling
# ---------------------------------------------------------------------------

def _check_direction(direction):
    if direction not in ("vertical", "lateral"):
        raise SapsInputError("unknown Sperling direction", key="direction",
                             value=direction, allowed="vertical, lateral")
    return direction


def sperling_weighting(f, direction="vertical"):
    r"""Sperling frequency weighting B(f) of the spectral form.

    .. math::

        B_z(f) = 0.588\sqrt{\frac{1.911 f^2 + (0.25 f^2)^2}
                 {(1 - 0.277 f^2)^2 + (1.563 f - 0.0368 f^3)^2}},
        \qquad B_y(f) = 1.25\,B_z(f)

    B_y = 1.25·B_z (prefactor 0.735) follows comfpy; the literature also
    gives a prefactor 0.737 for B_y, i.e. B_y = (0.737/0.588)·B_z; the two
    differ by 0.3 % in B and 0.1 % in Wz.

    Parameters
    ----------
    f : float or array_like
        Frequency [Hz].
    direction : {"vertical", "lateral"}, default "vertical"

    Returns
    -------
    numpy.ndarray or float
        B(f) (dimensionless).
    """
    _check_direction(direction)
    f = np.asarray(f, dtype=float)
    b = 0.588 * np.sqrt((1.911 * f**2 + (0.25 * f**2) ** 2)
                        / ((1 - 0.277 * f**2) ** 2
                           + (1.563 * f - 0.0368 * f**3) ** 2))
    if direction == "lateral":
        b = 1.25 * b
    return b[()] if b.ndim == 0 else b


def sperling_wz(a, fs, direction="vertical", resolution=PSD_RESOLUTION):
    r"""Sperling ride index Wz, spectral form.

    .. math::

        W_z = \left[2\int_0^{f_s/2} S_a(f)\,B^2(f)\,df\right]^{0.15}

    S_a is the one-sided PSD of the acceleration in (cm/s²)²/Hz
    (:func:`psd`, Welch, mean removed) and B is :func:`sperling_weighting`.
    The factor 2 turns the mean square into squared amplitude, so that a pure
    sine reproduces the sinusoidal form :func:`sperling_wz_sine`.
    Equivalently Wz = 4.42·(a_w,rms [m/s²])^0.3 with a_w the B-weighted
    acceleration.  B_y = 1.25·B_z as in comfpy (alternative prefactor
    0.737 instead of 0.735, see :func:`sperling_weighting`).

    For a sine the two forms agree (vertical) within 1.4 % over 2–8 Hz
    except near the 5.9 Hz corner of the piecewise F(f) table, where the
    spectral form is up to 2.5 % lower (at 5.9 Hz); lateral: within 3.2 %
    (worst at the 5.4 Hz corner).

    Parameters
    ----------
    a : array_like, shape (N,)
        Acceleration [m/s²].
    fs : float
        Sampling rate [Hz].
    direction : {"vertical", "lateral"}, default "vertical"
        B_z or B_y.
    resolution : float, default 0.125
        Frequency resolution of the PSD [Hz], see :func:`psd`.

    Returns
    -------
    float
        Wz (1 very good … 4.5 not acceptable, 5 dangerous).
    """
    _check_direction(direction)
    f, s = psd(a, fs, resolution=resolution)
    s_cm = s * 1e4                                   # (m/s²)²/Hz -> (cm/s²)²/Hz
    integral = trapezoid(s_cm * sperling_weighting(f, direction) ** 2, f)
    return float((2.0 * integral) ** 0.15)


def _sperling_f(f, direction):
    if direction == "vertical":
        return np.where(f < 5.9, 0.325 * f**2,
                        np.where(f < 20.0, 400.0 / f**2, 1.0))
    return np.where(f < 5.4, 0.8 * f**2,
                    np.where(f < 26.0, 650.0 / f**2, 1.0))


def sperling_wz_sine(amplitude, f, direction="vertical"):
    r"""Sperling ride index Wz, sinusoidal form.

    .. math::

        W_z = 0.896\left(\frac{a^3 F(f)}{f}\right)^{1/10}, \qquad
        W_z = \Big(\sum_i W_{z,i}^{10}\Big)^{1/10} \text{ for several sines}

    with a the acceleration **amplitude** in cm/s² (the argument is in m/s²
    and converted) and

    * vertical: F = 0.325 f² (0.5 <= f < 5.9 Hz), 400/f² (5.9 <= f < 20 Hz),
      1 (f >= 20 Hz);
    * lateral: F = 0.8 f² (0.5 <= f < 5.4 Hz), 650/f² (5.4 <= f < 26 Hz),
      1 (f >= 26 Hz).

    Parameters
    ----------
    amplitude : float or array_like
        Acceleration amplitude(s) [m/s²], >= 0.
    f : float or array_like
        Frequency (frequencies) [Hz], >= 0.5 (where the F tables start);
        broadcast against `amplitude`.
    direction : {"vertical", "lateral"}, default "vertical"

    Returns
    -------
    float
        Wz of the (combined) sinusoid(s).
    """
    _check_direction(direction)
    a, f = np.broadcast_arrays(np.asarray(amplitude, dtype=float),
                               np.asarray(f, dtype=float))
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise SapsInputError("amplitude must be finite and >= 0",
                             key="amplitude", allowed=">= 0 m/s²")
    if not np.all(np.isfinite(f)) or np.any(f < 0.5):
        raise SapsInputError("frequency outside the Sperling F(f) table",
                             key="f", allowed=">= 0.5 Hz")
    a_cm = 100.0 * a
    wz_i = 0.896 * (a_cm**3 * _sperling_f(f, direction) / f) ** 0.1
    return float(np.sum(wz_i**10) ** 0.1)


# ---------------------------------------------------------------------------
# band RMS and PSD
# ---------------------------------------------------------------------------

def _band_key(f1, f2):
    return f"{f1:g}-{f2:g}"


def _check_bands(bands, fs):
    try:
        pairs = [tuple(float(v) for v in b) for b in bands]
    except (TypeError, ValueError):
        raise SapsInputError("bands must be pairs of numbers (f1, f2)",
                             key="bands", value=bands,
                             allowed="((f1, f2), ...) in Hz") from None
    if not pairs:
        raise SapsInputError("no band given", key="bands",
                             allowed="((f1, f2), ...) in Hz")
    for p in pairs:
        if len(p) != 2:
            raise SapsInputError("a band must be a pair (f1, f2)",
                                 key="bands", value=p,
                                 allowed="((f1, f2), ...) in Hz")
        f1, f2 = p
        if not (math.isfinite(f1) and math.isfinite(f2)
                and 0.0 <= f1 < f2 <= fs / 2.0):
            raise SapsInputError(
                f"band {_band_key(f1, f2)} Hz is not valid", key="bands",
                value=p, allowed=f"0 <= f1 < f2 <= fs/2 = {fs / 2:g} Hz")
    return pairs


def band_rms(a, fs, bands=DEFAULT_BANDS):
    r"""RMS of the acceleration in frequency bands (ideal band-pass).

    .. math::

        a_{rms}[f_1, f_2) = \sqrt{\sum_{f_1 \le f_k < f_2} P_k}, \quad
        P_k = \frac{c_k |X_k|^2}{N^2}, \quad f_k = \frac{k f_s}{N}

    X = rfft(a − mean(a)), c_k = 2 except c_0 = 1 and c_{N/2} = 1 (N even),
    so that Σ P_k is the variance (Parseval).  The band is brick-wall;
    f = fs/2 is included when f2 = fs/2.  Exact for sines with an integer
    number of cycles in the record; otherwise leakage spreads a sine over
    neighbouring bins (resolution fs/N).

    Parameters
    ----------
    a : array_like, shape (N,)
        Acceleration [m/s²].
    fs : float
        Sampling rate [Hz].
    bands : sequence of (f1, f2), default ((1, 8), (8, 16))
        Bands [Hz], 0 <= f1 < f2 <= fs/2.

    Returns
    -------
    dict
        {"f1-f2": rms [m/s²]}, keys formatted with ``:g`` (e.g. "0.5-1.5").
    """
    x = _check_signal(a)
    fs = _check_fs(fs)
    pairs = _check_bands(bands, fs)
    n = x.size
    spec = np.fft.rfft(x - x.mean())
    p = np.abs(spec) ** 2 / n**2
    p[1:] *= 2.0
    if n % 2 == 0:
        p[-1] /= 2.0
    fk = np.fft.rfftfreq(n, 1.0 / fs)
    out = {}
    for f1, f2 in pairs:
        sel = (fk >= f1) & ((fk < f2) | ((f2 == fs / 2.0) & (fk == f2)))
        out[_band_key(f1, f2)] = float(math.sqrt(p[sel].sum()))
    return out


def psd(a, fs, resolution=None, nperseg=None):
    """One-sided power spectral density by Welch's method.

    S(f) in (m/s²)²/Hz: Hann window, 50 % overlap, mean removed per
    segment, density scaling, one-sided (∫_0^{fs/2} S df = variance).
    Segment length nperseg = min(N, round(fs/resolution)); the default
    resolution is 0.125 Hz (8 s segments).  A record shorter than one segment
    gives a single segment of N samples (resolution fs/N).

    Parameters
    ----------
    a : array_like, shape (N,)
        Acceleration [m/s²], N >= 2.
    fs : float
        Sampling rate [Hz].
    resolution : float, optional
        Frequency resolution [Hz] (default 0.125).  Not with `nperseg`.
    nperseg : int, optional
        Segment length in samples, 2 <= nperseg <= N.  Not with `resolution`.

    Returns
    -------
    f : numpy.ndarray
        Frequencies [Hz], 0 … fs/2.
    s : numpy.ndarray
        PSD [(m/s²)²/Hz].
    """
    x = _check_signal(a)
    fs = _check_fs(fs)
    if x.size < 2:
        raise SapsInputError("PSD needs at least 2 samples", key="a",
                             value=x.size, allowed=">= 2 samples")
    if resolution is not None and nperseg is not None:
        raise SapsInputError("give either resolution or nperseg, not both",
                             key="resolution/nperseg")
    if nperseg is None:
        res = PSD_RESOLUTION if resolution is None else resolution
        try:
            res = float(res)
        except (TypeError, ValueError):
            res = float("nan")
        if not math.isfinite(res) or res <= 0.0:
            raise SapsInputError("PSD resolution must be finite and > 0",
                                 key="resolution", value=resolution,
                                 allowed="> 0 Hz")
        nperseg = max(2, min(x.size, int(round(fs / res))))
    else:
        try:
            ok = (not isinstance(nperseg, bool)
                  and float(nperseg).is_integer()
                  and 2 <= int(nperseg) <= x.size)
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            raise SapsInputError("nperseg must be an integer between 2 and "
                                 "the record length", key="nperseg",
                                 value=nperseg, allowed=f"2..{x.size}")
        nperseg = int(nperseg)
    f, s = signal.welch(x, fs=fs, window="hann", nperseg=nperseg,
                        noverlap=nperseg // 2, detrend="constant",
                        return_onesided=True, scaling="density")
    return f, s


# ---------------------------------------------------------------------------
# summary and CSV
# ---------------------------------------------------------------------------

def _evaluate(x, fs, bands, what="the record"):
    """The summary of one record; :class:`~saps.errors.ComputationError` naming
    ``what`` and the quantity when a value overflows (finite input of ~1e155
    and more squares to inf)."""
    with np.errstate(over="ignore", invalid="ignore"):
        out = {
            "nmvz": 6.0 * _p95(x, fs, "Wb"),
            "rms": float(np.sqrt(np.mean(x * x))),
            "wz": sperling_wz(x, fs, "vertical"),
            "band_rms": band_rms(x, fs, bands),
            "n_windows": int(x.size // _window_samples(COMFORT_WINDOW, fs)),
        }
    return finite_result(out, f"comfort of {what}")


def evaluate(a, fs, bands=DEFAULT_BANDS):
    """Comfort summary of one vertical floor acceleration record.

    Parameters
    ----------
    a : array_like, shape (N,)
        Vertical acceleration [m/s²], >= 5 s long.
    fs : float
        Sampling rate [Hz].
    bands : sequence of (f1, f2), default ((1, 8), (8, 16))
        Bands of :func:`band_rms` [Hz].

    Returns
    -------
    dict
        ``nmvz`` (:func:`nmvz`), ``rms`` (unweighted RMS sqrt(mean(a²)),
        mean included) [m/s²], ``wz`` (:func:`sperling_wz`, vertical),
        ``band_rms`` (:func:`band_rms`), ``n_windows`` (number of 5 s
        windows used by N_MVz).

    Warns
    -----
    ShortRecordWarning
        Record shorter than 5 min.
    """
    x, fs, k = _prepare_record(a, fs)
    _check_bands(bands, fs)
    _short_record_warning(k, x.size / fs)
    return _evaluate(x, fs, bands)


def _csv_error(path, message, key=None, value=None, allowed=None):
    return SapsInputError(message, source=str(path), key=key, value=value,
                          allowed=allowed)


def read_acceleration_csv(path):
    """Read a uniformly sampled acceleration CSV file.

    Format: comma separated, one header row, then one row per sample.  One
    column is the time in seconds, named ``time``, ``t`` or ``time_s``
    (case-insensitive); every other column is an acceleration in m/s².
    Blank lines and lines starting with ``#`` are skipped.  The time must
    increase with a uniform step: |Δt_i − dt| <= 1e-3·dt, with dt the median
    step.  fs = (N − 1)/(t_last − t_first).  Write the time with enough
    digits for that tolerance (``%.9g`` is ample for a few hours at 1 kHz).

    Parameters
    ----------
    path : str or os.PathLike
        CSV file.

    Returns
    -------
    fs : float
        Sampling rate [Hz].
    columns : dict of str -> numpy.ndarray
        Acceleration columns in file order (time column excluded).

    Raises
    ------
    SapsInputError
        Naming the file, and the column and line where relevant: missing or
        unreadable file, empty file, no time column, no acceleration column,
        duplicate column name, wrong number of cells, non-numeric cell,
        NaN/inf value, fewer than 2 data rows, non-increasing time,
        non-uniform time step.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise _csv_error(path, "file not found", allowed="an existing CSV file")
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = [(i, row) for i, row in enumerate(csv.reader(fh), start=1)
                    if row and any(c.strip() for c in row)
                    and not row[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise _csv_error(path, f"cannot read the file as CSV text ({exc})") \
            from None
    if not rows:
        raise _csv_error(path, "file is empty (no header row)",
                         allowed="a header row and at least 2 data rows")
    header_line, header = rows[0]
    names = [c.strip() for c in header]
    for j, nm in enumerate(names):
        if not nm:
            raise _csv_error(path, f"line {header_line}: column {j + 1} has "
                             "an empty name")
        if nm in names[:j]:
            raise _csv_error(path, f"line {header_line}: column name appears "
                             "twice", key=nm)
    tcols = [j for j, nm in enumerate(names) if nm.lower() in TIME_COLUMNS]
    if not tcols:
        raise _csv_error(path, f"no time column in header {names}",
                         allowed="one column named " + ", ".join(
                             repr(c) for c in TIME_COLUMNS) + " (seconds)")
    if len(tcols) > 1:
        raise _csv_error(path, "more than one time column: "
                         + ", ".join(names[j] for j in tcols),
                         allowed="exactly one time column")
    tj = tcols[0]
    if len(names) < 2:
        raise _csv_error(path, "no acceleration column besides the time "
                         "column", allowed="time column plus one or more "
                         "acceleration columns (m/s²)")
    data = rows[1:]
    if len(data) < 2:
        raise _csv_error(path, f"needs at least 2 data rows, found "
                         f"{len(data)}", allowed=">= 2 data rows")
    values = np.empty((len(data), len(names)))
    for r, (line, row) in enumerate(data):
        if len(row) != len(names):
            raise _csv_error(path, f"line {line}: {len(row)} cells, but the "
                             f"header has {len(names)} columns")
        for j, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise _csv_error(path, f"line {line}: not a number",
                                 key=names[j], value=cell) from None
            if not math.isfinite(v):
                raise _csv_error(path, f"line {line}: NaN/inf value",
                                 key=names[j], value=cell,
                                 allowed="finite numbers")
            values[r, j] = v
    t = values[:, tj]
    dts = np.diff(t)
    bad = np.flatnonzero(dts <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise _csv_error(path, f"line {data[i][0]}: time {t[i]:.10g} s is not "
                         f"greater than the previous time {t[i - 1]:.10g} s",
                         key=names[tj], value=data[i][1][tj].strip(),
                         allowed="strictly increasing time")
    dt = float(np.median(dts))
    bad = np.flatnonzero(np.abs(dts - dt) > _DT_RTOL * dt)
    if bad.size:
        i = int(bad[0]) + 1
        raise _csv_error(
            path, f"line {data[i][0]}: non-uniform time step: "
            f"{dts[i - 1]:.10g} s, but the file's step is dt = {dt:.10g} s",
            key=names[tj], value=data[i][1][tj].strip(),
            allowed="uniform step, |Δt - dt| <= 1e-3·dt")
    fs = (t.size - 1) / (t[-1] - t[0])
    cols = {nm: values[:, j].copy() for j, nm in enumerate(names) if j != tj}
    return float(fs), cols


def comfort_of_csv(path, bands=DEFAULT_BANDS):
    """Comfort summary of every acceleration column of a CSV file.

    Every column is treated as a vertical floor acceleration: N_MVz (Wb),
    unweighted RMS, Sperling Wz (vertical) and band RMS (see
    :func:`evaluate`).  Backs the ``saps comfort FILE.csv`` command.

    Parameters
    ----------
    path : str or os.PathLike
        CSV file, format of :func:`read_acceleration_csv`.
    bands : sequence of (f1, f2), default ((1, 8), (8, 16))
        Bands of :func:`band_rms` [Hz].

    Returns
    -------
    dict
        ``{"file": str, "fs_hz": float, "duration_s": float (N/fs),
        "n_windows": int, "columns": {name: {"nmvz", "rms", "wz",
        "band_rms"}}}``.

    Raises
    ------
    SapsInputError
        Bad file (see :func:`read_acceleration_csv`), fs below 40 Hz, record
        shorter than 5 s or invalid bands.

    Warns
    -----
    ShortRecordWarning
        Once, if the record is shorter than 5 min.
    """
    fs, cols = read_acceleration_csv(path)
    src = os.fspath(path)
    if fs < MIN_FS:
        raise SapsInputError(
            f"sampling rate {fs:g} Hz (from the time column) is too low for "
            "the EN 12299 weighting filters", source=src, value=fs,
            allowed=f">= {MIN_FS:g} Hz (>= {ACCURATE_FS:g} Hz for 1 % "
                    "accuracy up to 80 Hz)")
    n = _window_samples(COMFORT_WINDOW, fs)
    size = next(iter(cols.values())).size
    if size < n:
        raise SapsInputError(
            f"record is {size / fs:.4g} s long ({size} rows at {fs:g} Hz); "
            f"at least {COMFORT_WINDOW:g} s (one window) is required",
            source=src, allowed=f">= {COMFORT_WINDOW:g} s")
    _check_bands(bands, fs)
    k = size // n
    _short_record_warning(k, size / fs)
    out = {}
    for name, x in cols.items():
        res = _evaluate(x, fs, bands, what=f"{src}, column '{name}'")
        res.pop("n_windows")
        out[name] = res
    return {"file": src, "fs_hz": fs, "duration_s": size / fs,
            "n_windows": int(k), "columns": out}
