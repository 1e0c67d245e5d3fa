"""Integrator gain optimisation: the gain that minimises the residual variance."""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar

from .. import _validate as v
from ..analysis import margins, residual_variance
from ..controllers import integrator
from ..loop import Loop, require_loop
from ..models import require_disturbance

__all__ = ["best_integrator_gain"]


def best_integrator_gain(disturbance, loop: Loop, noise_var, *, leak=1.0,
                         n_grid: int = 60) -> np.ndarray:
    """Per-mode integrator gain minimising the exact residual variance.

    The stable gains at ``leak`` form an interval ``(0, g_max)``: the open loop
    scales linearly with the gain, so ``g_max`` is a small reference gain times
    its upper gain margin. The variance is scanned on ``n_grid`` gains in that
    interval and the best one refined by bounded scalar minimisation.

    Parameters
    ----------
    disturbance : DisturbanceModel or Psd
        The disturbance the gain is optimised for.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    noise_var : float or (n_modes,) array
        Variance of the measurement noise (>= 0).
    leak : float or (n_modes,) array
        Leak of the integrator, in (0, 1].
    n_grid : int
        Gains scanned in the stable interval before the refinement.

    Returns
    -------
    ndarray (n_modes,) of gains.
    """
    require_loop(loop)
    require_disturbance(disturbance)
    m = disturbance.n_modes
    nv = v.per_mode("noise_var", noise_var, m, allow_zero=True)
    lk = v.per_mode("leak", leak, m)
    og = loop.og_vector(m)
    gains = np.empty(m)
    for i in range(m):
        sub_loop = Loop(loop.fs, loop.delay, og[i])
        sub = disturbance.mode(i)
        g_max = min(largest_stable_gain(sub_loop, leak=lk[i]), 10.0)

        def cost(g, sub=sub, sub_loop=sub_loop, i=i):
            c = integrator(g, fs=loop.fs, leak=lk[i])
            return float(residual_variance(c, sub, sub_loop, nv[i])[0])

        gains[i] = scan_and_refine(cost, g_max * np.linspace(0.01, 0.99, n_grid),
                                   xatol=1e-6 * g_max)[0]
    return gains


def scan_and_refine(cost, grid, *, xatol) -> tuple[float, float]:
    """``(x, cost(x))`` at the best point of ``grid``, refined by bounded scalar minimisation
    between its neighbours (kept only if it does better)."""
    vals = np.array([cost(x) for x in grid])
    j = int(np.argmin(vals))
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
    res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": xatol})
    return (float(res.x), float(res.fun)) if res.fun <= vals[j] else (float(grid[j]),
                                                                       float(vals[j]))



def largest_stable_gain(loop: Loop, *, leak=1.0, g_ref: float = 1e-3) -> float:
    """Gain above which the integrator at ``leak`` makes ``loop`` (one mode) unstable.

    The open loop scales linearly with the gain, so it is ``g_ref`` times the upper
    gain margin of the integrator of gain ``g_ref``, which must itself be stable
    (1e-3 is at any delay and og up to about 600).
    """
    ref = integrator(g_ref, fs=loop.fs, leak=leak)
    return g_ref * margins(ref, loop)[0].gain_margin_upper
