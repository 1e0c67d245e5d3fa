"""Sweep engine: speed-up of the default LocalCluster over ``scheduler="serial"``, same run.

Run: ``python benchmarks/bench_sweep.py [--points N] [--scheduler tcp://HOST:PORT]``. The
grid is the tip-tilt part of ``studies/magnitude_sweep.py`` for the atm+windshake+vibrations
case and the LQG (one ``design()`` per axis, default search), on N magnitudes (default 6).
Prints the wall time of each scheduler (and of the existing cluster at ``--scheduler``,
whose workers need not have the studies' scripts), the ratio, the machine's core count, and
whether the tables are identical (they must be: per-point seeds).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "studies"))

from magnitude_sweep import tip_tilt_point  # noqa: E402

import lqgdesign as lq  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=6)
    ap.add_argument("--scheduler", default=None, help="also an existing cluster's tcp:// address")
    args = ap.parse_args()
    grid = {"case": ["atm+windshake+vibrations"],
            "magnitude": [float(m) for m in np.linspace(9.25, 17.25, args.points)],
            "controller": ["LQG"], "quick": [False]}
    times, tables = {}, {}
    runs = [("serial", {"scheduler": "serial"}), ("local cluster", {})]
    if args.scheduler:
        runs.append(("existing cluster", {"scheduler": args.scheduler}))
    for name, kw in runs:
        t0 = time.perf_counter()
        tables[name] = lq.sweep(tip_tilt_point, grid, seed=5, progress=False, **kw)
        times[name] = time.perf_counter() - t0
    same = all(tables["serial"].equals(t) for t in tables.values())
    print(f"{args.points} points (one design() per axis each), {os.cpu_count()} cores")
    print(f"serial {times['serial']:.1f} s, local cluster {times['local cluster']:.1f} s "
          f"(including its start), speed-up {times['serial'] / times['local cluster']:.2f}"
          + (f"; existing cluster {times['existing cluster']:.1f} s, speed-up "
             f"{times['serial'] / times['existing cluster']:.2f}" if args.scheduler else "")
          + f"; identical tables: {same}")


if __name__ == "__main__":
    main()
