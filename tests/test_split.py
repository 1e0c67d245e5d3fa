"""The slow/fast split: filter, composition (against control.series), the two-actuator loop."""

import math

import control
import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign._linsim import lsim
from lqgdesign.controllers import (
    from_rtc_form,
    split_filter,
    split_rtc_form,
    to_rtc_form,
    with_split,
)

FS = 500.0
LOOP = lq.Loop(FS, delay=2)
IDEAL = lq.Actuator.ideal()


def _model():
    return (lq.DisturbanceModel.vibration(1.0, 0.5, 30.0, fs=FS)
            + lq.DisturbanceModel.vibration(40.0, 0.01, 3.0, fs=FS))


def _lqg(n_modes=1):
    model = _model()
    if n_modes > 1:
        model = lq.DisturbanceModel.stack([model] * n_modes)
    return lq.lqg(model, LOOP, 1.0)


def _z(freqs, fs=FS):
    return np.exp(2j * np.pi * np.asarray(freqs) / fs)


def _response(sys, freqs, fs=FS):
    return np.asarray(sys(_z(freqs, fs))).reshape(sys.noutputs, sys.ninputs, -1)


# ------------------------------------------------------------------ the filter
@pytest.mark.parametrize("fs", [500.0, 1000.0, 3000.0])
@pytest.mark.parametrize("cutoff", [0.5, 1.0, 10.0, 30.0, 100.0])
@pytest.mark.parametrize("damping", [0.5, 1 / math.sqrt(2), 1.0, 2.0])
def test_filter_has_unit_dc_gain_and_minus_3_db_at_the_cutoff(fs, cutoff, damping):
    f = split_filter(cutoff, fs=fs, damping=damping)
    # alpha grows like (fs / cutoff)^2 (1e7 here at most) and cancels in its sum: rounding
    # leaves about 1e-16 x 1e7 on the DC gain (the target is 0.5 %)
    assert f.alpha.sum() == pytest.approx(1.0, rel=1e-8)
    # DC: 1 / sum(alpha); the -3 dB point solved to Brent's tolerance
    assert abs(f.lowpass(1.0)) == pytest.approx(1.0, rel=1e-8)
    assert abs(f.lowpass(_z(cutoff, fs))) == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    # it is a low-pass: gain falls past the cut-off
    assert abs(f.lowpass(_z(min(4 * cutoff, fs / 2), fs))) < 1 / math.sqrt(2)


def test_filter_state_space_is_the_difference_equation():
    f = split_filter(10.0, fs=FS)
    a0, a1, a2 = f.alpha
    u = np.random.default_rng(0).standard_normal(300)
    z = np.zeros(302)                                # z[k + 2] = z_k, zeros before 0
    for k in range(300):
        z[k + 2] = (u[k] - a1 * z[k + 1] - a2 * z[k]) / a0
    F = f.lowpass
    np.testing.assert_allclose(lsim(F.A, F.B, F.C, F.D, u[:, None])[:, 0], z[2:], atol=1e-12)


EPS = np.finfo(float).eps
MIN_CUTOFF = 1e-7          # the smallest accepted cut-off over fs (controllers._split)


@pytest.mark.parametrize("fs", [500.0, 3000.0])
@pytest.mark.parametrize("damping", [0.3, 1 / math.sqrt(2), 2.0])
def test_filter_contract_holds_down_to_the_smallest_cutoff(fs, damping):
    # issue 16 item 8: at 1e-6 Hz and 500 Hz the DC gain was 1.55 and |F(fc)| 0.738. In the
    # delta form, A - I has entries of order h = 2 pi cutoff / fs stored to an absolute
    # rounding eps, so DC gain and |F(cutoff)| are exact to about eps / h (measured: at most
    # 0.5 eps / h below 1e-3 fs). The floor is Brent's tolerance on log w_n (xtol + rtol
    # |log w_n| < 2e-13 at these rates, and |F| moves by at most that). The companion (alpha)
    # form lost eps / h^2: 9e-7 on the DC gain at 1e-3 Hz, 500 Hz.
    for cutoff in np.geomspace(MIN_CUTOFF * fs, 0.45 * fs, 23):
        f = split_filter(cutoff, fs=fs, damping=damping)
        tol = 2e-13 + 2 * EPS * fs / (2 * np.pi * cutoff)
        assert abs(abs(f.lowpass(1.0)) - 1.0) <= tol, cutoff
        assert abs(abs(f.lowpass(_z(cutoff, fs))) * math.sqrt(2) - 1.0) <= tol, cutoff
        if 4 * cutoff < fs / 2:
            assert abs(f.lowpass(_z(4 * cutoff, fs))) < 1 / math.sqrt(2)


def test_filter_refuses_a_cutoff_below_the_smallest():
    for fs in (500.0, 3000.0):
        low = MIN_CUTOFF * fs
        split_filter(low, fs=fs)                               # the edge is accepted
        for cutoff in (low * (1 - 1e-9), 1e-6 * low, 1e-9):
            with pytest.raises(lq.LqgDesignError, match=r"^cutoff must be in \[1e-07 fs, fs/2\)"):
                split_filter(cutoff, fs=fs)
    with pytest.raises(lq.LqgDesignError, match=r"\[5e-05, 250\) Hz, got 1e-06"):
        split_filter(1e-6, fs=500.0)


@pytest.mark.parametrize("ratio", [MIN_CUTOFF, 1e-5, 1e-3])
def test_split_neighbours_at_low_cutoffs(ratio):
    # with_split (plain and compensated) and the split RTC form against C(z) F(z) and
    # C(z) (1 - G F(z)) evaluated factor by factor, from DC to past the cut-off; the
    # composition adds a few roundings to the filter's own eps / h (test above)
    cutoff = ratio * FS
    split = split_filter(cutoff, fs=FS)
    tol = 1e-12 + 4 * EPS * FS / (2 * np.pi * cutoff)
    mirror = lq.Actuator(8.0)
    freqs = np.array([0.0, 1e-3 * cutoff, cutoff, 10 * cutoff, 100.0])
    z = _z(freqs)
    for ctrl in (lq.integrator(0.4, fs=FS, leak=0.999), _lqg()):
        C = _response(ctrl, freqs)[0, 0]
        F = _response(split.lowpass, freqs)[0, 0]
        G = mirror.response(freqs, fs=FS)
        H = _response(with_split(ctrl, split), freqs)[:, 0]
        np.testing.assert_allclose(H[0], C * F, rtol=tol)
        np.testing.assert_allclose(H[1], C * (1 - F), rtol=0, atol=tol * np.max(np.abs(C)))
        Hc = _response(with_split(ctrl, split, compensate=mirror), freqs)[:, 0]
        np.testing.assert_allclose(Hc[1], C * (1 - G * F), rtol=0, atol=tol * np.max(np.abs(C)))
        # the RTC recursion S_k = A3 S_{k-1} + B3 y_k: H(z) = C3 (I - A3 / z)^-1 B3
        A3, B3, C3 = split_rtc_form(*to_rtc_form(ctrl), split)
        Hr = np.array([(C3 @ np.linalg.solve(np.eye(A3.shape[0]) - A3 / zk, B3))[:, 0]
                       for zk in z]).T
        np.testing.assert_allclose(Hr[0], C * F, rtol=tol)
        np.testing.assert_allclose(Hr[1], C * (1 - F), rtol=0, atol=tol * np.max(np.abs(C)))
    # the two-actuator loop with ideal mirrors is still the unsplit loop (to the Stein
    # solvers' rounding, as at 10 Hz)
    ctrl, model = _lqg(), _model()
    want = lq.residual_variance(ctrl, model, LOOP, 1.0)[0]
    got = lq.analysis.split_analysis(with_split(ctrl, split), model, LOOP, 1.0,
                                     slow=IDEAL, fast=IDEAL)
    assert got.residual_variance[0] == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("kwargs, match", [
    ({"cutoff": 0.0}, "cutoff"), ({"cutoff": -1.0}, "cutoff"), ({"cutoff": 250.0}, "cutoff"),
    ({"cutoff": 300.0}, "cutoff"), ({"cutoff": 10.0, "damping": 0.0}, "damping"),
    ({"cutoff": float("nan")}, "cutoff"), ({"cutoff": 10.0, "fs": -1.0}, "fs"),
])
def test_filter_bad_input(kwargs, match):
    args = {"fs": FS} | kwargs
    with pytest.raises(lq.LqgDesignError, match=match):
        split_filter(args.pop("cutoff"), **args)


# ------------------------------------------------------------------ composition
def _series_reference(ctrl, split, compensate=None):
    """``[u_slow; u_fast]`` per mode built by python-control's interconnections."""
    m = ctrl.ninputs
    F = control.ss(split.lowpass.A, split.lowpass.B, split.lowpass.C, split.lowpass.D,
                   1 / split.fs)
    bank = control.append(*[F] * m)
    slow = control.series(ctrl, bank)                     # F u
    lagged = slow if compensate is None else control.series(
        slow, control.append(*[compensate.discrete(fs=split.fs)] * m))
    fast = control.parallel(ctrl, -lagged)                # u - F u  or  u - G F u
    return slow, fast


@pytest.mark.parametrize("n_modes", [1, 2])
@pytest.mark.parametrize("compensate", [None, lq.Actuator(8.0), lq.Actuator(15.0, order=2)])
def test_with_split_agrees_with_the_series_connection(n_modes, compensate):
    ctrl = _lqg(n_modes)
    split = split_filter(10.0, fs=FS)
    got = with_split(ctrl, split, compensate=compensate)
    assert got.output_labels == [f"u_{k}[{i}]" for i in range(n_modes) for k in ("slow", "fast")]
    slow, fast = _series_reference(ctrl, split, compensate)
    freqs = np.geomspace(0.01, 249.0, 60)
    H = _response(got, freqs)
    for ref, rows in ((slow, slice(0, None, 2)), (fast, slice(1, None, 2))):
        R = _response(ref, freqs)
        assert np.max(np.abs(H[rows] - R)) <= 1e-10 * np.max(np.abs(R))
    # and in time, on one input sequence
    y = np.random.default_rng(1).standard_normal((400, n_modes))
    out = lsim(got.A, got.B, got.C, got.D, y)
    for ref, cols in ((slow, slice(0, None, 2)), (fast, slice(1, None, 2))):
        want = lsim(ref.A, ref.B, ref.C, ref.D, y)
        assert np.max(np.abs(out[:, cols] - want)) <= 1e-10 * np.max(np.abs(want))


@pytest.mark.parametrize("ctrl", [lq.integrator(0.4, fs=FS), _lqg(1), _lqg(2)],
                         ids=["integrator", "lqg", "lqg-2-modes"])
def test_the_two_commands_add_up_to_the_command(ctrl):
    split = with_split(ctrl, split_filter(5.0, fs=FS))
    y = np.random.default_rng(2).standard_normal((2000, ctrl.ninputs)) * 10
    u = lsim(ctrl.A, ctrl.B, ctrl.C, ctrl.D, y)
    both = lsim(split.A, split.B, split.C, split.D, y)
    np.testing.assert_allclose(both[:, 0::2] + both[:, 1::2], u,
                               atol=1e-10 * np.max(np.abs(u)))


@pytest.mark.parametrize("n_modes", [1, 2])
def test_rtc_forms_agree_with_the_series_connection(n_modes):
    ctrl = _lqg(n_modes)
    split = split_filter(10.0, fs=FS)
    ref = with_split(ctrl, split)
    A1, B1, C1 = to_rtc_form(ctrl)
    A3, B3, C3 = split_rtc_form(A1, B1, C1, split)
    assert B3.shape[1] == n_modes and C3.shape[0] == 2 * n_modes
    y = np.random.default_rng(3).standard_normal((500, n_modes))
    want = lsim(ref.A, ref.B, ref.C, ref.D, y)
    s = np.zeros(A3.shape[0])
    got = np.empty_like(want)
    for k in range(y.shape[0]):                       # the RTC recursion itself
        s = A3 @ s + B3 @ y[k]
        got[k] = C3 @ s
    assert np.max(np.abs(got - want)) <= 1e-10 * np.max(np.abs(want))
    # to_rtc_form of the split controller, and back
    back = from_rtc_form(*to_rtc_form(ref), fs=FS)
    freqs = np.geomspace(0.01, 249.0, 40)
    R = _response(ref, freqs)
    assert np.max(np.abs(_response(back, freqs) - R)) <= 1e-10 * np.max(np.abs(R))
    assert back.output_labels == ref.output_labels


def test_split_bad_input():
    split = split_filter(10.0, fs=FS)
    with pytest.raises(lq.LqgDesignError, match="split"):
        with_split(_lqg(), 10.0)
    with pytest.raises(lq.LqgDesignError, match="compensate"):
        with_split(_lqg(), split, compensate=10.0)
    with pytest.raises(lq.LqgDesignError, match="dt"):
        with_split(lq.integrator(0.5, fs=1000.0), split)
    with pytest.raises(lq.LqgDesignError, match="B1"):
        split_rtc_form(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), split)


# ------------------------------------------------------------------ actuators
@pytest.mark.parametrize("order, damping", [(1, 0.7), (2, 0.3), (2, 1 / math.sqrt(2)), (2, 1.5)])
def test_actuator_bandwidth_is_its_minus_3_db_point(order, damping):
    act = lq.Actuator(12.0, order=order, damping=damping)
    Ac, Bc, Cc = act.continuous()
    s = 2j * np.pi * 12.0
    H = (Cc @ np.linalg.solve(s * np.eye(Ac.shape[0]) - Ac, Bc))[0, 0]
    assert abs(H) == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    # the ZOH model tends to it as the frame rate grows (its lag is about one frame)
    assert abs(act.response([12.0], fs=1e5)[0]) == pytest.approx(1 / math.sqrt(2), rel=2e-3)
    assert act.response([0.0], fs=FS)[0] == pytest.approx(1.0, rel=1e-12)


def test_ideal_actuator_and_extra_delay():
    f = np.array([0.0, 13.0, 77.0])
    np.testing.assert_allclose(IDEAL.response(f, fs=FS), 1.0)
    late = lq.Actuator(math.inf, delay=2)
    np.testing.assert_allclose(late.response(f, fs=FS), np.exp(-2j * np.pi * f * 2 / FS),
                               atol=1e-12)
    slow = lq.Actuator(10.0)
    np.testing.assert_allclose(lq.Actuator(10.0, delay=1).response(f, fs=FS),
                               slow.response(f, fs=FS) * np.exp(-2j * np.pi * f / FS),
                               atol=1e-12)
    # first order, ZOH one sample ahead: a_k = p a_{k-1} + (1 - p) u_k
    p = math.exp(-2 * math.pi * 10.0 / FS)
    z = _z(f)
    np.testing.assert_allclose(slow.response(f, fs=FS), (1 - p) / (1 - p / z), atol=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    ({"bandwidth": 0.0}, "bandwidth"), ({"bandwidth": -3.0}, "bandwidth"),
    ({"bandwidth": float("nan")}, "bandwidth"), ({"bandwidth": "fast"}, "bandwidth"),
    ({"bandwidth": 10.0, "order": 3}, "order"), ({"bandwidth": 10.0, "damping": 0.0}, "damping"),
    ({"bandwidth": 10.0, "stroke": 0.0}, "stroke"), ({"bandwidth": 10.0, "delay": -1}, "delay"),
])
def test_actuator_bad_input(kwargs, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.Actuator(**kwargs)


# ------------------------------------------------------------------ two-actuator loop
@pytest.mark.parametrize("n_modes", [1, 2])
def test_ideal_actuators_give_the_unsplit_loop(n_modes):
    ctrl = _lqg(n_modes)
    model = lq.DisturbanceModel.stack([_model()] * n_modes) if n_modes > 1 else _model()
    split = with_split(ctrl, split_filter(10.0, fs=FS))
    out = lq.analysis.split_analysis(split, model, LOOP, 1.0, slow=IDEAL, fast=IDEAL)
    want = lq.residual_variance(ctrl, model, LOOP, 1.0)
    np.testing.assert_allclose(out.residual_variance, want, rtol=1e-9)
    d = model.simulate(5000, seed=4)
    one = lq.simulate(ctrl, d, LOOP, 1.0, seed=5)
    two = lq.simulate_split(split, d, LOOP, 1.0, slow=IDEAL, fast=IDEAL, seed=5)
    scale = np.max(np.abs(d))
    np.testing.assert_allclose(two.residual, one.residual, atol=1e-10 * scale)
    np.testing.assert_allclose(two.command.sum(axis=-1), one.command, atol=1e-10 * scale)
    # with generous stroke limits the frame-by-frame route gives the same loop
    big = lq.Actuator(math.inf, stroke=1e9)
    three = lq.simulate_split(split, d, LOOP, 1.0, slow=big, fast=big, seed=5)
    np.testing.assert_allclose(three.residual, one.residual, atol=1e-10 * scale)


@pytest.mark.parametrize("bandwidth", [5.0, 20.0])
@pytest.mark.parametrize("cutoff", [1.0, 10.0, 50.0])
def test_compensated_split_with_an_exact_model_is_the_unsplit_loop(bandwidth, cutoff):
    ctrl, model = _lqg(), _model()
    mirror = lq.Actuator(bandwidth)
    comp = with_split(ctrl, split_filter(cutoff, fs=FS), compensate=mirror)
    plain = with_split(ctrl, split_filter(cutoff, fs=FS))
    want = lq.residual_variance(ctrl, model, LOOP, 1.0)[0]
    got = lq.analysis.split_analysis(comp, model, LOOP, 1.0, slow=mirror, fast=IDEAL)
    assert got.residual_variance[0] == pytest.approx(want, rel=1e-8)
    worse = lq.analysis.split_analysis(plain, model, LOOP, 1.0, slow=mirror, fast=IDEAL)
    assert worse.residual_variance[0] > want * (1 + 1e-6)


def test_strokes_against_a_long_simulation():
    # a first-order slow mirror and a fast one with a frame of extra delay; exact stroke rms
    # against 400 000 frames (scatter of an rms over ~4000 correlation times: about 1 %)
    ctrl = lq.lqg(lq.DisturbanceModel.vibration(15.0, 0.2, 5.0, fs=FS), LOOP, 1.0)
    model = lq.DisturbanceModel.vibration(15.0, 0.2, 5.0, fs=FS)
    split = with_split(ctrl, split_filter(10.0, fs=FS))
    slow, fast = lq.Actuator(20.0), lq.Actuator(200.0, order=2, delay=1)
    out = lq.analysis.split_analysis(split, model, LOOP, 1.0, slow=slow, fast=fast)
    run = lq.simulate_split(split, model.simulate(400_000, seed=6)[:, 0], LOOP, 1.0,
                            slow=slow, fast=fast, seed=7)
    np.testing.assert_allclose(run.stroke_rms()[0], out.stroke_rms[0], rtol=0.04)
    assert run.rms()[0] ** 2 == pytest.approx(out.residual_variance[0], rel=0.04)
    # the stroke PSD integrates to the stroke variance
    f = np.linspace(0.0, FS / 2, 40001)
    S = lq.analysis.stroke_psd(split, model, LOOP, 1.0, slow=slow, fast=fast, freqs=f)
    np.testing.assert_allclose(np.trapezoid(S[:, 0, :], f, axis=0), out.stroke_rms[0] ** 2,
                               rtol=1e-3)


def test_stroke_limits_clip_the_commands():
    ctrl, model = _lqg(), _model()
    split = with_split(ctrl, split_filter(10.0, fs=FS))
    d = model.simulate(4000, seed=8)[:, 0]
    run = lq.simulate_split(split, d, LOOP, 1.0, slow=lq.Actuator(10.0, stroke=20.0),
                            fast=lq.Actuator.ideal(stroke=2.0), seed=9)
    assert np.max(np.abs(run.command[:, 0])) <= 20.0 and np.max(np.abs(run.command[:, 1])) <= 2.0
    assert np.max(np.abs(run.command[:, 1])) == pytest.approx(2.0)   # the limit was reached
    assert np.all(run.stroke_peak()[0] <= [20.0 + 1e-12, 2.0 + 1e-12])


def test_two_actuator_bad_input():
    ctrl = _lqg()
    split = with_split(ctrl, split_filter(10.0, fs=FS))
    d = _model().simulate(500, seed=0)[:, 0]
    with pytest.raises(lq.LqgDesignError, match="split controller"):
        lq.simulate(split, d, LOOP, 1.0)
    with pytest.raises(lq.LqgDesignError, match="split controller"):
        lq.residual_variance(split, _model(), LOOP, 1.0)
    with pytest.raises(lq.LqgDesignError, match="split controller"):
        lq.simulate_split(ctrl, d, LOOP, 1.0, slow=IDEAL, fast=IDEAL)
    with pytest.raises(lq.LqgDesignError, match="slow"):
        lq.simulate_split(split, d, LOOP, 1.0, slow=10.0, fast=IDEAL)
    with pytest.raises(lq.LqgDesignError, match="d "):
        lq.simulate_split(split, np.full(500, np.nan), LOOP, 1.0, slow=IDEAL, fast=IDEAL)
    with pytest.raises(lq.LqgDesignError, match="dt"):
        lq.simulate_split(split, d, lq.Loop(1000.0), 1.0, slow=IDEAL, fast=IDEAL)


def test_command_variance_against_a_long_simulation():
    ctrl, model = _lqg(), _model()
    want = lq.analysis.command_variance(ctrl, model, LOOP, 1.0)[0]
    run = lq.simulate(ctrl, model.simulate(200_000, seed=10)[:, 0], LOOP, 1.0, seed=11)
    # the 1 Hz component of the command has ~1000 correlation times in 400 s: about 5 %
    assert np.var(run.command) == pytest.approx(want, rel=0.08)
    # an unstable loop (gain 2 at delay 2) has no stationary command
    assert lq.analysis.command_variance(lq.integrator(2.0, fs=FS), model, LOOP, 1.0)[0] == np.inf


def test_frame_by_frame_route_agrees_with_the_linear_route():
    # two modes, dynamic actuators with extra delay, og != 1, the compensated split: the
    # frame-by-frame code (its own actuator recursions) against the one-LTI-system route
    ctrl, loop = _lqg(2), lq.Loop(FS, delay=2, og=0.8)
    slow, fast = lq.Actuator(8.0, delay=1), lq.Actuator(400.0, order=2, damping=0.6)
    split = with_split(ctrl, split_filter(10.0, fs=FS), compensate=lq.Actuator(9.0))
    corr = lq.analysis.split_correction(split, slow=slow, fast=fast)
    assert lq.analysis.is_stable(corr, loop)          # diverging signals would prove little
    d = lq.DisturbanceModel.stack([_model(), _model()]).simulate(3000, seed=12)
    lin = lq.simulate_split(split, d, loop, 1.0, slow=slow, fast=fast, seed=13)
    big = {"stroke": 1e9}
    step = lq.simulate_split(split, d, loop, 1.0, seed=13,
                             slow=lq.Actuator(8.0, delay=1, **big),
                             fast=lq.Actuator(400.0, order=2, damping=0.6, **big))
    scale = np.max(np.abs(d))
    for name in ("residual", "correction", "measurement", "command", "position"):
        np.testing.assert_allclose(getattr(step, name), getattr(lin, name), atol=1e-9 * scale,
                                   err_msg=name)
    np.testing.assert_allclose(lin.position.sum(axis=-1), lin.correction, atol=1e-10 * scale)


def test_correction_agrees_with_python_control_interconnection():
    ctrl = _lqg(2)
    slow, fast = lq.Actuator(8.0, delay=1), lq.Actuator(150.0, order=2, damping=0.5)
    split = with_split(ctrl, split_filter(10.0, fs=FS))
    bank = control.append(*[a.discrete(fs=FS) for _ in range(2) for a in (slow, fast)])
    total = control.ss([], [], [], np.kron(np.eye(2), np.ones((1, 2))), 1 / FS)
    ref = control.series(split, bank, total)
    got = lq.analysis.split_correction(split, slow=slow, fast=fast)
    freqs = np.geomspace(0.01, 249.0, 50)
    R = _response(ref, freqs)
    assert np.max(np.abs(_response(got, freqs) - R)) <= 1e-10 * np.max(np.abs(R))


def test_two_modes_with_distinct_actuators_are_two_one_mode_loops():
    slow, fast = lq.Actuator(20.0), lq.Actuator(200.0, order=2, damping=0.4)
    one = with_split(_lqg(1), split_filter(10.0, fs=FS))
    two = with_split(_lqg(2), split_filter(10.0, fs=FS))
    a = lq.analysis.split_analysis(one, _model(), LOOP, 1.0, slow=slow, fast=fast)
    b = lq.analysis.split_analysis(two, lq.DisturbanceModel.stack([_model(), _model()]), LOOP,
                                   1.0, slow=slow, fast=fast)
    np.testing.assert_allclose(b.residual_variance, np.repeat(a.residual_variance, 2),
                               rtol=1e-8)
    np.testing.assert_allclose(b.stroke_rms, np.vstack([a.stroke_rms] * 2), rtol=1e-8)
    with pytest.raises(lq.LqgDesignError, match="fs"):
        lq.analysis.split_analysis(one, lq.DisturbanceModel.vibration(1.0, 0.5, 1.0, fs=1e3),
                                   LOOP, 1.0, slow=slow, fast=fast)
