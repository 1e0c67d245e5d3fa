"""The seed's split cut-off figure: residual on sinusoidal tip-tilt, integrator with and
without the M4/M5 split.

Usage: ``python studies/split_cutoff.py [--output DIR] [--quick]``. The slow mirror is first
order at
10 Hz; the compensated split uses the model that a simulated sine test of it finds (as in
``slow_tt_bandwidth.py``); the fast mirror is ideal. For sinusoidal tip-tilt of 1 mas
amplitude at 0.5 to 60 Hz (500 Hz loop, delay 2, no noise), the residual rms of the
integrator (gain 0.5) without split, with the plain split at 10 and 30 Hz cut-off, and with
the compensated split at both: simulated over 20 s (the last 10 s), and checked against the
exact steady state ``|E(f)| / sqrt(2)``. Then the LQG with the split at 10 and 30 Hz on the
MICADO atm+windshake+vibrations case: residual and stroke rms and peak per mirror. Writes
``split_cutoff.csv``, ``split_cutoff_micado.csv`` and ``split_cutoff.png``. ``--quick``: a
shorter MICADO run and a small search (the sinusoid runs are unchanged).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np
from matplotlib.figure import Figure
from split_common import HEADER, micado_split_rows, print_rows

import lqgdesign as lq
from lqgdesign.controllers import split_filter, with_split
from lqgdesign.report import save_csv, save_figure

FS = 500.0
LOOP = lq.Loop(FS, delay=2)
GAIN = 0.5
FREQS = np.geomspace(0.5, 60.0, 25)
CUTOFFS = (10.0, 30.0)


def sine_test_mirror():
    """The slow mirror as a sine test finds it (true: first order, 10 Hz)."""
    freqs = np.geomspace(0.5, 60.0, 15)
    data = lq.identify.simulate_sine_test(lq.Actuator(10.0), freqs, fs=FS, amplitude=10.0,
                                          noise=0.02, drift=0.1, lost=(2, 6, 10), seed=0)
    return lq.identify.sine_test(freqs, data, fs=FS, amplitude=10.0).fit(model="first-order")


def loops(model):
    """(name, controller) of the compared loops; ``model`` is the compensation's."""
    integ = lq.integrator(GAIN, fs=FS)
    out = [("integrator", integ)]
    for fc in CUTOFFS:
        out.append((f"split {fc:g} Hz", with_split(integ, split_filter(fc, fs=FS))))
        out.append((f"compensated split {fc:g} Hz",
                    with_split(integ, split_filter(fc, fs=FS), compensate=model)))
    return out


def residuals(slow, model):
    """Rows (loop, frequency, simulated rms, exact rms, stable) with the true ``slow``
    mirror and the compensation ``model``."""
    ideal, n, keep = lq.Actuator.ideal(), int(20 * FS), int(10 * FS)
    rows = []
    for name, ctrl in loops(model):
        corr = ctrl if ctrl.noutputs == 1 else lq.analysis.split_correction(ctrl, slow=slow,
                                                                            fast=ideal)
        stable = lq.analysis.is_stable(corr, LOOP)
        E = lq.analysis.rejection(corr, LOOP, FREQS)
        for f, e in zip(FREQS, E, strict=True):
            d = np.sin(2 * np.pi * f * np.arange(n) / FS)
            if not stable:
                rows.append((name, f, np.inf, np.inf, False))
                continue
            if ctrl.noutputs == 1:
                r = lq.simulate(ctrl, d, LOOP).residual
            else:
                r = lq.simulate_split(ctrl, d, LOOP, 0.0, slow=slow, fast=ideal).residual
            rows.append((name, f, float(np.sqrt(np.mean(r[-keep:] ** 2))),
                         float(abs(e) / np.sqrt(2)), True))
    return rows


def figure(rows, slow, model) -> Figure:
    fig = Figure(figsize=(7.5, 4.5))
    ax = fig.add_subplot()
    for i, name in enumerate(dict.fromkeys(r[0] for r in rows)):
        pts = [r for r in rows if r[0] == name]
        if not pts[0][4]:
            ax.plot([], [], " ", label=f"{name}: unstable")
            continue
        style = "--" if name.startswith("compensated") else "-"
        ax.plot([r[1] for r in pts], [r[2] for r in pts], style, marker="o", ms=3,
                color=f"C{i}", label=name)
    ax.set(xscale="log", yscale="log", xlabel="tip-tilt frequency (Hz)",
           ylabel="residual rms / disturbance amplitude",
           title=f"Integrator (gain {GAIN:g}) with the split; slow mirror "
                 f"{slow.bandwidth:g} Hz (sine test: {model.bandwidth:.2f} Hz)")
    ax.legend(fontsize=8)
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=".", help="folder for the CSV files and the PNG")
    parser.add_argument("--quick", action="store_true", help="short MICADO run, small search")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    slow, model = lq.Actuator(10.0), sine_test_mirror()
    rows = residuals(slow, model)
    worst = max(abs(r[2] / r[3] - 1) for r in rows if r[4])
    print(f"slow mirror {slow.bandwidth:g} Hz, from the sine test: {model.bandwidth:.3f} Hz; "
          f"simulated against exact residual: largest relative difference {worst:.1e}")
    names = list(dict.fromkeys(r[0] for r in rows))
    show = [0.5, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0]
    idx = [int(np.argmin(abs(FREQS - f))) for f in show]
    print(f"{'residual rms / amplitude at':>30} " + " ".join(f"{FREQS[i]:7.2f}" for i in idx))
    for name in names:
        pts = [r for r in rows if r[0] == name]
        print(f"{name:>30} " + " ".join(f"{pts[i][2]:7.3f}" for i in idx))
    os.makedirs(args.output, exist_ok=True)
    save_csv(rows, os.path.join(args.output, "split_cutoff.csv"),
                       header=["loop", "freq_hz", "residual_rms_sim", "residual_rms_exact",
                               "stable"])
    micado = micado_split_rows(slow, CUTOFFS, model=model, quick=args.quick)
    print("MICADO atm+windshake+vibrations, tip, LQG, ideal fast mirror:")
    print_rows(micado)
    save_csv(micado, os.path.join(args.output, "split_cutoff_micado.csv"),
                       header=HEADER)
    save_figure(figure(rows, slow, model), os.path.join(args.output, "split_cutoff.png"),
                          dpi=110)
    print(f"wrote split_cutoff.csv, split_cutoff_micado.csv and split_cutoff.png to "
          f"{args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
