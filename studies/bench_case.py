"""A bench-like scenario: best integrator gains and the LQG that ``design()`` makes, beside the
seed's bench (gains 0.02 / 0.4 / 0.45, high fudge factors).

Usage: ``python studies/bench_case.py [--output DIR] [--quick] [--scheduler serial|tcp://HOST:PORT]
[--workers N]``: one ``lqgdesign.sweep`` (a Dask LocalCluster by default, or the existing cluster
at ``--scheduler``; ``--quick``: a small search, serially unless a scheduler or workers are given).

The bench, as this study models it (each item an assumption where the seed gives no number):

* a phase-plate atmosphere: one layer at 9.8 m/s, r0 = 11.7 cm at 500 nm, L0 = 25 m, seen by
  an ELT-sized pupil (38.5 m, the plates emulate the ELT), tilt filter of :func:`micado`;
* the 500 Hz loop with a delay of 2 frames, the PSF at 1550 nm;
* the seed's three cases, scaled to the bench's own atmospheric tilt as in the MICADO
  simulation: windshake at 10 times its rms, and the 20 / 60 / 200 Hz lines at the MICADO
  ratio of 42 mas to the MICADO tilt (4.4 times), and also at ``VIBRATION_SCALES`` of that
  (the bench's injected lines need not be as strong);
* in every case, a permanent 48 Hz line (damping 0.001) of ``LINE_FRACTIONS`` times the
  atmospheric tilt rms per axis: the seed gives its presence, not its size, so it is swept;
* low noise, dominated by the other errors: ``NOISE_FRACTION`` (1 %) of the atmospheric
  tilt variance per frame.

For each case, 48 Hz line and vibration scale: the best integrator gain of each axis on
the exact PSD (tip and tilt differ: the windshake is not isotropic) and their residual
(mean of the axes), and the best gain common to both axes (the seed quotes one per case);
at ``DESIGN_FRACTION``, ``design()`` per axis from 30 s of POL of a
first loop (integrator, gain 0.3): order, fudge (geometric mean of the axes), residual,
and the tip-tilt Strehl at 1550 nm. Writes ``bench_case.csv`` and ``bench_case.png`` and prints the
comparison with the seed.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import warnings

import numpy as np
import sweep_common
from matplotlib.figure import Figure
from scipy.optimize import minimize_scalar

import lqgdesign as lq
from lqgdesign.disturbances import (
    Atmosphere,
    AtmosphericTilt,
    Profile,
    Vibration,
    Windshake,
    micado_vibrations,
    synthesize,
    vibration_model,
)
from lqgdesign.report import save_csv, save_figure

R0 = 0.117                       # m at 500 nm (the seed's phase plates)
WIND = 9.8                       # m/s
PSF_WAVELENGTH = 1550e-9
LINE_FREQ, LINE_DAMPING = 48.0, 0.001
LINE_FRACTIONS = (0.1, 0.3, 1.0, 3.0)
DESIGN_FRACTION = 0.3
VIBRATION_SCALES = (0.03, 0.1, 0.3, 1.0)
NOISE_FRACTION = 0.01
POL_SECONDS = 30.0
SEED_GAINS = {"atm": 0.02, "atm+windshake": 0.4, "atm+windshake+vibrations": 0.45}
HEADER = ["case", "line_fraction", "vibration_scale", "gain_tip", "gain_tilt", "gain_common",
          "integrator_rms_mas", "lqg_order",
          "lqg_fudge", "lqg_rms_mas", "bound_rms_mas", "integrator_strehl", "lqg_strehl",
          "seed_gain"]


def bench_tilt() -> AtmosphericTilt:
    atm = Atmosphere(r0=R0, wavelength=500e-9, L0=25.0, profile=Profile.single_layer(WIND))
    return AtmosphericTilt(atm, diameter=lq.scenarios.MICADO_DIAMETER)


def vibration_ratio() -> float:
    """The MICADO vibrations' rms over the MICADO atmospheric tilt rms (per axis).

    Computed at each call (0.1 s): a ``functools.lru_cache`` wrapper would pickle by
    reference to this script, which the workers of an existing cluster do not have."""
    tilt = lq.scenarios.micado("atm", duration=0.1, seed=0).psds["atm"]
    return 42.0 / math.sqrt(np.mean(np.trapezoid(tilt.values, tilt.freqs, axis=0)))


def bench_point(case, line_fraction, vibration_scale, design_lqg, quick, rng):
    """Integrator gain and (with ``design_lqg``) the designed LQG on one bench case."""
    warnings.simplefilter("ignore")
    fs, n = lq.scenarios.MICADO_FS, int(POL_SECONDS * lq.scenarios.MICADO_FS)
    grid = lq.disturbances.grid_size(n)
    tilt = bench_tilt()
    atm_rms = float(np.sqrt(np.mean(tilt.variance())))
    psds = {"atm": tilt.sampled_psd(fs=fs, n_grid=grid)}
    f = psds["atm"].freqs
    lines = [Vibration(LINE_FREQ, LINE_DAMPING, line_fraction * atm_rms,
                       line_fraction * atm_rms)]
    if "windshake" in case:
        ws = Windshake.elt(diameter=lq.scenarios.MICADO_DIAMETER).scaled_to(10 * atm_rms)
        psds["windshake"] = ws.sampled_psd(fs=fs, n_grid=grid)
    if "vibrations" in case:
        lines += list(micado_vibrations(total_rms=vibration_scale * vibration_ratio()
                                        * atm_rms))
    lines_model = vibration_model(lines, fs=fs)
    psds["lines"] = lq.Psd(f, lines_model.psd(f), fs)
    psd = lq.Psd(f, sum(p.values for p in psds.values()), fs)
    loop = lq.Loop(fs, delay=lq.scenarios.MICADO_DELAY)
    nv = np.full(2, NOISE_FRACTION * atm_rms**2)
    gains = lq.best_integrator_gain(psd, loop, nv)
    integ = lq.residual_variance(lq.integrator(gains, fs=fs), psd, loop, nv)
    bound = lq.minimum_variance(psd, loop, nv)
    out = {"gain_tip": float(gains[0]), "gain_tilt": float(gains[1]),
           "gain_common": common_gain(psd, loop, nv),
           "integrator_rms_mas": math.sqrt(integ.mean()),
           "bound_rms_mas": math.sqrt(bound.mean()), "lqg_order": 0, "lqg_fudge": math.nan,
           "lqg_rms_mas": math.nan}
    if not design_lqg:
        return out
    seed = int(rng.integers(2**31))
    d = sum(synthesize(psds[k], n, seed=seed + i) for i, k in enumerate(psds) if k != "lines")
    d = d + lines_model.simulate(n, seed=seed + 7)
    run = lq.simulate(lq.integrator(0.3, fs=fs, n_modes=2), d, loop, nv, seed=seed + 8)
    pol = lq.Telemetry.from_simulation(run, loop).pol()
    options = {"orders": (4, 8), "fudges": (1.0, 10.0), "fine": False} if quick else {}
    var, orders, fudges = [], [], []
    for axis in range(2):
        des = lq.design(pol[:, axis], fs=fs, delay=loop.delay, **options)
        var.append(lq.residual_variance(des.controller, psd.mode(axis), loop, nv[axis])[0])
        orders.append(des.order)
        fudges.append(des.fudge)
    return out | {"lqg_order": int(round(np.mean(orders))),
                  "lqg_fudge": float(np.exp(np.mean(np.log(fudges)))),
                  "lqg_rms_mas": math.sqrt(np.mean(var))}


def common_gain(psd, loop, nv) -> float:
    """The one integrator gain on both axes minimising their summed residual variance."""
    def cost(g):
        return float(lq.residual_variance(lq.integrator(g, fs=loop.fs, n_modes=2), psd, loop,
                                          nv).sum())

    grid = np.linspace(0.01, 0.99, 50)          # stable for 0 < g < 1 at delay 2
    j = int(np.argmin([cost(g) for g in grid]))
    res = minimize_scalar(cost, bounds=(grid[max(j - 1, 0)], grid[min(j + 1, 49)]),
                          method="bounded")
    return float(res.x)


def strehl(rms):
    return float(lq.analysis.tip_tilt_strehl(rms**2, wavelength=PSF_WAVELENGTH,
                                             diameter=lq.scenarios.MICADO_DIAMETER))


def figure(rows) -> Figure:
    fig = Figure(figsize=(6.5, 4.0))
    ax = fig.subplots()
    for i, case in enumerate(dict.fromkeys(r[0] for r in rows)):
        pts = sorted((r for r in rows if r[0] == case and r[2] == 1.0), key=lambda r: r[1])
        for k, (axis, style) in enumerate((("tip", "o-"), ("tilt", "s--"))):
            ax.plot([r[1] for r in pts], [r[3 + k] for r in pts], style, color=f"C{i}",
                    label=f"{case}, {axis}")
        ax.axhline(SEED_GAINS[case], color=f"C{i}", ls=":", lw=1)
    ax.set(xscale="log", yscale="log", xlabel="48 Hz line rms / atmospheric tilt rms",
           ylabel="best integrator gain", title="Bench: best integrator gain (dotted: seed)")
    ax.legend(fontsize=7)
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=".", help="folder for the CSV and the PNG")
    parser.add_argument("--quick", action="store_true", help="small search, serial")
    sweep_common.add_sweep_options(parser)
    args = parser.parse_args(argv)
    cases = lq.scenarios.MICADO_CASES
    fractions = (0.1, DESIGN_FRACTION) if args.quick else LINE_FRACTIONS
    scales = (0.1, 1.0) if args.quick else VIBRATION_SCALES
    grid = [{"case": c, "line_fraction": x, "vibration_scale": 1.0,
             "design_lqg": x == DESIGN_FRACTION, "quick": args.quick}
            for c in cases for x in fractions]
    grid += [{"case": cases[-1], "line_fraction": DESIGN_FRACTION, "vibration_scale": s,
              "design_lqg": True, "quick": args.quick} for s in scales if s != 1.0]
    table = lq.sweep(bench_point, grid, scheduler=sweep_common.scheduler(args),
                     n_workers=args.workers, seed=8)
    rows = []
    for r in table.to_dict("records"):
        lqg = r["lqg_rms_mas"]
        rows.append((r["case"], r["line_fraction"], r["vibration_scale"], r["gain_tip"],
                     r["gain_tilt"], r["gain_common"], r["integrator_rms_mas"], int(r["lqg_order"]),
                     r["lqg_fudge"], lqg,
                     r["bound_rms_mas"], strehl(r["integrator_rms_mas"]),
                     strehl(lqg) if np.isfinite(lqg) else math.nan, SEED_GAINS[r["case"]]))
    os.makedirs(args.output, exist_ok=True)
    save_csv(rows, os.path.join(args.output, "bench_case.csv"), header=HEADER)
    save_figure(figure(rows), os.path.join(args.output, "bench_case.png"), dpi=110)
    atm_rms = math.sqrt(np.mean(bench_tilt().variance()))
    print(f"bench tilt {atm_rms:.2f} mas rms per axis; vibrations {vibration_ratio():.2f} x, "
          f"windshake 10 x; noise {NOISE_FRACTION:g} of the tilt variance; 48 Hz line swept")
    print(f"{'case':>26} {'line':>5} {'vib':>5} {'g tip':>6} {'g tilt':>6} {'g both':>6} "
          f"{'int mas':>8} {'order':>5} {'fudge':>6} {'LQG mas':>8} {'bound':>6} {'SR int':>6} "
          f"{'SR LQG':>6} | seed gain")
    for r in rows:
        vib = f"{r[2]:5.2g}" if "vibrations" in r[0] else "    -"
        print(f"{r[0]:>26} {r[1]:5.2g} {vib} {r[3]:6.3f} {r[4]:6.3f} {r[5]:6.3f} {r[6]:8.3f} "
              f"{r[7]:5d} {r[8]:6.3g} {r[9]:8.3f} {r[10]:6.3f} {r[11]:6.3f} {r[12]:6.3f} | "
              f"{r[13]:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
