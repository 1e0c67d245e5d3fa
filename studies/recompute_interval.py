"""The seed's parameter to optimise: how often the supervisor recomputes the LQG on a night.

Usage: ``python studies/recompute_interval.py [--output DIR] [--night NAME] [--seed N]
[--intervals S ...] [--windows S ...] [--latency S] [--quick] [--scheduler serial|tcp://HOST:PORT]
[--workers N]``. A sweep on ``lqgdesign.sweep`` (a Dask LocalCluster by default, or the
existing cluster at ``--scheduler``), every point a whole night
(:func:`lqgdesign.scenarios.micado_night`, ``"default"`` by default: the 60 Hz fan line
drifting, the wind gust from 40 s, a 118 Hz line on at 70 s; the same night and noise at
every point) run in closed loop from the integrator of gain 0.3:

* supervised (:class:`lqgdesign.tune.Supervisor` in ``simulate(supervisor=)``) for every
  recomputation interval (default 2, 5, 10, 20 and 60 s, and never: an interval longer
  than the night, so the controller is designed once from the first window, and with the
  drift trigger on, redesigned only when the trigger fires), window (5, 10 and 30 s) and
  drift trigger (on, off), at the latency (``--latency``, 1 s);
* beside them: the LQG designed once (per mode) from the POL of the integrator's first
  30 s, the CLOSE-adapted integrator (:class:`lqgdesign.tune.Close` with
  ``simulate(adapt=)``, from the same integrator) and the LQG robust over og (0.5, 2)
  designed once like the first.

Each point's figure is the night's mean residual, the mean square of the residual over the
10 s blocks from 30 s on averaged over tip and tilt (mas^2), and its ratio to the mean
frozen-time bound of those blocks (:func:`lqgdesign.analysis.frozen_bound`,
:func:`lqgdesign.analysis.block_ratios`); also the worst mode's median block ratio, its
worst block beginning 10 s or more after an event (:func:`lqgdesign.analysis.after_events`),
and the mean over those settled blocks alone (mean residual over mean bound), the updates
made and accepted, and each update's CPU time (one BLAS thread; the largest after the first,
whose full search is the longest). Two optima are printed: the supervised point of the
smallest night ratio (the benchmark's figure), and that of the smallest settled ratio, since the
night's mean also holds the block in which a line appears, whose ratio depends on how soon
the drift trigger sees it as much as on the interval.

Writes ``recompute_interval.csv`` (the sweep's output, one row per point, with its identity
in ``recompute_interval.csv.json``: run again with the same options and folder, an
interrupted run resumes; with other options, it is refused: give another folder) and
``recompute_interval.png``, and prints the table and the optima. An interval of 0 in the
table means never.

``--quick``: a 24 s night whose gust comes at 6 s and whose 118 Hz line switches on at 14 s,
window 3 s, 3 s blocks from 6 s, intervals 3 s and never, a small design search, serially
unless ``--scheduler`` or ``--workers`` is given (for the test suite).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings

import numpy as np
import sweep_common
from matplotlib.figure import Figure

import lqgdesign as lq
from lqgdesign.analysis import after_events, block_ratios, frozen_bound
from lqgdesign.disturbances import ScheduledVibration
from lqgdesign.report import save_figure
from lqgdesign.scenarios import micado_night

INTERVALS = (2.0, 5.0, 10.0, 20.0, 60.0, 0.0)      # 0: never
WINDOWS = (5.0, 10.0, 30.0)
LATENCY = 1.0
BASELINES = ("LQG once", "CLOSE integrator", "robust LQG")
ROBUST_RANGE = (0.5, 2.0)
START_GAIN = 0.3
#: the full study's blocks: 10 s from 30 s on, a block settled 10 s after an event
FULL = {"block": 10.0, "start": 30.0, "lag": 10.0, "pol_seconds": 30.0}
#: the quick study's night and blocks
QUICK = {"block": 3.0, "start": 6.0, "lag": 3.0, "pol_seconds": 6.0, "duration": 24.0,
         "gust": ((6.0, 1.0), (8.0, 2.0)), "line_on": 14.0}
QUICK_INTERVALS, QUICK_WINDOWS = (3.0, 0.0), (3.0,)
QUICK_DESIGN = {"orders": (8, 16), "fudges": (0.3, 3.0), "fine": False}
RESULTS = ["mean_residual", "mean_bound", "ratio", "median_ratio", "after_event_ratio",
           "settled_ratio", "n_updates", "n_accepted", "update_cpu_s", "update_cpu_max_s",
           "update_cpu_warm_max_s", "diverged"]

# (night, seed, quick) -> (Night, FrozenBound), filled once per process. A plain dict, not
# functools.lru_cache: a cache wrapper pickles by reference to this script, which the
# workers of an existing cluster do not have
_nights: dict = {}


def the_night(night, seed, quick):
    """The night of the study and its frozen-time bound (cached per process)."""
    key = (night, seed, quick)
    if key not in _nights:
        if quick:
            # the default night's lines with its 118 Hz line on at QUICK["line_on"]
            base = micado_night("default", seed=0, duration=1.0)
            on = float(base.lines[-1].rms_tip(100.0))
            switch = [(QUICK["line_on"], 0.0), (QUICK["line_on"] + 0.1, on)]
            lines = [*base.lines[:-1],
                     ScheduledVibration(base.lines[-1].freq, base.lines[-1].damping, switch,
                                        switch)]
            nt = micado_night(night, seed=seed, duration=QUICK["duration"], lines=lines,
                              windshake=list(QUICK["gust"]))
        else:
            nt = micado_night(night, seed=seed)
        _nights[key] = (nt, frozen_bound(nt))
    return _nights[key]


class _Timed:
    """A Supervisor whose ``update`` calls are timed (CPU seconds); all else delegated."""

    def __init__(self, supervisor):
        self._sup, self.cpu = supervisor, []

    def __getattr__(self, name):
        return getattr(self._sup, name)

    def observe(self, chunk):
        return self._sup.observe(chunk)

    def update(self, telemetry, controller, *, valid=None):
        t0 = time.process_time()
        try:
            return self._sup.update(telemetry, controller, valid=valid)
        finally:
            self.cpu.append(time.process_time() - t0)


def designed_once(nt, seed, pol_seconds, og_range, options):
    """Per mode, the LQG designed from the POL of the integrator's first ``pol_seconds``."""
    n = int(round(pol_seconds * nt.fs))
    first = lq.simulate(lq.integrator(START_GAIN, fs=nt.fs, n_modes=2), nt.d[:n], nt.loop,
                        nt.noise_var, og=nt.og[:n], seed=seed)
    pol = lq.Telemetry.from_simulation(first, nt.loop).pol()
    return lq.controllers.hybrid([
        lq.design(pol[:, i], fs=nt.fs, delay=nt.loop.delay, og_range=og_range,
                  **options).controller for i in range(2)])


def night_point(controller, interval, window, drift, night, night_seed, latency, quick, rng):
    """One controller (or supervisor setting) over the whole night: the figures of
    :data:`RESULTS`."""
    del rng                  # every point on the same night and noise (night_seed)
    warnings.simplefilter("ignore")
    nt, fb = the_night(night, night_seed, quick)
    par = QUICK if quick else FULL
    options = QUICK_DESIGN if quick else {}
    seed = night_seed + 1000
    start = lq.integrator(START_GAIN, fs=nt.fs, n_modes=2)
    cpu, n_acc = [], 0
    if controller == "supervised":
        sup = _Timed(lq.tune.Supervisor(
            interval=interval if interval > 0 else 10.0 * nt.duration, window=window,
            latency=latency, drift=drift, design_options=options))
        run = lq.simulate(start, nt.d, nt.loop, nt.noise_var, og=nt.og, seed=seed,
                          supervisor=sup)
        cpu, n_acc = sup.cpu, int(np.sum(run.updates["accepted"]))
    elif controller == "CLOSE integrator":
        run = lq.simulate(start, nt.d, nt.loop, nt.noise_var, og=nt.og, seed=seed,
                          adapt=lq.tune.Close())
    elif controller in ("LQG once", "robust LQG"):
        og_range = ROBUST_RANGE if controller == "robust LQG" else None
        ctrl = designed_once(nt, seed, par["pol_seconds"], og_range, options)
        run = lq.simulate(ctrl, nt.d, nt.loop, nt.noise_var, og=nt.og, seed=seed)
    else:
        raise lq.LqgDesignError(f"controller must be 'supervised' or one of {BASELINES}, "
                                f"got {controller!r}")
    br = block_ratios(run.residual, fb, fs=nt.fs, block=par["block"], start=par["start"])
    after = after_events(br.starts, nt.events, lag=par["lag"], block=par["block"])
    with np.errstate(invalid="ignore", over="ignore"):
        mean_res = float(np.mean(br.residual))
        mean_bound = float(np.mean(br.bound))
        return {"mean_residual": mean_res, "mean_bound": mean_bound,
                "ratio": mean_res / mean_bound,
                "median_ratio": float(np.max(np.median(br.ratio, axis=0))),
                "after_event_ratio": float(np.max(br.ratio[after])) if after.any()
                else math.nan,
                "settled_ratio": float(np.mean(br.residual[after]) / np.mean(br.bound[after]))
                if after.any() else math.nan,
                "n_updates": len(cpu), "n_accepted": n_acc,
                "update_cpu_s": float(np.mean(cpu)) if cpu else math.nan,
                "update_cpu_max_s": float(np.max(cpu)) if cpu else math.nan,
                "update_cpu_warm_max_s": float(np.max(cpu[1:])) if len(cpu) > 1 else math.nan,
                "diverged": not bool(np.all(np.isfinite(run.residual)))}


def points(night, seed, intervals, windows, latency, quick):
    """The sweep's points: the supervised grid, then the baselines."""
    common = {"night": night, "night_seed": seed, "latency": float(latency), "quick": quick}
    grid = [{"controller": "supervised", "interval": float(i), "window": float(w),
             "drift": d, **common}
            for w in windows for d in (True, False) for i in intervals]
    grid += [{"controller": b, "interval": 0.0, "window": 0.0, "drift": False, **common}
             for b in BASELINES]
    return grid


def run(night="default", seed=1, intervals=INTERVALS, windows=WINDOWS, latency=LATENCY,
        quick=False, scheduler=None, workers=None, output=None):
    """The sweep (on ``scheduler``, as for :func:`lqgdesign.sweep`) as a DataFrame."""
    return lq.sweep(night_point, points(night, seed, intervals, windows, latency, quick),
                    scheduler=scheduler, n_workers=workers, seed=seed, output=output)


def optimum(table, column="ratio"):
    """The supervised row of the smallest ``column`` (a diverged run never)."""
    sup = table[(table["controller"] == "supervised") & ~table["diverged"].astype(bool)
                & np.isfinite(table[column])]
    return sup.loc[sup[column].idxmin()] if len(sup) else None


def _interval_text(x) -> str:
    return "never" if x == 0 else f"{x:g} s"


def figure(table) -> Figure:
    """The night ratio, the median block ratio and an update's CPU time against the
    interval, one line per window and drift setting; the baselines as horizontal lines."""
    fig = Figure(figsize=(13.0, 4.2), layout="constrained")
    axes = fig.subplots(1, 3)
    sup = table[table["controller"] == "supervised"]
    finite = sorted(x for x in set(sup["interval"]) if x > 0)
    never = 2.0 * max(finite) if finite else 1.0        # "never" drawn right of the last
    for j, w in enumerate(sorted(set(sup["window"]))):
        for drift, style in ((True, "-"), (False, "--")):
            rows = sup[(sup["window"] == w) & (sup["drift"].astype(bool) == drift)]
            rows = rows.assign(x=np.where(rows["interval"] > 0, rows["interval"], never))
            rows = rows.sort_values("x")
            label = f"window {w:g} s, drift {'on' if drift else 'off'}"
            for ax, col in zip(axes, ("ratio", "median_ratio", "update_cpu_s"), strict=True):
                ax.plot(rows["x"], rows[col], style, marker="o", ms=3, color=f"C{j}",
                        label=label)
    for b, (color, style) in zip(BASELINES, (("k", ":"), ("0.5", "-."), ("C4", ":")),
                                 strict=True):
        row = table[table["controller"] == b]
        for ax, col in zip(axes[:2], ("ratio", "median_ratio"), strict=True):
            if len(row) and np.isfinite(row[col].iloc[0]):
                ax.axhline(row[col].iloc[0], color=color, ls=style, lw=1.2, label=b)
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xticks([*finite, never], [f"{x:g}" for x in finite] + ["never"])
        ax.minorticks_off()
        ax.set_xlabel("recomputation interval (s)")
    axes[0].set(yscale="log", ylabel="night mean residual / mean frozen-time bound",
                title="The night's mean against the bound")
    axes[1].set(yscale="log", ylabel="median block ratio (worst mode)",
                title="Median block against the bound")
    axes[2].set(ylabel="mean CPU time of an update (s)", title="Cost of an update")
    axes[1].legend(fontsize=7)
    return fig


def report(table) -> list[str]:
    lines = [f"{'controller':>17} {'interval':>8} {'window':>6} {'drift':>5} "
             f"{'mean mas2':>9} {'ratio':>7} {'median':>7} {'settled':>7} {'worst':>7} "
             f"{'upd':>4} {'acc':>4} {'cpu s':>6} {'warm max':>8}"]
    for r in table.to_dict("records"):
        sup = r["controller"] == "supervised"
        interval = _interval_text(r["interval"]) if sup else ""
        window = f"{r['window']:g}" if sup else ""
        drift = ("on" if r["drift"] else "off") if sup else ""
        lines.append(
            f"{r['controller']:>17} {interval:>8} {window:>6} {drift:>5} "
            f"{r['mean_residual']:9.4g} "
            f"{r['ratio']:7.3g} {r['median_ratio']:7.3g} {r['settled_ratio']:7.3g} "
            f"{r['after_event_ratio']:7.3g} {r['n_updates']:4d} {r['n_accepted']:4d} "
            f"{r['update_cpu_s']:6.2g} {r['update_cpu_warm_max_s']:8.2g}")
    others = ", ".join(
        f"{b} {table.loc[table['controller'] == b, 'ratio'].iloc[0]:.3g}"
        for b in BASELINES if (table["controller"] == b).any())
    for column, what in (("ratio", "the night's mean"),
                         ("settled_ratio", "the settled blocks' mean")):
        best = optimum(table, column)
        if best is None:
            continue
        lines.append(
            f"optimum by {what}: interval {_interval_text(best['interval'])}, window "
            f"{best['window']:g} s, drift {'on' if best['drift'] else 'off'}: mean residual "
            f"{best['mean_residual']:.4g} mas^2, {best['ratio']:.3g} x the mean frozen-time "
            f"bound, {best['settled_ratio']:.3g} x once settled (beside it: {others}); an "
            f"update's CPU time {best['update_cpu_s']:.2g} s on average, "
            f"{best['update_cpu_warm_max_s']:.2g} s at most after the first "
            f"({best['update_cpu_max_s']:.2g} s with it)")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=".", help="folder for the CSV and the PNG")
    parser.add_argument("--night", default="default", choices=lq.scenarios.MICADO_NIGHTS)
    parser.add_argument("--seed", type=int, default=1, help="the night's seed")
    parser.add_argument("--intervals", type=float, nargs="+", default=None,
                        help="recomputation intervals in s (0: never)")
    parser.add_argument("--windows", type=float, nargs="+", default=None,
                        help="windows in s")
    parser.add_argument("--latency", type=float, default=LATENCY, help="latency in s")
    parser.add_argument("--quick", action="store_true",
                        help="a 24 s night, window 3 s, intervals 3 s and never, serial")
    sweep_common.add_sweep_options(parser)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    intervals = args.intervals or (QUICK_INTERVALS if args.quick else INTERVALS)
    windows = args.windows or (QUICK_WINDOWS if args.quick else WINDOWS)
    if any(i < 0 for i in intervals) or any(w <= 0 for w in windows) or args.latency < 0:
        parser.error("--intervals must be >= 0 (0: never), --windows > 0, --latency >= 0")
    os.makedirs(args.output, exist_ok=True)
    path = os.path.join(args.output, "recompute_interval.csv")
    table = run(args.night, args.seed, intervals, windows, args.latency, args.quick,
                sweep_common.scheduler(args), args.workers, path)
    save_figure(figure(table), os.path.join(args.output, "recompute_interval.png"), dpi=110)
    print(f"night {args.night!r} (seed {args.seed}), latency {args.latency:g} s")
    for line in report(table):
        print(line)
    print(f"wrote recompute_interval.csv and recompute_interval.png to {args.output} in "
          f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
