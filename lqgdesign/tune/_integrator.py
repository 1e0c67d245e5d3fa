"""Integrator tuning beyond the gain: joint gain and leak, and a gain robust to OG mismatch."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from .. import _validate as v
from ..analysis import og_bound, residual_variance
from ..controllers import integrator
from ..errors import LqgDesignError
from ..loop import Loop, require_loop
from ..models import require_disturbance
from ._gain import best_integrator_gain, largest_stable_gain
from ._robust import check_og_range

__all__ = ["IntegratorTuning", "ROBUST_GRID_POINTS", "tune_integrator"]

#: og values (log-spaced over og_range, ends included) the robust gain is judged on
ROBUST_GRID_POINTS = 21


@dataclass(frozen=True, eq=False)
class IntegratorTuning:
    """Result of :func:`tune_integrator`.

    Attributes
    ----------
    gain, leak : (n_modes,) arrays
        The tuned integrator ``u_k = leak u_{k-1} + gain y_k`` per mode.
    cost : (n_modes,) array
        The residual variance at ``loop.og`` (nominal), or the worst ratio to the
        og-aware bound over ``og_range`` (robust).
    og_range : (float, float) or None
        The interval of the robust tuning.
    """

    gain: np.ndarray
    leak: np.ndarray
    cost: np.ndarray
    og_range: tuple[float, float] | None


def tune_integrator(disturbance, loop: Loop, noise_var, *, tune_leak: bool = False,
                    og_range=None) -> IntegratorTuning:
    """Gain (and optionally leak) of the integrator, nominal or robust to OG mismatch.

    Nominal (``og_range`` None): minimise the exact residual variance at ``loop.og``
    (the gain alone is :func:`best_integrator_gain`; with ``tune_leak`` the gain and
    the leak in [0.5, 1] together, Nelder-Mead from the best gain at leak 1). Robust:
    minimise the worst ratio ``var_og / bound(og)`` over :data:`ROBUST_GRID_POINTS`
    log-spaced og of ``og_range`` (the og-aware bound of
    :func:`lqgdesign.analysis.og_sweep`), over gains stable on the whole interval
    (``gain < gain_margin / hi``), with the leak likewise when ``tune_leak``.

    Parameters
    ----------
    disturbance : DisturbanceModel or Psd
        The disturbance.
    loop : Loop
        Rate, delay and (nominal) true optical-gain mismatch.
    noise_var : float or (n_modes,) array
        Variance of the measurement noise (>= 0; > 0 for the robust tuning).
    tune_leak : bool
        Tune the leak too (else leak 1).
    og_range : (float, float), optional
        Interval of true og for the robust tuning, ``1e-3 <= lo < hi <= 1e3``.

    Returns
    -------
    IntegratorTuning
    """
    require_loop(loop)
    require_disturbance(disturbance)
    m = disturbance.n_modes
    nv = v.per_mode("noise_var", noise_var, m, allow_zero=og_range is None)
    rng = None if og_range is None else check_og_range(og_range)
    og = loop.og_vector(m)
    gains, leaks, costs = np.empty(m), np.ones(m), np.empty(m)
    for i in range(m):
        sub = disturbance.mode(i)
        if rng is None:
            at = [Loop(loop.fs, loop.delay, og[i])]
            bounds = [1.0]
        else:
            ogs = np.geomspace(*rng, ROBUST_GRID_POINTS)
            at = [Loop(loop.fs, loop.delay, float(g)) for g in ogs]
            bounds = og_bound(sub, loop, nv[i], ogs)[:, 0]

        def cost(g, leak, sub=sub, at=at, bounds=bounds, i=i):
            if g <= 0 or not 0 < leak <= 1:
                return np.inf
            c = integrator(g, fs=loop.fs, leak=leak)
            return max(float(residual_variance(c, sub, a, nv[i])[0]) / b
                       for a, b in zip(at, bounds, strict=True))

        g_top = largest_stable_gain(at[-1], g_ref=1e-6)   # 1e-6: stable for any og
        if not np.isfinite(g_top) or g_top <= 0:
            raise LqgDesignError(f"og_range upper end {at[-1].og:g} leaves no stable integrator "
                                 "gain to search")
        if rng is None:
            g0 = float(best_integrator_gain(sub, at[0], nv[i])[0])
        else:
            res = minimize_scalar(lambda g: cost(g, 1.0), bounds=(1e-3 * g_top, 0.999 * g_top),
                                  method="bounded", options={"xatol": 1e-6 * g_top})
            g0 = float(res.x)
        best = (cost(g0, 1.0), g0, 1.0)
        if tune_leak:
            res = minimize(lambda z: cost(np.exp(z[0]), 1.0 - 0.5 / (1.0 + np.exp(-z[1]))),
                           [np.log(g0), 6.0], method="Nelder-Mead",
                           options={"xatol": 1e-6, "fatol": 1e-10, "maxiter": 400})
            g, lk = float(np.exp(res.x[0])), float(1.0 - 0.5 / (1.0 + np.exp(-res.x[1])))
            if res.fun < best[0]:
                best = (float(res.fun), g, lk)
        if not np.isfinite(best[0]):
            raise LqgDesignError(f"no stable integrator found for mode {i}")
        costs[i], gains[i], leaks[i] = best
    for arr in (gains, leaks, costs):
        arr.setflags(write=False)
    return IntegratorTuning(gains, leaks, costs, rng)
