"""Small numerical kernels shared by several stages (private)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

#: eigenvector condition number below which frequency responses use the modal route
_MODAL_COND = 1e6


def freqresp(A, B, C, D, z) -> np.ndarray:
    """Frequency response ``C (z I - A)^{-1} B + D`` at the points ``z``, shape (nz, p, m).

    Evaluated from the state space, never from polynomials: through the
    eigendecomposition of ``A`` when its eigenvectors are well conditioned,
    otherwise by a batched linear solve on the Hessenberg form.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (A, B, C, D))
    z = np.atleast_1d(np.asarray(z, dtype=complex))
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (z.size,) + D.shape).copy()
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < _MODAL_COND:
        Bm = np.linalg.solve(V, B)
        Cm = C @ V
        inv = 1.0 / (z[:, None] - lam[None, :])
        return np.einsum("pi,fi,im->fpm", Cm, inv, Bm) + D
    H, Qh = sla.hessenberg(A, calc_q=True)
    Bh, Ch = Qh.T @ B, C @ Qh
    out = np.empty((z.size,) + D.shape, dtype=complex)
    eye = np.eye(n)
    for start in range(0, z.size, 256):
        zz = z[start:start + 256]
        M = zz[:, None, None] * eye - H
        out[start:start + 256] = Ch @ np.linalg.solve(M, Bh) + D
    return out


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
