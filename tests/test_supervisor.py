"""The supervisor: per-mode re-design from a telemetry window, the guard, faults, og, drift.

Every test runs the real simulator on the MICADO tip-tilt case (or an exact vibration model)
and real designs with a small search (``SMALL``): an update of two modes on a 6 s window
takes about a second.
"""

import re

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.controllers import controller_matrices, hybrid
from lqgdesign.errors import LqgDesignError
from lqgdesign.tune import Supervisor

FS = 500.0
SMALL = {"orders": (4, 8, 16), "fudges": (0.3, 1.0, 3.0, 10.0), "fine": False}
N_WINDOW = 3000                      # 6 s at 500 Hz


def _integrator(m=2):
    return hybrid([lq.integrator(0.4, fs=FS) for _ in range(m)])


def _telemetry(run, loop, sl=slice(None)):
    return lq.Telemetry(run.measurement[sl], run.command[sl], fs=loop.fs, delay=loop.delay)


def _chunk(run, k):
    """The 0.1 s of ``run`` from frame ``k``, as the simulator feeds ``observe``."""
    return lq.Telemetry(run.measurement[k:k + 50], run.command[k:k + 50], fs=FS)


@pytest.fixture(scope="module")
def micado():
    """20 s of the MICADO case, 6 s of it under the integrator, and the first update."""
    sc = lq.scenarios.micado(duration=20.0, seed=11)
    run = lq.simulate(_integrator(), sc.d[:N_WINDOW], sc.loop, sc.noise_var, seed=2)
    sup = Supervisor(interval=5.0, window=6.0, design_options=SMALL)
    up = sup.update(_telemetry(run, sc.loop), _integrator())
    return sc, run, sup, up


def test_first_update_from_integrator_telemetry_is_accepted_near_the_bound(micado):
    sc, _, sup, up = micado
    assert up.accepted and up.trigger == "first" and up.reason.startswith("accepted")
    assert sup.loop.fs == FS and sup.loop.delay == 2
    psd = sc.total_psd()
    true = lq.residual_variance(up.controller, psd, sc.loop, sc.noise_var)
    ratio = true / lq.minimum_variance(psd, sc.loop, sc.noise_var)
    # 6 s of telemetry and a 12-candidate search: measured 1.03-1.04; a design that missed
    # the windshake or a vibration line would be at 2 or more
    assert np.all(ratio < 1.15), ratio
    # the integrator it replaces is 100 times worse on this case
    assert np.all(lq.residual_variance(_integrator(), psd, sc.loop, sc.noise_var) > 50 * true)
    # the predicted variance is a held-out replay of 1.8 s: its scatter on the windshake
    # and the lines is some 20 % (measured 0.9-1.1 of the exact variance)
    np.testing.assert_allclose(up.predicted, true, rtol=0.35)
    assert up.order.dtype == np.int64 and np.all(up.order > 0) and np.all(up.fudge > 0)
    # the bumpless state of the new controller over the window (no probe)
    np.testing.assert_array_equal(
        up.state, lq.controllers.transfer_state(up.controller, _telemetry(micado[1], sc.loop)))
    assert isinstance(up.design, lq.tune.HybridDesign) and len(up.design.designs) == 2
    assert lq.controllers.is_decoupled(up.controller)
    np.testing.assert_array_equal(up.og_est, [1.0, 1.0])
    assert up.probe is None and sup.probe is None
    with pytest.raises(ValueError):
        up.predicted[0] = 0.0            # read-only


def test_the_next_update_is_warm_started_from_the_running_designs(micado):
    sc, _, sup, first = micado
    # the next window, recorded under the accepted controller
    run = lq.simulate(first.controller, sc.d, sc.loop, sc.noise_var, seed=8)
    up = sup.update(_telemetry(run, sc.loop, slice(N_WINDOW, 2 * N_WINDOW)), first.controller)
    assert up.trigger == "scheduled" and up.design is not None, up.reason
    for des, prev in zip(up.design.designs, first.design.designs, strict=True):
        # design(previous=) searched the neighbourhood of the previous order only: its
        # neighbours a factor 1.25 away, continued twice at most while an end is the best
        assert set(des.candidates["stage"]) == {"warm"}
        span = 1.25 ** 3 * 1.1
        assert all(prev.order / span <= o <= prev.order * span
                   for o in des.candidates["order"]), (prev.order, des.candidates["order"])
    # same conditions: the held-out scores of the two are within their scatter
    assert 0.7 < np.sum(up.predicted) / np.sum(first.predicted) < 1.4


def test_previous_warm_starts_the_first_update(micado):
    sc, run, _, first = micado
    tel = _telemetry(run, sc.loop)
    d0, d1 = first.design.designs
    # the running controller's designs, one as a Design and one as a controller file's
    # header gives it (previous_from_header): the first update searches their
    # neighbourhoods only, as design(previous=) does
    header = {"KIND2": "LQG", "ORDER2": d1.order, "HORIZ2": d1.horizon, "FUDGE2": d1.fudge}
    previous = [d0, lq.tune.previous_from_header(header, 1)]
    sup = Supervisor(interval=5.0, window=6.0, design_options=SMALL, previous=previous)
    assert sup.designs is None
    up = sup.update(tel, first.controller)
    assert up.trigger == "first" and up.design is not None, up.reason
    for des, prev in zip(up.design.designs, (d0, d1), strict=True):
        assert set(des.candidates["stage"]) == {"warm"}
        span = 1.25 ** 3 * 1.1           # the neighbours, continued twice at most
        assert all(prev.order / span <= o <= prev.order * span
                   for o in des.candidates["order"]), (prev.order, des.candidates["order"])
    # None for a mode: its full search (the coarse stage), the other warm
    sup = Supervisor(interval=5.0, window=6.0, design_options=SMALL,
                     previous=(None, previous[1]))
    up = sup.update(tel, first.controller)
    stages = [set(d.candidates["stage"]) for d in up.design.designs]
    assert "warm" not in stages[0] and stages[1] == {"warm"}, stages
    # a refused update keeps the warm start: the running controller is still previous's
    sup = Supervisor(interval=5.0, window=6.0, design_options=SMALL, previous=previous,
                     margin=0.9)
    for trigger in ("first", "scheduled"):
        up = sup.update(tel, first.controller)
        assert up.trigger == trigger and not up.accepted and sup.designs is None, up.reason
        assert all(set(d.candidates["stage"]) == {"warm"} for d in up.design.designs)
    # without previous the first update is a full search in every mode
    assert all("warm" not in set(d.candidates["stage"]) for d in first.design.designs)


@pytest.mark.parametrize("previous, match", [
    ({"order": 4, "horizon": 0, "fudge": 1.0}, "sequence of one entry per mode"),
    ("abc", "sequence of one entry per mode"),
    (3, "sequence of one entry per mode"),
    ([1.0, None], r"previous\[0\]: previous must be None, a Design or a mapping"),
    ([None, {"order": 4}], r"previous\[1\]: .*missing \['fudge'\]"),
    ([{"order": 0, "fudge": 1.0}], r"previous\[0\]: previous order must be"),
    ([{"order": 4, "fudge": -1.0}], r"previous\[0\]: previous fudge must be finite and > 0"),
    ([{"order": 4, "fudge": 1.0, "gain": 1}], r"unknown \['gain'\]"),
])
def test_bad_previous_refused(previous, match):
    with pytest.raises(LqgDesignError, match=match):
        Supervisor(interval=5.0, window=6.0, previous=previous)


def test_previous_of_another_method_or_number_of_modes_refused(micado):
    sc, run, _, first = micado
    designs = list(first.design.designs)
    with pytest.raises(LqgDesignError, match=r"previous\[0\]: .*method='ar'"):
        Supervisor(interval=5.0, window=6.0, previous=designs,
                   design_options={"method": "ar"})
    # checked against the first window's modes: a programming error, raised
    sup = Supervisor(interval=5.0, window=6.0, previous=designs[:1])
    with pytest.raises(LqgDesignError, match="one entry .* per mode: 2 at the first window, "
                                             "got 1"):
        sup.update(_telemetry(run, sc.loop), _integrator())


def test_og_range_guard(micado):
    sc, run, _, _ = micado
    tel = _telemetry(run, sc.loop)
    # an LQG near the bound has a finite gain margin: over a wide og_range the guard
    # refuses it, naming the margins it has (checked here with analysis.margins)
    sup = Supervisor(interval=5.0, window=6.0, og_range=(0.2, 5.0), design_options=SMALL)
    up = sup.update(tel, _integrator())
    assert not up.accepted and "not over og_range (0.2, 5)" in up.reason, up.reason
    mg = lq.analysis.margins(up.design.controller, sc.loop)
    assert min(g.gain_margin_upper for g in mg) < 5.0 or max(
        g.gain_margin_lower for g in mg) > 0.2
    # a narrow one it passes
    sup = Supervisor(interval=5.0, window=6.0, og_range=(0.9, 1.1), design_options=SMALL)
    up = sup.update(tel, _integrator())
    assert up.accepted, up.reason
    mg = lq.analysis.margins(up.controller, sc.loop)
    assert all(g.gain_margin_lower < 0.9 and g.gain_margin_upper > 1.1 for g in mg)


def test_guard_refuses_a_worse_design_and_keeps_the_running_optimal_lqg():
    # the running controller is the LQG on the exact model, at the bound; the new design is
    # forced to a fudge of 1e4 (a filter that hardly trusts the measurements)
    loop = lq.Loop(FS, 2)
    model = lq.DisturbanceModel.vibration(30.0, 0.02, 5.0, fs=FS) \
        + lq.DisturbanceModel.vibration(2.0, 0.5, 8.0, fs=FS)
    nv = 0.5
    best = lq.lqg(model, loop, nv)
    d = model.simulate(N_WINDOW, seed=3)
    run = lq.simulate(best, d, loop, nv, seed=4)
    sup = Supervisor(interval=5.0, window=6.0, noise_var=nv, margin=0.02,
                     design_options={"orders": (4, 8), "fudges": (1e4,), "fine": False})
    up = sup.update(_telemetry(run, loop), best)
    assert not up.accepted and up.controller is None and up.state is None
    assert up.reason.startswith("refused: held-out score") and "(1 - 0.02)" in up.reason
    new, running = up.scores
    assert new >= 0.98 * running
    # the scores are the replay of each controller on the window's POL (mean removed, no
    # glitch in it), averaged over the held-out 30 % after warming up on the rest, summed
    # over the modes: recomputed here from the telemetry; the same arithmetic in another
    # order, so equal to rounding
    tel = _telemetry(run, loop)
    pol = tel.pol() - tel.pol().mean(axis=0)
    start = pol.shape[0] - round(lq.tune.DESIGN_HOLDOUT * pol.shape[0])
    want = [np.sum(lq.analysis.replay_variance(c, pol, loop, nv, start=start))
            for c in (up.design.controller, best)]
    np.testing.assert_allclose(up.scores, want, rtol=1e-10)
    # and the numbers of the reason, to its 4 digits
    assert f"new {new:.4g} vs running {running:.4g}" in up.reason
    with pytest.raises(ValueError):
        up.scores[0] = 0.0               # read-only
    # the new design was made and recorded even though refused
    assert up.order[0] in (4, 8) and up.fudge[0] == 1e4 and isinstance(up.design, lq.Design)
    # predicted: the running LQG's held-out replay, against its exact variance (1.8 s of a
    # 30 Hz line of damping 0.02: about 10 % scatter)
    exact = lq.residual_variance(best, model, loop, nv)
    np.testing.assert_allclose(up.predicted, exact, rtol=0.3)
    assert sup.designs is None            # nothing accepted: no running design


def test_scaled_controller_is_the_lqg_with_og_model_and_reaches_the_og_aware_bound():
    # og = 1.6 true; a probe measures it; the POL is reconstructed with the estimate, the
    # design is made in those units and the controller's input is divided by og_est
    loop = lq.Loop(FS, 2)
    og = 1.6
    # the window: frames 777 on of the run, whose probe (phases 0.3 and -1 rad) started
    # at frame 0
    sc = lq.scenarios.micado(duration=(N_WINDOW + 777) / FS, seed=21)
    probe = lq.SineProbe(95.0, 1.0, phase=(0.3, -1.0))
    run = lq.simulate(_integrator(), sc.d, loop.with_og(og), sc.noise_var, seed=5,
                      probe=probe)
    tel = _telemetry(run, loop, slice(777, None))
    sup = Supervisor(interval=5.0, window=6.0, probe=probe, noise_var=sc.noise_var,
                     design_options=SMALL)
    up = sup.update(tel, _integrator())
    assert up.accepted, up.reason
    # og within its precision: the Cramer-Rao bound of the probe on this loop (which the
    # estimator reaches) is about 1 %; 4 sigma
    crb = lq.analysis.og_crb(_integrator(), sc.total_psd(), loop.with_og(og), sc.noise_var,
                             probe, n_steps=N_WINDOW)
    assert np.all(np.abs(up.og_est - og) < 4 * crb), (up.og_est, crb)
    assert "og " in up.reason
    # the og_model convention of lqg(): dividing the input by og_est is the LQG whose filter
    # assumes og_model = og_est on a measurement noise og_est^2 times the POL's
    for i, des in enumerate(up.design.designs):
        want = lq.lqg(des.model, loop, des.filter_noise_var * up.og_est[i] ** 2,
                      fudge=des.fudge, og_model=up.og_est[i])
        sub = lq.controllers._base.mode_matrices(*controller_matrices(up.controller), i)
        for a, b in zip(sub, controller_matrices(want), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.max(np.abs(b)))
    # and on the true loop (og 1.6) it sits at the og-aware bound; without the scaling
    # the same design would run at og 1.6 / 1: far from it (or unstable)
    psd = sc.total_psd()
    true = lq.residual_variance(up.controller, psd, loop.with_og(og), sc.noise_var)
    bound = lq.analysis.og_bound(psd, loop, sc.noise_var, [og])[0]
    assert np.all(true / bound < 1.2), true / bound
    unscaled = lq.residual_variance(up.design.controller, psd, loop.with_og(og), sc.noise_var)
    assert np.all(~np.isfinite(unscaled) | (unscaled > 1.3 * true))
    # the bumpless state: transfer_state with the probe's samples, their phase read off the
    # commands (the window does not say it starts at the probe's frame 777). The phase is
    # estimated against a line some 30 times above the commands' spectrum: a few mrad, and
    # the state differs by that fraction of the probe's share of it (measured 1e-4)
    want = lq.controllers.transfer_state(up.controller, tel, probe=probe, start=777)
    np.testing.assert_allclose(up.state, want, rtol=0, atol=1e-2 * np.max(np.abs(want)))
    # without the probe taken out, the command memory would be off by the probe (1 mas)
    raw = lq.controllers.transfer_state(up.controller, tel)
    assert np.max(np.abs(raw - want)) > 0.3


def test_auto_probe_costs_one_percent_of_the_residual():
    sc = lq.scenarios.micado(duration=N_WINDOW / FS, seed=31)
    loop = sc.loop
    run = lq.simulate(_integrator(), sc.d, loop, sc.noise_var, seed=6)
    sup = Supervisor(interval=5.0, window=6.0, probe="auto", noise_var=sc.noise_var,
                     design_options=SMALL)
    assert sup.probe is None
    up = sup.update(_telemetry(run, loop), _integrator())
    assert up.accepted and isinstance(up.probe, lq.SineProbe) and sup.probe is up.probe
    # the probe's own part of the residual, by superposition: two long runs of the new
    # controller on the same disturbance and noise, with and without the probe
    d = lq.scenarios.micado(duration=30.0, seed=32).d
    w = np.random.default_rng(7).standard_normal(d.shape) * np.sqrt(sc.noise_var)
    r0 = lq.simulate(up.controller, d, loop, noise=w).residual
    r1 = lq.simulate(up.controller, d, loop, noise=w, probe=up.probe).residual
    added = np.mean((r1 - r0)[1000:] ** 2, axis=0)
    resid = lq.residual_variance(up.controller, sc.total_psd(), loop, sc.noise_var)
    # PROBE_COST is 1 % of the design model's predicted residual; the true residual is
    # within some 10 % of it, and the run's sine power is exact to 1 %
    np.testing.assert_allclose(added / resid, lq.tune.PROBE_COST, rtol=0.25)


def test_rate_delay_or_modes_change_refused_and_the_loop_kept(micado):
    sc, run, sup, first = micado
    n_before = sup.n_updates
    for fs, delay in ((1000.0, 2), (FS, 3)):
        tel = lq.Telemetry(run.measurement, run.command, fs=fs, delay=delay)
        ctrl = _integrator() if fs == FS else hybrid(
            [lq.integrator(0.4, fs=fs) for _ in range(2)])
        if fs != FS:
            # a controller at another rate than the loop's is a programming error
            with pytest.raises(LqgDesignError, match="dt|rate|fs"):
                sup.update(tel, ctrl)
            ctrl = _integrator()
        up = sup.update(tel, ctrl)
        assert not up.accepted and up.controller is None
        assert "refused" in up.reason and f"delay {delay}" in up.reason
        assert np.all(np.isnan(up.predicted)) and up.design is None
    assert sup.loop == lq.Loop(FS, 2) and sup.n_updates == n_before + 3
    with pytest.raises(LqgDesignError, match="telemetry"):
        sup.update(run, _integrator())
    with pytest.raises(LqgDesignError, match="controller"):
        sup.update(_telemetry(run, sc.loop), "integrator")


def test_lost_frames_skip_the_window(micado):
    sc, run, sup, first = micado
    tel = _telemetry(run, sc.loop)
    valid = np.ones(tel.n_steps, dtype=bool)
    valid[1234:1240] = False
    up = sup.update(tel, first.controller, valid=valid)
    assert not up.accepted and up.controller is None and up.design is None
    assert "6 lost frame(s)" in up.reason and "frame 1234" in up.reason
    assert "running controller kept" in up.reason
    assert np.all(np.isnan(up.scores))       # nothing replayed
    with pytest.raises(LqgDesignError, match="valid"):
        sup.update(tel, first.controller, valid=valid[:-1])
    with pytest.raises(LqgDesignError, match="valid"):
        sup.update(tel, first.controller, valid=valid.astype(float))


def test_failing_design_recorded_and_running_kept(micado):
    sc, run, _, first = micado
    tel = _telemetry(run, sc.loop)
    # orders far beyond what 2100 training samples allow: no candidate can be built
    sup = Supervisor(interval=5.0, window=6.0, design_options={"orders": (900,), "fine": False})
    up = sup.update(tel, _integrator())
    assert not up.accepted and up.controller is None
    assert up.reason.startswith("design of mode 0 failed") and "running controller kept" \
        in up.reason
    # the running integrator's replay is still known: replaying the POL through the loop
    # that recorded it gives back the recorded residual of the held-out frames (POL rows
    # 2099 on, frames 2100 to 2998), up to the noise terms (noise variance 0.017 against
    # residuals of 1000 mas^2) and the mean the design removes (which an integrator rejects)
    recorded = np.mean(run.residual[2100:2999] ** 2, axis=0)
    np.testing.assert_allclose(up.predicted, recorded, rtol=0.02)
    # no new controller: its score unknown, the running one's the sum of its replays
    assert np.isnan(up.scores[0]) and up.scores[1] == np.sum(up.predicted)
    # a step in the measurements: design() refuses it; recorded, not raised
    y = run.measurement.copy()
    y[2000:, 1] += 1e4
    up = sup.update(lq.Telemetry(y, run.command, fs=FS, delay=2), _integrator())
    assert not up.accepted and "window skipped" in up.reason and "step" in up.reason
    # a single glitch is repaired and counted, and the update goes on
    sup = Supervisor(interval=5.0, window=6.0, design_options=SMALL)
    y = run.measurement.copy()
    y[1500, 0] += 5e3
    up = sup.update(lq.Telemetry(y, run.command, fs=FS, delay=2), _integrator())
    assert up.accepted and "1 glitch sample(s) repaired" in up.reason


def test_drift_fires_on_a_line_and_stays_quiet_on_a_stationary_record(micado):
    sc, _, _, _ = micado
    loop = sc.loop
    run = lq.simulate(_integrator(), sc.d[:N_WINDOW], loop, sc.noise_var, seed=2)

    def supervised():
        sup = Supervisor(interval=5.0, window=6.0, design_options=SMALL)
        up = sup.update(_telemetry(run, loop), _integrator())
        assert up.accepted
        return sup, up

    def feed(sup, ctrl, d, start):
        # the new controller run from frame 0 (a swap without transient), fed to observe
        # in 0.1 s chunks from `start` on; the times (s) at which it returned True
        r = lq.simulate(ctrl, d, loop, sc.noise_var, seed=9)
        fired = []
        for k in range(start, d.shape[0] - 49, 50):
            if sup.observe(_chunk(r, k)):
                fired.append((k + 50) / FS)
        return fired

    # stationary: 18 s of the same night, no alarm (1 per hour is the design rate; the
    # measured rate is lower, none in two simulated hours)
    sup, up = supervised()
    assert feed(sup, up.controller, sc.d, 1000) == []
    # a 118 Hz line of 2 mas rms switched on at 10 s: detected within 0.5 s (measured
    # 0.1 s) and dated to the start of the 0.5 s span that showed it
    line = lq.DisturbanceModel.vibration(118.0, 0.001, 2.0, fs=FS)
    d = sc.d.copy()
    d[5000:] += np.column_stack([line.simulate(d.shape[0], seed=s)[:, 0]
                                 for s in (7, 8)])[5000:]
    assert len(feed(sup, up.controller, d, 1000)) == 1      # once, until an update
    sup, up = supervised()
    r = lq.simulate(up.controller, d, loop, sc.noise_var, seed=9)
    fired, updates, hints, running, first_designs = [], [], [], up.controller, sup.designs
    for k in range(1000, d.shape[0] - 49, 50):
        if sup.observe(_chunk(r, k)):
            fired.append((k + 50) / FS)
            updates.append(sup.update(_telemetry(r, loop, slice(k + 50 - N_WINDOW, k + 50)),
                                      running))
            hints.append(sup._retuned)
            if updates[-1].accepted:
                running = updates[-1].controller
            if len(fired) == 3:
                break
    psd = sc.total_psd()
    new = lq.models.Psd(psd.freqs, psd.values + line.psd(psd.freqs).reshape(-1, 1), FS)
    v_old = lq.residual_variance(up.controller, new, loop, sc.noise_var)
    # detected within 0.2 s of the line (measured in its first 0.1 s chunk, the statistic
    # 1.2 % above the threshold there, so the next chunk is allowed), and dated to its
    # onset (frame 5000) to within a chunk by the change point of the span
    assert 10.0 < fired[0] <= 10.2, fired
    assert abs(sup._onset - 4000) <= 50, sup._onset        # observe counts from frame 1000
    # the first drift update: the fallback, at once (computed with the first design)
    first = updates[0]
    assert first.trigger == "drift" and first.immediate and first.accepted, first.reason
    assert "fallback on the" in first.reason, first.reason
    fb_margins = lq.analysis.margins(first.controller, loop)
    assert all(g.modulus_margin >= 1 / lq.tune.FALLBACK_PEAK - 1e-9 for g in fb_margins)
    # it is the first design's model at a larger fudge: |E| <= 1.5 everywhere, and the
    # smallest such fudge of the 10^(1/4) ladder from the design's own (at the rung below,
    # |E| exceeds 1.5; the first LQG's own peaks are 3.5 and 3.9)
    for i, des in enumerate(first_designs):
        assert first.fudge[i] > des.fudge and first.order[i] == des.order
        below = lq.lqg(des.model, loop, des.filter_noise_var, fudge=first.fudge[i] / 10**0.25)
        assert lq.analysis.margins(below, loop)[0].modulus_margin < 1 / lq.tune.FALLBACK_PEAK
    # which amplifies the line less than the running LQG (measured 37 and 40 mas^2
    # against 64 and 75; the bound is 18)
    v_fb = lq.residual_variance(first.controller, new, loop, sc.noise_var)
    assert np.all(v_fb < 0.75 * v_old), (v_fb, v_old)
    # retune_wait (0.3 s) after the onset: the re-tune, which finds the line (measured 18.8
    # and 19.8 mas^2)
    second = updates[1]
    assert 10.0 + lq.tune.RETUNE_WAIT <= fired[1] <= 10.1 + lq.tune.RETUNE_WAIT + 0.1, fired
    assert second.trigger == "drift" and not second.immediate, second.reason
    assert "re-tuned on the" in second.reason and "line 11" in second.reason, second.reason
    # the line's frequency to a quarter of the periodogram's bin of the frames since the
    # change (194 frames: 0.64 Hz; measured 117.9 Hz on both modes)
    freqs = [float(x) for x in re.findall(r"line ([0-9.]+) Hz", second.reason)]
    assert len(freqs) == 2 and np.all(np.abs(np.array(freqs) - 118.0) < 0.65), freqs
    assert second.accepted, second.reason
    v_re = lq.residual_variance(second.controller, new, loop, sc.noise_var)
    assert np.all(v_re < 0.8 * v_fb), (v_re, v_fb)
    # drift_wait after the onset, the design from the frames since the change only
    wait = lq.tune.DRIFT_WAIT
    assert 10.0 + wait <= fired[2] <= 10.1 + wait + 0.1, fired
    third = updates[2]
    assert third.trigger == "drift", third.reason
    assert "frames since the change" in third.reason, third.reason
    # it was warm-started from the re-tune: two more states for the line, the re-tune's
    # fudge (the warm search screens that order first)
    for i, des in enumerate(first_designs):
        assert hints[1][i] == (des.order + 2, second.fudge[i]), hints[1]
        assert des.order + 2 in third.design.designs[i].candidates["order"]
    # the controller that runs after it knows the line (its own if the guard accepts it,
    # as measured, else the re-tune's): on the new conditions it beats the first LQG by far
    final = third.controller if third.accepted else second.controller
    v_new = lq.residual_variance(final, new, loop, sc.noise_var)
    assert np.all(v_new < 0.5 * v_old), (v_new, v_old)
    # the trigger of the next one is "scheduled"
    lost = np.ones(N_WINDOW, dtype=bool)
    lost[-100] = False                     # a skipped window: a quick update
    tel = _telemetry(r, loop, slice(0, N_WINDOW))
    assert sup.update(tel, up.controller, valid=lost).trigger == "scheduled"


def _line_switched_on(sc, rms, **options):
    """A supervisor's first update on 6 s of integrator telemetry of the case ``sc``, and
    the loop of its controller on the case with a 118 Hz line of ``rms`` mas per axis
    switched on at 10 s (frame 5000)."""
    run = lq.simulate(_integrator(), sc.d[:N_WINDOW], sc.loop, sc.noise_var, seed=2)
    sup = Supervisor(interval=5.0, window=6.0, design_options=SMALL, **options)
    up = sup.update(_telemetry(run, sc.loop), _integrator())
    line = lq.DisturbanceModel.vibration(118.0, 0.001, rms, fs=FS)
    d = sc.d.copy()
    d[5000:] += np.column_stack([line.simulate(d.shape[0], seed=s)[:, 0]
                                 for s in (7, 8)])[5000:]
    return sup, up, lq.simulate(up.controller, d, sc.loop, sc.noise_var, seed=9)


def test_change_point_dates_a_step_in_variance():
    # white Gaussian series whose variance steps from 1 to 9 at row k0 of a 250-row span
    # (50 rows after it at k0 = 200, the case of a detection in the first 0.1 s chunk):
    # the likelihood ratio's maximum dates it to a few rows. Measured on 200 draws each:
    # median error 0 to 1 row, 95th percentile 6, at most 16 (the first squared samples
    # after the step can be small by chance, a chi-square of one degree of freedom). The
    # bounds: twice those. A series with no step gives a row anywhere, never an error
    from lqgdesign.tune._supervisor import _change_point
    rng = np.random.default_rng(4)
    for k0 in (10, 120, 200):
        err = np.array([abs(_change_point((rng.standard_normal(250)
                                           * np.where(np.arange(250) < k0, 1.0, 3.0)) ** 2)
                            - k0) for _ in range(200)])
        assert np.median(err) <= 2 and np.percentile(err, 95) <= 12 and err.max() <= 32, k0
    assert 0 <= _change_point(rng.standard_normal(250) ** 2) < 250
    assert _change_point(np.full(50, 0.5)) == 0          # no rise: nothing to date


def test_peak_rejection_is_the_inverse_modulus_margin(micado):
    # the fallback's peak |E| (a grid of 1001 points refined between the neighbours of its
    # largest) against analysis.margins' modulus margin (a 20 001-point grid refined by a
    # bounded minimisation): the same peak to 1e-5, on the first LQG, its fallback and an
    # integrator; an unstable loop's is inf
    from lqgdesign.tune._supervisor import _peak_rejection
    sc, _, sup, up = micado
    loop = sc.loop
    ctrls = [up.controller, sup._make_fallback(sup.designs)[0], lq.integrator(0.4, fs=FS)]
    for ctrl in ctrls:
        A, B, C, D = controller_matrices(ctrl)
        for i, g in enumerate(lq.analysis.margins(ctrl, loop)):
            mode = lq.controllers._base.as_statespace(
                *lq.controllers._base.mode_matrices(A, B, C, D, i), FS)
            np.testing.assert_allclose(_peak_rejection(mode, loop), 1 / g.modulus_margin,
                                       rtol=1e-5)
    assert _peak_rejection(lq.integrator(1.2, fs=FS), loop) == np.inf


def test_a_refused_update_leaves_no_blind_span(micado):
    # the drift statistic keeps the frames the running controller has run through a
    # refused update (it goes on running): a strong line right after one is detected in
    # the first 0.1 s chunk, not only once a new span has filled (0.5 s)
    sc, _, _, _ = micado
    loop = sc.loop
    sup, up, r = _line_switched_on(sc, 4.0)

    for k in range(3000, 5000, 50):
        assert not sup.observe(_chunk(r, k))
    # an update the guard refuses (margin 0.99: a new controller must be 100 times better)
    sup.margin = 0.99
    refused = sup.update(_telemetry(r, loop, slice(2000, 5000)), up.controller)
    assert not refused.accepted and "refused: held-out score" in refused.reason
    assert sup.observe(_chunk(r, 5000))
    # the fallback computed with the first update, at once
    sup.margin = 0.02
    assert sup.update(_telemetry(r, loop, slice(2050, 5050)), up.controller).immediate


def test_the_steps_after_a_detection_survive_a_skipped_window(micado):
    # the re-tune's window has a lost frame: that update is skipped, and the re-tune is due
    # again at the next chunk (the fallback running meanwhile); the drift design is then
    # due drift_wait after the change. A detection drops the predictions of before the
    # change: the drift design's own (from the frames since the change) replaces them, and
    # nothing is tested until it has taken over (latency 1 s), although the recorded loop
    # still amplifies the line (the old prediction would fire at once)
    sc, _, _, _ = micado
    loop = sc.loop
    sup, up, r = _line_switched_on(sc, 4.0, latency=1.0)

    def fed(k):
        return sup.observe(_chunk(r, k))

    def window(end):
        return _telemetry(r, loop, slice(end - N_WINDOW, end))

    k = next(k for k in range(3000, 6000, 50) if fed(k)) + 50
    assert sup.update(window(k), up.controller).immediate
    assert sup._pred is None and sup._next is None
    k = next(k for k in range(k, 7000, 50) if fed(k)) + 50
    lost = np.ones(N_WINDOW, dtype=bool)
    lost[-10] = False
    skipped = sup.update(window(k), up.controller, valid=lost)
    assert not skipped.accepted and "lost frame" in skipped.reason
    assert fed(k) and "re-tuned on the" in sup.update(window(k + 50), up.controller).reason
    k = next(k for k in range(k + 50, 8000, 50) if fed(k)) + 50
    assert abs((k - 3000 - sup._onset) / FS - lq.tune.DRIFT_WAIT) <= 0.1, k   # fed from 3000
    drift_design = sup.update(window(k), up.controller)
    assert "frames since the change" in drift_design.reason and drift_design.accepted
    assert sup._pred is not None                # predicted from the frames since the change
    assert not any(fed(j) for j in range(k, k + 500, 50))


def test_without_fallback_the_retune_waits_for_the_new_line(micado):
    # fallback=False: the detection is the same, and the first drift update is the re-tune,
    # due retune_wait after the change's date (not at the detection, when the line has
    # been seen for a chunk only), which finds the line
    sc, _, _, _ = micado
    loop = sc.loop
    sup, up, r = _line_switched_on(sc, 2.0, fallback=False, retune_wait=0.4)
    fired = None
    for k in range(3000, 6000, 50):
        if sup.observe(_chunk(r, k)):
            fired = k + 50
            break
    assert fired is not None and 5000 + 0.4 * FS <= fired <= 5000 + 0.6 * FS, fired
    retune = sup.update(_telemetry(r, loop, slice(fired - N_WINDOW, fired)), up.controller)
    assert not retune.immediate and "re-tuned on the" in retune.reason, retune.reason
    freqs = [float(x) for x in re.findall(r"line ([0-9.]+) Hz", retune.reason)]
    assert freqs and np.all(np.abs(np.array(freqs) - 118.0) < 1.0), retune.reason
    with pytest.raises(LqgDesignError, match="fallback"):
        Supervisor(interval=5.0, window=6.0, fallback=1)
    with pytest.raises(LqgDesignError, match="retune_wait"):
        Supervisor(interval=5.0, window=6.0, retune_wait=0.0)


def test_observe_before_the_first_update_and_without_drift():
    tel = lq.Telemetry(np.ones((50, 2)), np.zeros((50, 2)), fs=FS)
    assert Supervisor(interval=5.0, window=6.0).observe(tel) is False
    with pytest.raises(LqgDesignError, match="telemetry_chunk"):
        Supervisor(interval=5.0, window=6.0).observe(np.ones((50, 2)))


@pytest.mark.parametrize("kwargs, match", [
    ({"interval": 0.0, "window": 6.0}, "interval"),
    ({"interval": 5.0, "window": -1.0}, "window"),
    ({"interval": 5.0, "window": 6.0, "latency": -0.1}, "latency"),
    ({"interval": 5.0, "window": 6.0, "margin": 1.0}, "margin"),
    ({"interval": 5.0, "window": 6.0, "probe": "sine"}, "probe"),
    ({"interval": 5.0, "window": 6.0, "og_range": (2.0, 1.0)}, "og_range"),
    ({"interval": 5.0, "window": 6.0, "noise_var": -1.0}, "noise_var"),
    ({"interval": 5.0, "window": 6.0, "drift": "yes"}, "drift"),
    ({"interval": 5.0, "window": 6.0, "design_options": {"fs": 500.0}}, "design_options"),
])
def test_bad_options_refused(kwargs, match):
    with pytest.raises(LqgDesignError, match=match):
        Supervisor(**kwargs)


def test_window_shorter_than_the_design_minimum_refused_at_the_first_window(micado):
    sc, run, _, _ = micado
    sup = Supervisor(interval=5.0, window=2.0)            # 1000 frames < 1026
    with pytest.raises(LqgDesignError, match="window must hold at least 1026 frames"):
        sup.update(_telemetry(run, sc.loop), _integrator())
