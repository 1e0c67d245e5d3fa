"""Non-stationary nights: scheduled lines against their frozen models, the MICADO nights,
the frozen-time bound, block ratios and event masks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg, signal

import lqgdesign as lq
from lqgdesign.analysis import FrozenBound, after_events, block_ratios, frozen_bound
from lqgdesign.disturbances import (
    Schedule,
    ScheduledVibration,
    Vibration,
    scheduled_scale,
    scheduled_vibration_model,
    scheduled_vibration_psd,
    scheduled_vibration_series,
)
from lqgdesign.errors import LqgDesignError
from lqgdesign.scenarios import MICADO_NIGHTS, micado, micado_night

FS = 500.0


def _ar2(f, zeta):
    """a1, a2, sigma of the unit-variance AR(2) with the oscillator's poles (independent
    of the module: from DisturbanceModel.vibration's companion form)."""
    m = lq.DisturbanceModel.vibration(f, zeta, 1.0, fs=FS)
    a1, a2 = m.A[0]                                      # companion form of DisturbanceModel.ar
    return a1, a2, float(m.D[0, 0])


def test_series_is_the_input_normal_recursion_frame_by_frame():
    # second route: a per-frame loop over x_{k+1} = T A_c T^-1 x_k + T B_c e_k with
    # T = P^(-1/2) from scipy's matrix square root, the draws in the documented order
    n = 1500
    line = ScheduledVibration([(0.5, 40.0), (2.0, 120.0)], [(0.0, 0.05), (3.0, 0.01)],
                              [(1.0, 2.0), (1.5, 0.0)], 1.5)
    ref = np.zeros((n, 2))
    gen = np.random.default_rng(7)
    x = gen.standard_normal((1, 2, 2))[0]
    e = gen.standard_normal((n, 1, 2))[:, 0]
    for k in range(n):
        t = k / FS
        a1, a2, sigma = _ar2(line.freq(t), line.damping(t))
        Ac, Bc, Cc = np.array([[a1, a2], [1.0, 0.0]]), np.array([sigma, 0.0]), np.array([a1, a2])
        P = linalg.solve_discrete_lyapunov(Ac, np.outer(Bc, Bc))
        T = np.real(linalg.inv(linalg.sqrtm(P)))
        A, B, C = T @ Ac @ linalg.inv(T), T @ Bc, Cc @ linalg.inv(T)
        for axis, rms in enumerate((line.rms_tip(t), line.rms_tilt(t))):
            ref[k, axis] = rms * (C @ x[axis] + sigma * e[k, axis])
            x[axis] = A @ x[axis] + B * e[k, axis]
    d = scheduled_vibration_series([line], n, fs=FS, seed=np.random.default_rng(7))
    np.testing.assert_allclose(d, ref, rtol=0, atol=1e-9 * np.abs(ref).max())   # rounding


def test_a_long_constant_line_has_its_frozen_variance_and_psd():
    line = ScheduledVibration(40.0, 0.02, 3.0, 1.0)
    n, seg = 2**17, 1024
    d = scheduled_vibration_series(line, n, fs=FS, seed=1)
    model = scheduled_vibration_model(line, 0.0, fs=FS)
    # the frozen model is the toolbox's vibration line (the micado lines)
    ref = lq.disturbances.vibration_model(Vibration(40.0, 0.02, 3.0, 1.0), fs=FS)
    f = np.linspace(0, FS / 2, 2001)
    np.testing.assert_allclose(model.psd(f), ref.psd(f), rtol=1e-9)
    np.testing.assert_allclose(scheduled_vibration_psd(line, 0.0, f, fs=FS), ref.psd(f),
                               rtol=1e-9)
    # variance: the estimate's scatter from 128 non-overlapping segments of 1024 frames
    # (the correlation time 1 / (zeta w) = 0.2 s = 100 frames, so they are near independent)
    seg_var = np.mean(d.reshape(-1, seg, 2) ** 2, axis=1)
    sd = seg_var.std(axis=0, ddof=1) / np.sqrt(seg_var.shape[0])
    assert np.all(np.abs(seg_var.mean(axis=0) - model.variance()) < 4 * sd)
    # PSD: band powers of non-overlapping Hann periodograms against the model's integral
    # over the same bands (bands much wider than the window's 2-bin leakage, which moves
    # under 1 % of a band's power across its edges)
    fw, S = signal.welch(d, fs=FS, window="hann", nperseg=seg, noverlap=0, axis=0,
                         average="mean")
    _, _, Sk = signal.spectrogram(d, fs=FS, window="hann", nperseg=seg, noverlap=0, axis=0,
                                  mode="psd")               # per-segment periodograms
    fm = np.linspace(0, FS / 2, 2**16 + 1)
    Sm = model.psd(fm)
    for lo, hi in ((0.0, 30.0), (30.0, 50.0), (50.0, 250.0)):
        band = (fw >= lo) & (fw < hi)
        est = S[band].sum(axis=0) * (fw[1] - fw[0])
        per = Sk[band].sum(axis=0) * (fw[1] - fw[0])        # (2, n_segments)
        sd = per.std(axis=1, ddof=1) / np.sqrt(per.shape[1])
        mb = (fm >= lo - 0.5 * (fw[1] - fw[0])) & (fm < hi - 0.5 * (fw[1] - fw[0]))
        exact = np.trapezoid(Sm[mb], fm[mb], axis=0)
        assert np.all(np.abs(est - exact) < 5 * sd + 0.01 * exact), (lo, hi, est, exact, sd)


def test_a_frequency_and_rms_ramp_keep_the_variance_rms_squared():
    # 20 -> 200 Hz and rms 1 -> 2 over 2 s, damping 0.02 -> 0.005: the ensemble variance of
    # every 100-frame block stays rms(t)^2 (400 realisations)
    n, reps = 1000, 200
    line = ScheduledVibration([(0.0, 20.0), (2.0, 200.0)], [(0.0, 0.02), (2.0, 0.005)],
                              [(0.0, 1.0), (2.0, 2.0)], [(0.0, 1.0), (2.0, 2.0)])
    d = np.stack([scheduled_vibration_series(line, n, fs=FS, seed=s) for s in range(reps)])
    unit = d / line.rms_tip(np.arange(n) / FS)[None, :, None]       # (reps, n, 2)
    blocks = np.mean(unit.reshape(reps, 10, 100, 2) ** 2, axis=2)     # (reps, 10, 2)
    per = blocks.transpose(1, 0, 2).reshape(10, -1)                   # 400 per block
    sd = per.std(axis=1, ddof=1) / np.sqrt(per.shape[1])
    assert np.all(np.abs(per.mean(axis=1) - 1.0) < 4 * sd), (per.mean(axis=1), sd)


def test_a_frequency_step_keeps_the_variance_where_the_plain_ar2_does_not():
    # 20 -> 200 Hz within one frame at 0.5 s (frame 251): the input-normal line keeps unit
    # variance in every 100-frame block; the companion-form AR(2) run with the same
    # coefficients (the state u_{k-1}, u_{k-2} still correlated as for 20 Hz) overshoots
    n, reps = 1000, 200
    line = ScheduledVibration([(0.5, 20.0), (0.502, 200.0)], 0.01, 1.0, 1.0)
    d = np.stack([scheduled_vibration_series(line, n, fs=FS, seed=s) for s in range(reps)])
    blocks = np.mean(d.reshape(reps, 10, 100, 2) ** 2, axis=2)
    per = blocks.transpose(1, 0, 2).reshape(10, -1)                   # 400 per block
    sd = per.std(axis=1, ddof=1) / np.sqrt(per.shape[1])
    assert np.all(np.abs(per.mean(axis=1) - 1.0) < 4 * sd), (per.mean(axis=1), sd)
    gen = np.random.default_rng(0)
    u1, u2, naive = np.zeros(2 * reps), np.zeros(2 * reps), np.zeros((2 * reps, n))
    for k in range(-3000, n):                                          # from stationarity
        a1, a2, sigma = _ar2(line.freq(max(k, 0) / FS), 0.01)
        u1, u2 = a1 * u1 + a2 * u2 + sigma * gen.standard_normal(2 * reps), u1
        if k >= 0:
            naive[:, k] = u1
    step_block = np.mean(naive[:, 200:300] ** 2)
    assert step_block > 1.0 + 10 * sd[2], (step_block, sd[2])     # measured about 1.8


def test_an_rms_step_from_zero_switches_the_line_on_at_its_frame():
    on = ScheduledVibration(60.0, 0.001, [(1.0, 0.0), (1.002, 3.0)], 2.0)
    const = ScheduledVibration(60.0, 0.001, 3.0, 2.0)
    d_on = scheduled_vibration_series(on, 1500, fs=FS, seed=3)
    d_const = scheduled_vibration_series(const, 1500, fs=FS, seed=3)
    # frame 500 is at t = 1.0 (rms 0), frame 501 at 1.002 (rms 3)
    assert np.all(d_on[:501, 0] == 0) and d_on[501, 0] != 0
    np.testing.assert_array_equal(d_on[501:, 0], d_const[501:, 0])   # the state ran on
    np.testing.assert_array_equal(d_on[:, 1], d_const[:, 1])
    assert on.events == (1.0,) and const.events == ()


def test_scaled_series_follows_the_factor_and_keeps_its_shape():
    d = np.random.default_rng(0).standard_normal((1000, 2))
    out = scheduled_scale(d, [(0.5, 1.0), (1.5, 3.0)], fs=FS)
    np.testing.assert_array_equal(out, d * np.interp(np.arange(1000) / FS, [0.5, 1.5],
                                                      [1.0, 3.0])[:, None])
    assert scheduled_scale(d[:, 0], 2.0, fs=FS).shape == (1000,)


def test_default_night_events_and_components():
    night = micado_night(seed=5)
    assert MICADO_NIGHTS == ("default", "og-drift", "stationary")
    assert night.events == (0.0, 40.0, 70.0) and night.duration == 120.0
    assert night.d.shape == (60000, 2) and night.fs == FS and night.loop.delay == 2
    np.testing.assert_array_equal(night.og, 1.0)
    np.testing.assert_array_equal(night.d, sum(night.components.values()))
    for arr in (night.d, night.og):
        assert not arr.flags.writeable
    # same seed, same atmosphere and windshake as micado
    base = micado(duration=120.0, seed=5)
    np.testing.assert_array_equal(night.components["atm"], base.components["atm"])
    np.testing.assert_array_equal(night.components["windshake"][:20000],
                                  base.components["windshake"][:20000])
    np.testing.assert_allclose(night.components["windshake"][30000:],
                               2 * base.components["windshake"][30000:], rtol=1e-12)
    # the fan drifts three line widths; the 118 Hz line is off before 70 s, on after 70.1 s
    fan = night.lines[1]
    assert fan.freq(120.0) - fan.freq(0.0) == pytest.approx(3 * 2 * 0.001 * 60.0)
    before, _ = night.frozen(69.0)
    after, og = night.frozen(71.0)
    f = after.freqs                  # the cepstral grid, every other point of the tables'
    np.testing.assert_array_equal(f, night.psds["atm"].freqs[::2])
    np.testing.assert_allclose(before.values[:, 0] - night.psds["atm"].values[::2, 0]
                               - 4 * night.psds["windshake"].values[::2, 0],
                               scheduled_vibration_psd(night.lines, 69.0, f, fs=FS)[:, 0],
                               rtol=1e-9, atol=1e-12 * before.values.max())   # rounding
    k118 = np.argmin(np.abs(f - 118.0))
    assert og == 1.0 and after.values[k118, 0] > 1e3 * before.values[k118, 0]
    # the rest of the PSD at 118 Hz taken at 71 s too (the fan's tail there moves with its
    # drift, 1e-8 of the total between 69 and 71 s): the new line is the whole difference
    rest = (night.psds["atm"].values[::2][k118] + 4 * night.psds["windshake"].values[::2][k118]
            + scheduled_vibration_psd(night.lines[:3], 71.0, [f[k118]], fs=FS)[0])
    np.testing.assert_allclose(after.values[k118], rest + scheduled_vibration_psd(
        night.lines[3], 71.0, [f[k118]], fs=FS)[0], rtol=1e-9)
    assert night.tip_tilt_strehl(0.0) == pytest.approx(1.0)
    # the named night's lines take vibration_damping, the fan still drifting three widths
    wide = micado_night(duration=0.1, seed=0, vibration_damping=0.005).lines
    assert [ln.damping(0.0) for ln in wide] == [0.005] * 4
    assert wide[1].freq(120.0) - wide[1].freq(0.0) == pytest.approx(3 * 2 * 0.005 * 60.0)


def test_frozen_bound_of_the_stationary_night_is_the_micado_bound():
    night = micado_night("stationary", duration=4.0, seed=2)
    assert night.events == ()
    base = micado(duration=4.0, seed=2)
    fb = frozen_bound(night, step=2.0)
    np.testing.assert_array_equal(fb.times, [0.0, 2.0, 4.0])
    exact = lq.minimum_variance(base.total_psd(), base.loop, base.noise_var)
    # same tables, the same cepstral route: equal to rounding
    np.testing.assert_allclose(fb.variance, np.tile(exact, (3, 1)), rtol=1e-9)


def test_frozen_bound_of_scheduled_lines_and_og_against_riccati():
    # lines only (atmosphere and windshake off), a drifting line and one switched on, og
    # ramping: the frozen bound (cepstral, on the PSD table) at each grid time against the
    # Riccati route on the frozen model with the og-aware noise noise_var / og^2
    lines = [ScheduledVibration([(0.0, 30.0), (4.0, 34.0)], 0.01, 5.0, 3.0),
             ScheduledVibration(118.0, 0.005, [(1.0, 0.0), (1.1, 4.0)], 0.0)]
    og = [(1.0, 1.0), (3.0, 2.0)]
    night = micado_night("stationary", duration=4.0, seed=0, lines=lines, atmosphere=0.0,
                         windshake=0.0, og=og)
    assert night.events == (0.0, 1.0)
    np.testing.assert_allclose(night.og, Schedule.of(og).sample(2000, fs=FS))
    fb = frozen_bound(night, step=1.0)
    for t, row, g in zip(fb.times, fb.variance, fb.og, strict=True):
        assert g == Schedule.of(og)(t)
        model = scheduled_vibration_model(lines, t, fs=FS)
        exact = lq.minimum_variance(model, night.loop, night.noise_var / g**2)
        np.testing.assert_allclose(row, exact, rtol=1e-6)      # og_bound's rounding limit
    assert fb.variance[2, 0] > fb.variance[0, 0]      # og 1.5 at 2 s: noisier, larger bound


def test_og_drift_night_ramps_the_true_og():
    night = micado_night("og-drift", duration=100.0, seed=0)
    assert night.events == (30.0,)
    k = np.array([0, 15000, 30000, 45000, 49999])
    np.testing.assert_allclose(night.og[k], [1.0, 1.0, 1.5, 2.0, 2.0], rtol=1e-12)
    assert night.frozen(60.0)[1] == pytest.approx(1.5)


def test_block_ratios_by_hand():
    # bound linear 1 + t on mode 0, 2 on mode 1; blocks of 1 s at 10 Hz from 1 s: frames
    # 10..19 see t = 1.0 .. 1.9, a mean bound of 2.45; the residual's mean square is set
    fb = FrozenBound(np.arange(5.0), np.column_stack([1 + np.arange(5.0), np.full(5, 2.0)]),
                     np.ones(5))
    fs = 10.0
    r = np.zeros((40, 2))
    r[10:20] = [np.sqrt(4.9), 1.0]
    r[20:30] = [[1.0, 2.0], [-1.0, -2.0]] * 5                 # mean square 1, 4
    r[30:40, 0] = np.r_[np.full(5, 2.0), np.zeros(5)]          # mean square 2
    r[30:40, 1] = np.inf                                       # a diverged block
    br = block_ratios(r, fb, fs=fs, block=1.0, start=1.0)
    np.testing.assert_allclose(br.starts, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(br.bound, [[2.45, 2.0], [3.45, 2.0], [4.45, 2.0]], rtol=1e-12)
    np.testing.assert_allclose(br.residual[:, 0], [4.9, 1.0, 2.0], rtol=1e-12)
    np.testing.assert_allclose(br.residual[:2, 1], [1.0, 4.0], rtol=1e-12)
    assert br.residual[2, 1] == np.inf and br.ratio[2, 1] == np.inf
    np.testing.assert_allclose(br.ratio[:, 0], [2.0, 1 / 3.45, 2 / 4.45], rtol=1e-12)
    # a record shorter than a whole block after start: refused; a 1-D residual: one mode
    with pytest.raises(LqgDesignError, match="at least one block"):
        block_ratios(r[:15], fb, fs=fs, block=1.0, start=1.0)
    one = FrozenBound(fb.times, fb.variance[:, :1], fb.og)
    assert block_ratios(r[:, 0], one, fs=fs, block=1.0, start=1.0).ratio.shape == (3, 1)


def test_after_events_by_hand():
    starts = np.arange(30.0, 120.0, 10.0)
    events = (0.0, 40.0, 70.0)
    np.testing.assert_array_equal(after_events(starts, events),
                                  [1, 0, 1, 1, 0, 1, 1, 1, 1])
    np.testing.assert_array_equal(after_events(starts, events, lag=15.0),
                                  [1, 0, 0, 1, 0, 0, 1, 1, 1])
    # an event inside a block: seen by that block only with block=
    np.testing.assert_array_equal(after_events([30.0, 40.0], [35.0]), [1, 0])
    np.testing.assert_array_equal(after_events([30.0, 40.0], [35.0], block=10.0), [0, 0])
    np.testing.assert_array_equal(after_events([30.0], []), [1])


@pytest.mark.parametrize(("call", "match"), [
    (lambda: micado_night("winter"), "night must be one of"),
    (lambda: micado_night(lines=[ScheduledVibration([(0.0, 200.0), (1.0, 250.0)], 0.01, 1, 1)]),
     r"freq of a line must stay in \(0, fs/2\)"),
    (lambda: micado_night(lines="lines"), "lines must be a sequence"),
    (lambda: micado_night(lines=[3.0]), "lines must be a sequence"),
    (lambda: micado_night(windshake=[(0.0, 1.0), (5.0, -1.0)]), r"windshake must stay in \[0"),
    (lambda: micado_night(atmosphere=np.nan), "atmosphere must be finite"),
    (lambda: micado_night(og=[(0.0, 1.0), (5.0, 0.0)]), r"og must stay in \[0.001, 1000\]"),
    (lambda: micado_night(duration=0.0), "duration must be"),
    (lambda: micado_night(vibration_damping=1.0), r"vibration_damping must be in \(0, 1\)"),
    (lambda: micado_night(vibration_damping=0.0), "vibration_damping must be finite and > 0"),
    (lambda: ScheduledVibration(20.0, [(0.0, 0.5), (1.0, 1.0)], 1.0, 1.0),
     r"damping must stay in \(0, 1\)"),
    (lambda: ScheduledVibration(20.0, 0.01, [(0.0, 1.0), (1.0, -2.0)], 1.0),
     r"rms_tip must stay in \[0, inf\]"),
    (lambda: ScheduledVibration([(0.0, 20.0), (0.0, 30.0)], 0.01, 1.0, 1.0),
     "freq: schedule times must be strictly increasing"),
    (lambda: ScheduledVibration(20.0, 0.01, [], 1.0), "rms_tip must be a number or a non-empty"),
    (lambda: scheduled_vibration_series([ScheduledVibration(20.0, 0.1, 1, 1)], 10, fs=30.0),
     r"fs/2\) = \(0, 15\)"),
    (lambda: scheduled_vibration_model([], 0.0, fs=FS), "at least one line"),
    (lambda: micado_night("stationary", duration=1.0).frozen(-1.0), "t must be finite and >= 0"),
    (lambda: frozen_bound(micado_night("stationary", duration=1.0), step=0.0), "step must be"),
    (lambda: frozen_bound(micado(duration=1.0)), "night must be a Night"),
    (lambda: block_ratios(np.zeros((100, 3)), FrozenBound(np.arange(2.0), np.ones((2, 2)),
                                                          np.ones(2)), fs=10.0, start=0.0,
                          block=1.0), r"residual must have shape \(n_steps,\) or \(n_steps, 2\)"),
    (lambda: block_ratios(np.zeros((100, 2)), FrozenBound(np.arange(2.0), np.ones((2, 2)),
                                                          np.ones(2)), fs=10.0, start=0.0,
                          block=1.0), "longer than the frozen bound's grid"),
    (lambda: block_ratios(np.zeros((20, 2)), np.ones((2, 2)), fs=10.0), "frozen must be"),
    (lambda: after_events([30.0], [0.0], lag=-1.0), "lag must be"),
    (lambda: after_events([30.0], [np.nan]), "events must not contain NaN"),
])
def test_bad_input_is_refused_with_the_toolbox_error(call, match):
    with pytest.raises(LqgDesignError, match=match) as err:
        call()
    assert "\n" not in str(err.value)
