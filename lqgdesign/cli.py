"""The ``lqgdesign`` command line.

Commands:

* ``demo``: the data-driven pipeline on the embedded MICADO scenario;
* ``design TELEMETRY -o CONTROLLER``: a controller file (and an HTML report) from a
  closed-loop record;
* ``analyze CONTROLLER``: margins, and with ``--telemetry`` the OG sweep and the residual
  against the bound;
* ``simulate CONTROLLER --scenario micado:CASE -o RUN``: a closed-loop run saved as
  telemetry (``CONTROLLER`` may be ``integrator:GAIN[:LEAK]``);
* ``study NAME``: a script of the source tree's ``studies/`` folder.

Exit codes: 0 on success, 2 on bad arguments or input (one line naming the problem on
stderr, no traceback), 1 on anything else (an interruption included). Files are written
atomically: an interrupted command leaves no partial file.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import analysis, controllers, demo, report, scenarios, tune
from ._files import file_sha256
from ._simulate import simulate, simulate_split
from ._version import VERSION
from .actuator import Actuator
from .errors import LqgDesignError
from .identify import noise_variance
from .loop import Loop
from .report import save_figure
from .scenarios import MICADO_MAGNITUDE
from .telemetry import PLAIN_SUFFIXES, Telemetry, load_plain_telemetry

__all__ = ["main"]

_PLAIN_HELP = ("a .npy or .csv array of measurements then commands (2 n_modes columns) needs "
               "--fs and --delay")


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
        print(f"lqgdesign: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:                    # --help, --version
        return int(exc.code or 0)
    try:
        return args.run(args)
    except LqgDesignError as exc:
        print(f"lqgdesign: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lqgdesign: interrupted (no partial file was left)", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - the contract: one line, exit code 1
        print(f"lqgdesign: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="lqgdesign", description="Data-driven LQG design for AO tip-tilt and "
                     "low-order modes.")
    parser.add_argument("--version", action="version", version=f"lqgdesign {VERSION}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("demo", help="integrator vs designed LQG vs bound on the MICADO cases")
    p.add_argument("--magnitude", type=float, default=MICADO_MAGNITUDE,
                   help="guide-star magnitude")
    p.add_argument("--duration", type=float, default=60.0,
                   help="seconds of disturbance; the first half records the telemetry")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--full-search", action="store_true",
                   help="run the fine stages of the order/fudge search (slower)")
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
    _plain_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(run=_design)

    p = sub.add_parser("analyze", help="margins, OG sweep and residual of a controller file")
    p.add_argument("controller", help="controller file (.fits or .npz)")
    p.add_argument("--telemetry", help="telemetry to judge the controller against")
    p.add_argument("--og-range", help="LO:HI, the og interval of the sweep (default 0.3:3)")
    p.add_argument("--report", help="HTML report to write")
    _plain_options(p)
    p.set_defaults(run=_analyze)

    p = sub.add_parser("simulate", help="a closed-loop run on a scenario, saved as telemetry")
    p.add_argument("controller", help="controller file, or integrator:GAIN[:LEAK]")
    p.add_argument("--scenario", required=True, help="micado:CASE, CASE one of atm, "
                   "atm+windshake, atm+windshake+vibrations")
    p.add_argument("--magnitude", type=float, default=MICADO_MAGNITUDE)
    p.add_argument("--og", type=float, default=1.0, help="true optical-gain mismatch")
    p.add_argument("--duration", type=float, default=30.0, help="seconds")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", required=True, help="telemetry file (.fits or .npz)")
    p.set_defaults(run=_simulate)

    p = sub.add_parser("study", help="run a script of the studies/ folder")
    p.add_argument("name", help="the study (a file name of studies/ without .py)")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--output", default=".", help="folder for the study's files")
    p.set_defaults(run=_study)
    return parser


def _plain_options(p):
    p.add_argument("--fs", type=float, help="frame rate in Hz (plain .npy/.csv telemetry)")
    p.add_argument("--delay", type=int, help="loop delay in frames (plain .npy/.csv telemetry)")


# ------------------------------------------------------------------ commands
def _demo(args) -> int:
    """The data-driven pipeline on the three MICADO cases; prints a table, writes a figure."""
    t0 = time.perf_counter()

    def progress(msg):
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    results = demo.run(magnitude=args.magnitude, duration=args.duration, seed=args.seed,
                       full_search=args.full_search, progress=progress)
    print(demo.results_table(results, args.magnitude))
    save_figure(demo.results_figure(results), args.output, dpi=110)
    print(f"figure written to {args.output} ({time.perf_counter() - t0:.0f} s in all)")
    return 0


def _design(args) -> int:
    t0 = time.perf_counter()
    _check_output(args.output, (".fits", ".npz"), "-o/--output")
    if args.report:
        _check_output(args.report, (".html",), "--report")
    tel = _read_telemetry(args.telemetry, args.fs, args.delay)
    og_range = _og_range(args.og_range)
    modes = list(range(tel.n_modes)) if args.modes is None else args.modes
    steps = len(set(modes)) + (len(set(modes)) < tel.n_modes)
    with _Progress(steps, quiet=args.quiet) as bar:
        hyb = tune.design_hybrid(tel, lqg_modes=modes, method=args.method, og_range=og_range,
                                 fine=not args.quick, progress=bar.message, jobs=args.jobs)
    ctrl = hyb.controller
    if args.split is not None:
        ctrl = controllers.with_split(ctrl, controllers.split_filter(args.split, fs=tel.fs))
    # the report first: a failure there leaves neither file
    page = None if not args.report else report.controller_report(
        ctrl, loop=hyb.loop, telemetry=tel, design=hyb, og_range=og_range,
        source=_source(args.telemetry), command=_command(args.argv))
    controllers.save(ctrl, args.output, design=hyb, telemetry=args.telemetry)
    if page is not None:
        report.save_report(page, args.report)
    if not args.quiet:
        print(_design_summary(hyb, args, time.perf_counter() - t0))
    return 0


def _analyze(args) -> int:
    cf = controllers.load(args.controller)
    loop = Loop(cf.fs, cf.delay)
    og_range = _og_range(args.og_range) or report.REPORT_OG_RANGE
    total = (analysis.split_correction(cf.controller, slow=Actuator.ideal(),
                                       fast=Actuator.ideal()) if cf.split else cf.controller)
    lines = [f"{args.controller}: {cf.n_modes} mode(s) at {cf.fs:g} Hz, delay {cf.delay}"
             + (", split (slow, fast)" if cf.split else "")]
    kinds = [cf.header.get(f"KIND{i + 1}", "?") for i in range(cf.n_modes)]
    lines.append(f"{'mode':>4} {'kind':>10} {'og low':>7} {'og high':>7} {'PM deg':>7} "
                 f"{'delay m.':>8}")
    for i, mg in enumerate(analysis.margins(total, loop)):
        lines.append(f"{i:4d} {kinds[i]:>10} {mg.gain_margin_lower:7.3g} "
                     f"{mg.gain_margin_upper:7.3g} {mg.phase_margin_deg:7.1f} "
                     f"{mg.delay_margin_frames:8.2f}")
    tel, nv = None, None
    if args.telemetry:
        tel = _read_telemetry(args.telemetry, args.fs, args.delay, plain=(cf.fs, cf.delay))
        if tel.n_modes != cf.n_modes or abs(tel.fs - cf.fs) > 1e-9 * cf.fs \
                or tel.delay != cf.delay:
            raise LqgDesignError(
                f"telemetry ({tel.n_modes} modes, {tel.fs:g} Hz, delay {tel.delay}) must match "
                f"the controller ({cf.n_modes} modes, {cf.fs:g} Hz, delay {cf.delay})")
        nv = _noise_var(tel, cf.header)
        lines += _telemetry_lines(total, tel, loop, og_range, nv)
    if args.report:
        page = report.controller_report(cf.controller, loop=loop, telemetry=tel, noise_var=nv,
                                        og_range=og_range,
                                        source=_source(args.telemetry) if tel else None,
                                        command=_command(args.argv),
                                        title=f"lqgdesign analysis of {Path(args.controller).name}")
        report.save_report(page, args.report)
        lines.append(f"report written to {args.report}")
    print("\n".join(lines))
    return 0


def _simulate(args) -> int:
    _check_output(args.output, (".fits", ".npz"), "-o/--output")
    if args.seed < 0:
        raise LqgDesignError(f"--seed must be an integer >= 0, got {args.seed}")
    kind, _, case = args.scenario.partition(":")
    if kind != "micado" or case not in scenarios.MICADO_CASES:
        raise LqgDesignError(f"--scenario must be micado:CASE with CASE one of "
                             f"{', '.join(scenarios.MICADO_CASES)}, got {args.scenario!r}")
    # one seed, two independent streams: the disturbance and the measurement noise
    scenario_seed, noise_seed = (np.random.default_rng(s) for s in
                                 np.random.SeedSequence(args.seed).spawn(2))
    sc = scenarios.micado(case, magnitude=args.magnitude, duration=args.duration,
                          seed=scenario_seed)
    loop = Loop(sc.fs, sc.loop.delay, args.og)
    if args.controller.startswith("integrator:"):
        parts = args.controller.split(":")[1:]
        try:
            if len(parts) > 2:
                raise ValueError
            gain, leak = float(parts[0]), float(parts[1]) if len(parts) > 1 else 1.0
        except (ValueError, IndexError):
            raise LqgDesignError(f"controller {args.controller!r} must be a file or "
                                 "integrator:GAIN[:LEAK]") from None
        ctrl, split = controllers.integrator(gain, fs=sc.fs, leak=leak, n_modes=2), False
    else:
        cf = controllers.load(args.controller)
        if cf.n_modes != 2 or abs(cf.fs - sc.fs) > 1e-9 * sc.fs or cf.delay != sc.loop.delay:
            raise LqgDesignError(
                f"the controller ({cf.n_modes} modes, {cf.fs:g} Hz, delay {cf.delay}) must "
                f"match the scenario (tip and tilt, {sc.fs:g} Hz, delay {sc.loop.delay})")
        ctrl, split = cf.controller, cf.split
    if split:
        run = simulate_split(ctrl, sc.d, loop, sc.noise_var, slow=Actuator.ideal(),
                             fast=Actuator.ideal(), seed=noise_seed)
        ctrl = analysis.split_correction(ctrl, slow=Actuator.ideal(), fast=Actuator.ideal())
        commands = run.correction                  # ideal mirrors: u_slow + u_fast
    else:
        run = simulate(ctrl, sc.d, loop, sc.noise_var, seed=noise_seed)
        commands = run.command
    tel = Telemetry(run.measurement, commands, fs=sc.fs, delay=sc.loop.delay)
    tel.save(args.output)
    exact = analysis.residual_variance(ctrl, sc.total_psd(), loop, sc.noise_var)
    rms = np.sqrt(np.mean(run.residual[run.residual.shape[0] // 10:] ** 2, axis=0))
    print(f"{args.output}: {tel.n_steps} frames of micado:{case} at magnitude "
          f"{args.magnitude:g}, og {args.og:g}; residual rms tip {rms[0]:.3f}, tilt {rms[1]:.3f} "
          f"mas (exact {np.sqrt(exact[0]):.3f}, {np.sqrt(exact[1]):.3f})")
    return 0


def _study(args) -> int:
    folder = _studies_folder()
    names = sorted(p.stem for p in folder.glob("*.py") if not p.stem.endswith("_common"))
    if args.name not in names:
        raise LqgDesignError(f"study {args.name!r} is not one of {', '.join(names)}")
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
                                       "{postfix}")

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


def _og_range(text):
    if text is None:
        return None
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise LqgDesignError(f"--og-range must be LO:HI (two numbers), got {text!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise LqgDesignError(f"--og-range must have 0 < LO < HI, got {text!r}")
    return lo, hi


def _check_output(path, suffixes, name):
    if Path(path).suffix.lower() not in suffixes:
        raise LqgDesignError(f"{name} {path!r} must end in {' or '.join(suffixes)}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise LqgDesignError(f"{name} {path!r}: folder {folder!r} does not exist")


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


def _design_summary(hyb, args, seconds) -> str:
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
    return "\n".join(lines)


def _noise_var(tel, header):
    """The noise variance the controller file records (its design's), else estimated."""
    m = tel.n_modes
    nv = np.array([header.get(f"NOISE{i + 1}", np.nan) for i in range(m)], dtype=float)
    if np.all(np.isfinite(nv) & (nv > 0)):
        return nv
    pol = tel.pol()
    return np.asarray(noise_variance(pol - pol.mean(axis=0), fs=tel.fs), dtype=float).reshape(m)


def _telemetry_lines(total, tel, loop, og_range, nv):
    pol = tel.pol()
    pol = pol - pol.mean(axis=0)
    m = tel.n_modes
    psd_d = tel.disturbance_psd(nv)
    replay = analysis.replay_variance(total, pol, loop, nv)
    bound = analysis.minimum_variance(psd_d, loop, nv)
    ogs = np.geomspace(*og_range, 7)
    sweep = analysis.og_sweep(total, psd_d, loop, nv, ogs)
    lines = [f"against {tel.n_steps} frames of telemetry (noise variance "
             + ", ".join(f"{x:.3g}" for x in nv) + "):",
             f"{'mode':>4} {'replayed rms':>12} {'bound rms':>9} {'ratio':>6}"]
    for i in range(m):
        lines.append(f"{i:4d} {np.sqrt(replay[i]):12.4g} {np.sqrt(bound[i]):9.4g} "
                     f"{replay[i] / bound[i]:6.3f}")
    lines.append("og sweep (residual variance / og-aware bound, mean of the modes):")
    lines.append("  " + "  ".join(f"og {g:.3g}: " + (f"{np.mean(r):.3f}" if s else "unstable")
                                  for g, r, s in zip(ogs, sweep.ratio, sweep.stable,
                                                     strict=True)))
    return lines


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
