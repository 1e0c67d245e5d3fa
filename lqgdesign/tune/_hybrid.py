"""The hybrid controller from POL telemetry: ``design()`` on chosen modes, tuned leaky
integrators on the others.

MICADO's baseline controls tip-tilt (and possibly a few more modes carrying vibrations,
such as astigmatism) with an LQG, and every other mode with a leaky integrator whose gain
CLOSE adapts on sky. :func:`design_hybrid` does both from one POL record: each LQG mode
gets its own :func:`~lqgdesign.tune.design` (so the controller stays decoupled), and each
integrator mode the gain that minimises its replayed residual variance
(:func:`lqgdesign.analysis.replay_variance`: the POL played through the integrator's closed
loop, with the exact correction for the POL's noise), the gain a converged CLOSE would
settle on for that record. The blocks are put together by
:func:`lqgdesign.controllers.hybrid`.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import control
import numpy as np
from threadpoolctl import threadpool_limits

from .. import _validate as v
from ..analysis import replay_variance
from ..controllers import controller_matrices, hybrid, integrator
from ..controllers._base import as_statespace
from ..errors import LqgDesignError
from ..loop import Loop
from ._design import DESIGN_HOLDOUT, Design, _design, _input, _noise_var, _progress
from ._gain import largest_stable_gain, scan_and_refine
from ._robust import check_og_range

__all__ = ["HYBRID_GAIN_GRID", "HYBRID_LEAK", "HybridDesign", "design_hybrid"]

#: leak of the integrators of :func:`design_hybrid` (the MICADO baseline's leaky integrator)
HYBRID_LEAK = 0.99
#: gains scanned in the stable interval before the bounded refinement of each integrator
HYBRID_GAIN_GRID = 24


@dataclass(frozen=True, eq=False)
class HybridDesign:
    """Result of :func:`design_hybrid`.

    Attributes
    ----------
    controller : control.StateSpace
        The hybrid controller, from ``y`` to ``u`` on every mode of the POL.
    lqg_modes : tuple of int
        The modes (columns of the POL, 0-based) under LQG, in increasing order.
    integrator_modes : tuple of int
        The other modes, under leaky integrators, in increasing order.
    designs : tuple of Design
        One :func:`design` per LQG mode, in the order of ``lqg_modes``.
    gains : (len(integrator_modes),) array
        Integrator gain per integrator mode.
    leak : float
        The integrators' leak.
    noise_var : (n_modes,) array
        Measurement noise variance per mode (given, or estimated from the POL).
    predicted_variance : (n_modes,) array
        Residual variance per mode predicted from the record: the held-out replay of
        each LQG design, the replay of the whole record for each integrator.
    og_range : (float, float) or None
        The interval of true optical-gain mismatch the design was made robust for.
    loop : Loop
        The loop designed for.
    time : float
        Seconds the design took.
    outliers : (n_steps, n_modes) bool array or None
        The POL samples repaired before the design (glitches, see :func:`design`): True
        where a sample was replaced; all False for a clean record.
    """

    controller: control.StateSpace
    lqg_modes: tuple
    integrator_modes: tuple
    designs: tuple
    gains: np.ndarray
    leak: float
    noise_var: np.ndarray
    predicted_variance: np.ndarray
    og_range: tuple | None
    loop: Loop
    time: float
    outliers: np.ndarray | None = None


def design_hybrid(pol, *, fs=None, delay=None, lqg_modes=None, leak=HYBRID_LEAK,
                  noise_var=None, orders=None, fudges=None, method: str = "subspace",
                  fine: bool = True, og_range=None, progress=None,
                  jobs: int = 1) -> HybridDesign:
    """LQG on ``lqg_modes`` and tuned leaky integrators on the other modes, from POL data.

    The record's glitches are found and repaired once, as :func:`design` does (one
    :class:`lqgdesign.OutlierWarning`, or a refusal naming the frames), before the noise
    estimate, the LQG designs and the integrator replays. The LQG modes are designed one
    by one by :func:`design` (with ``orders``, ``fudges``, ``method``, ``fine`` and
    ``og_range``). Each integrator mode ``i`` gets the gain
    ``g`` minimising ``replay_variance(integrator(g, leak), pol_i)`` over the whole
    record (the first ``delay`` + 100 frames warm the loop up): :data:`HYBRID_GAIN_GRID`
    gains scanned in the stable interval ``(0, g_max)``, the best refined by bounded
    scalar minimisation. With ``og_range = (lo, hi)``, ``g_max`` is the largest gain
    still stable at og = ``hi``, so every mode is stable over the interval.

    Parameters
    ----------
    pol : (n_steps,) or (n_steps, n_modes) array, or Telemetry
        POL measurements of every mode (``n_steps >= 1024``; one mode or more), or a
        :class:`lqgdesign.telemetry.Telemetry` (its ``.pol()``, ``.fs`` and ``.delay``).
    fs : float
        Frame rate in Hz (> 0; required for an array, must match a Telemetry's).
    delay : int
        Loop delay in frames (>= 1; default 2, or the Telemetry's).
    lqg_modes : sequence of int, optional
        Columns of ``pol`` (0-based, distinct) controlled by an LQG; may be empty.
        Default None: the tip-tilt columns that exist, (0, 1) for two modes or more,
        (0,) for a one-mode record (its one mode under LQG).
    leak : float
        Leak of the integrators, in (0, 1]. Default :data:`HYBRID_LEAK`.
    noise_var : float or (n_modes,) array, optional
        Measurement noise variance per mode (> 0); None estimates it with
        :func:`lqgdesign.identify.noise_variance`.
    orders, fudges : sequence, optional
        The coarse search grids of each LQG :func:`design`.
    method : str
        ``"subspace"`` or ``"ar"``, for the LQG modes.
    fine : bool
        Run the fine stages of each LQG :func:`design`.
    og_range : (float, float), optional
        Interval of true optical-gain mismatch, ``0 < lo < hi``: robust LQG designs, and
        integrator gains stable up to og = ``hi``.
    progress : None, bool or callable
        True prints progress lines; a callable receives each message string.
    jobs : int
        Processes designing the LQG modes at once (>= 1, at most the number of LQG modes
        and of CPUs). With more than one, each runs one BLAS thread and the per-candidate
        progress messages are left out (one message per finished mode remains); the
        designs are the same up to rounding of the BLAS.

    Returns
    -------
    HybridDesign

    Raises
    ------
    LqgDesignError
        What :func:`design` raises, ``lqg_modes`` naming a column that does not exist
        (or twice), ``leak`` outside (0, 1], or an estimated noise variance that is
        not finite and > 0.

    Warns
    -----
    OutlierWarning
        Outlying samples were repaired (once for the record, as :func:`design` says).
    """
    t_start = time.perf_counter()
    data, fs, delay, mask = _input(pol, fs, delay)
    m = data.shape[1]
    say = _progress(progress)
    lqg_set = _lqg_modes(lqg_modes, m)
    rest = tuple(i for i in range(m) if i not in lqg_set)
    lk = v.positive("leak", leak)
    if lk > 1:
        raise LqgDesignError(f"leak must be in (0, 1], got {leak!r}")
    rng = None if og_range is None else check_og_range(og_range)
    nv = _noise_var(data, fs, noise_var)
    loop = Loop(fs, delay)

    jobs = min(v.integer("jobs", jobs, minimum=1), max(len(lqg_set), 1), os.cpu_count() or 1)
    # the repaired, centred column: design()'s search without a second outlier pass
    tasks = [(data[:, [i]], {"fs": fs, "delay": delay, "noise_var": nv[i], "orders": orders,
                             "fudges": fudges, "method": method, "refine": False,
                             "holdout": DESIGN_HOLDOUT, "fine": fine, "og_range": rng})
             for i in lqg_set]
    designs: list[Design] = []
    if jobs > 1:
        # spawn: a fresh interpreter per worker (forking a process holding BLAS threads can
        # deadlock); one BLAS thread each, so the workers do not fight over the cores
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            for i, (des, mats) in zip(lqg_set, pool.map(_design_one, tasks), strict=True):
                des = dataclasses.replace(des, controller=as_statespace(*mats, fs, name="lqg"))
                designs.append(des)
                say(f"mode {i}: LQG order {des.order}, fudge {des.fudge:.3g}")
    else:
        for i, (pol_i, options) in zip(lqg_set, tasks, strict=True):
            des = _design(pol_i, **options, progress=lambda msg, i=i: say(f"mode {i}: {msg}"),
                          t_start=time.perf_counter())
            designs.append(des)
            say(f"mode {i}: LQG order {des.order}, fudge {des.fudge:.3g}")
    gains, predicted = np.empty(len(rest)), np.empty(m)
    g_max = largest_stable_gain(loop.with_og(1.0 if rng is None else rng[1]), leak=lk)
    warm = delay + 100
    for k, i in enumerate(rest):
        gains[k], predicted[i] = _integrator_gain(data[:, [i]], loop, nv[i], lk, g_max, warm)
        say(f"mode {i}: integrator gain {gains[k]:.4g}")
    # each LQG design's outliers are its column's of the record
    designs = [dataclasses.replace(des, outliers=mask[:, [i]])
               for i, des in zip(lqg_set, designs, strict=True)]
    for i, des in zip(lqg_set, designs, strict=True):
        predicted[i] = des.predicted_variance[0]
    blocks = [des.controller for des in designs]
    groups = [[i] for i in lqg_set]
    if rest:
        blocks.append(integrator(gains, fs=fs, leak=lk))
        groups.append(list(rest))
    controller = hybrid(blocks, modes=groups)
    for arr in (gains, nv, predicted):
        arr.setflags(write=False)
    return HybridDesign(controller, lqg_set, rest, tuple(designs), gains, lk, nv, predicted, rng,
                        loop, time.perf_counter() - t_start, mask)


def _design_one(task):
    """One LQG mode's design() in a worker process, on one BLAS thread: the Design without
    its controller (a control.StateSpace does not pickle) and the controller's matrices."""
    pol, options = task
    with threadpool_limits(limits=1):
        des = _design(pol, **options, progress=None, t_start=time.perf_counter())
    return dataclasses.replace(des, controller=None), controller_matrices(des.controller)


def _lqg_modes(lqg_modes, m) -> tuple:
    if lqg_modes is None:
        return tuple(range(min(2, m)))          # tip and tilt, those the record has
    idx = np.atleast_1d(np.asarray(lqg_modes, dtype=object))
    what = f"lqg_modes must be distinct integers in [0, {m - 1}] (columns of pol)"
    if idx.ndim != 1:
        raise LqgDesignError(f"{what}, got {lqg_modes!r}")
    out = sorted(v.integer("lqg_modes", i, minimum=0) for i in idx)
    if len(set(out)) != len(out) or (out and out[-1] >= m):
        raise LqgDesignError(f"{what}, got {lqg_modes!r}")
    return tuple(out)


def _integrator_gain(pol, loop, noise_var, leak, g_max, warm):
    """The gain in (0, g_max) minimising the replayed residual of one mode, and that residual."""
    def cost(g):
        ctrl = integrator(g, fs=loop.fs, leak=leak)
        return float(replay_variance(ctrl, pol, loop, noise_var, start=warm)[0])

    return scan_and_refine(cost, g_max * np.linspace(0.02, 0.98, HYBRID_GAIN_GRID),
                           xatol=1e-5 * g_max)
