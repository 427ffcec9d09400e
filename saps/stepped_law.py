r"""A controller's linear law on the ideal semi-active dampers, stepped one
sample at a time as two matrix products and Eq. 2's clip.

A plant that cannot fold the law into its own state update (the nonlinear
detailed plant, whose step hook calls the controller every sample) steps a
:class:`saps.linear_controller.LinearLaw` with :class:`SteppedLaw` instead
of the step object: the same law as :class:`saps.damper.SAPSController` or
:class:`saps.linear_controller.LinearSAPSController` steps it (to the
rounding of the order of the sums), in a third of the array calls.

Eq. 2 with the signed bounds ``p = -d_min v``, ``q = -d_max v`` is a clip
about their mid-point ``c v`` (``c = -(d_min + d_max)/2``) by the half-width
``r |v|`` (``r = (d_max - d_min)/2``)::

    F_d = clip(F_ref, min(p, q), max(p, q)) = c v + y,
    y   = clip(g, -|b|, |b|),   g = F_ref - c v,   b = r v

With the sample's vector ``z_k = [xc_k, F_a,k, u_k-1, ys_k, v_k, y_k]``
(controller state, Eq. 3 lag state, the wheelset forces held over the last
period, the 7 accelerations, the damper speeds, and the clipped part) one
sample is::

    [g; b]_k                      = Q z_k        (y_k not used)
    y_k                           = clip(g, -|b|, |b|)
    [xc, F_a, u]_{k+1}, f_k       = G z_k

from the law (``w = [ys; u_k-1]``, ``F_ref = share(u_ref)``)::

    u_ref,k  = Cc xc_k + Dc w_k,        xc_{k+1} = Ac xc_k + Bc w_k
    F_a,k+1  = a F_a,k + (1 - a) F_d,k,  f_k = (1 - m) F_d,k + m F_a,k
    u_k      = S f_k                     (wheelset sums of the held forces)

Everything else a run records (``u_ref``, ``F_d``, ``f``, the estimate
``E xc_{k+1}``) is linear in ``z_k`` too: :meth:`SteppedLaw.outputs` makes
it from the recorded rows after the run (a product over all of them).
"""

from __future__ import annotations

import numpy as np

try:                                   # Eq. 2's clip as one ufunc call (np.clip wraps it in Python)
    from numpy._core.umath import clip as clip_ufunc
except ImportError:                    # numpy < 2
    from numpy.core.umath import clip as clip_ufunc


def law_terms(d, n_inputs: int):
    """What Eq. 2 and 3 of the ideal semi-active dampers ``d``
    (:class:`saps.damper.SemiActiveDampers`) put into a linear update, for
    ``n_inputs`` wheelset forces: ``(S, Sh, a, m, c, r)`` with ``S`` the
    wheelset sums of the damper forces, ``Sh`` each damper's share of its
    wheelset's reference, ``a``, ``m`` the lag's factors (Eq. 3) and ``c``,
    ``r`` the mid-point and half-width factors of Eq. 2's clip (module
    docstring) per damper."""
    nf = d.n
    S = np.zeros((n_inputs, nf))
    S[d._wheelset_of, np.arange(nf)] = 1.0
    c = 0.5 * (d._m_dmin + d._m_dmax)                   # -(d_min + d_max)/2 per damper
    r = 0.5 * (d._m_dmin - d._m_dmax)                   # (d_max - d_min)/2 >= 0
    return S, S.T / d.per_wheelset, d.alpha, d.mean_factor, c, r


class SteppedLaw:
    """:class:`saps.linear_controller.LinearLaw` ``law`` stepped sample by sample.

    ``step(ys, v)`` takes the 7 accelerations and the speeds of the dampers
    and returns the forces to hold over the coming period (a fresh array);
    :attr:`z` is then that sample's vector ``z_k`` (module docstring), which
    is all a run needs to record; :meth:`outputs` gives ``u_ref``,
    ``demand`` (F_d), ``force`` (f) and ``estimate`` of recorded rows, and
    :meth:`finish` hands the end state back to the step object (as if it had
    made every step itself).
    """

    def __init__(self, law):
        d = law.dampers
        Ac, Bc, Cc, Dc = law.Ac, law.Bc, law.Cc, law.Dc
        nc, nf, nu = Ac.shape[0], d.n, Cc.shape[0]
        ns = Bc.shape[1] - nu                               # sensors (w = [ys; u_prev])
        S, Sh, a, m, c, r = law_terms(d, nu)
        # z = [xc, Fa, u, ys, v, y]
        i_a, i_u = nc, nc + nf
        i_y = i_u + nu                                      # (ys)
        i_v = i_y + ns
        i_c = i_v + nf                                      # (y, the clipped part)
        nz = i_c + nf
        Uref = np.zeros((nu, nz))                           # z -> u_ref
        Uref[:, :nc] = Cc
        Uref[:, i_y:i_v] = Dc[:, :ns]
        Uref[:, i_u:i_y] = Dc[:, ns:]
        Fd = np.zeros((nf, nz))                             # z -> F_d = c v + y
        Fd[:, i_v:i_c] = np.diag(c)
        Fd[:, i_c:] = np.eye(nf)
        Q = np.zeros((2 * nf, nz))                          # z -> [g; b]
        Q[:nf] = Sh @ Uref
        Q[:nf, i_v:i_c] -= np.diag(c)
        Q[nf:, i_v:i_c] = np.diag(r)
        Fa = np.zeros((nf, nz))
        Fa[:, i_a:i_u] = np.eye(nf)
        F = (1 - m) * Fd + m * Fa                           # z -> f
        X = np.zeros((nc, nz))                              # z -> xc+
        X[:, :nc] = Ac
        X[:, i_y:i_v] = Bc[:, :ns]
        X[:, i_u:i_y] = Bc[:, ns:]
        G = np.vstack([X, a * Fa + (1 - a) * Fd, S @ F, F])  # z -> [xc, Fa, u]+, f
        self.Q = np.ascontiguousarray(Q)
        self._Gs, self._Gf = np.ascontiguousarray(G[:i_y]), np.ascontiguousarray(G[i_y:])
        self._maps = {"u_ref": Uref, "demand": Fd, "force": F}
        if law.E is not None:
            self._maps["estimate"] = law.E @ X
        self.law = law
        self.n_state, self.nf, self.nz = i_y, nf, nz
        self._cuts = (i_y, i_v, i_c)
        self.reset()

    def reset(self):
        """The state of the step object the law came from: its reset state."""
        # two z buffers, taking turns: a sample reads one and writes the next
        # state into the other, each part through a view made once (the step
        # makes no slice, only the 8 array calls)
        i_y, i_v, i_c = self._cuts
        nf = self.nf
        self._bufs = []
        for _ in range(2):
            z = np.zeros(self.nz)
            gb = np.empty(2 * nf)
            self._bufs.append((z, z[:i_y], z[i_y:i_v], z[i_v:i_c], z[i_c:], gb, gb[:nf], gb[nf:]))
        self._turn = 0
        self._started = False
        self._lo, self._hi = np.empty(nf), np.empty(nf)

    @property
    def z(self) -> np.ndarray:
        """``z_k`` of the last sample (zeros before the first): a view, valid
        until the next :meth:`step` but one."""
        return self._bufs[self._turn][0]

    def step(self, ys, v):
        """One sample: the forces to hold until the next one (Eq. 2, 3)."""
        turn = 1 - self._turn if self._started else 0
        z, _, z_ys, z_v, z_y, gb, g, b = self._bufs[turn]
        z_ys[...] = ys
        z_v[...] = v
        np.dot(self.Q, z, out=gb)                           # (Q has no y columns)
        hi, lo = self._hi, self._lo
        np.absolute(b, out=hi)                              # y in [-r|v|, r|v|]
        np.negative(hi, out=lo)
        clip_ufunc(g, lo, hi, out=z_y)
        np.dot(self._Gs, z, out=self._bufs[1 - turn][1])    # [xc, Fa, u]_{k+1}
        self._turn, self._started = turn, True
        return np.dot(self._Gf, z)                          # f_k

    def outputs(self, Z) -> dict:
        """``u_ref``, ``demand`` (F_d, Eq. 2), ``force`` (f held, Eq. 3) and,
        if the law has one, ``estimate`` (``E xc_{k+1}``) of the rows ``Z``
        (one recorded :attr:`z` per row)."""
        Z = np.asarray(Z, float)
        return {k: Z @ M.T for k, M in self._maps.items()}

    def finish(self):
        """The step object's state after the last sample: the law's ``finish``."""
        if not self._started:
            return
        out = self.outputs(self.z[None, :])
        s_next = self._bufs[1 - self._turn][1]              # [xc, Fa, u]_{k+1}
        nc, nf = self.law.Ac.shape[0], self.nf
        self.law.finish(s_next[:nc].copy(), s_next[nc + nf:].copy(), out["u_ref"][0],
                        out["force"][0], s_next[nc:nc + nf].copy(), out["demand"][0])
