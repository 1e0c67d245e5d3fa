"""The seed's OG figure: residual rms against the optical-gain mismatch, three controllers.

Usage: ``python studies/og_mismatch.py [--output DIR] [--quick]``. For the MICADO cases
(tip axis, 500 Hz, delay 2, magnitude 13.25; OG factors 0.5 to 2) and a bench-like case
(a permanent 48 Hz line on a slow component, low noise; OG factors 0.3 to 3), the exact
residual rms at each true OG of: the integrator tuned at og = 1, the nominal LQG and the
robust LQG (``design(pol, og_range=...)``), both designed from 30 s of POL telemetry of a
first integrator loop. Writes ``og_mismatch.csv`` (case, controller, og, rms in mas,
stable) and ``og_mismatch.png`` (grouped bars; unstable points marked) to DIR (default
the current folder). ``--quick``: one MICADO case.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np
from matplotlib.figure import Figure

import lqgdesign as lq
from lqgdesign.report import save_csv, save_figure

MICADO_OGS = (0.5, 0.7, 1.0, 1.4, 2.0)
BENCH_OGS = (0.3, 0.5, 1.0, 2.0, 3.0)
CONTROLLERS = ("integrator", "nominal LQG", "robust LQG")


def bench_case(fs=500.0):
    """A slow component, a permanent 48 Hz line and low noise (the seed's bench)."""
    V = lq.DisturbanceModel.vibration
    model = V(0.5, 0.7, 20.0, fs=fs) + V(48.0, 1e-4, 10.0, fs=fs)
    psd = lq.Psd.from_model(model, n_freqs=2**15 + 1)
    return model.simulate(int(60 * fs), seed=7)[:, 0], psd, 0.05


def controllers(d, psd, loop, nv, og_range, seed):
    """The integrator tuned at og = 1, and the nominal and robust LQG designed from POL."""
    half = d.size // 2
    first = lq.simulate(lq.integrator(0.3, fs=loop.fs), d[:half], loop, nv, seed=seed)
    pol = lq.Telemetry.from_simulation(first, loop).pol()
    gain = lq.best_integrator_gain(psd, loop, nv)
    return {"integrator": lq.integrator(gain, fs=loop.fs),
            "nominal LQG": lq.design(pol, fs=loop.fs, delay=loop.delay).controller,
            "robust LQG": lq.design(pol, fs=loop.fs, delay=loop.delay,
                                    og_range=og_range).controller}


def run(quick=False):
    """Rows (case, controller, og, rms, stable) of every case."""
    warnings.simplefilter("ignore")
    rows = []
    cases = lq.scenarios.MICADO_CASES[-1:] if quick else lq.scenarios.MICADO_CASES
    for case in cases:
        sc = lq.scenarios.micado(case, duration=60.0, seed=1)
        psd, nv = sc.total_psd().mode(0), float(sc.noise_var[0])
        ctrls = controllers(sc.d[:, 0], psd, sc.loop, nv, (MICADO_OGS[0], MICADO_OGS[-1]), 2)
        rows += _score(case, ctrls, psd, sc.loop, nv, MICADO_OGS)
    if not quick:
        d, psd, nv = bench_case()
        loop = lq.Loop(500.0, delay=2)
        ctrls = controllers(d, psd, loop, nv, (BENCH_OGS[0], BENCH_OGS[-1]), 3)
        rows += _score("bench 48 Hz", ctrls, psd, loop, nv, BENCH_OGS)
    return rows


def _score(case, ctrls, psd, loop, nv, ogs):
    out = []
    for name, c in ctrls.items():
        sweep = lq.analysis.og_sweep(c, psd, loop, nv, ogs)
        for og, var, ok in zip(sweep.og, sweep.variance[:, 0], sweep.stable, strict=True):
            out.append((case, name, float(og), float(np.sqrt(var)) if ok else np.inf, bool(ok)))
    return out


def figure(rows) -> Figure:
    cases = list(dict.fromkeys(r[0] for r in rows))
    fig = Figure(figsize=(5 * len(cases), 4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(cases)))
    for ax, case in zip(axes, cases, strict=True):
        ogs = sorted({r[2] for r in rows if r[0] == case})
        x = np.arange(len(ogs))
        for j, name in enumerate(CONTROLLERS):
            rms = [next(r[3] for r in rows if r[:3] == (case, name, og)) for og in ogs]
            finite = np.isfinite(rms)
            pos = x + (j - 1) * 0.27
            ax.bar(pos[finite], np.asarray(rms)[finite], width=0.27, label=name)
            top = np.nanmax(np.where(np.isfinite(rms), rms, np.nan)) if np.any(finite) else 1
            ax.plot(pos[~finite], np.full((~finite).sum(), top), "kx")
        ax.set_xticks(x, [f"{og:g}" for og in ogs])
        ax.set_yscale("log")
        ax.set_xlabel("true optical-gain mismatch")
        ax.set_ylabel("residual rms (mas)")
        ax.set_title(case)
    axes[0].legend(title="x: unstable")
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=".", help="folder for the CSV and the PNG")
    parser.add_argument("--quick", action="store_true", help="one MICADO case only")
    args = parser.parse_args(argv)
    rows = run(args.quick)
    os.makedirs(args.output, exist_ok=True)
    path = os.path.join(args.output, "og_mismatch.csv")
    save_csv(rows, path, header=["case", "controller", "og", "rms_mas", "stable"])
    save_figure(figure(rows), os.path.join(args.output, "og_mismatch.png"), dpi=110)
    for case in dict.fromkeys(r[0] for r in rows):
        print(case)
        for name in CONTROLLERS:
            vals = "  ".join(f"{r[2]:g}: {'unstable' if not r[4] else f'{r[3]:.3g}'}"
                             for r in rows if r[:2] == (case, name))
            print(f"  {name:12s} {vals}")
    print(f"wrote {path} and og_mismatch.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
