"""Discrete algebraic Riccati equation of the Kalman predictor, solved robustly.

The filtering DARE with cross covariance solved here is

    P = A P A^T + Q - (A P C^T + S)(C P C^T + R)^{-1}(A P C^T + S)^T,

with the one-step predictor gain ``K = (A P C^T + S)(C P C^T + R)^{-1}``, the
innovation covariance ``C P C^T + R`` and the predictor ``A - K C`` stable.

The structured doubling algorithm (SDA) is tried first: on the equations of the
designs it is two to three times faster than scipy's QZ-based ``solve_discrete_are``, and
as accurate. Every answer is checked by its relative residual and by the
stability of ``A - K C``, and taken as it is when the residual is at most
``GOOD_RESIDUAL`` with ``A - K C`` stable: that pair identifies the unique
stabilising solution, whichever route found it. When the check fails (an
equation at the edge of having a stabilising solution, as the noise removal's
search meets), scipy's solver is run; if it fails the check too, the SDA answer
is polished by Newton-Hewer steps, each a Stein equation, and the candidate with
the least residual among those with a stable ``A - K C`` is returned when its
residual is at most ``MAX_RESIDUAL``. If no candidate passes, a
:class:`~lqgdesign.errors.RiccatiError` is raised rather than a poor answer
returned.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ._linalg import stein
from .errors import RiccatiError

__all__ = ["GOOD_RESIDUAL", "MAX_RESIDUAL", "RiccatiSolution", "riccati_residual",
           "solve_filter_riccati"]

#: relative residual at or below which an answer with a stable predictor is taken as it is
GOOD_RESIDUAL = 1e-10
#: relative residual above which no answer is accepted
MAX_RESIDUAL = 1e-7


@dataclass(frozen=True, eq=False)
class RiccatiSolution:
    """Stabilising solution of the filtering DARE.

    Attributes
    ----------
    P : ndarray (n, n)
        One-step prediction error covariance.
    K : ndarray (n, p)
        Predictor gain ``(A P C^T + S)(C P C^T + R)^{-1}``.
    innovation_cov : ndarray (p, p)
        ``C P C^T + R``.
    residual : float
        Relative residual of the equation at ``P`` (Frobenius norms).
    method : str
        ``"sda"`` (the doubling algorithm, possibly polished by Newton-Hewer steps) or
        ``"scipy"``, the route that produced ``P``.
    """

    P: np.ndarray
    K: np.ndarray
    innovation_cov: np.ndarray
    residual: float
    method: str


def riccati_residual(A, C, Q, R, S, P) -> float:
    """Relative residual of the filtering DARE at ``P``.

    ``||P - A P A^T - Q + G (C P C^T + R)^{-1} G^T|| / (||P|| + ||A P A^T|| + ||Q|| + ||corr||)``
    with ``G = A P C^T + S``, all Frobenius norms: 0 for an exact solution and
    scale-free, so a windshake-dominated model and a noise-dominated one are
    judged alike.

    Parameters
    ----------
    A, C, Q, R, S : arrays
        The equation's matrices, as for :func:`solve_filter_riccati`.
    P : (n, n) array
        The candidate solution.
    """
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged candidate scores inf
        apa = A @ P @ A.T
        G = A @ P @ C.T + S
        corr = G @ np.linalg.solve(C @ P @ C.T + R, G.T)
        res = P - apa - Q + corr
        scale = (np.linalg.norm(P) + np.linalg.norm(apa) + np.linalg.norm(Q)
                 + np.linalg.norm(corr))
        rel = float(np.linalg.norm(res) / scale) if scale > 0 else 0.0
    return rel if np.isfinite(rel) else float("inf")


def solve_filter_riccati(A, C, Q, R, S=None) -> RiccatiSolution:
    """Stabilising solution of the Kalman predictor's DARE (see module docstring).

    Parameters
    ----------
    A : (n, n) array
        State matrix.
    C : (p, n) array
        Output matrix.
    Q : (n, n) array
        Process noise covariance, symmetric positive semi-definite.
    R : (p, p) array
        Measurement noise covariance, symmetric positive definite.
    S : (n, p) array, optional
        Cross covariance of process and measurement noise (default 0).

    Raises
    ------
    RiccatiError
        If no candidate has a relative residual below ``MAX_RESIDUAL`` with a
        stable predictor ``A - K C``.
    """
    A, C, Q, R = (np.asarray(m, dtype=float) for m in (A, C, Q, R))
    n, p = A.shape[0], C.shape[0]
    S = np.zeros((n, p)) if S is None else np.asarray(S, dtype=float)
    if not np.all(np.linalg.eigvalsh((R + R.T) / 2) > 0):
        raise RiccatiError("measurement noise covariance R must be positive definite")

    candidates = []
    try:
        candidates.append(_finish(A, C, Q, R, S, _sda(A, C, Q, R, S), "sda"))
        if _passes(A, C, candidates[-1]):
            return candidates[-1]
    except (np.linalg.LinAlgError, ValueError):
        pass
    try:
        # scipy may warn on badly scaled data; its answer is checked below in any case
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            P = sla.solve_discrete_are(A.T, C.T, Q, R, s=S)
        candidates.append(_finish(A, C, Q, R, S, P, "scipy"))
        if _passes(A, C, candidates[-1]):
            return candidates[-1]
    except (np.linalg.LinAlgError, ValueError):
        pass
    sda = [c for c in candidates if c.method == "sda"]
    if sda and sda[0].residual > GOOD_RESIDUAL:
        # Newton-Hewer polish of the SDA answer: two steps, each a Stein equation
        last = sda[0]
        try:
            for _ in range(2):
                last = _finish(A, C, Q, R, S, _newton_step(A, C, Q, R, S, last.K), "sda")
                candidates.append(last)
                if last.residual <= GOOD_RESIDUAL:
                    break
        except (np.linalg.LinAlgError, ValueError):
            pass
    good = [c for c in candidates if np.isfinite(c.residual) and _stable(A, C, c.K)]
    if good:
        best = min(good, key=lambda c: c.residual)
        if best.residual <= MAX_RESIDUAL:
            return best
    residuals = [c.residual for c in candidates if np.isfinite(c.residual)]
    best_residual = min(residuals) if residuals else float("inf")
    raise RiccatiError(
        "no stabilising Riccati solution with relative residual <= "
        f"{MAX_RESIDUAL:g} was found (best residual {best_residual:.3g}); check that the model "
        "is stable and the measurement noise variance is > 0")


def _finish(A, C, Q, R, S, P, method) -> RiccatiSolution:
    if not np.all(np.isfinite(P)):
        raise np.linalg.LinAlgError("non-finite Riccati candidate")
    P = (P + P.T) / 2
    cov = C @ P @ C.T + R
    K = np.linalg.solve(cov.T, (A @ P @ C.T + S).T).T
    return RiccatiSolution(P, K, (cov + cov.T) / 2, riccati_residual(A, C, Q, R, S, P), method)


def _passes(A, C, sol) -> bool:
    """The acceptance test of a first answer: residual <= ``GOOD_RESIDUAL``, ``A - K C`` stable."""
    return sol.residual <= GOOD_RESIDUAL and _stable(A, C, sol.K)


def _stable(A, C, K) -> bool:
    return bool(np.all(np.isfinite(K)) and np.max(np.abs(np.linalg.eigvals(A - K @ C))) < 1.0)


def _sda(A, C, Q, R, S, max_iter: int = 64, tol: float = 1e-15) -> np.ndarray:
    """Structured doubling algorithm on the dual control-form DARE.

    The cross term is removed first: ``Ab = A - S R^{-1} C``, ``Qb = Q - S R^{-1} S^T``.
    With ``A0 = Ab^T``, ``G0 = C^T R^{-1} C``, ``H0 = Qb`` it iterates
    ``A+ = A W^{-1} A``, ``G+ = G + A W^{-1} G A^T``, ``H+ = H + A^T H W^{-1} A``,
    ``W = I + G H``; ``H`` converges quadratically to ``P``. Iteration k covers ``2^k``
    steps of the Riccati recursion, with an error of order ``rho^(2^k)`` (``rho`` the
    spectral radius of the closed-loop predictor), so 64 iterations reach rounding level
    for any ``rho`` below 1 in double precision (``(1 - 2^-53)^(2^64) ~ e^-2048``): more
    only repeat a stalled iteration (the near-singular equations of the noise removal did
    200).
    """
    SRi = np.linalg.solve(R.T, S.T).T
    Ak = (A - SRi @ C).T
    Hk = Q - SRi @ S.T
    Hk = (Hk + Hk.T) / 2
    Gk = C.T @ np.linalg.solve(R, C)
    Gk = (Gk + Gk.T) / 2
    n = A.shape[0]
    eye = np.eye(n)
    for _ in range(max_iter):
        W = eye + Gk @ Hk
        # one factorisation of W for both right-hand sides
        WiAG = np.linalg.solve(W, np.hstack([Ak, Gk]))
        WiA, WiG = WiAG[:, :n], WiAG[:, n:]
        A_next = Ak @ WiA
        G_next = Gk + Ak @ WiG @ Ak.T
        H_next = Hk + Ak.T @ Hk @ WiA
        G_next, H_next = (G_next + G_next.T) / 2, (H_next + H_next.T) / 2
        step = np.linalg.norm(H_next - Hk)
        Ak, Gk, Hk = A_next, G_next, H_next
        if not np.all(np.isfinite(Hk)):
            raise np.linalg.LinAlgError("SDA diverged")
        if step <= tol * np.linalg.norm(Hk):
            break
    return Hk


def _newton_step(A, C, Q, R, S, K) -> np.ndarray:
    """One Newton-Hewer step: the covariance of the predictor with gain ``K``.

    Solves the Stein equation ``P = (A - K C) P (A - K C)^T + Q - S K^T - K S^T + K R K^T``.
    """
    Acl = A - K @ C
    rhs = Q - S @ K.T - K @ S.T + K @ R @ K.T
    return stein(Acl, (rhs + rhs.T) / 2)
