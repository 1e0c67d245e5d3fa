"""The LQG with the M4/M5 split on the MICADO atm+windshake+vibrations case (shared by the
split studies): residual, and each mirror's stroke rms and peak, with and without the split.
"""

from __future__ import annotations

import numpy as np

import lqgdesign as lq
from lqgdesign.controllers import split_filter, with_split

#: header of :func:`micado_split_rows`
HEADER = ["controller", "residual_rms_mas", "slow_rms_mas", "slow_peak_mas", "fast_rms_mas",
          "fast_peak_mas"]


def micado_split_rows(slow, cutoffs, *, model=None, seed=0, quick=False):
    """Rows of :data:`HEADER`: the unsplit LQG, then the plain and compensated split at each
    cut-off (Hz). ``slow`` is the true slow mirror, ``model`` the one the compensated split
    assumes (default ``slow``: an exact model).

    The LQG is ``design()``'s from 30 s of POL of an integrator loop; rms values are exact
    (on the scenario's PSD), peaks from 60 s of simulation after a 2 s warm-up. The fast
    mirror is ideal; ``slow`` is the slow one. Unsplit, the fast mirror does everything.
    ``quick``: 10 s of POL, 20 s of simulation and a small search (for the test suite).
    """
    pol_s, sim_s = (10.0, 20.0) if quick else (30.0, 60.0)
    sc = lq.scenarios.micado("atm+windshake+vibrations", duration=pol_s + sim_s, seed=seed)
    loop, fs, nv = sc.loop, sc.fs, float(sc.noise_var[0])
    d = sc.d[:, 0]
    n_pol = int(pol_s * fs)
    options = {"orders": (8, 16), "fudges": (1.0, 10.0)} if quick else {}
    first = lq.simulate(lq.integrator(0.3, fs=fs), d[:n_pol], loop, nv, seed=seed + 1)
    des = lq.design(lq.Telemetry.from_simulation(first, loop).pol(), fs=fs, delay=loop.delay,
                    fine=False, **options)
    ctrl, psd, ideal = des.controller, sc.total_psd().mode(0), lq.Actuator.ideal()
    rest, warm = d[n_pol:], int(2 * fs)
    one = lq.simulate(ctrl, rest, loop, nv, seed=seed + 2)
    rows = [("LQG, unsplit", np.sqrt(lq.residual_variance(ctrl, psd, loop, nv)[0]), 0.0, 0.0,
             np.sqrt(lq.analysis.command_variance(ctrl, psd, loop, nv)[0]),
             np.max(np.abs(one.command[warm:])))]
    splits = [(f"LQG, {kind}split at {fc:g} Hz",
               with_split(ctrl, split_filter(fc, fs=fs), compensate=comp))
              for fc in cutoffs for kind, comp in (("", None), ("compensated ", model or slow))]
    for name, sp in splits:
        exact = lq.analysis.split_analysis(sp, psd, loop, nv, slow=slow, fast=ideal)
        run = lq.simulate_split(sp, rest, loop, nv, slow=slow, fast=ideal, seed=seed + 2)
        peak = np.max(np.abs(run.position[warm:]), axis=0)
        rows.append((name, np.sqrt(exact.residual_variance[0]), exact.stroke_rms[0, 0],
                     peak[0], exact.stroke_rms[0, 1], peak[1]))
    return rows


def print_rows(rows):
    """The rows of :func:`micado_split_rows` as a table."""
    print(f"{'(mas)':>38} " + " ".join(f"{h[:-4]:>14}" for h in HEADER[1:]))
    for name, *vals in rows:
        print(f"{name:>38} " + " ".join(f"{x:14.3f}" for x in vals))
