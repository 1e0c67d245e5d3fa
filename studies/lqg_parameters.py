"""The order and fudge factor that ``design()`` picks per MICADO case, beside the seed's tables.

Usage: ``python studies/lqg_parameters.py [--output DIR] [--magnitude M] [--quick]
[--scheduler serial|tcp://HOST:PORT] [--workers N]``. For
each case (magnitude 13.25 by default), ``design()`` with its full default search
(subspace, fine stages) per axis, from 30 s of POL of a first integrator loop, on
``lqgdesign.sweep``. Printed beside the seed's values: its simulation table (orders 5 / 15
/ 25 for atm / atm+windshake / atm+windshake+vibrations) and its bench table (fudge 100 /
100 / 1000, orders 12 / 23 / 42), with the exact residual over the minimum-variance bound.
Writes ``lqg_parameters.csv``.

Reading the comparison:

* ``order`` here is the number of states of the subspace model (two per resonance); an AR
  order counts lags, and a model with few sharp lines needs about twice as many AR lags
  as states (docs/equations.md, "AR models at high frame rates");
* the fudge multiplies the noise variance in the Kalman filter. ``design()`` picks it on
  held-out data of a simulated loop whose model class contains the truth, where the
  nominal filter (fudge near 1) is best; the bench's 100 to 1000 compensate for what the
  simulation lacks (model errors, optical-gain uncertainty, a noise much below the other
  error terms), which no held-out score on clean data asks for.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import warnings

import numpy as np
import sweep_common

import lqgdesign as lq
from lqgdesign.report import save_csv

SEED_SIMULATION_ORDERS = {"atm": 5, "atm+windshake": 15, "atm+windshake+vibrations": 25}
SEED_BENCH = {"atm": (12, 100.0), "atm+windshake": (23, 100.0),
              "atm+windshake+vibrations": (42, 1000.0)}
POL_SECONDS = 30.0
HEADER = ["case", "axis", "order", "horizon", "fudge", "ratio_to_bound", "design_s",
          "seed_sim_order", "seed_bench_order", "seed_bench_fudge"]


def case_point(case, magnitude, quick, rng):
    """``design()`` on each axis of one case: order, horizon, fudge, ratio to the bound."""
    warnings.simplefilter("ignore")
    sc = lq.scenarios.micado(case, magnitude=magnitude, duration=2 * POL_SECONDS,
                             seed=int(rng.integers(2**31)))
    loop, nv, psd = sc.loop, sc.noise_var, sc.total_psd()
    n = int(POL_SECONDS * sc.fs)
    run = lq.simulate(lq.integrator(0.3, fs=sc.fs, n_modes=2), sc.d[:n], loop, nv,
                      seed=int(rng.integers(2**31)))
    pol = lq.Telemetry.from_simulation(run, loop).pol()
    options = {"orders": (4, 8), "fudges": (1.0, 10.0), "fine": False} if quick else {}
    out = {}
    for axis, name in enumerate(("tip", "tilt")):
        des = lq.design(pol[:, axis], fs=sc.fs, delay=loop.delay, **options)
        ratio = (lq.residual_variance(des.controller, psd.mode(axis), loop, nv[axis])[0]
                 / lq.minimum_variance(psd.mode(axis), loop, nv[axis])[0])
        out |= {f"{name}_order": des.order, f"{name}_horizon": des.horizon,
                f"{name}_fudge": des.fudge, f"{name}_ratio": ratio, f"{name}_s": des.time}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=".", help="folder for the CSV")
    parser.add_argument("--magnitude", type=float, default=lq.scenarios.MICADO_MAGNITUDE)
    parser.add_argument("--quick", action="store_true", help="small search, serial")
    sweep_common.add_sweep_options(parser)
    args = parser.parse_args(argv)
    table = lq.sweep(case_point, {"case": list(lq.scenarios.MICADO_CASES),
                                  "magnitude": [args.magnitude], "quick": [args.quick]},
                     scheduler=sweep_common.scheduler(args), n_workers=args.workers, seed=6)
    rows = []
    for r in table.to_dict("records"):
        bench_order, bench_fudge = SEED_BENCH[r["case"]]
        for name in ("tip", "tilt"):
            rows.append((r["case"], name, r[f"{name}_order"], r[f"{name}_horizon"],
                         r[f"{name}_fudge"], r[f"{name}_ratio"], r[f"{name}_s"],
                         SEED_SIMULATION_ORDERS[r["case"]], bench_order, bench_fudge))
    os.makedirs(args.output, exist_ok=True)
    save_csv(rows, os.path.join(args.output, "lqg_parameters.csv"), header=HEADER)
    print(f"magnitude {args.magnitude:g}; design() per axis from {POL_SECONDS:g} s of POL")
    print(f"{'case':>26} {'axis':>4} {'order':>5} {'horizon':>7} {'fudge':>7} {'/bound':>7} "
          f"{'time s':>6} | seed: sim order, bench order, bench fudge")
    for r in rows:
        print(f"{r[0]:>26} {r[1]:>4} {r[2]:5d} {r[3]:7d} {r[4]:7.3g} {r[5]:7.4f} {r[6]:6.1f} "
              f"| {r[7]:3d} {r[8]:3d} {r[9]:6g}")
    mean = {c: np.mean([r[2] for r in rows if r[0] == c]) for c in lq.scenarios.MICADO_CASES}
    print("mean order: " + ", ".join(f"{c} {o:.0f}" for c, o in mean.items())
          + f"; geometric-mean fudge {math.exp(np.mean([math.log(r[4]) for r in rows])):.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
