"""Benchmark of lqgdesign.tune.design: quality and time of the default search, against the
previous version of the toolbox measured in the same run.

Cases: synthetic POL records of 15 000 samples.
* At 500 Hz (noise variance 0.5): a windshake-like plateau or an AR(1), plus three
  vibrations of damping <= 0.005 ("wide", "narrow", "sharp" sets).
* At 1 kHz (noise variance 4 mas^2): "dense" sets, a broad component at 0.5 Hz plus
  five lines drawn in 5 to 50 Hz (damping 0.002 to 0.01, 4 to 6 mas each).

For each case and each method (subspace, AR) it runs the default ``design()`` (noise
variance estimated) and prints: the true residual variance of the designed controller on the
true model over the minimum-variance bound, order, horizon, fudge, time, and the same ratio
for the previous version of the toolbox (``--previous REV``, default the commit before the
replay score, run in a subprocess on a ``git archive`` of REV; the same cases and seeds),
and the speed-up (the previous version's CPU time over this one's; CPU time, which is the
wall time of a quiet machine with one BLAS thread, is less disturbed by other work on a
shared machine). ``--previous 628e31c`` compares with the version before issue 17 (target of
the issue: speed-up >= 3 at ratio <= 1.03). ``--n`` sets the record length (the supervisor's
windows: 2500 to 5000 samples). Then it times ``identify.refine`` on order-20 AR and
subspace models. The target of design() v2: ratio <= 1.03 on every case at order <= 64, each
design under 60 s. On the 1 kHz cases it also prints what any AR model can reach: the AR(p)
of the exact POL autocovariance (no estimation error) with its noise removed and the best
fudge; at p = 64 it stays about 1.5 x the bound (docs/equations.md, "AR models at high frame
rates").

Run: ``python benchmarks/bench_design.py [--quick] [--previous REV | --no-previous] [--n N]
[--methods subspace ar]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy.linalg as sla

if "--lib" in sys.argv:          # run against another copy of the toolbox (the previous version)
    sys.path.insert(0, sys.argv[sys.argv.index("--lib") + 1])

import lqgdesign as lq  # noqa: E402
from lqgdesign.identify import ar, refine, subspace  # noqa: E402

#: the version before design() v2 (Welch-PSD score, default horizon only)
PREVIOUS = "94d8b83"
N = 15_000
# (name, fs, noise variance, low-frequency part, vibrations (freq Hz, damping, rms)); "wide"
# peaks have half-power bandwidths 2 zeta f of 0.2 to 0.8 Hz, "narrow" ones at most 0.2 Hz and
# "sharp" ones about 0.04 Hz (the narrow and sharp sets are those of tests/test_design.py,
# with other seeds). Frequency estimates scatter by about sqrt(B / (4 pi T)), T = 21 s.
CASES = [
    ("wide 20/60/150", 500.0, 0.5, "plateau",
     [(20.0, 0.005, 3.0), (60.0, 0.003, 2.0), (150.0, 0.002, 1.0)]),
    ("wide 13/47/110", 500.0, 0.5, "plateau",
     [(13.0, 0.005, 3.0), (47.0, 0.003, 2.0), (110.0, 0.002, 1.0)]),
    ("wide 31/85/203", 500.0, 0.5, "plateau",
     [(31.0, 0.005, 3.0), (85.0, 0.003, 2.0), (203.0, 0.002, 1.0)]),
    ("wide 8/37/122", 500.0, 0.5, "plateau",
     [(8.0, 0.005, 3.0), (37.0, 0.003, 2.0), (122.0, 0.002, 1.0)]),
    ("narrow 20/55/140", 500.0, 0.5, "plateau",
     [(20.0, 0.005, 3.0), (55.0, 0.0018, 2.0), (140.0, 0.0007, 1.5)]),
    ("narrow 12/43/97", 500.0, 0.5, "plateau",
     [(12.0, 0.005, 3.0), (43.0, 0.002, 2.0), (97.0, 0.001, 1.5)]),
    ("narrow 27/71/183 ar1", 500.0, 0.5, "ar1",
     [(27.0, 0.0035, 3.0), (71.0, 0.0014, 2.0), (183.0, 0.0005, 1.5)]),
    ("sharp 20/55/140", 500.0, 0.5, "plateau",
     [(20.0, 0.001, 3.0), (55.0, 0.00036, 2.0), (140.0, 0.00014, 1.5)]),
    ("sharp 12/43/97", 500.0, 0.5, "plateau",
     [(12.0, 0.0017, 3.0), (43.0, 0.00046, 2.0), (97.0, 0.0002, 1.5)]),
    ("sharp 27/71/183 ar1", 500.0, 0.5, "ar1",
     [(27.0, 0.00074, 3.0), (71.0, 0.00028, 2.0), (183.0, 0.00011, 1.5)]),
]


def dense_lines(seed):
    """Five lines in 5 to 50 Hz, damping 0.002 to 0.01, 4 to 6 mas (1 kHz dense cases)."""
    rng = np.random.default_rng(seed)
    f = np.sort(rng.uniform(5.0, 50.0, 5))
    return [(float(x), float(rng.uniform(0.002, 0.01)), float(rng.uniform(4.0, 6.0)))
            for x in f]


CASES += [(f"dense 1 kHz #{k}", 1000.0, 4.0, "broad", dense_lines(k)) for k in range(3)]


def true_model(fs, kind, vibs):
    if kind == "plateau":
        model = lq.DisturbanceModel.vibration(0.5, 0.8, 10.0, fs=fs)
    elif kind == "broad":
        model = lq.DisturbanceModel.vibration(0.5, 0.7, 30.0, fs=fs)
    else:
        model = lq.DisturbanceModel.ar([0.995], 0.5, fs=fs)
    for f, zeta, rms in vibs:
        model = model + lq.DisturbanceModel.vibration(f, zeta, rms, fs=fs)
    return model


def pol_record(model, noise, seed):
    gen = np.random.default_rng(seed)
    return model.simulate(N, seed=gen)[:, 0] + np.sqrt(noise) * gen.standard_normal(N)


def run_cases(cases, methods):
    """{(case, method): row} of the default design on each case."""
    out = {}
    for i, (name, fs, noise, kind, vibs) in enumerate(cases):
        true = true_model(fs, kind, vibs)
        pol = pol_record(true, noise, 100 + i)
        loop = lq.Loop(fs, 2)
        bound = lq.minimum_variance(true, loop, noise)[0]
        for method in methods:
            t0, c0 = time.perf_counter(), time.process_time()
            d = lq.design(pol, fs=fs, delay=2, method=method)
            dt, cpu = time.perf_counter() - t0, time.process_time() - c0
            got = lq.residual_variance(d.controller, true, loop, noise)[0]
            out[f"{name}|{method}"] = {"ratio": got / bound, "order": int(d.order),
                                       "horizon": int(getattr(d, "horizon", 0)),
                                       "fudge": float(d.fudge), "time": dt, "cpu": cpu}
    return out


def previous_version(rev, cases, methods):
    """The rows of ``run_cases`` computed by the toolbox at ``rev``, in a subprocess."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", root, "archive", rev, "lqgdesign"],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        names = json.dumps([c[0] for c in cases])
        res = subprocess.run([sys.executable, os.path.abspath(__file__), "--lib", tmp,
                              "--json", names, "--n", str(N), "--methods", *methods],
                             check=True, capture_output=True, text=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main():
    global N
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="one 500 Hz and one 1 kHz case")
    ap.add_argument("--previous", default=PREVIOUS, help="git revision to compare with")
    ap.add_argument("--no-previous", action="store_true")
    ap.add_argument("--lib", help=argparse.SUPPRESS)
    ap.add_argument("--json", help=argparse.SUPPRESS)
    ap.add_argument("--methods", nargs="+", default=["subspace", "ar"])
    ap.add_argument("--n", type=int, default=N, help="record length (samples)")
    args = ap.parse_args()
    N = args.n
    if args.json:                          # the subprocess of previous_version
        wanted = set(json.loads(args.json))
        print(json.dumps(run_cases([c for c in CASES if c[0] in wanted], args.methods)))
        return
    cases = [CASES[0], CASES[-3]] if args.quick else CASES
    prev = {} if args.no_previous else previous_version(args.previous, cases, args.methods)
    rows = run_cases(cases, args.methods)
    print(f"design(), default search, noise_var estimated; {N} samples; previous version "
          f"{'not run' if args.no_previous else args.previous}")
    print(f"{'case':>22} {'method':>8} {'ratio':>7} {'order':>5} {'horizon':>7} {'fudge':>8} "
          f"{'time s':>7} {'cpu s':>6} {'prev ratio':>10} {'prev time':>9} {'prev cpu':>8} "
          f"{'speed-up':>8}")
    worst, speeds = 0.0, []
    for key, r in rows.items():
        name, method = key.split("|")
        p = prev.get(key)
        if p and "cpu" in p:
            speeds.append(p["cpu"] / r["cpu"])
        pr = (f"{p['ratio']:10.4f} {p['time']:9.1f} {p.get('cpu', np.nan):8.1f} "
              f"{p.get('cpu', np.nan) / r['cpu']:8.2f}" if p
              else f"{'-':>10} {'-':>9} {'-':>8} {'-':>8}")
        print(f"{name:>22} {method:>8} {r['ratio']:7.4f} {r['order']:5d} {r['horizon']:7d} "
              f"{r['fudge']:8.3g} {r['time']:7.1f} {r['cpu']:6.1f} {pr}")
        worst = max(worst, r["ratio"])
    if speeds:
        print(f"CPU speed-up over {args.previous}: smallest {min(speeds):.2f}, median "
              f"{np.median(speeds):.2f} (issue 17 target >= 3 against 628e31c)")
    slow = max(r["time"] for r in rows.values())
    print(f"worst ratio {worst:.4f} (target <= 1.03), slowest design {slow:.1f} s "
          "(target < 60 s)")
    for name, fs, noise, kind, vibs in cases:
        if fs == 1000.0:
            print(ar_capacity(name, true_model(fs, kind, vibs), noise))
    name, fs, noise, kind, vibs = CASES[0]
    true = true_model(fs, kind, vibs)
    pol = pol_record(true, noise, 7)
    train = pol[: int(0.75 * N)]
    for label, start in (("AR(20)", ar(train, 20, fs=fs).model),
                         ("subspace order 20", subspace(train, 20, fs=fs).model)):
        bench_refine(label, start, pol)


def ar_capacity(name, true, noise, orders=(32, 64, 128)):
    """What an AR model can do at all on ``true`` + white noise: the AR(p) of the exact POL
    autocovariance (Yule-Walker, no estimation error), its noise removed, the best fudge."""
    loop = lq.Loop(true.fs, 2)
    bound = lq.minimum_variance(true, loop, noise)[0]
    r, M = np.empty(max(orders) + 1), true.state_covariance()
    for k in range(r.size):
        r[k] = (true.C @ M @ true.C.T)[0, 0]
        M = true.A @ M
    r[0] += noise
    parts = []
    for p in orders:
        a = sla.solve_toeplitz(r[:p], r[1:p + 1])
        info = lq.identify.remove_noise(lq.DisturbanceModel.ar(a, r[0] - a @ r[1:p + 1],
                                                               fs=true.fs), noise)
        best = min(lq.residual_variance(lq.lqg(info.model, loop, info.noise_var, fudge=f),
                                        true, loop, noise)[0] for f in np.geomspace(0.1, 1e3, 17))
        parts.append(f"AR({p}) {best / bound:.4f}")
    return f"AR capacity on {name} (exact autocovariance, best fudge): " + ", ".join(parts)


def bench_refine(label, start, pol):
    for steps in (1, 2):
        t0 = time.perf_counter()
        res = refine(start, pol, steps=steps)
        dt = time.perf_counter() - t0
        print(f"refine ({label} start, {N} samples, steps={steps}): {dt:.1f} s,"
              f" {res.n_iter} iterations, validation cost {res.start_error:.5g} -> "
              f"{res.refined_error:.5g}, accepted {res.accepted}")


if __name__ == "__main__":
    main()
