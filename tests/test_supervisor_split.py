"""The supervisor of a two-actuator loop (the M5/M4 slow/fast split): Supervisor(actuators=,
split=), transfer_state of a split controller, simulate_split(..., supervisor=) and
``lqgdesign redesign`` with a split controller's file.

The case is the stationary MICADO tip-tilt (atmosphere, windshake, the 20/60/200 Hz lines)
at 500 Hz, a slow mirror of 5 Hz bandwidth and a fast one of 250 Hz (first order), split at
1 Hz; short runs and a small design search keep each test to a few seconds.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.cli import main
from lqgdesign.controllers import (
    from_rtc_form,
    split_filter,
    to_rtc_form,
    transfer_state,
    with_split,
)
from lqgdesign.controllers._transfer import shadow_matrices
from lqgdesign.disturbances import ScheduledVibration, micado_vibrations

CASE = "atm+windshake+vibrations"
FS = 500.0
SLOW, FAST = lq.Actuator(5.0), lq.Actuator(250.0)
SPLIT = split_filter(1.0, fs=FS)
OPTIONS = {"orders": (4, 8), "fine": False}


def scenario(duration, seed=1):
    return lq.scenarios.micado(CASE, duration=duration, seed=seed)


def split_integrator():
    return with_split(lq.integrator([0.4, 0.4], fs=FS), SPLIT)


NOISE_VAR = scenario(0.1).noise_var          # the case's WFS noise, per mode


def supervisor(**kw):
    args = {"interval": 6.0, "window": 8.0, "noise_var": NOISE_VAR,
            "actuators": (SLOW, FAST), "split": SPLIT, "design_options": OPTIONS} | kw
    return lq.tune.Supervisor(**args)


class Recording:
    """The supervisor, with the updates it gave kept (the delivered controllers)."""

    def __init__(self, sup, *, cold=False):
        self.sup, self.cold, self.updates = sup, cold, []

    def __getattr__(self, name):
        return getattr(self.sup, name)

    def update(self, telemetry, controller, *, valid=None):
        upd = self.sup.update(telemetry, controller, valid=valid)
        if self.cold and upd.accepted:
            upd = dataclasses.replace(upd, state=None)      # a zero state: a cold swap
        self.updates.append(upd)
        return upd


def rms(x):
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=0))


def telemetry_of(run, loop):
    return lq.Telemetry(run.measurement, run.correction, fs=FS, delay=loop.delay)


# ------------------------------------------------------------------ the supervised run
def test_supervised_split_run_swaps_to_the_exact_residual():
    sc = scenario(20.0)
    loop, nv = sc.loop, sc.noise_var
    sup = Recording(supervisor(latency=0.5))
    run = lq.simulate_split(split_integrator(), sc.d, loop, nv, slow=SLOW, fast=FAST, seed=2,
                            supervisor=sup)
    table = run.updates
    assert not table.flags.writeable
    # the first update at the end of the first window (8 s), taken over 0.5 s later
    assert table["time"][0] == 8.0 and np.all(np.diff(table["time"]) > 0)
    assert table["trigger"][0] == "first" and table["accepted"][0]
    assert table["applied"][0] == pytest.approx(8.5)
    first = sup.updates[0]
    new = first.controller
    assert new.noutputs == 4 and new.ninputs == 2                 # u_slow, u_fast per mode
    assert first.state.shape == (new.nstates,)
    # delivered with the supervisor's split: the same as splitting the design's controller
    ref = with_split(first.design.controller, SPLIT)
    f = np.exp(2j * np.pi * np.array([0.3, 3.0, 60.0]) / FS)
    np.testing.assert_allclose(new(f), ref(f), rtol=1e-9, atol=0)
    # the residual after the swap against the exact variance of the delivered controller
    # on the case's true PSD with its two mirrors (split_analysis, a Stein/PSD route that
    # never simulates), from 9 s to the next swap or the end. Measured on seeds 1 to 5:
    # simulated / exact 0.965 to 1.017 per mode over these 11 s (the residual's slow
    # atmospheric part scatters by a few %): 10 % allowed
    end = next((t for t in table["applied"][1:] if np.isfinite(t)), 20.0)
    k0, k1 = int(9.0 * FS), int(end * FS)
    exact = lq.analysis.split_analysis(new, sc.total_psd(), loop, nv, slow=SLOW,
                                       fast=FAST).residual_variance
    ratio = np.mean(run.residual[k0:k1] ** 2, axis=0) / exact
    assert np.all(np.abs(ratio - 1) < 0.10), ratio
    # near the one-actuator minimum variance, a lower bound for the loop with mirrors
    # (measured 1.03 to 1.08), and far below the split integrator it replaced (0.006)
    bound = lq.minimum_variance(sc.total_psd(), loop, nv)
    assert np.all(exact < 1.15 * bound), exact / bound
    integ = lq.analysis.split_analysis(split_integrator(), sc.total_psd(), loop, nv,
                                       slow=SLOW, fast=FAST).residual_variance
    assert np.all(exact < 0.02 * integ)
    # the guard scored the loop as run (the split controller with its mirrors): the
    # held-out prediction is the exact variance within the window's scatter (measured
    # 0.95 to 1.09 on seeds 1 to 5)
    assert np.all(np.abs(table["predicted"][0] / exact - 1) < 0.2)


@functools.cache
def cautious_start(seed):
    """A cautious split LQG: the models of a design from 4 s under the split integrator, at
    4 times its fudge (shared by the warm and the cold run of a seed)."""
    sc = scenario(4.0, seed=seed + 50)
    run0 = lq.simulate_split(split_integrator(), sc.d, sc.loop, sc.noise_var, slow=SLOW,
                             fast=FAST, seed=seed + 1)
    first = supervisor(window=4.0).update(telemetry_of(run0, sc.loop), split_integrator())
    return with_split(lq.controllers.hybrid(
        [lq.lqg(d.model, sc.loop, d.filter_noise_var, fudge=4.0 * d.fudge)
         for d in first.design.designs]), SPLIT)


def swap_bump(*, cold, seed):
    """A supervised split run from the cautious split LQG to the supervisor's, swapped at
    4 s: the residual rms of the 0.4 s after the swap over that of the 2 s before, per
    mode, and the rms after."""
    sc = scenario(4.4, seed=seed)
    sup = Recording(supervisor(interval=100.0, window=4.0, latency=0.0, margin=0.0),
                    cold=cold)
    run = lq.simulate_split(cautious_start(seed), sc.d, sc.loop, sc.noise_var, slow=SLOW,
                            fast=FAST, seed=seed + 2, supervisor=sup)
    assert run.updates["accepted"][0] and run.updates["applied"][0] == 4.0
    k = int(4.0 * FS)
    after = rms(run.residual[k:k + 200])
    return after / rms(run.residual[k - 1000:k]), after


def test_bumpless_swap_between_split_lqgs():
    # the criterion: the residual rms of the 0.4 s after an LQG-to-LQG swap over
    # that of the 2 s before, at most 1.5, with transfer_state's state (warm) at latency 0;
    # a cold swap (zero state: the estimator and its command buffer start from nothing, the
    # split filter from zero, so the slow mirror is commanded back to zero) shows what the
    # measure catches. Measured on seeds 3 to 5 (per mode): warm 0.90 to 1.11, cold 1.44 to
    # 4.0, the cold rms after the swap 1.46 to 3.95 times the warm one. A cold swap's bump
    # is the loop's free response to the state at the swap, so it varies with the seed:
    # the cold bounds are on the mean and the least over seeds 3 and 5 (2.0 to 3.95, mean
    # 2.8), the warm one on every mode. The new controller beats the cautious one on the
    # window by 2.8 and 6.7 % there (margin 0: the swap happens; not on seeds 6 and 7,
    # where the cautious one scores better)
    warm, excess = [], []
    for seed in (3, 5):
        ratio, warm_rms = swap_bump(cold=False, seed=seed)
        _, cold_rms = swap_bump(cold=True, seed=seed)
        warm.append(ratio)
        excess.append(cold_rms / warm_rms)
    assert np.max(warm) < 1.5, warm
    assert np.mean(excess) > 2.0 and np.min(excess) > 1.3, excess


def test_drift_update_of_a_split_loop():
    # a 118 Hz line (7 mas per axis, the default night's) switched on at 13 s under the
    # split LQG of the first update: the drift statistic fires, the first drift update
    # switches to the fallback at once (split, its loop with the mirrors |E| <= 1.5), the
    # second re-tunes the running models (each candidate split and scored with the mirrors,
    # the running split controller's own modes among them), then the design from the frames
    # since the change. Judged on the conditions frozen at 15 s with the mirrors
    # (split_analysis) against the minimum variance there; measured on the night's seeds 1
    # to 4: the first controller 18 to 22 times the bound, the fallback 5.2 to 5.6, the
    # re-tuned one 1.07 to 1.16, the drift design 1.05 to 1.22 (refused on seed 2)
    lines = [ScheduledVibration.from_vibration(p) for p in micado_vibrations(damping=0.001)]
    on = [(13.0, 0.0), (13.1, lq.scenarios.NIGHT_NEW_LINE_RMS)]
    lines.append(ScheduledVibration(118.0, 0.001, on, on))
    night = lq.scenarios.micado_night("stationary", duration=18.0, seed=1, lines=lines)
    sup = Recording(supervisor(latency=0.5))
    run = lq.simulate_split(split_integrator(), night.d, night.loop, night.noise_var,
                            slow=SLOW, fast=FAST, seed=2, supervisor=sup)
    assert run.updates["trigger"].tolist() == ["first", "drift", "drift", "drift"]
    assert run.updates["accepted"].all()
    fallback, retune, drift_design = sup.updates[1:]
    assert fallback.immediate and "fallback on the" in fallback.reason
    assert run.updates["applied"][1] == run.updates["time"][1]     # at once
    assert "re-tuned on the" in retune.reason and not retune.immediate
    model = night.frozen(15.0)[0]
    bound = lq.minimum_variance(model, night.loop, night.noise_var)
    exact = [lq.analysis.split_analysis(u.controller, model, night.loop, night.noise_var,
                                        slow=SLOW, fast=FAST).residual_variance / bound
             for u in sup.updates]
    assert all(u.controller.noutputs == 4 for u in sup.updates)
    assert np.all(exact[1] < 0.6 * exact[0]), exact
    assert np.all(exact[2] < 0.5 * exact[1]), exact
    assert np.all(exact[3] < 1.3), exact


def test_ideal_mirrors_give_the_one_actuator_supervised_run():
    # with ideal mirrors the correction of a split controller is its unsplit command
    # (u_slow + u_fast = u): the supervised split loop must then be simulate's supervised
    # loop of the unsplit controllers, update for update (the same telemetry, so the same
    # designs; the same times, takeovers and shadow runs) and frame for frame. Measured:
    # the residuals agree to 1e-13 of their scale over the run's swaps (margin 0); the guard's
    # scores differ by the rounding of the split's extra states
    sc = scenario(10.0, seed=2)
    ideal = lq.Actuator.ideal()
    w = np.random.default_rng(7).standard_normal(sc.d.shape) * np.sqrt(sc.noise_var)
    # two updates (5 s and 8 s): the integrator to an LQG, then an LQG to an LQG
    timing = {"interval": 3.0, "window": 5.0, "latency": 0.3, "margin": 0.0}
    split_run = lq.simulate_split(split_integrator(), sc.d, sc.loop, 0.0, slow=ideal,
                                  fast=ideal, noise=w,
                                  supervisor=supervisor(actuators=(ideal, ideal), **timing))
    plain = lq.tune.Supervisor(noise_var=NOISE_VAR, design_options=OPTIONS, **timing)
    run = lq.simulate(lq.integrator([0.4, 0.4], fs=FS), sc.d, sc.loop, noise=w,
                      supervisor=plain)
    a, b = split_run.updates, run.updates
    assert len(a) == 2 and a["accepted"].all()            # the swaps to compare
    for name in ("time", "applied", "accepted", "trigger", "order"):
        np.testing.assert_array_equal(a[name], b[name])
    np.testing.assert_allclose(a["predicted"], b["predicted"], rtol=1e-9)
    np.testing.assert_allclose(split_run.residual, run.residual, rtol=0,
                               atol=1e-9 * np.max(np.abs(run.residual)))
    np.testing.assert_allclose(split_run.correction, run.command, rtol=0,
                               atol=1e-9 * np.max(np.abs(run.command)))


def test_unsupervised_split_loop_is_unchanged_by_a_supervisor_that_never_updates():
    # a window longer than the run: no update, so the frame-by-frame supervised loop must be
    # the two-actuator loop of simulate_split's own routes (the LTI route without strokes,
    # the frame-by-frame one with them), to rounding
    sc = scenario(3.0)
    loop, nv = sc.loop, sc.noise_var
    w = np.random.default_rng(5).standard_normal(sc.d.shape) * np.sqrt(nv)
    for slow in (SLOW, lq.Actuator(5.0, stroke=30.0)):
        sup = supervisor(window=100.0, actuators=(slow, FAST))
        run = lq.simulate_split(split_integrator(), sc.d, loop, 0.0, slow=slow, fast=FAST,
                                noise=w, supervisor=sup)
        plain = lq.simulate_split(split_integrator(), sc.d, loop, 0.0, slow=slow, fast=FAST,
                                  noise=w)
        assert run.updates.shape == (0,) and sup.n_updates == 0
        for a, b in ((run.residual, plain.residual), (run.correction, plain.correction),
                     (run.command, plain.command), (run.position, plain.position)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * np.max(np.abs(b)))


# ------------------------------------------------------------------ transfer_state
def running_split_lqg(slow, fast, seed=1):
    """A split LQG (designed by one update) run on 4 s of the case: its record, its own
    state at the end (its recursion over the measurements, from zero) and the controller."""
    sc = scenario(6.0, seed=seed)
    loop, nv = sc.loop, sc.noise_var
    n0 = int(4.0 * FS)
    run0 = lq.simulate_split(split_integrator(), sc.d[:n0], loop, nv, slow=SLOW, fast=FAST,
                             seed=seed)
    ctrl = supervisor(window=4.0).update(telemetry_of(run0, loop), split_integrator()).controller
    run = lq.simulate_split(ctrl, sc.d[n0:], loop, nv, slow=slow, fast=fast, seed=seed + 1)
    A, B = np.asarray(ctrl.A), np.asarray(ctrl.B)
    x = np.zeros(A.shape[0])
    for yk in run.measurement:
        x = A @ x + B @ yk
    return telemetry_of(run, loop), x, ctrl, run


def test_transfer_state_reproduces_a_running_split_controller():
    # with ideal mirrors the correction is u_slow + u_fast, the command the split LQG's
    # buffer remembers: the shadow run on (y, c) is the controller's own recursion, so
    # transfer_state gives its state to rounding (a sum of 1000 products per entry)
    tel, x, ctrl, run = running_split_lqg(lq.Actuator.ideal(), lq.Actuator.ideal())
    got = transfer_state(ctrl, tel)
    np.testing.assert_allclose(got, x, rtol=0, atol=1e-10 * np.max(np.abs(x)))
    # the memory found is the head of each mode's command buffer, u_{k-1} (the rest of the
    # buffer shifts from it): one row per mode equal to the sum of its two outputs, fed by
    # that mode's correction
    A_o, B_y, B_u, C, D = shadow_matrices(ctrl)
    assert B_u.shape == (ctrl.nstates, 2) and C.shape == (4, ctrl.nstates)
    assert B_u.sum(axis=0).tolist() == [1.0, 1.0] and B_u.sum() == np.abs(B_u).sum()
    # the RTC form's state: the state of the file's controller (from_rtc_form), whose
    # x_k is the RTC s_{k-1}, the same shadow run
    A1, B1, C1 = to_rtc_form(ctrl)
    s0 = transfer_state(ctrl, tel, rtc=True)
    assert s0.shape == (ctrl.nstates + 4,)
    file_ctrl = from_rtc_form(A1, B1, C1, fs=FS)
    np.testing.assert_allclose(s0, transfer_state(file_ctrl, tel), rtol=0,
                               atol=1e-10 * np.max(np.abs(s0)))
    # s_{N-1} = [x_N; u_{N-1}]: the state, then the last (u_slow, u_fast) of each mode,
    # which the controller that ran the loop commanded
    np.testing.assert_allclose(s0[:-4], got, rtol=0, atol=0)
    np.testing.assert_allclose(s0[-4:], run.command[-1].reshape(4), rtol=0,
                               atol=1e-10 * np.max(np.abs(run.command)))


def test_transfer_state_of_a_split_controller_remembers_the_corrections():
    # with real mirrors the buffer holds the corrections c (what the POL needs), not the
    # controller's own total command: its head is the last correction exactly, and the
    # buffer's next state (delay 2) the one before
    tel, x, ctrl, run = running_split_lqg(SLOW, FAST)
    got = transfer_state(ctrl, tel)
    _, _, B_u, _, _ = shadow_matrices(ctrl)
    A = np.asarray(ctrl.A)
    c = run.correction
    for mode in (0, 1):
        head = int(np.flatnonzero(B_u[:, mode])[0])
        after = int(np.flatnonzero(A[:, head] == 1.0)[0])      # the shift x_{k+1} = u_{k-1}
        assert got[head] == c[-1, mode] and got[after] == c[-2, mode]
        # the controller's own state holds its own total command there, u_slow + u_fast
        own = run.command[:, mode].sum(axis=1)
        assert x[head] == pytest.approx(own[-1], rel=1e-9)
        assert x[after] == pytest.approx(own[-2], rel=1e-9)
    # the rest of the state (estimator, filter) follows from that: close to the running one
    # (the mirrors' lag is small against the disturbance), not equal
    assert np.max(np.abs(got - x)) < 0.2 * np.max(np.abs(x))


# ------------------------------------------------------------------ refusals
def test_split_controller_without_actuators_refused():
    sc = scenario(5.0)
    run = lq.simulate_split(split_integrator(), sc.d, sc.loop, sc.noise_var, slow=SLOW,
                            fast=FAST, seed=1)
    tel = telemetry_of(run, sc.loop)
    plain = lq.tune.Supervisor(interval=5.0, window=4.0, design_options=OPTIONS)
    with pytest.raises(lq.LqgDesignError, match=r"split controller .* Supervisor\(actuators="):
        plain.update(tel, split_integrator())
    # and in the simulator, before the run
    with pytest.raises(lq.LqgDesignError, match=r"Supervisor\(actuators=\(slow, fast\)"):
        lq.simulate_split(split_integrator(), sc.d, sc.loop, sc.noise_var, slow=SLOW,
                          fast=FAST, supervisor=plain)
    # a supervisor of other mirrors
    other = supervisor(actuators=(lq.Actuator(2.0), FAST))
    with pytest.raises(lq.LqgDesignError, match="same actuators"):
        lq.simulate_split(split_integrator(), sc.d, sc.loop, sc.noise_var, slow=SLOW,
                          fast=FAST, supervisor=other)
    # with actuators, a one-output controller is not the loop's
    with pytest.raises(lq.LqgDesignError, match="must be a split controller"):
        supervisor(window=4.0).update(tel, lq.integrator([0.4, 0.4], fs=FS))


def test_actuators_and_split_of_another_rate_refused():
    sc = scenario(5.0)
    run = lq.simulate_split(split_integrator(), sc.d, sc.loop, sc.noise_var, slow=SLOW,
                            fast=FAST, seed=1)
    tel = telemetry_of(run, sc.loop)
    # the split filter is built at a rate: at another one than the loop's it is refused at
    # the first window, which fixes the rate
    sup = supervisor(window=4.0, split=split_filter(1.0, fs=1000.0))
    with pytest.raises(lq.LqgDesignError, match="split runs at 1000 Hz but the telemetry at "
                                                "500 Hz"):
        sup.update(tel, split_integrator())
    # an Actuator is continuous; one whose bandwidth the loop's rate cannot discretise
    # (below ACTUATOR_MIN_BANDWIDTH fs = 5e-5 Hz at 500 Hz) is refused the same way
    sup = supervisor(window=4.0, actuators=(lq.Actuator(1e-5), FAST))
    with pytest.raises(lq.LqgDesignError, match=r"actuators \(slow\) cannot run at the "
                                                r"loop's 500 Hz"):
        sup.update(tel, split_integrator())
    # a later window at another rate is refused as for one actuator, the controller kept
    sup = supervisor(window=4.0)
    assert sup.update(tel, split_integrator()).accepted
    fast_tel = lq.Telemetry(tel.measurements, tel.commands, fs=1000.0, delay=2)
    with pytest.raises(lq.LqgDesignError, match="controller dt"):
        sup.update(fast_tel, with_split(lq.integrator([0.4, 0.4], fs=1000.0),
                                        split_filter(1.0, fs=1000.0)))
    upd = sup.update(fast_tel, split_integrator())
    assert not upd.accepted and "telemetry at 1000 Hz" in upd.reason


def test_split_filter_not_the_running_controllers_refused():
    # the supervisor delivers the new controller split by its split filter, which must be
    # the running controller's (a split controller does not carry it): u_slow must be
    # F (u_slow + u_fast); a filter 1 % off in cut-off, and a compensated split, are not
    sc = scenario(5.0)
    run = lq.simulate_split(split_integrator(), sc.d, sc.loop, sc.noise_var, slow=SLOW,
                            fast=FAST, seed=1)
    tel = telemetry_of(run, sc.loop)
    integ = lq.integrator([0.4, 0.4], fs=FS)
    for running in (with_split(integ, split_filter(1.01, fs=FS)),
                    with_split(integ, SPLIT, compensate=SLOW)):
        with pytest.raises(lq.LqgDesignError, match=r"split \(cut-off 1 Hz\) is not the "
                                                    "running controller's split filter"):
            supervisor(window=4.0).update(tel, running)


@pytest.mark.parametrize("kw, match", [
    ({"split": None}, "actuators and split go together"),
    ({"actuators": None}, "actuators and split go together"),
    ({"actuators": (SLOW,)}, r"actuators must be a pair \(slow, fast\)"),
    ({"actuators": (SLOW, 5.0)}, r"actuators must be a pair \(slow, fast\)"),
    ({"split": 1.0}, "split must be a SplitFilter"),
    ({"probe": "auto"}, "probe must be None with actuators"),
    ({"probe": lq.SineProbe(30.0)}, "probe must be None with actuators"),
])
def test_bad_actuators_refused(kw, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        supervisor(**kw)


# ------------------------------------------------------------------ command line
def test_redesign_of_a_split_controller_file(tmp_path, capsys):
    # a dump recorded under a split integrator (simulate records the correction, ideal
    # mirrors), its file, and redesign with the split's cut-off: NEW is split the same way
    # (outputs u_slow, u_fast), with the RTC state the split controller takes over with
    split = split_filter(5.0, fs=FS)
    prev, tel, new = tmp_path / "split.npz", tmp_path / "tel.npz", tmp_path / "new.npz"
    lq.controllers.save(with_split(lq.integrator(0.3, fs=FS, n_modes=2), split), prev,
                        delay=2)
    assert main(["simulate", str(prev), "--scenario", f"micado:{CASE}", "--duration", "2.5",
                 "--seed", "3", "-o", str(tel)]) == 0
    capsys.readouterr()
    assert main(["redesign", str(tel), "--previous", str(prev), "--split", "5", "-o",
                 str(new), "--quick"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("swap: ") and out.count("\n") == 1
    cf = lq.controllers.load(new)
    assert cf.split and cf.n_modes == 2
    record = lq.Telemetry.load(tel)
    np.testing.assert_allclose(cf.state, transfer_state(cf.controller, record), rtol=0,
                               atol=1e-10 * np.max(np.abs(cf.state)))
    # with ideal mirrors (as redesign takes them) on the case's true PSD: near the minimum
    # variance (measured 1.05 and 1.07 here, up to 1.17 on seeds 3 to 5 of the dump: a
    # 2.5 s record) and far below the split integrator's (1.5 %)
    sc = scenario(1.0, seed=0)
    ideal = {"slow": lq.Actuator.ideal(), "fast": lq.Actuator.ideal()}
    got = lq.analysis.split_analysis(cf.controller, sc.total_psd(), sc.loop, sc.noise_var,
                                     **ideal).residual_variance
    assert np.all(got < 1.3 * lq.minimum_variance(sc.total_psd(), sc.loop, sc.noise_var))
    integ = lq.analysis.split_analysis(lq.controllers.load(prev).controller, sc.total_psd(),
                                       sc.loop, sc.noise_var, **ideal).residual_variance
    assert np.all(got < 0.05 * integ)
    # without --split the file's filter is unknown; --split for a one-output file refused
    for argv, words in (([tel, "--previous", prev], "give its split filter's cut-off"),
                        ([tel, "--previous", prev, "--split", "0"], "--split must be"),
                        ([tel, "--previous", new, "--split", "300"], "--split must be")):
        code = main([str(a) for a in ["redesign", *argv, "-o", tmp_path / "n.npz"]])
        err = capsys.readouterr().err
        assert code == 2 and words in err, err
    one = tmp_path / "one.npz"
    lq.controllers.save(lq.integrator(0.3, fs=FS, n_modes=2), one, delay=2)
    code = main([str(a) for a in ["redesign", tel, "--previous", one, "--split", "5", "-o",
                                  tmp_path / "n.npz"]])
    assert code == 2 and "--split is for a split --previous" in capsys.readouterr().err
    assert not (tmp_path / "n.npz").exists()
