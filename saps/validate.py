r"""One validation layer: every check of a number, a name, a path and every
limit of saps, written once.

Each check takes the *parameter's* name (``"speed_kmh"``, ``"duration"``,
``"length"``) and the value, returns the value in its checked form, and
raises :class:`saps.errors.SapsInputError` naming the parameter, the value
and what is allowed.  The CLI re-labels the parameter with the option that
set it (``--speed``), so library code never names a CLI option.

The limits
----------
===================  ======================  =======================================
limit                value                   why
===================  ======================  =======================================
speed                1 .. 400 km/h           the models' validity (creep, track PSD)
time step dt         1e-5 .. 5e-3 s          >= 200 Hz: comfort up to 80 Hz
rate                 200 .. 1e5 Hz           the controller / sampling rate, 1/dt
duration             5 .. 3600 s             one 5 s EN 12299 window .. one hour
lead-in (settle)     0 .. 600 s
track length         <= 500 km               400 km/h for one hour
track grid points    <= 2e7                  ~160 MB per array
cases of a sweep     <= 100 000              a study, not a search of a continuum
floor acceleration   <= 100 m/s^2            10 g at the car-body floor: ride is
                                             < ~3 m/s^2, a run beyond it diverged
rail wavelength      0.01 .. 1000 m          corrugation .. the longest track
                                             wavelengths (harmonic tracks, scans)
harmonic amplitude   <= 0.02 m               40 x the largest measured slab-period
                                             component (0.5 mm): a value in mm
                                             given as m is refused
===================  ======================  =======================================

Results
-------
:func:`finite_result` walks a result (numbers, arrays, dicts, lists) and
raises :class:`saps.errors.ComputationError` naming the first entry that is
NaN or infinite: a number that overflowed is a failed computation, never a
result.

Example
-------
>>> from saps import validate
>>> validate.speed_kmh("speed_kmh", 230)
230.0
>>> validate.positive("amplitude", float("nan"))
Traceback (most recent call last):
...
saps.errors.SapsInputError: key 'amplitude': not finite (got nan); allowed: a finite number > 0
"""

from __future__ import annotations

import math
import numbers
import os
import stat
from pathlib import Path

import numpy as np

from .errors import ComputationError, SapsInputError

SPEED_KMH = (1.0, 400.0)
RATE = (200.0, 1e5)                        # Hz: controller / sampling rate
TIME_STEP = (1.0 / RATE[1], 1.0 / RATE[0])   # s: the same limit, 1e-5 .. 5e-3 s
DURATION = (5.0, 3600.0)                   # s
SETTLE = (0.0, 600.0)                      # s
TRACK_LENGTH_MAX = 5e5                     # m
WAVELENGTH = (0.01, 1000.0)                # m: a rail harmonic's wavelength
HARMONIC_AMPLITUDE_MAX = 0.02              # m: a rail harmonic's amplitude
TRACK_POINTS_MAX = 20_000_000
CASES_MAX = 100_000
#: m/s^2: a car-body floor acceleration above this is a diverged run (an
#: unstable closed loop on a linear plant grows without bound but stays finite
#: for a long time), never a ride-comfort result
FLOOR_ACCELERATION_MAX = 100.0


# ------------------------------------------------------------------ numbers
def real(name: str, value, *, allowed: str = "a finite number") -> float:
    """``value`` as a finite float (not a bool, not NaN, not inf)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise SapsInputError("not a real number", key=name, value=value, allowed=allowed)
    v = float(value)
    if not math.isfinite(v):
        raise SapsInputError("not finite", key=name, value=value, allowed=allowed)
    return v


def wavelength(name: str, value) -> float:
    """A rail harmonic's wavelength in m, :data:`WAVELENGTH`."""
    return in_range(name, value, *WAVELENGTH, unit="m", what="wavelength out of range")


def harmonic_amplitude(name: str, value, *, allow_zero: bool = False) -> float:
    """A rail harmonic's amplitude in m, > 0 (``allow_zero``: >= 0) and at most
    :data:`HARMONIC_AMPLITUDE_MAX`."""
    return in_range(name, value, 0.0, HARMONIC_AMPLITUDE_MAX, lo_open=not allow_zero,
                    unit="m", what="amplitude out of range (in m, not mm?)")


def in_range(name: str, value, lo: float | None = None, hi: float | None = None, *,
             lo_open: bool = False, hi_open: bool = False, unit: str = "",
             what: str = "out of range") -> float:
    """A finite float in ``[lo, hi]`` (``lo_open``/``hi_open``: strict bounds)."""
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None and not (lo_open or hi_open):
        allowed = f"{lo:g}..{hi:g}{u}"
    else:
        bits = []
        if lo is not None:
            bits.append(f"{'>' if lo_open else '>='} {lo:g}{u}")
        if hi is not None:
            bits.append(f"{'<' if hi_open else '<='} {hi:g}{u}")
        allowed = " and ".join(bits) or "a finite number"
    v = real(name, value, allowed=f"a finite number, {allowed}" if lo is not None or hi is not None
             else allowed)
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise SapsInputError(what, key=name, value=value, allowed=allowed)
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise SapsInputError(what, key=name, value=value, allowed=allowed)
    return v


def positive(name: str, value, unit: str = "") -> float:
    """A finite float > 0."""
    return in_range(name, value, 0.0, lo_open=True, unit=unit, what="must be positive")


def non_negative(name: str, value, unit: str = "") -> float:
    """A finite float >= 0."""
    return in_range(name, value, 0.0, unit=unit, what="must not be negative")


def integer(name: str, value, lo: int | None = 0, hi: int | None = None) -> int:
    """An int (numpy ints too, not bools, not floats) in ``[lo, hi]``."""
    allowed = (f"an integer {lo}..{hi}" if lo is not None and hi is not None
               else f"an integer >= {lo}" if lo is not None else "an integer")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise SapsInputError("not an integer", key=name, value=value, allowed=allowed)
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise SapsInputError("out of range", key=name, value=value, allowed=allowed)
    return v


def choice(name: str, value, choices) -> str:
    """One of ``choices`` (exact match)."""
    choices = list(choices)
    if value not in choices:
        raise SapsInputError("unknown value", key=name, value=value,
                             allowed=", ".join(map(str, choices)))
    return value


# ------------------------------------------------------------------ the limits
def speed_kmh(name: str, value) -> float:
    """A vehicle speed in km/h, :data:`SPEED_KMH`."""
    return in_range(name, value, *SPEED_KMH, unit="km/h", what="speed out of range")


def speed(name: str, value) -> float:
    """A vehicle speed in m/s (the same limit, :data:`SPEED_KMH`, stated in km/h)."""
    v = real(name, value, allowed=f"{SPEED_KMH[0]:g}..{SPEED_KMH[1]:g} km/h")
    speed_kmh(name, round(v * 3.6, 6))
    return v


def time_step(name: str, value) -> float:
    """A time step in s, :data:`TIME_STEP`."""
    return in_range(name, value, *TIME_STEP, unit="s (>= 200 Hz sampling for comfort up to 80 Hz)",
                    what="time step out of range")


def rate(name: str, value) -> float:
    """A controller / sampling rate in Hz: 1/rate is a :func:`time_step`."""
    return in_range(name, value, *RATE, unit="Hz", what="rate out of range")


def duration(name: str, value) -> float:
    """A simulated duration in s, :data:`DURATION` (at least one 5 s comfort window)."""
    v = real(name, value, allowed=f"{DURATION[0]:g}..{DURATION[1]:g} s")
    if v < DURATION[0]:
        raise SapsInputError("duration too short for one 5 s comfort window", key=name,
                             value=value, allowed=f">= {DURATION[0]:g} s")
    if v > DURATION[1]:
        raise SapsInputError("duration too long", key=name, value=value,
                             allowed=f"<= {DURATION[1]:g} s")
    return v


def settle(name: str, value) -> float:
    """A lead-in time in s, :data:`SETTLE`."""
    return in_range(name, value, *SETTLE, unit="s", what="lead-in out of range")


def track_grid(length, dx, *, length_name: str = "length", dx_name: str = "dx"):
    """A track length and grid step: finite, > 0, ``dx <= length/3``, the length
    at most :data:`TRACK_LENGTH_MAX` and at most :data:`TRACK_POINTS_MAX` points."""
    length = positive(length_name, length, "m")
    dx = positive(dx_name, dx, "m")
    if length > TRACK_LENGTH_MAX:
        raise SapsInputError("track too long", key=length_name, value=length,
                             allowed=f"<= {TRACK_LENGTH_MAX:g} m (400 km/h for one hour)")
    if dx > length / 3.0:
        raise SapsInputError("grid step too large for the length", key=dx_name, value=dx,
                             allowed=f"0 < {dx_name} <= {length_name}/3 = {length / 3.0:.6g} m")
    if length / dx > TRACK_POINTS_MAX:
        raise SapsInputError("too many track grid points", key=dx_name, value=dx,
                             allowed=f">= {length_name}/{TRACK_POINTS_MAX:.0e} = "
                                     f"{length / TRACK_POINTS_MAX:.3g} m for {length:g} m "
                                     f"(at most {TRACK_POINTS_MAX:.0e} points)")
    return length, dx


def case_count(name: str, n: int) -> int:
    """The number of cases of a sweep (or values of a list), :data:`CASES_MAX`."""
    if n > CASES_MAX:
        raise SapsInputError(f"{n} cases are too many for one sweep", key=name, value=n,
                             allowed=f"<= {CASES_MAX} (split the study, or use coarser steps)")
    return n


def value_list(name: str, text: str) -> list[float]:
    """``A:B:STEP`` (inclusive) or a comma list of finite numbers; at most
    :data:`CASES_MAX` values, counted before any is made."""
    allowed = ("START:STOP:STEP with STEP > 0 and STOP >= START, or a comma list such as "
               "157,230")
    try:
        parts = [float(v) for v in text.split(":" if ":" in text else ",")]
    except ValueError:
        raise SapsInputError("bad list of values", key=name, value=text, allowed=allowed) from None
    if not all(map(math.isfinite, parts)):
        raise SapsInputError("not finite", key=name, value=text, allowed=allowed)
    if ":" not in text:
        return [float(v) for v in parts[:case_count(name, len(parts))]]
    if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
        raise SapsInputError("bad list of values", key=name, value=text, allowed=allowed)
    a, b, step = parts
    n = case_count(name, int(math.floor((b - a) / step + 1e-9)) + 1)
    # a + k step, to 12 significant digits (1:400:0.01 ends at 400, not 400.00000000000034)
    return [float(f"{a + k * step:.12g}") for k in range(n)]


def argument(name: str, check=real, *, many: bool = False):
    """An ``argparse`` type: one number (``many``: a :func:`value_list`), each
    passing ``check(name, value)`` (e.g. :func:`positive`, :func:`speed_kmh`);
    bad input is argparse's error (the option, the value and what is allowed;
    exit 2, no traceback).  For the scripts of ``studies/``."""
    import argparse

    def parse(text):
        try:
            if many:
                return [check(name, v) for v in value_list(name, text)]
            try:
                v = float(text)
            except ValueError:
                raise SapsInputError("not a number", key=name, value=text,
                                     allowed="a finite number") from None
            return check(name, v)
        except SapsInputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return parse


def no_duplicates(name: str, values) -> list:
    """A list whose entries are distinct (a repeated entry is refused, not merged)."""
    values = list(values)
    seen = set()
    for v in values:
        if v in seen:
            raise SapsInputError("given twice", key=name, value=v, allowed="each value once")
        seen.add(v)
    return values


# ------------------------------------------------------------------ paths
def _kind(mode: int) -> str:
    for test, kind in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a folder"),
                       (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return "not a regular file"


def existing_target(path) -> str | None:
    """``None`` if ``path`` is missing or a regular file, else what it is."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    return None if stat.S_ISREG(st.st_mode) else _kind(st.st_mode)


def output_file(name: str, path) -> Path:
    """A file saps may (re)write: missing, or an existing regular file -- never a
    folder, symbolic link, FIFO or device, which a replace would destroy."""
    path = Path(path)
    kind = existing_target(path)
    if kind is not None:
        raise SapsInputError(f"the output exists and is {kind}", key=name, value=str(path),
                             allowed="a new file or an existing regular file")
    return path


def output_folder(name: str, path) -> Path:
    """A folder saps writes files into: missing (it is created) or a folder."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise SapsInputError("the output exists and is not a folder", key=name,
                             value=str(path), allowed="a folder (created if missing)")
    if not path.exists() and path.is_symlink():
        raise SapsInputError("the output is a dangling symbolic link", key=name,
                             value=str(path), allowed="a folder (created if missing)")
    above = path
    while not above.exists() and above != above.parent:     # the folder that would hold it
        above = above.parent
    if not above.is_dir():
        raise SapsInputError(f"cannot be made: {above} is not a folder", key=name,
                             value=str(path), allowed="a folder (created if missing)")
    return path


def input_file(name: str, path) -> Path:
    """An existing regular file (or a link to one) to read."""
    path = Path(path)
    if not path.exists():
        raise SapsInputError("file not found", key=name, value=str(path),
                             allowed="an existing file")
    if not path.is_file():
        raise SapsInputError("not a regular file", key=name, value=str(path),
                             allowed="an existing file")
    return path


def input_folder(name: str, path, what: str = "a folder") -> Path:
    """An existing folder to read."""
    path = Path(path)
    if not path.is_dir():
        raise SapsInputError("not a folder" if path.exists() else "folder not found", key=name,
                             value=str(path), allowed=what)
    return path


# ------------------------------------------------------------------ results
def finite_result(obj, what: str = "result"):
    """``obj`` unchanged if every number in it is finite, else
    :class:`ComputationError` naming the first entry that is NaN or infinite
    (``what`` and the path of keys/indices, e.g. ``nmvz.centre``)."""
    bad = _first_non_finite(obj, "")
    if bad is not None:
        where, val = bad
        raise ComputationError(f"{what}: {where or 'the value'} is {val} (NaN or overflow; "
                               "the computation is not trustworthy)", what=what)
    return obj


def _first_non_finite(obj, path):
    if isinstance(obj, (bool, np.bool_, str, bytes)) or obj is None:
        return None
    if isinstance(obj, numbers.Real):
        return None if math.isfinite(float(obj)) else (path, float(obj))
    if isinstance(obj, numbers.Complex):
        z = complex(obj)
        return None if math.isfinite(z.real) and math.isfinite(z.imag) else (path, z)
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and not np.isfinite(obj).all():
            flat = np.flatnonzero(~np.isfinite(obj.ravel()))[0]
            idx = np.unravel_index(flat, obj.shape)
            return f"{path}[{', '.join(map(str, idx))}]", obj[idx].item()
        if obj.dtype.kind == "O":
            return _first_non_finite(obj.tolist(), path)
        return None
    if isinstance(obj, dict):
        for k, v in obj.items():
            bad = _first_non_finite(v, f"{path}.{k}" if path else str(k))
            if bad is not None:
                return bad
        return None
    if isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            bad = _first_non_finite(v, f"{path}[{i}]")
            if bad is not None:
                return bad
    return None
