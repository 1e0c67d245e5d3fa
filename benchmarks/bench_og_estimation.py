"""OG estimation from closed-loop telemetry with a sine probe, against its Cramer-Rao bound.

Run: ``python benchmarks/bench_og_estimation.py [--seeds 20]``. On the MICADO
atm+windshake+vibrations case (tip axis, 500 Hz, delay 2, magnitude 13.25), two loops
designed at og = 1: the best integrator (gain optimised on the true PSD) and the LQG
that ``design()`` makes from the POL of a first integrator run; and, since that nominal
LQG is unstable at og 1.4 and 2, the robust LQG that ``design(..., og_range=(0.5, 2))``
makes from the same telemetry (designed without knowing the true og either). For each loop,
``design_probe`` picks the cheapest sine giving 3 % from 30 s at og = 1; then for true og
in {0.5, 0.7, 1.4, 2} and each seed, 30 s of closed loop with that probe, and
``identify.optical_gain`` on the telemetry. Printed side by side: the bias of the mean
estimate, the spread of the estimates over the Cramer-Rao bound (``analysis.og_crb``),
the reported standard error over the bound, and the probe's cost. Targets of the issue:
bias within 1 %, spread within 1.25 x the bound; the spread of a standard deviation
estimated from 20 seeds is itself about 16 %.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import lqgdesign as lq

OGS = (0.5, 0.7, 1.4, 2.0)
DURATION = 30.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    t0 = time.perf_counter()
    first = lq.scenarios.micado("atm+windshake+vibrations", duration=2 * DURATION, seed=0)
    loop, fs, nv = first.loop, first.fs, float(first.noise_var[0])
    psd = first.total_psd().mode(0)
    n = int(DURATION * fs)
    integ = lq.integrator(lq.best_integrator_gain(psd, loop, nv), fs=fs)
    run = lq.simulate(lq.integrator(0.3, fs=fs), first.d[:, 0], loop, nv, seed=1)
    pol = lq.Telemetry.from_simulation(run, loop).pol()
    des = lq.design(pol, fs=fs, delay=2, fine=False)
    rob = lq.design(pol, fs=fs, delay=2, fine=False, og_range=(0.5, 2.0))
    scenarios = [lq.scenarios.micado("atm+windshake+vibrations", duration=DURATION, seed=s + 1)
                 for s in range(args.seeds)]
    print(f"MICADO atm+windshake+vibrations, tip, {DURATION:g} s per estimate, "
          f"{args.seeds} seeds, noise variance {nv:.3g} mas^2")
    gain = float(integ.D[0, 0])
    print(f"best integrator gain {gain:.3g}: the 42 mas of vibrations dominate its residual "
          "(so any probe costs it ~0 %); the LQG of design() (noise variance estimated at "
          f"{des.noise_var[0]:.3g}) is stable for og in ({des.stable_range[0]:.3g}, "
          f"{des.stable_range[1]:.3g}); the robust LQG (same telemetry, og_range (0.5, 2)) for "
          f"og in ({rob.stable_range[0]:.3g}, {rob.stable_range[1]:.3g})")
    print(f"{'loop':>10} {'probe Hz':>8} {'amp mas':>8} {'cost':>7} {'og':>5} {'bias %':>7} "
          f"{'spread/CRB':>10} {'reported/CRB':>12} {'CRB/og %':>8}")
    for name, ctrl in (("integrator", integ), ("LQG", des.controller),
                       ("robust LQG", rob.controller)):
        pd = lq.tune.design_probe(ctrl, psd, loop, nv, n_steps=n, precision=0.03)
        p = pd.probe
        head = f"{name:>10} {p.freq:8.1f} {p.amplitude[0]:8.3f} {pd.cost[0]:7.2%}"
        for og in OGS:
            at = loop.with_og(og)
            if not lq.analysis.is_stable(ctrl, at):
                print(f"{head} {og:5.2g}  unstable at this og (no estimate)")
                continue
            crb = lq.analysis.og_crb(ctrl, psd, at, nv, p, n_steps=n)[0]
            est, std = [], []
            for k, sc in enumerate(scenarios):
                r = lq.simulate(ctrl, sc.d[:, 0], at, nv, seed=100 + k, probe=p)
                e = lq.identify.optical_gain(lq.Telemetry.from_simulation(r, at), p)
                est.append(e.og[0])
                std.append(e.std[0])
            est = np.array(est)
            print(f"{head} {og:5.2g} {100 * (est.mean() / og - 1):7.2f} "
                  f"{est.std(ddof=1) / crb:10.3f} {np.mean(std) / crb:12.3f} "
                  f"{100 * crb / og:8.2f}")
    print(f"{time.perf_counter() - t0:.0f} s in all")


if __name__ == "__main__":
    main()
