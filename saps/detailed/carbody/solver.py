"""Sparse generalised eigenproblem of the car-body FE model (shift-invert Lanczos)."""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

#: flexible modes of the first Lanczos run when all up to f_max are asked for
FIRST_GUESS = 20


def _v0(n):
    return np.random.default_rng(12345).standard_normal(n)


def _factor(K, M, shift):
    """LU of ``K - shift M`` (``shift < 0``): symmetric positive definite (K
    positive semi-definite, M positive definite), so elimination on the
    diagonal without pivoting is stable, as Cholesky is; with the symmetric
    ordering of ``A^T + A`` it fills less.  Measured on the default car-body
    (79 698 unknowns, one core): factor 6.0 s instead of 7.3, a solve 0.079 s
    instead of 0.101, the whole :func:`solve_modes` 20.0 s instead of 23.7
    against partial pivoting with ``MMD_ATA``; frequencies within 1e-11, modes
    within 1e-14 (``|phi_old^T M phi_new|``)."""
    A = (K - shift * M).tocsc()
    lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A",
                   options={"SymmetricMode": True, "DiagPivotThresh": 0.0})
    return spla.LinearOperator(K.shape, matvec=lu.solve, matmat=lu.solve, dtype=float)


def solve_modes(K, M, n_modes=None, f_max=30.0, n_rigid=6, shift_hz=1.0):
    """Lowest modes of the generalised problem K phi = omega^2 M phi.

    Shift-invert Lanczos (ARPACK) about a small negative shift
    ``-(2 pi shift_hz)^2``, so ``K - shift M`` is positive definite even for
    a free-free K (a zero shift would factorise a singular matrix).

    Parameters
    ----------
    K, M : sparse (N, N)
    n_modes : int, optional
        Number of flexible modes; ``None`` gives all modes up to ``f_max``.
    f_max : float
        Cut-off [Hz] when ``n_modes`` is None.
    n_rigid : int
        Number of rigid-body modes to expect and drop (6 free-free, 0 if
        the model is supported).

    Returns
    -------
    eigenvalues : ndarray (m,)
        omega^2 of the flexible modes [rad^2/s^2], ascending.
    modes : ndarray (N, m)
        M-orthonormal mode shapes.
    rigid_eigenvalues : ndarray (n_rigid,)
    """
    N = K.shape[0]
    shift = -(2 * np.pi * shift_hz) ** 2
    op = _factor(K, M, shift)
    # each restart of ARPACK costs as much as the first run (a new Lanczos
    # basis), so the first guess should reach f_max: 20 flexible modes cover
    # the default car-body, which has 15 below 30 Hz with the converter
    # elastic or rigid (the next at 30.05 and 30.9 Hz).  Measured, one core:
    # the 12 of before ended at 24.7 Hz, 4.5 s for nothing before the 7.4 s
    # run with 22
    k = (n_modes if n_modes is not None else FIRST_GUESS) + n_rigid
    while True:
        k = min(k, N - 2)
        ncv = min(N - 1, max(3 * k, 30))
        vals, vecs = spla.eigsh(K, k=k, M=M, sigma=shift, OPinv=op, which="LM", v0=_v0(N),
                                ncv=ncv, tol=1e-10)
        order = np.argsort(vals)
        vals, vecs = vals[order], vecs[:, order]
        f = np.sqrt(np.abs(vals)) / (2 * np.pi)
        if n_modes is not None or f[-1] > f_max or k >= N - 2:
            break
        k = int(1.6 * k)
    rigid, vals, vecs = vals[:n_rigid], vals[n_rigid:], vecs[:, n_rigid:]
    if n_modes is None:
        keep = np.sqrt(np.abs(vals)) / (2 * np.pi) <= f_max
        vals, vecs = vals[keep], vecs[:, keep]
    return np.abs(vals), vecs, rigid
