"""The M4/M5 split against its targets, printed side by side in one run.

Run: ``python benchmarks/bench_split.py``. Parts:

1. Composition: ``with_split`` against ``control.series``/``control.parallel`` and
   ``split_rtc_form`` against the same, for an integrator, an LQG, a robust LQG and a
   two-mode LQG; largest relative difference in frequency response and in time (target
   1e-10).
2. Filter: DC gain and the gain at the cut-off, for cut-offs 1 to 100 Hz (target 0.5 %).
3. MICADO atm+windshake (tip, 500 Hz, delay 2), LQG of ``design()`` from the POL of an
   integrator run: residual of the plain and the compensated split over the unsplit loop,
   for first-order slow mirrors of 5, 10 and 20 Hz and cut-offs 1 to 50 Hz (ideal fast
   mirror; target for the compensated split: at most 1.01); the compensated split with a
   slow-mirror model 30 % off in bandwidth; and the fast mirror's stroke rms with a 10 Hz
   cut-off against the unsplit loop's (target: at least 10 x lower).
4. Sine test: fitted bandwidth of 5, 10 and 20 Hz first-order mirrors from simulated tests
   with 2 % centroid noise, a drift of 10 % of the amplitude, 1 % outliers and a fifth of
   the frequencies lost, 10 seeds each (target: within 5 %).
"""

from __future__ import annotations

import time
import warnings

import control
import numpy as np

import lqgdesign as lq
from lqgdesign._linsim import lsim
from lqgdesign.controllers import split_filter, split_rtc_form, to_rtc_form, with_split

FS = 500.0
LOOP = lq.Loop(FS, delay=2)
IDEAL = lq.Actuator.ideal()


def composition():
    model = (lq.DisturbanceModel.vibration(1.0, 0.5, 30.0, fs=FS)
             + lq.DisturbanceModel.vibration(40.0, 0.01, 3.0, fs=FS))
    ctrls = {
        "integrator": lq.integrator(0.4, fs=FS),
        "LQG": lq.lqg(model, LOOP, 1.0),
        "robust LQG": lq.tune.robust_lqg(model, LOOP, 1.0, (0.5, 2.0)).controller,
        "LQG, 2 modes": lq.lqg(lq.DisturbanceModel.stack([model, model]), LOOP, 1.0),
    }
    split = split_filter(10.0, fs=FS)
    freqs = np.geomspace(0.01, 249.0, 200)
    z = np.exp(2j * np.pi * freqs / FS)
    print("1. composition, 10 Hz cut-off: largest relative difference to the series "
          "connection (target 1e-10)")
    print(f"{'controller':>14} {'with_split f':>12} {'with_split t':>12} {'rtc form t':>10}")
    for name, ctrl in ctrls.items():
        m = ctrl.ninputs
        F = control.ss(split.lowpass.A, split.lowpass.B, split.lowpass.C, split.lowpass.D,
                       1 / FS)
        slow = control.series(ctrl, control.append(*[F] * m))
        fast = control.parallel(ctrl, -slow)
        got = with_split(ctrl, split)
        H = np.asarray(got(z)).reshape(2 * m, m, -1)
        R = np.concatenate([np.asarray(s(z)).reshape(m, m, -1) for s in (slow, fast)])
        order = np.r_[np.arange(0, 2 * m, 2), np.arange(1, 2 * m, 2)]
        df = np.max(np.abs(H[order] - R)) / np.max(np.abs(R))
        y = np.random.default_rng(0).standard_normal((2000, m))
        want = np.hstack([lsim(s.A, s.B, s.C, s.D, y) for s in (slow, fast)])
        out = lsim(got.A, got.B, got.C, got.D, y)[:, order]
        dt = np.max(np.abs(out - want)) / np.max(np.abs(want))
        A3, B3, C3 = split_rtc_form(*to_rtc_form(ctrl), split)
        s, rtc = np.zeros(A3.shape[0]), np.empty_like(out)
        for k in range(y.shape[0]):
            s = A3 @ s + B3 @ y[k]
            rtc[k] = C3 @ s
        dr = np.max(np.abs(rtc[:, order] - want)) / np.max(np.abs(want))
        print(f"{name:>14} {df:12.1e} {dt:12.1e} {dr:10.1e}")


def filters():
    print("\n2. split filter (damping 1/sqrt(2)) at 500 Hz: DC gain and gain at the cut-off "
          "(target: 1 and 0.7071 to 0.5 %)")
    print(f"{'cutoff Hz':>9} {'DC gain':>12} {'|F(fc)|':>10} {'alpha0':>10}")
    for fc in (1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 50.0, 100.0):
        f = split_filter(fc, fs=FS)
        at_fc = abs(f.lowpass(np.exp(2j * np.pi * fc / FS)))
        print(f"{fc:9g} {abs(f.lowpass(1.0)):12.9f} {at_fc:10.7f} {f.alpha[0]:10.4g}")


def micado_split():
    first = lq.scenarios.micado("atm+windshake", duration=60.0, seed=0)
    nv = float(first.noise_var[0])
    run = lq.simulate(lq.integrator(0.3, fs=FS), first.d[:, 0], LOOP, nv, seed=1)
    des = lq.design(lq.Telemetry.from_simulation(run, LOOP).pol(), fs=FS, delay=2, fine=False)
    ctrl, psd = des.controller, first.total_psd().mode(0)
    unsplit = lq.residual_variance(ctrl, psd, LOOP, nv)[0]
    stroke0 = np.sqrt(lq.analysis.command_variance(ctrl, psd, LOOP, nv)[0])
    print(f"\n3. MICADO atm+windshake, tip, LQG of design() (order {des.order}); unsplit "
          f"residual {np.sqrt(unsplit):.3f} mas rms, command (stroke) {stroke0:.2f} mas rms")
    cutoffs = (1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 50.0)
    print("residual variance over the unsplit loop's (ideal fast mirror); plain / compensated "
          "(target for compensated <= 1.01)")
    print(f"{'slow bw Hz':>10} " + " ".join(f"{c:>13g}" for c in cutoffs))
    worst = 1.0
    for bw in (5.0, 10.0, 20.0):
        mirror = lq.Actuator(bw)
        cells = []
        for fc in cutoffs:
            sp = split_filter(fc, fs=FS)
            plain = lq.analysis.split_analysis(with_split(ctrl, sp), psd, LOOP, nv,
                                               slow=mirror, fast=IDEAL)
            comp = lq.analysis.split_analysis(with_split(ctrl, sp, compensate=mirror), psd,
                                              LOOP, nv, slow=mirror, fast=IDEAL)
            p, c = plain.residual_variance[0] / unsplit, comp.residual_variance[0] / unsplit
            worst = max(worst, c)
            cells.append(f"{p:6.3f}/{c:6.4f}")
        print(f"{bw:10g} " + " ".join(f"{x:>13}" for x in cells))
    print(f"worst compensated ratio {worst:.6f}")
    print("compensated split with a wrong slow-mirror model (true 10 Hz): residual over "
          "unsplit")
    print(f"{'model bw Hz':>11} " + " ".join(f"{c:>7g}" for c in cutoffs))
    for bw in (7.0, 13.0):
        row = [lq.analysis.split_analysis(
            with_split(ctrl, split_filter(fc, fs=FS), compensate=lq.Actuator(bw)), psd, LOOP,
            nv, slow=lq.Actuator(10.0), fast=IDEAL).residual_variance[0] / unsplit
            for fc in cutoffs]
        print(f"{bw:11g} " + " ".join(f"{x:7.4f}" for x in row))
    one = lq.simulate(ctrl, first.d[:, 0], LOOP, nv, seed=2)
    warm = int(2 * FS)                      # peaks after the start-up transient
    print(f"10 Hz cut-off, 10 Hz slow mirror (target: fast stroke rms >= 10 x below the "
          f"unsplit {stroke0:.2f} mas; simulated 60 s, peaks after {warm} frames):")
    print(f"{'split':>12} {'fast rms':>8} {'ratio':>6} {'slow rms':>8} {'sim fast rms':>12} "
          f"{'fast peak':>9} {'slow peak':>9}")
    for kind, comp in (("plain", None), ("compensated", lq.Actuator(10.0))):
        sp = with_split(ctrl, split_filter(10.0, fs=FS), compensate=comp)
        out = lq.analysis.split_analysis(sp, psd, LOOP, nv, slow=lq.Actuator(10.0), fast=IDEAL)
        sim = lq.simulate_split(sp, first.d[:, 0], LOOP, nv, slow=lq.Actuator(10.0),
                                fast=IDEAL, seed=2)
        peak = np.max(np.abs(sim.position[warm:]), axis=0)
        print(f"{kind:>12} {out.stroke_rms[0, 1]:8.3f} {stroke0 / out.stroke_rms[0, 1]:6.1f} "
              f"{out.stroke_rms[0, 0]:8.2f} {sim.stroke_rms()[0, 1]:12.3f} {peak[1]:9.3f} "
              f"{peak[0]:9.2f}")
    print(f"{'unsplit':>12} {stroke0:8.3f} {1.0:6.1f} {0.0:8.2f} {np.std(one.command):12.3f} "
          f"{np.max(np.abs(one.command[warm:])):9.3f} {0.0:9.2f}")


def sine_tests():
    freqs = np.geomspace(0.5, 60.0, 15)
    lost = [2, 6, 10]
    print("\n4. sine test, 15 frequencies 0.5 to 60 Hz, 3 lost; 2 % noise, drift 10 %, 1 % "
          "outliers; 10 seeds (target: bandwidth within 5 %)")
    print(f"{'true Hz':>7} {'mean fit Hz':>11} {'worst error':>11} {'time s':>6}")
    for bw in (5.0, 10.0, 20.0):
        t0 = time.perf_counter()
        fits = []
        for seed in range(10):
            data = lq.identify.simulate_sine_test(lq.Actuator(bw), freqs, fs=FS, amplitude=10.0,
                                                  noise=0.02, drift=0.1, outliers=0.01,
                                                  lost=lost, seed=seed)
            fits.append(lq.identify.sine_test(freqs, data, fs=FS, amplitude=10.0)
                        .fit(model="first-order").bandwidth)
        fits = np.array(fits)
        print(f"{bw:7g} {fits.mean():11.3f} {np.max(np.abs(fits / bw - 1)):11.2%} "
              f"{time.perf_counter() - t0:6.1f}")


def main():
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    composition()
    filters()
    micado_split()
    sine_tests()
    print(f"\n{time.perf_counter() - t0:.0f} s in all")


if __name__ == "__main__":
    main()
