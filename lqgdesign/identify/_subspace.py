"""Output-only stochastic subspace identification of the POL measurement sequence.

Data ``p_k`` (n_modes = m outputs, mean removed) are arranged in a block Hankel
matrix of ``2 i`` block rows (``i`` = ``horizon``) and ``j = n_steps - 2 i + 1``
columns, split into the past ``Y_p`` (block rows ``0 .. i-1``) and the future
``Y_f`` (block rows ``i .. 2i-1``). Following P. Van Overschee and B. De Moor,
*Subspace Identification for Linear Systems*, Kluwer 1996 (VODM), ch. 3:

1. LQ factorisation ``[Y_p; Y_f] / sqrt(j) = L Q^T``, with ``L`` computed as the
   Cholesky factor of the ``2 i m`` square sample covariance of the Hankel rows
   (``Q`` is never formed, nor any ``j x j`` matrix). The
   orthogonal projection of the future on the past is ``O_i = Y_f / Y_p = L_21 Q_1^T``.
2. Weighted SVD ``W_1 L_21 = U S V^T`` (``U`` and ``S^2`` as the eigen-decomposition of
   ``M M^T``, ``M = W_1 L_21``: a value ``s`` to a relative ``~1e-16 (s_1 / s)^2``, 1e-10 at
   ``s = 1e-3 s_1``; those at or below ``RANK_TOL`` = 1e-7 of the largest count as zero).
   ``weighting="cva"`` (canonical variate analysis, W. E. Larimore, Proc. 29th IEEE CDC
   1990, 596): ``W_1 = L_f^{-1}`` with ``L_f L_f^T = Y_f Y_f^T / j``, and the singular
   values are the canonical correlations between past and future (in [0, 1]). ``weighting="n4sid"``
   (unweighted principal components, VODM ch. 3): ``W_1 = I``.
   All ``i m`` singular values are returned for order selection.
3. Extended observability matrix ``Gamma_i = W_1^{-1} U_n S_n^{1/2}``; ``C`` is its
   first block row and ``A`` the least-squares solution of the shift invariance
   ``Gamma_up A = Gamma_down`` (``Gamma_i`` without its last / first block row).
   If ``A`` has spectral radius ``>= max_radius``, it is replaced by the convex
   stable least-squares refit of :mod:`lqgdesign.identify._stabilize`; the
   correction is reported in ``SubspaceResult.correction`` and by an
   :class:`~lqgdesign.identify.IdentificationWarning`.
4. Kalman gain by regression on the estimated state sequence (VODM ch. 3,
   their second stochastic algorithm): ``X_i = Gamma_i^+ O_i`` and
   ``X_{i+1} = Gamma_{i-1}^+ O_{i-1}``
   (``O_{i-1}`` projects block rows ``i+1 .. 2i-1`` on block rows ``0 .. i``);
   the residuals of ``X_{i+1} = A X_i + rho_w`` and ``Y_{i|i} = C X_i + rho_v`` give
   ``Q, S, R`` (a sample covariance, so positive semi-definite: the estimated
   model is positive real by construction), and the filtering Riccati equation
   (:func:`lqgdesign.riccati.solve_filter_riccati`) gives the steady-state
   predictor gain ``K``, with ``A - K C`` stable.
5. Innovation covariance: the sample covariance of the innovations of the
   predictor ``(A, C, K)`` run on the data (after its burn-in). The Riccati
   value ``C P C^T + R`` is that of the finite-memory state estimate ``X_i`` and
   overestimates it for lightly damped modes; the covariance route
   ``Lambda_0 - C P C^T`` is a difference of two large numbers when the
   disturbance dominates the noise.

The default horizon is ``i = max(3 ceil(order / m), 30)``: three times the
state dimension per output, so that the shift invariance is well
overdetermined and the finite-memory states of step 4 are close to the
steady-state Kalman estimates (on the order-40 benchmark, i = 40 gives a 15 %
larger one-step prediction error than i = 60, which is within 1 % of optimal),
and never below 30 samples so that the past holds a few periods of vibrations
down to ~20 Hz at 500 Hz; it is reduced, when the record is short, but not
below the minimum ``ceil(order / m) + 1`` (for which ``Gamma_up`` has at least
``order`` rows). The record must give at least ``10`` Hankel columns per Hankel row:
``n_steps >= 20 i m + 2 i - 1``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg as sla
from numpy.lib.stride_tricks import sliding_window_view

from .. import _validate as v
from .._linalg import lagged_gram
from ..errors import LqgDesignError, RiccatiError
from ..models import DisturbanceModel, InnovationForm
from ..riccati import solve_filter_riccati
from ._predictor import _centred, _innovations, burn_in
from ._result import IdentificationResult
from ._stabilize import (
    MAX_RADIUS,
    IdentificationWarning,
    StabilityCorrection,
    stable_least_squares,
)

__all__ = ["WEIGHTINGS", "SubspaceResult", "default_horizon", "subspace",
           "subspace_singular_values"]

WEIGHTINGS = ("cva", "n4sid")
#: Hankel columns required per Hankel row
COLUMNS_PER_ROW = 10
#: smallest default horizon (samples)
MIN_DEFAULT_HORIZON = 30
#: singular values at or below this fraction of the largest count as zero (they come from
#: the eigenvalues of ``M M^T``, whose rounding is ``1e-16 s_1^2``)
RANK_TOL = 1e-7


@dataclass(frozen=True, eq=False)
class SubspaceResult(IdentificationResult):
    """A subspace identification: the model and the details of the fit.

    Attributes
    ----------
    model : DisturbanceModel
        The model in innovation form (``B = K L``, ``D = L``, ``L L^T`` the
        innovation covariance).
    singular_values : (horizon * n_modes,) array
        All singular values of the weighted projection (canonical correlations
        for CVA), for order selection (a value ``s`` to a relative ``~1e-16 (s_1 / s)^2``).
    horizon : int
        Number of block rows ``i`` of the past and of the future.
    weighting : str
        ``"cva"`` or ``"n4sid"``.
    A_raw : (n, n) array
        The unconstrained least-squares ``A`` before any correction.
    correction : StabilityCorrection
        What the stability correction did (:class:`~lqgdesign.identify.StabilityCorrection`).
    """

    singular_values: np.ndarray
    horizon: int
    weighting: str
    A_raw: np.ndarray
    correction: StabilityCorrection


def default_horizon(order: int, n_modes: int, n_steps: int) -> int:
    """The default horizon of the module docstring, limited by the record length.

    Parameters
    ----------
    order : int
        Number of states ``n``.
    n_modes : int
        Number of outputs ``m``.
    n_steps : int
        Length of the record.
    """
    i_min = _min_horizon(order, n_modes)
    i_max = _max_horizon(n_modes, n_steps)
    return max(i_min, min(max(3 * math.ceil(order / n_modes), MIN_DEFAULT_HORIZON), i_max))


def _min_horizon(order: int, m: int) -> int:
    # Gamma_up, (i - 1) m rows, must have full column rank n for the shift invariance
    return math.ceil(order / m) + 1


def _max_horizon(m: int, n_steps: int) -> int:
    # n_steps >= 20 i m + 2 i - 1  <=>  i <= (n_steps + 1) / (2 (10 m + 1))
    return (n_steps + 1) // (2 * (COLUMNS_PER_ROW * m + 1))


def _required(i: int, m: int) -> int:
    return 2 * COLUMNS_PER_ROW * i * m + 2 * i - 1


def _check(pol, fs, horizon, order=None, weighting="cva"):
    if weighting not in WEIGHTINGS:
        raise LqgDesignError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    raw = v.series("pol", pol)
    n_steps, m = raw.shape
    if order is not None:
        i_min = _min_horizon(order, m)
        if horizon is None:
            horizon = default_horizon(order, m, n_steps)
        else:
            horizon = v.integer("horizon", horizon, minimum=1)
            if horizon < i_min:
                raise LqgDesignError(
                    f"horizon must be >= ceil(order / n_modes) + 1 = {i_min} for order {order}, "
                    f"got {horizon}")
    else:
        horizon = v.integer("horizon", horizon, minimum=1)
    need = _required(horizon, m)
    y, fs = _centred(raw, fs, min_steps=need,
                     why=f"20 x horizon x n_modes + 2 x horizon - 1 for horizon {horizon}")
    return y, fs, horizon


def _lq(y, i):
    """The blocks of the lower-triangular ``L`` of ``[Y_p; Y_f] / sqrt(j) = L Q^T`` that
    steps 2 to 4 use, in an array of shape (2 i m, 2 i m), and the Cholesky factor ``L_f``
    of the future rows' covariance ``Y_f Y_f^T / j = L_21 L_21^T + L_22 L_22^T`` (None on
    the QR route: see :func:`_weighted_svd`).

    ``L`` is the Cholesky factor of the sample covariance ``S = G / j`` of the Hankel rows
    (the same ``L`` as the LQ factorisation, in exact arithmetic), with ``G = H^T H`` formed
    by :func:`_hankel_gram` in ``O(j i m^2 + i^2 m^2)`` operations instead of the
    ``O(j i^2 m^2)`` of the product. Of ``L_22`` only its first block column is computed
    (the rest of that block is left zero: no step uses it), from the Schur complement
    ``S_ff - L_21 L_21^T``: ``L_11 = chol(S_pp)``, ``L_21 = S_fp L_11^{-T}``, half the work
    of the whole factorisation. Squaring the condition number is harmless here, since POL
    data always hold white measurement noise, which bounds it by (signal power / noise
    floor); if a factorisation fails nonetheless the QR route is taken, which gives all of
    ``L``.
    """
    n_steps, m = y.shape
    j = n_steps - 2 * i + 1
    im = i * m
    try:
        cov = _hankel_gram(y, i) / j
        L = np.zeros_like(cov)
        L[:im, :im] = L11 = np.linalg.cholesky(cov[:im, :im])
        L[im:, :im] = L21 = sla.solve_triangular(L11, cov[:im, im:], lower=True,
                                                 check_finite=False).T
        # the first block column of L_22: that of the Cholesky factor of the Schur complement
        col = cov[im:, im:im + m] - L21 @ L21[:m].T
        top = np.linalg.cholesky(col[:m])
        L[im:, im:im + m] = sla.solve_triangular(top, col.T, lower=True,
                                                 check_finite=False).T
        return L, np.linalg.cholesky(cov[im:, im:])
    except np.linalg.LinAlgError:
        H = sliding_window_view(y, 2 * i, axis=0)          # (j, m, 2i): H[t, :, s] = y_{t+s}
        H = H.transpose(0, 2, 1).reshape(j, 2 * i * m)     # row t: [y_t, .., y_{t+2i-1}]
        R = np.linalg.qr(H, mode="r")                  # (2 i m, 2 i m)
        sign = np.where(np.diag(R) < 0, -1.0, 1.0)     # so that diag(L) >= 0
        return (sign[:, None] * R).T / np.sqrt(j), None


def _hankel_gram(y, i):
    """``G = H^T H`` of the block Hankel matrix ``H`` whose row ``t`` is
    ``[y_t, .., y_{t+2i-1}]`` (``j = n_steps - 2 i + 1`` rows), shape (2 i m, 2 i m):
    :func:`lqgdesign._linalg.lagged_gram` with ``2 i`` lags."""
    return lagged_gram(y, 2 * i)


def _weighted_svd(L, Lf, i, m, weighting, top=None):
    """Step 2 of the module docstring: ``(U, s, L_f)`` of ``W_1 L_21 = U S V^T`` (``L_f`` None
    for ``"n4sid"``; ``Lf`` from :func:`_lq`, computed here from ``L`` when None), the
    ``top`` leading singular values and vectors only when given (all ``i m`` by default).

    ``U`` and ``s`` are the eigenvectors and the square roots of the eigenvalues of
    ``M M^T``, ``M = W_1 L_21`` (``V`` is never needed): half the work of LAPACK's SVD of
    ``M`` (a third less again for a few leading ones). An eigenvalue is known to
    ``~1e-16 s_1^2``, so a singular value ``s`` to a relative ``~1e-16 (s_1 / s)^2`` (1e-10
    at ``s = 1e-3 s_1``, the leading vectors of a model to rounding); those at or below
    :data:`RANK_TOL` ``s_1`` count as zero in the rank.
    """
    im = i * m
    L21 = L[im:, :im]
    if weighting == "cva":
        if Lf is None:
            Lf = np.linalg.cholesky(L[im:, :] @ L[im:, :].T)
        M = sla.solve_triangular(Lf, L21, lower=True)
    else:
        Lf = None
        M = L21
    if top is None or top >= im:
        w, U = sla.eigh(M @ M.T, driver="evd", check_finite=False)
    else:
        w, U = sla.eigh(M @ M.T, subset_by_index=[im - top, im - 1], driver="evr",
                        check_finite=False)
    return U[:, ::-1], np.sqrt(np.maximum(w[::-1], 0.0)), Lf


def subspace_singular_values(pol, horizon, *, fs, weighting: str = "cva") -> np.ndarray:
    """All ``horizon * n_modes`` singular values of step 2 of the module docstring.

    For order selection plots: a gap after the n-th value suggests order n. With
    ``"cva"`` they are the canonical correlations between past and future.

    Parameters
    ----------
    pol : (n_steps,) or (n_steps, n_modes) array
        POL measurement sequence; its mean is removed.
        ``n_steps >= 20 horizon n_modes + 2 horizon - 1``.
    horizon : int
        Block rows ``i`` of past and future (>= 1).
    fs : float
        Sampling rate in Hz (> 0).
    weighting : str
        ``"cva"`` or ``"n4sid"``.
    """
    y, fs, i = _check(pol, fs, horizon, weighting=weighting)
    _, s, _ = _weighted_svd(*_lq(y, i), i, y.shape[1], weighting)
    return s


def subspace(pol, order, *, fs, horizon=None, weighting: str = "cva",
             max_radius: float = MAX_RADIUS) -> SubspaceResult:
    """Stochastic subspace identification of the measured sequence (module docstring).

    Parameters
    ----------
    pol : (n_steps,) or (n_steps, n_modes) array
        POL measurement sequence; its mean is removed. Several modes (tip and
        tilt) are identified jointly, with one state space.
    order : int
        Number of states ``n`` (>= 1, at most ``horizon * n_modes``).
    fs : float
        Sampling rate in Hz (> 0).
    horizon : int, optional
        Block rows ``i`` of past and future, ``>= ceil(order / n_modes) + 1``;
        default :func:`default_horizon`.
    weighting : str
        ``"cva"`` or ``"n4sid"``.
    max_radius : float
        Bound on the spectral radius enforced by the correction, in (0, 1).

    Returns
    -------
    SubspaceResult
        ``.model`` is the DisturbanceModel in innovation form, with the singular
        values, horizon and stability correction beside it.

    Raises
    ------
    LqgDesignError
        For ``order < 1``, ``fs <= 0``, an unknown weighting, a horizon below the
        minimum, NaN/inf or constant data, or
        ``n_steps < 20 horizon n_modes + 2 horizon - 1``.

    Examples
    --------
    A 30 Hz vibration (damping 0.01) seen through white noise: a 2-state model
    finds its frequency to within the statistical scatter of 10 000 samples
    (about 0.1 Hz here).

    >>> import numpy as np
    >>> import lqgdesign as lq
    >>> fs = 500.0
    >>> true = lq.DisturbanceModel.vibration(30.0, 0.01, 5.0, fs=fs)
    >>> rng = np.random.default_rng(0)
    >>> pol = true.simulate(10_000, seed=rng)[:, 0] + rng.standard_normal(10_000)
    >>> res = lq.identify.subspace(pol, 2, fs=fs)
    >>> res.model.n_states, res.horizon
    (2, 30)
    >>> freq = np.abs(np.angle(np.linalg.eigvals(res.model.A))) * fs / (2 * np.pi)
    >>> bool(np.all(np.abs(freq - 30.0) < 0.5))
    True
    """
    order = v.integer("order", order, minimum=1)
    r = v.positive("max_radius", max_radius)
    if r >= 1:
        raise LqgDesignError(f"max_radius must be in (0, 1), got {max_radius!r}")
    y, fs, i = _check(pol, fs, horizon, order, weighting)
    return _estimate(y, fs, order, i, weighting, r, _projection(y, i, weighting))


def _projection(y, i, weighting, top=None):
    """Steps 1 and 2 of the module docstring on the centred ``y``: ``(L, U, s, Lf)``, which
    every order at horizon ``i`` shares (a search over orders computes them once); with
    ``top``, only the leading ``top`` singular values and vectors (orders up to ``top``)."""
    L, Lf = _lq(y, i)
    U, s, Lf = _weighted_svd(L, Lf, i, y.shape[1], weighting, top)
    return L, U, s, Lf


def _estimate(y, fs, order, i, weighting, r, projection) -> SubspaceResult:
    """Steps 3 to 5 of the module docstring, from the ``projection`` of :func:`_projection`
    (the arguments checked by :func:`subspace`)."""
    pred = _predictor(y, order, i, r, projection)
    return SubspaceResult(_innovation_model(pred.A, pred.C, pred.K, y, fs), projection[2], i,
                          weighting, pred.A_raw, pred.correction)


class _Predictor(NamedTuple):
    A: np.ndarray
    C: np.ndarray
    K: np.ndarray
    A_raw: np.ndarray
    correction: StabilityCorrection


def _predictor(y, order, i, r, projection) -> _Predictor:
    """Steps 3 and 4 of the module docstring: the predictor ``(A, C, K)`` (its innovation
    covariance is step 5, :func:`_innovation_model`)."""
    L, U, s, Lf = projection
    m = y.shape[1]
    im = i * m
    n = order
    if s[n - 1] <= RANK_TOL * s[0]:
        rank = int(np.sum(s > RANK_TOL * s[0]))
        raise LqgDesignError(
            f"order must be at most the numerical rank of the projection ({rank}), got {order}")
    Un = U[:, :n] * np.sqrt(s[:n])
    gamma = Lf @ Un if Lf is not None else Un
    C = gamma[:m]
    up, down = gamma[:-m], gamma[m:]
    # the least-squares solutions below through one thin QR factorisation per regressor
    # (full column rank: the order is at most the projection's numerical rank, and
    # Gamma_up has at least order rows); LAPACK's SVD-based lstsq with hundreds of
    # right-hand sides was most of the time of a fit at long horizons
    lsq_up = _LeastSquares(up)
    A_raw = lsq_up.solve(down)
    A, corr = stable_least_squares(up, down, A_raw=A_raw, max_radius=r)
    if corr.corrected:
        warnings.warn(
            f"subspace: the least-squares A had spectral radius {corr.rho_raw:.6g} >= {r:g}; "
            f"refitted under a stability constraint (radius {corr.rho:.6g}, relative change "
            f"{corr.relative_change:.3g}); see SubspaceResult.correction",
            IdentificationWarning, stacklevel=4)

    # states on the row space of Q: X_i = Gamma_i^+ O_i, X_{i+1} = Gamma_{i-1}^+ O_{i-1}
    Xi = np.hstack([_LeastSquares(gamma).solve(L[im:, :im]), np.zeros((n, m))])
    Xnext = lsq_up.solve(L[im + m:, :im + m])
    Yii = L[im:im + m, :im + m]
    w = Xnext - A @ Xi
    e = Yii - C @ Xi
    Q, S, R = w @ w.T, w @ e.T, e @ e.T
    try:
        K = solve_filter_riccati(A, C, (Q + Q.T) / 2, (R + R.T) / 2, S).K
    except RiccatiError as exc:
        raise LqgDesignError(
            f"no Kalman gain for the identified model of order {order} ({exc}); "
            "try a lower order or a longer record") from exc
    return _Predictor(A, C, K, A_raw, corr)


def _innovation_model(A, C, K, y, fs) -> DisturbanceModel:
    """Step 5 of the module docstring: the model of the predictor ``(A, C, K)`` with the
    sample covariance of its innovations on ``y`` (after the burn-in)."""
    form = InnovationForm(A, C, K, np.eye(C.shape[0]), fs)
    innov = _innovations(form, y)
    innov = innov[burn_in(form, innov.shape[0]):]
    cov = innov.T @ innov / innov.shape[0]
    return DisturbanceModel.from_innovation(InnovationForm(A, C, K, (cov + cov.T) / 2, fs))



class _LeastSquares:
    """``argmin_X ||M X - Y||_F`` for one tall ``M`` and several ``Y``: ``X = R^{-1} Q^T Y``
    with the thin QR factorisation ``M = Q R``, computed once; ``np.linalg.lstsq`` (the
    minimum-norm solution) when ``R`` is numerically singular."""

    def __init__(self, M):
        self.M = M
        self.Q, self.R = np.linalg.qr(M)
        d = np.abs(np.diag(self.R))
        self.full_rank = d.size > 0 and np.min(d) > 1e-12 * np.max(d)

    def solve(self, Y):
        if not self.full_rank:
            return np.linalg.lstsq(self.M, Y, rcond=None)[0]
        return sla.solve_triangular(self.R, self.Q.T @ Y)
