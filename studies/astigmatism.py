"""Vibrations on astigmatism: the hybrid controller with an LQG on more modes than tip-tilt.

Usage: ``python studies/astigmatism.py [--output DIR] [--magnitude M] [--quick]``.

MICADO expects vibrations on astigmatism too, and "it would be easy to compensate more
modes". This study puts assumed lines on the two astigmatisms (Noll 5 and 6) of the MICADO
high orders (``scenarios.micado_high_orders``, Noll 4 to 21, nm of wavefront) and compares,
from the POL of 30 s of a first integrator loop (gain 0.3, leak 0.99):

* the baseline: leaky integrators on every mode, each gain tuned on the POL
  (``tune.design_hybrid(lqg_modes=[])``);
* the hybrid: ``design()``'s LQG on the two astigmatisms, the same integrators elsewhere;

and the baseline on the same turbulence without the lines. Each controller's residual per
mode is computed twice, exactly on the scenario's PSD and from a 30 s closed-loop
simulation on fresh data, and the Strehl factor at 2200 nm of the modelled modes (Marechal,
``exp(-(2 pi sigma / lambda)^2)``) is printed for each. Writes ``astigmatism.csv`` (one row
per controller and mode) and ``astigmatism.png``.

Assumed lines (no public document gives MICADO's): the structural frequencies of the
tip-tilt vibrations, 20 and 60 Hz, damping 0.001, 50 nm rms per line on each astigmatism
(:data:`LINES`). ``--quick``: modes 4 to 6, 10 s records, a small search.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import warnings

import numpy as np
from matplotlib.figure import Figure

import lqgdesign as lq
from lqgdesign.disturbances import Vibration
from lqgdesign.report import save_csv, save_figure

LINES = (Vibration(20.0, 0.001, 50.0, 50.0), Vibration(60.0, 0.001, 50.0, 50.0))
POL_SECONDS = 30.0
WAVELENGTH = 2200e-9
HEADER = ["controller", "mode", "exact_rms_nm", "simulated_rms_nm", "integrator_gain",
          "lqg_order", "lqg_fudge"]


def run(magnitude, quick):
    """Rows of :data:`HEADER` for the three (scenario, controller) pairs."""
    warnings.simplefilter("ignore")
    modes = (4, 5, 6) if quick else lq.scenarios.MICADO_HIGH_ORDERS
    seconds = 10.0 if quick else POL_SECONDS
    options = {"orders": (4, 8), "fudges": (1.0, 10.0), "fine": False} if quick else {}
    astig = [modes.index(j) for j in lq.scenarios.ASTIGMATISM]
    rows = []
    for case, lines in (("atm only", None), ("atm+astigmatism lines", LINES)):
        sc = lq.scenarios.micado_high_orders(modes=modes, magnitude=magnitude,
                                             duration=2 * seconds, seed=11,
                                             astigmatism_vibrations=lines)
        loop, nv, psd = sc.loop, sc.noise_var, sc.total_psd()
        n = int(seconds * sc.fs)
        first = lq.simulate(lq.integrator(0.3, fs=sc.fs, n_modes=len(modes), leak=0.99),
                            sc.d[:n], loop, nv, seed=12)
        pol = lq.Telemetry.from_simulation(first, loop).pol()
        plans = [("integrators", [])] + ([("LQG on astigmatism", astig)] if lines else [])
        for name, lqg_modes in plans:
            hyb = lq.tune.design_hybrid(pol, fs=sc.fs, delay=loop.delay, lqg_modes=lqg_modes,
                                        **options)
            exact = lq.residual_variance(hyb.controller, psd, loop, nv)
            sim = lq.simulate(hyb.controller, sc.d[n:], loop, nv, seed=13)
            simulated = np.var(sim.residual[sim.residual.shape[0] // 10:], axis=0)
            gains = dict(zip(hyb.integrator_modes, hyb.gains, strict=True))
            designs = dict(zip(hyb.lqg_modes, hyb.designs, strict=True))
            for col, j in enumerate(modes):
                des = designs.get(col)
                rows.append((f"{case}: {name}", j, math.sqrt(exact[col]),
                             math.sqrt(simulated[col]), gains.get(col, math.nan),
                             0 if des is None else des.order,
                             math.nan if des is None else des.fudge))
    return rows


def marechal(rows, controller, column):
    """Strehl factor exp(-sigma^2) at :data:`WAVELENGTH` of one controller's modelled modes."""
    var_nm2 = sum(r[column] ** 2 for r in rows if r[0] == controller)
    return math.exp(-var_nm2 * (2 * math.pi / (WAVELENGTH * 1e9)) ** 2), math.sqrt(var_nm2)


def figure(rows) -> Figure:
    fig = Figure(figsize=(9.0, 4.0))
    ax = fig.subplots()
    names = list(dict.fromkeys(r[0] for r in rows))
    width = 0.8 / len(names)
    for k, name in enumerate(names):
        pts = [r for r in rows if r[0] == name]
        x = np.arange(len(pts)) + (k - (len(names) - 1) / 2) * width
        ax.bar(x, [r[2] for r in pts], width, color=f"C{k}", label=f"{name} (exact)")
        ax.plot(x, [r[3] for r in pts], "k.", ms=4)
    ax.plot([], [], "k.", label="simulated")
    modes = [r[1] for r in rows if r[0] == names[0]]
    ax.set_xticks(np.arange(len(modes)), [str(j) for j in modes])
    ax.set(xlabel="Noll mode", ylabel="residual rms (nm)", yscale="log",
           title="High-order residual per mode")
    ax.legend(fontsize=7)
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=".", help="folder for the CSV and the PNG")
    parser.add_argument("--magnitude", type=float, default=lq.scenarios.MICADO_MAGNITUDE)
    parser.add_argument("--quick", action="store_true", help="3 modes, short records")
    args = parser.parse_args(argv)
    rows = run(args.magnitude, args.quick)
    os.makedirs(args.output, exist_ok=True)
    save_csv(rows, os.path.join(args.output, "astigmatism.csv"), header=HEADER)
    save_figure(figure(rows), os.path.join(args.output, "astigmatism.png"), dpi=110)
    print(f"magnitude {args.magnitude:g}; lines on Noll 5 and 6: "
          + ", ".join(f"{p.freq:g} Hz {p.rms_tip:g} nm" for p in LINES))
    print(f"{'controller':>48} {'mode':>4} {'exact nm':>9} {'sim nm':>8} {'gain':>6} "
          f"{'order':>5} {'fudge':>6}")
    for r in rows:
        if r[1] in lq.scenarios.ASTIGMATISM or r[1] == 4:
            print(f"{r[0]:>48} {r[1]:4d} {r[2]:9.1f} {r[3]:8.1f} {r[4]:6.3f} {r[5]:5d} "
                  f"{r[6]:6.3g}")
    for name in dict.fromkeys(r[0] for r in rows):
        (sr, rms), (sr_sim, rms_sim) = marechal(rows, name, 2), marechal(rows, name, 3)
        print(f"{name}: modelled modes {rms:.1f} nm rms (simulated {rms_sim:.1f}), Strehl "
              f"factor at {WAVELENGTH * 1e9:.0f} nm {sr:.3f} (simulated {sr_sim:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
