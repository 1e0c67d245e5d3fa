"""Time of ``lqgdesign design`` on 15 000 samples of two modes, report included (target: under a
minute), with the LQG modes designed in one process and in two, side by side; with ``--demo``,
the time of the main job ``lqgdesign demo`` (target: under 30 s on a 2-core machine), with the
stationary cases beside the night (``--jobs 2``) and after it (``--jobs 1``).

Usage: ``python benchmarks/bench_cli.py [--repeat N] [--demo]``. With ``--demo`` the wall
time and the CPU time of the command and its worker (user + system, from the children's
resource usage) are printed per run: on a machine that other jobs load, the CPU time of
the larger of the two processes' is what a quiet 2-core machine's wall time approaches.

The design's telemetry is 30 s of an integrator loop (gain 0.3) on the MICADO
atm+windshake+vibrations case, written by ``lqgdesign simulate``; each run is the installed
command in a subprocess, timed as a user would (interpreter start and imports included).
Prints each time, the ratio of the one-process time to the two-process time measured in the
same run, and the residual of each controller on the exact scenario PSD (the two must agree).
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import lqgdesign as lq

CASE = "atm+windshake+vibrations"
TARGET_S = 60.0
DEMO_TARGET_S = 30.0


def _command():
    exe = shutil.which("lqgdesign")
    return [exe] if exe else [sys.executable, "-m", "lqgdesign.cli"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="runs per setting")
    parser.add_argument("--demo", action="store_true", help="time lqgdesign demo instead")
    args = parser.parse_args(argv)
    cmd = _command()
    if args.demo:
        return _demo(cmd, args.repeat)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        tel = folder / "int.fits"
        subprocess.run(cmd + ["simulate", "integrator:0.3", "--scenario", f"micado:{CASE}",
                              "--duration", "30", "--seed", "5", "-o", str(tel)], check=True,
                       capture_output=True)
        n = lq.Telemetry.load(tel).n_steps
        sc = lq.scenarios.micado(CASE, duration=30.0, seed=0)      # its exact PSD only
        times = {1: [], 2: []}
        rms = {}
        for _ in range(args.repeat):
            for jobs in (1, 2):
                ctrl = folder / f"ctrl{jobs}.fits"
                t0 = time.perf_counter()
                subprocess.run(cmd + ["design", str(tel), "-o", str(ctrl), "--report",
                                      str(folder / f"r{jobs}.html"), "--jobs", str(jobs),
                                      "--quiet"], check=True)
                times[jobs].append(time.perf_counter() - t0)
                var = lq.residual_variance(lq.controllers.load(ctrl).controller,
                                           sc.total_psd(), sc.loop, sc.noise_var)
                rms[jobs] = np.sqrt(var)
    best = {j: min(t) for j, t in times.items()}
    print(f"lqgdesign design on {n} samples of 2 modes, report included (target < {TARGET_S:g} s)")
    for jobs in (1, 2):
        print(f"  --jobs {jobs}: {best[jobs]:6.1f} s (runs: "
              + ", ".join(f"{t:.1f}" for t in times[jobs])
              + f"); residual rms tip {rms[jobs][0]:.3f}, tilt {rms[jobs][1]:.3f} mas")
    print(f"  one process / two processes: {best[1] / best[2]:.2f}")
    return 0


def _demo(cmd, repeat) -> int:
    print(f"lqgdesign demo (the supervised night and the three stationary cases; target < "
          f"{DEMO_TARGET_S:g} s on 2 cores)")
    with tempfile.TemporaryDirectory() as tmp:
        for jobs in (2, 1):
            for _ in range(repeat):
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                subprocess.run(cmd + ["demo", "--jobs", str(jobs), "--output",
                                      str(Path(tmp) / "demo.png")], check=True,
                               capture_output=True)
                wall = time.perf_counter() - t0
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
                print(f"  --jobs {jobs}: wall {wall:6.1f} s, CPU {cpu:6.1f} s (both processes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
