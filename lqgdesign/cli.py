"""The ``lqgdesign`` command line.

Commands:

* ``demo``: the supervisor on a MICADO night against the frozen-time bound (beside the LQG
  designed once and the integrator), and the data-driven pipeline on the three stationary
  MICADO cases (in a second process with ``--jobs 2``);
* ``design TELEMETRY -o CONTROLLER``: a controller file (and an HTML report) from a
  closed-loop record;
* ``analyze CONTROLLER``: margins, and with ``--telemetry`` the OG sweep and the residual
  against the bound;
* ``simulate CONTROLLER --scenario micado:CASE -o RUN``: a closed-loop run saved as
  telemetry (``CONTROLLER`` may be ``integrator:GAIN[:LEAK]``; ``--pyramid R`` puts a
  pyramid of modulation radius R lambda/D in the loop and prints the og the loop saw);
* ``redesign TELEMETRY --previous CONTROLLER -o NEW``: the supervisor's update from the
  latest telemetry dump and the running controller's file (warm-started from its header's
  order, horizon and fudge); NEW, with the state for a bumpless switch, is written only
  when the guard accepts it, and the verdict is one line on stdout (a split controller's
  file with ``--split CUTOFF_HZ``, its filter, which the file does not record);
* ``supervise --scenario micado:night -o RUN``: a simulated night with the supervisor in
  the loop (the updates table, the telemetry, the residual against the frozen-time bound);
* ``study NAME``: a script of the source tree's ``studies/`` folder.

Exit codes: 0 on success (for ``redesign``, whether or not the guard swaps), 2 on bad
arguments or input (one line naming the problem on stderr, no traceback), 1 on anything
else (an interruption included).

Every argument and every output path is checked before the work starts (an output must
end in its suffix, lie in a writable folder, not be a folder, and differ from every input
and from the command's other outputs), and a command writes its files only once all of
them are computed, together: a command that fails, or is interrupted, writes nothing.
The toolbox's own warnings (:class:`lqgdesign.errors.LqgDesignWarning`) are printed one
line each; the warnings of the libraries underneath are not shown.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import multiprocessing
import os
import shlex
import stat
import sys
import tempfile
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from matplotlib.backend_bases import FigureCanvasBase
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from . import analysis, controllers, demo, identify, report, scenarios, tune
from ._files import file_sha256
from ._pyramid import MICADO_WFS_LAMBDA_D, PYRAMID_BLUR_LAMBDA_D, PyramidWFS
from ._simulate import check_wfs_scenario, simulate
from ._simulate_split import simulate_split
from ._version import VERSION
from .actuator import Actuator
from .analysis._og import OG_LIMITS
from .controllers._base import as_statespace
from .disturbances._wfs_noise import MAGNITUDE_RANGE
from .errors import LqgDesignError, LqgDesignWarning, UnstableError
from .identify import noise_variance
from .loop import Loop
from .report import save_csv, save_figure
from .report._numbers import NOT_AVAILABLE_NOTE, not_available, ratio_text, rms_text
from .scenarios import MICADO_MAGNITUDE
from .telemetry import PLAIN_SUFFIXES, Telemetry, load_plain_telemetry

__all__ = ["main"]

_PLAIN_HELP = ("a .npy or .csv array of measurements then commands (2 n_modes columns) needs "
               "--fs and --delay")


#: a --noise-var above this multiple of the record's white-floor estimate
#: (:func:`lqgdesign.identify.noise_variance`) is refused: the POL spectrum is the
#: disturbance's plus the noise's flat ``2 noise_var / fs``, so it cannot lie below the
#: noise alone. On white noise the estimate scatters with a log-sd of 0.10 at 1024 frames
#: (the design's shortest record) and 0.15 at 256 (the estimator's shortest), 4000 records
#: each: a true variance exceeds twice the estimate 4.4 sd out or more.
_NOISE_VAR_CEILING = 2.0


class _ArgumentError(Exception):
    """A bad command line (argparse's complaint), reported in one line with exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _ArgumentError(f"{self.prog}: {message}")


def main(argv=None) -> int:
    """The ``lqgdesign`` command; returns the exit code (see the module docstring).

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default: ``sys.argv[1:]``).
    """
    parser = _parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = parser.parse_args(argv)
        args.argv = argv
    except _ArgumentError as exc:
        _say(f"error: {exc}")
        return 2
    except SystemExit as exc:                    # --help, --version
        return int(exc.code or 0)
    try:
        with _terminal_warnings():
            return args.run(args)
    except LqgDesignError as exc:
        _say(f"error: {exc}")
        return 2
    except KeyboardInterrupt:
        _say("interrupted (no partial file was left)")
        return 1
    except Exception as exc:  # noqa: BLE001 - the contract: one line, exit code 1
        _say(f"internal error: {type(exc).__name__}: {exc}")
        return 1


def _say(text) -> None:
    """One line on stderr, whatever newlines or runs of spaces ``text`` holds."""
    print("lqgdesign: " + " ".join(str(text).split()), file=sys.stderr)


@contextlib.contextmanager
def _terminal_warnings():
    """The toolbox's own warnings (:class:`LqgDesignWarning`) printed one line each; those
    of the libraries underneath (numpy, scipy, astropy) not shown: the commands check what
    those would warn about and refuse or report it in their own words."""
    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, LqgDesignWarning):
            _say(f"warning: {message}")

    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = show
        yield


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="lqgdesign", description="Data-driven LQG design for AO tip-tilt and "
                     "low-order modes.")
    parser.add_argument("--version", action="version", version=f"lqgdesign {VERSION}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("demo", help="the supervisor on a MICADO night against the frozen-time "
                       "bound, then integrator vs designed LQG vs bound on the MICADO cases")
    p.add_argument("--magnitude", type=float, default=MICADO_MAGNITUDE,
                   help="guide-star magnitude")
    p.add_argument("--night", choices=(*scenarios.MICADO_NIGHTS, "none"), default="default",
                   help="the supervised night (default: default; none: no night)")
    p.add_argument("--interval", type=float, default=demo.NIGHT_INTERVAL,
                   help=f"seconds between the supervisor's updates (default "
                        f"{demo.NIGHT_INTERVAL:g}; the drift trigger updates early)")
    p.add_argument("--cases", default="all",
                   help="stationary MICADO cases: all, none, or a comma-separated list of "
                        + ", ".join(scenarios.MICADO_CASES))
    p.add_argument("--duration", type=float, default=60.0,
                   help="seconds of disturbance of each stationary case; the first half "
                        "records the telemetry")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--full-search", action="store_true",
                   help="run the fine stages of the order/fudge search (slower)")
    p.add_argument("--jobs", type=int, default=min(os.cpu_count() or 1, 2),
                   help="processes: with 2 (the default on two CPUs or more), the stationary "
                        "cases run in a second process beside the night")
    p.add_argument("--output", default="lqgdesign_demo.png", help="figure file to write")
    p.set_defaults(run=_demo)

    p = sub.add_parser("design", help="a controller file (and a report) from telemetry")
    p.add_argument("telemetry", help="telemetry file (.fits or .npz from Telemetry.save; "
                   + _PLAIN_HELP + ")")
    p.add_argument("-o", "--output", required=True, help="controller file (.fits or .npz)")
    p.add_argument("--report", help="HTML report to write")
    p.add_argument("--og-range", help="LO:HI, make the controller robust over this og interval")
    p.add_argument("--split", type=float, metavar="CUTOFF_HZ",
                   help="split the command between a slow and a fast mirror at this cut-off")
    p.add_argument("--modes", type=int, nargs="+", metavar="MODE",
                   help="modes (0-based columns) under LQG; the others get tuned leaky "
                        "integrators (default: every mode under LQG)")
    p.add_argument("--method", choices=("subspace", "ar"), default="subspace")
    p.add_argument("--quick", action="store_true", help="skip the fine stages of the search")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="processes designing the LQG modes at once (default: the CPUs)")
    _noise_option(p)
    _plain_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(run=_design)

    p = sub.add_parser("analyze", help="margins, OG sweep and residual of a controller file")
    p.add_argument("controller", help="controller file (.fits or .npz)")
    p.add_argument("--telemetry", help="telemetry to judge the controller against")
    p.add_argument("--og-range", help="LO:HI, the og interval of the sweep (default 0.3:3)")
    p.add_argument("--report", help="HTML report to write")
    _noise_option(p)
    _plain_options(p)
    p.set_defaults(run=_analyze)

    p = sub.add_parser("simulate", help="a closed-loop run on a scenario, saved as telemetry")
    p.add_argument("controller", help="controller file, or integrator:GAIN[:LEAK]")
    p.add_argument("--scenario", required=True, help="micado:CASE, CASE one of atm, "
                   "atm+windshake, atm+windshake+vibrations, or a night: night, "
                   "night-og-drift, night-stationary")
    p.add_argument("--magnitude", type=float, default=MICADO_MAGNITUDE)
    p.add_argument("--og", type=float, default=1.0, help="true optical-gain mismatch")
    p.add_argument("--duration", type=float, default=30.0, help="seconds")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--pyramid", type=float, metavar="R_LAMBDA_D",
                   help="a pyramid WFS in the loop (its non-linear tip-tilt response), of "
                        "modulation radius R_LAMBDA_D lambda/D at 700 nm")
    p.add_argument("--pyramid-blur", type=float, metavar="B_LAMBDA_D",
                   help="the pyramid's Gaussian PSF blur, rms per axis in lambda/D (default "
                        f"{PYRAMID_BLUR_LAMBDA_D:g}, diffraction); needs --pyramid")
    p.add_argument("-o", "--output", required=True, help="telemetry file (.fits or .npz)")
    p.set_defaults(run=_simulate)

    p = sub.add_parser("redesign", help="the supervisor's warm-started update from the latest "
                       "telemetry and the running controller's file")
    p.add_argument("telemetry", help="the latest telemetry dump, recorded under the running "
                   "controller (.fits or .npz from Telemetry.save; " + _PLAIN_HELP + ")")
    p.add_argument("--previous", required=True, metavar="CONTROLLER",
                   help="the running controller's file (.fits or .npz): its header's ORDERi, "
                        "HORIZi, FUDGEi warm-start the search")
    p.add_argument("-o", "--output", required=True,
                   help="the new controller file (.fits or .npz), written only when the guard "
                        "accepts it, with its initial state (HDU or array S0)")
    p.add_argument("--report", help="HTML report of the new controller (written with it)")
    p.add_argument("--og-range", help="LO:HI, design robust over this og interval and accept "
                   "only a controller stable over it")
    p.add_argument("--margin", type=float, default=0.02,
                   help="relative held-out improvement the new controller must show "
                        "(default 0.02)")
    p.add_argument("--quick", action="store_true", help="skip the fine stages of a full search "
                   "(a mode without a previous design in the header)")
    p.add_argument("--split", type=float, metavar="CUTOFF_HZ",
                   help="with a split --previous (slow and fast mirror): its split filter's "
                        "cut-off, which NEW is split with too; the telemetry's commands are "
                        "the total correction, the mirrors taken ideal (as analyze does)")
    _noise_option(p)
    _plain_options(p)
    p.set_defaults(run=_redesign)

    p = sub.add_parser("supervise", help="a simulated night with the supervisor in the loop")
    p.add_argument("--scenario", required=True,
                   help="micado:night, micado:night-og-drift or micado:night-stationary")
    p.add_argument("--interval", type=float, default=5.0, help="seconds between updates")
    p.add_argument("--window", type=float, default=10.0,
                   help="seconds of telemetry each update designs from")
    p.add_argument("--latency", type=float, default=1.0,
                   help="seconds from an update to the swap (the computing time)")
    p.add_argument("--probe", choices=("none", "auto"), default="none",
                   help="auto: run an og probe chosen by the supervisor")
    p.add_argument("--og-range", help="LO:HI, designs robust over this og interval, accepted "
                   "only if stable over it")
    p.add_argument("--no-drift", action="store_true", help="no early update on drift")
    p.add_argument("--no-fallback", action="store_true",
                   help="on a drift detection, keep the running controller until the re-tune "
                   "(default: switch at once to the running design's fallback, |E| <= "
                   f"{tune.FALLBACK_PEAK:g})")
    p.add_argument("--gain", type=float, default=_START_GAIN,
                   help=f"gain of the integrator the night starts with (default {_START_GAIN})")
    p.add_argument("--magnitude", type=float, default=MICADO_MAGNITUDE)
    p.add_argument("--duration", type=float, help="seconds (default: the night's, 120)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true",
                   help="the first (full) search without its fine stages")
    p.add_argument("--report", help="HTML report of the supervised run")
    p.add_argument("-o", "--output", required=True, metavar="RUN",
                   help="prefix of the files written: RUN_updates.csv, RUN_telemetry.fits, "
                        "RUN_bound.png")
    p.set_defaults(run=_supervise)

    p = sub.add_parser("study", help="run a script of the studies/ folder")
    p.add_argument("name", help="the study (a file name of studies/ without .py)")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--output", default=".", help="folder for the study's files")
    p.set_defaults(run=_study)
    return parser


def _check_telemetry_matches(tel, cf, what: str) -> None:
    """Refuse telemetry whose modes, rate or delay are not those of the controller file
    ``cf`` (``what`` names it in the message)."""
    if tel.n_modes != cf.n_modes or abs(tel.fs - cf.fs) > 1e-9 * cf.fs or tel.delay != cf.delay:
        raise LqgDesignError(
            f"telemetry ({tel.n_modes} modes, {tel.fs:g} Hz, delay {tel.delay}) must match "
            f"{what} ({cf.n_modes} modes, {cf.fs:g} Hz, delay {cf.delay})")


def _noise_option(p):
    p.add_argument("--noise-var", metavar="V[,V...]",
                   help="measurement noise variance of the record's POL, one for every mode or "
                        "one per mode (default: estimated from the record's white floor)")


def _plain_options(p):
    p.add_argument("--fs", type=float, help="frame rate in Hz (plain .npy/.csv telemetry)")
    p.add_argument("--delay", type=int, help="loop delay in frames (plain .npy/.csv telemetry)")


# ------------------------------------------------------------------ commands
def _demo(args) -> int:
    """The data-driven pipeline on the three MICADO cases; prints a table, writes a figure."""
    t0 = time.perf_counter()

    def progress(msg):
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    _check_scenario_options(args.duration, args.magnitude)
    if args.jobs < 1:
        raise LqgDesignError(f"--jobs must be an integer >= 1, got {args.jobs}")
    if args.seed < 0:
        raise LqgDesignError(f"--seed must be an integer >= 0, got {args.seed}")
    if not (np.isfinite(args.interval) and args.interval > 0):
        raise LqgDesignError(f"--interval must be a time in s > 0, got {args.interval:g}")
    cases = _demo_cases(args.cases)
    if not cases and args.night == "none":
        raise LqgDesignError("--night none and --cases none: nothing to show")
    stationary = {"magnitude": args.magnitude, "duration": args.duration, "seed": args.seed,
                  "cases": cases, "full_search": args.full_search}
    with _Outputs([]) as out, contextlib.ExitStack() as stack:
        out.add(args.output, "--output", tuple(
            "." + ext for ext in FigureCanvasBase.get_supported_filetypes()))
        night, results, beside = None, [], None
        if cases and args.night != "none" and args.jobs > 1:
            # the stationary cases in a second process while this one runs the night
            # (spawn: a fresh interpreter; forking a process holding BLAS threads can hang)
            pool = stack.enter_context(ProcessPoolExecutor(
                1, mp_context=multiprocessing.get_context("spawn")))
            beside = pool.submit(_stationary_cases, stationary)
            progress(f"stationary cases {', '.join(cases)}: in a second process")
        # one BLAS thread: the matrices are small, and two processes share the cores
        with threadpool_limits(limits=1):
            if args.night != "none":
                night = demo.run_night(night=args.night, magnitude=args.magnitude,
                                       seed=args.seed, interval=args.interval,
                                       quick=not args.full_search, progress=progress)
            if beside is not None:
                results = [_rebuilt_case(r) for r in beside.result()]
                progress("stationary cases: done")
            elif cases:
                results = demo.run(**stationary, progress=progress)
        if night is not None:
            print(demo.night_table(night))
        if results:
            print(demo.results_table(results, args.magnitude))
        out.stage(args.output, lambda p: save_figure(
            demo.results_figure(results, night=night), p, dpi=110))
        out.commit()
    print(f"figure written to {args.output} ({time.perf_counter() - t0:.0f} s in all)")
    return 0


def _stationary_cases(options) -> list:
    """``demo.run(**options)`` in a worker process, with one BLAS thread; the controllers
    returned as their matrices (a StateSpace does not pickle)."""
    with threadpool_limits(limits=1):
        results = demo.run(**options)
    return [dataclasses.replace(r, controllers=tuple(
        tuple((*controllers.controller_matrices(c), c.dt) for c in pair)
        for pair in r.controllers)) for r in results]


def _rebuilt_case(res):
    """A CaseResult of :func:`_stationary_cases` with its controllers rebuilt."""
    return dataclasses.replace(res, controllers=tuple(
        tuple(as_statespace(A, B, C, D, 1.0 / dt) for A, B, C, D, dt in pair)
        for pair in res.controllers))


def _demo_cases(text) -> list:
    """The stationary cases of ``demo --cases``."""
    if text == "all":
        return list(scenarios.MICADO_CASES)
    if text == "none":
        return []
    cases = [c.strip() for c in text.split(",")]
    bad = [c for c in cases if c not in scenarios.MICADO_CASES]
    if bad or len(set(cases)) != len(cases):
        raise LqgDesignError(f"--cases must be all, none or distinct cases among "
                             f"{', '.join(scenarios.MICADO_CASES)}, got {text!r}")
    return cases


def _design(args) -> int:
    t0 = time.perf_counter()
    with _Outputs([(args.telemetry, "the telemetry")]) as out:
        out.add(args.output, "-o/--output", controllers.CONTROLLER_SUFFIXES)
        if args.report:
            out.add(args.report, "--report", (".html",))
        og_range = _og_range(args.og_range)
        if args.jobs < 1:
            raise LqgDesignError(f"--jobs must be an integer >= 1, got {args.jobs}")
        if args.split is not None and not (np.isfinite(args.split) and args.split > 0):
            raise LqgDesignError(f"--split must be a cut-off in Hz > 0, got {args.split:g}")
        # glitches repaired once (one warning), so that the noise check, the design and the
        # report all see the record the design sees
        tel = _read_telemetry(args.telemetry, args.fs, args.delay)
        if tel.n_steps - tel.delay < tune.DESIGN_MIN_STEPS:
            raise LqgDesignError(
                f"telemetry {args.telemetry!r} must give at least {tune.DESIGN_MIN_STEPS} POL "
                f"samples to design from ({tune.DESIGN_MIN_STEPS + tel.delay} frames), got "
                f"{tel.n_steps - tel.delay}")
        tel, outliers = identify.repair_telemetry(tel)
        modes = _modes(args.modes, tel.n_modes)
        split = _split(args.split, tel.fs)
        given = _given_noise_var(args.noise_var, tel)
        steps = len(modes) + (len(modes) < tel.n_modes)
        with _Progress(steps, quiet=args.quiet) as bar:
            hyb = tune.design_hybrid(tel, lqg_modes=modes, method=args.method,
                                     og_range=og_range, noise_var=given, fine=not args.quick,
                                     progress=bar.message, jobs=args.jobs)
        ctrl = hyb.controller if split is None else controllers.with_split(hyb.controller,
                                                                           split)
        noise_source = _NOISE_GIVEN if given is not None else _NOISE_ESTIMATED
        page = None if not args.report else report.controller_report(
            ctrl, loop=hyb.loop, telemetry=tel, design=hyb, og_range=og_range,
            source=_source(args.telemetry), command=_command(args.argv),
            noise_source=noise_source, outliers=outliers)
        out.stage(args.output, lambda p: controllers.save(
            ctrl, p, design=hyb, telemetry=args.telemetry,
            noise_source="given" if given is not None else "estimated"))
        if page is not None:
            out.stage(args.report, lambda p: report.save_report(page, p))
        out.commit()
    if not args.quiet:
        print(_design_summary(hyb, args, noise_source, time.perf_counter() - t0))
    return 0


#: where the noise variance came from, as the summary and the report say it
_NOISE_GIVEN = "given with --noise-var"
_NOISE_ESTIMATED = "estimated from the record's POL floor"


def _analyze(args) -> int:
    inputs = [(args.controller, "the controller")]
    if args.telemetry:
        inputs.append((args.telemetry, "--telemetry"))
    with _Outputs(inputs) as out:
        if args.report:
            out.add(args.report, "--report", (".html",))
        og_range = _og_range(args.og_range) or report.REPORT_OG_RANGE
        if args.noise_var is not None and not args.telemetry:
            raise LqgDesignError("--noise-var needs --telemetry: it is the noise variance of "
                                 "the record the controller is analysed on")
        cf = controllers.load(args.controller)
        loop = Loop(cf.fs, cf.delay)
        tel, nv, source, outliers = None, None, None, None
        if args.telemetry:
            tel, outliers = identify.repair_telemetry(
                _read_telemetry(args.telemetry, args.fs, args.delay, plain=(cf.fs, cf.delay)))
            _check_telemetry_matches(tel, cf, "the controller")
            # the noise of the record analysed: given, else estimated from it (the
            # controller file's NOISEi are the noise of the record it was designed on)
            nv = _given_noise_var(args.noise_var, tel)
            source = _NOISE_GIVEN if nv is not None else _NOISE_ESTIMATED
            if nv is None:
                nv = _record_noise_var(tel)
        total = (analysis.split_correction(cf.controller, slow=Actuator.ideal(),
                                           fast=Actuator.ideal()) if cf.split
                 else cf.controller)
        lines = [f"{args.controller}: {cf.n_modes} mode(s) at {cf.fs:g} Hz, delay {cf.delay}"
                 + (", split (slow, fast)" if cf.split else "")]
        kinds = [cf.header.get(f"KIND{i + 1}", "?") for i in range(cf.n_modes)]
        lines.append(f"{'mode':>4} {'kind':>10} {'og low':>7} {'og high':>7} {'PM deg':>7} "
                     f"{'delay m.':>8}")
        for i, mg in enumerate(analysis.margins(total, loop)):
            lines.append(f"{i:4d} {kinds[i]:>10} {mg.gain_margin_lower:7.3g} "
                         f"{mg.gain_margin_upper:7.3g} {mg.phase_margin_deg:7.1f} "
                         f"{mg.delay_margin_frames:8.2f}")
        if tel is not None:
            lines += _telemetry_lines(total, tel, loop, og_range, nv, source)
        else:
            header_nv = [cf.header.get(f"NOISE{i + 1}") for i in range(cf.n_modes)]
            if all(isinstance(x, float) for x in header_nv):
                lines.append("noise variance the design assumed (the file's NOISEi; "
                             "--telemetry analyses a record with its own): "
                             + ", ".join(f"{x:.3g}" for x in header_nv))
        if args.report:
            page = report.controller_report(
                cf.controller, loop=loop, telemetry=tel, noise_var=nv, og_range=og_range,
                source=_source(args.telemetry) if tel else None, command=_command(args.argv),
                title=f"lqgdesign analysis of {Path(args.controller).name}",
                noise_source=source, outliers=outliers)
            out.stage(args.report, lambda p: report.save_report(page, p))
            out.commit()
            lines.append(f"report written to {args.report}")
    print("\n".join(lines))
    return 0


def _simulate(args) -> int:
    spec = args.controller.startswith("integrator:")
    with _Outputs([] if spec else [(args.controller, "the controller")]) as out:
        out.add(args.output, "-o/--output", (".fits", ".npz"))
        if args.seed < 0:
            raise LqgDesignError(f"--seed must be an integer >= 0, got {args.seed}")
        if not (np.isfinite(args.og) and args.og > 0):
            raise LqgDesignError(f"--og must be finite and > 0, got {args.og:g}")
        _check_scenario_options(args.duration, args.magnitude)
        wfs = _pyramid(args.pyramid, args.pyramid_blur)
        kind, _, case = args.scenario.partition(":")
        night_name = _night_name(args.scenario)
        if night_name is None and (kind != "micado" or case not in scenarios.MICADO_CASES):
            raise LqgDesignError(f"--scenario must be micado:CASE with CASE one of "
                                 f"{', '.join(scenarios.MICADO_CASES + _NIGHT_CASES)}, got "
                                 f"{args.scenario!r}")
        fs, delay = scenarios.MICADO_FS, scenarios.MICADO_DELAY
        loop = Loop(fs, delay, args.og)
        if spec:
            gain, leak = _integrator_spec(args.controller)
            ctrl, split = controllers.integrator(gain, fs=fs, leak=leak, n_modes=2), False
        else:
            cf = controllers.load(args.controller)
            if cf.n_modes != 2 or abs(cf.fs - fs) > 1e-9 * fs or cf.delay != delay:
                raise LqgDesignError(
                    f"the controller ({cf.n_modes} modes, {cf.fs:g} Hz, delay {cf.delay}) must "
                    f"match the scenario (tip and tilt, {fs:g} Hz, delay {delay})")
            ctrl, split = cf.controller, cf.split
        total = (analysis.split_correction(ctrl, slow=Actuator.ideal(), fast=Actuator.ideal())
                 if split else ctrl)
        # one seed, two independent streams: the disturbance and the measurement noise
        scenario_seed, noise_seed = (np.random.default_rng(s) for s in
                                     np.random.SeedSequence(args.seed).spawn(2))
        og_series = None
        if night_name is not None:
            # a night: its true og of each frame, times --og
            sc = scenarios.micado_night(night_name, duration=args.duration,
                                        magnitude=args.magnitude, seed=scenario_seed)
            check_wfs_scenario(sc, wfs)
            og_series = args.og * np.asarray(sc.og)
            checked = sorted({float(og_series.min()), float(og_series.max())})
        else:
            checked = [args.og]
        # refuse an unstable loop before simulating it (its signals would overflow); over a
        # night, at its least and largest og (the stable og of a loop form an interval)
        for og in checked:
            if not analysis.is_stable(total, loop.with_og(og)):
                raise UnstableError(_unstable(total, loop.with_og(og), args.controller,
                                              gain_leak=(gain, leak) if spec else None))
        if night_name is None:
            sc = scenarios.micado(case, magnitude=args.magnitude, duration=args.duration,
                                  seed=scenario_seed)
            check_wfs_scenario(sc, wfs)
        if split:
            if og_series is not None and og_series.min() != og_series.max():
                raise LqgDesignError(f"a split controller cannot be simulated on "
                                     f"{args.scenario!r}: its og varies (simulate_split holds "
                                     "one og)")
            run = simulate_split(ctrl, sc.d, loop.with_og(checked[0]), sc.noise_var,
                                 slow=Actuator.ideal(), fast=Actuator.ideal(), seed=noise_seed,
                                 wfs=wfs)
            commands = run.correction                  # ideal mirrors: u_slow + u_fast
        else:
            run = simulate(ctrl, sc.d, loop, sc.noise_var, seed=noise_seed, og=og_series,
                           wfs=wfs)
            commands = run.command
        tel = Telemetry(run.measurement, commands, fs=sc.fs, delay=sc.loop.delay)
        out.stage(args.output, tel.save)
        out.commit()
    rms = np.sqrt(np.mean(run.residual[run.residual.shape[0] // 10:] ** 2, axis=0))
    text = (f"{args.output}: {tel.n_steps} frames of micado:{case} at magnitude "
            f"{args.magnitude:g}, og {args.og:g}; residual rms tip {rms[0]:.3f}, tilt "
            f"{rms[1]:.3f} mas")
    if night_name is None:
        exact = analysis.residual_variance(total, sc.total_psd(), loop, sc.noise_var)
        text += (f" ({'a linear sensor: ' if wfs is not None else ''}exact "
                 f"{np.sqrt(exact[0]):.3f}, {np.sqrt(exact[1]):.3f})")
    else:
        text = text.replace(f"og {args.og:g}", f"og {args.og:g} x the night's")
    print(text)
    if wfs is not None:
        print(_og_seen_line(wfs, run.og_seen))
    return 0


def _pyramid(radius, blur):
    """The pyramid of ``simulate --pyramid R [--pyramid-blur B]`` (None without), its options
    refused in their own names before any work."""
    if radius is None:
        if blur is not None:
            raise LqgDesignError("--pyramid-blur needs --pyramid R_LAMBDA_D (the pyramid it "
                                 "blurs)")
        return None
    if not (np.isfinite(radius) and radius > 0):
        raise LqgDesignError(f"--pyramid must be a modulation radius in lambda/D, finite and "
                             f"> 0, got {radius:g}")
    blur = PYRAMID_BLUR_LAMBDA_D if blur is None else blur
    if not (np.isfinite(blur) and blur >= 0):
        raise LqgDesignError(f"--pyramid-blur must be a blur in lambda/D, finite and >= 0, got "
                             f"{blur:g}")
    return PyramidWFS.micado(radius, blur_lambda_d=blur)


def _og_seen_line(wfs, og_seen) -> str:
    """One line: the og the loop saw through the pyramid, per mode over its 0.2 s windows
    (median, and least to largest)."""
    parts = []
    for name, col in zip(("tip", "tilt"), np.asarray(og_seen).T, strict=True):
        col = col[np.isfinite(col)]
        parts.append(f"{name} n/a (no finite window)" if col.size == 0 else
                     f"{name} median {np.median(col):.3g} ({col.min():.3g} to {col.max():.3g})")
    lam = MICADO_WFS_LAMBDA_D
    return (f"pyramid of modulation {wfs.modulation / lam:g} lambda/D ({wfs.modulation:.3g} "
            f"mas), blur {wfs.blur / lam:g} lambda/D: og seen over {np.shape(og_seen)[0]} "
            f"windows of 0.2 s: " + ", ".join(parts))


def _redesign(args) -> int:
    """The supervisor's update from a telemetry dump and the running controller's file."""
    t0 = time.perf_counter()
    with _Outputs([(args.telemetry, "the telemetry"), (args.previous, "--previous")]) as out:
        out.add(args.output, "-o/--output", controllers.CONTROLLER_SUFFIXES)
        if args.report:
            out.add(args.report, "--report", (".html",))
        og_range = _og_range(args.og_range)
        if not (np.isfinite(args.margin) and 0 <= args.margin < 1):
            raise LqgDesignError(f"--margin must be in [0, 1), got {args.margin:g}")
        if args.split is not None and not (np.isfinite(args.split) and args.split > 0):
            raise LqgDesignError(f"--split must be a cut-off in Hz > 0, got {args.split:g}")
        cf = controllers.load(args.previous)
        if cf.split and args.split is None:
            raise LqgDesignError(f"--previous {args.previous!r} is a split controller (two "
                                 "outputs per mode): give its split filter's cut-off with "
                                 "--split CUTOFF_HZ (the file does not record it)")
        if args.split is not None and not cf.split:
            raise LqgDesignError(f"--split is for a split --previous; {args.previous!r} has "
                                 "one output per mode")
        split = None if args.split is None else _split(args.split, cf.fs)
        # the mirrors are not in the file: ideal, as analyze takes them
        mirrors = ({} if split is None else
                   {"actuators": (Actuator.ideal(), Actuator.ideal()), "split": split})
        tel = _read_telemetry(args.telemetry, args.fs, args.delay, plain=(cf.fs, cf.delay))
        _check_telemetry_matches(tel, cf, "the controller of --previous")
        if tel.n_steps - tel.delay < tune.DESIGN_MIN_STEPS:
            raise LqgDesignError(
                f"telemetry {args.telemetry!r} must give at least {tune.DESIGN_MIN_STEPS} POL "
                f"samples to design from ({tune.DESIGN_MIN_STEPS + tel.delay} frames), got "
                f"{tel.n_steps - tel.delay}")
        given = _given_noise_var(args.noise_var, tel)
        previous, method = _previous_designs(cf.header, cf.n_modes)
        # --og-range as in design: a robust design, and the guard checks its stability
        options = ({"fine": not args.quick} | ({"method": method} if method else {})
                   | ({"og_range": og_range} if og_range else {}))
        # one update of a Supervisor whose window is the whole dump: the same guard, scores
        # and transfer state as on line
        # and the warm start from the header's designs
        sup = tune.Supervisor(interval=tel.n_steps / tel.fs, window=tel.n_steps / tel.fs,
                              og_range=og_range, noise_var=given, margin=args.margin,
                              drift=False, design_options=options, previous=previous,
                              **mirrors)
        upd = sup.update(tel, cf.controller)
        if not upd.accepted:
            print(_one_line(f"kept {args.previous}: {upd.reason}; {args.output} not written "
                            f"({time.perf_counter() - t0:.1f} s)"))
            return 0
        # the state of the file's RTC form at the frame after the dump's last one
        state = controllers.transfer_state(upd.controller, tel, rtc=True)
        cards = _redesign_cards(args, upd, og_range, tel)
        noise_source = "given" if given is not None else "estimated"
        out.stage(args.output, lambda p: controllers.save(
            upd.controller, p, design=upd.design, telemetry=args.telemetry,
            noise_source=noise_source, state=state, cards=cards))
        if args.report:
            page = report.controller_report(
                upd.controller, loop=sup.loop, telemetry=tel, design=upd.design,
                og_range=og_range, source=_source(args.telemetry), command=_command(args.argv),
                noise_source=_NOISE_GIVEN if given is not None else _NOISE_ESTIMATED)
            out.stage(args.report, lambda p: report.save_report(page, p))
        out.commit()
    print(_one_line(f"swap: {args.output} written ({upd.reason}; initial state S0 for frame "
                    f"{tel.n_steps}, {time.perf_counter() - t0:.1f} s)"))
    return 0


#: gain of the integrator a supervised night starts with (the first loop's, as the demo's)
_START_GAIN = 0.3
#: the nights ``simulate`` and ``supervise`` take as ``micado:NAME``
_NIGHT_CASES = ("night", "night-og-drift", "night-stationary")
#: the files of ``supervise -o RUN``: RUN + suffix
_RUN_FILES = (("_updates.csv", "the updates table"), ("_telemetry.fits", "the telemetry"),
              ("_bound.png", "the figure"))


def _supervise(args) -> int:
    """A simulated night with the supervisor in the loop, judged against the frozen bound."""
    t0 = time.perf_counter()
    with _Outputs([]) as out:
        paths = _run_paths(args.output)
        for (suffix, what), path in zip(_RUN_FILES, paths, strict=True):
            out.add(path, f"-o/--output ({what})", (Path(suffix).suffix,))
        if args.report:
            out.add(args.report, "--report", (".html",))
        night_name = _night_name(args.scenario)
        if night_name is None:
            raise LqgDesignError(f"--scenario must be micado:night, micado:night-og-drift or "
                                 f"micado:night-stationary, got {args.scenario!r}")
        duration = (scenarios.MICADO_NIGHT_DURATION if args.duration is None
                    else args.duration)
        _check_scenario_options(duration, args.magnitude)
        if args.seed < 0:
            raise LqgDesignError(f"--seed must be an integer >= 0, got {args.seed}")
        og_range = _og_range(args.og_range)
        fs, delay = scenarios.MICADO_FS, scenarios.MICADO_DELAY
        shortest = (tune.DESIGN_MIN_STEPS + delay) / fs
        for name, value, low in (("--interval", args.interval, 0.0),
                                 ("--window", args.window, shortest)):
            if not (np.isfinite(value) and value > 0 and value >= low):
                raise LqgDesignError(
                    f"--{name[2:]} must be a time in s > 0" + (
                        f" and at least {low:.4g} s ({tune.DESIGN_MIN_STEPS + delay} frames "
                        f"at {fs:g} Hz, the design minimum)" if low else "")
                    + f", got {value:g}")
        if not args.window <= duration:
            raise LqgDesignError(f"--window ({args.window:g} s) must be at most the night's "
                                 f"--duration ({duration:g} s): no update would run")
        if not (np.isfinite(args.latency) and args.latency >= 0):
            raise LqgDesignError(f"--latency must be a time in s >= 0, got {args.latency:g}")
        if not (np.isfinite(args.gain) and args.gain > 0):
            raise LqgDesignError(f"--gain must be finite and > 0, got {args.gain:g}")
        start = controllers.integrator(args.gain, fs=fs, n_modes=2)
        scenario_seed, noise_seed = (np.random.default_rng(s) for s in
                                     np.random.SeedSequence(args.seed).spawn(2))
        night = scenarios.micado_night(night_name, duration=duration, magnitude=args.magnitude,
                                       seed=scenario_seed)
        og_max = float(night.og.max())
        if not analysis.is_stable(start, night.loop.with_og(og_max)):
            # the integrator's loop is stable for og g below g_ref times its upper margin
            g_ref = 1e-3
            mg = analysis.margins(controllers.integrator(g_ref, fs=fs), Loop(fs, delay))[0]
            raise UnstableError(
                f"--gain {args.gain:g}: the starting integrator's loop is unstable at the "
                f"night's largest og {og_max:g}; it is stable for --gain in (0, "
                f"{g_ref * mg.gain_margin_upper / og_max:.4g})")
        sup = tune.Supervisor(interval=args.interval, window=args.window, latency=args.latency,
                              og_range=og_range, probe="auto" if args.probe == "auto" else None,
                              drift=not args.no_drift, fallback=not args.no_fallback,
                              design_options=({"fine": False} if args.quick else {})
                              | ({"og_range": og_range} if og_range else {}))
        run = simulate(start, night.d, night.loop, night.noise_var, seed=noise_seed,
                       og=night.og, supervisor=sup)
        frozen = analysis.frozen_bound(night, step=1.0)
        summary = report.supervised_summary(run, night=night, frozen=frozen)
        tel = Telemetry(run.measurement, run.command, fs=fs, delay=delay)
        out.stage(paths[0], lambda p: _save_updates(run.updates, p))
        out.stage(paths[1], tel.save)
        fig = report.supervised_figure(run, night=night, summary=summary,
                                       title=f"lqgdesign supervise {args.scenario}")
        out.stage(paths[2], lambda p: save_figure(fig, p, dpi=110))
        if args.report:
            page = report.supervised_report(
                run, night=night, frozen=frozen, loop=night.loop, command=_command(args.argv),
                source=f"{args.scenario} (seed {args.seed}, magnitude {args.magnitude:g})",
                title=f"lqgdesign supervised night {args.scenario}")
            out.stage(args.report, lambda p: report.save_report(page, p))
        out.commit()
    print(_night_summary(args, night, run, summary, paths, time.perf_counter() - t0))
    return 0


def _run_paths(prefix) -> list:
    """The files of ``-o RUN`` (a prefix: RUN_updates.csv, ...), refused when RUN names a
    folder (give a prefix inside it)."""
    if not prefix or prefix.endswith(("/", os.sep)) or os.path.isdir(prefix):
        raise LqgDesignError(f"-o/--output {prefix!r} is a folder: give a prefix, e.g. "
                             f"{os.path.join(prefix or '.', 'run')!r} for "
                             + ", ".join(os.path.basename("run" + s) for s, _ in _RUN_FILES))
    return [prefix + suffix for suffix, _ in _RUN_FILES]


def _night_name(scenario):
    """The night of ``micado:night[-NAME]`` (None when the scenario is not a night)."""
    kind, _, case = scenario.partition(":")
    if kind != "micado":
        return None
    if case == "night":
        return "default"
    name = case[len("night-"):] if case.startswith("night-") else None
    return name if name in scenarios.MICADO_NIGHTS and name != "default" else None


def _save_updates(updates, path) -> None:
    m = updates.dtype["order"].shape[0]
    per_mode = ("order", "fudge", "og_est", "predicted")
    header = ["time", "applied", "accepted", "trigger"] + [
        f"{k}_{i}" for k in per_mode for i in range(m)] + ["reason"]
    rows = [[f"{r['time']:.6g}", f"{r['applied']:.6g}", bool(r["accepted"]), str(r["trigger"])]
            + [f"{r[k][i]:.6g}" for k in per_mode for i in range(m)] + [str(r["reason"])]
            for r in updates]
    save_csv(rows, path, header=header)


def _night_summary(args, night, run, summary, paths, seconds) -> str:
    upd = run.updates
    header, rows, notes = summary.table()
    lines = [f"{args.scenario}: {night.duration:g} s at magnitude {args.magnitude:g}, interval "
             f"{args.interval:g} s, window {args.window:g} s, latency {args.latency:g} s; "
             f"{upd.size} update(s), {int(np.sum(upd['accepted']))} swap(s); {seconds:.0f} s",
             f"residual / frozen-time bound on {summary.block:g} s blocks from "
             f"{summary.start:g} s:"]
    lines += ["  " + "; ".join(f"{h} {c}" for h, c in zip(header[1:], row[1:], strict=True))
              + f" (mode {row[0]})" for row in rows]
    lines += [f"  {n}" for n in notes]
    lines.append("written: " + ", ".join(paths + ([args.report] if args.report else [])))
    return "\n".join(lines)


def _previous_designs(header, m):
    """Per mode, the ``previous=`` of design() from a controller file's header
    (:func:`lqgdesign.tune.previous_from_header`; None for a mode without one: an
    integrator, a file saved without its design), and the header's method."""
    out = []
    for i in range(m):
        try:
            out.append(tune.previous_from_header(header, i))
        except LqgDesignError:
            out.append(None)
    method = header.get("METHOD")
    return out, (method if method in tune.DESIGN_METHODS else None)


def _redesign_cards(args, upd, og_range, tel) -> dict:
    """The provenance of a redesigned controller: the previous controller, the guard."""
    cards = {"PREVSHA": file_sha256(args.previous), "GUARD": _one_line(upd.reason),
             "MARGIN": float(args.margin), "S0FRAME": int(tel.n_steps)}
    # the new controller's held-out replay score of each mode, and the two sums the guard
    # compared (10 digits: any value fits a FITS card exactly); a running controller
    # unstable on the dump scores inf, which no card holds: GUARD says so
    scores = {f"SCORE{i + 1}": x for i, x in enumerate(upd.predicted)}
    scores |= dict(zip(("SCORENEW", "SCORERUN"), upd.scores, strict=True))
    cards |= {k: float(f"{x:.10g}") for k, x in scores.items() if np.isfinite(x)}
    if og_range is not None:
        cards["GUARDLO"], cards["GUARDHI"] = float(og_range[0]), float(og_range[1])
    return cards


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _study(args) -> int:
    folder = _studies_folder()
    names = sorted(p.stem for p in folder.glob("*.py") if not p.stem.endswith("_common"))
    if args.name not in names:
        raise LqgDesignError(f"study {args.name!r} is not one of {', '.join(names)}")
    _output_folder(args.output, "--output")
    path = folder / f"{args.name}.py"
    sys.path.insert(0, str(folder))
    try:
        spec = importlib.util.spec_from_file_location(f"lqgdesign_study_{args.name}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        argv = ["--output", args.output] + (["--quick"] if args.quick else [])
        return int(module.main(argv) or 0)
    finally:
        sys.path.remove(str(folder))


# ------------------------------------------------------------------ helpers
class _Progress:
    """A tqdm bar over the search: one step per LQG mode, one for the integrators; the
    design's messages shown beside it."""

    def __init__(self, total, *, quiet):
        self.bar, self.integrators_seen = None, False
        if not quiet:
            self.bar = tqdm(total=total, desc="design", unit="step", file=sys.stderr,
                            bar_format="{desc}: {bar:24} {n_fmt}/{total_fmt} [{elapsed}]"
                                       "{postfix}", leave=False)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()

    def message(self, msg):
        if self.bar is None:
            return
        self.bar.set_postfix_str(msg[:70])
        if ": LQG order" in msg:
            self.bar.update(1)
        elif ": integrator gain" in msg and not self.integrators_seen:
            self.integrators_seen = True
            self.bar.update(1)


def _read_telemetry(path, fs, delay, *, plain=(None, None)):
    """The telemetry file; ``plain`` gives the rate and delay of a plain array when the
    options do not (analyze takes the controller's)."""
    if Path(path).suffix.lower() in PLAIN_SUFFIXES:
        fs, delay = (plain[0] if fs is None else fs), (plain[1] if delay is None else delay)
        if fs is None or delay is None:
            raise LqgDesignError(f"telemetry {path!r}: {_PLAIN_HELP}")
        return load_plain_telemetry(path, fs=fs, delay=delay)
    tel = Telemetry.load(path)
    for name, value, have in (("--fs", fs, tel.fs), ("--delay", delay, tel.delay)):
        if value is not None and value != have:
            raise LqgDesignError(f"{name} {value:g} disagrees with the telemetry file's {have:g}")
    return tel


def _check_scenario_options(duration, magnitude):
    """--duration and --magnitude of a MICADO scenario, refused in the options' names before
    any work (the scenario would refuse them only once it is built, in its own names)."""
    fs, longest = scenarios.MICADO_FS, scenarios.MICADO_MAX_DURATION
    if not (np.isfinite(duration) and 2 / fs <= duration <= longest):
        raise LqgDesignError(f"--duration must be in [{2 / fs:g}, {longest:g}] s (2 to "
                             f"{longest * fs:.0e} frames at {fs:g} Hz), got {duration:g}")
    lo, hi = MAGNITUDE_RANGE
    if not (np.isfinite(magnitude) and lo <= magnitude <= hi):
        raise LqgDesignError(f"--magnitude must be in [{lo:g}, {hi:g}], got {magnitude:g}")


def _og_range(text):
    if text is None:
        return None
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise LqgDesignError(f"--og-range must be LO:HI (two numbers), got {text!r}") from None
    a, b = OG_LIMITS
    if not (np.isfinite(lo) and np.isfinite(hi) and a <= lo < hi <= b):
        raise LqgDesignError(f"--og-range must have {a:g} <= LO < HI <= {b:g}, got {text!r}")
    return lo, hi


class _Outputs:
    """The files a command writes: checked before any work, written together at its end.

    :meth:`add` checks an output path (suffix, an existing writable folder, not a folder
    itself, none of the command's inputs or other outputs); :meth:`stage` writes a file
    into a temporary file beside its target; :meth:`commit` moves every staged file onto
    its target, putting back what was there if a later move fails. Leaving the ``with``
    block removes whatever was staged and not committed: a failing command writes nothing.
    """

    def __init__(self, inputs):
        self.inputs = [(p, name) for p, name in inputs if p]
        self.targets, self.staged = [], []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for tmp, _target in self.staged:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        self.staged = []

    def add(self, path, name, suffixes) -> None:
        ends = " or ".join(suffixes) if len(suffixes) <= 2 else "one of " + ", ".join(suffixes)
        if os.path.isdir(path):
            raise LqgDesignError(f"{name} {path!r} is a folder: give a file name ending in "
                                 f"{ends}")
        if Path(path).suffix.lower() not in suffixes:
            raise LqgDesignError(f"{name} {path!r} must end in {ends}")
        if os.path.lexists(path) and not os.path.isfile(path):
            raise LqgDesignError(f"{name} {path!r} exists and is not a regular file")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise LqgDesignError(f"{name} {path!r}: folder {folder!r} does not exist")
        _check_writable(folder, f"{name} {path!r}")
        for other, other_name in self.inputs:
            if _same_file(path, other):
                raise LqgDesignError(f"{name} {path!r} is {other_name} ({other!r}): writing it "
                                     "would destroy the input; choose another file name")
        for other, other_name in self.targets:
            if _same_file(path, other):
                raise LqgDesignError(f"{name} {path!r} is also {other_name} ({other!r}): "
                                     "give each output its own file")
        self.targets.append((path, name))

    def stage(self, path, write) -> None:
        """``write(tmp)`` into a temporary file of the same suffix beside ``path``."""
        folder, base = os.path.split(os.path.abspath(path))
        try:
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{base}.",
                                       suffix=".part" + Path(path).suffix)
        except OSError as exc:
            raise LqgDesignError(f"cannot write path {path!r}: {exc.strerror}") from None
        os.close(fd)
        self.staged.append((tmp, path))
        write(tmp)
        try:                      # the mode a plain open() gives, or the replaced file's
            mode = stat.S_IMODE(os.stat(path).st_mode)
        except OSError:
            mode = 0o644
        with contextlib.suppress(OSError):
            os.chmod(tmp, mode)

    def commit(self) -> None:
        """Move every staged file onto its target, all or none."""
        moved = []                                          # (target, backup or None)
        try:
            for tmp, target in self.staged:
                backup = None
                if os.path.lexists(target):
                    fd, backup = tempfile.mkstemp(
                        dir=os.path.dirname(os.path.abspath(target)),
                        prefix=f".{os.path.basename(target)}.", suffix=".old")
                    os.close(fd)
                    try:
                        os.replace(target, backup)
                    except BaseException:
                        with contextlib.suppress(OSError):
                            os.unlink(backup)
                        raise
                moved.append((target, backup))
                os.replace(tmp, target)
        except BaseException as exc:
            for target, backup in reversed(moved):
                with contextlib.suppress(OSError):
                    if backup is not None:
                        os.replace(backup, target)
                    else:
                        os.unlink(target)
            if isinstance(exc, OSError):
                raise LqgDesignError(f"cannot write path {target!r}: {exc.strerror}") from None
            raise
        for _target, backup in moved:
            if backup is not None:
                with contextlib.suppress(OSError):
                    os.unlink(backup)
        self.staged = []


def _check_writable(folder, what) -> None:
    """A file can be created in ``folder`` (tried: permissions alone say nothing for root,
    nor for a read-only file system)."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".lqgdesign-probe.")
    except OSError as exc:
        raise LqgDesignError(f"{what}: cannot write in folder {folder!r} ({exc.strerror})") \
            from None
    os.close(fd)
    os.unlink(probe)


def _same_file(a, b) -> bool:
    """``a`` and ``b`` name one file: the same resolved path, or the same inode (a link)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _output_folder(path, name) -> None:
    """A folder a study writes into: an existing writable folder, or one to be created
    under an existing writable folder."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise LqgDesignError(f"{name} {path!r} is a file: the study writes its files into a "
                             "folder (created if missing); give a folder")
    parent = os.path.abspath(path)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise LqgDesignError(f"{name} {path!r}: {parent!r} is a file, not a folder")
    _check_writable(parent, f"{name} {path!r}")


def _modes(modes, m) -> list:
    """The --modes columns, checked against the record's modes."""
    if modes is None:
        return list(range(m))
    if len(set(modes)) != len(modes) or any(not 0 <= i < m for i in modes):
        raise LqgDesignError(f"--modes must be distinct columns in [0, {m - 1}] (the record has "
                             f"{m} mode(s)), got {' '.join(map(str, modes))}")
    return sorted(modes)


def _split(cutoff, fs):
    """The split filter of --split, refused in the option's name."""
    if cutoff is None:
        return None
    if not cutoff < fs / 2:
        raise LqgDesignError(f"--split must be a cut-off in Hz in (0, fs/2) = (0, {fs / 2:g}) "
                             f"for this record, got {cutoff:g}")
    try:
        return controllers.split_filter(cutoff, fs=fs)
    except LqgDesignError as exc:
        raise LqgDesignError(f"--split {cutoff:g} Hz is refused: {exc}") from None


def _record_noise_var(tel) -> np.ndarray:
    """The white-floor estimate of the noise variance of the record's POL, per mode."""
    pol = tel.pol().reshape(tel.n_steps - tel.delay, tel.n_modes)
    return np.asarray(noise_variance(pol - pol.mean(axis=0), fs=tel.fs),
                      dtype=float).reshape(tel.n_modes)


def _given_noise_var(text, tel):
    """The --noise-var values, one per mode (None when not given), refused when the record
    cannot hold them (above :data:`_NOISE_VAR_CEILING` times its white floor)."""
    if text is None:
        return None
    m = tel.n_modes
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise LqgDesignError(f"--noise-var must be V or V,V,... (numbers), got {text!r}") \
            from None
    if len(values) not in (1, m):
        raise LqgDesignError(f"--noise-var must give one variance for every mode or one per "
                             f"mode ({m}), got {len(values)}: {text!r}")
    nv = np.array(values * m if len(values) == 1 else values)
    if not np.all(np.isfinite(nv) & (nv > 0)):
        raise LqgDesignError(f"--noise-var must be finite and > 0, got {text!r}")
    floor = _record_noise_var(tel)
    over = np.flatnonzero(nv > _NOISE_VAR_CEILING * floor)
    if over.size:
        i = int(over[0])
        raise LqgDesignError(
            f"--noise-var {nv[i]:g} is more than mode {i} of the record can hold: its POL's "
            f"white floor is {floor[i]:.3g} (the noise alone cannot exceed the POL; at most "
            f"{_NOISE_VAR_CEILING:g} x the floor is accepted)")
    return nv


def _integrator_spec(text):
    """(gain, leak) of ``integrator:GAIN[:LEAK]``."""
    parts = text.split(":")[1:]
    what = f"controller {text!r} must be a file or integrator:GAIN[:LEAK]"
    try:
        if len(parts) > 2:
            raise ValueError
        gain, leak = float(parts[0]), float(parts[1]) if len(parts) > 1 else 1.0
    except (ValueError, IndexError):
        raise LqgDesignError(what) from None
    if not (np.isfinite(gain) and gain > 0 and np.isfinite(leak) and 0 < leak <= 1):
        raise LqgDesignError(f"{what} with GAIN > 0 and LEAK in (0, 1]")
    return gain, leak


def _unstable(total, loop, name, *, gain_leak=None) -> str:
    """Why the loop of ``simulate`` is unstable, with the range that would be stable."""
    nominal = Loop(loop.fs, loop.delay)
    at = f"og {loop.og:g}, delay {loop.delay}"
    if gain_leak is not None:
        # the open loop og g z^-delay C_1(z) scales with og g: the stable products og g
        # are g_ref times the og margins of a small reference gain (stable at any delay)
        gain, leak = gain_leak
        g_ref = 1e-3
        mg = analysis.margins(controllers.integrator(g_ref, fs=loop.fs, leak=leak), nominal)[0]
        lo, hi = g_ref * mg.gain_margin_lower / loop.og, g_ref * mg.gain_margin_upper / loop.og
        return (f"the loop is unstable at gain {gain:g} ({at}, leak {leak:g}): "
                f"integrator:GAIN is stable for GAIN in ({lo:.4g}, {hi:.4g}) at --og {loop.og:g}")
    text = f"the loop of controller {name!r} is unstable at {at}"
    margins = analysis.margins(total, nominal)      # the og factors of instability at og 1
    if not analysis.is_stable(total, nominal):
        return text + " (and at og 1: the controller does not stabilise its loop)"
    if margins:
        lo = max(mg.gain_margin_lower for mg in margins)
        hi = min(mg.gain_margin_upper for mg in margins)
        text += f": it is stable for --og in ({lo:.3g}, {hi:.3g})"
    return text


def _source(path) -> str:
    return f"{path} (SHA-256 {file_sha256(path)})"


def _command(argv) -> str:
    return "lqgdesign " + " ".join(shlex.quote(a) for a in argv)


def _studies_folder() -> Path:
    folder = Path(__file__).resolve().parents[1] / "studies"
    if not (folder / "magnitude_sweep.py").is_file():
        raise LqgDesignError(f"no studies folder at {folder}: the studies ship with the source "
                             "tree (install it with pip install -e)")
    return folder


def _design_summary(hyb, args, noise_source, seconds) -> str:
    lines = [f"{args.telemetry} -> {args.output}"
             + (f" (+ report {args.report})" if args.report else "")
             + f", {hyb.loop.fs:g} Hz, delay {hyb.loop.delay}, {seconds:.1f} s"]
    lines.append(f"{'mode':>4} {'kind':>10} {'order':>5} {'fudge':>7} {'gain':>6} "
                 f"{'noise var':>10} {'predicted rms':>13}")
    designs = dict(zip(hyb.lqg_modes, hyb.designs, strict=True))
    gains = dict(zip(hyb.integrator_modes, hyb.gains, strict=True))
    for i in range(len(hyb.noise_var)):
        d = designs.get(i)
        kind, order, fudge, gain = (("LQG", f"{d.order}", f"{d.fudge:.3g}", "-") if d else
                                    ("integrator", "-", "-", f"{gains[i]:.3f}"))
        lines.append(f"{i:4d} {kind:>10} {order:>5} {fudge:>7} {gain:>6} "
                     f"{hyb.noise_var[i]:10.4g} {np.sqrt(hyb.predicted_variance[i]):13.4g}")
    if args.split is not None:
        lines.append(f"split at {args.split:g} Hz: outputs u_slow, u_fast per mode")
    if hyb.og_range is not None:
        lines.append(f"robust over og in {hyb.og_range}")
    lines.append(f"noise variance {noise_source}")
    return "\n".join(lines)


def _telemetry_lines(total, tel, loop, og_range, nv, source):
    """The analysis against a record: replayed residual, bound and their ratio per mode,
    the OG sweep; a figure that cannot be computed is replaced by the reason."""
    pol = tel.pol().reshape(tel.n_steps - tel.delay, tel.n_modes)
    pol = pol - pol.mean(axis=0)
    psd_d = tel.disturbance_psd(nv)
    replay = analysis.replay_variance(total, pol, loop, nv)
    bound = analysis.minimum_variance(psd_d, loop, nv)
    ogs = np.geomspace(*og_range, 7)
    sweep = analysis.og_sweep(total, psd_d, loop, nv, ogs)
    lines = [f"against {tel.n_steps} frames of telemetry (noise variance "
             + ", ".join(f"{x:.3g}" for x in nv) + f", {source}):",
             f"{'mode':>4} {'replayed rms':>12} {'bound rms':>9} {'ratio':>6}"]
    texts = []
    for i in range(tel.n_modes):
        row = rms_text(replay[i]), rms_text(bound[i]), ratio_text(replay[i], bound[i])
        texts += row
        lines.append(f"{i:4d} {row[0]:>12} {row[1]:>9} {row[2]:>6}")
    lines.append("og sweep (residual variance / og-aware bound, mean of the modes):")
    cells = [ratio_text(np.mean(r), 1.0) if s else "unstable"
             for r, s in zip(sweep.ratio, sweep.stable, strict=True)]
    texts += cells
    lines.append("  " + "  ".join(f"og {g:.3g}: {c}" for g, c in zip(ogs, cells, strict=True)))
    if not_available(*texts):
        lines.append(NOT_AVAILABLE_NOTE)
    return lines


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
