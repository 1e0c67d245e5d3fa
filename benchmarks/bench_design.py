"""Benchmark of lqgdesign.tune.design: time of the default search and quality of the result.

For synthetic POL records of 15 000 samples at 500 Hz (windshake-like plateau plus
three vibrations of damping <= 0.005 plus white noise), it runs the full default
``design()`` (noise variance estimated) and prints, side by side: wall time, chosen
order and fudge, the true residual variance of the designed controller on the true
model, the minimum-variance bound, their ratio, and the largest error of the
identified vibration frequencies. Also times ``identify.refine`` on an order-20
model and 15 000 samples.

Run: ``python benchmarks/bench_design.py`` (add ``--quick`` for the first case only).
"""

from __future__ import annotations

import importlib
import sys
import time

import numpy as np

import lqgdesign as lq
from lqgdesign.tune import design

FS = 500.0
N = 15_000
NOISE = 0.5
CASES = [(20.0, 60.0, 150.0), (13.0, 47.0, 110.0), (31.0, 85.0, 203.0), (8.0, 37.0, 122.0)]


def true_model(freqs):
    model = lq.DisturbanceModel.vibration(0.5, 0.8, 10.0, FS)
    for f, zeta, rms in zip(freqs, (0.005, 0.003, 0.002), (3.0, 2.0, 1.0), strict=True):
        model = model + lq.DisturbanceModel.vibration(f, zeta, rms, FS)
    return model


def pol_record(model, seed):
    gen = np.random.default_rng(seed)
    return model.simulate(N, seed=gen)[:, 0] + np.sqrt(NOISE) * gen.standard_normal(N)


def freq_error(model, freqs):
    ang = np.abs(np.angle(np.linalg.eigvals(model.A))) * FS / (2 * np.pi)
    return max(float(np.min(np.abs(ang - f))) for f in freqs)


def main(quick=False):
    loop = lq.Loop(FS, 2)
    print(f"design(): {N} samples at {FS:g} Hz, default search, noise_var estimated")
    print(f"{'case':>22} {'time s':>7} {'order':>5} {'states':>6} {'fudge':>8} "
          f"{'true var':>9} {'bound':>9} {'ratio':>7} {'df Hz':>7} {'nv est':>7}")
    for i, freqs in enumerate(CASES[:1] if quick else CASES):
        true = true_model(freqs)
        pol = pol_record(true, 100 + i)
        t0 = time.perf_counter()
        d = design(pol, fs=FS, delay=2)
        dt = time.perf_counter() - t0
        got = lq.residual_variance(d.controller, true, loop, NOISE)[0]
        bound = lq.minimum_variance(true, loop, NOISE)[0]
        print(f"{str(freqs):>22} {dt:7.1f} {d.order:5d} {d.model.order:6d} {d.fudge:8.3g} "
              f"{got:9.4g} {bound:9.4g} {got / bound:7.4f} {freq_error(d.model, freqs):7.4f} "
              f"{d.noise_var[0]:7.4f}")
    refine_mod = importlib.import_module("lqgdesign.identify.refine")
    from lqgdesign.identify import ar
    true = true_model(CASES[0])
    pol = pol_record(true, 7)
    start = ar(pol[: int(0.75 * N)], 20, FS)
    for steps in (1, 2):
        t0 = time.perf_counter()
        res = refine_mod.refine(start, pol, steps=steps, return_info=True)
        dt = time.perf_counter() - t0
        print(f"refine (AR(20) start, {N} samples, steps={steps}): {dt:.1f} s,"
              f" {res.n_iter} iterations, validation cost {res.start_error:.5g} -> "
              f"{res.final_error:.5g}, accepted {res.accepted}")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
