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

a small semidefinite program (cvxpy, Clarabel). The refit ``A = V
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

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .. import _validate as v
from .._linalg import spectral_radius
from ..errors import LqgDesignError, LqgDesignWarning

#: largest condition number of the modal basis accepted
_MAX_BASIS_COND = 1e10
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
    if B is None:                                 # fall back to radial shrinking
        Bu = w[np.ix_(unstable, unstable)]
        B = Bu * (r / max(np.abs(np.linalg.eigvals(Bu))))
        status = f"shrunk ({status})"
    wc = w.copy()
    wc[np.ix_(unstable, unstable)] = B
    A = np.real(V @ wc @ Vinv)
    rho = spectral_radius(A)
    change = float(np.linalg.norm(A - A0) / np.linalg.norm(A0))
    return A, StabilityCorrection(True, rho0, rho, change, res0, resid(A), r, status)


def _refit(XV, Vi, base, r, k):
    """``min ||base + XV B Vi||_F^2`` subject to ``||B||_2 <= r`` (``B`` is k x k).

    Solved as the equivalent k x k program: with the thin QR factorisations
    ``XV = Q_1 R_1`` and ``Vi^T = Q_2 R_2``, ``XV B Vi = Q_1 R_1 B R_2^T Q_2^T``, so
    ``||base + XV B Vi||_F^2 = ||G + R_1 B R_2^T||_F^2 + ||base||_F^2 - ||G||_F^2`` with
    ``G = Q_1^T base Q_2`` (the part of ``base`` outside the ranges of ``Q_1`` and ``Q_2``
    does not depend on ``B``). The same minimiser, from a program of k^2 residuals
    instead of n_rows x n (on 1 kHz records at order 50 the full program took seconds).
    """
    import cvxpy as cp  # on first use: importing cvxpy takes about a second

    Q1, R1 = np.linalg.qr(XV)
    Q2, R2 = np.linalg.qr(Vi.T)
    G = Q1.T @ base @ Q2
    B = cp.Variable((k, k))
    lmi = cp.bmat([[r * np.eye(k), B], [B.T, r * np.eye(k)]])
    prob = cp.Problem(cp.Minimize(cp.sum_squares(G + R1 @ B @ R2.T)),
                      [(lmi + lmi.T) / 2 >> 0])
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        warnings.warn(f"stability refit failed in the solver ({exc}); shrank the unstable modes",
                      IdentificationWarning, stacklevel=3)
        return None, "solver error"
    if B.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        return None, str(prob.status)
    Bv = np.asarray(B.value)
    # the solver meets ||B|| <= r to its tolerance only: pull it onto the disc exactly
    nrm = np.linalg.norm(Bv, 2)
    return (Bv * (r / nrm) if nrm > r else Bv), str(prob.status)
