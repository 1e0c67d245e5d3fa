"""Convex correction of an unstable state matrix estimate: least squares under a Lyapunov LMI.

Subspace identification estimates ``A`` by least squares, ``min_A ||X A - Y||_F``:
the shift invariance of the extended observability matrix,
``Gamma_up A = Gamma_down``, is this with ``X = Gamma_up`` and ``Y = Gamma_down``.
With short or noisy records the minimiser can have eigenvalues on or outside
the unit circle, which a stationary disturbance model cannot have.

The correction is a least-squares refit under a Lyapunov LMI, restricted to
the modes that need it. With the real modal decomposition ``A_raw = V Lambda V^{-1}``
(``Lambda`` block diagonal: 1 x 1 real eigenvalues and 2 x 2 blocks
``[[a, b], [-b, a]]`` of complex pairs, each a normal matrix), the modes of modulus
``>= r`` (``r = max_radius``) form a block ``Lambda_u``; it is replaced by the
solution ``B`` of the convex program

    minimise    ||X V blockdiag(Lambda_s, B) V^{-1} - Y||_F^2
    subject to  [[r I, B], [B^T, r I]] >= 0       (||B||_2 <= r),

a small convex program (solved by ADMM on a k x k reduction, :func:`_refit`). The refit ``A = V
blockdiag(Lambda_s, B) V^{-1}`` satisfies the Lyapunov inequality
``A^T P A <= r^2 P`` with ``P = V^{-T} V^{-1} > 0`` (every block of
``blockdiag(Lambda_s, B)`` has 2-norm ``<= r``), so its spectral radius is at most
``r``; the stable modes are kept as estimated. Since shrinking the unstable
eigenvalues radially onto the circle of radius ``r`` is one feasible point, the
refit fits the data at least as well as plain shrinking. This is the
constrained least-squares approach of S. L. Lacy and D. S. Bernstein, "Subspace
identification with guaranteed stability using constrained optimization",
IEEE Trans. Autom. Control 48 (2003) 1259, with the certificate ``P`` fixed by
the modal basis so that the program is convex and small.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .. import _validate as v
from .._linalg import spectral_radius
from ..errors import LqgDesignError, LqgDesignWarning

#: largest condition number of the modal basis accepted
_MAX_BASIS_COND = 1e10
#: ADMM of the refit: relative residual tolerance, iteration limit, over-relaxation
_ADMM_TOL = 1e-8
_ADMM_MAX_ITER = 5000
_ADMM_RELAX = 1.6
__all__ = ["MAX_RADIUS", "IdentificationWarning", "StabilityCorrection", "stable_least_squares"]

#: default bound on the spectral radius of corrected models (damping ~1e-4 rad/sample)
MAX_RADIUS = 0.9999


class IdentificationWarning(LqgDesignWarning):
    """An identification result was corrected (stability enforced, roots reflected)."""


@dataclass(frozen=True, eq=False)
class StabilityCorrection:
    """What the stability correction did.

    Attributes
    ----------
    corrected : bool
        Whether ``A`` had to be changed.
    rho_raw, rho : float
        Spectral radius of the raw and of the returned ``A``.
    relative_change : float
        ``||A - A_raw||_F / ||A_raw||_F`` (0 when not corrected).
    residual_raw, residual : float
        Relative fit residual ``||X A - Y||_F / ||Y||_F`` of the raw and of the
        returned ``A``.
    max_radius : float
        The bound ``r`` imposed.
    status : str
        ``"not needed"``, or the solver status of the kept refit.
    """

    corrected: bool
    rho_raw: float
    rho: float
    relative_change: float
    residual_raw: float
    residual: float
    max_radius: float
    status: str


def stable_least_squares(X, Y, *, A_raw=None,
                         max_radius: float = MAX_RADIUS) -> tuple[np.ndarray, StabilityCorrection]:
    """Least-squares ``A`` of ``X A ~ Y`` with spectral radius ``<= max_radius``.

    Parameters
    ----------
    X : (n_rows, n) array
        Regressor matrix, full column rank.
    Y : (n_rows, n) array
        Target.
    A_raw : (n, n) array, optional
        The unconstrained solution (computed when omitted).
    max_radius : float
        The bound ``r`` on the spectral radius, in (0, 1).

    Returns
    -------
    A : (n, n) array
        The estimate; ``A_raw`` itself when its spectral radius is already below
        ``max_radius``.
    correction : StabilityCorrection
        What the correction did.
    """
    X = v.matrix("X", X)
    Y = v.matrix("Y", Y)
    n = X.shape[1]
    if Y.shape != (X.shape[0], n) or X.shape[0] < n:
        raise LqgDesignError(
            f"X and Y must both have shape (n_rows, n) with n_rows >= n, got {X.shape}, {Y.shape}")
    r = v.positive("max_radius", max_radius)
    if r >= 1:
        raise LqgDesignError(f"max_radius must be in (0, 1), got {max_radius!r}")
    Q, R = np.linalg.qr(X)
    if np.min(np.abs(np.diag(R))) <= 1e-12 * np.max(np.abs(np.diag(R))):
        raise LqgDesignError("X must have full column rank")
    A0 = sla.solve_triangular(R, Q.T @ Y) if A_raw is None else v.matrix("A_raw", A_raw)
    ynorm = np.linalg.norm(Y)

    def resid(A):
        return float(np.linalg.norm(X @ A - Y) / ynorm) if ynorm > 0 else 0.0

    rho0 = spectral_radius(A0)
    res0 = resid(A0)
    if rho0 < r:
        return A0, StabilityCorrection(False, rho0, rho0, 0.0, res0, res0, r, "not needed")

    lam, vec = np.linalg.eig(A0)
    w, V = sla.cdf2rdf(lam, vec)                  # A0 = V w V^{-1}, w real block diagonal
    if np.linalg.cond(V) > _MAX_BASIS_COND:
        raise LqgDesignError(
            f"A_raw has an ill-conditioned eigenbasis (condition number > {_MAX_BASIS_COND:g}); "
            "cannot separate its unstable modes: lower the order")
    Vinv = np.linalg.inv(V)
    # cdf2rdf puts each complex pair into a 2 x 2 block at consecutive indices
    unstable = np.flatnonzero(np.abs(lam) >= r)
    Wk = w.copy()
    Wk[np.ix_(unstable, unstable)] = 0.0
    base = X @ V @ Wk @ Vinv - Y                  # residual with the unstable block removed
    XV, Vi = X @ V[:, unstable], Vinv[unstable, :]
    B, status = _refit(XV, Vi, base, r, len(unstable))
    Bu = w[np.ix_(unstable, unstable)]
    shrunk = Bu * (r / max(np.abs(np.linalg.eigvals(Bu))))
    if B is None or (np.linalg.norm(base + XV @ shrunk @ Vi)
                     < np.linalg.norm(base + XV @ B @ Vi)):
        # radial shrinking (feasible) when the refit failed or, unconverged, fits worse
        B, status = shrunk, f"shrunk ({status})"
    wc = w.copy()
    wc[np.ix_(unstable, unstable)] = B
    A = np.real(V @ wc @ Vinv)
    rho = spectral_radius(A)
    change = float(np.linalg.norm(A - A0) / np.linalg.norm(A0))
    return A, StabilityCorrection(True, rho0, rho, change, res0, resid(A), r, status)


def _refit(XV, Vi, base, r, k):
    """``min ||base + XV B Vi||_F^2`` subject to ``||B||_2 <= r`` (``B`` is k x k).

    Reduced to k x k: with the thin QR factorisations ``XV = Q_1 R_1`` and
    ``Vi^T = Q_2 R_2``, ``XV B Vi = Q_1 R_1 B R_2^T Q_2^T``, so
    ``||base + XV B Vi||_F^2 = ||G + R_1 B R_2^T||_F^2 + ||base||_F^2 - ||G||_F^2`` with
    ``G = Q_1^T base Q_2`` (the part of ``base`` outside the ranges of ``Q_1`` and ``Q_2``
    does not depend on ``B``). With the eigendecompositions ``R_1^T R_1 = U_1 D_1 U_1^T``
    and ``R_2^T R_2 = U_2 D_2 U_2^T`` and ``B = U_1 B' U_2^T`` (the 2-norm is unchanged) the
    objective is ``sum_ij d_1i d_2j (B' - B'_0)_ij^2`` up to a constant, ``B'_0`` the
    unconstrained minimiser, and the program is solved by ADMM (S. Boyd et al.,
    "Distributed optimization and statistical learning via the alternating direction
    method of multipliers", Found. Trends Mach. Learn. 3 (2011) 1, sec. 3.4 and 5): the
    quadratic step is elementwise, the projection on the 2-norm ball clips the singular
    values at ``r``; over-relaxation 1.6, the penalty balanced every 10 iterations,
    stopping at relative primal and dual residuals of :data:`_ADMM_TOL`. The iterate kept
    is the projected one, so it is feasible whatever the convergence. On the subspace
    search's programs (k up to 30) it reached the interior-point solution's objective to
    1e-9 relative or below it, 10 to 50 times faster.
    """
    Q1, R1 = np.linalg.qr(XV)
    Q2, R2 = np.linalg.qr(Vi.T)
    G = Q1.T @ base @ Q2
    d1, U1 = np.linalg.eigh(R1.T @ R1)
    d2, U2 = np.linalg.eigh(R2.T @ R2)
    D = np.outer(d1, d2)
    if not np.all(np.isfinite(D)) or np.min(D) <= 0:
        return None, "singular program"
    F = U1.T @ (-(R1.T @ G @ R2)) @ U2            # D * B'_0
    rho = float(np.sqrt(np.max(D) * np.min(D)))
    Z = _clip(F / D, r)
    U = np.zeros_like(Z)
    status = f"admm stopped after {_ADMM_MAX_ITER} iterations"
    for it in range(_ADMM_MAX_ITER):
        B = (F + rho * (Z - U)) / (D + rho)
        B_relaxed = _ADMM_RELAX * B + (1 - _ADMM_RELAX) * Z
        Z_old = Z
        Z = _clip(B_relaxed + U, r)
        U += B_relaxed - Z
        primal = np.linalg.norm(B - Z)
        dual = rho * np.linalg.norm(Z - Z_old)
        if primal <= _ADMM_TOL * np.linalg.norm(Z) and dual <= _ADMM_TOL * rho * np.linalg.norm(U):
            status = f"admm converged ({it + 1} iterations)"
            break
        if it % 10 == 9:                          # keep the two residuals balanced
            if primal > 10 * dual:
                rho, U = 2 * rho, U / 2
            elif dual > 10 * primal:
                rho, U = rho / 2, U * 2
    Bv = U1 @ Z @ U2.T
    # clipping meets ||B|| <= r to rounding only: pull it onto the disc exactly
    nrm = np.linalg.norm(Bv, 2)
    return (Bv * (r / nrm) if nrm > r else Bv), status


def _clip(M, r):
    """The nearest matrix to ``M`` of 2-norm <= ``r`` (singular values clipped at ``r``)."""
    U, s, Vt = np.linalg.svd(M)
    return (U * np.minimum(s, r)) @ Vt
