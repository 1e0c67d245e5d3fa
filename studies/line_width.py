"""How the seed's conclusion depends on the vibration line width.

Usage: ``python studies/line_width.py [--output DIR] [--dampings Z ...] [--quick]
[--scheduler serial|tcp://HOST:PORT] [--workers N]`` (one ``lqgdesign.sweep``, as in
``magnitude_sweep.py``).
On the MICADO atm+windshake+vibrations case at magnitude 13.25, for vibration damping
ratios from 1e-4 to 1e-2 (the seed's MICADO lines: 0.001): the minimum-variance bound
of tip-tilt (what no controller can remove), the integrator (best gain) and the LQG of
``design()`` from 30 s of POL, and the Strehl at 2200 nm with the high orders of
``magnitude_sweep.py``, as a fraction of the atmosphere-only LQG Strehl. Writes
``line_width.csv`` and ``line_width.png``. The scores use the scenario's PSD tables, whose
grid (0.0076 Hz) is coarser than a 20 Hz line of damping 1e-4 (0.004 Hz wide): the column
``vib_table_fraction`` gives the share of the lines' variance the table holds (about 0.9
at 1e-4), so the narrowest widths are slightly optimistic for both controllers.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import warnings

import numpy as np
import sweep_common
from magnitude_sweep import POL_SECONDS, high_order_point, tip_tilt_point
from matplotlib.figure import Figure

import lqgdesign as lq
from lqgdesign.report import save_csv, save_figure

MAGNITUDE = 13.25
DAMPINGS = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2)
HEADER = ["damping", "bound_rms_mas", "integrator_rms_mas", "lqg_rms_mas", "lqg_order",
          "lqg_strehl", "integrator_strehl", "strehl_over_atm_only", "vib_table_fraction"]


def damping_point(damping, quick, rng):
    """Bound, integrator and LQG tip-tilt rms (mean of the axes) at one line width."""
    warnings.simplefilter("ignore")
    sc = lq.scenarios.micado("atm+windshake+vibrations", magnitude=MAGNITUDE,
                             duration=2 * POL_SECONDS, seed=int(rng.integers(2**31)),
                             vibration_damping=damping)
    loop, nv, psd = sc.loop, sc.noise_var, sc.total_psd()
    bound = lq.minimum_variance(psd, loop, nv)
    gains = lq.best_integrator_gain(psd, loop, nv)
    integ = lq.residual_variance(lq.integrator(gains, fs=sc.fs), psd, loop, nv)
    n = int(POL_SECONDS * sc.fs)
    run = lq.simulate(lq.integrator(0.3, fs=sc.fs, n_modes=2), sc.d[:n], loop, nv,
                      seed=int(rng.integers(2**31)))
    pol = lq.Telemetry.from_simulation(run, loop).pol()
    var, orders = [], []
    options = {"orders": (4, 8), "fudges": (1.0, 10.0)} if quick else {}
    for axis in range(2):
        des = lq.design(pol[:, axis], fs=sc.fs, delay=loop.delay, fine=False, **options)
        var.append(lq.residual_variance(des.controller, psd.mode(axis), loop, nv[axis])[0])
        orders.append(des.order)
    return {"bound_rms_mas": math.sqrt(bound.mean()), "integrator_rms_mas":
            math.sqrt(integ.mean()), "lqg_rms_mas": math.sqrt(np.mean(var)),
            "lqg_order": int(round(np.mean(orders))),
            # the PSD table's share of the lines' variance: below 1 where its grid is
            # coarser than the lines (half-power width 2 zeta f)
            "vib_table_fraction": float(sc.psds["vibrations"].variance().mean()
                                        / sc.models["vibrations"].variance().mean())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=".", help="folder for the CSV and the PNG")
    parser.add_argument("--dampings", type=float, nargs="+", default=list(DAMPINGS))
    parser.add_argument("--quick", action="store_true",
                        help="two line widths, small search, serial (for the test suite)")
    sweep_common.add_sweep_options(parser)
    args = parser.parse_args(argv)
    dampings = [1e-4, 1e-2] if args.quick else args.dampings
    table = lq.sweep(damping_point, {"damping": dampings, "quick": [args.quick]},
                     scheduler=sweep_common.scheduler(args), n_workers=args.workers, seed=3)
    ho = high_order_point(MAGNITUDE, args.quick, None)["ho_rms_nm"]
    atm = tip_tilt_point("atm", MAGNITUDE, "LQG", args.quick, np.random.default_rng(4))

    def sr(tt):
        return float(lq.analysis.strehl(ho, tt**2, wavelength=2.2e-6,
                                        diameter=lq.scenarios.MICADO_DIAMETER))

    ref = sr(atm["tt_rms_mas"])
    rows = [(r["damping"], r["bound_rms_mas"], r["integrator_rms_mas"], r["lqg_rms_mas"],
             r["lqg_order"], sr(r["lqg_rms_mas"]), sr(r["integrator_rms_mas"]),
             sr(r["lqg_rms_mas"]) / ref, r["vib_table_fraction"])
            for r in table.to_dict("records")]
    os.makedirs(args.output, exist_ok=True)
    save_csv(rows, os.path.join(args.output, "line_width.csv"), header=HEADER)
    print(f"magnitude {MAGNITUDE}, high orders {ho:.1f} nm; atm-only LQG: tip-tilt "
          f"{atm['tt_rms_mas']:.3f} mas, Strehl {ref:.3f}")
    print(f"{'damping':>8} {'bound':>7} {'integ.':>7} {'LQG':>7} {'order':>5} "
          f"{'SR LQG':>7} {'SR int.':>7} {'LQG/atm':>7} {'table':>6}   (mas; Strehl at "
          "2200 nm; table: share of the lines' variance the PSD grid holds)")
    for r in rows:
        print(f"{r[0]:8.0e} {r[1]:7.3f} {r[2]:7.2f} {r[3]:7.3f} {r[4]:5d} {r[5]:7.3f} "
              f"{r[6]:7.3f} {r[7]:7.3f} {r[8]:6.3f}")
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.add_subplot()
    z = [r[0] for r in rows]
    ax.plot(z, [r[7] for r in rows], "o-", label="LQG + integrators")
    ax.plot(z, [r[6] / ref for r in rows], "s--", label="integrators")
    ax.set(xscale="log", xlabel="vibration damping ratio",
           ylabel="Strehl / atmosphere-only LQG Strehl", ylim=(0, 1.05),
           title="MICADO atm+windshake+vibrations, magnitude 13.25, 2200 nm")
    ax.axvline(1e-3, color="0.6", lw=0.8)
    ax.legend()
    save_figure(fig, os.path.join(args.output, "line_width.png"), dpi=110)
    print(f"wrote line_width.csv and line_width.png to {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
