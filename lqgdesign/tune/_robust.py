"""LQG robust to optical-gain mismatch: min-max of the variance ratio over an OG interval.

For a disturbance model and an interval ``[lo, hi]`` of true optical-gain mismatch,
the controller is tuned for the worst case of ``J(og) = var_og(r) / bound(og)`` over the
interval, ``bound(og)`` the og-aware minimum variance (:func:`lqgdesign.analysis.og_sweep`):

1. Start: the Kalman predictor of :func:`lqgdesign.controllers.kalman_predictor` on a grid
   of fudge factors and assumed OG (``og_model``), the best worst case on the
   optimisation grid of og (:data:`OPT_POINTS` log-spaced points, ends included).
2. Min-max over the Kalman gain ``K`` (all ``n x n_modes`` entries), the rest of the
   LQG structure kept (predictor ``sh+ = A sh + K (p - C sh)``, command ``C A^{delay-1} sh+``):
   minimise the smooth maximum ``t log sum exp(J / t)`` over the og grid (and the
   modes) by L-BFGS-B with the exact gradient. The closed loop is affine in ``K``, so
   ``dA/dK_ij`` and ``dB/dK_ij`` are constant; with ``X = A X A^T + B W B^T`` and the
   adjoint ``Lambda = A^T Lambda A + C^T C``, ``dV = 2 <Lambda A X, dA> + 2 <Lambda B W, dB>``
   (two Stein equations per og).
3. Check on a fine grid (:data:`CHECK_POINTS` points) with the exact variances, and
   certify stability over the interval by the margins (their OG interval must contain
   it); if the optimised gain fails, the best certified start is kept.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import control
import numpy as np
import scipy.optimize as so

from .. import _validate as v
from .._linalg import stein
from ..analysis import closed_loop_matrices, is_stable, margins, og_bound, og_sweep
from ..analysis._og import OG_LIMITS
from ..controllers import is_decoupled, kalman_predictor, lqg_from_predictor
from ..errors import LqgDesignError, RiccatiError
from ..loop import Loop, require_loop
from ..models import DisturbanceModel, require_model

__all__ = ["CHECK_POINTS", "OPT_POINTS", "RobustLqg", "robust_lqg"]

#: og values of the optimisation grid (log-spaced over the interval, ends included)
OPT_POINTS = 9
#: og values of the final check
CHECK_POINTS = 41
#: start grid of fudge factors
START_FUDGES = (0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
#: temperature of the smooth maximum, relative to the worst ratio of the start
SMOOTHING = 0.01


@dataclass(frozen=True, eq=False)
class RobustLqg:
    """Result of :func:`robust_lqg`.

    Attributes
    ----------
    controller : control.StateSpace
        The controller from ``y`` to ``u``.
    og_range : (float, float)
        The interval tuned for.
    worst_ratio : float
        The largest ``var / bound`` over the check grid (and the modes), exact on the model.
    og : (n_check,) array
        The check grid.
    ratio : (n_check, n_modes) array
        ``var / bound`` on it.
    stable_range : (float, float)
        Interval of og keeping every mode's loop stable (the margins at og = 1; for a
        controller coupling modes, ``og_range`` itself once checked on a fine grid).
    nominal_ratio : (n_modes,) array
        ``var / bound`` at og = 1.
    fudge, og_model : float
        The start of the gain optimisation.
    optimised : bool
        Whether the min-max over the Kalman gain improved on the start and passed the checks.
    """

    controller: control.StateSpace
    og_range: tuple[float, float]
    worst_ratio: float
    og: np.ndarray
    ratio: np.ndarray
    stable_range: tuple[float, float]
    nominal_ratio: np.ndarray
    fudge: float
    og_model: float
    optimised: bool


def robust_lqg(model: DisturbanceModel, loop: Loop, noise_var, og_range, *,
               max_iter: int = 100) -> RobustLqg:
    """LQG controller minimising the worst variance ratio over ``og_range`` (module docstring).

    Parameters
    ----------
    model : DisturbanceModel
        The disturbance model at the loop rate.
    loop : Loop
        Rate and delay (its ``og`` is not used).
    noise_var : float or (n_modes,) array
        Variance of the measurement noise (> 0).
    og_range : (float, float)
        The interval ``(lo, hi)`` of true optical-gain mismatch,
        ``1e-3 <= lo < hi <= 1e3`` (``lqgdesign.analysis._og.OG_LIMITS``).
    max_iter : int
        L-BFGS-B iterations of the gain optimisation (>= 0; 0 keeps the best start).

    Returns
    -------
    RobustLqg
    """
    require_model(model)
    require_loop(loop)
    if abs(model.fs - loop.fs) > 1e-9 * loop.fs:
        raise LqgDesignError(f"model.fs ({model.fs:g} Hz) must equal loop.fs ({loop.fs:g} Hz)")
    lo, hi = check_og_range(og_range)
    max_iter = v.integer("max_iter", max_iter, minimum=0)
    m = model.n_modes
    nv = v.per_mode("noise_var", noise_var, m)
    grid = np.geomspace(lo, hi, OPT_POINTS)
    starts, why = [], None
    for og_model in sorted({float(np.sqrt(lo * hi)), 1.0, lo, hi}):
        for fudge in START_FUDGES:
            try:
                kp = kalman_predictor(model, loop, nv, fudge=fudge, og_model=og_model)
            except (RiccatiError, LqgDesignError) as exc:
                why = exc                          # the arguments are checked: a Riccati failure
                continue
            ratio = og_sweep(lqg_from_predictor(kp), model, loop, nv, grid).ratio
            starts.append((float(np.max(ratio)), fudge, og_model, kp))
    if not starts:
        raise LqgDesignError(f"no Kalman predictor of the start grid (fudge {START_FUDGES[0]:g} "
                             f"to {START_FUDGES[-1]:g}) could be built for the model: {why}")
    starts.sort(key=lambda s: s[0])
    best_start = starts[0]
    kp0 = best_start[3]
    chosen, optimised = kp0, False
    if max_iter > 0 and np.isfinite(best_start[0]):
        # the controller is affine in K for the start's assumed og (the gain 1 / og_model
        # on the measurement stays)
        problem = _Problem(model, loop, nv, grid, kp0)
        t = SMOOTHING * best_start[0]
        res = so.minimize(lambda z: problem.smooth_max(z, kp0.K.shape, t), kp0.K.ravel(),
                          jac=True, method="L-BFGS-B", options={"maxiter": max_iter})
        candidate = replace(kp0, K=res.x.reshape(kp0.K.shape))
        if problem.worst(candidate.K) < best_start[0]:
            chosen, optimised = candidate, True

    og_check = np.unique(np.concatenate([np.geomspace(lo, hi, CHECK_POINTS), [1.0]]))
    for attempt in ([chosen] + [s[3] for s in starts]):
        ctrl = lqg_from_predictor(attempt)
        stable = stable_og_range(ctrl, loop, lo, hi)
        if stable[0] < lo and stable[1] > hi:
            break
    else:
        raise LqgDesignError(
            f"no LQG of the start grid is stable over og_range = ({lo:g}, {hi:g}); the "
            f"widest interval found is {stable}")
    optimised = optimised and attempt is chosen
    ratio = og_sweep(ctrl, model, loop, nv, og_check).ratio
    i1 = int(np.argmin(np.abs(og_check - 1.0)))
    inside = (og_check >= lo) & (og_check <= hi)
    for arr in (og_check, ratio):
        arr.setflags(write=False)
    s = next(s for s in starts if s[3] is attempt) if not optimised else best_start
    return RobustLqg(ctrl, (lo, hi), float(np.max(ratio[inside])), og_check, ratio, stable,
                     ratio[i1].copy(), float(s[1]), float(s[2]), optimised)


def check_og_range(og_range) -> tuple[float, float]:
    """``(lo, hi)`` with ``OG_LIMITS[0] <= lo < hi <= OG_LIMITS[1]`` (the true mismatches
    :func:`lqgdesign.analysis.og_sweep` accepts); the toolbox's error naming og_range
    otherwise."""
    a, b = OG_LIMITS
    r = np.asarray(og_range, dtype=float) if v._is_numeric(og_range) else None
    if (r is None or r.shape != (2,) or not np.all(np.isfinite(r))
            or not a <= r[0] < r[1] <= b):
        raise LqgDesignError(
            f"og_range must be (lo, hi) with {a:g} <= lo < hi <= {b:g}, got {og_range!r}")
    return float(r[0]), float(r[1])


def margin_range(ctrl, loop):
    """The interval of true og keeping every mode's loop stable (margins at og = 1);
    ``(nan, nan)`` for a controller coupling modes, which has no per-loop margins."""
    if not is_decoupled(ctrl):
        return (float("nan"), float("nan"))
    mg = margins(ctrl, loop.with_og(1.0))
    return (float(max(g.og_range[0] for g in mg)), float(min(g.og_range[1] for g in mg)))


def stable_og_range(ctrl, loop, lo, hi):
    """:func:`margin_range`; for a controller coupling modes, the interval ``(lo, hi)``
    itself if the loop is stable on a fine grid of it, else ``(nan, nan)``."""
    if is_decoupled(ctrl):
        return margin_range(ctrl, loop)
    grid = np.geomspace(lo, hi, 4 * CHECK_POINTS)
    ok = all(is_stable(ctrl, loop.with_og(float(g))) for g in grid)
    return (lo * (1 - 1e-12), hi * (1 + 1e-12)) if ok else (np.nan, np.nan)


class _Problem:
    """The closed loops at each og of a grid, affine in the Kalman gain, and their variances."""

    def __init__(self, model, loop, nv, ogs, kp):
        self.model, self.loop, self.nv, self.ogs = model, loop, nv, ogs
        self.bound = og_bound(model, loop, nv, ogs)
        self.kp = kp
        n, m = kp.K.shape
        self.W = np.diag(np.concatenate([np.ones(model.B.shape[1]), nv]))
        self.parts = []
        for g in ogs:
            A0, B0, C, D = self._augmented(np.zeros((n, m)), g)
            dA = np.empty((n * m,) + A0.shape)
            dB = np.empty((n * m,) + B0.shape)
            for idx in range(n * m):
                E = np.zeros(n * m)
                E[idx] = 1.0
                A1, B1, _, _ = self._augmented(E.reshape(n, m), g)
                dA[idx], dB[idx] = A1 - A0, B1 - B0
            self.parts.append((A0, B0, C, D, dA, dB))

    def _augmented(self, K, og):
        ctrl = lqg_from_predictor(replace(self.kp, K=K))
        return closed_loop_matrices(ctrl, self.loop.with_og(og)).driven_by(self.model)

    def _variances(self, K, k):
        A0, B0, C, D, dA, dB = self.parts[k]
        theta = K.ravel()
        A = A0 + np.tensordot(theta, dA, axes=1)
        B = B0 + np.tensordot(theta, dB, axes=1)
        if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
            return None
        X = stein(A, B @ self.W @ B.T)
        var = np.diag(C @ X @ C.T + D @ self.W @ D.T)
        return var, A, B, C, X

    def ratios(self, K) -> np.ndarray:
        out = np.full((self.ogs.size, self.model.n_modes), np.inf)
        for k in range(self.ogs.size):
            res = self._variances(K, k)
            if res is not None:
                out[k] = res[0] / self.bound[k]
        return out

    def worst(self, K) -> float:
        return float(np.max(self.ratios(K)))

    def smooth_max(self, z, shape, t):
        """``t log sum exp(J / t)`` over the og grid and the modes, and its gradient in K."""
        K = z.reshape(shape)
        results = [self._variances(K, k) for k in range(self.ogs.size)]
        if any(r is None for r in results):
            return 1e6, np.zeros_like(z)
        J = np.array([r[0] for r in results]) / self.bound          # (n_og, n_modes)
        top = np.max(J)
        w = np.exp((J - top) / t)
        total = np.sum(w)
        value = top + t * np.log(total)
        weights = w / total / self.bound                           # d value / d var
        grad = np.zeros(z.size)
        for k, (_, A, B, C, X) in enumerate(results):
            Q = C.T @ (weights[k][:, None] * C)
            Lam = stein(A.T, Q)
            _, _, _, _, dA, dB = self.parts[k]
            GA = 2 * Lam @ A @ X
            GB = 2 * Lam @ B @ self.W
            grad += np.tensordot(dA, GA, axes=([1, 2], [0, 1]))
            grad += np.tensordot(dB, GB, axes=([1, 2], [0, 1]))
        return float(value), grad
