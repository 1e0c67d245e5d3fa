"""Tests of lqgdesign.tune.design (one-call automatic LQG design)."""

import dataclasses

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.errors import LqgDesignError
from lqgdesign.tune import CANDIDATE_DTYPE, DESIGN_HOLDOUT, Design, design

FS = 500.0
N = 15_000
NOISE = 0.5
# a reduced search keeps the test run short; benchmarks/bench_design.py runs the default
ORDERS = (8, 16, 24, 36)
FUDGES = (0.3, 1.0, 3.0, 10.0, 100.0)

# Three cases with different frequencies and realistic dampings (half-power
# bandwidths B = 2 zeta f <= 0.2 Hz) for the variance check.
CASES = {
    "plateau-20-55-140": ("plateau",
                          [(20.0, 0.005, 3.0), (55.0, 0.0018, 2.0), (140.0, 0.0007, 1.5)]),
    "plateau-12-43-97": ("plateau", [(12.0, 0.005, 3.0), (43.0, 0.002, 2.0), (97.0, 0.001, 1.5)]),
    "ar1-27-71-183": ("ar1", [(27.0, 0.0035, 3.0), (71.0, 0.0014, 2.0), (183.0, 0.0005, 1.5)]),
}
# The frequency of a resonance estimated from T seconds of data scatters with standard
# deviation about sigma_f = sqrt(B / (4 pi T)): for a pole of radius r the asymptotic
# variance of the estimated pole is (1 - r^2) / N (AR(1), e.g. Brockwell & Davis, Time
# Series: Theory and Methods, 1991, sec. 8.8), with 1 - r = pi B / fs. Over T = 21 s of
# training data, sigma_f <= 0.0125 Hz (0.05 Hz = 4 sigma) needs B <= 0.04 Hz: these cases
# check the 0.05 Hz target; the cases above are checked against 4 sigma_f
# (measured over 6 seeds: largest errors 0.03 Hz here, 0.075 Hz for B = 0.17 Hz).
SHARP = {
    "sharp-20-55-140": ("plateau",
                        [(20.0, 0.001, 3.0), (55.0, 0.00036, 2.0), (140.0, 0.00014, 1.5)]),
    "sharp-12-43-97": ("plateau",
                       [(12.0, 0.0017, 3.0), (43.0, 0.00046, 2.0), (97.0, 0.0002, 1.5)]),
    "sharp-27-71-183": ("ar1",
                        [(27.0, 0.00074, 3.0), (71.0, 0.00028, 2.0), (183.0, 0.00011, 1.5)]),
}
T_TRAIN = (1 - DESIGN_HOLDOUT) * N / FS   # seconds of training data (default holdout 0.3)


def true_model(kind, vibs):
    if kind == "plateau":
        model = lq.DisturbanceModel.vibration(0.5, 0.8, 10.0, fs=FS)
    else:
        model = lq.DisturbanceModel.ar([0.995], 0.5, fs=FS)      # ~7 rms, corner ~0.4 Hz
    for f, zeta, rms in vibs:
        model = model + lq.DisturbanceModel.vibration(f, zeta, rms, fs=FS)
    return model


def pol_record(model, seed, n=N):
    gen = np.random.default_rng(seed)
    return model.simulate(n, seed=gen)[:, 0] + np.sqrt(NOISE) * gen.standard_normal(n)


@pytest.fixture(scope="module")
def designs():
    out = {}
    for i, (name, (kind, vibs)) in enumerate({**CASES, **SHARP}.items()):
        true = true_model(kind, vibs)
        pol = pol_record(true, 40 + i)
        out[name] = (true, vibs, design(pol, fs=FS, orders=ORDERS, fudges=FUDGES))
    return out


@pytest.mark.parametrize("name", list(CASES) + list(SHARP))
def test_design_near_minimum_variance(designs, name):
    true, _, d = designs[name]
    loop = lq.Loop(FS, 2)
    got = lq.residual_variance(d.controller, true, loop, NOISE)[0]
    bound = lq.minimum_variance(true, loop, NOISE)[0]
    # target: within 10 % of the bound with the noise estimated
    # (measured ratios 1.007 to 1.018 for these six records)
    assert got / bound < 1.10, (got / bound, d.order, d.fudge)


@pytest.mark.parametrize("name", list(SHARP))
def test_design_finds_vibration_frequencies(designs, name):
    _, vibs, d = designs[name]
    ang = np.abs(np.angle(np.linalg.eigvals(d.model.A))) * FS / (2 * np.pi)
    for f, _, _ in vibs:
        assert np.min(np.abs(ang - f)) < 0.05, (f, np.sort(ang))


@pytest.mark.parametrize("name", list(CASES))
def test_design_frequencies_within_statistical_accuracy(designs, name):
    _, vibs, d = designs[name]
    ang = np.abs(np.angle(np.linalg.eigvals(d.model.A))) * FS / (2 * np.pi)
    for f, zeta, _ in vibs:
        sigma = np.sqrt(2 * zeta * f / (4 * np.pi * T_TRAIN))
        assert np.min(np.abs(ang - f)) < 4 * sigma, (f, sigma, np.sort(ang))


def test_design_fields_are_consistent(designs):
    true, _, d = designs["plateau-20-55-140"]
    assert isinstance(d, Design)
    assert d.candidates.dtype == CANDIDATE_DTYPE
    scores = d.candidates["score"]
    # the chosen candidate is the best of the table, and its score is its variance
    assert np.sum(d.predicted_variance) == pytest.approx(np.min(scores), rel=1e-12)
    best = d.candidates[np.argmin(scores)]
    assert best["order"] == d.order and best["fudge"] == pytest.approx(d.fudge, rel=1e-12)
    assert d.model.n_states == best["n_states"] and d.order == d.model.n_states  # subspace: states
    # the controller is the LQG of the model with the reported fudge and filter noise
    ref = lq.lqg(d.model, d.loop, d.filter_noise_var, fudge=d.fudge)
    np.testing.assert_allclose(lq.residual_variance(d.controller, true, d.loop, NOISE),
                               lq.residual_variance(ref, true, d.loop, NOISE), rtol=1e-10)
    # the estimated noise variance is close to the truth (the estimator's own tests
    # bound it; 10 % is loose for 15 000 samples)
    assert d.noise_var[0] == pytest.approx(NOISE, rel=0.1)
    assert np.all(d.filter_noise_var <= d.noise_var)
    assert d.loop == lq.Loop(FS, 2)
    # every coarse order was scored, the fine stages added more
    coarse = d.candidates[d.candidates["stage"] == "coarse"]
    assert set(coarse["order"]) == set(ORDERS) and set(coarse["fudge"]) <= set(FUDGES)
    # the coarse fudges are walked downhill to a grid minimum, not scanned: the scan of the
    # whole grid, rebuilt from the public steps (subspace fit on the training part, noise
    # removal, LQG, replay score) for the best coarse model, has its minimum at the same fudge
    row = coarse[np.argmin(coarse["score"])]
    pol = pol_record(true, 40)                    # the fixture's record of this case
    data = (pol - pol.mean())[:, None]
    n_train = N - int(round(DESIGN_HOLDOUT * N))
    fit = lq.identify.subspace(data[:n_train], int(row["order"]), fs=FS,
                               horizon=int(row["horizon"]))
    info = lq.identify.remove_noise(fit.model, d.noise_var)
    scan = [lq.analysis.replay_variance(lq.lqg(info.model, d.loop, info.noise_var, fudge=f),
                                        data, d.loop, d.noise_var, start=n_train)[0]
            for f in FUDGES]
    assert FUDGES[int(np.argmin(scan))] == row["fudge"]
    assert np.min(scan) == pytest.approx(row["score"], rel=1e-9)
    assert np.any(d.candidates["stage"] == "brent")
    text = d.summary()
    assert f"order {d.order}" in text and f"{d.fudge:.4g}" in text
    # the stable og interval, computed when first read: the margins of the controller
    mg = lq.analysis.margins(d.controller, d.loop)[0]
    assert d.stable_range == pytest.approx(mg.og_range, rel=1e-12)
    assert d.stable_range[0] < 1.0 < d.stable_range[1]
    # a copy with another controller does not carry the interval over
    other = dataclasses.replace(d, controller=lq.integrator(0.3, fs=FS))
    assert other.stable_range == pytest.approx(
        lq.analysis.margins(other.controller, d.loop)[0].og_range, rel=1e-12)
    assert other.stable_range != d.stable_range


def test_predicted_variance_is_the_held_out_replay_score():
    # recompute the score by independent routes: the frame-by-frame simulator (forced by a
    # time-varying og of ones) driven by the centred POL with no noise, averaged over the
    # held-out 30 %, and the H2 norms of E and N by integrating |E|^2 and |N|^2 over
    # frequency (lq.analysis.rejection / noise_transfer) instead of Stein equations
    true = true_model(*CASES["plateau-12-43-97"])
    pol = pol_record(true, 5, n=6000)
    d = design(pol, fs=FS, noise_var=NOISE, orders=(12, 16), fudges=(1.0, 3.0), fine=False)
    p = pol - pol.mean()
    run = lq.simulate(d.controller, p, d.loop, noise=np.zeros_like(p), og=np.ones(p.size))
    f = np.linspace(0.0, FS / 2, 2**18 + 1)
    h2 = [np.trapezoid(np.abs(H(d.controller, d.loop, f)) ** 2, f) * 2 / FS
          for H in (lq.analysis.rejection, lq.analysis.noise_transfer)]
    expect = np.mean(run.residual[-1800:] ** 2) - NOISE * h2[0] + NOISE * h2[1]
    # rounding in the two simulations, and the trapezoid rule on 262 145 points of the
    # smooth closed-loop responses (1e-7 relative or better)
    np.testing.assert_allclose(d.predicted_variance, [expect], rtol=1e-6)
    assert d.candidates["horizon"].min() > 0 and d.horizon in d.candidates["horizon"]


def test_design_from_telemetry():
    from lqgdesign.telemetry import Telemetry
    true = true_model(*CASES["plateau-20-55-140"])
    loop = lq.Loop(FS, 2)
    dist = true.simulate(8000, seed=3)
    res = lq.simulate(lq.integrator(0.4, fs=FS), dist, loop, noise_var=NOISE, seed=4)
    tel = Telemetry.from_simulation(res, loop)
    d = design(tel, orders=(16, 24, 32), fudges=FUDGES, fine=False)
    assert d.loop == loop
    got = lq.residual_variance(d.controller, true, loop, NOISE)[0]
    bound = lq.minimum_variance(true, loop, NOISE)[0]
    # a shorter record (8000 samples) and a small search: 20 % is the check here
    assert got / bound < 1.2


def test_refine_option_improves_an_under_fitted_design():
    # 6 states cannot hold the 8-state disturbance plus noise: prediction-error refinement
    # of the order-6 model is accepted, and it is judged here against the TRUE model,
    # not against the held-out score the design selects with
    true = true_model(*CASES["plateau-20-55-140"])
    pol = pol_record(true, 6, n=6000)
    kw = dict(fs=FS, noise_var=NOISE, orders=(6,), fudges=(1.0, 3.0), fine=False)
    plain = design(pol, **kw)
    refined = design(pol, refine=True, **kw)
    assert refined.refined and not plain.refined
    best = refined.candidates[np.argmin(refined.candidates["score"])]
    assert best["stage"] == "refined"
    loop = lq.Loop(FS, 2)
    got = lq.residual_variance(refined.controller, true, loop, NOISE)[0]
    before = lq.residual_variance(plain.controller, true, loop, NOISE)[0]
    # measured over seeds 6 to 9: the true residual variance falls by 11 % to 55 %
    # (here 5.58 -> 4.95 times the bound); a strict decrease is required
    assert got < before, (got, before)


def test_two_modes_joint_design():
    true = lq.DisturbanceModel.stack([true_model(*CASES["plateau-20-55-140"]),
                                      true_model(*CASES["plateau-12-43-97"])])
    gen = np.random.default_rng(12)
    pol = true.simulate(N, seed=gen) + np.sqrt(NOISE) * gen.standard_normal((N, 2))
    d = design(pol, fs=FS, orders=(24, 32, 40), fudges=(1.0, 1.5, 3.0), fine=False)
    assert d.noise_var.shape == (2,) and d.predicted_variance.shape == (2,)
    loop = lq.Loop(FS, 2)
    ratio = (lq.residual_variance(d.controller, true, loop, NOISE)
             / lq.minimum_variance(true, loop, NOISE))
    # joint model of both modes (measured ratios about 1.02 and 1.01)
    assert np.all(ratio < 1.10), ratio


def test_progress_messages():
    true = true_model(*CASES["plateau-20-55-140"])
    msgs = []
    design(pol_record(true, 7, n=4000), fs=FS, noise_var=NOISE, orders=(8, 12), fudges=(1.0,),
           progress=msgs.append, fine=False)
    assert len(msgs) >= 3 and any("coarse 2/2" in m for m in msgs)


def test_ar_method():
    true = true_model(*CASES["plateau-20-55-140"])
    d = design(pol_record(true, 8, n=6000), fs=FS, noise_var=NOISE, method="ar",
               orders=(20, 30), fudges=(1.0, 3.0), fine=False)
    assert d.method == "ar" and d.order in (20, 30)
    loop = lq.Loop(FS, 2)
    ratio = (lq.residual_variance(d.controller, true, loop, NOISE)
             / lq.minimum_variance(true, loop, NOISE))[0]
    assert ratio < 1.5         # AR of order <= 30 on 4200 samples: a loose sanity bound


# ------------------------------------------------------------------ bad input
@pytest.fixture(scope="module")
def pol():
    return pol_record(true_model(*CASES["plateau-20-55-140"]), 9, n=3000)


def test_rejects_too_short(pol):
    with pytest.raises(LqgDesignError, match="pol"):
        design(pol[:500], fs=FS)


def test_rejects_nan(pol):
    bad = pol.copy()
    bad[100] = np.nan
    with pytest.raises(LqgDesignError, match="pol"):
        design(bad, fs=FS)


def test_rejects_no_modes():
    with pytest.raises(LqgDesignError, match="pol"):
        design(np.zeros((3000, 0)), fs=FS)


def test_rejects_wrong_dimensions():
    with pytest.raises(LqgDesignError, match="pol"):
        design(np.zeros((3000, 2, 2)), fs=FS)


def test_rejects_constant():
    with pytest.raises(LqgDesignError, match="constant"):
        design(np.full(3000, 2.5), fs=FS)


@pytest.mark.parametrize("orders", [(0, 8), (-3,), (2.5,), ()])
def test_rejects_bad_orders(pol, orders):
    with pytest.raises(LqgDesignError, match="orders"):
        design(pol, fs=FS, orders=orders)


@pytest.mark.parametrize("fs", [0.0, -500.0, np.nan])
def test_rejects_bad_fs(pol, fs):
    with pytest.raises(LqgDesignError, match="fs"):
        design(pol, fs=fs)


def test_rejects_missing_fs(pol):
    with pytest.raises(LqgDesignError, match="fs"):
        design(pol)


@pytest.mark.parametrize("nv", [0.0, -1.0, np.inf])
def test_rejects_bad_noise_var(pol, nv):
    with pytest.raises(LqgDesignError, match="noise_var"):
        design(pol, fs=FS, noise_var=nv)


@pytest.mark.parametrize("fudges", [(0.0, 1.0), (-2.0,), ()])
def test_rejects_bad_fudges(pol, fudges):
    with pytest.raises(LqgDesignError, match="fudges"):
        design(pol, fs=FS, fudges=fudges)


def test_rejects_bad_delay(pol):
    with pytest.raises(LqgDesignError, match="delay"):
        design(pol, fs=FS, delay=0)


def test_rejects_unknown_method(pol):
    with pytest.raises(LqgDesignError, match="method"):
        design(pol, fs=FS, method="n4sid")


@pytest.mark.parametrize("frac, match", [
    (0.0, "holdout must be finite and > 0"),
    (0.05, r"holdout must be in \[0.1, 0.9\]"),
    (0.95, r"holdout must be in \[0.1, 0.9\]"),
    (1.5, r"holdout must be in \[0.1, 0.9\]"),
])
def test_rejects_bad_holdout(pol, frac, match):
    with pytest.raises(LqgDesignError, match=match):
        design(pol, fs=FS, holdout=frac)


def test_rejects_bad_progress(pol):
    with pytest.raises(LqgDesignError, match="progress"):
        design(pol, fs=FS, progress="yes")


def test_rejects_telemetry_rate_mismatch():
    from lqgdesign.telemetry import Telemetry
    y = np.random.default_rng(0).standard_normal(3000)
    tel = Telemetry(y, np.zeros(3000), fs=FS, delay=2)
    with pytest.raises(LqgDesignError, match="fs"):
        design(tel, fs=1000.0)


def test_rejects_orders_too_large_for_data(pol):
    with pytest.raises(LqgDesignError, match="too short"):
        design(pol, fs=FS, noise_var=NOISE, orders=(400,), fudges=(1.0,))


def test_dense_lines_at_1khz_need_the_horizon_search():
    # five lines in 7 to 45 Hz and a 0.5 Hz component at 1 kHz: at the default horizon
    # (3 x order) the subspace models of order 16 and 24 stay 17 % to 100 % above the bound
    # (benchmarks/bench_design.py), a past of 0.2 s brings them within a few per cent
    fs, nv = 1000.0, 4.0
    V = lq.DisturbanceModel.vibration
    model = V(0.5, 0.7, 30.0, fs=fs)
    for f, z, r in [(7.3, 0.004, 5.0), (13.1, 0.002, 4.5), (22.0, 0.006, 5.5),
                    (31.5, 0.003, 4.0), (44.8, 0.008, 6.0)]:
        model = model + V(f, z, r, fs=fs)
    gen = np.random.default_rng(2)
    pol = model.simulate(N, seed=gen)[:, 0] + np.sqrt(nv) * gen.standard_normal(N)
    d = design(pol, fs=fs, noise_var=nv, orders=(16, 24), fudges=(0.5, 1.0, 2.0), fine=False)
    loop = lq.Loop(fs)
    ratio = lq.residual_variance(d.controller, model, loop, nv)[0] / lq.minimum_variance(
        model, loop, nv)[0]
    assert ratio < 1.05
    assert d.horizon > 3 * d.order
    tried = set(d.candidates["horizon"][d.candidates["stage"] == "horizon"].tolist())
    assert {50, 100, 200, 400} <= tried        # the times 0.05 .. 0.4 s at 1 kHz


def test_ar_design_has_no_horizon():
    true = true_model(*CASES["plateau-20-55-140"])
    d = design(pol_record(true, 4), fs=FS, noise_var=NOISE, method="ar", orders=(20, 30),
               fudges=(1.0,), fine=False)
    assert d.horizon == 0 and np.all(d.candidates["horizon"] == 0)
    assert not np.any(d.candidates["stage"] == "horizon")
