"""The demo: the supervisor on a MICADO night, then the data-driven pipeline case by case.

The night (:func:`run_night`): a MICADO tip-tilt night whose conditions change
(:func:`lqgdesign.scenarios.micado_night`: a fan line drifting, a wind gust, a line
switching on at 70 s) starts under an integrator; a :class:`lqgdesign.tune.Supervisor`
re-designs the controller from the last window of telemetry at every interval (and on
drift) and swaps it in when the guard accepts it. It is judged against the frozen-time
bound (:func:`lqgdesign.analysis.frozen_bound`) on 10 s blocks, beside the LQG designed
once (the supervisor's first design, kept all night) and the integrator at its best fixed
gain.

The stationary cases (:func:`run_case`): for each disturbance case, a first closed loop
with an integrator records telemetry; the POL is reconstructed from it;
:func:`lqgdesign.tune.design` identifies a model per axis and tunes order and fudge factor
on that POL alone; the designed LQG is then scored exactly against the scenario's true PSD,
next to the best integrator (gain optimised on the same true PSD) and the minimum-variance
bound, and validated in a fresh closed-loop run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from . import _validate as v
from ._simulate import simulate
from .analysis import (
    FrozenBound,
    after_events,
    block_ratios,
    frozen_bound,
    minimum_variance,
    residual_variance,
)
from .controllers import integrator
from .loop import Loop
from .models import Psd
from .report._loop_figures import draw_rejection_and_psd
from .scenarios import MICADO_CASES, MICADO_MAGNITUDE, micado, micado_night
from .telemetry import Telemetry
from .tune import Supervisor, best_integrator_gain, design

__all__ = ["AXES", "FIRST_LOOP_GAIN", "NIGHT_BLOCK", "NIGHT_INTERVAL", "NIGHT_LAG",
           "NIGHT_LATENCY", "NIGHT_START", "NIGHT_WINDOW", "AxisResult", "CaseResult",
           "NightResult", "night_table", "results_figure", "results_table", "run", "run_case",
           "run_night"]

#: gain of the integrator that runs the first closed loop (telemetry recording)
FIRST_LOOP_GAIN = 0.3
AXES = ("tip", "tilt")
#: the night's supervisor (s): a 10 s window and 1 s latency as in the supervisor's
#: benchmark; an interval of 20 s, not its 5 s, to keep the main job well under 30 s on two
#: cores (the drift trigger makes the early update when the line appears). Measured on the default
#: night, seeds 1 and 2: the settled blocks end at 1.09 to 1.17 times the bound at 20 s,
#: 1.06 to 1.13 at 5 s, for 11 s of CPU instead of 16 s (seed 2);
#: ``studies/recompute_interval.py`` sweeps the interval
NIGHT_INTERVAL, NIGHT_WINDOW, NIGHT_LATENCY = 20.0, 10.0, 1.0
#: the night's yardstick (s): blocks of NIGHT_BLOCK from NIGHT_START, settled NIGHT_LAG
#: after an event
NIGHT_BLOCK, NIGHT_START, NIGHT_LAG = 10.0, 30.0, 10.0
#: the controllers of the night, in the order of its table
NIGHT_CONTROLLERS = ("supervised", "LQG designed once", "integrator")


@dataclass(frozen=True)
class AxisResult:
    """Residual rms (mas) of one axis of one case.

    Attributes
    ----------
    integrator_gain : float
        Gain of the best integrator (optimised on the true PSD).
    integrator_rms, lqg_rms, bound_rms : float
        Exact residual rms of the best integrator, of the designed LQG and of
        the minimum-variance bound, on the true PSD, mas.
    simulated_rms : float
        Residual rms of the designed LQG in a fresh closed-loop run, mas.
    order : int
        Identification order the design chose.
    fudge : float
        Fudge factor the design chose.
    noise_var : float
        True measurement noise variance, mas^2.
    estimated_noise_var : float
        The noise variance the design estimated from the POL, mas^2.
    """

    integrator_gain: float
    integrator_rms: float
    lqg_rms: float
    bound_rms: float
    simulated_rms: float
    order: int
    fudge: float
    noise_var: float
    estimated_noise_var: float


@dataclass(frozen=True)
class CaseResult:
    """Result of one case of :func:`run_case`.

    Attributes
    ----------
    case : str
        The MICADO case.
    axes : tuple of AxisResult
        Tip, then tilt.
    controllers : tuple
        ``(integrator, LQG)`` per axis, for the figures.
    psd : Psd
        The true total PSD of the case.
    loop : Loop
        The loop of the case.
    """

    case: str
    axes: tuple[AxisResult, ...]
    controllers: tuple
    psd: Psd
    loop: Loop


def run_case(case: str, *, magnitude: float = MICADO_MAGNITUDE, duration: float = 60.0, seed=1,
             full_search: bool = False, progress=None) -> CaseResult:
    """Run the pipeline on one MICADO case; the first half of the run records telemetry.

    Parameters
    ----------
    case : str
        One of :data:`lqgdesign.scenarios.MICADO_CASES`.
    magnitude : float
        Guide-star magnitude.
    duration : float
        Seconds of disturbance; the first half records the telemetry, the
        second half validates the design.
    seed : None, int or numpy.random.Generator
        Source of every random draw of the case.
    full_search : bool
        Run the fine stages of :func:`lqgdesign.design`.
    progress : callable, optional
        Receives one message string per axis.
    """
    gen = v.rng(seed)
    sc = micado(case=case, magnitude=magnitude, duration=duration, seed=gen)
    loop, nv, fs = sc.loop, sc.noise_var, sc.fs
    half = sc.d.shape[0] // 2
    first = simulate(integrator(FIRST_LOOP_GAIN, fs=fs, n_modes=2), sc.d[:half], loop,
                     nv, seed=gen)
    pol = Telemetry.from_simulation(first, loop).pol()
    psd = sc.total_psd()
    axes, ctrls = [], []
    for i, name in enumerate(AXES):
        if progress:
            progress(f"{case}, {name}: designing from {pol.shape[0]} POL samples")
        des = design(pol[:, i], fs=fs, delay=loop.delay, fine=full_search)
        true_psd = psd.mode(i)
        gain = best_integrator_gain(true_psd, loop, nv[i])
        integ = integrator(gain, fs=fs)
        check = simulate(des.controller, sc.d[half:, i], loop, nv[i], seed=gen)
        burn = min(1000, check.residual.size // 4)  # the validation run starts from rest
        axes.append(AxisResult(
            integrator_gain=float(gain[0]),
            integrator_rms=_rms(residual_variance(integ, true_psd, loop, nv[i])),
            lqg_rms=_rms(residual_variance(des.controller, true_psd, loop, nv[i])),
            bound_rms=_rms(minimum_variance(true_psd, loop, nv[i])),
            simulated_rms=float(np.sqrt(np.mean(check.residual[burn:] ** 2))),
            order=int(des.order), fudge=float(des.fudge), noise_var=float(nv[i]),
            estimated_noise_var=float(des.noise_var[0])))
        ctrls.append((integ, des.controller))
    return CaseResult(case, tuple(axes), tuple(ctrls), psd, loop)


def results_table(results, magnitude: float) -> str:
    """The demo's table: per case and axis, rms in mas of integrator, LQG, bound, simulation.

    Parameters
    ----------
    results : sequence of CaseResult
        As :func:`run` returns.
    magnitude : float
        Guide-star magnitude, for the title.
    """
    lines = [f"MICADO SCAO tip-tilt, 500 Hz, delay 2, guide star magnitude {magnitude:g}",
             f"{'case':<26}{'axis':<6}{'integrator':>16}{'designed LQG':>24}{'bound':>8}"
             f"{'LQG sim.':>10}",
             f"{'':<26}{'':<6}{'(gain) rms':>16}{'(order, fudge) rms':>24}{'rms':>8}{'rms':>10}"]
    for res in results:
        for name, a in zip(AXES, res.axes, strict=True):
            lines.append(
                f"{res.case:<26}{name:<6}{f'({a.integrator_gain:.2f}) {a.integrator_rms:.2f}':>16}"
                f"{f'({a.order}, {a.fudge:.3g}) {a.lqg_rms:.2f}':>24}{a.bound_rms:>8.2f}"
                f"{a.simulated_rms:>10.2f}")
    lines.append("rms in mas per axis; integrator and LQG scored exactly on the true PSD; "
                 "'LQG sim.' is a fresh closed-loop run")
    return "\n".join(lines)


def results_figure(results, *, axis: int = 1, night: NightResult | None = None) -> Figure:
    """The night (two rows, with ``night``), then one row per case: rejection functions
    and open-loop vs residual PSDs of one axis.

    Parameters
    ----------
    results : sequence of CaseResult
        As :func:`run` returns (may be empty with ``night``).
    axis : int
        0 for tip, 1 for tilt.
    night : NightResult, optional
        As :func:`run_night` returns.
    """
    extra = 0 if night is None else 2
    n_rows = len(results) + extra
    if n_rows == 0:
        raise v.LqgDesignError("results_figure needs at least one case or a night")
    fig = Figure(figsize=(11, 3.6 * n_rows), layout="constrained")
    grid = fig.add_gridspec(n_rows, 2)
    if night is not None:
        _draw_night([fig.add_subplot(grid[0, :]), fig.add_subplot(grid[1, :])], night, axis)
    rows = [[fig.add_subplot(grid[extra + j, 0]), fig.add_subplot(grid[extra + j, 1])]
            for j in range(len(results))]
    for row, res in zip(rows, results, strict=True):
        integ, lqg_ctrl = res.controllers[axis]
        a = res.axes[axis]
        draw_rejection_and_psd(row, {f"integrator g={a.integrator_gain:.2f}": integ,
                                     f"LQG order {a.order}": lqg_ctrl},
                               res.psd.mode(axis), res.loop, a.noise_var)
        row[0].set_title(f"{res.case} ({AXES[axis]}): rejection")
        row[1].set_title(f"{res.case} ({AXES[axis]}): PSDs")
    return fig


def run(*, magnitude: float = MICADO_MAGNITUDE, duration: float = 60.0, seed=1, cases=MICADO_CASES,
        full_search: bool = False, progress=None) -> list[CaseResult]:
    """All cases from the same seed (so they share the atmosphere): a list of CaseResult.

    Parameters
    ----------
    magnitude, duration, full_search, progress
        As :func:`run_case`.
    seed : None or int
        Seed from which every case restarts.
    cases : sequence of str
        Cases of :data:`lqgdesign.scenarios.MICADO_CASES` to run.
    """
    if isinstance(seed, np.random.Generator):
        raise v.LqgDesignError("seed must be None or an integer here: each case restarts from it")
    return [run_case(c, magnitude=magnitude, duration=duration, seed=seed,
                     full_search=full_search, progress=progress) for c in cases]


@dataclass(frozen=True, eq=False)
class NightResult:
    """Result of :func:`run_night`.

    Attributes
    ----------
    night : Night
        The night (:func:`lqgdesign.scenarios.micado_night`).
    frozen : FrozenBound
        Its frozen-time bound on a 1 s grid.
    residuals : dict
        ``{name: (n_steps, 2) residual}`` for the names of :data:`NIGHT_CONTROLLERS`.
    ratios : dict
        ``{name: (n_blocks, 2) block ratios}`` (residual mean square over the mean
        frozen-time bound on blocks of :data:`NIGHT_BLOCK` s from :data:`NIGHT_START`).
    starts : (n_blocks,) array
        Start of each block in s.
    after : (n_blocks,) bool array
        The blocks that begin :data:`NIGHT_LAG` s or more after an event and hold none.
    updates : structured array
        The supervised run's updates (``SimulationResult.updates``).
    integrator_gain : (2,) array
        The integrator's fixed gain (the best on the conditions at 0 s).
    once : tuple
        ``(order, fudge)`` per axis of the LQG designed once.
    interval, window, latency : float
        The supervisor's settings in s.
    """

    night: object
    frozen: FrozenBound
    residuals: dict
    ratios: dict
    starts: np.ndarray
    after: np.ndarray
    updates: np.ndarray
    integrator_gain: np.ndarray
    once: tuple
    interval: float
    window: float
    latency: float


class _FirstDesign:
    """A Supervisor, as the simulator sees it, that keeps its first accepted update (the
    LQG designed once is the supervisor's first design)."""

    def __init__(self, supervisor):
        self.supervisor, self.first = supervisor, None

    def __getattr__(self, name):
        return getattr(self.supervisor, name)

    def update(self, telemetry, controller, *, valid=None):
        out = self.supervisor.update(telemetry, controller, valid=valid)
        if out.accepted and self.first is None:
            self.first = out
        return out


def run_night(*, night: str = "default", magnitude: float = MICADO_MAGNITUDE, duration=None,
              seed=1, interval: float = NIGHT_INTERVAL, window: float = NIGHT_WINDOW,
              latency: float = NIGHT_LATENCY, quick: bool = True,
              progress=None) -> NightResult:
    """The supervised night against the LQG designed once and the integrator.

    The night starts under the integrator of gain :data:`FIRST_LOOP_GAIN`; the supervisor
    (``Supervisor(interval=, window=, latency=)``) re-designs from the last ``window`` s
    every ``interval`` s and on drift. Beside it, on the same disturbance and noise: the
    supervisor's first accepted controller kept all night (the LQG designed once, from the
    first window) and the integrator at the gain minimising the residual variance of the
    conditions frozen at 0 s (:func:`lqgdesign.tune.best_integrator_gain`). Each is scored
    by its block ratios ``mean r^2 / mean B`` over blocks of :data:`NIGHT_BLOCK` s from
    :data:`NIGHT_START` s, ``B`` the frozen-time bound (:func:`lqgdesign.analysis.block_ratios`).

    Parameters
    ----------
    night : str
        One of :data:`lqgdesign.scenarios.MICADO_NIGHTS`.
    magnitude : float
        Guide-star magnitude.
    duration : float, optional
        Length in s (default the night's, 120 s); at least ``NIGHT_START + NIGHT_BLOCK``.
    seed : None or int
        Source of the night and of the measurement noise (the same noise for the three
        controllers).
    interval, window, latency : float
        The supervisor's settings in s.
    quick : bool
        The supervisor's searches without their fine stages.
    progress : callable, optional
        Receives one message string per stage.
    """
    if isinstance(seed, np.random.Generator):
        raise v.LqgDesignError("seed must be None or an integer here")
    night_seed, noise_seed = np.random.SeedSequence(seed).spawn(2)
    nt = micado_night(night, magnitude=magnitude, duration=duration,
                      seed=np.random.default_rng(night_seed))
    if nt.duration < NIGHT_START + NIGHT_BLOCK:
        raise v.LqgDesignError(f"duration must be at least {NIGHT_START + NIGHT_BLOCK:g} s "
                               f"(one block of {NIGHT_BLOCK:g} s from {NIGHT_START:g} s), "
                               f"got {nt.duration:g}")
    say = progress or (lambda msg: None)
    loop, nv, fs = nt.loop, nt.noise_var, nt.fs
    sup = _FirstDesign(Supervisor(interval=interval, window=window, latency=latency,
                                  design_options={"fine": False} if quick else None))
    say(f"night {nt.name}: {nt.duration:g} s under the supervisor (interval {interval:g} s, "
        f"window {window:g} s, latency {latency:g} s)")

    def noise():                          # the same noise series for every controller
        return np.random.default_rng(noise_seed)

    start = integrator(FIRST_LOOP_GAIN, fs=fs, n_modes=2)
    runs = {"supervised": simulate(start, nt.d, loop, nv, seed=noise(), og=nt.og,
                                   supervisor=sup)}
    if sup.first is None:
        raise v.LqgDesignError("the supervisor accepted no controller on this night")
    say(f"night {nt.name}: the LQG designed once and the integrator on the same night")
    runs["LQG designed once"] = simulate(sup.first.controller, nt.d, loop, nv, seed=noise(),
                                         og=nt.og)
    gain = best_integrator_gain(nt.frozen(0.0)[0], loop, nv)
    runs["integrator"] = simulate(integrator(gain, fs=fs), nt.d, loop, nv, seed=noise(),
                                  og=nt.og)
    say(f"night {nt.name}: the frozen-time bound")
    fb = frozen_bound(nt, step=1.0)
    ratios, starts = {}, None
    for name, r in runs.items():
        br = block_ratios(r.residual, fb, fs=fs, block=NIGHT_BLOCK, start=NIGHT_START)
        ratios[name], starts = br.ratio, br.starts
    after = after_events(starts, nt.events, lag=NIGHT_LAG, block=NIGHT_BLOCK)
    once = tuple((int(o), float(f)) for o, f in zip(sup.first.order, sup.first.fudge,
                                                    strict=True))
    return NightResult(nt, fb, {k: r.residual for k, r in runs.items()}, ratios, starts,
                       after, runs["supervised"].updates, np.asarray(gain), once, interval,
                       window, latency)


def night_table(res: NightResult) -> str:
    """The night's table: per controller and axis, the median block ratio, the worst block
    settled after an event and the night's mean ratio, against the frozen-time bound.

    Parameters
    ----------
    res : NightResult
        As :func:`run_night` returns.
    """
    nt, upd = res.night, res.updates
    lines = [f"MICADO night '{nt.name}', {nt.duration:g} s, events at "
             + ", ".join(f"{e:g}" for e in nt.events) + f" s; supervisor every "
             f"{res.interval:g} s on the last {res.window:g} s, latency {res.latency:g} s: "
             f"{upd.size} updates, {int(np.sum(upd['accepted']))} swaps",
             f"{'controller':<26}{'axis':<6}{'median':>8}{'worst settled':>15}{'mean':>8}"]
    for name in NIGHT_CONTROLLERS:
        ratio = res.ratios[name]
        label = {"LQG designed once": "LQG designed once",
                 "integrator": "integrator (best gain)"}.get(name, name)
        for i, axis in enumerate(AXES):
            worst = np.max(ratio[res.after, i]) if res.after.any() else np.nan
            lines.append(f"{label:<26}{axis:<6}{np.median(ratio[:, i]):>8.3g}"
                         f"{worst:>15.3g}{np.mean(ratio[:, i]):>8.3g}")
    lines.append(f"ratios: residual mean square / frozen-time bound on {NIGHT_BLOCK:g} s blocks "
                 f"from {NIGHT_START:g} s (1 = the best controller of each moment); 'worst "
                 f"settled': blocks {NIGHT_LAG:g} s or more after an event; the LQG designed "
                 "once is the supervisor's first design (orders "
                 + ", ".join(f"{o}" for o, _ in res.once) + "); the integrator's gains "
                 + ", ".join(f"{g:.2f}" for g in res.integrator_gain)
                 + " are the best on the conditions at 0 s")
    return "\n".join(lines)


def _draw_night(axes, res: NightResult, axis: int) -> None:
    """The night on two axes: the 1 s mean square of each controller's residual against the
    frozen-time bound, and the block ratios; swaps and events marked."""
    nt, fs = res.night, res.night.fs
    n = int(round(fs))
    top, bottom = axes
    for name in NIGHT_CONTROLLERS:
        r2 = res.residuals[name][:, axis] ** 2
        k = r2.size // n
        top.semilogy(np.arange(k) + 0.5, r2[:k * n].reshape(k, n).mean(axis=1), lw=1,
                     label=name)
        bottom.semilogy(res.starts + NIGHT_BLOCK / 2, res.ratios[name][:, axis], "o-", ms=3,
                        lw=1, label=name)
    top.semilogy(res.frozen.times, res.frozen.variance[:, axis], "k--", lw=1.2,
                 label="frozen-time bound")
    bottom.axhline(1.0, color="k", ls="--", lw=1)
    swaps = res.updates["applied"][res.updates["accepted"]]
    for ax in axes:
        for t in swaps[np.isfinite(swaps)]:
            ax.axvline(t, color="g", lw=0.6, alpha=0.6)
        for e in nt.events:
            ax.axvline(e, color="r", lw=0.8, ls=":")
        ax.set_xlim(0, nt.duration)
    top.set_ylabel("mas$^2$ (1 s mean square)")
    bottom.set_ylabel(f"ratio to the bound ({NIGHT_BLOCK:g} s blocks)")
    bottom.set_xlabel("time [s] (green: swaps; red dotted: events)")
    top.set_title(f"night '{nt.name}' ({AXES[axis]}): residual against the frozen-time bound")
    bottom.set_title("block ratios")
    top.legend(fontsize=7, loc="upper left", ncols=2)


def _rms(var) -> float:
    return float(np.sqrt(np.asarray(var)[0]))
