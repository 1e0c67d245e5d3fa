"""The report of a supervised run: the residual against the frozen-time bound over time.

A run of ``lqgdesign.simulate(..., supervisor=...)`` on a non-stationary night
(:func:`lqgdesign.scenarios.micado_night`) is judged against the frozen-time bound
``B(t)`` of that night (:func:`lqgdesign.analysis.frozen_bound`): the minimum variance of
the conditions frozen at ``t``. The figures computed here, per mode ``i``:

* on short blocks (``short_block``, 1 s) from 0, the residual's mean square
  ``mean_{k in block} r_k[i]^2`` beside the block's mean bound ``mean_{k in block}
  B_i(k / fs)``: the curve over time;
* on blocks of ``block`` s (10 s) from ``start`` (30 s), the block ratio
  ``rho_j = mean r^2 / mean B`` (:func:`lqgdesign.analysis.block_ratios`), and from them
  the target figures of a supervised night (docs/supervision.md):

  - the median of ``rho_j`` over the blocks;
  - the worst ``rho_j`` among the blocks that begin ``lag`` s (10 s) or more after the
    latest event before them and hold no event
    (:func:`lqgdesign.analysis.after_events` with ``block``);
  - the night's mean, ``mean_j rho_j``;
  - beside it, the night's mean residual over its mean bound, ``sum_j mean r^2 /
    sum_j mean B`` over the same blocks (equal blocks: the ratio of the means).

A figure that cannot be computed (no bound given, no block after an event, a diverged
run's infinite residual) is ``n/a`` or ``unstable`` with the reason in the page, never NaN.

:func:`supervised_report` renders the page with the template of
:func:`lqgdesign.report.controller_report` (one self-contained HTML file, figures inlined as
SVG); :func:`supervised_figure` is its main figure as a matplotlib ``Figure`` (the
``lqgdesign supervise`` command saves it); :func:`supervised_summary` gives the numbers.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass

import jinja2
import numpy as np
from matplotlib.figure import Figure

from .. import _validate as v
from .._version import VERSION
from ..analysis import BlockRatios, FrozenBound, after_events, block_ratios, frozen_bound
from ..errors import LqgDesignError
from ..loop import Loop, require_loop
from ._html import _TEMPLATE, REPORT_MODES, _Section, _svg, _table
from ._numbers import number_text, ratio_text, rms_text

__all__ = ["SupervisedSummary", "supervised_figure", "supervised_report", "supervised_summary"]

#: seconds of the report's short blocks (the residual curve over time), its 10 s blocks,
#: the start of the first block and the settling time after an event (the supervisor's targets)
SUPERVISED_SHORT_BLOCK = 1.0
SUPERVISED_BLOCK = 10.0
SUPERVISED_START = 30.0
SUPERVISED_LAG = 10.0
#: the report warns when a mode's median block ratio exceeds the first, or a block that
#: begins ``lag`` or more after an event the second (the supervisor's targets on a default night)
SUPERVISED_MEDIAN_WARNING = 1.1
SUPERVISED_SETTLED_WARNING = 1.3
#: grid step of the frozen-time bound computed when only a night is given (s)
SUPERVISED_BOUND_STEP = 1.0

_NO_BOUND = "no frozen-time bound given (pass night= or frozen=)"
#: the columns of the report's updates table (per-mode cells hold one value per mode)
UPDATE_COLUMNS = ("time s", "applied s", "trigger", "accepted", "reason", "order", "fudge",
                  "og_est", "predicted variance")


@dataclass(frozen=True, eq=False)
class SupervisedSummary:
    """The figures of a supervised run against its frozen-time bound
    (:func:`supervised_summary`; the module docstring gives the equations).

    Attributes
    ----------
    fs : float
        Frame rate in Hz.
    n_modes : int
        Number of modes.
    events : (n_events,) array
        Event times in s.
    swaps : (n_swaps,) array
        Times in s at which an accepted update's controller took over (``applied``).
    short_starts : (n_short,) array
        Start of each short block in s (from 0).
    short_residual : (n_short, n_modes) array
        Mean square of the residual over each short block (``inf`` where not finite).
    short_bound : (n_short, n_modes) array or None
        Mean frozen-time bound over each short block; None without a bound.
    blocks : BlockRatios or None
        The blocks of ``block`` s from ``start``; None without a bound or when the run is
        too short for one block (``reason`` says which).
    after : (n_blocks,) bool array or None
        The blocks that begin ``lag`` s or more after an event and hold none.
    median : (n_modes,) array
        Median block ratio (NaN when unknown).
    worst_after : (n_modes,) array
        Largest block ratio among the ``after`` blocks (NaN when there is none).
    mean : (n_modes,) array
        Mean block ratio, the night's mean (NaN when unknown).
    night_ratio : (n_modes,) array
        The blocks' summed mean squares over their summed mean bounds (NaN when unknown).
    block, start, lag, short_block : float
        The block length, the first block's start, the settling time after an event and the
        short block length, in s.
    reason : str
        Why the block figures are unknown ("" when they are known).
    """

    fs: float
    n_modes: int
    events: np.ndarray
    swaps: np.ndarray
    short_starts: np.ndarray
    short_residual: np.ndarray
    short_bound: np.ndarray | None
    blocks: BlockRatios | None
    after: np.ndarray | None
    median: np.ndarray
    worst_after: np.ndarray
    mean: np.ndarray
    night_ratio: np.ndarray
    block: float
    start: float
    lag: float
    short_block: float
    reason: str

    def table(self) -> tuple[list[str], list[list[str]], list[str]]:
        """The target figures as text: ``(header, rows, notes)``, one row per mode, every
        figure formatted (``n/a`` or ``unstable`` instead of NaN or inf) and ``notes`` the
        reasons of every ``n/a`` shown."""
        header = ["mode", "median block ratio",
                  f"worst block >= {self.lag:g} s after an event", "night mean (of ratios)",
                  "night mean residual / mean bound"]
        rows, notes = [], []
        for i in range(self.n_modes):
            rows.append([str(i), number_text(self.median[i]), number_text(self.worst_after[i]),
                         number_text(self.mean[i]), number_text(self.night_ratio[i])])
        if self.reason:
            notes.append(f"n/a: {self.reason}")
        elif self.after is not None and not self.after.any():
            notes.append(f"worst block n/a: no block of {self.block:g} s from {self.start:g} s "
                         f"begins {self.lag:g} s or more after an event without holding one")
        if self.blocks is not None and np.any(~np.isfinite(self.blocks.residual)):
            notes.append("unstable: a block's residual is not finite (the run diverged)")
        return header, rows, notes


def supervised_summary(run, *, night=None, frozen=None, events=None,
                       block=SUPERVISED_BLOCK, start=SUPERVISED_START, lag=SUPERVISED_LAG,
                       short_block=SUPERVISED_SHORT_BLOCK) -> SupervisedSummary:
    """The figures of a supervised run against the frozen-time bound of its night.

    Parameters
    ----------
    run : SimulationResult
        A run of ``lqgdesign.simulate(..., supervisor=...)`` (its ``updates`` not None),
        frame 0 at t = 0.
    night : Night, optional
        The night the run was simulated on (:func:`lqgdesign.scenarios.micado_night`):
        its events, and its frozen-time bound when ``frozen`` is not given (computed on a
        1 s grid, :func:`lqgdesign.analysis.frozen_bound`; about 40 ms a grid point).
    frozen : FrozenBound, optional
        The frozen-time bound of the run's night, covering the run. Without it and without
        ``night``, the block figures are ``n/a`` (the residual alone is shown).
    events : sequence of float, optional
        Event times in s (default: ``night.events``, else none).
    block : float
        Length of the blocks of the ratios in s (finite, > 0). Default 10.
    start : float
        Start of the first block in s (finite, >= 0). Default 30.
    lag : float
        Settling time after an event in s (finite, >= 0). Default 10.
    short_block : float
        Length of the short blocks of the curve over time in s (finite, > 0). Default 1.

    Returns
    -------
    SupervisedSummary
    """
    r, fs, updates = _check_run(run)
    n_steps, m = r.shape
    block, short_block = v.positive("block", block), v.positive("short_block", short_block)
    start, lag = (v.positive("start", start, allow_zero=True),
                  v.positive("lag", lag, allow_zero=True))
    if night is not None:
        for attr in ("d", "events", "frozen", "duration", "loop", "noise_var"):
            if not hasattr(night, attr):
                raise LqgDesignError(f"night must be a Night (scenarios.micado_night), got a "
                                     f"{type(night).__name__} without {attr!r}")
        if np.shape(night.d)[0] != n_steps:
            raise LqgDesignError(f"night must be the run's night: it has {np.shape(night.d)[0]} "
                                 f"frames, the run {n_steps}")
    if frozen is not None and not isinstance(frozen, FrozenBound):
        raise LqgDesignError(f"frozen must be a FrozenBound (analysis.frozen_bound), got a "
                             f"{type(frozen).__name__}")
    if frozen is None and night is not None:
        frozen = frozen_bound(night, step=SUPERVISED_BOUND_STEP)
    if frozen is not None and frozen.variance.shape[1] != m:
        raise LqgDesignError(f"frozen must be the bound of the run's {m} mode(s), got "
                             f"{frozen.variance.shape[1]}")
    if events is None:
        events = () if night is None else night.events
    ev = np.sort(v.matrix("events", events, ndim=1)) if np.size(events) else np.zeros(0)
    swaps = updates["applied"][updates["accepted"] & np.isfinite(updates["applied"])]

    short = _short_blocks(r, fs, short_block, frozen)
    nan = np.full(m, np.nan)
    med, worst, mean, night_ratio = nan, nan.copy(), nan.copy(), nan.copy()
    blocks = after = None
    reason = ""
    if frozen is None:
        reason = _NO_BOUND
    elif n_steps / fs < start + block * (1 - 1e-12):
        reason = (f"the run ({n_steps / fs:g} s) is shorter than one block of {block:g} s "
                  f"from {start:g} s")
    else:
        blocks = block_ratios(r, frozen, fs=fs, block=block, start=start)
        after = after_events(blocks.starts, ev, lag=lag, block=block)
        with np.errstate(invalid="ignore"):
            med = np.median(blocks.ratio, axis=0)
            mean = np.mean(blocks.ratio, axis=0)
            night_ratio = blocks.residual.sum(axis=0) / blocks.bound.sum(axis=0)
            if after.any():
                worst = np.max(blocks.ratio[after], axis=0)
    out = SupervisedSummary(fs, m, ev, swaps, *short, blocks, after, med, worst, mean,
                            night_ratio, block, start, lag, short_block, reason)
    for arr in (ev, swaps, *short, after, med, worst, mean, night_ratio):
        if arr is not None:
            arr.setflags(write=False)
    return out


def supervised_figure(run, *, night=None, frozen=None, events=None, block=SUPERVISED_BLOCK,
                      start=SUPERVISED_START, lag=SUPERVISED_LAG,
                      short_block=SUPERVISED_SHORT_BLOCK, title=None,
                      summary=None, fig=None) -> Figure:
    """The residual of a supervised run against its frozen-time bound, over time.

    One panel per mode (the first :data:`~lqgdesign.report.REPORT_MODES`): the residual's
    mean square on ``short_block`` blocks and the frozen-time bound averaged over the same
    blocks (log scale); then the block ratios of ``block`` s from ``start`` (1: the bound);
    then the optical-gain estimate of every update against the true og. Every panel marks
    the swaps (the ``applied`` times of the accepted updates, solid green) and the events
    (dotted red). The arguments are those of :func:`supervised_summary`.

    Parameters
    ----------
    run : SimulationResult
        A supervised run (``updates`` not None).
    night : Night, optional
        Its night: events, true og and (without ``frozen``) the frozen-time bound.
    frozen : FrozenBound, optional
        The frozen-time bound of the run's night.
    events : sequence of float, optional
        Event times in s (default the night's).
    block : float
        Block length of the ratios in s (> 0). Default 10.
    start : float
        Start of the first block in s (>= 0). Default 30.
    lag : float
        Settling time after an event in s (>= 0), for the blocks marked as settled.
        Default 10.
    short_block : float
        Block length of the curves in s (> 0). Default 1.
    title : str, optional
        Figure title.
    summary : SupervisedSummary, optional
        The run's summary, if already computed with the same arguments (it is not
        recomputed; the other arguments but ``run``, ``night`` and ``title`` are then
        ignored).
    fig : matplotlib.figure.Figure, optional
        An empty figure to draw in, e.g. ``matplotlib.pyplot.figure()`` for a notebook or
        a window (default: a new figure outside pyplot, 11 in wide).

    Returns
    -------
    matplotlib.figure.Figure
        ``fig`` when given.
    """
    if summary is None:
        summary = supervised_summary(run, night=night, frozen=frozen, events=events,
                                     block=block, start=start, lag=lag,
                                     short_block=short_block)
    elif not isinstance(summary, SupervisedSummary):
        raise LqgDesignError(f"summary must be a SupervisedSummary, got "
                             f"{type(summary).__name__}")
    _, _, updates = _check_run(run)
    shown = list(range(min(summary.n_modes, REPORT_MODES)))
    n_rows = len(shown) + 2
    if fig is None:
        fig = Figure(figsize=(11.0, 2.4 * n_rows), layout="constrained")
    elif not isinstance(fig, Figure) or fig.axes:
        raise LqgDesignError(f"fig must be an empty matplotlib Figure, got {fig!r}")
    axes = fig.subplots(n_rows, 1, sharex=True, squeeze=False)[:, 0]
    _draw_mean_squares(axes[:len(shown)], summary, shown, getattr(night, "unit", "units"))
    _draw_ratios(axes[len(shown)], summary, shown)
    _draw_og(axes[-1], summary, updates, _true_og(night, frozen), run, shown)
    for ax in axes:
        _mark(ax, summary)
    axes[0].legend(fontsize=7, loc="upper left", ncols=4)
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(0.0, _duration(run))
    if title:
        fig.suptitle(title)
    return fig


def supervised_report(run, *, night=None, frozen=None, events=None, loop: Loop | None = None,
                      block=SUPERVISED_BLOCK, start=SUPERVISED_START, lag=SUPERVISED_LAG,
                      short_block=SUPERVISED_SHORT_BLOCK, title: str | None = None,
                      command: str | None = None, source: str | None = None) -> str:
    """The HTML report of a supervised run, as a string (one self-contained page).

    Sections: the run and its provenance; the target figures (median block ratio, worst
    block after an event, night mean: :func:`supervised_summary`); the residual against
    the frozen-time bound over time with the swaps and events marked, and the table of the
    blocks; the updates table (one row per row of ``run.updates``); the optical-gain
    estimate over time against the true og; warnings. Save it with
    :func:`lqgdesign.report.save_report`.

    Parameters
    ----------
    run : SimulationResult
        A run of ``lqgdesign.simulate(..., supervisor=...)`` (``updates`` not None).
    night : Night, optional
        The night it ran on: events, true og, and the frozen-time bound when ``frozen``
        is not given.
    frozen : FrozenBound, optional
        The frozen-time bound of the run's night (:func:`lqgdesign.analysis.frozen_bound`).
    events : sequence of float, optional
        Event times in s (default the night's).
    loop : Loop, optional
        The loop (default the night's), shown in the provenance.
    block : float
        Block length of the ratios in s (> 0). Default 10.
    start : float
        Start of the first block in s (>= 0). Default 30.
    lag : float
        Settling time after an event in s (>= 0). Default 10.
    short_block : float
        Block length of the curve over time in s (> 0). Default 1.
    title : str, optional
        Page title.
    command : str, optional
        The command line that made the run, shown in the provenance.
    source : str, optional
        Where the run came from (a scenario name, a file and its SHA-256), shown in the
        provenance.

    Returns
    -------
    str
        The page.
    """
    r, fs, updates = _check_run(run)
    summary = supervised_summary(run, night=night, frozen=frozen, events=events, block=block,
                                 start=start, lag=lag, short_block=short_block)
    if loop is None and night is not None:
        loop = night.loop
    if loop is not None:
        require_loop(loop)
        if abs(loop.fs - fs) > 1e-9 * fs:
            raise LqgDesignError(f"loop runs at {loop.fs:g} Hz, the run at {fs:g} Hz")
    m = summary.n_modes
    accepted = updates["accepted"]
    swaps = summary.swaps
    warnings = []

    prov = [("run", f"{r.shape[0]} frames ({r.shape[0] / fs:g} s) at {fs:g} Hz, "
                    f"{m} mode(s)")]
    if source:
        prov.insert(0, ("source", source))
    if loop is not None:
        prov.append(("loop", f"{loop.fs:g} Hz, delay {loop.delay} frames"))
    if night is not None:
        mag = getattr(night, "magnitude", None)
        prov.append(("night", str(getattr(night, "name", "given")) + (
            "" if mag is None else f", magnitude {float(mag):g}")))
    prov += [("events", ", ".join(f"{e:g} s" for e in summary.events) or "none"),
             ("updates", f"{updates.size}, {int(accepted.sum())} accepted, {swaps.size} "
                         "applied before the run ended"),
             ("frozen-time bound", "not given" if summary.short_bound is None else
              "og_bound of the conditions frozen at t (analysis.frozen_bound), linear in t "
              "between its grid points"),
             ("lqgdesign", VERSION),
             ("generated", datetime.datetime.now(datetime.timezone.utc).strftime(
                 "%Y-%m-%d %H:%M UTC"))]
    if command:
        prov.append(("command", command))
    sections = [_Section("Run and provenance", "inputs", tables=[_table(["item", "value"],
                                                                          prov)])]

    header, rows, notes = summary.table()
    sections.append(_Section(
        "Target figures", "targets",
        f"Per mode, the ratio of the residual's mean square to the mean frozen-time bound "
        f"on {summary.block:g} s blocks from {summary.start:g} s: their median, the worst "
        f"block that begins {summary.lag:g} s or more after the latest event and holds "
        f"none, their mean (the night's mean), and the blocks' summed mean squares over "
        f"their summed bounds.",
        tables=[_table(header, rows)] + ([_table(["note"], [[n] for n in notes])]
                                         if notes else [])))

    block_tables = []
    if summary.blocks is not None:
        br = summary.blocks
        block_rows = [[f"{s:g}", "yes" if a else "no",
                       *(ratio_text(br.residual[j, i], br.bound[j, i]) for i in range(m)),
                       *(rms_text(br.residual[j, i]) for i in range(m)),
                       *(rms_text(br.bound[j, i]) for i in range(m))]
                      for j, (s, a) in enumerate(zip(br.starts, summary.after, strict=True))]
        block_tables.append(_table(
            ["start s", f">= {summary.lag:g} s after an event",
             *(f"ratio {i}" for i in range(m)), *(f"residual rms {i}" for i in range(m)),
             *(f"bound rms {i}" for i in range(m))], block_rows))
    sections.append(_Section(
        "Residual against the frozen-time bound", "residual",
        f"The residual's mean square on {summary.short_block:g} s blocks beside the "
        f"frozen-time bound averaged over the same blocks (the minimum variance of the "
        f"conditions frozen at each time), and the block ratios of {summary.block:g} s "
        f"from {summary.start:g} s (1: the bound). Green lines: swaps (an accepted "
        f"update's controller taking over); red dotted lines: events (the start of a step "
        f"or a ramp in a schedule)."
        + (f" The ratios are n/a: {summary.reason}." if summary.reason else ""),
        [_svg(supervised_figure(run, night=night, summary=summary))], block_tables))

    up_rows = [_update_row(row) for row in updates]
    sections.append(_Section(
        "Updates", "updates",
        "One row per call of the supervisor's update: the end of the window it designed "
        "from, when the new controller took over, what triggered it, the guard's verdict "
        "and reason, and per mode the order, fudge factor and optical-gain estimate of the "
        "design and the predicted residual variance of the controller that runs after it.",
        tables=[_table(UPDATE_COLUMNS, up_rows)] if up_rows else []))
    known = night is not None or frozen is not None
    og_text = ("The optical-gain estimate each update reconstructed the POL with, per mode, "
               "held until the next update (a swapped-in controller assumes it from its "
               "takeover on)" + (", against the true og of the night." if known else
                                 "; the true og is not known (no night nor bound given)."))
    sections.append(_Section("Optical-gain estimate", "og", og_text,
                             [_svg(_og_figure(summary, updates, _true_og(night, frozen),
                                              run))]))

    if not np.all(np.isfinite(r)):
        warnings.append("the run diverged: its residual is not finite")
    if updates.size == 0:
        warnings.append("no update was made (the run is shorter than one window)")
    elif not accepted.any():
        warnings.append("no update was accepted: the starting controller ran the whole run")
    faults = [row for row in updates if not row["accepted"]
              and not str(row["reason"]).startswith("refused: held-out score")]
    if faults:
        warnings.append(f"{len(faults)} update(s) refused for another reason than the score, "
                        f"first at {faults[0]['time']:g} s: {faults[0]['reason']}")
    for i in range(m):
        if summary.median[i] > SUPERVISED_MEDIAN_WARNING:
            warnings.append(f"mode {i}: the median block ratio is {summary.median[i]:.3g} "
                            f"(above {SUPERVISED_MEDIAN_WARNING:g})")
        if summary.blocks is not None and summary.after.any():
            settled = summary.blocks.ratio[summary.after, i]
            j = int(np.argmax(settled))
            if settled[j] > SUPERVISED_SETTLED_WARNING:
                t0 = summary.blocks.starts[summary.after][j]
                warnings.append(f"mode {i}: the block at {t0:g} s, {summary.lag:g} s or more "
                                f"after an event, is {number_text(settled[j], '.3g')} times "
                                f"the frozen-time bound (above {SUPERVISED_SETTLED_WARNING:g})")
    late = updates["accepted"] & ~np.isfinite(updates["applied"])
    if late.any():
        warnings.append(f"{int(late.sum())} accepted update(s) not applied: the run ended "
                        "during the latency")
    sections.append(_Section("Warnings", "warnings"))
    env = jinja2.Environment(loader=jinja2.PackageLoader("lqgdesign.report", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"]))
    return env.get_template(_TEMPLATE).render(
        title=title or "lqgdesign supervised run report", sections=sections,
        warnings=warnings)



# ------------------------------------------------------------------ helpers
def _check_run(run):
    """``(residual (n_steps, n_modes), fs, updates)`` of a supervised run, checked."""
    for attr in ("residual", "fs", "updates"):
        if not hasattr(run, attr):
            raise LqgDesignError(f"run must be a SimulationResult of simulate(..., "
                                 f"supervisor=...), got a {type(run).__name__}")
    if run.updates is None:
        raise LqgDesignError("run must come from simulate(..., supervisor=...): its updates "
                             "are None")
    r = np.asarray(run.residual, dtype=float)
    r = r.reshape(r.shape[0], -1)
    fs = v.positive("run.fs", run.fs)
    updates = np.asarray(run.updates)
    names = ("time", "applied", "accepted", "trigger", "reason", "order", "fudge", "og_est",
             "predicted")
    if updates.dtype.names is None or any(n not in updates.dtype.names for n in names):
        raise LqgDesignError(f"run.updates must be the structured table of simulate(..., "
                             f"supervisor=...) with fields {names}")
    if updates.size and updates["og_est"].reshape(updates.size, -1).shape[1] != r.shape[1]:
        raise LqgDesignError("run.updates must have one og_est per mode of the residual")
    return r, fs, updates


def _short_blocks(r, fs, block, frozen):
    """``(starts, mean square, mean bound or None)`` on blocks of ``block`` s from 0."""
    n_steps, m = r.shape
    if n_steps / fs < block * (1 - 1e-12):
        raise LqgDesignError(f"short_block must be at most the run's length "
                             f"({n_steps / fs:g} s), got {block:g} s")
    if round(block * fs) < 1:
        raise LqgDesignError(f"short_block must be at least one frame (1 / fs = {1 / fs:g} "
                             f"s), got {block:g} s")
    if frozen is not None:
        br = block_ratios(r, frozen, fs=fs, block=block, start=0.0)
        return br.starts, np.array(br.residual), np.array(br.bound)
    n_blocks = int(np.floor(n_steps / fs / block * (1 + 1e-12)))
    starts = block * np.arange(n_blocks)
    ms = np.empty((n_blocks, m))
    with np.errstate(over="ignore", invalid="ignore"):
        # the framing of analysis.block_ratios: frames round(t fs) <= k < round((t + T) fs)
        for j, s0 in enumerate(starts):
            seg = r[int(round(s0 * fs)):min(n_steps, int(round((s0 + block) * fs)))]
            x = np.mean(seg**2, axis=0)
            ms[j] = np.where(np.all(np.isfinite(seg), axis=0) & np.isfinite(x), x, np.inf)
    return starts, ms, None


def _per_mode_text(values, spec, *, integer=False):
    vals = np.asarray(values).reshape(-1)
    if integer:
        return ", ".join(str(int(x)) if x >= 0 else "n/a" for x in vals)
    return ", ".join(number_text(x, spec) for x in vals)


def _update_row(row):
    """One row of the updates table as text (``n/a`` where the update gave no value)."""
    applied = float(row["applied"])
    applied_text = (format(applied, "g") if np.isfinite(applied) else
                    "run ended first" if row["accepted"] else "not applied")
    return [format(float(row["time"]), "g"), applied_text, str(row["trigger"]),
            "yes" if row["accepted"] else "no", str(row["reason"]),
            _per_mode_text(row["order"], "", integer=True),
            _per_mode_text(row["fudge"], ".4g"), _per_mode_text(row["og_est"], ".4g"),
            _per_mode_text(row["predicted"], ".4g")]


def _duration(run):
    return np.asarray(run.residual).shape[0] / float(run.fs)


def _finite(x):
    """Values for drawing: non-finite ones become gaps."""
    x = np.asarray(x, dtype=float)
    return np.where(np.isfinite(x), x, np.nan)


def _mark(ax, summary):
    for k, t in enumerate(summary.swaps):
        ax.axvline(t, color="C2", lw=0.9, alpha=0.8, label="swap" if k == 0 else None)
    for k, t in enumerate(summary.events):
        ax.axvline(t, color="C3", lw=1.0, ls=":", label="event" if k == 0 else None)


def _draw_mean_squares(axes, summary, shown, unit):
    t = summary.short_starts + summary.short_block / 2
    for ax, i in zip(axes, shown, strict=True):
        ax.semilogy(t, _finite(summary.short_residual[:, i]), color="C0", lw=1.0,
                    label=f"residual, mean square on {summary.short_block:g} s")
        if summary.short_bound is not None:
            ax.semilogy(t, summary.short_bound[:, i], color="k", ls="--", lw=1.0,
                        label="frozen-time bound")
        if summary.blocks is not None:
            br = summary.blocks
            edges = np.append(br.starts, br.starts[-1] + br.block)
            ax.stairs(_finite(br.residual[:, i]), edges, baseline=None, color="C1", lw=1.4,
                      label=f"residual, mean square on {br.block:g} s")
        if not np.all(np.isfinite(summary.short_residual[:, i])):
            ax.text(0.99, 0.9, "diverged", transform=ax.transAxes, ha="right", color="C3")
        ax.set_ylabel(f"mode {i} [{unit}$^2$]")
        ax.grid(True, which="both", alpha=0.3)


def _draw_ratios(ax, summary, shown):
    ax.axhline(1.0, color="k", lw=0.8)
    if summary.blocks is None:
        ax.text(0.5, 0.5, f"block ratios n/a: {summary.reason}", transform=ax.transAxes,
                ha="center", va="center")
        ax.set_ylabel("block ratio")
        return
    br = summary.blocks
    edges = np.append(br.starts, br.starts[-1] + br.block)
    for i in shown:
        ax.stairs(_finite(br.ratio[:, i]), edges, baseline=None, color=f"C{4 + i}", lw=1.4,
                  label=f"mode {i}")
    settled = br.starts[summary.after]
    if settled.size:
        ax.plot(settled + br.block / 2, np.ones(settled.size), "v", color="0.4", ms=5,
                label=f">= {summary.lag:g} s after an event")
    finite = br.ratio[np.isfinite(br.ratio)]
    if finite.size and finite.max() > 5.0:        # a wide range (a line appeared): log
        ax.set_yscale("log")
    ax.set_ylabel(f"ratio on {br.block:g} s")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", ncols=4)


def _true_og(night, frozen):
    """``(t, og)`` of the true optical gain: the night's per frame, else the frozen-time
    bound's on its grid, else None."""
    if night is not None and hasattr(night, "og") and hasattr(night, "fs"):
        og = np.asarray(night.og, dtype=float).reshape(-1)
        return np.arange(og.size) / float(night.fs), og
    if frozen is not None:
        return np.asarray(frozen.times), np.asarray(frozen.og)
    return None


def _draw_og(ax, summary, updates, true, run, shown):
    if true is not None:
        ax.plot(*true, color="k", lw=1.2, label="true og")
    if updates.size:
        t = np.append(updates["time"], _duration(run))
        est = updates["og_est"].reshape(updates.size, -1)
        for i in shown:
            ax.stairs(_finite(est[:, i]), t, baseline=None, color=f"C{4 + i}", lw=1.2,
                      label=f"og_est mode {i}")
            ax.plot(updates["time"], _finite(est[:, i]), ".", color=f"C{4 + i}")
    else:
        ax.text(0.5, 0.5, "no update", transform=ax.transAxes, ha="center", va="center")
    ax.set_ylabel("optical gain")
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left", ncols=4)


def _og_figure(summary, updates, true, run):
    fig = Figure(figsize=(11.0, 3.0), layout="constrained")
    ax = fig.subplots()
    _draw_og(ax, summary, updates, true, run, list(range(min(summary.n_modes,
                                                                REPORT_MODES))))
    _mark(ax, summary)
    ax.set_xlabel("time [s]")
    ax.set_xlim(0.0, _duration(run))
    return fig
