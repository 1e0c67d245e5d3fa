"""Small numerical kernels shared by several stages (private)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy import signal

#: eigenvector condition number below which the modal route is accurate to ~1e-14
_MODAL_COND = 1e2


def freqresp(A, B, C, D, z) -> np.ndarray:
    """Frequency response ``C (z I - A)^{-1} B + D`` at the points ``z``, shape (nz, p, m).

    Evaluated from the state space, never from polynomials: on the complex
    Schur form ``A = Q T Q^*`` (unitary ``Q``, so backward stable even for
    defective or nearly defective ``A``), by back substitution vectorised over
    the frequencies, ``O(n^2)`` per point. When the eigenvectors of ``A`` are
    very well conditioned the cheaper modal form is used instead. One call is
    :class:`Response` built and evaluated once; build it yourself to evaluate the
    same system at many separate points.
    """
    return Response(A, B, C, D)(z)


def _resolvent(z, lam) -> np.ndarray:
    """``1 / (z_f - lam_i)``, shape (nz, n): numpy's complex reciprocal in place, three times
    faster than dividing 1.0 by the array (the modal route's cost on dense grids)."""
    w = z[:, None] - lam[None, :]
    return np.reciprocal(w, out=w)


class Response:
    """The frequency response of one state-space system, factorised once (private).

    The balancing, the eigendecomposition and, unless the eigenvectors are very well
    conditioned, the complex Schur form ``A = Q T Q^*`` are computed at construction;
    each evaluation of ``H(z) = C (z I - A)^{-1} B + D`` is then a diagonal scaling
    (modal form, ``H = C V (z I - Λ)^{-1} V^{-1} B + D``) or a triangular solve
    (``H = C Q (z I - T)^{-1} Q^* B + D``), ``O(n^2)`` per point.

    Calling it on an array of points does exactly the arithmetic of :func:`freqresp`;
    :meth:`at` evaluates one point with one LAPACK triangular solve, the same to rounding,
    for root finders that ask for one frequency at a time.
    """

    def __init__(self, A, B, C, D):
        A, B, C, D = (np.asarray(m, dtype=float) for m in (A, B, C, D))
        self.n, self.D = A.shape[0], D
        self.modal = False
        if self.n == 0:
            return
        # diagonal balancing (exact: powers of 2) shrinks the error of both routes
        A, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
        B, C = B / scale[:, None], C * scale[None, :]
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) < _MODAL_COND:
            self.modal = True
            self.lam, self.CV, self.Bm = lam, C @ V, np.linalg.solve(V, B)
            return
        T, Q = sla.schur(A, output="complex")
        self.T, self.Bq, self.CQ = T, Q.conj().T @ B, C @ Q

    def __call__(self, z) -> np.ndarray:
        """``H`` at the points ``z``, shape (nz, p, m)."""
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        D = self.D
        if self.n == 0:
            return np.broadcast_to(D.astype(complex), (z.size,) + D.shape).copy()
        if self.modal:
            inv = _resolvent(z, self.lam)
            return np.einsum("pi,fi,im->fpm", self.CV, inv, self.Bm) + D
        n, T, Bq = self.n, self.T, self.Bq
        X = np.empty((n, z.size, Bq.shape[1]), dtype=complex)
        for i in range(n - 1, -1, -1):           # (z I - T) X = Bq, T upper triangular
            acc = np.broadcast_to(Bq[i], (z.size, Bq.shape[1])).copy()
            if i < n - 1:
                # sum_j T_ij X_j as one BLAS product (einsum's loop was six times slower)
                acc += (T[i, i + 1:] @ X[i + 1:].reshape(n - i - 1, -1)).reshape(acc.shape)
            X[i] = acc / (z - T[i, i])[:, None]
        return np.einsum("pi,ifm->fpm", self.CQ, X) + D

    def siso(self, z) -> np.ndarray:
        """``H`` of a single-input single-output system at the points ``z``, shape (nz,).

        The modal route as one matrix-vector product (the same to rounding as
        :meth:`__call__`, several times faster on dense grids); the Schur route as there.
        """
        if self.n and self.modal:
            z = np.atleast_1d(np.asarray(z, dtype=complex))
            return _resolvent(z, self.lam) @ (self.CV[0] * self.Bm[:, 0]) \
                + self.D[0, 0]
        return self(z)[:, 0, 0]

    def at(self, z: complex) -> np.ndarray:
        """``H(z)`` at one point, shape (p, m)."""
        z = complex(z)
        if self.n == 0:
            return self.D.astype(complex)
        if self.modal:
            return (self.CV / (z - self.lam)) @ self.Bm + self.D
        # (T - z I) X = -Bq: one back substitution in LAPACK (trtrs)
        try:
            X = sla.solve_triangular(self.T - z * np.eye(self.n), -self.Bq, check_finite=False)
        except np.linalg.LinAlgError:        # z on an eigenvalue: the inf/nan of __call__
            return self(z)[0]
        return self.CQ @ X + self.D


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


def lagged_gram(y, n_lags):
    """``G = H^T H`` of the block Hankel matrix ``H`` whose row ``t`` is
    ``[y_t, .., y_{t+n_lags-1}]`` (``j = n_steps - n_lags + 1`` rows), shape
    (n_lags m, n_lags m), without forming ``H`` (used by the outliers' AR fit too).

    Block ``(s, u)`` is ``G_su = sum_{t=0}^{j-1} y_{t+s} y_{t+u}^T``: a window of ``j``
    samples shifted by one from block ``(s - 1, u - 1)``, so
    ``G_su = G_{s-1,u-1} + y_{s-1+j} y_{u-1+j}^T - y_{s-1} y_{u-1}^T``. The first block row is
    the cross-correlation of ``y_0 .. y_{j-1}`` with ``y`` at the ``n_lags`` lags; the others
    follow by that recursion (rounding grows like ``s`` ulps of ``max |y|^2``, far below the
    ``j`` times larger entries).
    """
    n_steps, m = y.shape
    n2 = n_lags
    j = n_steps - n2 + 1
    G = np.empty((n2, m, n2, m))
    # the first block row, G_0u[a, b] = sum_t y_t[a] y_{t+u}[b] for all lags u at once:
    # scipy's cross-correlation (by FFT at these lengths, rounding ~1e-16 of max |G|)
    for a in range(m):
        for b in range(m):
            G[0, a, :, b] = signal.correlate(y[:, b], y[:j, a], mode="valid")
    z_in = y[j:j + n2 - 1].reshape(-1)               # samples entering the window
    z_out = y[:n2 - 1].reshape(-1)                   # samples leaving it
    D = (np.outer(z_in, z_in) - np.outer(z_out, z_out)).reshape(n2 - 1, m, n2 - 1, m)
    for s in range(1, n2):
        G[s, :, 1:] = G[s - 1, :, :-1] + D[s - 1]
        G[s, :, 0] = G[0, :, s].T
    G = G.reshape(n2 * m, n2 * m)
    return (G + G.T) / 2
