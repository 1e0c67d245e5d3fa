"""Robustness to optical-gain mismatch: the exact residual variance over a range of true OG.

A pyramid WFS's optical gain drifts with seeing and the residual itself, so the
true mismatch ``og`` of the loop convention (``y_k = og (d_{k-delay+1} -
u_{k-delay}) + w_k``) differs from the one a controller was built for. For each
value of a grid of true ``og`` (the same for every mode), :func:`og_sweep` gives

* the exact residual variance of the controller (:func:`residual_variance` on the
  loop with that ``og``; ``inf`` where the closed loop is unstable);
* the og-aware bound: the minimum variance of a controller that knows ``og``. Such
  a controller divides the measurement by ``og``, which leaves the loop with unit
  gain and noise of variance ``noise_var / og^2``, so the bound is
  ``minimum_variance(disturbance, loop, noise_var / og^2)``;
* their ratio, >= 1, the price of not knowing the OG.

The stability interval comes from the margins of the loop at ``og = 1``: its
gain margins are exactly the interval of true ``og`` keeping the loop stable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..controllers import is_decoupled
from ..errors import LqgDesignError
from ..loop import Loop, require_loop
from ..models import Psd, require_disturbance
from ..probes import SineProbe, probe_frames
from ._margins import Margins, is_stable, margins
from ._transfer import open_loop
from ._variance import minimum_variance, residual_variance

__all__ = ["OgSweep", "og_bound", "og_crb", "og_sweep"]

#: the true optical-gain mismatches :func:`og_sweep` and :func:`og_bound` accept (and the
#: ``og_range`` of the robust designs): a pyramid's optical gain drifts by a factor of a
#: few with seeing, and within these limits the og-aware noise variance ``noise_var / og^2``
#: stays within 1e6 of ``noise_var``, where the bound is computed to rounding
OG_LIMITS = (1e-3, 1e3)
#: largest relative rounding error of an og-aware bound: ``minimum_variance`` subtracts the
#: noise variance from the innovation variance, an absolute error of a few ulp of it
_BOUND_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class OgSweep:
    """The outcome of :func:`og_sweep`: variance, bound and stability per true OG.

    Attributes
    ----------
    og : (n_og,) array
        The true optical-gain mismatches, increasing.
    variance : (n_og, n_modes) array
        Exact residual variance of the controller at each ``og`` (``inf`` if unstable).
    bound : (n_og, n_modes) array
        Minimum variance of a controller that knows ``og``.
    stable : (n_og,) bool array
        Whether the closed loop is stable at each ``og``.
    margins : list of Margins or None
        Margins of each mode at ``og = 1`` (``Margins.og_range`` is the interval of
        true ``og`` keeping that mode's loop stable); None for a controller that
        couples modes, whose margins are not per-loop quantities.
    """

    og: np.ndarray
    variance: np.ndarray
    bound: np.ndarray
    stable: np.ndarray
    margins: list[Margins] | None

    @property
    def ratio(self) -> np.ndarray:
        """``variance / bound``, (n_og, n_modes): 1 is the best any controller can do."""
        return self.variance / self.bound

    @property
    def worst_ratio(self) -> np.ndarray:
        """The largest ratio over the grid, per mode (``inf`` if unstable anywhere)."""
        return np.max(self.ratio, axis=0)

    def table(self) -> str:
        """A text table: og, then per mode the residual rms, the bound's rms and their ratio."""
        m = self.variance.shape[1]
        head = "      og" + "".join(f"   rms[{i}]  bound[{i}]  ratio[{i}]" for i in range(m))
        lines = [head]
        for k, og in enumerate(self.og):
            row = f"{og:8.4g}"
            for i in range(m):
                var, bnd = self.variance[k, i], self.bound[k, i]
                rms = f"{np.sqrt(var):9.4g}" if np.isfinite(var) else " unstable"
                ratio = f"{var / bnd:10.4g}" if np.isfinite(var) else "         -"
                row += f"  {rms}  {np.sqrt(bnd):9.4g}  {ratio}"
            lines.append(row)
        if self.margins is not None:
            lines.append("stable for og in " + ", ".join(
                f"({mg.og_range[0]:.4g}, {mg.og_range[1]:.4g})" for mg in self.margins)
                + " (per mode)")
        return "\n".join(lines)


def og_sweep(controller, disturbance, loop: Loop, noise_var, ogs) -> OgSweep:
    """Exact residual variance and og-aware bound of a controller over true OG values.

    See the module docstring for the quantities; every one is exact (Stein and
    Riccati equations for a model, as :func:`residual_variance` and
    :func:`minimum_variance` compute them).

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    disturbance : DisturbanceModel or Psd
        The disturbance on the controller's modes.
    loop : Loop
        Rate and delay; its own ``og`` is replaced by each value of ``ogs``.
    noise_var : float or (n_modes,) array
        Variance of the measurement noise ``w`` (>= 0; > 0 where the disturbance
        spectrum vanishes, for the bound).
    ogs : sequence of float
        True optical-gain mismatches, applied to every mode, each in
        ``OG_LIMITS = (1e-3, 1e3)``.

    Returns
    -------
    OgSweep

    Examples
    --------
    The integrator ``u_k = u_{k-1} + g y_k`` with delay 2 is stable for
    ``0 < og g < 1``: with ``g = 0.5`` up to ``og = 2``.

    >>> import lqgdesign as lq
    >>> fs = 500.0
    >>> model = lq.DisturbanceModel.vibration(1.0, 0.5, 10.0, fs=fs)
    >>> sweep = lq.analysis.og_sweep(lq.integrator(0.5, fs=fs), model, lq.Loop(fs), 0.1,
    ...                              [0.5, 1.0, 1.9, 2.1])
    >>> sweep.stable.tolist()
    [True, True, True, False]
    >>> print(f"{sweep.margins[0].og_range[1]:.6f}")
    2.000000
    """
    require_loop(loop)
    require_disturbance(disturbance)
    og = np.sort(check_ogs(ogs))
    m = disturbance.n_modes
    nv = v.per_mode("noise_var", noise_var, m, allow_zero=True)
    variance = np.array([residual_variance(controller, disturbance, loop.with_og(float(g)), nv)
                         for g in og])
    bound = og_bound(disturbance, loop, nv, og)
    stable = np.all(np.isfinite(variance), axis=1)
    mg = margins(controller, loop.with_og(1.0)) if is_decoupled(controller) else None
    for arr in (og, variance, bound, stable):
        arr.setflags(write=False)
    return OgSweep(og, variance, bound, stable, mg)


def og_bound(disturbance, loop: Loop, noise_var, ogs) -> np.ndarray:
    """The og-aware bound: the minimum variance of a controller that knows the true og.

    Dividing the measurement by ``og`` leaves a unit-gain loop with noise ``w / og``,
    so the bound at each ``og`` is ``minimum_variance(disturbance, loop, noise_var / og^2)``.

    Parameters
    ----------
    disturbance : DisturbanceModel or Psd
        The disturbance.
    loop : Loop
        Rate and delay (its own ``og`` is not used).
    noise_var : float or (n_modes,) array
        Variance of the measurement noise (>= 0; > 0 where the disturbance spectrum
        vanishes).
    ogs : sequence of float
        True optical-gain mismatches, each in ``OG_LIMITS = (1e-3, 1e3)``.

    Returns
    -------
    (n_og, n_modes) array

    Raises
    ------
    LqgDesignError
        Besides bad arguments, an ``og`` at which ``noise_var / og^2`` is so much larger
        than the bound that the bound is lost to rounding (relative error above 1e-6).
    """
    require_loop(loop)
    og = check_ogs(ogs)
    nv = v.per_mode("noise_var", noise_var, require_disturbance(disturbance).n_modes,
                    allow_zero=True)
    unit = loop.with_og(1.0)
    bound = np.array([minimum_variance(disturbance, unit, nv / g**2) for g in og])
    # minimum_variance's last step, innovation variance minus noise_var / og^2, rounds
    # to a few ulp of the innovation variance
    err = 4 * np.finfo(float).eps * (nv[None, :] / og[:, None] ** 2 + bound)
    lost = np.argwhere(err > _BOUND_RTOL * bound)
    if lost.size:
        k, i = lost[0]
        raise LqgDesignError(
            f"ogs: at og = {og[k]:g} the og-aware bound of mode {i} is lost to rounding (noise "
            f"variance noise_var / og^2 = {nv[i] / og[k] ** 2:.3g} against a bound of "
            f"{bound[k, i]:.3g}); sweep larger og or check noise_var")
    return bound


def check_ogs(ogs, name: str = "ogs") -> np.ndarray:
    """The true optical-gain mismatches as a 1-D array, each in :data:`OG_LIMITS`."""
    lo, hi = OG_LIMITS
    og = v.matrix(name, ogs, ndim=1)
    if og.size < 1 or np.any(og < lo) or np.any(og > hi):
        raise LqgDesignError(
            f"{name} must be a non-empty sequence of true optical-gain mismatches in "
            f"[{lo:g}, {hi:g}], got {ogs!r}")
    return og


def og_crb(controller, disturbance, loop: Loop, noise_var, probe: SineProbe, *,
           n_steps) -> np.ndarray:
    """Cramer-Rao bound on the standard error of an OG estimate from a sine probe.

    With ``y_k = -og u_{k-delay} + v_k``, ``v_k = og d_{k-delay+1} + w_k`` and the probe
    ``s`` added to the commands, only the probe-driven part of the command,
    ``u_s = s / (1 + L)`` (``L = og z^-delay C``), informs on ``og`` when the spectrum of
    ``v`` is unknown (L. Ljung, *System Identification*, 2nd ed., 1999, sec. 13.4, for
    closed-loop identification with an independently parametrised noise model). For a
    sine of amplitude ``a`` at ``f0`` over ``M`` frames the Fisher information is
    ``M a^2 / (2 |1 + L(f0)|^2 Phi_v(f0))``, hence::

        std(og^) >= |1 + L(f0)| sqrt(2 Phi_v(f0) / M) / a,

    with ``Phi_v(f0) = og^2 S_d(f0) fs / 2 + noise_var`` the two-sided spectrum of ``v``
    (``S_d`` the one-sided disturbance PSD) and ``M`` the frames the estimator uses
    (:func:`lqgdesign.probes.probe_frames`: whole probe periods). The loop's ``og`` is
    the true mismatch the estimate is for; the loop must be stable at it.

    Parameters
    ----------
    controller : control.StateSpace
        Decoupled discrete controller from ``y`` to ``u`` at the loop rate.
    disturbance : DisturbanceModel or Psd
        The disturbance (a Psd is interpolated at ``f0``).
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    noise_var : float or (n_modes,) array
        Variance of the measurement noise (>= 0).
    probe : SineProbe
        The probe (its amplitude per mode).
    n_steps : int
        Frames recorded (at least :data:`lqgdesign.probes.MIN_PROBE_PERIODS` probe
        periods).

    Returns
    -------
    (n_modes,) array
    """
    require_loop(loop)
    require_disturbance(disturbance)
    if not isinstance(probe, SineProbe):
        raise LqgDesignError(f"probe must be a SineProbe, got {type(probe).__name__}")
    n_steps = v.integer("n_steps", n_steps, minimum=loop.delay + 1)
    if not is_decoupled(controller):
        raise LqgDesignError("controller must be decoupled across modes for a per-mode bound")
    if not is_stable(controller, loop):
        raise LqgDesignError(f"controller: the loop is unstable at og = {loop.og}, where no "
                             "telemetry would be recorded")
    if abs(disturbance.fs - loop.fs) > 1e-9 * loop.fs:
        raise LqgDesignError(
            f"disturbance.fs ({disturbance.fs:g} Hz) must equal loop.fs ({loop.fs:g} Hz)")
    m = disturbance.n_modes
    nv = v.per_mode("noise_var", noise_var, m, allow_zero=True)
    f0 = np.array([probe.freq])
    if probe.freq >= loop.fs / 2:
        raise LqgDesignError(f"probe.freq must be below fs/2 = {loop.fs / 2:g} Hz")
    if isinstance(disturbance, Psd):
        S = np.array([np.interp(probe.freq, disturbance.freqs, disturbance.values[:, i])
                      for i in range(m)])
    else:
        S = disturbance.psd(f0)[0]
    og = loop.og_vector(m)
    L = open_loop(controller, loop, f0)
    L = np.atleast_1d(L[0]) if m == 1 else np.diag(L[0])
    phi_v = og**2 * S * loop.fs / 2 + nv
    amp = v.per_mode("amplitude", probe.amplitude, m)
    M = probe_frames(n_steps, loop.delay, fs=loop.fs, freq=probe.freq)
    return np.abs(1 + L) * np.sqrt(2 * phi_v / M) / amp
