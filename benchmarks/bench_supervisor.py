"""Benchmark of the supervisor (``lqgdesign.tune.Supervisor`` in ``simulate(supervisor=)``)
against issue 17's targets, each printed with its numbers side by side in one run.

(a) The default night (``micado_night("default")``: the 60 Hz fan line drifting, the wind
    gust from 40 s, the 118 Hz line on at 70 s), supervised with interval 5 s, window 10 s,
    latency 1 s from the integrator of gain 0.3. Per mode, over the 10 s blocks from 30 s
    on (``analysis.block_ratios`` against ``analysis.frozen_bound``): the median block
    ratio <= 1.1; every block that begins 10 s or more after an event
    (``analysis.after_events``, a block holding an event excluded) <= 1.3; the night's mean
    (the mean residual of those blocks over their mean bound, the study's figure) <= 2.
    Beside it, the LQG designed once from the POL of the integrator's first 30 s (per mode,
    block-diagonal, as the supervisor designs) and the integrator at its best fixed gain
    (``best_integrator_gain`` on the night's spectrum averaged over the blocks, which
    minimises the mean residual since the residual variance is linear in the spectrum).
    Also run on nights not seen while building the supervisor: another seed, and a night
    whose events come at other times (a gust from 55 s, a 143 Hz line on at 85 s); with
    ``--more-nights``, six more (``more_nights``: lines appearing between and above the
    default lines, weak, slow, two at once, after a seeing change, after a line switched
    off), not seen while building the drift fallback.
(b) Optical gain drifting 1 -> 2 (``micado_night("og-drift")``), ``probe="auto"``: no
    divergence, every block from 30 s within 1.25 x the og-aware frozen bound; beside it the
    nominal LQG and the LQG robust over og (0.5, 2) designed once from the first 30 s.
(c) A stationary night: median block ratio <= 1.1 with the default guard; and, on runs
    with the guard's margin at 0 so that swaps happen, no LQG-to-LQG swap raises the
    residual rms of the following 0.4 s above 1.5 x that of the 2 s before, at latency 1 s
    and 0. Beside it the cold swap: the same supervisor, whose accepted controllers start
    from a zero state (a wrapper that delegates to the real Supervisor and zeroes
    ``Update.state``). With a latency the new controller first runs in shadow, which
    settles a zero state too; at latency 0 the delivered state takes over at once.
(d) Speed: the wall and CPU time of each ``update`` call against the interval (the study's
    optimal interval, ``--interval``), from the run of (a).

Run: ``OPENBLAS_NUM_THREADS=1 python benchmarks/bench_supervisor.py [--quick] [--seed N]
[--interval S] [--more-nights]``. ``--quick``: the first night of (a), (b) and the margin-0
runs of (c), with a small design search (orders 8 to 24, no fine stage), (c)'s swaps at
latency 0 only.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import warnings

import numpy as np

import lqgdesign as lq
from lqgdesign.analysis import after_events, block_ratios, frozen_bound
from lqgdesign.disturbances import ScheduledVibration
from lqgdesign.scenarios import micado_night

#: the issue's targets
MEDIAN_MAX, AFTER_MAX, MEAN_MAX, OG_MAX, SWAP_MAX = 1.1, 1.3, 2.0, 1.25, 1.5
#: block length, first block, settling lag after an event (s)
BLOCK, START, LAG = 10.0, 30.0, 10.0
#: the swap test: rms over SWAP_AFTER s after a swap against SWAP_BEFORE s before it
SWAP_AFTER, SWAP_BEFORE = 0.4, 2.0
#: seconds of the first integrator loop the designed-once LQGs are designed from
POL_SECONDS = 30.0
#: the starting integrator's gain (the first loop's)
START_GAIN = 0.3
QUICK_OPTIONS = {"orders": (8, 16, 24), "fine": False}


class Watched:
    """A Supervisor seen through: the time of each ``update`` call (wall and CPU), and with
    ``cold`` every accepted update's state replaced by zeros (the cold swap)."""

    def __init__(self, supervisor, *, cold=False):
        self._sup, self._cold = supervisor, cold
        self.wall, self.cpu, self.updates = [], [], []

    def __getattr__(self, name):
        return getattr(self._sup, name)

    def observe(self, chunk):
        return self._sup.observe(chunk)

    def update(self, telemetry, controller, *, valid=None):
        w0, c0 = time.perf_counter(), time.process_time()
        upd = self._sup.update(telemetry, controller, valid=valid)
        self.wall.append(time.perf_counter() - w0)
        self.cpu.append(time.process_time() - c0)
        self.updates.append(upd)
        if self._cold and upd.accepted and upd.state is not None:
            upd = dataclasses.replace(upd, state=np.zeros_like(upd.state))
        return upd


def shifted_night(seed, duration=None):
    """The default night's lines and atmosphere with its events elsewhere: the fan drift
    kept, a gust ramping the windshake to 1.8 x from 55 s to 62 s, and a 143 Hz line
    switched on at 85 s instead of the 118 Hz one at 70 s."""
    base = micado_night("default", seed=0, duration=1.0)
    lines = list(base.lines[:-1])
    on = base.lines[-1].rms_tip(100.0)
    switch = [(85.0, 0.0), (85.1, on)]
    lines.append(ScheduledVibration(143.0, base.lines[-1].damping, switch, switch))
    return micado_night("default", seed=seed, duration=duration, lines=lines,
                        windshake=[(55.0, 1.0), (62.0, 1.8)])


def _line_on(freq, t, rms, *, ramp=0.1, damping=None):
    """A line of the default night's damping (or ``damping``) switched on from ``t`` over
    ``ramp`` seconds to ``rms`` mas per axis."""
    base = micado_night("default", seed=0, duration=1.0).lines[-1]
    switch = [(t, 0.0), (t + ramp, rms)]
    return ScheduledVibration(freq, base.damping if damping is None else damping, switch,
                              switch)


def more_nights():
    """Six nights of other events, as ``(name, night)`` (seeds 11 to 16), each with the
    default night's drifting fan and gust: a 7 mas line at 35 Hz (between the 20 and 60 Hz lines)
    from 63.3 s; a weak one (3 mas) at 150 Hz from 77.7 s; a 90 Hz line of damping 0.005
    ramping over 1 s from 61.7 s; the atmosphere 1.5 times stronger from 50 to 55 s, then a
    230 Hz line (above the 200 Hz one) at 92.2 s; two 5 mas lines, 125 and 170 Hz, at
    81.05 s; the 200 Hz line switched off at 66 s, then a 110 Hz line at 88.8 s."""
    lines = list(micado_night("default", seed=0, duration=1.0).lines[:-1])
    rms200 = float(lines[2].rms_tip(0.0))
    off = [(66.0, rms200), (66.1, 0.0)]
    cases = [
        ("a 35 Hz line at 63.3 s", {"lines": lines + [_line_on(35.0, 63.3, 7.0)]}),
        ("a weak 150 Hz line at 77.7 s", {"lines": lines + [_line_on(150.0, 77.7, 3.0)]}),
        ("a 90 Hz line ramping 1 s from 61.7 s",
         {"lines": lines + [_line_on(90.0, 61.7, 7.0, ramp=1.0, damping=0.005)]}),
        ("seeing x1.5 from 50 s, a 230 Hz line at 92.2 s",
         {"lines": lines + [_line_on(230.0, 92.2, 7.0)], "atmosphere": [(50.0, 1.0),
                                                                        (55.0, 1.5)]}),
        ("125 and 170 Hz lines at 81.05 s",
         {"lines": lines + [_line_on(125.0, 81.05, 5.0), _line_on(170.0, 81.05, 5.0)]}),
        ("200 Hz line off at 66 s, a 110 Hz line at 88.8 s",
         {"lines": lines[:2] + [ScheduledVibration(200.0, lines[2].damping, off, off),
                                _line_on(110.0, 88.8, 7.0)]}),
    ]
    return [(f"{name}, seed {11 + i}", micado_night("default", seed=11 + i, **kw))
            for i, (name, kw) in enumerate(cases)]


def blocks(night, fb, residual):
    """Block ratios and the per-mode figures of the targets."""
    br = block_ratios(residual, fb, fs=night.fs, block=BLOCK, start=START)
    after = after_events(br.starts, night.events, lag=LAG, block=BLOCK)
    with np.errstate(invalid="ignore"):
        mean = np.mean(br.residual, axis=0) / np.mean(br.bound, axis=0)
    return {"br": br, "median": np.median(br.ratio, axis=0),
            "after": np.max(br.ratio[after], axis=0) if after.any() else np.full(2, np.nan),
            "mean": mean, "mean_of_ratios": np.mean(br.ratio, axis=0),
            "finite": bool(np.all(np.isfinite(residual)))}


def designed_once(night, seed, og_range=None, options=None):
    """The LQG designed once, per mode, from the POL of the integrator's first 30 s."""
    n = int(POL_SECONDS * night.fs)
    first = lq.simulate(lq.integrator(START_GAIN, fs=night.fs, n_modes=2), night.d[:n],
                        night.loop, night.noise_var, og=night.og[:n], seed=seed)
    pol = lq.Telemetry.from_simulation(first, night.loop).pol()
    designs = [lq.design(pol[:, i], fs=night.fs, delay=night.loop.delay,
                         og_range=og_range, **(options or {})) for i in range(2)]
    return lq.controllers.hybrid([d.controller for d in designs])


def best_fixed_integrator(night, fb):
    """The integrator whose fixed gain minimises the mean residual over the blocks."""
    times = fb.times[(fb.times >= START) & (fb.times <= night.duration)]
    psds = [night.frozen(float(t))[0] for t in times]
    mean = lq.Psd(psds[0].freqs, np.mean([p.values for p in psds], axis=0), night.fs)
    return lq.integrator(lq.best_integrator_gain(mean, night.loop, night.noise_var),
                         fs=night.fs)


def run_fixed(ctrl, night, seed):
    return lq.simulate(ctrl, night.d, night.loop, night.noise_var, og=night.og, seed=seed)


def run_supervised(night, seed, *, cold=False, options=None, **kw):
    sup = Watched(lq.tune.Supervisor(design_options=options, **kw), cold=cold)
    start = lq.integrator(START_GAIN, fs=night.fs, n_modes=2)
    run = lq.simulate(start, night.d, night.loop, night.noise_var, og=night.og, seed=seed,
                      supervisor=sup)
    return run, sup


def swaps(run, fs):
    """Per accepted LQG-to-LQG swap: (time, rms over SWAP_AFTER s after / SWAP_BEFORE s
    before, per mode)."""
    out, seen_lqg = [], False
    r = run.residual
    for row in run.updates:
        if not row["accepted"] or not np.isfinite(row["applied"]):
            continue
        k = int(round(row["applied"] * fs))
        if seen_lqg and k - int(SWAP_BEFORE * fs) >= 0 and k + int(SWAP_AFTER * fs) <= len(r):
            before = np.sqrt(np.mean(r[k - int(SWAP_BEFORE * fs):k] ** 2, axis=0))
            after = np.sqrt(np.mean(r[k:k + int(round(SWAP_AFTER * fs))] ** 2, axis=0))
            out.append((float(row["applied"]), after / before))
        seen_lqg = True                  # the first accepted swap replaces the integrator
    return out


def diagnose(night, fb, run, sup, st, limit):
    """For the worst block above ``limit``: its 1 s sub-blocks against the bound, the
    controller that ran at its start (the starting integrator or an update's), its
    rejection |E|^2 at the lines that switch on in it, and the updates around it."""
    br = st["br"]
    j = int(np.argmax(np.max(br.ratio, axis=1)))
    if not np.max(br.ratio[j]) > limit:
        return
    s0 = float(br.starts[j])
    fine = block_ratios(run.residual, fb, fs=night.fs, block=1.0, start=s0)
    n = int(round(BLOCK))
    print(f"      diagnosis of block {s0:g} s (ratio {fmt(br.ratio[j])}): 1 s sub-blocks "
          "residual / bound: " + ", ".join(f"{a:.3g} {b:.3g}" for a, b in fine.ratio[:n]))
    rows = run.updates
    running, label = lq.integrator(START_GAIN, fs=night.fs, n_modes=2), "the integrator"
    for i, row in enumerate(rows):
        if row["accepted"] and np.isfinite(row["applied"]) and row["applied"] <= s0:
            running, label = sup.updates[i].controller, f"the update of {row['time']:g} s"
    for line in night.lines:
        f_on = float(line.freq(s0 + BLOCK))
        if float(line.rms_tip(s0)) == 0.0 < float(line.rms_tip(s0 + BLOCK)):
            loop = lq.Loop(night.fs, night.loop.delay, float(night.og[int(s0 * night.fs)]))
            e = np.asarray(lq.analysis.rejection(running, loop, [f_on])).reshape(2, 2)
            print(f"      a {f_on:g} Hz line of {float(line.rms_tip(s0 + BLOCK)):.3g} mas rms "
                  f"switches on in it; the controller running at {s0:g} s ({label}) has "
                  f"|E|^2 {fmt(np.abs(np.diag(e)) ** 2)} there")
    for row in rows:
        if s0 - 1.0 <= row["time"] < s0 + BLOCK:
            fate = f"applied {row['applied']:g} s" if row["accepted"] else "refused"
            print(f"      update {row['time']:g} s {row['trigger']}: {fate} | {row['reason']}")


def verdict(ok) -> str:
    return "PASS" if ok else "FAIL"


def fmt(x) -> str:
    return " ".join(f"{v:7.3g}" for v in np.atleast_1d(x))


def print_blocks(label, st):
    print(f"    {label:34s} median {fmt(st['median'])} | after-event max {fmt(st['after'])}"
          f" | night mean {fmt(st['mean'])} (mean of ratios {fmt(st['mean_of_ratios'])})")


def print_updates(run, sup):
    for row, wall in zip(run.updates, sup.wall, strict=True):
        print(f"      t {row['time']:6.1f} applied {row['applied']:6.1f} "
              f"{'acc' if row['accepted'] else 'ref':3s} {row['trigger']:9s} order "
              f"{row['order'].tolist()} fudge {fmt(row['fudge'])} og {fmt(row['og_est'])} "
              f"{wall:5.2f} s | {row['reason'][:110]}")


def target_a(nights, seed, interval, options, quick):
    print(f"(a) default night: interval {interval:g} s, window 10 s, latency 1 s, from the "
          "integrator (per mode: tip tilt)")
    ok_all, speed = True, None
    for name, night in nights:
        fb = frozen_bound(night)
        run, sup = run_supervised(night, seed, interval=interval, window=10.0, latency=1.0,
                                  options=options)
        st = blocks(night, fb, run.residual)
        ok = bool(np.all(st["median"] <= MEDIAN_MAX) and np.all(st["after"] <= AFTER_MAX)
                  and np.all(st["mean"] <= MEAN_MAX) and st["finite"])
        ok_all &= ok
        print(f"  night {name}: events {night.events}")
        print_blocks("supervised", st)
        print("      block ratios (start: tip tilt): " + ", ".join(
            f"{s:g}: {a:.3g} {b:.3g}" for s, (a, b) in zip(st["br"].starts, st["br"].ratio,
                                                           strict=True)))
        print_updates(run, sup)
        once = blocks(night, fb, run_fixed(designed_once(night, seed, options=options),
                                           night, seed).residual)
        print_blocks("LQG designed once (first 30 s)", once)
        integ = blocks(night, fb, run_fixed(best_fixed_integrator(night, fb), night,
                                            seed).residual)
        print_blocks("integrator, best fixed gain", integ)
        diagnose(night, fb, run, sup, st, AFTER_MAX)
        print(f"    targets: median <= {MEDIAN_MAX} {verdict(np.all(st['median'] <= MEDIAN_MAX))}"
              f", after events <= {AFTER_MAX} {verdict(np.all(st['after'] <= AFTER_MAX))}, "
              f"night mean <= {MEAN_MAX} {verdict(np.all(st['mean'] <= MEAN_MAX))}")
        if speed is None:
            speed = sup
    return ok_all, speed


def target_b(seed, options):
    print("(b) og drifting 1 -> 2 from 30 s to 90 s, probe='auto', interval 5 s, window 10 s, "
          "latency 1 s")
    night = micado_night("og-drift", seed=seed)
    fb = frozen_bound(night)
    run, sup = run_supervised(night, seed, interval=5.0, window=10.0, latency=1.0,
                              probe="auto", options=options)
    st = blocks(night, fb, run.residual)
    ok = st["finite"] and bool(np.all(st["br"].ratio <= OG_MAX))
    print_blocks("supervised", st)
    print(f"      worst block {fmt(np.max(st['br'].ratio, axis=0))}; probe "
          f"{sup.probe}")
    print_updates(run, sup)
    for label, rng in (("nominal LQG designed once", None),
                       ("robust LQG (0.5, 2) designed once", (0.5, 2.0))):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", lq.errors.UnstableLoopWarning)
            res = run_fixed(designed_once(night, seed, og_range=rng, options=options), night,
                            seed).residual
        other = blocks(night, fb, res)
        print_blocks(label, other)
        print(f"      worst block {fmt(np.max(other['br'].ratio, axis=0))}, diverged: "
              f"{not other['finite']}")
    diagnose(night, fb, run, sup, st, OG_MAX)
    print(f"    targets: no divergence {verdict(st['finite'])}, every block <= {OG_MAX} "
          f"{verdict(ok)}")
    return ok


def target_c(seed, options, quick):
    print("(c) stationary night: interval 5 s, window 10 s, latency 1 s")
    night = micado_night("stationary", seed=seed)
    fb = frozen_bound(night)
    ok = True
    if not quick:
        run, sup = run_supervised(night, seed, interval=5.0, window=10.0, latency=1.0,
                                  options=options)
        st = blocks(night, fb, run.residual)
        ok &= bool(np.all(st["median"] <= MEDIAN_MAX))
        print_blocks("supervised, margin 0.02", st)
        print(f"      {int(run.updates['accepted'].sum())} of {run.updates.size} updates "
              f"accepted; median <= {MEDIAN_MAX} {verdict(np.all(st['median'] <= MEDIAN_MAX))}")
        worst = swaps(run, night.fs)
        if worst:
            ok &= all(np.all(x <= SWAP_MAX) for _, x in worst)
            print("      LQG-to-LQG swaps, rms after / before: " + ", ".join(
                f"{t:g} s: {fmt(x)}" for t, x in worst))
    # with a latency the new controller runs in shadow before it takes over, which also
    # settles a zero state; at latency 0 the state it is delivered with takes over at once
    pairs = [(0.0, False), (0.0, True)] if quick else [(1.0, False), (1.0, True),
                                                       (0.0, False), (0.0, True)]
    for latency, cold in pairs:
        run, sup = run_supervised(night, seed, interval=5.0, window=10.0, latency=latency,
                                  margin=0.0, cold=cold, options=options)
        st = blocks(night, fb, run.residual)
        sw = swaps(run, night.fs)
        label = ("cold swap (zero state)" if cold else "bumpless swap") + f", latency {latency:g}"
        print_blocks(f"{label}, margin 0", st)
        print(f"      {len(sw)} LQG-to-LQG swaps, rms 0.4 s after / 2 s before: "
              + ", ".join(f"{t:g} s: {fmt(x)}" for t, x in sw))
        if sw:
            worst = np.max([x for _, x in sw], axis=0)
            print(f"      worst {fmt(worst)}"
                  + ("" if cold else f"; target <= {SWAP_MAX} "
                     f"{verdict(np.all(worst <= SWAP_MAX))}"))
            if not cold:
                ok &= bool(np.all(worst <= SWAP_MAX))
        elif not cold:
            print("      no LQG-to-LQG swap to check")
    return ok


def target_d(sup, interval):
    wall, cpu = np.array(sup.wall), np.array(sup.cpu)
    print(f"(d) speed, the updates of (a)'s first night at interval {interval:g} s "
          f"({wall.size} updates)")
    print(f"    first update (full search): wall {wall[0]:.2f} s, cpu {cpu[0]:.2f} s")
    if wall.size > 1:
        print(f"    warm updates: wall median {np.median(wall[1:]):.2f} s, max "
              f"{np.max(wall[1:]):.2f} s; cpu median {np.median(cpu[1:]):.2f} s, max "
              f"{np.max(cpu[1:]):.2f} s")
    ok_warm = wall.size > 1 and bool(np.max(cpu[1:]) < interval)
    print(f"    targets: every warm update's cpu time < interval {verdict(ok_warm)}; "
          f"every update's (the first included) {verdict(bool(np.max(cpu) < interval))}")
    return ok_warm


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="one night for (a), a small design search, the margin-0 runs of (c)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the nights and the noise")
    ap.add_argument("--interval", type=float, default=5.0,
                    help="interval of (a) and (d) (the study's optimum)")
    ap.add_argument("--more-nights", action="store_true",
                    help="(a) on six more nights of other events (more_nights)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", lq.errors.LqgDesignWarning)
    t0 = time.perf_counter()
    options = QUICK_OPTIONS if args.quick else None
    nights = [(f"default, seed {args.seed}", micado_night("default", seed=args.seed))]
    if not args.quick:
        nights += [(f"default, seed {args.seed + 1}", micado_night("default",
                                                                   seed=args.seed + 1)),
                   (f"shifted events, seed {args.seed + 2}", shifted_night(args.seed + 2))]
    if args.more_nights:
        nights += more_nights()
    ok_a, sup = target_a(nights, args.seed, args.interval, options, args.quick)
    ok_b = target_b(args.seed, options)
    ok_c = target_c(args.seed, options, args.quick)
    ok_d = target_d(sup, args.interval)
    print(f"summary: (a) {verdict(ok_a)}  (b) {verdict(ok_b)}  (c) {verdict(ok_c)}  "
          f"(d) {verdict(ok_d)}  in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
