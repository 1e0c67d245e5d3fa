"""The cheapest sine probe that measures the optical gain to a target precision."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..analysis import og_crb, open_loop, residual_variance
from ..errors import LqgDesignError
from ..loop import Loop, require_loop
from ..models import require_disturbance
from ..probes import MIN_PROBE_PERIODS, SineProbe

__all__ = ["ProbeDesign", "design_probe"]


@dataclass(frozen=True, eq=False)
class ProbeDesign:
    """Result of :func:`design_probe`.

    Attributes
    ----------
    probe : SineProbe
        The cheapest probe: its frequency and the amplitude per mode.
    added_variance : (n_modes,) array
        Residual variance the probe adds, ``(a^2 / 2) / |1 + L(f0)|^2``.
    cost : (n_modes,) array
        ``added_variance`` over the residual variance without probe.
    precision : float
        The relative standard error the probe gives (the target).
    freqs : (n_freqs,) array
        The candidate frequencies, Hz.
    candidate_added : (n_freqs,) array
        Added residual variance, summed over modes, of the probe at each frequency.
    """

    probe: SineProbe
    added_variance: np.ndarray
    cost: np.ndarray
    precision: float
    freqs: np.ndarray
    candidate_added: np.ndarray


def design_probe(controller, disturbance, loop: Loop, noise_var, *, n_steps, precision,
                 freqs=None) -> ProbeDesign:
    """The sine probe of least added residual variance giving ``std(og^) / og = precision``.

    At each candidate frequency ``f0`` the amplitude follows from the Cramer-Rao
    bound of :func:`lqgdesign.analysis.og_crb` (which the estimator
    :func:`lqgdesign.identify.optical_gain` reaches):
    ``a = |1 + L(f0)| sqrt(2 Phi_v(f0) / M) / (precision og)``. The probe adds
    ``(a^2 / 2) / |1 + L(f0)|^2 = Phi_v(f0) / (M precision^2 og^2)`` to the residual
    variance (``r`` sees ``-z^-1 s / (1 + L)``): the loop's rejection cancels out, and
    the cheapest frequency is the one where the open-loop disturbance spectrum
    ``Phi_v = og^2 S_d fs / 2 + noise_var`` is lowest. One frequency serves every mode
    (summed cost), with an amplitude per mode.

    Parameters
    ----------
    controller : control.StateSpace
        Decoupled discrete controller from ``y`` to ``u`` at the loop rate.
    disturbance : DisturbanceModel or Psd
        The disturbance.
    loop : Loop
        Rate, delay and the (expected) true optical-gain mismatch.
    noise_var : float or (n_modes,) array
        Variance of the measurement noise (>= 0).
    n_steps : int
        Frames of the measurement (> delay).
    precision : float
        Target relative standard error of the OG estimate, in (0, 1); frequencies
        where it needs an amplitude above 1e100 (the largest command sample) are left out.
    freqs : sequence of float, optional
        Candidate frequencies in Hz, in (0, fs/2); default every 0.5 Hz from 5 Hz
        to 0.45 fs.

    Returns
    -------
    ProbeDesign
    """
    require_loop(loop)
    require_disturbance(disturbance)
    precision = v.positive("precision", precision)
    if precision >= 1:
        raise LqgDesignError(f"precision must be in (0, 1), got {precision!r}")
    n_steps = v.integer("n_steps", n_steps, minimum=loop.delay + 2)
    fs = loop.fs
    grid = np.arange(5.0, 0.45 * fs, 0.5) if freqs is None else v.matrix("freqs", freqs, ndim=1)
    if grid.size == 0 or np.any(grid <= 0) or np.any(grid >= fs / 2):
        raise LqgDesignError(f"freqs must be a non-empty sequence in (0, fs/2) = (0, {fs / 2:g})")
    # only frequencies with enough whole periods in the record for the estimator
    grid = grid[np.floor((n_steps - loop.delay - 1) * grid / fs) >= MIN_PROBE_PERIODS]
    if grid.size == 0:
        raise LqgDesignError(f"n_steps = {n_steps} holds fewer than {MIN_PROBE_PERIODS} periods "
                             "of every candidate frequency")
    m = disturbance.n_modes
    og = loop.og_vector(m)
    base = residual_variance(controller, disturbance, loop, noise_var)
    if not np.all(np.isfinite(base)):
        raise LqgDesignError("the closed loop must be stable at loop.og to be probed")
    L = open_loop(controller, loop, grid)
    L = L[:, None] if m == 1 else np.diagonal(L, axis1=1, axis2=2)
    # og_crb scales as 1 / amplitude: the amplitude meeting the precision at each frequency
    amps = np.array([og_crb(controller, disturbance, loop, noise_var, SineProbe(float(f), 1.0),
                            n_steps=n_steps) for f in grid]) / (precision * og)
    # a tiny precision (or og) asks for amplitudes no command can carry
    weakest = float(np.min(np.max(amps, axis=1)))
    if not weakest <= v.MAX_SAMPLE:
        raise LqgDesignError(
            f"precision = {precision:g} needs a probe amplitude of at least {weakest:.3g} at "
            f"every candidate frequency, beyond the {v.MAX_SAMPLE:g} a command sample may hold")
    keep = np.max(amps, axis=1) <= v.MAX_SAMPLE
    grid, amps, L = grid[keep], amps[keep], L[keep]
    added = amps**2 / 2 / np.abs(1 + L) ** 2
    best = int(np.argmin(added.sum(axis=1)))
    probe = SineProbe(float(grid[best]), tuple(amps[best].tolist()))
    out = added[best].copy()
    total = added.sum(axis=1)
    for arr in (out, grid, total):
        arr.setflags(write=False)
    return ProbeDesign(probe, out, out / base, float(precision), grid, total)
