"""The yardstick of a non-stationary night: the frozen-time bound and block ratios.

Frozen-time bound
    At time ``t`` the conditions frozen (every schedule held at its value at ``t``: the
    disturbance's spectrum ``S_t`` and the true optical gain ``og_t``) have a minimum
    variance, the og-aware bound of :func:`og_bound`::

        B(t) = og_bound(S_t, loop, noise_var, [og_t]) = minimum_variance(S_t, loop,
               noise_var / og_t^2),

    what a controller that knew the conditions of the moment and had adapted to them
    would reach. :func:`frozen_bound` evaluates it on a grid of times.

Block ratio
    Per mode, the mean of the squared residual over a block of ``block`` s divided by the
    mean of the frozen-time bound over the same frames (the bound linearly interpolated
    in time between its grid points)::

        ratio_i = mean_{k in block} r_k[i]^2 / mean_{k in block} B_i(k / fs).

Event
    The start of a step or of a ramp in a schedule
    (:attr:`lqgdesign.disturbances.Schedule.events`); :func:`after_events` marks the
    blocks that begin long enough after the latest one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..errors import LqgDesignError
from ._og import og_bound

__all__ = ["BlockRatios", "FrozenBound", "after_events", "block_ratios", "frozen_bound"]


@dataclass(frozen=True, eq=False)
class FrozenBound:
    """The frozen-time bound of a night on a grid of times (:func:`frozen_bound`).

    Attributes
    ----------
    times : (n,) array
        Grid times in s, increasing from 0.
    variance : (n, n_modes) array
        The bound at each time, per mode (units^2).
    og : (n,) array
        The true optical-gain mismatch at each time.
    """

    times: np.ndarray
    variance: np.ndarray
    og: np.ndarray

    def at(self, t) -> np.ndarray:
        """The bound interpolated linearly in time (held beyond the grid's ends).

        Parameters
        ----------
        t : float or (n_t,) array
            Times in s, finite.

        Returns
        -------
        (n_modes,) or (n_t, n_modes) array
        """
        tt = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(tt)):
            raise LqgDesignError(f"t must be finite times in s, got {t!r}")
        out = np.column_stack([np.interp(tt.reshape(-1), self.times, self.variance[:, i])
                               for i in range(self.variance.shape[1])])
        return out[0] if tt.ndim == 0 else out


@dataclass(frozen=True, eq=False)
class BlockRatios:
    """Residual over frozen-time bound on consecutive blocks (:func:`block_ratios`).

    Attributes
    ----------
    starts : (n_blocks,) array
        Start time of each block in s.
    ratio : (n_blocks, n_modes) array
        ``residual / bound``: 1 is what the best controller of each moment would do.
    residual : (n_blocks, n_modes) array
        Mean square of the residual over each block (``inf`` for a block where a
        diverged run's residual is not finite).
    bound : (n_blocks, n_modes) array
        Mean frozen-time bound over each block's frames.
    block : float
        Block length in s.
    """

    starts: np.ndarray
    ratio: np.ndarray
    residual: np.ndarray
    bound: np.ndarray
    block: float


def frozen_bound(night, *, step=1.0) -> FrozenBound:
    """The frozen-time bound of a night, on a time grid of ``step`` seconds up to its end.

    At each grid time ``t``, ``og_bound(model_t, night.loop, night.noise_var, [og_t])``
    with ``(model_t, og_t) = night.frozen(t)`` (module docstring).

    Parameters
    ----------
    night : Night
        A night (:func:`lqgdesign.scenarios.micado_night`), or any object with
        ``duration`` (s), ``loop``, ``noise_var`` and ``frozen(t) -> (DisturbanceModel or
        Psd, og)``.
    step : float
        Grid step in s (finite, > 0). Default 1.

    Returns
    -------
    FrozenBound

    Examples
    --------
    >>> from lqgdesign.scenarios import micado_night
    >>> from lqgdesign.analysis import frozen_bound
    >>> fb = frozen_bound(micado_night("stationary", duration=4.0, seed=0), step=2.0)
    >>> fb.times.tolist(), fb.variance.shape
    ([0.0, 2.0, 4.0], (3, 2))
    """
    step = v.positive("step", step)
    for attr in ("duration", "loop", "noise_var", "frozen"):
        if not hasattr(night, attr):
            raise LqgDesignError(f"night must be a Night (micado_night), got a "
                                 f"{type(night).__name__} without {attr!r}")
    duration = v.positive("night.duration", night.duration)
    n = int(np.floor(duration / step * (1 + 1e-12))) + 1
    times = np.arange(n) * step
    rows, ogs = [], []
    for t in times:
        model, og = night.frozen(float(t))
        rows.append(og_bound(model, night.loop, night.noise_var, [og])[0])
        ogs.append(float(og))
    out = (times, np.array(rows), np.array(ogs))
    for arr in out:
        arr.setflags(write=False)
    return FrozenBound(*out)


def block_ratios(residual, frozen: FrozenBound, *, fs, block=10.0, start=30.0) -> BlockRatios:
    """Per mode, the residual's mean square over blocks against the mean frozen-time bound.

    The blocks are ``[start + j block, start + (j + 1) block)`` s, frames
    ``round(t fs) <= k < round((t + block) fs)``, every whole block within the record;
    over each, ``mean r_k^2`` and ``mean B(k / fs)`` with ``B`` the frozen-time bound
    interpolated linearly between its grid points (module docstring).

    Parameters
    ----------
    residual : (n_steps,) or (n_steps, n_modes) array
        The residual series ``r_k`` (e.g. ``simulate(...).residual``), frame 0 at t = 0.
        Non-finite samples (a diverged run) make their block's mean square ``inf``.
    frozen : FrozenBound
        The bound of the same night (:func:`frozen_bound`), on the same modes; its grid
        must reach the record's end within one grid step.
    fs : float
        Frame rate in Hz (finite, > 0).
    block : float
        Block length in s (finite, > 0; at least one frame). Default 10.
    start : float
        Start of the first block in s (finite, >= 0). Default 30.

    Returns
    -------
    BlockRatios
    """
    if not isinstance(frozen, FrozenBound):
        raise LqgDesignError(f"frozen must be a FrozenBound (analysis.frozen_bound), got a "
                             f"{type(frozen).__name__}")
    fs = v.positive("fs", fs)
    block = v.positive("block", block)
    start = v.positive("start", start, allow_zero=True)
    r = np.asarray(residual, dtype=float)
    r = r[:, None] if r.ndim == 1 else r
    m = frozen.variance.shape[1]
    if r.ndim != 2 or r.shape[1] != m:
        raise LqgDesignError(f"residual must have shape (n_steps,) or (n_steps, {m}) (the "
                             f"frozen bound's modes), got {np.shape(residual)}")
    n_steps = r.shape[0]
    step = float(np.max(np.diff(frozen.times))) if frozen.times.size > 1 else 0.0
    if n_steps / fs > frozen.times[-1] + step + 1e-9 * max(1.0, n_steps / fs):
        raise LqgDesignError(
            f"residual ({n_steps / fs:g} s at {fs:g} Hz) is longer than the frozen bound's "
            f"grid ({frozen.times[-1]:g} s, step {step:g} s): compute the bound of this night")
    if round(block * fs) < 1:
        raise LqgDesignError(f"block must be at least one frame (1 / fs = {1 / fs:g} s), "
                             f"got {block:g} s")
    n_blocks = int(np.floor((n_steps / fs - start) / block * (1 + 1e-12))) if (
        n_steps / fs > start) else 0
    if n_blocks < 1:
        raise LqgDesignError(
            f"residual must cover at least one block of {block:g} s from start = {start:g} s, "
            f"got {n_steps / fs:g} s")
    starts = start + block * np.arange(n_blocks)
    res, bnd = np.empty((n_blocks, m)), np.empty((n_blocks, m))
    with np.errstate(over="ignore", invalid="ignore"):
        for j, s0 in enumerate(starts):
            k0, k1 = int(round(s0 * fs)), min(n_steps, int(round((s0 + block) * fs)))
            seg = r[k0:k1]
            ms = np.mean(seg**2, axis=0)
            res[j] = np.where(np.all(np.isfinite(seg), axis=0) & np.isfinite(ms), ms, np.inf)
            bnd[j] = np.mean(frozen.at(np.arange(k0, k1) / fs), axis=0)
    ratio = res / bnd
    for arr in (starts, ratio, res, bnd):
        arr.setflags(write=False)
    return BlockRatios(starts, ratio, res, bnd, block)


def after_events(starts, events, *, lag=10.0, block=None) -> np.ndarray:
    """Which blocks begin ``lag`` s or more after the latest event before them.

    A block of start ``s`` is *after events* when ``s - e >= lag`` for the latest event
    ``e <= s`` (a block with no event before it counts as after). With ``block``, a block
    that holds an event (``s < e < s + block``) is not after events either.

    Parameters
    ----------
    starts : (n_blocks,) array
        Block start times in s (``BlockRatios.starts``), finite.
    events : sequence of float
        Event times in s (``Night.events``), finite; may be empty.
    lag : float
        Settling time in s (finite, >= 0). Default 10.
    block : float, optional
        Block length in s (finite, > 0). Default None: events inside a block are not
        looked at.

    Returns
    -------
    (n_blocks,) bool array
    """
    s = v.matrix("starts", starts, ndim=1)
    ev = np.sort(v.matrix("events", events, ndim=1)) if np.size(events) else np.zeros(0)
    lag = v.positive("lag", lag, allow_zero=True)
    length = None if block is None else v.positive("block", block)
    out = np.ones(s.size, dtype=bool)
    for j, s0 in enumerate(s):
        before = ev[ev <= s0]
        # a start computed as start + j block may miss an event time by a rounding
        if before.size and s0 - before[-1] < lag - 1e-9 * max(1.0, abs(s0)):
            out[j] = False
        if length is not None and np.any((ev > s0) & (ev < s0 + length)):
            out[j] = False
    return out
