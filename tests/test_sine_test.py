"""Slow-mirror bandwidth from sine tests: circles, their failures, and the fitted actuator."""

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.identify import simulate_sine_test, sine_test

FS = 500.0
FREQS = np.geomspace(0.5, 60.0, 15)


@pytest.mark.parametrize("actuator", [lq.Actuator(10.0), lq.Actuator(7.0, order=2, damping=0.4),
                                      lq.Actuator(15.0, delay=2)])
def test_noise_free_circles_are_the_actuator_response(actuator):
    data = simulate_sine_test(actuator, FREQS, fs=FS, amplitude=3.0)
    st = sine_test(FREQS, data, fs=FS, amplitude=3.0)
    G = actuator.response(FREQS, fs=FS)
    assert st.usable.all()
    np.testing.assert_allclose(st.gain, np.abs(G), rtol=1e-6)
    np.testing.assert_allclose(st.diameter, 2 * 3.0 * np.abs(G), rtol=1e-6)
    np.testing.assert_allclose(np.exp(1j * st.phase), np.exp(1j * np.angle(G)), atol=1e-6)
    model = "first-order" if actuator.order == 1 else "second-order"
    fit = st.fit(model=model)
    assert fit.bandwidth == pytest.approx(actuator.bandwidth, rel=1e-6)
    if actuator.order == 2:
        assert fit.damping == pytest.approx(actuator.damping, rel=1e-5)


@pytest.mark.parametrize("bandwidth", [5.0, 10.0, 20.0])
def test_bandwidth_within_5_percent_with_noise_drift_outliers_and_lost_tests(bandwidth):
    # the target: 2 % centroid noise, a slow drift, a fifth of the tests unusable
    mirror = lq.Actuator(bandwidth)
    lost = [1, 6, 11]
    for seed in range(3):
        data = simulate_sine_test(mirror, FREQS, fs=FS, amplitude=10.0, noise=0.02, drift=0.1,
                                  outliers=0.01, lost=lost, seed=seed)
        st = sine_test(FREQS, data, fs=FS, amplitude=10.0)
        assert not st.usable[lost].any()
        assert all("lost" in st.reason[i] for i in lost)
        assert st.fit(model="first-order").bandwidth == pytest.approx(bandwidth, rel=0.05)


def test_reported_standard_error_matches_the_scatter():
    # 40 noisy tests at 12 Hz: the spread of the gain against its reported standard error
    # (the spread of a standard deviation from 40 draws is about 11 %)
    mirror, f = lq.Actuator(10.0), np.array([12.0])
    gains, stds = [], []
    for seed in range(40):
        data = simulate_sine_test(mirror, f, fs=FS, amplitude=1.0, noise=0.05, seed=seed)
        st = sine_test(f, data, fs=FS, amplitude=1.0)
        gains.append(st.gain[0])
        stds.append(st.gain_std[0])
    assert np.mean(gains) == pytest.approx(abs(mirror.response(f, fs=FS)[0]), rel=0.01)
    assert 0.7 < np.std(gains, ddof=1) / np.mean(stds) < 1.35


def test_no_circle_where_none_can_be_fitted():
    mirror = lq.Actuator(10.0)
    good = simulate_sine_test(mirror, [5.0], fs=FS, amplitude=1.0, noise=0.01, seed=0)[0]
    rng = np.random.default_rng(1)
    ellipse = good * [1.0, 0.5]
    noise_only = rng.standard_normal(good.shape) * 0.01
    short = good[:200]                                   # 2 periods at 5 Hz
    st = sine_test([5.0, 5.0, 5.0, 5.0, 250.0], [good, ellipse, noise_only, short, good],
                   fs=FS, amplitude=1.0)
    assert st.usable.tolist() == [True, False, False, False, False]
    assert "not a circle" in st.reason[1]
    assert "no circle above the noise" in st.reason[2]
    assert "periods" in st.reason[3]
    assert "fs/2" in st.reason[4]
    assert np.isnan(st.diameter[1:]).all() and st.reason[0] == ""


def test_sine_test_bad_input():
    data = simulate_sine_test(lq.Actuator(10.0), [2.0, 4.0], fs=FS, amplitude=1.0)
    with pytest.raises(lq.LqgDesignError, match="centroids"):
        sine_test([2.0, 4.0], data[:1], fs=FS, amplitude=1.0)
    with pytest.raises(lq.LqgDesignError, match=r"centroids\[1\]"):
        sine_test([2.0, 4.0], [data[0], data[1][:, 0]], fs=FS, amplitude=1.0)
    with pytest.raises(lq.LqgDesignError, match="amplitude"):
        sine_test([2.0, 4.0], data, fs=FS, amplitude=0.0)
    with pytest.raises(lq.LqgDesignError, match="fs"):
        sine_test([2.0, 4.0], data, fs=0.0, amplitude=1.0)
    with pytest.raises(lq.LqgDesignError, match="freqs"):
        sine_test([2.0, np.nan], data, fs=FS, amplitude=1.0)
    with pytest.raises(lq.LqgDesignError, match="freqs"):
        sine_test([2.0, -4.0], data, fs=FS, amplitude=1.0)
    st = sine_test([2.0, 4.0], data, fs=FS, amplitude=1.0)
    with pytest.raises(lq.LqgDesignError, match="model"):
        st.fit(model="third-order")
    with pytest.raises(lq.LqgDesignError, match="at least 3"):
        st.fit(model="second-order")
    with pytest.raises(lq.LqgDesignError, match="actuator"):
        simulate_sine_test(10.0, [2.0], fs=FS, amplitude=1.0)
    with pytest.raises(lq.LqgDesignError, match="outliers"):
        simulate_sine_test(lq.Actuator(10.0), [2.0], fs=FS, amplitude=1.0, outliers=0.6)


def test_too_few_frames_give_no_circle():
    # 4 good frames of 8 at 200 Hz: an exact fit with no residual, refused
    data = simulate_sine_test(lq.Actuator(10.0), [200.0], fs=FS, amplitude=1.0, periods=3.2)
    short = data[0][:8].copy()
    short[::2] = np.nan
    st = sine_test([200.0], [short], fs=FS, amplitude=1.0)
    assert not st.usable[0] and "lost" in st.reason[0]
    with pytest.raises(lq.LqgDesignError, match="lost"):
        simulate_sine_test(lq.Actuator(10.0), [2.0, 3.0], fs=FS, amplitude=1.0, lost=[2])
    with pytest.raises(lq.LqgDesignError, match="order"):
        lq.Actuator(10.0, order=2.0)
    with pytest.raises(lq.LqgDesignError, match="bandwidth"):
        lq.Actuator(1e300).discrete(fs=FS)


def test_second_order_fit_of_a_first_order_mirror_heads_to_large_damping():
    # a first-order mirror seen through a second-order model: the fit drives the damping up
    # (overdamped, the fast pole leaving), which raised ZeroDivisionError from damping 1e4
    # (issue 16 item 9); noise-free circles are met to rounding, so the fitted model's
    # response equals the mirror's to the fit's tolerance (measured 1e-9)
    mirror = lq.Actuator(10.0)
    data = simulate_sine_test(mirror, FREQS, fs=FS, amplitude=3.0)
    fit = sine_test(FREQS, data, fs=FS, amplitude=3.0).fit(model="second-order")
    assert fit.order == 2 and fit.damping > 1e3
    np.testing.assert_allclose(np.abs(fit.response(FREQS, fs=FS)),
                               np.abs(mirror.response(FREQS, fs=FS)), rtol=1e-7)


def test_a_constant_record_is_an_unusable_test_with_its_reason():
    # issue 16 item 10: a constant centroid record raised scipy's "array must not contain
    # infs or NaNs" (a zero residual scale); a centre that never moves draws no circle
    good = simulate_sine_test(lq.Actuator(10.0), [5.0], fs=FS, amplitude=1.0, noise=0.01,
                              seed=0)[0]
    still = np.zeros_like(good)
    tip_only = good.copy()
    tip_only[:, 1] = 0.3
    st = sine_test([5.0, 5.0, 5.0, 5.0], [still, still + 2.5, tip_only, good], fs=FS,
                   amplitude=1.0)
    assert st.usable.tolist() == [False, False, False, True]
    assert "constant on tip and tilt" in st.reason[0] and "constant on tip and" in st.reason[1]
    assert "constant on tilt" in st.reason[2] and "tip and" not in st.reason[2]
    assert np.isnan(st.gain[:3]).all()
    # the usable test is the one fitted alone
    alone = sine_test([5.0], [good], fs=FS, amplitude=1.0)
    assert st.gain[3] == alone.gain[0] and st.gain_std[3] == alone.gain_std[0]


@pytest.mark.parametrize("amplitude", [1e-100, 1e-8, 1e40, 1e99])
def test_circles_do_not_depend_on_the_units_of_the_centroids(amplitude):
    # the fit works in units of each axis' largest centre: the same test in other units
    # gives the same gains and errors (measured to 4e-11 and 5e-9; the robust fit's
    # iterations stop at tolerances relative to the data, hence 1e-8)
    mirror = lq.Actuator(10.0)
    unit = simulate_sine_test(mirror, FREQS, fs=FS, amplitude=1.0, noise=0.01, seed=1)
    ref = sine_test(FREQS, unit, fs=FS, amplitude=1.0)
    scaled = sine_test(FREQS, [c * amplitude for c in unit], fs=FS, amplitude=amplitude)
    assert scaled.usable.all()
    np.testing.assert_allclose(scaled.gain, ref.gain, rtol=1e-8)
    np.testing.assert_allclose(scaled.gain_std, ref.gain_std, rtol=1e-6)
    np.testing.assert_allclose(scaled.diameter, ref.diameter * amplitude, rtol=1e-8)


def test_fit_of_exact_gains_with_zero_error():
    # a SineTest built by hand with exact gains and zero standard errors: the fit's weights
    # are capped (1e12) instead of infinite, and the bandwidth is recovered to rounding
    mirror = lq.Actuator(8.0)
    f = np.array([2.0, 6.0, 12.0, 30.0])
    G = mirror.response(f, fs=FS)
    st = lq.identify.SineTest(f, 2 * np.abs(G), np.abs(G), np.zeros(4), np.angle(G),
                              ("",) * 4, 1.0, FS)
    assert st.fit().bandwidth == pytest.approx(8.0, rel=1e-9)
