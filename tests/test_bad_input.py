"""Bad input to the core's constructors and synthesis functions: the toolbox's error, named."""

from __future__ import annotations

import control
import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.controllers import kalman_predictor

FS = 500.0
MODEL = lq.DisturbanceModel.vibration(20.0, 0.05, 3.0, fs=FS)


def test_error_hierarchy():
    for cls in (lq.RiccatiError, lq.UnstableError, lq.DataFileError):
        assert issubclass(cls, lq.LqgDesignError)
    assert issubclass(lq.LqgDesignError, ValueError)


@pytest.mark.parametrize("kwargs, match", [
    (dict(fs=0.0), "fs"),
    (dict(fs=np.nan), "fs"),
    (dict(fs="fast"), "fs"),
    (dict(fs=FS, delay=0), "delay"),
    (dict(fs=FS, delay=1.5), "delay"),
    (dict(fs=FS, og=0.0), "og"),
    (dict(fs=FS, og=[1.0, -1.0]), "og"),
    (dict(fs=FS, og=np.inf), "og"),
])
def test_loop_bad_input(kwargs, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.Loop(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    (dict(gain=0.0, fs=FS), "gain"),
    (dict(gain=np.nan, fs=FS), "gain"),
    (dict(gain=0.3, leak=1.5, fs=FS), "leak"),
    (dict(gain=0.3, leak=0.0, fs=FS), "leak"),
    (dict(gain=0.3, fs=-5.0), "fs"),
    (dict(gain=[0.3, 0.4], leak=[1.0, 1.0, 1.0], fs=FS), "leak|gain"),
])
def test_integrator_bad_input(kwargs, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.integrator(**kwargs)


def test_integrator_requires_fs():
    # fs is a required keyword-only argument: forgetting it is a TypeError naming it
    with pytest.raises(TypeError, match="fs"):
        lq.integrator(gain=0.3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(noise_var=0.0), "noise_var"),
    (dict(noise_var=-1.0), "noise_var"),
    (dict(noise_var=np.nan), "noise_var"),
    (dict(noise_var=[1.0, 1.0]), "noise_var"),
    (dict(fudge=0.0), "fudge"),
    (dict(fudge=np.inf), "fudge"),
    (dict(og_model=-1.0), "og_model"),
    (dict(model="ar2"), "model"),
    (dict(loop=lq.Loop(1000.0)), "fs"),
    (dict(loop=500.0), "loop"),
])
def test_lqg_bad_input(kwargs, match):
    args = dict(model=MODEL, loop=lq.Loop(FS), noise_var=1.0)
    args.update(kwargs)
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.lqg(**args)
    with pytest.raises(lq.LqgDesignError, match=match):
        kalman_predictor(**args)


@pytest.mark.parametrize("args, match", [
    ((np.eye(2), np.ones((3, 1)), np.ones((1, 2))), "B1"),
    ((np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 2))), "A1"),
    ((np.eye(2), np.ones((2, 2)), np.ones((1, 2))), "one per mode"),
    ((np.eye(2) * np.nan, np.ones((2, 1)), np.ones((1, 2))), "A1"),
])
def test_from_rtc_form_bad_input(args, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.from_rtc_form(*args, fs=FS)


def test_controller_checks():
    with pytest.raises(lq.LqgDesignError, match="StateSpace"):
        lq.to_rtc_form(np.eye(2))
    continuous = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(lq.LqgDesignError, match="discrete"):
        lq.to_rtc_form(continuous)
    non_square = control.ss([[0.5]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]], 1 / FS)
    with pytest.raises(lq.LqgDesignError, match="as many inputs as outputs"):
        lq.residual_variance(non_square, MODEL, lq.Loop(FS), 0.0)


@pytest.mark.parametrize("form, match", [
    ("not a form", "InnovationForm"),
    (lq.InnovationForm(np.eye(2) * 0.5, np.ones((1, 2)), np.ones((3, 1)), np.eye(1), FS), "shapes"),
    (lq.InnovationForm(np.eye(1) * 0.5, np.ones((1, 1)), np.ones((1, 1)), -np.eye(1), FS),
     "positive definite"),
])
def test_from_innovation_bad_input(form, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.DisturbanceModel.from_innovation(form)


def test_series_without_modes_and_singular_noise_are_refused():
    with pytest.raises(lq.LqgDesignError, match="at least one column"):
        lq.simulate(lq.integrator(0.3, fs=FS), np.zeros((10, 0)), lq.Loop(FS))
    no_direct_noise = lq.DisturbanceModel([[0.9]], [[1.0]], [[1.0]], [[0.0]], fs=FS)
    with pytest.raises(lq.LqgDesignError, match="noise_var"):
        lq.minimum_variance(no_direct_noise, lq.Loop(FS), 0.0)


# ------------------------------------------------------------------ Actuator
def _zoh_ahead_response(A, B, C, f, fs):
    """``z H_zoh(z)`` of a continuous (A, B, C) by scipy's ZOH discretisation (the actuator
    convention: the position at the end of the frame the command is held over)."""
    from scipy.signal import cont2discrete
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, np.zeros((1, 1))), 1 / fs, method="zoh")
    z = np.exp(2j * np.pi * np.asarray(f) / fs)
    n = Ad.shape[0]
    return np.array([zk * (Cd @ np.linalg.solve(zk * np.eye(n) - Ad, Bd) + Dd)[0, 0]
                     for zk in z])


@pytest.mark.parametrize("damping", [0.3, 1.0, 1 + 1e-7, 1.5, 3.0, 10.0])
def test_second_order_actuator_matches_scipy_zoh_of_the_companion_form(damping):
    # independent route: scipy's ZOH (a matrix exponential) of the textbook companion form
    # H = w_n^2 / (s^2 + 2 zeta w_n s + w_n^2). That route is itself accurate only while the
    # two poles are within a few decades (measured: 1e-14 at zeta 3, 3e-11 at 30, 7e-7 at
    # 300, 1.6e-2 at 3000), hence zeta <= 10 and 1e-11.
    wb = 2 * np.pi * 10.0
    b = 1 - 2 * damping**2
    wn = wb / np.sqrt(b + np.sqrt(b * b + 1))
    A = np.array([[0.0, 1.0], [-wn**2, -2 * damping * wn]])
    f = np.linspace(0.0, FS / 2, 51)
    ref = _zoh_ahead_response(A, np.array([[0.0], [wn**2]]), np.array([[1.0, 0.0]]), f, FS)
    act = lq.Actuator(10.0, order=2, damping=damping)
    np.testing.assert_allclose(act.response(f, fs=FS), ref, rtol=0, atol=1e-11)


@pytest.mark.parametrize("damping", [1e2, 1e4, 1e6, 1e8, 1e20, 1e200, 1.7e308])
def test_heavily_overdamped_actuator_tends_to_the_first_order_one(damping):
    # issue 16 item 9: damping >= 1e4 raised ZeroDivisionError. The two real poles are
    # p1 -> w_b and p2 ~ 4 zeta^2 w_b; the fast lag 1 / (1 + s / p2) changes the response by
    # about w / p2 times the first-order one's |G1(w)| <= w_b / w, i.e. by <= 1 / (4 zeta^2)
    # (measured 0.234 / zeta^2), down to rounding (1e-16) once that is below it
    act = lq.Actuator(10.0, order=2, damping=damping)
    A, B, C, D = act.matrices(fs=FS)
    assert all(np.all(np.isfinite(x)) for x in (A, B, C, D))
    assert np.max(np.abs(np.linalg.eigvals(A))) < 1
    f = np.linspace(0.0, FS / 2, 51)
    first = lq.Actuator(10.0).response(f, fs=FS)
    np.testing.assert_allclose(act.response(f, fs=FS), first, rtol=0,
                               atol=0.25 / damping / damping + 1e-15)
    assert act.response([0.0], fs=FS)[0] == pytest.approx(1.0, abs=1e-15)


def test_overdamped_actuator_bandwidth_is_its_minus_3_db_point():
    # the continuous cascade p1 p2 / ((s + p1)(s + p2)) has |H(j w_b)| = 1/sqrt(2) exactly,
    # and its poles have the sum 2 zeta w_n and product w_n^2 of the companion form
    for damping in (1.0, 2.0, 1e3, 1e6):
        Ac, Bc, Cc = lq.Actuator(12.0, order=2, damping=damping).continuous()
        s = 2j * np.pi * 12.0
        H = (Cc @ np.linalg.solve(s * np.eye(2) - Ac, Bc))[0, 0]
        assert abs(H) == pytest.approx(1 / np.sqrt(2), rel=1e-12)
        p1, p2 = -np.diag(Ac)
        wn = np.sqrt(p1 * p2)
        assert (p1 + p2) / (2 * wn) == pytest.approx(damping, rel=1e-12)
    with pytest.raises(lq.LqgDesignError, match="damping.*order=1"):
        lq.Actuator(12.0, order=2, damping=1e200).continuous()


@pytest.mark.parametrize("kwargs, match", [
    (dict(bandwidth=None), "bandwidth"),
    (dict(bandwidth=-np.inf), "bandwidth"),
    (dict(bandwidth=10.0, order=True), "order"),
    (dict(bandwidth=10.0, order="2"), "order"),
    (dict(bandwidth=10.0, order=2, damping=np.inf), "damping"),
    (dict(bandwidth=10.0, order=2, damping=-0.5), "damping"),
    (dict(bandwidth=10.0, order=2, damping="low"), "damping"),
    (dict(bandwidth=10.0, stroke=np.nan), "stroke"),
    (dict(bandwidth=10.0, stroke=-1.0), "stroke"),
    (dict(bandwidth=10.0, delay=1.0), "delay"),
    (dict(bandwidth=10.0, delay=True), "delay"),
    # 1e9 frames of extra delay built a matrix of 1e9 states, one np.block at a time
    (dict(bandwidth=10.0, delay=10**9), r"delay must be an integer in \[0, 100\]"),
])
def test_actuator_constructor_bad_input(kwargs, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.Actuator(**kwargs)


@pytest.mark.parametrize("call, match", [
    (lambda a: a.matrices(fs=0.0), "fs"),
    (lambda a: a.matrices(fs=np.inf), "fs"),
    (lambda a: a.response([10.0], fs=-1.0), "fs"),
    (lambda a: a.response([300.0], fs=FS), "freqs"),
    (lambda a: a.response([np.nan], fs=FS), "freqs"),
    (lambda a: a.response("ten", fs=FS), "freqs"),
])
def test_actuator_method_bad_input(call, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        call(lq.Actuator(10.0, order=2, damping=0.5))


@pytest.mark.parametrize("bandwidth", [1e5, 1e7, 1e10, 1e13])
@pytest.mark.parametrize("damping", [0.05, 0.3, 0.999])
def test_very_fast_underdamped_actuator_is_the_ideal_one(bandwidth, damping):
    # a mirror far faster than the frame reaches the held command within it: the transient
    # left at the end of the frame is exp(-zeta w_n T) <= exp(-60), so the response is 1 to
    # rounding. The companion form's w_n^2 entries lost eps (w_n T)^2 of it (DC gain 1 + 1.2e-7
    # at 1e10 Hz); with the velocity scaled by w_n the ZOH is exact to rounding
    act = lq.Actuator(bandwidth, order=2, damping=damping)
    f = np.linspace(0.0, FS / 2, 51)
    np.testing.assert_allclose(act.response(f, fs=FS), 1.0, rtol=0, atol=1e-15)


@pytest.mark.parametrize("order, damping", [(1, 0.7), (2, 0.3), (2, 3.0), (2, 1e6)])
def test_actuator_bandwidth_down_to_the_smallest_keeps_unit_dc_gain(order, damping):
    # a slow mirror's discrete pole exp(-2 pi f_b / fs) rounds towards 1: at 1e-14 Hz the DC
    # gain was 1.13, at 1e-20 Hz infinite. At the smallest accepted bandwidth, 1e-7 fs, it is
    # 1 to eps fs / (2 pi f_b) = 4e-10 (measured 6e-11); below, refused
    for fs in (500.0, 3000.0):
        act = lq.Actuator(1e-7 * fs, order=order, damping=damping)
        A, B, C, D = act.matrices(fs=fs)
        dc = (D + C @ np.linalg.solve(np.eye(A.shape[0]) - A, B))[0, 0]
        assert dc == pytest.approx(1.0, abs=4e-10)
        with pytest.raises(lq.LqgDesignError, match=r"bandwidth must be >= 1e-07 fs"):
            lq.Actuator(0.9e-7 * fs, order=order, damping=damping).matrices(fs=fs)


# ------------------------------------------------------------------ sine test
_SINE_FREQS = [2.0, 4.0]


def _sine_data():
    return lq.identify.simulate_sine_test(lq.Actuator(10.0), _SINE_FREQS, fs=FS, amplitude=1.0)


@pytest.mark.parametrize("centroids, match", [
    ("records", r"centroids must be a list"),
    (lambda d: np.stack([d[0][:100], d[1][:100]]), r"centroids must be a list"),
    (lambda d: d[:1], r"centroids must be a list of 2"),
    (lambda d: [np.full(d[0].shape, "a"), d[1]], r"centroids\[0\] must be a real numeric"),
    (lambda d: [d[0], [[1 + 2j, 0j]] * 300], r"centroids\[1\] must be a real numeric"),
    (lambda d: [d[0], None], r"centroids\[1\] must be a real numeric"),
    (lambda d: [d[0], d[1][:, :1]], r"centroids\[1\] must have shape"),
    (lambda d: [d[0], d[1][None]], r"centroids\[1\] must have shape"),
    (lambda d: [d[0], np.where(np.arange(len(d[1]))[:, None] == 7, 1e300, d[1])],
     r"centroids\[1\] must have finite entries of magnitude <= 1e\+100"),
])
def test_sine_test_bad_centroids(centroids, match):
    # issue 16 item 10: string centroids raised numpy's ValueError
    data = centroids(_sine_data()) if callable(centroids) else centroids
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.identify.sine_test(_SINE_FREQS, data, fs=FS, amplitude=1.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(freqs=[2.0, np.inf]), "freqs"), (dict(freqs=[[2.0, 4.0]]), "freqs"),
    (dict(freqs=[2.0, 0.0]), "freqs"), (dict(freqs="2,4"), "freqs"),
    (dict(fs=np.nan), "fs"), (dict(fs=None), "fs"),
    (dict(amplitude=-1.0), "amplitude"), (dict(amplitude=np.inf), "amplitude"),
])
def test_sine_test_bad_arguments(kwargs, match):
    args = dict(freqs=_SINE_FREQS, centroids=_sine_data(), fs=FS, amplitude=1.0)
    args.update(kwargs)
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.identify.sine_test(args.pop("freqs"), args.pop("centroids"), **args)


@pytest.mark.parametrize("kwargs, match", [
    (dict(lost=3), "lost must be a sequence"), (dict(lost="01"), "lost must be a sequence"),
    (dict(lost=[-1]), "lost"), (dict(lost=[2]), "lost"),
    (dict(periods=0.0), "periods"), (dict(periods=1e12), r"2.5e\+14 for periods = 1e\+12"),
    (dict(actuator=lq.Actuator(1e-20)), r"bandwidth must be >= 1e-07 fs = 5e-05 Hz"),
    (dict(actuator=lq.Actuator(1e-4)), r"lead-in of 2.39e\+07 for the actuator to settle"),
    (dict(noise=-0.1), "noise"), (dict(drift=np.nan), "drift"),
    (dict(outliers=0.5), "outliers"), (dict(seed=1.5), "seed"),
    (dict(actuator="mirror"), "actuator"),
])
def test_simulate_sine_test_bad_arguments(kwargs, match):
    # periods = 1e12 asked numpy for 3.5 PiB (MemoryError), an actuator whose pole rounds to 1
    # divided by log(1) = 0, lost=3 was a TypeError
    args = dict(actuator=lq.Actuator(10.0), freqs=_SINE_FREQS, fs=FS, amplitude=1.0)
    args.update(kwargs)
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.identify.simulate_sine_test(args.pop("actuator"), args.pop("freqs"), **args)


# ------------------------------------------------------------------ huge samples
def _ar2_record(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    e = rng.standard_normal(n + 200)
    x = np.zeros_like(e)
    for k in range(2, e.size):
        x[k] = 1.5 * x[k - 1] - 0.8 * x[k - 2] + e[k]
    return x[200:, None]


@pytest.mark.parametrize("call", [
    lambda p: lq.identify.ar(p, 4, fs=FS),
    lambda p: lq.identify.subspace(p, 2, fs=FS),
    lambda p: lq.identify.noise_variance(p, fs=FS),
    lambda p: lq.identify.select_order(p, [2, 4], fs=FS),
    lambda p: lq.identify.refine(lq.identify.ar(_ar2_record(), 2, fs=FS).model, p),
    lambda p: lq.analysis.replay_variance(lq.integrator(0.3, fs=FS), p, lq.Loop(FS, 2), 1.0),
], ids=["ar", "subspace", "noise_variance", "select_order", "refine", "replay_variance"])
def test_a_huge_sample_is_refused_as_too_large_not_as_nan(call):
    # issue 16 item 17: a finite 1e300 sample overflowed inside and was reported as "must
    # not contain NaN or infinite" (ar), or raised scipy's ValueError (subspace); the limit
    # is _validate.MAX_SAMPLE, 1e100
    pol = _ar2_record()
    pol[1234] = 1e300
    with pytest.raises(lq.LqgDesignError,
                       match=r"pol must have samples of magnitude <= 1e\+100 .* got 1e\+300 at "
                             r"sample 1234 of mode 0"):
        call(pol)


def test_a_huge_sample_in_a_psd_estimate_is_refused_as_too_large():
    # welch_psd (Telemetry.disturbance_psd, the report's PSD figure) names the limit too
    x = _ar2_record()
    x[7] = 1e300
    with pytest.raises(lq.LqgDesignError, match=r"x must have samples of magnitude <= 1e\+100"):
        lq.telemetry.welch_psd(x, fs=FS)


def test_a_telemetry_record_with_a_huge_sample_is_refused_when_computed_on():
    # a Telemetry stores any finite sample (files round-trip bit for bit); the identification
    # run on its POL names the limit
    y = _ar2_record()
    y[50] = -1e300
    tel = lq.Telemetry(y, np.zeros_like(y), fs=FS, delay=2)
    with pytest.raises(lq.LqgDesignError, match=r"magnitude <= 1e\+100 .* -1e\+300"):
        lq.identify.ar(tel.pol(), 2, fs=FS)


def test_samples_up_to_the_limit_are_identified_right():
    # at the limit the identification is scale invariant: the AR coefficients of the record
    # scaled to a largest sample of 0.9e100 equal those of the record (to rounding, 1e-9),
    # and the innovation variance scales by the square of the factor
    pol = _ar2_record()
    scale = 0.9e100 / np.max(np.abs(pol))
    unit, big = lq.identify.ar(pol, 2, fs=FS), lq.identify.ar(pol * scale, 2, fs=FS)
    np.testing.assert_allclose(big.coeffs, unit.coeffs, rtol=1e-9)
    np.testing.assert_allclose(big.innovation_cov, unit.innovation_cov * scale**2, rtol=1e-9)
    # and the coefficients are the AR(2) simulated (3000 samples: standard error ~0.01)
    np.testing.assert_allclose(np.ravel(unit.coeffs), [1.5, -0.8], atol=0.05)


# ------------------------------------------------------------------ Strehl
_IMG = np.outer([0.0, 1.0, 0.0], [0.0, 1.0, 0.0])


@pytest.mark.parametrize("psf, psf_ref, match", [
    # issue 16 item 12: empty images raised numpy's zero-size ValueError
    (np.zeros((0, 0)), np.zeros((0, 0)), r"psf must be a non-empty image, got shape \(0, 0\)"),
    (_IMG, np.zeros((3, 0)), "psf_ref must be a non-empty image"),
    (np.zeros((3, 3)), _IMG, "psf must have a positive peak, got an all-zero image"),
    (_IMG, np.zeros((3, 3)), "psf_ref must have a positive peak"),
    (np.zeros((3, 3)), np.zeros((3, 3)), "psf must have a positive peak"),
    (-_IMG, _IMG, "psf must be >= 0"),
    (_IMG, _IMG - 0.5, "psf_ref must be >= 0"),
    (_IMG, np.ones((3, 4)), "same shape"),
    (_IMG, _IMG.T[None], "psf_ref must be a 2-D image"),
    (np.ones(9), np.ones(9), r"psf must be a 2-D image, got shape \(9,\)"),
    (1.0, 1.0, "psf must be a 2-D image"),
    (np.full((3, 3), "x"), _IMG, "psf must be a real numeric array"),
    (np.where(_IMG > 0, np.inf, 0.0), _IMG, "psf must not contain NaN or infinite"),
    (_IMG * 1e300, _IMG * 1e-300, "normalised alike.*overflows"),
])
def test_strehl_from_psf_bad_images(psf, psf_ref, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.analysis.strehl_from_psf(psf, psf_ref)


@pytest.mark.parametrize("call, match", [
    (lambda: lq.analysis.strehl_from_psf(_IMG, _IMG, transmission=0.0), "transmission"),
    (lambda: lq.analysis.strehl_from_psf(_IMG, _IMG, transmission=np.nan), "transmission"),
    (lambda: lq.analysis.marechal_strehl("ten", wavelength=2.2e-6), "wavefront_rms"),
    (lambda: lq.analysis.marechal_strehl([1.0, -1.0], wavelength=2.2e-6), "wavefront_rms"),
    (lambda: lq.analysis.marechal_strehl(1.0, wavelength=-2.2e-6), "wavelength"),
    (lambda: lq.analysis.tip_tilt_strehl(np.inf, wavelength=2.2e-6, diameter=38.5), "variance"),
    (lambda: lq.analysis.tip_tilt_strehl(1.0, wavelength=2.2e-6, diameter=np.inf), "diameter"),
    (lambda: lq.analysis.tip_tilt_strehl(1.0, wavelength=1e-300, diameter=1e10),
     r"lambda/D whose square is finite and > 0"),
    (lambda: lq.analysis.tip_tilt_strehl(1.0, wavelength=1e300, diameter=1e-10),
     r"lambda/D whose square is finite and > 0"),
    (lambda: lq.analysis.strehl(np.ones(3), np.ones(2), wavelength=2.2e-6, diameter=38.5),
     "wavefront_rms and tip_tilt_variance must have broadcastable shapes"),
    (lambda: lq.analysis.strehl(1.0, -4.0, wavelength=2.2e-6, diameter=38.5), "variance"),
])
def test_strehl_functions_bad_arguments(call, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        call()


# ------------------------------------------------------------------ probes
_PROBE = lq.SineProbe(57.0, 0.3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(freq=0.0), "freq"), (dict(freq=-57.0), "freq"), (dict(freq=np.inf), "freq"),
    (dict(freq="fast"), "freq"),
    (dict(freq=57.0, amplitude=0.0), "amplitude"), (dict(freq=57.0, amplitude=[]), "amplitude"),
    (dict(freq=57.0, amplitude=1e300), r"amplitude must be > 0 .* <= 1e\+100"),
    (dict(freq=57.0, amplitude=[[1.0]]), "amplitude"),
    (dict(freq=57.0, amplitude="big"), "amplitude"),
    (dict(freq=57.0, phase=np.nan), "phase"), (dict(freq=57.0, phase=()), "phase"),
])
def test_sine_probe_bad_input(kwargs, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.SineProbe(**kwargs)


@pytest.mark.parametrize("call, match", [
    (lambda: _PROBE.series(0, fs=FS), "n_steps"),
    (lambda: _PROBE.series(10.0, fs=FS), "n_steps"),
    (lambda: _PROBE.series(10, fs=100.0), "freq must be below fs/2"),
    (lambda: _PROBE.series(10, fs=FS, n_modes=0), "n_modes"),
    (lambda: lq.SineProbe(57.0, (0.3, 0.2)).series(10, fs=FS, n_modes=3), "amplitude"),
    # probe_frames had no checks: a TypeError, a ZeroDivisionError, a frequency above fs/2
    # accepted
    (lambda: lq.probes.probe_frames("many", 2, fs=FS, freq=57.0), "n_steps"),
    (lambda: lq.probes.probe_frames(10_000, 0, fs=FS, freq=57.0), "delay"),
    (lambda: lq.probes.probe_frames(10_000, 2, fs=0.0, freq=57.0), "fs"),
    (lambda: lq.probes.probe_frames(10_000, 2, fs=FS, freq=0.0), "freq"),
    (lambda: lq.probes.probe_frames(10_000, 2, fs=FS, freq=300.0), "freq must be below fs/2"),
    (lambda: lq.probes.probe_frames(100, 2, fs=FS, freq=57.0), "at least 20 probe periods"),
])
def test_probe_series_and_frames_bad_input(call, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        call()


def test_probe_frames_is_a_whole_number_of_periods():
    # 10000 frames at delay 2: 9997 usable, floor(9997 x 57 / 500) = 1139 periods of 500/57
    # frames, 9991.2 rounded
    assert lq.probes.probe_frames(10_000, 2, fs=FS, freq=57.0) == round(1139 * FS / 57.0)


_CTRL = lq.integrator(0.3, fs=FS)


@pytest.mark.parametrize("call, match", [
    # the disturbance at another rate than the loop: a silently wrong bound before
    (lambda: lq.analysis.og_crb(_CTRL, lq.DisturbanceModel.vibration(20.0, 0.05, 3.0,
                                                                     fs=1000.0),
                                lq.Loop(FS), 0.1, _PROBE, n_steps=20_000),
     r"disturbance.fs \(1000 Hz\) must equal loop.fs \(500 Hz\)"),
    (lambda: lq.analysis.og_crb(_CTRL, MODEL, lq.Loop(FS), 0.1, _PROBE, n_steps=2),
     "n_steps"),
    (lambda: lq.analysis.og_crb(_CTRL, MODEL, lq.Loop(FS), -0.1, _PROBE, n_steps=20_000),
     "noise_var"),
    (lambda: lq.analysis.og_crb(_CTRL, MODEL, lq.Loop(FS), 0.1, lq.SineProbe(57.0, (1.0, 2.0)),
                                n_steps=20_000), "amplitude"),
    (lambda: lq.analysis.og_crb(_CTRL, MODEL, lq.Loop(100.0), 0.1, _PROBE, n_steps=20_000),
     "fs|dt"),
    # a precision no command amplitude can give: numpy's overflow warning before
    (lambda: lq.tune.design_probe(_CTRL, MODEL, lq.Loop(FS), 0.1, n_steps=20_000,
                                  precision=1e-300),
     r"precision = 1e-300 needs a probe amplitude of at least .* beyond the 1e\+100"),
    (lambda: lq.tune.design_probe(_CTRL, MODEL, lq.Loop(FS), 0.1, n_steps=20_000,
                                  precision=0.0), "precision"),
    (lambda: lq.tune.design_probe(_CTRL, MODEL, lq.Loop(FS), 0.1, n_steps=20_000,
                                  precision=0.1, freqs=[]), "freqs"),
    (lambda: lq.tune.design_probe(_CTRL, MODEL, lq.Loop(FS), 0.1, n_steps=20_000,
                                  precision=0.1, freqs=[0.0, 57.0]), "freqs"),
    (lambda: lq.tune.design_probe(_CTRL, MODEL, lq.Loop(FS), 0.1, n_steps=3,
                                  precision=0.1), "n_steps"),
    (lambda: lq.tune.design_probe(_CTRL, MODEL, lq.Loop(FS, og=5.0), 0.1, n_steps=20_000,
                                  precision=0.1), "stable"),
])
def test_og_crb_and_probe_design_bad_input(call, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        call()


def test_probe_design_at_a_fine_precision_is_the_crb_amplitude():
    # a precision of 1e-6 is met by a large but storable amplitude: the Cramer-Rao bound of
    # the designed probe is the precision (the amplitude solves crb(a) = precision og)
    pd = lq.tune.design_probe(_CTRL, MODEL, lq.Loop(FS), 0.1, n_steps=20_000, precision=1e-6)
    crb = lq.analysis.og_crb(_CTRL, MODEL, lq.Loop(FS), 0.1, pd.probe, n_steps=20_000)[0]
    assert crb == pytest.approx(1e-6, rel=1e-9)


# ------------------------------------------------------------------ og_range
_OG_RANGE_BAD = [
    ((1e-300, 1.0), r"0.001 <= lo < hi <= 1000"), ((0.5, 1e4), r"0.001 <= lo < hi <= 1000"),
    ((0.0, 2.0), "og_range"), ((2.0, 0.5), "og_range"), ((1.0, 1.0), "og_range"),
    ((0.5,), "og_range"), ((0.5, 1.0, 2.0), "og_range"), ((0.5, np.nan), "og_range"),
    ("wide", "og_range"), ([[0.5, 2.0]], "og_range"),
]
_WHITE_POL = np.random.default_rng(0).standard_normal(2000)


@pytest.mark.parametrize("og_range, match", _OG_RANGE_BAD)
@pytest.mark.parametrize("call", [
    lambda r: lq.design(_WHITE_POL, fs=FS, og_range=r),
    lambda r: lq.tune.design_hybrid(np.column_stack([_WHITE_POL, _WHITE_POL[::-1]]), fs=FS,
                                    lqg_modes=[0], noise_var=1.0, og_range=r),
    lambda r: lq.tune.robust_lqg(MODEL, lq.Loop(FS), 0.1, r),
    lambda r: lq.tune.tune_integrator(MODEL, lq.Loop(FS), 0.1, og_range=r),
], ids=["design", "design_hybrid", "robust_lqg", "tune_integrator"])
def test_og_range_bad_input(call, og_range, match):
    # every robust design checks og_range first, against the og values og_sweep accepts
    with pytest.raises(lq.LqgDesignError, match=match):
        call(og_range)


@pytest.mark.parametrize("ogs, match", [
    ([1e-300], r"ogs .* in \[0.001, 1000\]"), ([1.0, 1e4], r"ogs .* in \[0.001, 1000\]"),
    ([], "ogs"), ([[0.5, 1.0]], "ogs"), ("1,2", "ogs"), ([1.0, np.inf], "ogs"),
])
def test_og_sweep_ogs_bad_input(ogs, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.analysis.og_sweep(lq.integrator(0.3, fs=FS), MODEL, lq.Loop(FS), 0.1, ogs)


def test_robust_integrator_at_the_lower_og_limit():
    # og_range = (1e-3, 1): accepted; the tuned gain is stable over the range (og g < 1 for
    # the integrator at delay 2 with leak 1: g < 1) and its reported worst ratio is the
    # sweep's maximum over the range
    tuned = lq.tune.tune_integrator(MODEL, lq.Loop(FS), 0.1, og_range=(1e-3, 1.0))
    assert 0 < tuned.gain[0] < 1
    sweep = lq.analysis.og_sweep(lq.integrator(tuned.gain, fs=FS), MODEL, lq.Loop(FS), 0.1,
                                 np.geomspace(1e-3, 1.0, 21))
    assert sweep.stable.all()
    assert np.max(sweep.ratio) == pytest.approx(tuned.cost[0], rel=1e-6)


# ------------------------------------------------------------------ split
_SLOW, _FAST = lq.Actuator(8.0), lq.Actuator(400.0, order=2, damping=0.6)


@pytest.mark.parametrize("kwargs, match", [
    (dict(cutoff=0.0), "cutoff"), (dict(cutoff=np.nan), "cutoff"), (dict(cutoff="low"), "cutoff"),
    (dict(cutoff=FS / 2), "cutoff"), (dict(cutoff=1e300), "cutoff"),
    (dict(cutoff=5.0, damping=0.0), "damping"), (dict(cutoff=5.0, damping=np.inf), "damping"),
    (dict(cutoff=5.0, damping=-1.0), "damping"), (dict(cutoff=5.0, fs=0.0), "fs"),
])
def test_split_filter_bad_input(kwargs, match):
    args = dict(fs=FS) | kwargs
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.controllers.split_filter(args.pop("cutoff"), **args)


@pytest.mark.parametrize("damping", [1e-6, 0.05, 5.0, 1e4])
def test_split_filter_contract_at_extreme_dampings(damping):
    # accepted dampings keep the contract: unit DC gain, |F(cutoff)| = 1/sqrt(2) (measured to
    # 3e-14), and a stable filter
    f = lq.controllers.split_filter(10.0, fs=FS, damping=damping)
    assert abs(f.lowpass(1.0)) == pytest.approx(1.0, abs=1e-12)
    assert abs(f.lowpass(np.exp(2j * np.pi * 10.0 / FS))) == pytest.approx(2**-0.5, abs=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(f.lowpass.A))) < 1


_SPLIT = lq.controllers.split_filter(5.0, fs=FS)
_ONE = lq.integrator(0.3, fs=FS)
_SPLIT_CTRL = lq.controllers.with_split(_ONE, _SPLIT)


@pytest.mark.parametrize("call, match", [
    (lambda: lq.controllers.with_split("ctrl", _SPLIT), "controller"),
    (lambda: lq.controllers.with_split(_ONE, 5.0), "split must be a SplitFilter"),
    (lambda: lq.controllers.with_split(_ONE, lq.controllers.split_filter(5.0, fs=1000.0)),
     "dt"),
    (lambda: lq.controllers.with_split(_ONE, _SPLIT, compensate="M5"), "compensate"),
    (lambda: lq.controllers.with_split(_SPLIT_CTRL, _SPLIT), "split controller"),
    (lambda: lq.analysis.split_analysis(_ONE, MODEL, lq.Loop(FS), 0.1, slow=_SLOW, fast=_FAST),
     "split controller"),
    (lambda: lq.analysis.split_analysis(_SPLIT_CTRL, MODEL, lq.Loop(FS), 0.1, slow="M5",
                                        fast=_FAST), "slow"),
    (lambda: lq.analysis.split_analysis(_SPLIT_CTRL, MODEL, lq.Loop(FS), 0.1, slow=_SLOW,
                                        fast=None), "fast"),
    (lambda: lq.analysis.split_analysis(_SPLIT_CTRL, MODEL, lq.Loop(FS), -0.1, slow=_SLOW,
                                        fast=_FAST), "noise_var"),
    (lambda: lq.analysis.split_analysis(
        _SPLIT_CTRL, lq.DisturbanceModel.vibration(20.0, 0.05, 3.0, fs=1000.0), lq.Loop(FS),
        0.1, slow=_SLOW, fast=_FAST), "fs"),
    (lambda: lq.analysis.split_analysis(_SPLIT_CTRL, lq.DisturbanceModel.stack([MODEL, MODEL]),
                                        lq.Loop(FS), 0.1, slow=_SLOW, fast=_FAST), "channel"),
    (lambda: lq.analysis.split_correction(_ONE, slow=_SLOW, fast=_FAST), "split controller"),
])
def test_split_bad_input(call, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        call()


def test_split_with_an_overdamped_slow_mirror_compensated():
    # with_split compensated by a heavily overdamped slow mirror (damping 1e6, which raised
    # ZeroDivisionError in Actuator.matrices) is the one compensated by its first-order limit
    # (the two models differ by 2e-13, item 9's test)
    over = lq.controllers.with_split(_ONE, _SPLIT, compensate=lq.Actuator(8.0, order=2,
                                                                          damping=1e6))
    first = lq.controllers.with_split(_ONE, _SPLIT, compensate=lq.Actuator(8.0))
    f = np.linspace(0.5, FS / 2, 40)
    z = np.exp(2j * np.pi * f / FS)
    np.testing.assert_allclose(np.asarray(over(z)), np.asarray(first(z)), rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------ Close
@pytest.mark.parametrize("kwargs, match", [
    (dict(p=0.0), "p"), (dict(p=-0.3), "p"), (dict(p=np.nan), "p"), (dict(p=1.5), "p"),
    (dict(p="fast"), "p"),
    (dict(q=0.0), "q"), (dict(q=-1e-3), "q"), (dict(q=np.inf), "q"), (dict(q=0.5), "q"),
    (dict(q=(1e-3,) * 3), "q"), (dict(q=[[1e-3]]), "q"), (dict(q="small"), "q"),
    (dict(setpoint=1.0), "setpoint"), (dict(setpoint=-1.0), "setpoint"),
    (dict(setpoint=np.nan), "setpoint"), (dict(setpoint="zero"), "setpoint"),
    (dict(lag=0), "lag"), (dict(lag=1.5), "lag"), (dict(lag=True), "lag"),
])
def test_close_constructor_bad_input(kwargs, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.tune.Close(**kwargs)


# ------------------------------------------------------------------ hybrid
_TWO = lq.integrator([0.3, 0.4], fs=FS)


@pytest.mark.parametrize("controllers, modes, match", [
    ([], None, "controllers must be a non-empty sequence"),
    (_ONE, None, "controllers must be a non-empty sequence"),
    ("ab", None, r"controllers\[0\]"),
    ([_ONE, "x"], None, r"controllers\[1\]"),
    ([_ONE, lq.integrator(0.3, fs=1000.0)], None, "one rate"),
    ([_ONE, _SPLIT_CTRL], None, r"controllers\[1\].*split controller"),
    ([_ONE, _ONE], [[0], [0]], "every mode 0..1 once"),
    ([_ONE, _ONE], [[0], [2]], "every mode 0..1 once"),
    ([_ONE, _ONE], [[0]], "modes"),
    ([_ONE, _TWO], [[0], [1]], r"as many as its channels: \[1, 2\]"),
    ([_ONE, _ONE], [[0.0], [1.0]], "modes"),
    ([_ONE, _ONE], [[True], [False]], "modes"),
    ([_ONE, _ONE], "01", "modes"),
    ([_ONE, _ONE], [[], [0, 1]], "modes"),
])
def test_hybrid_bad_input(controllers, modes, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.controllers.hybrid(controllers, modes=modes)


def test_hybrid_in_any_mode_order_is_the_block_diagonal_controller():
    # modes [[2], [0, 1]]: mode 2 by the first controller, modes 0, 1 by the second; its
    # response is the permuted block diagonal of the two responses
    h = lq.controllers.hybrid([_ONE, _TWO], modes=[[2], [0, 1]])
    z = np.exp(2j * np.pi * np.array([3.0, 40.0]) / FS)
    H = np.asarray(h(z))
    one, two = np.asarray(_ONE(z)).reshape(-1), np.asarray(_TWO(z))
    np.testing.assert_allclose(H[2, 2], one, rtol=1e-12)
    np.testing.assert_allclose(H[:2, :2], two, rtol=1e-12)
    assert np.all(H[2, :2] == 0) and np.all(H[:2, 2] == 0)
