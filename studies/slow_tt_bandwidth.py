"""Slow tip-tilt mirror bandwidth from a simulated sine test, against the truth.

Usage: ``python studies/slow_tt_bandwidth.py [--output DIR] [--bandwidth HZ] [--quick]``. A
first-order slow mirror (default 10 Hz, the seed's bench finding) is sine-tested at 15
frequencies from 0.5 to 60 Hz (500 Hz camera, amplitude 10 mas, 20 periods each) with 2 %
centroid noise, a slow drift of 10 % of the amplitude, 1 % outliers and a fifth of the
frequencies lost (no circle). ``identify.sine_test`` fits the circles, ``SineTest.fit``
the first- and second-order models. Then the LQG with the split at 10 Hz on the MICADO
atm+windshake+vibrations case (tip), the compensated split using the fitted model:
residual and each mirror's stroke, with and without the split. Writes
``slow_tt_bandwidth.csv`` (frequency, diameter, gain, its standard error, true gain,
reason), ``slow_tt_split.csv`` and ``slow_tt_bandwidth.png`` to DIR (default: here).
``--quick``: a shorter MICADO run and a small search (the sine test is unchanged).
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
from lqgdesign.report import save_csv, save_figure

FS = 500.0
FREQS = np.geomspace(0.5, 60.0, 15)
LOST = (2, 6, 10)
AMPLITUDE = 10.0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=".", help="folder for the CSV files and the PNG")
    parser.add_argument("--bandwidth", type=float, default=10.0, help="true bandwidth, Hz")
    parser.add_argument("--quick", action="store_true", help="short MICADO run, small search")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    truth = lq.Actuator(args.bandwidth)
    data = lq.identify.simulate_sine_test(truth, FREQS, fs=FS, amplitude=AMPLITUDE,
                                          noise=0.02, drift=0.1, outliers=0.01, lost=LOST,
                                          seed=0)
    st = lq.identify.sine_test(FREQS, data, fs=FS, amplitude=AMPLITUDE)
    first, second = st.fit(model="first-order"), st.fit(model="second-order")
    true_gain = np.abs(truth.response(FREQS, fs=FS))
    print(f"true bandwidth {truth.bandwidth:g} Hz; fitted first order {first.bandwidth:.3f} Hz "
          f"({first.bandwidth / truth.bandwidth - 1:+.2%}), second order "
          f"{second.bandwidth:.3f} Hz (damping {second.damping:.3f})")
    for f, r in zip(FREQS, st.reason, strict=True):
        if r:
            print(f"  {f:6.2f} Hz: no circle ({r})")
    os.makedirs(args.output, exist_ok=True)
    save_csv(zip(FREQS, st.diameter, st.gain, st.gain_std, true_gain, st.reason, strict=True),
             os.path.join(args.output, "slow_tt_bandwidth.csv"),
             header=["freq_hz", "diameter_mas", "gain", "gain_std", "true_gain", "reason"])
    rows = micado_split_rows(truth, (10.0,), model=first, quick=args.quick)
    print(f"MICADO atm+windshake+vibrations, tip, slow mirror {truth.bandwidth:g} Hz "
          f"(compensation model: the fitted {first.bandwidth:.2f} Hz), ideal fast mirror:")
    print_rows(rows)
    save_csv(rows, os.path.join(args.output, "slow_tt_split.csv"), header=HEADER)
    save_figure(figure(st, truth, first, second),
                os.path.join(args.output, "slow_tt_bandwidth.png"), dpi=110)
    print(f"wrote slow_tt_bandwidth.csv, slow_tt_split.csv and slow_tt_bandwidth.png to "
          f"{args.output}")
    return 0


def figure(st, truth, first, second) -> Figure:
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.add_subplot()
    f = np.geomspace(FREQS[0], FREQS[-1], 400)
    ok = st.usable
    ax.errorbar(st.freqs[ok], st.gain[ok], yerr=2 * st.gain_std[ok], fmt="o", ms=4,
                label="sine test (2 sigma)")
    ax.plot(st.freqs[~ok], np.full((~ok).sum(), 1.0), "x", color="C3", label="no circle")
    ax.plot(f, np.abs(truth.response(f, fs=FS)), "k--", label=f"true, {truth.bandwidth:g} Hz")
    ax.plot(f, np.abs(first.response(f, fs=FS)), label=f"first order, {first.bandwidth:.2f} Hz")
    ax.plot(f, np.abs(second.response(f, fs=FS)),
            label=f"second order, {second.bandwidth:.2f} Hz, zeta {second.damping:.2f}")
    ax.axhline(1 / np.sqrt(2), color="0.6", lw=0.8)
    ax.set(xscale="log", yscale="log", xlabel="frequency (Hz)", ylabel="|G| = diameter / (2 A)",
           title="Slow tip-tilt mirror: sine test and fitted models")
    ax.legend(fontsize=8)
    return fig


if __name__ == "__main__":
    sys.exit(main())
