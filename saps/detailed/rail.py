"""The rail input of the detailed model: rail level and rate under each axle.

The contact (and prescribed-wheelset) user functions read the rail through a
:class:`RailHolder`, never through the model: see
``DetailedModel._rail_holder`` for why.
"""

from __future__ import annotations

import numpy as np


def faded_inputs(profile, speed, t, axle_positions, ramp):
    """Rail level and rate under each axle at times ``t`` (``saps.track.wheelset_inputs``)
    with the irregularity faded in by a half-cosine ``w(t) = (1 - cos(pi t/ramp))/2``
    over ``ramp`` seconds: ``Z w`` and ``dZ w + Z w'``.  Returns ``(z, dz)``, axles
    first."""
    from .. import track
    zw, dzw = track.wheelset_inputs(profile, speed, t, axle_positions)
    if ramp > 0:
        u = np.clip(t / ramp, 0.0, 1.0)
        w = 0.5 * (1 - np.cos(np.pi * u))
        dw = np.where(u < 1.0, 0.5 * np.pi / ramp * np.sin(np.pi * u), 0.0)
        dzw = dzw * w + zw * dw
        zw = zw * w
    return zw, dzw


class Rail:
    """Rail level and rate under each axle on a uniform time grid.

    The contact user functions read it by linear interpolation (plain Python
    lists: this runs ~50 times per step); the grid step is the time step, so
    the solver's evaluation times are grid points.  The irregularity is
    faded in by a half-cosine over ``ramp`` seconds.
    """

    def __init__(self, n_axles: int):
        self.h = 1.0
        self.n = 2
        self._set(np.zeros((2, n_axles)), np.zeros((2, n_axles)))

    def _set(self, z, dz):
        self.z, self.dz = np.asarray(z, float), np.asarray(dz, float)
        self._zl, self._dzl = self.z.T.tolist(), self.dz.T.tolist()
        self._inv_h = 1.0 / self.h
        self._last = self.n - 1
        # [z_1..z_n, dz_1..dz_n] of every grid point in one flat list, for
        # :meth:`row` and :meth:`levels` (one list: a list per grid point
        # would cost ~0.1 s per minute of run to build)
        self._axles = self.z.shape[1]
        self._flat = np.hstack([self.z, self.dz]).ravel().tolist()

    @classmethod
    def from_profile(cls, profile, speed, axle_positions, t_end, h, ramp):
        self = cls(len(axle_positions))
        n = int(np.ceil(t_end / h)) + 3
        zw, dzw = faded_inputs(profile, speed, np.arange(n) * h, axle_positions, ramp)
        self.h, self.n = h, n
        self._set(zw.T, dzw.T)
        return self

    def at(self, t: float, j: int):
        s = t * self._inv_h
        i = int(s)
        z, dz = self._zl[j], self._dzl[j]
        if i >= self._last:
            return z[-1], dz[-1]
        if i < 0:
            return z[0], dz[0]
        w = s - i
        return z[i] + w * (z[i + 1] - z[i]), dz[i] + w * (dz[i + 1] - dz[i])

    def row(self, t: float) -> list:
        """``[z_1..z_n, dz_1..dz_n]`` (every axle) at ``t``: :meth:`at` for all
        axles at once, with the same arithmetic (the fast path's pre-step)."""
        s = t * self._inv_h
        i = int(s)
        m, f = 2 * self._axles, self._flat
        if i >= self._last:
            return f[-m:]
        if i < 0:
            return f[:m]
        w = s - i
        return [a + w * (b - a) for a, b in zip(f[i * m:(i + 1) * m], f[(i + 1) * m:(i + 2) * m])]

    def levels(self, t: float) -> tuple:
        """``([z_1..z_n], [dz_1..dz_n])`` (every axle) at ``t``: :meth:`row`
        as two lists; on a grid point the grid values themselves, without
        interpolating (the fast path's pre-step).  The solver's times are
        the grid points ``k h`` up to the round-off of adding up the steps
        (~1e-10 s after a minute): within 1e-6 h counts as on the grid."""
        s = t * self._inv_h
        k = int(s + 0.5)
        n = self._axles
        if abs(s - k) < 1e-6 and 0 <= k <= self._last:
            i, f = 2 * n * k, self._flat
            return f[i:i + n], f[i + n:i + 2 * n]
        r = self.row(t)
        return r[:n], r[n:]

    def at_times(self, t, j: int):
        """(level, rate) under axle ``j`` at the times ``t`` (array): :meth:`at`
        vectorised, with the same arithmetic."""
        s = np.asarray(t, float) * self._inv_h
        i = np.clip(np.floor(s).astype(int), 0, self._last)
        w = np.where(s < 0, 0.0, s - i)
        w = np.where(i >= self._last, 0.0, w)
        i1 = np.minimum(i + 1, self._last)
        z, dz = self.z[:, j], self.dz[:, j]
        return z[i] + w * (z[i1] - z[i]), dz[i] + w * (dz[i1] - dz[i])


class RailHolder:
    """The current :class:`Rail` of a model (see ``DetailedModel._rail_holder``)."""

    __slots__ = ("current",)

    def __init__(self):
        self.current = None
