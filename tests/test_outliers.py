"""Glitches in a POL record: lqgdesign.identify.find_outliers / repair_outliers, and their use
in design() and design_hybrid() (issue 16, item 5)."""

import warnings

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.disturbances import Vibration
from lqgdesign.identify import (
    OUTLIER_MAX_BURST,
    OUTLIER_THRESHOLD,
    find_outliers,
    repair_outliers,
)

FS = 500.0
LOOP = lq.Loop(FS, 2)
V = lq.DisturbanceModel.vibration
# the issue's record: a 30 Hz line under unit noise, 6000 samples
TRUE = V(30.0, 0.01, 5.0, fs=FS)
# a small search keeps each design to about a second; on the clean record it gives 1.002
# times the bound, as the default search does (1.001)
SMALL = {"orders": (2, 4), "fine": False}


def issue_record(seed=0, n=6000):
    rng = np.random.default_rng(seed)
    return TRUE.simulate(n, seed=rng)[:, 0] + rng.standard_normal(n)


def ratio(controller):
    return float(lq.residual_variance(controller, TRUE, LOOP, 1.0)[0]
                 / lq.minimum_variance(TRUE, LOOP, 1.0)[0])


def outlier_warnings(caught):
    return [w for w in caught if issubclass(w.category, lq.OutlierWarning)]


# ------------------------------------------------------------------ detection
@pytest.mark.parametrize("frames", [[3000], [0], [5999], [1, 2000, 2001, 4000],
                                    [0, 1, 2], [5995, 5996, 5997, 5998, 5999],
                                    list(range(100, 100 + OUTLIER_MAX_BURST))])
def test_garbage_frames_are_found_exactly(frames):
    # single spikes, several, a burst of random garbage as long as is repaired, and spikes
    # and bursts at either end of the record (where only one side has neighbours)
    x = issue_record()
    x[frames] = np.random.default_rng(1).uniform(-1e6, 1e6, len(frames))
    assert np.flatnonzero(find_outliers(x)).tolist() == frames


@pytest.mark.parametrize("where", [slice(100, 104), slice(0, 4), slice(5996, 6000)])
def test_a_burst_filled_with_one_value_is_found(where):
    # a lost frame filled with a constant: only its edges jump (an end has one edge)
    x = issue_record()
    x[where] = 5e3
    assert np.flatnonzero(find_outliers(x)).tolist() == list(range(6000))[where]


def test_a_glitch_hidden_under_a_strong_line_is_found():
    # a 200 Hz line of 24 mas rms (the MICADO one) over noise of 0.2 mas rms: the first
    # difference has a scale of about 45 mas, so two 100 mas glitches are well inside its
    # threshold, yet they carry 2e4 / 6000 = 3.3 mas^2 of white power; the AR
    # interpolation residual finds each at its frame
    rng = np.random.default_rng(6)
    clean = V(200.0, 0.001, 24.0, fs=FS).simulate(6000, seed=rng)[:, 0] \
        + 0.2 * rng.standard_normal(6000)
    x = clean.copy()
    x[[2000, 2010]] += [100.0, -100.0]
    assert 100.0 < OUTLIER_THRESHOLD * 1.4826 * np.median(np.abs(np.diff(x))) / 2
    assert np.flatnonzero(find_outliers(x)).tolist() == [2000, 2010]
    nv = [lq.identify.noise_variance(r, fs=FS)[0] for r in (clean, x, repair_outliers(x))]
    # the repaired record's floor is the clean one's (2 interpolated samples of 6000 move
    # it by far less than 1 %); left in, the glitches lift it 4.7-fold (1.60 against 0.34:
    # the Hann windows of the Welch estimate weight them by where they fall)
    assert nv[2] == pytest.approx(nv[0], rel=0.01) and nv[1] > 3 * nv[0]


def test_per_mode_and_extreme_values():
    x = np.column_stack([issue_record(0), issue_record(1)])
    x[3000, 1] = 1e300          # finite, but its square is not
    x[10, 0] = -1e300
    mask = find_outliers(x)
    assert mask.shape == x.shape
    assert np.flatnonzero(mask[:, 0]).tolist() == [10]
    assert np.flatnonzero(mask[:, 1]).tolist() == [3000]
    fixed = repair_outliers(x)
    assert np.all(np.abs(fixed) < 100) and np.array_equal(fixed[~mask], x[~mask])


def test_step_long_burst_and_too_many_are_refused_naming_the_frames():
    x = issue_record()
    step = x.copy()
    step[3000:] += 200.0
    with pytest.raises(lq.LqgDesignError, match=r"pol jumps at frame 3000 .* a step"):
        find_outliers(step)
    burst = x.copy()
    burst[200:200 + OUTLIER_MAX_BURST + 5] = 1e4
    with pytest.raises(lq.LqgDesignError, match=r"frame 200 .* does not come back"):
        find_outliers(burst)
    many = x.copy()
    many[::50] = 1e4            # 2 % of the frames
    with pytest.raises(lq.LqgDesignError,
                       match=r"120 outlying samples \(frames 0, 50, 100, .*more than 1%"):
        find_outliers(many)
    two = np.column_stack([x, step])
    with pytest.raises(lq.LqgDesignError, match="pol mode 1 jumps at frame 3000"):
        find_outliers(two)


def test_bad_arguments():
    x = issue_record()
    for bad in (0.0, -1.0, np.nan, "a"):
        with pytest.raises(lq.LqgDesignError, match="threshold"):
            find_outliers(x, threshold=bad)
    with pytest.raises(lq.LqgDesignError, match="pol"):
        find_outliers(x[:10])
    with pytest.raises(lq.LqgDesignError, match="pol"):
        find_outliers(np.where(np.arange(6000) == 5, np.inf, x))
    with pytest.raises(lq.LqgDesignError, match="mask"):
        repair_outliers(x, mask=np.zeros(5999, dtype=bool))
    with pytest.raises(lq.LqgDesignError, match="mask"):
        repair_outliers(x, mask=np.zeros(6000))
    with pytest.raises(lq.LqgDesignError, match="mask must cover at most 1%"):
        repair_outliers(x, mask=np.arange(6000) % 20 == 0)


def _clean_records():
    """Clean records of the toolbox's scenarios: (name, record)."""
    out = []
    for case, mag, seed in [("atm", 8.0, 0), ("atm+windshake", 13.25, 1),
                            ("atm+windshake+vibrations", 13.25, 2),
                            ("atm+windshake+vibrations", 6.0, 3),
                            ("atm+windshake+vibrations", 16.0, 4)]:
        sc = lq.scenarios.micado(case, magnitude=mag, seed=seed)
        rng = np.random.default_rng(seed + 10)
        out.append((f"micado {case} mag {mag}",
                    sc.d + rng.standard_normal(sc.d.shape) * np.sqrt(sc.noise_var)))
        out.append((f"micado {case} noise-free", sc.d))
    t = np.arange(6000)
    out.append(("pure 240 Hz line", np.sin(2 * np.pi * 240.0 / FS * t + 0.3)))
    for f, zeta in [(20.0, 0.001), (60.0, 0.01), (200.0, 0.001), (240.0, 0.001),
                    (249.0, 0.0001)]:
        rec = V(f, zeta, 5.0, fs=FS).simulate(6000, seed=int(f))[:, 0]
        out.append((f"line {f} Hz damping {zeta}, low noise",
                    rec + 1e-3 * np.random.default_rng(1).standard_normal(6000)))
    return out


def test_no_outlier_on_clean_records():
    # the detector must not fire on the toolbox's clean records: MICADO cases bright and
    # faint, with and without noise, strong lines at 20, 60 and 200 Hz, near-Nyquist and
    # pure lines. Both stages' statistics stay below 6 on such records (module docstring;
    # Gaussian tails), so the threshold of 8 has a margin of 1.3 or more on each
    for name, rec in _clean_records():
        assert not find_outliers(rec).any(), name
        assert not find_outliers(rec, threshold=6.0).any(), name


def test_no_outlier_on_clean_high_order_records():
    sc = lq.scenarios.micado_high_orders(
        modes=(5, 6), seed=3,
        astigmatism_vibrations=[Vibration(30.0, 0.001, 20.0, 20.0),
                                Vibration(120.0, 0.002, 10.0, 10.0)])
    rng = np.random.default_rng(4)
    for rec in (sc.d, sc.d + rng.standard_normal(sc.d.shape) * np.sqrt(sc.noise_var)):
        assert not find_outliers(rec, threshold=6.0).any()


def test_a_growing_vibration_is_not_an_outlier():
    # non-stationary: a 200 Hz line, 30 times the noise, that grows from nothing halfway
    # through over 0.5 s (a line of damping 0.001 at 200 Hz has a time constant of 0.8 s);
    # the local scale (blocks of 256 samples) keeps its loud half from looking outlying
    rng = np.random.default_rng(5)
    t = np.arange(6000)
    envelope = np.clip((t - 3000) / 250, 0.0, 1.0)
    rec = 30.0 * np.sin(2 * np.pi * 200.0 / FS * t) * envelope + rng.standard_normal(t.size)
    assert not find_outliers(rec).any()


# ------------------------------------------------------------------ repair
def test_repair_is_the_optimal_interpolation_of_the_process():
    # 150 isolated samples knocked out of an AR(2) record (a 60 Hz line of damping 0.05,
    # no noise). For an AR(p) process with prediction-error filter c (c_0 = 1) the best
    # linear interpolation of one missing sample from the whole record is
    # x_t = -sum_k (r_k / r_0) (x_{t-k} + x_{t+k}), r_k = sum_i c_i c_{i+k}, with error
    # variance s^2 / r_0 (s^2 the innovation variance). The repair, with AR(32) fitted to
    # the record, must give those values and that error
    model = V(60.0, 0.05, 5.0, fs=FS)
    a = np.array([model.A[0, 0], model.A[0, 1]])     # companion form: x_k = a1 x_{k-1} + ..
    c = np.array([1.0, -a[0], -a[1]])
    s2 = float((model.B @ model.B.T)[0, 0])
    r = np.array([c[: 3 - k] @ c[k:] for k in range(3)])
    n = 40_000
    x = model.simulate(n, seed=7)[:, 0]
    miss = np.arange(100, n - 100, 263)[:150]
    mask = np.zeros(n, dtype=bool)
    mask[miss] = True
    fixed = repair_outliers(np.where(mask, 1e6, x), mask=mask)
    best = -(r[1] * (x[miss - 1] + x[miss + 1]) + r[2] * (x[miss - 2] + x[miss + 2])) / r[0]
    sigma = np.sqrt(s2 / r[0])
    # the AR(32) fit on 40 000 samples moves the interpolated values by far less than
    # the interpolation error itself (measured: 0.02 sigma rms)
    assert np.sqrt(np.mean((fixed[miss] - best) ** 2)) < 0.1 * sigma
    # mean square error over 150 samples: chi-square with 150 degrees of freedom, sd 11.5 %
    # of the mean; +-35 % is 3 sd
    mse = np.mean((fixed[miss] - x[miss]) ** 2)
    assert 0.65 < mse / sigma**2 < 1.35
    # a straight line between the neighbours misses a 60 Hz line by much more
    linear = 0.5 * (x[miss - 1] + x[miss + 1])
    assert np.mean((linear - x[miss]) ** 2) > 4 * mse


def test_repair_does_not_bias_the_noise_estimate():
    x = issue_record(3)
    clean_nv = lq.identify.noise_variance(x, fs=FS)[0]
    bad = x.copy()
    frames = [0, 5, 1200, 1201, 1202, 3000, 5999]
    bad[frames] = 1e5
    fixed = repair_outliers(bad)
    # 7 of 6000 samples carry no noise after the repair: the estimate moves by far less
    # than its own scatter (about 3 %)
    assert lq.identify.noise_variance(fixed, fs=FS)[0] == pytest.approx(clean_nv, rel=0.01)


# ------------------------------------------------------------------ design()
def test_design_repairs_the_issue_spike():
    # issue 16, item 5: one sample of 1e6 took the design to 24.8 times the bound (also
    # with noise_var given); repaired, it stays within 1.2 times, with one warning that
    # counts the glitch and names its frame
    clean = issue_record()
    ref = lq.design(clean, fs=FS, **SMALL)
    pol = clean.copy()
    pol[3000] = 1e6
    for nv in (None, 1.0):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            des = lq.design(pol, fs=FS, noise_var=nv, **SMALL)
        (w,) = outlier_warnings(caught)
        text = str(w.message)
        assert "1 outlying sample repaired" in text and "frame 3000" in text
        assert "\n" not in text and w.filename == __file__
        assert ratio(des.controller) < 1.2
        assert des.outliers.shape == (6000, 1)
        assert np.flatnonzero(des.outliers).tolist() == [3000]
        assert "1 outlying POL sample(s) repaired" in des.summary()
        if nv is None:
            # the issue's headline: the noise estimate was 3.7e8; repaired, it is the clean
            # record's to within the repair's effect (one sample of 6000 without noise,
            # about 2e-4 here; 1e-2 leaves room for other draws)
            assert des.noise_var[0] == pytest.approx(ref.noise_var[0], rel=1e-2)
        else:
            assert des.noise_var[0] == 1.0


def test_design_on_a_clean_record_is_unchanged():
    # no outlier: the record is used as it is, so the design is the same, with no warning
    from lqgdesign.identify._outliers import _repair_record
    data = issue_record()[:, None]
    fixed, mask = _repair_record(data)
    assert fixed is data and not mask.any()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        des = lq.design(issue_record(), fs=FS, **SMALL)
    assert ratio(des.controller) < 1.05
    assert not des.outliers.any() and "outlying" not in des.summary()


def test_design_with_several_glitches_a_burst_and_both_ends():
    pol = issue_record(1)
    rng = np.random.default_rng(2)
    frames = [0, 1500, 2600, 2601, 2602, 2603, 4000, 5999]
    pol[frames] = rng.uniform(-1e6, 1e6, len(frames))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        des = lq.design(pol, fs=FS, **SMALL)
    (w,) = outlier_warnings(caught)
    assert "8 outlying samples" in str(w.message)
    assert "frames 0, 1500, 2600, 2601, 2602, 2603 and 2 more" in str(w.message)
    assert ratio(des.controller) < 1.2


def test_design_on_a_1e300_sample():
    # issue 16, item 17: the record is repaired instead of refused as "NaN or infinite"
    pol = issue_record()
    pol[2000] = 1e300
    with pytest.warns(lq.OutlierWarning, match="frame 2000"):
        des = lq.design(pol, fs=FS, **SMALL)
    assert ratio(des.controller) < 1.2


def test_design_refuses_what_cannot_be_repaired():
    pol = issue_record()
    pol[4000:] += 300.0
    with pytest.raises(lq.LqgDesignError, match="pol jumps at frame 4000"):
        lq.design(pol, fs=FS, **SMALL)


def test_design_from_telemetry_names_the_telemetry_frames():
    # a bad measurement at telemetry frame k is POL row k - delay: the warning names k
    d = TRUE.simulate(6000, seed=3)
    res = lq.simulate(lq.integrator(0.3, fs=FS), d, LOOP, noise_var=1.0, seed=4)
    tel = lq.telemetry.Telemetry.from_simulation(res, LOOP)
    y = np.array(tel.measurements)
    y[2500] = 1e6
    bad = lq.telemetry.Telemetry(y, tel.commands, tel.fs, tel.delay)
    with pytest.warns(lq.OutlierWarning, match=r"telemetry POL: 1 outlying .*frame 2500\b"):
        des = lq.design(bad, **SMALL)
    assert ratio(des.controller) < 1.2


def test_design_names_the_mode():
    pol = np.column_stack([issue_record(0), issue_record(1)])
    pol[1000, 1] = 1e6
    with pytest.warns(lq.OutlierWarning, match=r"1 outlying sample in mode 1 repaired"):
        lq.design(pol, fs=FS, noise_var=1.0, orders=(4, 8), fudges=(1.0,), fine=False)


@pytest.mark.parametrize("og_est", [1.0, 0.6])
def test_repair_telemetry_writes_the_repaired_pol_back_into_the_measurements(og_est):
    # the repaired record's POL is exactly repair_outliers of the original POL, and every
    # other sample of the record is unchanged; the warning names the telemetry frame
    d = TRUE.simulate(6000, seed=3)
    run = lq.simulate(lq.integrator(0.3, fs=FS), d, LOOP, 1.0, seed=4)
    y = run.measurement.copy()
    y[2500] = 1e6
    tel = lq.Telemetry(y, run.command, fs=FS, delay=2, og_est=og_est)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fixed, mask = lq.identify.repair_telemetry(tel)
    [w] = outlier_warnings(caught)
    assert "frame 2500" in str(w.message)
    assert mask.shape == tel.pol().shape and np.flatnonzero(mask).tolist() == [2498]
    np.testing.assert_allclose(fixed.pol(), repair_outliers(tel.pol()), rtol=0, atol=1e-9)
    changed = np.flatnonzero(fixed.measurements != tel.measurements)
    assert changed.tolist() == [2500]
    np.testing.assert_array_equal(fixed.commands, tel.commands)
    # the design of the repaired record finds nothing more to repair
    with warnings.catch_warnings():
        warnings.simplefilter("error", lq.OutlierWarning)
        assert not lq.identify.find_outliers(fixed.pol()).any()


def test_repair_telemetry_of_a_clean_record_is_the_record():
    d = TRUE.simulate(4000, seed=5)
    run = lq.simulate(lq.integrator(0.3, fs=FS), d, LOOP, 1.0, seed=6)
    tel = lq.Telemetry(run.measurement, run.command, fs=FS, delay=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error", lq.OutlierWarning)
        fixed, mask = lq.identify.repair_telemetry(tel)
    assert fixed is tel and not mask.any()
    with pytest.raises(lq.LqgDesignError, match="telemetry must be a lqgdesign.Telemetry"):
        lq.identify.repair_telemetry(tel.pol())
