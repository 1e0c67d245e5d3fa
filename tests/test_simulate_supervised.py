"""The closed loop with a supervisor in it: simulate(..., supervisor=...).

The supervisor here is a small real object that follows the supervisor protocol of
``simulate`` (interval, window, latency, probe, observe, update): it answers its first
update with a fixed controller (an LQG designed on the true model) and keeps the running
controller afterwards, or answers from a list. It stands for lqgdesign.tune.Supervisor
where the test is about the loop's timing and the transfer, not the re-design.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest
from _answer import Answer  # tests/_answer.py: the stub supervisors' reply

import lqgdesign as lq
from lqgdesign.controllers import transfer_state

FS = 500.0
V = lq.DisturbanceModel.vibration
# a MICADO-like tip: a windshake-like low-frequency plateau, the atmosphere, two lines
MODEL = (V(1.5, 0.4, 20.0, fs=FS) + V(0.2, 0.9, 8.0, fs=FS) + V(22.0, 0.005, 15.0, fs=FS)
         + V(60.0, 0.002, 10.0, fs=FS))
NOISE_VAR = 0.5
LOOP = lq.Loop(FS, 2)
INTEGRATOR = lq.integrator(0.4, fs=FS, leak=0.99)


@dataclass
class FixedSupervisor:
    """Accepts ``controllers[i]`` at its i-th update (None: refuses), with the state from
    transfer_state (or zeros when ``cold``); ``drift_at`` lists the times (s) at which
    observe returns True; ``probes[i]`` is the probe its i-th update asks for."""

    interval: float = 2.0
    window: float = 1.0
    latency: float = 0.0
    controllers: list = field(default_factory=list)
    probe: object = None
    probes: list = field(default_factory=list)
    cold: bool = False
    drift_at: tuple = ()
    immediate: tuple = ()                              # the updates answered immediate
    observed: list = field(default_factory=list)      # (frames so far, chunk)
    calls: list = field(default_factory=list)         # (frames so far, window, running)

    def observe(self, chunk):
        seen = (self.observed[-1][0] if self.observed else 0) + chunk.n_steps
        self.observed.append((seen, chunk))
        return any(abs(seen / FS - t) < 0.5 / FS for t in self.drift_at)

    def update(self, telemetry, controller, *, valid=None):
        assert valid is None
        i = len(self.calls)
        seen = self.observed[-1][0]
        self.calls.append((seen, telemetry, controller))
        probe = self.probes[i] if i < len(self.probes) else self.probe
        trigger = "first" if i == 0 else "scheduled"
        new = self.controllers[i] if i < len(self.controllers) else None
        if new is None:
            return Answer(trigger=trigger, probe=probe, order=[0], fudge=[np.nan])
        # the window ends at the last observe (0.1 s boundaries in these tests): the probe's
        # phase is referred to frame 0 of the run
        state = (np.zeros(new.nstates) if self.cold else
                 transfer_state(new, telemetry, probe=self.probe, start=seen - telemetry.n_steps))
        return Answer(new, state, True, trigger, f"update {i}", None, 1.0, probe, [4], [1.5],
                      [0.25], immediate=i in self.immediate)


def draw(n, seed=1, m=1):
    d = MODEL.simulate(n, seed=seed)
    if m > 1:
        d = np.hstack([d] + [MODEL.simulate(n, seed=seed + 10 * j) for j in range(1, m)])
    w = np.random.default_rng(seed + 100).standard_normal(d.shape) * np.sqrt(NOISE_VAR)
    return d, w


def rms(x):
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


def test_refusing_supervisor_leaves_the_loop_as_without_it():
    # a supervisor that never accepts: the same loop as simulate's other routes (the lsim
    # route for a constant og, the frame-by-frame one for an og series) to rounding, and it
    # is called on the documented schedule with the frames the run recorded
    n = 3000
    d, w = draw(n, m=2)
    sup = FixedSupervisor(interval=1.5, window=1.0)
    ctrl = lq.integrator([0.4, 0.3], fs=FS, leak=0.99)
    run = lq.simulate(ctrl, d, lq.Loop(FS, 2, 1.2), noise=w, supervisor=sup)
    plain = lq.simulate(ctrl, d, lq.Loop(FS, 2, 1.2), noise=w)
    # the same recursion, rounding of 1e-16 relative per frame in a stable loop
    for a, b in ((run.residual, plain.residual), (run.command, plain.command),
                 (run.measurement, plain.measurement)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * np.max(np.abs(b)))
    og = np.linspace(1.0, 1.6, n)
    sup_og = FixedSupervisor(interval=1.5, window=1.0)
    run_og = lq.simulate(ctrl, d, LOOP, noise=w, og=og, supervisor=sup_og)
    plain_og = lq.simulate(ctrl, d, LOOP, noise=w, og=og)
    np.testing.assert_allclose(run_og.residual, plain_og.residual, rtol=0,
                               atol=1e-10 * np.max(np.abs(plain_og.residual)))
    assert plain.updates is None and plain_og.updates is None
    # observe: every 0.1 s (50 frames) the 50 newest frames
    assert [s for s, _ in sup.observed] == list(range(50, n + 1, 50))
    seen, chunk = sup.observed[7]
    np.testing.assert_array_equal(chunk.measurements, run.measurement[seen - 50:seen])
    np.testing.assert_array_equal(chunk.commands, run.command[seen - 50:seen])
    assert (chunk.fs, chunk.delay, chunk.og_est.tolist()) == (FS, 2, [1.0, 1.0])
    # update: at 1 s (the window), then every 1.5 s, with the last 1 s and the running one
    assert [c[0] for c in sup.calls] == [500, 1250, 2000, 2750]
    end, tel, running = sup.calls[1]
    np.testing.assert_array_equal(tel.measurements, run.measurement[end - 500:end])
    np.testing.assert_array_equal(tel.commands, run.command[end - 500:end])
    assert running is ctrl
    table = run.updates
    np.testing.assert_array_equal(table["time"], [1.0, 2.5, 4.0, 5.5])
    assert np.all(np.isnan(table["applied"])) and not np.any(table["accepted"])
    assert table["trigger"].tolist() == ["first", "scheduled", "scheduled", "scheduled"]
    assert table["reason"][0] == "kept the running controller"
    assert table["order"].shape == (4, 2) and table["order"].dtype == np.int64
    np.testing.assert_array_equal(table["order"], 0)
    assert np.all(np.isnan(table["fudge"])) and np.all(np.isnan(table["predicted"]))
    np.testing.assert_array_equal(table["og_est"], 1.0)
    assert not table.flags.writeable


@pytest.mark.parametrize("latency", [0.0, 0.5])
def test_new_controller_takes_over_after_its_shadow_run(latency):
    # an integrator runs; the update at 2 s delivers an LQG designed on the true model with
    # the state of transfer_state; it runs in shadow for the latency (the integrator keeps
    # the loop) and takes over at 2 s + latency. With og = 1 the LQG's POL is d + w whoever
    # runs the loop, so from the frame after the takeover the residual is the one of the LQG
    # that ran all along, up to its estimator's transient from the window's start: none
    # here, the 2 s window starting at frame 0 where every state is zero, so to rounding
    n = 2500
    d, w = draw(n, seed=3)
    lqg = lq.lqg(MODEL, LOOP, NOISE_VAR)
    sup = FixedSupervisor(interval=10.0, window=2.0, latency=latency, controllers=[lqg])
    run = lq.simulate(INTEGRATOR, d, LOOP, noise=w, supervisor=sup)
    alone = lq.simulate(INTEGRATOR, d, LOOP, noise=w)
    always = lq.simulate(lqg, d, LOOP, noise=w)
    takeover = 1000 + int(latency * FS)
    assert run.updates["applied"].tolist() == [takeover / FS]
    assert run.updates["accepted"].tolist() == [True]
    assert run.updates["reason"].tolist() == ["update 0"]
    np.testing.assert_array_equal(run.updates["order"], [[4]])
    np.testing.assert_array_equal(run.updates["fudge"], [[1.5]])
    np.testing.assert_array_equal(run.updates["predicted"], [[0.25]])
    # the integrator's loop up to its last command u_{takeover - 1} (r up to the takeover)
    scale = np.max(np.abs(alone.residual))
    np.testing.assert_allclose(run.residual[:takeover + 1], alone.residual[:takeover + 1],
                               rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(run.residual[takeover + 1:], always.residual[takeover + 1:],
                               rtol=0, atol=1e-9 * scale)
    assert rms(always.residual[takeover:]) < 0.7 * rms(alone.residual[takeover:])


def test_drift_trigger_restarts_the_schedule_and_preempts_the_latency():
    # observe returns True at 1.3 s (an early update, the schedule restarting from it) and at
    # 1.5 s, while the 1.3 s update's controller is still in its latency (0.5 s): the drift
    # update is made at once. Refused, it leaves the 1.3 s controller to take over at 1.8 s;
    # the schedule restarts from 1.5 s
    d, w = draw(3000, seed=5)
    lqg = lq.lqg(MODEL, LOOP, NOISE_VAR)
    sup = FixedSupervisor(interval=1.0, window=0.5, latency=0.5, controllers=[None, lqg],
                          drift_at=(1.3, 1.5))
    run = lq.simulate(INTEGRATOR, d, LOOP, noise=w, supervisor=sup)
    times = [0.5, 1.3, 1.5, 2.5, 3.5, 4.5, 5.5]
    np.testing.assert_allclose(run.updates["time"], times, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.updates["applied"], [np.nan, 1.8] + [np.nan] * 5,
                               rtol=0, atol=1e-12)
    # the calls from the takeover on are given the LQG as the running controller
    assert [c[2] for c in sup.calls] == [INTEGRATOR] * 3 + [lqg] * 4
    # accepted, the drift update's controller replaces the one in shadow, which never takes
    # over: the 1.5 s one takes over at 2.0 s
    lqg2 = lq.lqg(MODEL, LOOP, NOISE_VAR, fudge=2.0)
    sup = FixedSupervisor(interval=1.0, window=0.5, latency=0.5, controllers=[None, lqg, lqg2],
                          drift_at=(1.3, 1.5))
    run = lq.simulate(INTEGRATOR, d, LOOP, noise=w, supervisor=sup)
    np.testing.assert_allclose(run.updates["applied"], [np.nan, np.nan, 2.0] + [np.nan] * 4,
                               rtol=0, atol=1e-12)
    assert run.updates["reason"][1] == "update 1; superseded at 1.5 s before its takeover"
    assert [c[2] for c in sup.calls] == [INTEGRATOR] * 3 + [lqg2] * 4
    # times off the 0.1 s marks: an update falls due at the next mark (1.25 s -> 1.3 s), a
    # takeover happens at its frame (1.3 s + 0.25 s), every window ends at the last frame
    # observe was given
    sup = FixedSupervisor(interval=0.75, window=0.5, latency=0.25, controllers=[None, lqg])
    run = lq.simulate(INTEGRATOR, d, LOOP, noise=w, supervisor=sup)
    np.testing.assert_allclose(run.updates["time"], [0.5, 1.3, 2.1, 2.9, 3.7, 4.5, 5.3],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.updates["applied"], [np.nan, 1.55] + [np.nan] * 5,
                               rtol=0, atol=1e-12)
    assert [c[0] for c in sup.calls] == [round(t * FS) for t in run.updates["time"]]


def test_immediate_update_takes_over_at_once_and_supersedes_the_shadow():
    # the 1.3 s update's LQG is in its latency (0.5 s) when the drift one at 1.5 s answers
    # immediate (a fallback computed earlier): that one takes over at the next frame, the
    # 1.3 s one never does, and from the takeover the loop is the fallback's run from its
    # delivered state
    d, w = draw(3000, seed=5)
    lqg = lq.lqg(MODEL, LOOP, NOISE_VAR)
    fallback = lq.lqg(MODEL, LOOP, NOISE_VAR, fudge=30.0)
    sup = FixedSupervisor(interval=1.0, window=0.5, latency=0.5,
                          controllers=[None, lqg, fallback], drift_at=(1.3, 1.5),
                          immediate=(2,))
    run = lq.simulate(INTEGRATOR, d, LOOP, noise=w, supervisor=sup)
    np.testing.assert_allclose(run.updates["applied"], [np.nan, np.nan, 1.5] + [np.nan] * 4,
                               rtol=0, atol=1e-12)
    assert run.updates["reason"][1] == "update 1; superseded at 1.5 s before its takeover"
    assert [c[2] for c in sup.calls] == [INTEGRATOR] * 3 + [fallback] * 4
    # the integrator's loop up to the takeover at frame 750 (r up to it, as in the shadow
    # test above), the fallback's from the next frame on
    alone = lq.simulate(INTEGRATOR, d, LOOP, noise=w)
    scale = np.max(np.abs(alone.residual))
    np.testing.assert_allclose(run.residual[:751], alone.residual[:751], rtol=0,
                               atol=1e-10 * scale)
    assert np.max(np.abs(run.residual[751:800] - alone.residual[751:800])) > 1e-3 * scale


def test_probe_runs_phase_continuous_and_unseen():
    # the supervisor's probe from frame 0, the first update's probe from the next frame on,
    # none after the second: with a controller that only outputs 0 the commands are the
    # probe, a sine of the run's frame count; with an LQG the run equals the plain simulator
    # given the same probe series (the controller does not see it)
    n = 2000
    d, w = draw(n, seed=7)
    p0, p1 = lq.SineProbe(40.0, 0.3), lq.SineProbe(71.0, 0.2, 0.5)
    zero = lq.from_rtc_form(np.zeros((1, 1)), [[0.0]], [[0.0]], fs=FS)
    sup = FixedSupervisor(interval=1.0, window=1.0, probe=p0, probes=[p1, None, None, None])
    run = lq.simulate(zero, d[:, 0], LOOP, noise=w[:, 0], supervisor=sup)
    expected = np.concatenate([p0.series(n, fs=FS)[:500], p1.series(n, fs=FS)[500:1000],
                               np.zeros((n - 1000, 1))])[:, 0]
    np.testing.assert_allclose(run.command, expected, rtol=0, atol=1e-14)
    assert run.residual.shape == (n,) and run.updates["order"].shape == (4, 1)
    lqg = lq.lqg(MODEL, LOOP, NOISE_VAR)
    sup = FixedSupervisor(interval=1.0, window=1.0, probe=p0, probes=[p1, None, None, None])
    run = lq.simulate(lqg, d, LOOP, noise=w, supervisor=sup)
    plain = lq.simulate(lqg, d, LOOP, noise=w, probe=expected[:, None])
    np.testing.assert_allclose(run.command, plain.command, rtol=0,
                               atol=1e-10 * np.max(np.abs(plain.command)))


def test_takeover_under_a_probe():
    # an integrator runs with a probe, an LQG takes over with the state of transfer_state
    # given the probe: from the frame after the takeover, the residual of the LQG that ran
    # all along under the same probe (its POL, d - s, is the same in both loops)
    n = 2000
    d, w = draw(n, seed=9)
    probe = lq.SineProbe(33.0, 0.5)
    lqg = lq.lqg(MODEL, LOOP, NOISE_VAR)
    sup = FixedSupervisor(interval=10.0, window=2.0, latency=0.2, controllers=[lqg],
                          probe=probe, probes=[probe])
    run = lq.simulate(INTEGRATOR, d, LOOP, noise=w, supervisor=sup)
    always = lq.simulate(lqg, d, LOOP, noise=w, probe=probe)
    np.testing.assert_allclose(run.residual[1101:], always.residual[1101:], rtol=0,
                               atol=1e-9 * np.max(np.abs(always.residual)))


def swap_bump(first, second, *, cold, seed):
    """Residual rms of the 0.4 s after a swap at 4 s over that of the 2 s before (the
    issue's criterion), and the rms after, for a run of ``first`` then ``second``."""
    d, w = draw(4000, seed=seed)
    sup = FixedSupervisor(interval=100.0, window=4.0, controllers=[second], cold=cold)
    run = lq.simulate(first, d, LOOP, noise=w, supervisor=sup)
    assert run.updates["applied"].tolist() == [4.0]
    r = run.residual[:, 0]
    return rms(r[2000:2200]) / rms(r[1000:2000]), rms(r[2000:2200])


def test_bump_around_a_swap_with_and_without_transfer_state():
    # the criterion for a swap: the residual rms of the 0.4 s after it over that of
    # the 2 s before, at most 1.5. LQG to LQG (a cautious fudge-4 LQG handing over to the
    # nominal one) and integrator to LQG, with the state of transfer_state (warm) and with a
    # zero state (cold: the new estimator starts from nothing, its first commands miss the
    # whole disturbance). Measured on seeds 11-14: LQG->LQG warm 0.85-0.93, cold 1.15-2.24
    # (mean 1.79); integrator->LQG warm 0.13-0.18, cold 0.23-0.32; the cold rms after the
    # swap is 1.35-2.4 times the warm one (1.5-2.2 from the integrator). A cold swap's bump
    # is the loop's free response to the disturbance state at the swap, so it varies with
    # the seed: the cold bounds are on the mean over the seeds, the warm one on every seed
    cautious = lq.lqg(MODEL, LOOP, NOISE_VAR, fudge=4.0)
    nominal = lq.lqg(MODEL, LOOP, NOISE_VAR)
    for first, cold_ratio in ((cautious, 1.4), (INTEGRATOR, None)):
        warm, cold, excess = [], [], []
        for seed in (11, 12, 13, 14):
            w_ratio, w_rms = swap_bump(first, nominal, cold=False, seed=seed)
            c_ratio, c_rms = swap_bump(first, nominal, cold=True, seed=seed)
            warm.append(w_ratio)
            cold.append(c_ratio)
            excess.append(c_rms / w_rms)
        assert max(warm) < 1.2
        assert np.mean(excess) > 1.4 and min(excess) > 1.1
        if cold_ratio is not None:
            assert np.mean(cold) > cold_ratio


def test_bad_supervisor_refused():
    d, w = draw(600, seed=1)

    @dataclass
    class NoObserve:
        interval: float = 1.0
        window: float = 0.5
        latency: float = 0.0

        def update(self, telemetry, controller, *, valid=None):
            return Answer()

    with pytest.raises(lq.LqgDesignError, match="supervisor must be .* without observe"):
        lq.simulate(INTEGRATOR, d, LOOP, supervisor=NoObserve())
    for name, value, match in (("interval", 0.0, "supervisor.interval must be finite and > 0"),
                               ("window", -1.0, "supervisor.window must be finite and > 0"),
                               ("latency", -0.1, "supervisor.latency must be finite and >= 0"),
                               ("window", 0.004, "supervisor.window must span more than delay")):
        with pytest.raises(lq.LqgDesignError, match=match):
            lq.simulate(INTEGRATOR, d, LOOP, supervisor=FixedSupervisor(**{name: value}))
    with pytest.raises(lq.LqgDesignError, match="give neither adapt nor probe"):
        lq.simulate(INTEGRATOR, d, LOOP, probe=lq.SineProbe(30.0), supervisor=FixedSupervisor())
    with pytest.raises(lq.LqgDesignError, match="supervisor.probe must be a lqgdesign.SineProbe"):
        lq.simulate(INTEGRATOR, d, LOOP, supervisor=FixedSupervisor(probe="auto"))
    other_rate = lq.integrator(0.4, fs=1000.0)
    with pytest.raises(lq.LqgDesignError, match="accepted a controller the loop cannot run"):
        lq.simulate(INTEGRATOR, d, LOOP, noise=w,
                    supervisor=FixedSupervisor(window=0.5, controllers=[other_rate], cold=True))

    class BadState(FixedSupervisor):
        def update(self, telemetry, controller, *, valid=None):
            return Answer(INTEGRATOR, np.zeros(3), True)

    with pytest.raises(lq.LqgDesignError, match=r"state must be a finite \(1,\) array"):
        lq.simulate(INTEGRATOR, d, LOOP, noise=w, supervisor=BadState(window=0.5))


def test_with_the_supervisor():
    # lqgdesign.tune.Supervisor in the loop, from an integrator (a small search to keep the
    # test short; margin 0 so that LQG-to-LQG swaps happen): the first update replaces the
    # integrator, every swap is bumpless by the criterion (0.4 s after over 2 s
    # before at most 1.5; measured 1.03 and 1.04 on this seed, 0.16 from the integrator),
    # and after the first swap the residual variance is near the minimum-variance bound
    # (measured 1.045 times it; 1.2 allows the 7 s estimate's scatter and a 4 s window's
    # design)
    n = 6000
    d, w = draw(n, seed=2)
    sup = lq.tune.Supervisor(interval=2.0, window=4.0, latency=0.5, margin=0.0,
                             design_options={"orders": (6, 8), "fine": False})
    run = lq.simulate(INTEGRATOR, d[:, 0], LOOP, noise=w[:, 0], supervisor=sup)
    table = run.updates
    np.testing.assert_allclose(table["time"], [4.0, 6.0, 8.0, 10.0, 12.0], rtol=0, atol=1e-12)
    assert table["trigger"][0] == "first" and set(table["trigger"][1:]) <= {"scheduled", "drift"}
    assert table["accepted"][0] and all(r for r in table["reason"])
    took = table["accepted"] & (table["time"] + 0.5 <= n / FS - 0.4)
    np.testing.assert_allclose(table["applied"][took], table["time"][took] + 0.5, rtol=0,
                               atol=1e-12)
    assert np.all(np.isnan(table["applied"][~table["accepted"]]))
    assert np.all(table["order"][table["accepted"]] >= 1)
    r = run.residual
    for i, t in enumerate(table["applied"][took]):
        k = int(round(t * FS))
        ratio = rms(r[k:k + 200]) / rms(r[k - 1000:k])
        assert ratio < (0.5 if i == 0 else 1.5)
    first = int(round(table["applied"][0] * FS))
    bound = lq.minimum_variance(MODEL, LOOP, NOISE_VAR)[0]
    assert np.mean(r[first + 250:] ** 2) < 1.2 * bound


def test_diverging_loop_stops_the_supervision_not_the_run():
    # an unstable integrator (gain 1.9 with a 2-frame delay): the record overflows, the
    # supervisor is not called on it again (a Telemetry refuses inf) and the run ends with
    # the simulator's one warning
    d, w = draw(4000, seed=1)
    sup = FixedSupervisor(interval=0.5, window=0.5)
    with pytest.warns(lq.UnstableLoopWarning, match="diverged"):
        run = lq.simulate(lq.integrator(1.9, fs=FS), d, LOOP, noise=w, supervisor=sup)
    assert not np.all(np.isfinite(run.residual))
    last = sup.observed[-1][0]
    assert last < 4000 and np.all(np.isfinite(run.measurement[:last]))
