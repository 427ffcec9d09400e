r"""Running speed that varies over time: a piecewise-linear speed profile.

A profile is given by knots ``(t_i, v_i)`` (times increasing, speeds in m/s);
between knots the speed is linear, before the first knot and after the last
it is constant.  The distance travelled is the exact integral

.. math:: s(t) = \int_0^t v(\tau)\, d\tau,

piecewise quadratic, so a wheelset at longitudinal position :math:`X_j` sees
the rail at :math:`s_0 + s(t) + X_j` (:func:`saps.track.wheelset_inputs`)
and the rate of its rail level is :math:`v(t)\, z'(s)`.

A ramp 150 -> 350 km/h over 60 s is ``SpeedProfile.ramp(150/3.6, 350/3.6,
60.0)``; at the user's edge (CLI) ``parse_speed_profile("150:350:60")``
reads km/h and seconds.

Example
-------
>>> p = SpeedProfile.ramp(10.0, 20.0, 10.0)
>>> float(p.speed(5.0)), float(p.position(10.0))
(15.0, 150.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import validate
from .errors import SapsInputError


@dataclass(frozen=True)
class SpeedProfile:
    """Piecewise-linear speed ``v(t)`` through ``(times, speeds)``, constant outside.

    Parameters
    ----------
    times : tuple of float
        Knot times [s], strictly increasing, finite.
    speeds : tuple of float
        Speeds at the knots [m/s], finite, >= 0.
    """

    times: tuple
    speeds: tuple

    def __post_init__(self):
        t = np.asarray(self.times, float)
        v = np.asarray(self.speeds, float)
        if t.ndim != 1 or t.size < 1 or t.shape != v.shape:
            raise SapsInputError("a speed profile needs as many knot times as speeds (>= 1)",
                                 key="speed profile", value=(self.times, self.speeds))
        if not (np.isfinite(t).all() and np.isfinite(v).all()):
            raise SapsInputError("speed profile knots must be finite", key="speed profile",
                                 value=(self.times, self.speeds))
        if np.any(np.diff(t) <= 0):
            raise SapsInputError("speed profile times must increase strictly",
                                 key="speed profile", value=self.times)
        if np.any(v < 0):
            raise SapsInputError("speed profile speeds must be >= 0", key="speed profile",
                                 value=self.speeds, allowed=">= 0 m/s")
        object.__setattr__(self, "times", tuple(float(x) for x in t))
        object.__setattr__(self, "speeds", tuple(float(x) for x in v))

    @classmethod
    def ramp(cls, v_start: float, v_end: float, duration: float, start: float = 0.0,
             key: str = "speed profile"):
        """Linear ramp from ``v_start`` to ``v_end`` [m/s] over ``duration`` [s]
        beginning at ``start`` [s]."""
        if not (duration > 0) or not np.isfinite(duration):
            raise SapsInputError("ramp duration must be > 0", key=key,
                                 value=duration, allowed="> 0 s")
        return cls((start, start + duration), (v_start, v_end))

    @property
    def v_min(self) -> float:
        return min(self.speeds)

    @property
    def v_max(self) -> float:
        return max(self.speeds)

    def delayed(self, lead: float) -> "SpeedProfile":
        """The same profile with ``lead`` seconds of its initial speed in
        front (a simulation's lead-in), times shifted by ``lead``."""
        if lead <= 0:
            return self
        t = np.asarray(self.times) + lead
        if t[0] > 0:
            return SpeedProfile((0.0, *t), (self.speeds[0], *self.speeds))
        return SpeedProfile(tuple(t), self.speeds)

    def speed(self, t) -> np.ndarray:
        """``v(t)`` [m/s] (linear between knots, constant outside)."""
        return np.interp(np.asarray(t, float), self.times, self.speeds)

    def position(self, t) -> np.ndarray:
        """Distance travelled since t = 0, ``int_0^t v`` [m] (exact)."""
        return self._integral(np.asarray(t, float)) - self._integral(np.zeros(()))

    def _integral(self, t):
        """Antiderivative of v, zero at the first knot (any t)."""
        tk = np.asarray(self.times)
        vk = np.asarray(self.speeds)
        cum = np.concatenate([[0.0], np.cumsum(np.diff(tk) * (vk[1:] + vk[:-1]) / 2)])
        tc = np.clip(t, tk[0], tk[-1])
        i = np.clip(np.searchsorted(tk, tc, side="right") - 1, 0, max(len(tk) - 2, 0))
        if len(tk) == 1:
            inside = np.zeros_like(tc)
        else:
            dt = tc - tk[i]
            slope = (vk[i + 1] - vk[i]) / (tk[i + 1] - tk[i])
            inside = cum[i] + vk[i] * dt + 0.5 * slope * dt**2
        return inside + vk[0] * np.minimum(t - tk[0], 0) + vk[-1] * np.maximum(t - tk[-1], 0)


def parse_speed_profile(text: str, key: str = "speed_profile") -> SpeedProfile:
    """``"V0:V1:T"`` (km/h, km/h, s) -> a ramp; ``"V0:V1:T:T0"`` starts at T0 s."""
    parts = text.split(":")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        raise SapsInputError("speed profile must be numbers V0:V1:T", key=key, value=text,
                             allowed="KMH:KMH:SECONDS[:START], e.g. 150:350:60") from None
    if len(vals) not in (3, 4) or not all(np.isfinite(vals)):
        raise SapsInputError("speed profile must be V0:V1:T or V0:V1:T:T0", key=key,
                             value=text, allowed="KMH:KMH:SECONDS[:START], e.g. 150:350:60")
    v0, v1, T = vals[:3]
    t0 = vals[3] if len(vals) == 4 else 0.0
    lo, hi = validate.SPEED_KMH
    if not (lo <= v0 <= hi and lo <= v1 <= hi):
        raise SapsInputError("ramp speeds out of range", key=key, value=text,
                             allowed=f"V0 and V1 in {lo:g}..{hi:g} km/h (the models' speeds)")
    if t0 < 0:
        raise SapsInputError("ramp start must be >= 0", key=key, value=text, allowed=">= 0 s")
    return SpeedProfile.ramp(v0 / 3.6, v1 / 3.6, T, start=t0, key=key)
