"""The OG sweep: exact residual variance and og-aware bound over true optical gains."""

from __future__ import annotations

import control
import numpy as np
import pytest
from matplotlib.figure import Figure

import lqgdesign as lq
from lqgdesign.analysis import OgSweep, og_sweep
from lqgdesign.report import og_sweep_figure

FS = 500.0
LOOP = lq.Loop(FS, delay=2)
V = lq.DisturbanceModel.vibration
MODEL = V(0.8, 0.5, 20.0, fs=FS) + V(25.0, 0.01, 3.0, fs=FS) + V(90.0, 0.005, 2.0, fs=FS)
NV = 0.5
WHITE = lq.DisturbanceModel([[0.0]], [[0.0]], [[0.0]], [[1.0]], fs=FS)


def test_integrator_on_white_noise_matches_the_closed_form():
    # u_k = u_{k-1} + g y_k, delay 2, unit white d, no noise: E = (1 - z^-1) /
    # (1 - z^-1 + og g z^-2), var(r) = 2 / ((1 - og g)(2 + og g)), stable for og g < 1;
    # the bound of white d without noise is var(d) = 1 at every og
    g, ogs = 0.4, [0.5, 1.0, 2.0, 2.4, 2.6]
    sweep = og_sweep(lq.integrator(g, fs=FS), WHITE, LOOP, 0.0, ogs)
    for k, og in enumerate(sweep.og):
        if og * g < 1:
            exact = 2.0 / ((1 - og * g) * (2 + og * g))
            assert sweep.variance[k, 0] == pytest.approx(exact, rel=1e-12)
            assert sweep.stable[k]
        else:
            assert np.isinf(sweep.variance[k, 0]) and not sweep.stable[k]
    np.testing.assert_allclose(sweep.bound, 1.0, rtol=1e-12)
    assert sweep.margins[0].og_range[1] == pytest.approx(1 / g, rel=1e-9)


@pytest.mark.parametrize("og", [0.5, 0.8, 1.6])
def test_a_controller_that_knows_og_reaches_the_og_aware_bound(og):
    # an independent route to the bound: the LQG built for the true og (og_model = og)
    ctrl = lq.lqg(MODEL, LOOP, NV, og_model=og)
    sweep = og_sweep(ctrl, MODEL, LOOP, NV, [og])
    assert sweep.ratio[0, 0] == pytest.approx(1.0, abs=1e-9)
    nominal = og_sweep(lq.lqg(MODEL, LOOP, NV), MODEL, LOOP, NV, [og])
    assert nominal.ratio[0, 0] > 1.0 + 1e-6      # the nominal filter pays for not knowing


@pytest.mark.parametrize("og", [0.6, 1.8])
def test_sweep_matches_long_simulations(og):
    ctrl = lq.lqg(MODEL, LOOP, NV, fudge=3.0)
    exact = og_sweep(ctrl, MODEL, LOOP, NV, [og]).variance[0, 0]
    d = MODEL.simulate(400_000, seed=7)
    r = lq.simulate(ctrl, d, LOOP.with_og(og), NV, seed=8).residual[2000:]
    batches = r[: r.size // 40 * 40].reshape(40, -1)
    batch_var = np.mean(batches**2, axis=1)
    # batch-means standard error; 5 of them plus 0.5 % for the batches' own correlation,
    # the rule of tests/test_simulate.py
    se = np.std(batch_var, ddof=1) / np.sqrt(40)
    assert abs(np.mean(batch_var) - exact) < 5 * se + 0.005 * exact


def test_stability_agrees_with_the_margins():
    ctrl = lq.lqg(MODEL, LOOP, NV)
    lo, hi = lq.margins(ctrl, LOOP)[0].og_range
    ogs = [hi * 0.98, hi * 1.02] + ([lo * 0.98, lo * 1.02] if lo > 0 else [])
    sweep = og_sweep(ctrl, MODEL, LOOP, NV, ogs)
    inside = (sweep.og > lo) & (sweep.og < hi)
    np.testing.assert_array_equal(sweep.stable, inside)
    assert sweep.margins[0].og_range == pytest.approx((lo, hi))
    text = sweep.table()
    assert "unstable" in text and f"{hi:.4g}" in text


def test_psd_route_agrees_with_the_model_route():
    ctrl = lq.integrator(0.3, fs=FS)
    broad = V(0.8, 0.5, 20.0, fs=FS) + V(25.0, 0.2, 3.0, fs=FS)
    ogs = [0.5, 1.0, 2.0]
    a = og_sweep(ctrl, broad, LOOP, NV, ogs)
    b = og_sweep(ctrl, lq.Psd.from_model(broad, n_freqs=2**15 + 1), LOOP, NV, ogs)
    # trapezoid integration of smooth PSDs on 32k points, and the cepstral bound
    np.testing.assert_allclose(b.variance, a.variance, rtol=1e-4)
    np.testing.assert_allclose(b.bound, a.bound, rtol=1e-4)


def test_two_modes_and_a_coupled_controller():
    two = lq.DisturbanceModel.stack([MODEL, V(3.0, 0.3, 5.0, fs=FS)])
    sweep = og_sweep(lq.lqg(two, LOOP, [NV, 2 * NV]), two, LOOP, [NV, 2 * NV], [0.7, 1.0, 1.3])
    assert sweep.variance.shape == sweep.bound.shape == (3, 2) and len(sweep.margins) == 2
    np.testing.assert_allclose(sweep.ratio[1], 1.0, atol=1e-9)   # og = 1: the nominal LQG
    K = np.array([[0.3, 0.1], [0.1, 0.3]])                          # a coupled integrator
    coupled = control.ss(np.eye(2), K, np.eye(2), K, 1 / FS)
    sweep = og_sweep(coupled, two, LOOP, NV, [1.0])
    assert sweep.margins is None and sweep.stable[0]


def test_sweep_is_read_only_and_sorted():
    sweep = og_sweep(lq.integrator(0.3, fs=FS), MODEL, LOOP, NV, [2.0, 0.5, 1.0])
    np.testing.assert_array_equal(sweep.og, [0.5, 1.0, 2.0])
    with pytest.raises(ValueError):
        sweep.variance[0, 0] = 0.0
    assert np.all(sweep.worst_ratio >= 1.0)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"ogs": []}, "ogs"),
    ({"ogs": [1.0, -0.5]}, "ogs"),
    ({"ogs": [1.0, np.nan]}, "ogs"),
    ({"noise_var": -1.0}, "noise_var"),
    ({"controller": lq.integrator(0.3, fs=1000.0)}, "dt"),
    ({"disturbance": np.ones(3)}, "disturbance"),
    ({"loop": "loop"}, "loop"),
])
def test_bad_input(kwargs, match):
    args = {"controller": lq.integrator(0.3, fs=FS), "disturbance": MODEL, "loop": LOOP,
            "noise_var": NV, "ogs": [1.0]} | kwargs
    with pytest.raises(lq.LqgDesignError, match=match):
        og_sweep(args["controller"], args["disturbance"], args["loop"], args["noise_var"],
                 args["ogs"])


def test_figure():
    ogs = np.geomspace(0.3, 3.0, 15)
    sweeps = {"integrator": og_sweep(lq.integrator(0.3, fs=FS), MODEL, LOOP, NV, ogs),
              "LQG": og_sweep(lq.lqg(MODEL, LOOP, NV), MODEL, LOOP, NV, ogs)}
    fig = og_sweep_figure(sweeps, title="test")
    assert isinstance(fig, Figure) and len(fig.axes[0].get_legend().get_texts()) == 2
    with pytest.raises(lq.LqgDesignError, match="sweeps"):
        og_sweep_figure({})
    with pytest.raises(lq.LqgDesignError, match="mode"):
        og_sweep_figure(sweeps, mode=3)
    assert isinstance(sweeps["LQG"], OgSweep)


def test_ogs_outside_the_limits_are_refused_naming_ogs():
    # issue 16 item 17: ogs=[1e-300] said "noise_var must be finite" (noise_var / og^2
    # overflowed inside the bound); the true mismatches accepted are OG_LIMITS = [1e-3, 1e3]
    ctrl = lq.integrator(0.3, fs=FS)
    for ogs in ([1e-300], [0.5, 1e-4], [2e3], [1.0, 1e300]):
        with pytest.raises(lq.LqgDesignError, match=r"ogs must be a non-empty sequence of true "
                                                     r"optical-gain mismatches in \[0.001, 1000\]"):
            og_sweep(ctrl, MODEL, LOOP, NV, ogs)
        with pytest.raises(lq.LqgDesignError, match=r"ogs .* \[0.001, 1000\]"):
            lq.analysis.og_bound(MODEL, LOOP, NV, ogs)


def test_sweep_at_the_og_limits_is_right():
    # at og the loop is the one of the integrator og g with noise w / og (y / og = r + w / og),
    # so var(og, g, nv) = var(1, og g, nv / og^2): an independent evaluation at each limit; at
    # og = 1e3 the loop og g = 300 is unstable
    g = 0.3
    sweep = og_sweep(lq.integrator(g, fs=FS), MODEL, LOOP, NV, [1e-3, 1e3])
    same = lq.residual_variance(lq.integrator(g * 1e-3, fs=FS), MODEL, LOOP, NV / 1e-6)
    np.testing.assert_allclose(sweep.variance[0], same, rtol=1e-9)
    assert sweep.stable.tolist() == [True, False] and np.isinf(sweep.variance[1, 0])
    # the og-aware bound at og = 1e-3 is the bound with the noise 1e6 times larger: more
    # noise never helps, and no prediction is worse than none (var(d))
    var_d = MODEL.variance()[0]
    nominal = lq.minimum_variance(MODEL, LOOP, NV)[0]
    assert nominal < sweep.bound[0, 0] < var_d


def test_a_bound_lost_to_rounding_is_refused():
    # minimum_variance subtracts noise_var / og^2 from the innovation variance: with a noise
    # 1e8 times the disturbance's variance and og = 1e-3 the difference is below the rounding
    # of its terms (4 ulp of 1e16 against a bound of 0.5e3), refused instead of returned wrong
    nv = 1e8 * MODEL.variance()[0]
    with pytest.raises(lq.LqgDesignError, match=r"og = 0.001 the og-aware bound of mode 0 is "
                                                 r"lost to rounding"):
        lq.analysis.og_bound(MODEL, LOOP, nv, [1e-3, 1.0])
    # at og = 1 the same noise leaves a bound within rounding: accepted
    assert lq.analysis.og_bound(MODEL, LOOP, nv, [1.0])[0, 0] > 0
