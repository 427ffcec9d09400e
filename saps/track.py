r"""Vertical track irregularity: spectra, synthesis, measured profiles, wheel inputs.

Conventions
-----------
SI units everywhere (m, m/s, s).  ``s`` (or ``x``) is the distance along
the track, ``z`` the vertical level of the rail, positive **up**.  Spatial
frequency is ``n = 1/lambda`` in 1/m; the angular spatial frequency is
``Omega = 2 pi n`` in rad/m.

All power spectral densities returned by this module are **one-sided**
vertical-profile PSDs :math:`S_n(n)` in m²/(1/m), so that the variance in a
band is

.. math:: \sigma^2 = \int_{n_1}^{n_2} S_n(n)\,dn .

Spectra given per angular frequency, :math:`S(\Omega)` in m²/(rad/m), are
converted with :math:`S_n(n) = 2\pi\,S(2\pi n)` (same variance, since
:math:`d\Omega = 2\pi\,dn`).

Main entry points
-----------------
* :data:`SPECTRA`, :func:`spectrum_psd` -- German low/high interference,
  Chinese ballastless (TB/T 3352-2014), FRA classes 1-6.
* :func:`synthesize` -- random-phase harmonic superposition (by inverse FFT).
* :func:`slab_profile` -- the 5.45 m slab periodicity with per-slab jitter.
* :func:`harmonic_profile` -- a pure cosine (resonance speed scans).
* :class:`Profile` -- a sampled profile with spline ``z_at``/``slope_at``,
  ``+``, CSV writing/reading.
* :func:`parse_track_spec`, :func:`build_profile`, :data:`DEFAULT_TRACK` --
  the ``--track SPEC`` grammar.
* :func:`wheelset_inputs`, :func:`required_length` -- what each axle sees.

This module prints nothing; only :meth:`Profile.to_csv` writes a file.
"""

from __future__ import annotations

import io as _io
import math
import numbers
import os
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy.interpolate import CubicSpline

from saps import validate
from saps.errors import SapsInputError, in_file
from saps.io import atomic_write_text

__all__ = [
    "Spectrum",
    "SPECTRA",
    "spectrum_psd",
    "synthesize",
    "slab_profile",
    "harmonic_profile",
    "Profile",
    "TrackSpec",
    "TRACK_SPEC_GRAMMAR",
    "DEFAULT_TRACK",
    "parse_track_spec",
    "check_spec_grid",
    "build_profile",
    "wheelset_inputs",
    "required_length",
    "SLAB_LENGTH",
    "SLAB_AMPLITUDES",
    "SLAB_JITTER",
]

# --------------------------------------------------------------------------
# small validation helpers
# --------------------------------------------------------------------------


def _real(name: str, value, *, allowed: str, source: str | None = None) -> float:
    """``value`` as a finite float (:func:`saps.validate.real`), naming ``source``."""
    with in_file(source):
        return validate.real(name, value, allowed=allowed)


def _positive(name: str, value, *, source: str | None = None) -> float:
    with in_file(source):
        return validate.positive(name, value)


def _seed(seed) -> int | tuple[int, ...]:
    """Validate a seed: a non-negative int (or tuple of them) for default_rng."""
    allowed = "a non-negative integer (or a tuple of them)"
    items = seed if isinstance(seed, tuple) else (seed,)
    if not items:
        raise SapsInputError("empty seed", key="seed", value=seed, allowed=allowed)
    for s in items:
        if isinstance(s, (bool, np.bool_)) or not isinstance(s, numbers.Integral) or s < 0:
            raise SapsInputError("invalid random seed", key="seed", value=seed,
                                 allowed=allowed)
    return tuple(int(s) for s in items) if isinstance(seed, tuple) else int(seed)


def _n_grid(length: float, dx: float) -> int:
    """Number of grid points ``x_i = i dx`` needed so that ``x[-1] >= length``."""
    return int(math.ceil(length / dx - 1e-9)) + 1


# --------------------------------------------------------------------------
# spectra
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Spectrum:
    r"""One vertical-profile irregularity spectrum.

    Attributes
    ----------
    name : str
        Registry name, e.g. ``"chinese-ballastless"``.
    description : str
        Formula and source, human readable.
    lambda_min, lambda_max : float
        Wavelength range [m] in which the spectrum is defined (its
        published validity range).  :func:`spectrum_psd` evaluates the
        formula at any ``n > 0``; outside this range it is an
        extrapolation.
    func : callable
        ``func(n) -> S_n`` for a float ndarray ``n > 0`` [1/m], returning the
        one-sided PSD in m²/(1/m).
    """

    name: str
    description: str
    lambda_min: float
    lambda_max: float
    func: Callable[[np.ndarray], np.ndarray] = field(repr=False, compare=False)

    @property
    def band(self) -> tuple[float, float]:
        """The validity range ``(lambda_min, lambda_max)`` in m."""
        return (self.lambda_min, self.lambda_max)

    def psd(self, n) -> np.ndarray:
        """One-sided PSD ``S_n(n)`` in m²/(1/m); see :func:`spectrum_psd`."""
        return spectrum_psd(self.name, n)


def _german(A_v: float, omega_c: float = 0.8246, omega_r: float = 0.0206):
    r"""German vertical spectrum (Claus & Schiehlen), converted to S_n(n).

    .. math:: S(\Omega) = \frac{A_v \Omega_c^2}{(\Omega^2+\Omega_r^2)(\Omega^2+\Omega_c^2)}
              \quad[\mathrm{m^2/(rad/m)}],\qquad S_n(n) = 2\pi S(2\pi n).
    """
    def f(n: np.ndarray) -> np.ndarray:
        om2 = (2.0 * np.pi * n) ** 2
        s_omega = A_v * omega_c**2 / ((om2 + omega_r**2) * (om2 + omega_c**2))
        return 2.0 * np.pi * s_omega
    return f


# TB/T 3352-2014 vertical profile (高低): S(n) = A / n^k [mm²/(1/m)], n in 1/m.
_CHINESE_BREAKS = (0.0187, 0.0474, 0.1533)
_CHINESE_A = (1.0544e-5, 3.5588e-3, 1.9784e-2, 3.9488e-4)
_CHINESE_K = (3.3891, 1.9271, 1.3643, 3.4516)


def _chinese(n: np.ndarray) -> np.ndarray:
    r"""TB/T 3352-2014 ballastless vertical profile, in m²/(1/m).

    .. math:: S_n(n) = 10^{-6}\,A_i / n^{k_i}, \quad n \in [b_{i-1}, b_i)

    with breakpoints ``b = 0.0187, 0.0474, 0.1533`` 1/m and ``A``, ``k`` per
    segment from :data:`_CHINESE_A`, :data:`_CHINESE_K` (``A`` in mm²/(1/m)
    units, hence the factor 1e-6).
    """
    seg = np.searchsorted(np.asarray(_CHINESE_BREAKS), n, side="right")
    A = np.asarray(_CHINESE_A)[seg]
    k = np.asarray(_CHINESE_K)[seg]
    return 1e-6 * A / n**k


def _fra(A_v_cm2: float, k: float = 0.25, omega_c: float = 0.8245):
    r"""FRA vertical profile spectrum, converted to S_n(n) in m²/(1/m).

    .. math:: S(\Omega) = \frac{k A_v \Omega_c^2}{\Omega^2(\Omega^2+\Omega_c^2)}
              \quad[\mathrm{cm^2/(rad/m)}],\qquad
              S_n(n) = 2\pi\cdot 10^{-4}\, S(2\pi n)\ [\mathrm{m^2/(1/m)}].
    """
    def f(n: np.ndarray) -> np.ndarray:
        om2 = (2.0 * np.pi * n) ** 2
        s_omega_cm2 = k * A_v_cm2 * omega_c**2 / (om2 * (om2 + omega_c**2))
        return 2.0 * np.pi * 1e-4 * s_omega_cm2
    return f


_FRA_AV = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}


def _make_registry() -> Mapping[str, Spectrum]:
    reg: dict[str, Spectrum] = {
        "german-low": Spectrum(
            "german-low",
            "German high-speed, low interference: S(Omega) = A_v Oc^2/((O^2+Or^2)(O^2+Oc^2)), "
            "A_v = 4.032e-7 m rad, Oc = 0.8246, Or = 0.0206 rad/m",
            0.5, 80.0, _german(4.032e-7)),
        "german-high": Spectrum(
            "german-high",
            "German high-speed, high interference: same form, A_v = 1.080e-6 m rad",
            0.5, 80.0, _german(1.080e-6)),
        "chinese-ballastless": Spectrum(
            "chinese-ballastless",
            "Chinese HS ballastless track TB/T 3352-2014 vertical profile, "
            "S(n) = A/n^k piecewise (breaks 0.0187, 0.0474, 0.1533 1/m)",
            2.0, 200.0, _chinese),
    }
    for cls, av in _FRA_AV.items():
        reg[f"fra-{cls}"] = Spectrum(
            f"fra-{cls}",
            f"FRA class {cls} vertical profile: S(O) = k A_v Oc^2/(O^2(O^2+Oc^2)), "
            f"k = 0.25, A_v = {av} cm^2 rad/m, Oc = 0.8245 rad/m",
            1.5, 300.0, _fra(av))
    return MappingProxyType(reg)


#: Registry of the vertical-profile spectra, by name.
SPECTRA: Mapping[str, Spectrum] = _make_registry()


def _get_spectrum(name) -> Spectrum:
    if not isinstance(name, str) or name not in SPECTRA:
        raise SapsInputError("unknown track spectrum", key="spectrum", value=name,
                             allowed=", ".join(SPECTRA))
    return SPECTRA[name]


def spectrum_psd(name: str, n) -> np.ndarray:
    r"""One-sided vertical-profile PSD of a registered spectrum.

    Parameters
    ----------
    name : str
        A key of :data:`SPECTRA`: ``"german-low"``, ``"german-high"``,
        ``"chinese-ballastless"``, ``"fra-1"`` ... ``"fra-6"``.
    n : float or array_like
        Spatial frequency ``n = 1/lambda`` [1/m], finite and > 0.

    Returns
    -------
    ndarray
        :math:`S_n(n)` in m²/(1/m), same shape as ``n`` (0-d for a scalar).
        For spectra defined per angular frequency,
        :math:`S_n(n) = 2\pi S(2\pi n)`; the Chinese spectrum is given
        directly in mm²/(1/m) and multiplied by 1e-6.  The formula is
        evaluated even outside the spectrum's validity range
        (``SPECTRA[name].band``), which is then an extrapolation.

    Raises
    ------
    SapsInputError
        Unknown ``name`` (the message lists the allowed names), or ``n``
        not finite and positive.
    """
    spec = _get_spectrum(name)
    try:
        arr = np.asarray(n, dtype=float)
    except (TypeError, ValueError):
        raise SapsInputError("spatial frequency must be numeric", key="n", value=n,
                             allowed="finite numbers > 0 [1/m]") from None
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        bad = arr[~(np.isfinite(arr) & (arr > 0))].ravel()[0]
        raise SapsInputError("spatial frequency must be finite and positive",
                             key="n", value=float(bad), allowed="finite numbers > 0 [1/m]")
    return spec.func(arr)


# --------------------------------------------------------------------------
# Profile
# --------------------------------------------------------------------------

_GAP_FACTOR = 10.0


@dataclass(frozen=True, eq=False)
class Profile:
    r"""A vertical track profile sampled on a uniform grid.

    Attributes
    ----------
    x : ndarray
        Distance along the track [m], uniform, ``x[0] == 0``, at least 4
        points.  Stored read-only.
    z : ndarray
        Vertical level [m], positive up, same shape as ``x``.  Read-only.
    source : str
        How the profile was made (spectrum, band, seed, file, ...).

    Notes
    -----
    :meth:`z_at` and :meth:`slope_at` use a C2 cubic spline through the
    samples (``scipy.interpolate.CubicSpline``, not-a-knot ends), built on
    first use and cached.  No extrapolation: ``s`` must lie in
    ``[0, x[-1]]``.
    """

    x: np.ndarray
    z: np.ndarray
    source: str = ""
    _spline: list = field(default_factory=list, init=False, repr=False, compare=False)

    def __post_init__(self):
        x = np.array(self.x, dtype=float)
        z = np.array(self.z, dtype=float)
        if x.ndim != 1 or z.shape != x.shape:
            raise SapsInputError("x and z must be 1-D arrays of the same length",
                                 key="Profile", value=(x.shape, z.shape))
        if x.size < 4:
            raise SapsInputError("a profile needs at least 4 points", key="Profile",
                                 value=int(x.size), allowed=">= 4")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
            raise SapsInputError("profile contains NaN or inf", key="Profile")
        if x[0] != 0.0:
            raise SapsInputError("profile grid must start at x = 0", key="Profile.x",
                                 value=float(x[0]), allowed="0")
        d = np.diff(x)
        dx = (x[-1] - x[0]) / (x.size - 1)
        if dx <= 0 or np.max(np.abs(d - dx)) > 1e-6 * dx:
            raise SapsInputError("profile grid must be uniform and increasing",
                                 key="Profile.x")
        x.setflags(write=False)
        z.setflags(write=False)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "source", str(self.source))

    # -- basic properties --------------------------------------------------
    @property
    def dx(self) -> float:
        """Grid step [m]."""
        return float(self.x[1] - self.x[0])

    @property
    def length(self) -> float:
        """Covered length ``x[-1]`` [m]."""
        return float(self.x[-1])

    def __len__(self) -> int:
        return int(self.x.size)

    def rms(self) -> float:
        """Root mean square of ``z`` [m] (about zero, nothing removed)."""
        return float(np.sqrt(np.mean(self.z**2)))

    # -- spline evaluation -------------------------------------------------
    def _cs(self) -> CubicSpline:
        if not self._spline:
            self._spline.append(CubicSpline(self.x, self.z, bc_type="not-a-knot"))
        return self._spline[0]

    def _check_s(self, s) -> np.ndarray:
        s_arr = np.asarray(s, dtype=float)
        tol = 1e-9 * max(1.0, self.length)
        if s_arr.size and (not np.all(np.isfinite(s_arr))
                           or s_arr.min() < -tol or s_arr.max() > self.length + tol):
            bad = s_arr[~(np.isfinite(s_arr) & (s_arr >= -tol)
                          & (s_arr <= self.length + tol))].ravel()[0]
            raise SapsInputError("distance outside the profile", key="s",
                                 value=float(bad),
                                 allowed=f"0 .. {self.length:.6g} m ({self.source})")
        return np.clip(s_arr, 0.0, self.length)

    def z_at(self, s) -> np.ndarray:
        r"""Vertical level :math:`z(s)` [m] by cubic spline, ``s`` in [0, x[-1]] m."""
        return self._cs()(self._check_s(s))

    def slope_at(self, s) -> np.ndarray:
        r"""Slope :math:`dz/ds` [-] (derivative of the cubic spline)."""
        return self._cs()(self._check_s(s), 1)

    # -- combination -------------------------------------------------------
    def __add__(self, other):
        """Sum of two profiles on the same grid (e.g. broadband + slab)."""
        if not isinstance(other, Profile):
            return NotImplemented
        if self.x.shape != other.x.shape or not np.allclose(
                self.x, other.x, rtol=0.0, atol=1e-9 * max(1.0, self.length)):
            raise SapsInputError(
                "cannot add profiles on different grids", key="Profile.__add__",
                value=(len(self), self.dx, len(other), other.dx),
                allowed="same number of points and the same step")
        return Profile(self.x, self.z + other.z, f"{self.source} + {other.source}")

    # -- CSV I/O -----------------------------------------------------------
    def to_csv(self, path) -> None:
        """Write the profile as CSV, atomically (:mod:`saps.io`).

        The file has a header line ``distance_m,z_m`` then one row per sample,
        values with 17 significant digits (exact float round trip).  It is
        written to a temporary file in the same folder and moved into place,
        so a reader never sees a partial file; it gets the mode of a plain
        ``open()`` (the umask applies).

        Raises
        ------
        SapsInputError
            The folder does not exist or cannot be written, or the target
            exists and is not a regular file (a folder, link, FIFO, device).
        """
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise SapsInputError("folder does not exist", source=path, value=folder)
        buf = _io.StringIO()
        np.savetxt(buf, np.column_stack([self.x, self.z]), fmt="%.17g",
                   delimiter=",", header="distance_m,z_m", comments="")
        atomic_write_text(path, buf.getvalue())

    @classmethod
    def from_csv(cls, path, dx: float | None = None) -> "Profile":
        r"""Read a measured profile and resample it onto a uniform grid.

        Parameters
        ----------
        path : str or path-like
            The CSV file.
        dx : float, optional
            Grid step [m]; default: the median spacing of the file.  Must be
            > 0 and at most span/3.

        Raises
        ------
        SapsInputError
            Missing/unreadable file, empty file, wrong column count,
            non-numeric or non-finite value, distance not strictly
            increasing (first bad row), fewer than 4 points, a too-large gap,
            bad ``dx``.  Row numbers are 1-based line numbers of the file.

        Notes
        -----
        File format:

        * Two columns per row: distance [m], vertical level [m] (z up).
          Fields are separated by a comma; a line without a comma is split on
          whitespace.
        * Blank lines and lines starting with ``#`` are ignored.
        * An optional header: the **first** non-comment line is taken as a
          header if *none* of its fields is a number (e.g.
          ``distance_m,z_m``, the header written by :meth:`to_csv`).  It must
          also have two fields.
        * Distances must be finite and strictly increasing; at least 4 rows.
        * No gap may exceed 10 times the median spacing: this is an **error**
          (resampling across a gap would invent the missing track).

        Processing: the distance is re-referenced to the first sample
        (``s = distance - distance[0]``), so the grid starts at 0.  The data
        are interpolated with a C2 cubic spline through all samples and
        evaluated at ``s_i = i dx`` for ``s_i <= span``.  If the file is
        already uniform (spacings equal to 1e-9 relative) and ``dx`` is None
        or equals that spacing, the samples are kept as they are (so
        :meth:`to_csv` / :meth:`from_csv` round-trips exactly).  Nothing else
        is removed (no detrending, no filtering, no mean removal).
        """
        path = os.fspath(path)
        src = str(path)
        try:
            with open(path, "r", encoding="utf-8-sig") as fh:
                lines = fh.readlines()
        except FileNotFoundError:
            raise SapsInputError("file not found", source=src) from None
        except IsADirectoryError:
            raise SapsInputError("is a directory, not a file", source=src) from None
        except UnicodeDecodeError:
            raise SapsInputError("not a text (UTF-8) file", source=src) from None
        except OSError as exc:
            raise SapsInputError(f"cannot read file: {exc.strerror or exc}",
                                 source=src) from None

        rows: list[int] = []
        dist: list[float] = []
        lev: list[float] = []
        header_seen = False
        first = True
        for lineno, raw in enumerate(lines, start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            fields = [f.strip() for f in line.split(",")] if "," in line else line.split()
            nums = []
            for f in fields:
                try:
                    nums.append(float(f))
                except ValueError:
                    nums.append(None)
            if first and not header_seen and all(v is None for v in nums):
                header_seen = True
                if len(fields) != 2:
                    raise SapsInputError(
                        f"row {lineno}: header has {len(fields)} columns, expected 2",
                        source=src, value=line, allowed="distance_m,z_m")
                continue
            first = False
            if len(fields) != 2:
                raise SapsInputError(
                    f"row {lineno}: expected 2 columns (distance_m,z_m), found {len(fields)}",
                    source=src, value=line)
            for name, f, v in zip(("distance", "vertical level"), fields, nums):
                if v is None:
                    raise SapsInputError(f"row {lineno}: {name} is not a number",
                                         source=src, value=f)
                if not math.isfinite(v):
                    raise SapsInputError(f"row {lineno}: {name} is not finite",
                                         source=src, value=f)
            rows.append(lineno)
            dist.append(nums[0])
            lev.append(nums[1])

        if not rows:
            raise SapsInputError("file contains no data rows", source=src,
                                 allowed="rows 'distance_m,z_m' in metres")
        d = np.asarray(dist)
        zz = np.asarray(lev)
        steps = np.diff(d)
        bad = np.nonzero(steps <= 0.0)[0]
        if bad.size:
            i = int(bad[0]) + 1
            raise SapsInputError(
                f"row {rows[i]}: distance not strictly increasing "
                f"(previous row {rows[i - 1]} has {d[i - 1]!r})",
                source=src, value=float(d[i]))
        if d.size < 4:
            raise SapsInputError(f"only {d.size} data rows", source=src,
                                 value=int(d.size), allowed=">= 4 rows")
        med = float(np.median(steps))
        gaps = np.nonzero(steps > _GAP_FACTOR * med)[0]
        if gaps.size:
            i = int(gaps[0]) + 1
            raise SapsInputError(
                f"row {rows[i]}: gap of {steps[i - 1]:.6g} m before this row is larger "
                f"than {_GAP_FACTOR:g} x the median spacing {med:.6g} m",
                source=src, value=float(d[i]),
                allowed=f"spacing <= {_GAP_FACTOR * med:.6g} m")
        span = float(d[-1] - d[0])
        if dx is None:
            step = med
        else:
            step = _positive("dx", dx, source=src)
            if step > span / 3.0:
                raise SapsInputError("resampling step too large for the file",
                                     source=src, key="dx", value=dx,
                                     allowed=f"0 < dx <= {span / 3.0:.6g} m (span/3)")
        rel = d - d[0]
        if (np.max(np.abs(steps - med)) <= 1e-9 * med
                and abs(step - med) <= 1e-12 * med):
            # already on a uniform grid of the requested step: keep the samples
            return cls(rel, zz, f"csv:{src} (uniform dx={med:.6g} m, "
                                f"distance offset {d[0]:.6g} m)")
        n_pts = int(math.floor(span / step * (1 + 1e-12))) + 1
        xs = np.arange(n_pts) * step
        zs = CubicSpline(rel, zz, bc_type="not-a-knot")(np.minimum(xs, span))
        return cls(xs, zs, f"csv:{src} (resampled dx={step:.6g} m, "
                           f"distance offset {d[0]:.6g} m)")


# --------------------------------------------------------------------------
# synthesis
# --------------------------------------------------------------------------


def _check_grid(length, dx) -> tuple[float, float]:
    return validate.track_grid(length, dx)


def synthesize(name: str, length: float, dx: float, seed, band=None) -> Profile:
    r"""Random-phase harmonic synthesis of a broadband profile.

    .. math::
        z(x_i) = \sum_{k \in K} a_k \cos(2\pi n_k x_i + \varphi_k),\qquad
        a_k = \sqrt{2\,S_n(n_k)\,\Delta n},\quad n_k = k\,\Delta n,

    with :math:`x_i = i\,dx`, ``i = 0 .. N-1``, ``N = ceil(length/dx) + 1``
    (so ``x[-1] >= length``), :math:`\Delta n = 1/L_{tot}`,
    :math:`L_{tot} = N\,dx`, and
    :math:`K = \{k \ge 1 : 1/\lambda_{max} \le n_k \le 1/\lambda_{min}\}`.

    Because every :math:`n_k` is a multiple of :math:`1/L_{tot}`, the sum is
    computed *exactly* on the grid by one inverse real FFT
    (``X_k = (N/2) a_k e^{i\varphi_k}``, ``z = irfft(X, N)``).  Consequences:
    the profile is periodic with period :math:`L_{tot}`, its grid mean of
    :math:`z^2` is exactly :math:`\sum a_k^2/2 = \sum S_n(n_k)\Delta n`, and
    its DFT has no energy outside the band.

    Phases :math:`\varphi_k \sim U(0, 2\pi)` come from
    ``numpy.random.default_rng(seed)``, one per DFT bin ``k = 0 .. N//2``
    drawn in order, so changing the band keeps the phases of the
    remaining harmonics.  Same seed, same arguments -> bit-identical profile.

    Parameters
    ----------
    name : str
        Spectrum name, a key of :data:`SPECTRA`.
    length : float
        Required profile length [m], > 0.
    dx : float
        Grid step [m].  Must satisfy ``0 < dx <= lambda_min/4``: the shortest
        wavelength must be sampled by at least 4 points, otherwise it is
        badly resolved (aliasing at 2 points, poor spline slopes below ~4).
    seed : int
        Non-negative integer seed (or tuple of them).
    band : (float, float), optional
        ``(lambda_min, lambda_max)`` [m] of the synthesized wavelengths.
        Default: the spectrum's validity range, with ``lambda_max`` clipped to
        ``length`` if the profile is shorter than that (recorded in
        ``source``).  An explicit band must satisfy
        ``0 < lambda_min < lambda_max <= length``; it may extend beyond the
        spectrum's validity range (formula extrapolated).

    Returns
    -------
    Profile

    Raises
    ------
    SapsInputError
        Unknown name, non-positive length/dx, ``dx > lambda_min/4``, a band
        the grid/length cannot represent, or a band with no harmonic.
    """
    spec = _get_spectrum(name)
    length, dx = _check_grid(length, dx)
    seed = _seed(seed)
    clipped = False
    if band is None:
        lmin, lmax = spec.band
        if lmax > length:
            lmax, clipped = length, True
    else:
        try:
            lmin, lmax = band
        except (TypeError, ValueError):
            raise SapsInputError("band must be a pair (lambda_min, lambda_max) in m",
                                 key="band", value=band,
                                 allowed="0 < lambda_min < lambda_max <= length") from None
        lmin = _positive("band lambda_min", lmin)
        lmax = _positive("band lambda_max", lmax)
        if lmin >= lmax:
            raise SapsInputError("band: lambda_min must be smaller than lambda_max",
                                 key="band", value=band,
                                 allowed="0 < lambda_min < lambda_max")
        if lmax > length * (1 + 1e-12):
            raise SapsInputError(
                "band: lambda_max longer than the profile cannot be represented",
                key="band lambda_max", value=lmax, allowed=f"<= length = {length:.6g} m")
    if dx > lmin / 4.0 * (1 + 1e-12):
        raise SapsInputError(
            "grid step too coarse for the shortest wavelength "
            "(needs >= 4 samples per lambda_min)",
            key="dx", value=dx, allowed=f"0 < dx <= lambda_min/4 = {lmin / 4.0:.6g} m")

    n_pts = _n_grid(length, dx)
    L_tot = n_pts * dx
    dn = 1.0 / L_tot
    k_lo = max(1, int(math.ceil(L_tot / lmax - 1e-9)))
    k_hi = min(int(math.floor(L_tot / lmin + 1e-9)), (n_pts - 1) // 2)
    if k_hi < k_lo and clipped:            # the default band, clipped to a short profile
        raise SapsInputError(
            f"profile too short for the spectrum's band ({spec.band[0]:g}-{spec.band[1]:g} m, "
            f"clipped to {lmin:g}-{lmax:g} m): no harmonic of its period", key="length",
            value=length, allowed=f"a length of about {2 * lmin:g} m or more, or a band")
    if k_hi < k_lo:
        raise SapsInputError("band contains no harmonic of the profile period",
                             key="band", value=(lmin, lmax),
                             allowed=f"a band containing some n = k/{L_tot:.6g} 1/m")
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=n_pts // 2 + 1)
    k = np.arange(k_lo, k_hi + 1)
    a = np.sqrt(2.0 * spec.func(k * dn) * dn)
    X = np.zeros(n_pts // 2 + 1, dtype=complex)
    X[k] = 0.5 * n_pts * a * np.exp(1j * phases[k])
    z = np.fft.irfft(X, n_pts)
    x = np.arange(n_pts) * dx
    note = ", lambda_max clipped to length" if clipped else ""
    return Profile(x, z, f"{name} band {lmin:g}-{lmax:g} m{note}, seed {seed}, "
                         f"dx {dx:g} m, period {L_tot:.10g} m")


#: Slab length of the CRTS slab track [m] (parameters.md §3.5).
SLAB_LENGTH = 5.45
#: Default slab harmonic amplitudes a1, a2 = a1/3, a3 = a1/6 [m].
SLAB_AMPLITUDES = (1e-4, 1e-4 / 3.0, 1e-4 / 6.0)
#: Largest slab harmonic amplitude accepted [m]: 40 times the largest measured
#: slab-period component of 0.5 mm (a value in mm given as m is refused); the
#: limit of every rail harmonic (saps.validate).
SLAB_AMPLITUDE_MAX = validate.HARMONIC_AMPLITUDE_MAX
#: Default relative per-slab amplitude jitter (standard deviation).
SLAB_JITTER = 0.2
#: Phases used by track specs: every harmonic crosses zero at the slab joints
#: (sine harmonics), so the per-slab jitter does not put steps in the height
#: at the joints; a step would make the spline slope, and so Zw', spike at
#: every joint by an amount that depends on dx (up to 0.07 m/s at 230 km/h).
SLAB_PHASES = (-np.pi / 2,) * 3


def slab_profile(x, slab_length: float = SLAB_LENGTH,
                 amplitudes: Sequence[float] = SLAB_AMPLITUDES,
                 jitter: float = SLAB_JITTER, seed=0, phases=None) -> np.ndarray:
    r"""Periodic slab-track component with per-slab amplitude jitter.

    .. math::
        z_p(x) = \sum_{m=1}^{M} a_m (1 + \varepsilon_j)
                 \cos\!\left(\frac{2\pi m x}{L_s} + \varphi_m\right),
        \qquad j = \lfloor x / L_s \rfloor,\quad
        \varepsilon_j \sim N(0, \mathrm{jitter}^2).

    One :math:`\varepsilon_j` per slab, shared by all harmonics and constant
    within the slab.  Each harmonic contributes variance
    :math:`a_m^2 (1+\mathrm{jitter}^2)/2` on average at
    :math:`n = m/L_s` (spread into side lines by the jitter).

    Random numbers: ``rng = default_rng(seed)``; if ``phases`` is None the
    M phases :math:`\varphi_m \sim U(0, 2\pi)` are drawn first, then
    :math:`\varepsilon_0, \varepsilon_1, \dots` in slab order.  The jitter of
    slab ``j`` therefore does not depend on ``x`` or on ``jitter`` (it is
    ``jitter`` times the same standard normal), and ``jitter = 0`` gives the
    same phases.

    Note: with jitter, ``z_p`` jumps at slab joints by
    :math:`\sum_m a_m (\varepsilon_j - \varepsilon_{j-1}) \cos\varphi_m`
    (tens of micrometres for the defaults).  ``phases = [-pi/2] * M`` puts
    every harmonic at a zero crossing at the joints and makes ``z_p``
    continuous.

    Parameters
    ----------
    x : array_like
        Distances [m], finite, >= 0.
    slab_length : float
        :math:`L_s` [m], > 0 (default 5.45).
    amplitudes : sequence of float
        :math:`a_1 .. a_M` [m], each >= 0 (default 1e-4, 1e-4/3, 1e-4/6).
    jitter : float
        Standard deviation of :math:`\varepsilon_j`, >= 0 (default 0.2).
    seed : int
        Seed for ``numpy.random.default_rng`` (non-negative int or tuple).
    phases : sequence of float, optional
        Explicit :math:`\varphi_m` [rad] (length M); default random.

    Returns
    -------
    ndarray
        :math:`z_p` [m], same shape as ``x``.
    """
    L_s = _positive("slab_length", slab_length)
    jit = _real("jitter", jitter, allowed=">= 0")
    if jit < 0:
        raise SapsInputError("'jitter' must be >= 0", key="jitter", value=jitter,
                             allowed=">= 0")
    try:
        amps = [float(a) for a in amplitudes]
    except (TypeError, ValueError):
        raise SapsInputError("amplitudes must be a sequence of numbers", key="amplitudes",
                             value=amplitudes, allowed="a_m >= 0 [m]") from None
    if not amps or any(not math.isfinite(a) or a < 0 or a > SLAB_AMPLITUDE_MAX for a in amps):
        raise SapsInputError("slab amplitudes must be finite, >= 0 and <= "
                             f"{SLAB_AMPLITUDE_MAX:g} m", key="amplitudes",
                             value=tuple(amplitudes),
                             allowed=f"one or more 0 <= a_m <= {SLAB_AMPLITUDE_MAX:g} m")
    seed = _seed(seed)
    xs = np.asarray(x, dtype=float)
    if xs.size and (not np.all(np.isfinite(xs)) or xs.min() < 0):
        raise SapsInputError("x must be finite and >= 0", key="x",
                             value=float(xs[~(np.isfinite(xs) & (xs >= 0))].ravel()[0]),
                             allowed=">= 0 m")
    rng = np.random.default_rng(seed)
    M = len(amps)
    if phases is None:
        phi = rng.uniform(0.0, 2.0 * np.pi, size=M)
    else:
        phi = np.asarray(phases, dtype=float).ravel()
        if phi.size != M or not np.all(np.isfinite(phi)):
            raise SapsInputError("phases must be M finite numbers", key="phases",
                                 value=phases, allowed=f"{M} values [rad]")
    j = np.floor(xs / L_s).astype(np.int64)
    n_slabs = int(j.max()) + 1 if j.size else 0
    eps = jit * rng.standard_normal(n_slabs)
    z = np.zeros_like(xs)
    for m, (a, p) in enumerate(zip(amps, phi), start=1):
        z += a * np.cos(2.0 * np.pi * m * xs / L_s + p)
    if j.size:
        z *= 1.0 + eps[j]
    return z


def harmonic_profile(length: float, dx: float, wavelength: float, amplitude: float,
                     phase: float = 0.0) -> Profile:
    r"""A pure cosine :math:`z(x) = a \cos(2\pi x/\lambda + \varphi)`.

    Parameters
    ----------
    length, dx : float
        Grid as in :func:`synthesize`: ``x_i = i dx`` up to ``x[-1] >= length``.
    wavelength : float
        :math:`\lambda` [m], > 0, with ``dx <= lambda/4`` (use
        ``dx <= lambda/20`` for slopes accurate to ~1e-5 relative).
    amplitude : float
        :math:`a` [m] (any finite value).
    phase : float
        :math:`\varphi` [rad].
    """
    length, dx = _check_grid(length, dx)
    lam = _positive("wavelength", wavelength)
    amp = _real("amplitude", amplitude, allowed="finite [m]")
    ph = _real("phase", phase, allowed="finite [rad]")
    if dx > lam / 4.0 * (1 + 1e-12):
        raise SapsInputError("grid step too coarse for the wavelength", key="dx",
                             value=dx, allowed=f"<= wavelength/4 = {lam / 4.0:.6g} m")
    x = np.arange(_n_grid(length, dx)) * dx
    return Profile(x, amp * np.cos(2.0 * np.pi * x / lam + ph),
                   f"harmonic wavelength {lam:g} m amplitude {amp:g} m phase {ph:g} rad")


# --------------------------------------------------------------------------
# track specification
# --------------------------------------------------------------------------

TRACK_SPEC_GRAMMAR = (
    "SPEC is one of: vehicle (the vehicle file's [track] section, the default) | "
    "NAME | NAME+slab | NAME+slab=A1 | slab | slab=A1 | "
    "harmonic:WAVELENGTH:AMPLITUDE | csv:PATH, where NAME is a spectrum ("
    + ", ".join(SPECTRA) + ") optionally followed by @LMIN:LMAX (wavelength band in m), "
    "A1 the first slab harmonic amplitude in m (a2 = A1/3, a3 = A1/6, jitter 0.2), "
    "all numbers in metres; e.g. 'chinese-ballastless+slab', "
    "'german-low@1:120+slab=2e-4', 'harmonic:5.45:1e-4', 'csv:measured.csv'"
)

#: The default ``--track`` specification: the vehicle file's ``[track]`` section.
DEFAULT_TRACK = "vehicle"


@dataclass(frozen=True)
class TrackSpec:
    """A parsed ``--track`` specification (see :func:`parse_track_spec`).

    Attributes
    ----------
    text : str
        The spec as given (stripped).
    kind : str
        ``"vehicle"`` (the vehicle file's track), ``"spectrum"``,
        ``"spectrum+slab"``, ``"slab"``, ``"harmonic"`` or ``"csv"``.
    spectrum : str or None
        Spectrum name for the two spectrum kinds.
    band : (float, float) or None
        ``(lambda_min, lambda_max)`` [m] from ``@LMIN:LMAX``; None = default.
    slab_a1 : float or None
        First slab amplitude [m] for kinds with a slab component.
    wavelength, amplitude : float or None
        For ``harmonic``.
    path : str or None
        For ``csv``.
    """

    text: str
    kind: str
    spectrum: str | None = None
    band: tuple[float, float] | None = None
    slab_a1: float | None = None
    wavelength: float | None = None
    amplitude: float | None = None
    path: str | None = None

    @property
    def slab_amplitudes(self) -> tuple[float, float, float] | None:
        """``(a1, a1/3, a1/6)`` [m], or None without a slab component."""
        if self.slab_a1 is None:
            return None
        return (self.slab_a1, self.slab_a1 / 3.0, self.slab_a1 / 6.0)


def _spec_error(spec: str, part: str, why: str) -> SapsInputError:
    return SapsInputError(f"bad track spec {spec!r}: {why} in {part!r}", key="track",
                          allowed=TRACK_SPEC_GRAMMAR)


def _spec_float(spec: str, part: str, text: str, what: str, *, positive: bool,
                allow_zero: bool = False) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _spec_error(spec, part, f"{what} is not a number") from None
    if not math.isfinite(v):
        raise _spec_error(spec, part, f"{what} is not finite")
    if positive and (v < 0 or (v == 0 and not allow_zero)):
        raise _spec_error(spec, part, f"{what} must be {'>= 0' if allow_zero else '> 0'}")
    return v


def _parse_slab(spec: str, part: str) -> float:
    if part == "slab":
        return SLAB_AMPLITUDES[0]
    if part.startswith("slab="):
        a1 = _spec_float(spec, part, part[5:], "slab amplitude A1", positive=True,
                         allow_zero=True)
        if a1 > SLAB_AMPLITUDE_MAX:
            raise _spec_error(spec, part, f"slab amplitude A1 must be <= {SLAB_AMPLITUDE_MAX:g} m")
        return a1
    raise _spec_error(spec, part, "expected 'slab' or 'slab=A1'")


def parse_track_spec(spec: str, key: str = "track") -> TrackSpec:
    r"""Parse a ``--track SPEC`` string.

    Grammar (whitespace around the spec is ignored; names are case-sensitive,
    lower case; all numbers are in metres)::

        SPEC     := BROAD | BROAD "+" SLAB | SLAB
                  | "harmonic:" WAVELENGTH ":" AMPLITUDE
                  | "csv:" PATH
        BROAD    := NAME [ "@" LMIN ":" LMAX ]
        SLAB     := "slab" | "slab=" A1
        NAME     := german-low | german-high | chinese-ballastless | fra-1 .. fra-6

    * ``NAME`` -- broadband random profile only (:func:`synthesize`), band
      ``LMIN..LMAX`` if given, else the spectrum's validity range.
    * ``NAME+slab`` -- broadband plus the slab component
      (:func:`slab_profile`, a1 = 1e-4 m, a2 = a1/3, a3 = a1/6, jitter 0.2).
    * ``NAME+slab=A1`` -- the same with a1 = A1 (>= 0).
    * ``slab`` / ``slab=A1`` -- the slab component only.
    * ``harmonic:WAVELENGTH:AMPLITUDE`` -- :func:`harmonic_profile`
      (wavelength > 0).
    * ``csv:PATH`` -- a measured profile, :meth:`Profile.from_csv`; PATH is
      everything after ``csv:`` and is not checked here.

    * ``vehicle`` -- the vehicle file's ``[track]`` section (:data:`DEFAULT_TRACK`):
      its spectrum with the PSD scaled by ``spectrum_scale``, plus the slab
      component with its ``slab_amplitudes`` and ``slab_jitter``; needs
      ``build_profile(..., track=params.track)``.

    Examples: ``vehicle``, ``chinese-ballastless+slab``,
    ``chinese-ballastless+slab=2e-4``, ``german-low@1:120+slab``,
    ``harmonic:5.45:1e-4``, ``csv:data/line.csv``.

    Raises
    ------
    SapsInputError
        Quoting the spec, the bad part and this grammar; named ``key`` (the
        parameter the spec came from).
    """
    try:
        return _parse_track_spec(spec)
    except SapsInputError as exc:
        exc.key = key
        raise


def _parse_track_spec(spec) -> TrackSpec:
    if not isinstance(spec, str):
        raise SapsInputError("track spec must be a string", key="track", value=spec,
                             allowed=TRACK_SPEC_GRAMMAR)
    text = spec.strip()
    if not text:
        raise _spec_error(spec, text, "empty spec")
    if text == "vehicle":
        return TrackSpec(text, "vehicle")
    if text.startswith("csv:"):
        path = text[4:]
        if not path:
            raise _spec_error(spec, text, "missing PATH after 'csv:'")
        return TrackSpec(text, "csv", path=path)
    if text.startswith("harmonic:"):
        parts = text.split(":")
        if len(parts) != 3:
            raise _spec_error(spec, text, "expected harmonic:WAVELENGTH:AMPLITUDE")
        lam = _spec_float(spec, parts[1], parts[1], "WAVELENGTH", positive=True)
        amp = _spec_float(spec, parts[2], parts[2], "AMPLITUDE", positive=False)
        if not validate.WAVELENGTH[0] <= lam <= validate.WAVELENGTH[1]:
            raise _spec_error(spec, parts[1], "WAVELENGTH must be in "
                              f"{validate.WAVELENGTH[0]:g}..{validate.WAVELENGTH[1]:g} m")
        if abs(amp) > validate.HARMONIC_AMPLITUDE_MAX:
            raise _spec_error(spec, parts[2], "AMPLITUDE must be within "
                              f"+-{validate.HARMONIC_AMPLITUDE_MAX:g} m (in m, not mm)")
        return TrackSpec(text, "harmonic", wavelength=lam, amplitude=amp)
    if text == "slab" or text.startswith("slab="):
        return TrackSpec(text, "slab", slab_a1=_parse_slab(text, text))
    parts = text.split("+")
    if len(parts) > 2:
        raise _spec_error(spec, text, "at most one '+slab' allowed")
    broad = parts[0]
    name, at, band_txt = broad.partition("@")
    if name not in SPECTRA:
        raise _spec_error(spec, name or broad, "unknown spectrum name")
    band = None
    if at:
        lims = band_txt.split(":")
        if len(lims) != 2:
            raise _spec_error(spec, "@" + band_txt, "expected @LMIN:LMAX")
        lmin = _spec_float(spec, "@" + band_txt, lims[0], "LMIN", positive=True)
        lmax = _spec_float(spec, "@" + band_txt, lims[1], "LMAX", positive=True)
        if lmin >= lmax:
            raise _spec_error(spec, "@" + band_txt, "LMIN must be smaller than LMAX")
        band = (lmin, lmax)
    if len(parts) == 1:
        return TrackSpec(text, "spectrum", spectrum=name, band=band)
    return TrackSpec(text, "spectrum+slab", spectrum=name, band=band,
                     slab_a1=_parse_slab(spec, parts[1]))


def check_spec_grid(spec: TrackSpec, dx: float, key: str = "track") -> TrackSpec:
    """Refuse a spec whose shortest wavelength the grid step ``dx`` cannot
    resolve (>= 4 points per wavelength, as :func:`synthesize` and
    :func:`harmonic_profile` need), naming the spec's parameter ``key``: a
    run chooses its grid itself, so the spec is what the user must change."""
    if spec.kind == "harmonic":
        lmin, what = spec.wavelength, "the wavelength"
    elif spec.kind in ("spectrum", "spectrum+slab"):
        lmin = spec.band[0] if spec.band else SPECTRA[spec.spectrum].band[0]
        what = "the shortest wavelength of the band"
    else:
        return spec
    if dx > lmin / 4.0 * (1 + 1e-12):
        raise SapsInputError(f"{what}, {lmin:g} m, is shorter than 4 steps of the "
                             f"{dx:g} m track grid", key=key, value=spec.text,
                             allowed=f"wavelengths >= {4 * dx:g} m")
    return spec


def _slab_component(x, L_s, amplitudes, jitter, slab_seed) -> Profile:
    """The slab component (:func:`slab_profile`, sine phases) on the grid ``x``."""
    n_harm = len(amplitudes)
    dx = float(x[1] - x[0]) if len(x) > 1 else 0.0
    if dx > L_s / n_harm / 4.0 * (1 + 1e-12):
        raise SapsInputError("grid step too coarse for the slab harmonics", key="dx",
                             value=dx, allowed=f"<= {L_s / n_harm / 4.0:.6g} m "
                                               f"(L_s/{n_harm}/4)")
    amps = ", ".join(f"{a:g}" for a in amplitudes)
    return Profile(x, slab_profile(x, slab_length=L_s, amplitudes=amplitudes, jitter=jitter,
                                   seed=slab_seed, phases=SLAB_PHASES[:1] * n_harm),
                   f"slab L_s={L_s:g} m a=({amps}) m, jitter {jitter:g}, sine "
                   f"phases (continuous at joints), seed {slab_seed}")


def _vehicle_track(track, length, dx, seed, slab_seed) -> Profile:
    """The vehicle file's track: ``sqrt(spectrum_scale)`` x the broadband
    profile of ``spectrum`` plus the slab component of its ``[track]`` values."""
    broad = synthesize(track.spectrum, length, dx, seed)
    if track.spectrum_scale != 1.0:
        broad = Profile(broad.x, broad.z * math.sqrt(track.spectrum_scale),
                        f"{broad.source}, PSD x {track.spectrum_scale:g}")
    slab = _slab_component(broad.x, _positive("slab_length", track.slab_length),
                           [float(a) for a in track.slab_amplitudes], float(track.slab_jitter),
                           slab_seed)
    return broad + slab


def build_profile(spec, length: float, dx: float, seed,
                  slab_length: float = SLAB_LENGTH, track=None) -> Profile:
    r"""Build the profile described by a track spec.

    Parameters
    ----------
    spec : str or TrackSpec
        See :func:`parse_track_spec`.
    length : float
        Required length [m] (e.g. from :func:`required_length`).
    dx : float
        Grid step [m] (for ``csv:`` the resampling step).
    seed : int
        Seed.  The broadband part uses ``default_rng(seed)`` (exactly
        :func:`synthesize`), the slab part ``default_rng((seed, 1))``, so the
        two are independent streams.
    slab_length : float
        Slab spacing L_s [m] of the slab component (default 5.45 m).
    track : saps.params.Track, optional
        The vehicle file's ``[track]`` section: needed for the spec
        ``vehicle`` (the default track), and its ``slab_length`` replaces
        ``slab_length`` for the other specs.

    Returns
    -------
    Profile
        On the grid ``x_i = i dx``, ``x[-1] >= length`` (for ``csv:`` the file's
        own span, which must be >= length).

    Raises
    ------
    SapsInputError
        Bad spec, bad grid, or a CSV profile shorter than ``length``.
    """
    ts = spec if isinstance(spec, TrackSpec) else parse_track_spec(spec)
    length, dx = _check_grid(length, dx)
    seed = _seed(seed)
    slab_seed = (*seed, 1) if isinstance(seed, tuple) else (seed, 1)
    if ts.kind == "vehicle":
        if track is None:
            raise SapsInputError("the track spec 'vehicle' needs the vehicle file's [track] "
                                 "section", key="track", value="vehicle",
                                 allowed="build_profile(..., track=params.track)")
        return _vehicle_track(track, length, dx, seed, slab_seed)
    if track is not None:
        slab_length = track.slab_length
    if ts.kind == "csv":
        prof = Profile.from_csv(ts.path, dx=dx)
        if prof.length < length * (1 - 1e-9):
            raise SapsInputError(
                f"measured profile is {prof.length:.6g} m long, shorter than needed",
                source=ts.path, value=prof.length, allowed=f">= {length:.6g} m")
        return prof
    if ts.kind == "harmonic":
        return harmonic_profile(length, dx, ts.wavelength, ts.amplitude)
    if ts.kind == "spectrum":
        return synthesize(ts.spectrum, length, dx, seed, band=ts.band)
    # slab component, alone or on top of a broadband spectrum
    L_s = _positive("slab_length", slab_length)
    broad = (synthesize(ts.spectrum, length, dx, seed, band=ts.band)
             if ts.kind == "spectrum+slab" else None)
    x = broad.x if broad is not None else np.arange(_n_grid(length, dx)) * dx
    slab = _slab_component(x, L_s, ts.slab_amplitudes, SLAB_JITTER, slab_seed)
    return slab if broad is None else broad + slab


# --------------------------------------------------------------------------
# wheelset inputs
# --------------------------------------------------------------------------


def _axles(axle_positions) -> np.ndarray:
    try:
        X = np.atleast_1d(np.asarray(axle_positions, dtype=float))
    except (TypeError, ValueError):
        raise SapsInputError("axle positions must be numbers", key="axle_positions",
                             value=axle_positions) from None
    if X.ndim != 1 or X.size == 0 or not np.all(np.isfinite(X)):
        raise SapsInputError("axle positions must be a non-empty 1-D list of finite numbers",
                             key="axle_positions", value=axle_positions)
    if X.size > 1 and np.any(np.diff(X) >= 0):
        raise SapsInputError(
            "axle positions must be strictly decreasing, front axle first "
            "(X_1 > X_2 > ..., forward positive)",
            key="axle_positions", value=tuple(X.tolist()),
            allowed="e.g. (8.75, 6.25, -6.25, -8.75)")
    return X


def required_length(speed: float, duration: float, axle_positions,
                    margin: float = 10.0) -> float:
    r"""Profile length [m] needed to run ``duration`` seconds at ``speed``.

    .. math:: L = V\,T + (\max_j X_j - \min_j X_j) + \text{margin}

    (the front axle starts at ``s = max X - min X`` and travels ``V T``).

    Parameters
    ----------
    speed : float
        ``V`` [m/s], >= 0.
    duration : float
        ``T`` [s], >= 0.
    axle_positions : sequence of float
        ``X_j`` [m], front axle first (see :func:`wheelset_inputs`).
    margin : float
        Extra length [m], default 10 m.
    """
    v = _real("speed", speed, allowed=">= 0 m/s")
    T = _real("duration", duration, allowed=">= 0 s")
    mg = _real("margin", margin, allowed=">= 0 m")
    if v < 0 or T < 0 or mg < 0:
        raise SapsInputError("speed, duration and margin must be >= 0", key="speed/duration",
                             value=(speed, duration, margin), allowed=">= 0")
    X = _axles(axle_positions)
    return v * T + float(X.max() - X.min()) + mg


def wheelset_inputs(profile: Profile, speed: float, t, axle_positions):
    r"""Vertical rail level and its rate under each axle.

    Axle ``j`` at longitudinal position :math:`X_j` [m] (forward positive,
    front axle first, :math:`X_1 > X_2 > \dots`) is at track distance

    .. math:: s_j(t) = s_0 + V t + X_j, \qquad s_0 = -\min_j X_j,

    so the **rearmost axle starts at s = 0** and the front axle at
    :math:`\max X - \min X`.  Then

    .. math:: Z_{w,j}(t) = z(s_j(t)),\qquad
              \dot Z_{w,j}(t) = V\, \frac{dz}{ds}(s_j(t))

    (spline value and derivative, :meth:`Profile.z_at`,
    :meth:`Profile.slope_at`).  Axle ``j`` sees what axle 1 saw
    :math:`(X_1 - X_j)/V` earlier.

    Parameters
    ----------
    profile : Profile
    speed : float or saps.speed_profile.SpeedProfile
        ``V`` [m/s], >= 0; or a speed varying over time, then
        :math:`V t` is the distance travelled :math:`\int_0^t v` and
        :math:`\dot Z_{w,j} = v(t)\, z'(s_j)`.
    t : array_like
        Times [s], finite, >= 0 (1-D; a scalar is treated as one time).
    axle_positions : sequence of float
        ``X_j`` [m], strictly decreasing.

    Returns
    -------
    Zw, Zw_dot : ndarray
        Shape ``(n_axles, len(t))``, in m and m/s.

    Raises
    ------
    SapsInputError
        Bad speed/times/axles, or the profile too short: the message gives
        the length needed (:func:`required_length`).
    """
    if not isinstance(profile, Profile):
        raise SapsInputError("profile must be a saps.track.Profile", key="profile",
                             value=type(profile).__name__)
    from .speed_profile import SpeedProfile
    varying = isinstance(speed, SpeedProfile)
    v = speed.v_max if varying else _real("speed", speed, allowed=">= 0 m/s")
    if v < 0:
        raise SapsInputError("speed must be >= 0", key="speed", value=speed,
                             allowed=">= 0 m/s")
    X = _axles(axle_positions)
    try:
        tt = np.atleast_1d(np.asarray(t, dtype=float))
    except (TypeError, ValueError):
        raise SapsInputError("times must be numbers", key="t") from None
    if tt.ndim != 1 or not np.all(np.isfinite(tt)) or (tt.size and tt.min() < 0):
        raise SapsInputError("times must be a 1-D array of finite values >= 0", key="t",
                             allowed=">= 0 s")
    s0 = -float(X.min())
    travelled = speed.position(tt) if varying else v * tt
    s = s0 + travelled[None, :] + X[:, None]
    if s.size and s.max() > profile.length * (1 + 1e-12):
        t_max = float(tt.max())
        if varying:                       # as at the mean speed over [0, t_max]
            v = float(speed.position(t_max)) / t_max
        need = required_length(v, t_max, X)
        raise SapsInputError(
            f"track profile too short: {t_max:.6g} s at {v:.6g} m/s with axles spanning "
            f"{float(X.max() - X.min()):.6g} m needs {v * t_max + float(X.max() - X.min()):.6g} m "
            f"(use >= {need:.6g} m)",
            key="profile length", value=profile.length, allowed=f">= {need:.6g} m")
    s = np.minimum(s, profile.length)
    Zw = profile.z_at(s)
    Zw_dot = (speed.speed(tt) if varying else v) * profile.slope_at(s)
    return Zw, Zw_dot
