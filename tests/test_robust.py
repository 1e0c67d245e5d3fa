"""LQG robust to optical-gain mismatch: robust_lqg and design(..., og_range=...)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.analysis import og_sweep
from lqgdesign.tune import robust_lqg
from lqgdesign.tune._robust import _Problem

FS = 500.0
LOOP = lq.Loop(FS, delay=2)
V = lq.DisturbanceModel.vibration
MODEL = (V(1.2, 0.3, 40.0, fs=FS) + V(0.3, 0.8, 10.0, fs=FS) + V(20.0, 0.002, 14.0, fs=FS)
         + V(60.0, 0.002, 14.0, fs=FS) + V(200.0, 0.001, 14.0, fs=FS))
NV = 1.0


def test_gradient_of_the_smooth_maximum_matches_finite_differences():
    kp = lq.kalman_predictor(MODEL, LOOP, NV, fudge=30.0, og_model=1.5)
    problem = _Problem(MODEL, LOOP, np.array([NV]), np.geomspace(0.5, 2.0, 5), kp)
    z = kp.K.ravel().copy()
    _, grad = problem.smooth_max(z, kp.K.shape, 0.05)
    for i in (0, 3, 7):
        e = np.zeros_like(z)
        e[i] = 1e-6
        fd = (problem.smooth_max(z + e, kp.K.shape, 0.05)[0]
              - problem.smooth_max(z - e, kp.K.shape, 0.05)[0]) / 2e-6
        # central differences with h = 1e-6 on a smooth maximum of temperature 0.05 (the
        # ratios ~1.5 to 4): truncation plus rounding errors up to ~1e-4 relative; a wrong
        # adjoint term (a missing factor 2, a transposed dA) is off by O(1)
        assert grad[i] == pytest.approx(fd, rel=1e-3, abs=1e-6)
    # the affine closed loop reproduces the toolbox's own: ratios equal og_sweep's
    ctrl = lq.controllers.lqg_from_predictor(kp)
    np.testing.assert_allclose(problem.ratios(kp.K),
                               og_sweep(ctrl, MODEL, LOOP, NV, problem.ogs).ratio, rtol=1e-9)


@pytest.mark.parametrize("og_range", [(0.5, 2.0), (0.3, 3.0)])
def test_robust_lqg_beats_the_best_single_fudge_and_is_stable(og_range):
    r = robust_lqg(MODEL, LOOP, NV, og_range)
    ogs = np.geomspace(*og_range, 41)
    single = min(np.max(og_sweep(lq.lqg(MODEL, LOOP, NV, fudge=f), MODEL, LOOP, NV, ogs).ratio)
                 for f in np.geomspace(1.0, 3000.0, 15))
    assert r.worst_ratio < single
    assert r.stable_range[0] < og_range[0] and r.stable_range[1] > og_range[1]
    check = og_sweep(r.controller, MODEL, LOOP, NV, ogs)
    assert np.all(check.stable)
    # the same 41 log-spaced points as the result's check grid
    assert np.max(check.ratio) == pytest.approx(r.worst_ratio, rel=1e-9)
    assert r.nominal_ratio[0] >= 1.0 - 1e-9


def test_design_with_og_range_is_robust_on_the_true_model():
    gen = np.random.default_rng(0)
    pol = MODEL.simulate(15_000, seed=gen)[:, 0] + np.sqrt(NV) * gen.standard_normal(15_000)
    d = lq.design(pol, fs=FS, delay=2, noise_var=NV, orders=(8, 12, 16),
                  fudges=(1.0, 3.0, 10.0), fine=False, og_range=(0.5, 2.0))
    ogs = np.geomspace(0.5, 2.0, 41)
    true = og_sweep(d.controller, MODEL, LOOP, NV, ogs)
    optimum = robust_lqg(MODEL, LOOP, NV, (0.5, 2.0), max_iter=300).worst_ratio
    # the target: within 10 % of the true-model min-max over the Kalman gain
    assert np.all(true.stable) and np.max(true.ratio) <= 1.1 * optimum
    assert d.og_range == (0.5, 2.0) and d.stable_range[1] > 2.0
    # the held-out prediction of the worst case is a real estimate of it (20 %)
    assert d.worst_ratio == pytest.approx(np.max(true.ratio), rel=0.2)
    nominal = lq.design(pol, fs=FS, delay=2, noise_var=NV, orders=(8, 12, 16),
                        fudges=(1.0, 3.0, 10.0), fine=False)
    assert nominal.og_range is None and np.isnan(nominal.worst_ratio)
    assert "robust over og" in d.summary()


@pytest.mark.parametrize("og_range", [(2.0, 0.5), (0.0, 2.0), (1.0,), (0.5, np.inf), "wide"])
def test_bad_og_range(og_range):
    with pytest.raises(lq.LqgDesignError, match="og_range"):
        robust_lqg(MODEL, LOOP, NV, og_range)


def test_affine_structure_keeps_the_assumed_og():
    # built around a start with og_model = 2, the affine closed loop at another gain K2
    # is the toolbox's LQG with that K2 and the same og_model (1 / og_model on y)
    kp = lq.kalman_predictor(MODEL, LOOP, NV, og_model=2.0)
    ogs = np.array([0.6, 1.0, 1.7])
    problem = _Problem(MODEL, LOOP, np.array([NV]), ogs, kp)
    K2 = kp.K * (1 + 0.1 * np.random.default_rng(0).standard_normal(kp.K.shape))
    other = lq.controllers.lqg_from_predictor(replace(kp, K=K2))
    np.testing.assert_allclose(problem.ratios(K2), og_sweep(other, MODEL, LOOP, NV, ogs).ratio,
                               rtol=1e-9)
    nominal_og = lq.controllers.lqg_from_predictor(replace(kp, K=K2, og_model=np.ones(1)))
    assert not np.allclose(og_sweep(nominal_og, MODEL, LOOP, NV, ogs).ratio, problem.ratios(K2))


def test_held_out_worst_case_is_over_the_range_only():
    # a range that leaves og = 1 out: the reported worst case must not include og = 1
    gen = np.random.default_rng(1)
    pol = MODEL.simulate(15_000, seed=gen)[:, 0] + np.sqrt(NV) * gen.standard_normal(15_000)
    d = lq.design(pol, fs=FS, delay=2, noise_var=NV, orders=(8, 12), fudges=(1.0, 10.0),
                  fine=False, og_range=(1.5, 3.0))
    ogs = np.geomspace(1.5, 3.0, lq.tune.ROBUST_SCORE_POINTS)
    n_train = 15_000 - round(0.3 * 15_000)
    p = pol - pol.mean()
    expect = max(lq.analysis.replay_variance(d.controller, p, LOOP.with_og(g), NV,
                                             start=n_train)[0]
                 / lq.minimum_variance(d.model, LOOP, NV / g**2)[0] for g in ogs)
    assert d.worst_ratio == pytest.approx(expect, rel=1e-9)


SMALL = V(1.2, 0.3, 40.0, fs=FS) + V(20.0, 0.002, 14.0, fs=FS)


def test_joint_gain_and_leak_never_worse_than_the_gain_alone():
    gain_only = lq.tune.tune_integrator(SMALL, LOOP, NV)
    both = lq.tune.tune_integrator(SMALL, LOOP, NV, tune_leak=True)
    assert gain_only.gain[0] == pytest.approx(lq.best_integrator_gain(SMALL, LOOP, NV)[0])
    assert both.cost[0] <= gain_only.cost[0] * (1 + 1e-12)
    assert 0.5 <= both.leak[0] <= 1.0
    exact = lq.residual_variance(lq.integrator(both.gain, fs=FS, leak=both.leak), SMALL, LOOP,
                                 NV)[0]
    assert exact == pytest.approx(both.cost[0], rel=1e-12)


def test_robust_integrator_gain_is_stable_over_the_interval():
    nominal = lq.best_integrator_gain(SMALL, LOOP, NV)[0]
    robust = lq.tune.tune_integrator(SMALL, LOOP, NV, og_range=(0.5, 2.0))
    ogs = np.geomspace(0.5, 2.0, 21)
    sweep = og_sweep(lq.integrator(robust.gain, fs=FS), SMALL, LOOP, NV, ogs)
    assert np.all(sweep.stable)
    assert np.max(sweep.ratio) == pytest.approx(robust.cost[0], rel=1e-9)
    # the nominal optimum is tuned for og = 1 only: never better over the interval
    assert np.max(og_sweep(lq.integrator(nominal, fs=FS), SMALL, LOOP, NV, ogs).ratio) >= \
        robust.cost[0] * (1 - 1e-9)
    with pytest.raises(lq.LqgDesignError, match="og_range"):
        lq.tune.tune_integrator(SMALL, LOOP, NV, og_range=(2.0, 1.0))


def test_rates_that_differ_are_named():
    # issue 16 item 17: a loop at another rate than the model said "no Kalman predictor could
    # be built"
    with pytest.raises(lq.LqgDesignError, match=r"model.fs \(500 Hz\) must equal loop.fs "
                                                 r"\(1000 Hz\)"):
        robust_lqg(MODEL, lq.Loop(1000.0), NV, (0.5, 2.0))


@pytest.mark.parametrize("og_range", [(1e-300, 1.0), (1e-4, 1.0), (0.5, 2e3), (0.5, 1e300)])
def test_og_range_beyond_the_og_limits_is_refused(og_range):
    # the og_range of the robust designs is swept by og_sweep: its limits, named as og_range
    with pytest.raises(lq.LqgDesignError,
                       match=r"og_range must be \(lo, hi\) with 0.001 <= lo < hi <= 1000"):
        robust_lqg(MODEL, LOOP, NV, og_range)
