"""Small numerical kernels shared by several stages (private)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

#: eigenvector condition number below which the modal route is accurate to ~1e-14
_MODAL_COND = 1e2


def freqresp(A, B, C, D, z) -> np.ndarray:
    """Frequency response ``C (z I - A)^{-1} B + D`` at the points ``z``, shape (nz, p, m).

    Evaluated from the state space, never from polynomials: on the complex
    Schur form ``A = Q T Q^*`` (unitary ``Q``, so backward stable even for
    defective or nearly defective ``A``), by back substitution vectorised over
    the frequencies, ``O(n^2)`` per point. When the eigenvectors of ``A`` are
    very well conditioned the cheaper modal form is used instead.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (A, B, C, D))
    z = np.atleast_1d(np.asarray(z, dtype=complex))
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (z.size,) + D.shape).copy()
    # diagonal balancing (exact: powers of 2) shrinks the error of both routes
    A, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    B, C = B / scale[:, None], C * scale[None, :]
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < _MODAL_COND:
        Bm = np.linalg.solve(V, B)
        inv = 1.0 / (z[:, None] - lam[None, :])
        return np.einsum("pi,fi,im->fpm", C @ V, inv, Bm) + D
    T, Q = sla.schur(A, output="complex")
    Bq = Q.conj().T @ B                      # (n, m)
    X = np.empty((n, z.size, B.shape[1]), dtype=complex)
    for i in range(n - 1, -1, -1):           # (z I - T) X = Bq, T upper triangular
        acc = np.broadcast_to(Bq[i], (z.size, B.shape[1])).copy()
        if i < n - 1:
            acc += np.einsum("j,jfm->fm", T[i, i + 1:], X[i + 1:])
        X[i] = acc / (z - T[i, i])[:, None]
    return np.einsum("pi,ifm->fpm", C @ Q, X) + D


def spectral_radius(A) -> float:
    """Largest eigenvalue modulus of ``A`` (0 for an empty matrix)."""
    A = np.asarray(A, dtype=float)
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def stein(A, Q) -> np.ndarray:
    """Solution ``X`` of the Stein (discrete Lyapunov) equation ``X = A X A^T + Q``."""
    if np.asarray(A).size == 0:
        return np.zeros((0, 0))
    X = sla.solve_discrete_lyapunov(A, Q, method="bilinear" if A.shape[0] > 10 else "direct")
    return (X + X.T) / 2


def block_diag(*mats) -> np.ndarray:
    """Block-diagonal matrix of possibly non-square blocks."""
    return sla.block_diag(*mats) if mats else np.zeros((0, 0))
