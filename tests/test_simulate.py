"""The simulator against the exact residual variance, and its options."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign._linalg import spectral_radius
from lqgdesign.analysis import closed_loop_matrices

FS = 500.0
V = lq.DisturbanceModel.vibration
MODEL = V(0.5, 0.8, 10.0, fs=FS) + V(20.0, 0.02, 3.0, fs=FS) + V(90.0, 0.01, 2.0, fs=FS)
NOISE_VAR = 0.3
N_STEPS, BURN_IN, N_BATCHES = 2**17, 4000, 16


def controller(kind, delay):
    if kind == "integrator":
        return lq.integrator(0.3, fs=FS, leak=0.99)
    return lq.lqg(MODEL, lq.Loop(FS, delay), NOISE_VAR)


@pytest.mark.parametrize("kind", ["integrator", "lqg"])
@pytest.mark.parametrize("delay", [1, 2, 3])
@pytest.mark.parametrize("og", [0.5, 1.0, 2.0])
def test_long_run_matches_exact_variance(kind, delay, og):
    loop = lq.Loop(FS, delay, og)
    ctrl = controller(kind, delay)
    exact = lq.residual_variance(ctrl, MODEL, loop, NOISE_VAR)[0]
    d = MODEL.simulate(N_STEPS, seed=delay * 10 + int(4 * og))[:, 0]
    if not np.isfinite(exact):
        with pytest.warns(lq.UnstableLoopWarning, match="unstable"):
            res = lq.simulate(ctrl, d, loop, NOISE_VAR, seed=7)
        rho = spectral_radius(closed_loop_matrices(ctrl, loop).A)
        assert rho > 1.0
        # an unstable loop grows like rho^k: the last batch dwarfs the first
        r = np.abs(res.residual)
        assert np.max(r[-1000:]) > 100 * np.max(r[:1000]) or not np.all(np.isfinite(r))
        return
    res = lq.simulate(ctrl, d, loop, NOISE_VAR, seed=7)
    r = res.residual[BURN_IN:]
    batches = r[: r.size // N_BATCHES * N_BATCHES].reshape(N_BATCHES, -1)
    batch_var = np.mean(batches**2, axis=1)
    # batch-means standard error of the variance estimate; 5 of them (plus 0.5 % for the
    # batches' own correlation) keeps the false-alarm rate negligible while a wrong delay
    # or sign (tens of percent) cannot pass
    se = np.std(batch_var, ddof=1) / np.sqrt(N_BATCHES)
    assert abs(np.mean(batch_var) - exact) < 5 * se + 0.005 * exact


def test_linear_and_step_by_step_routes_agree():
    d = MODEL.simulate(3000, seed=1)
    loop = lq.Loop(FS, 2, 1.3)
    ctrl = lq.lqg(MODEL, loop, NOISE_VAR)
    w = np.random.default_rng(2).standard_normal((3000, 1)) * np.sqrt(NOISE_VAR)
    fast = lq.simulate(ctrl, d, loop, noise=w)
    slow = lq.simulate(ctrl, d, loop, noise=w, og=np.full(3000, 1.3))
    np.testing.assert_allclose(fast.residual, slow.residual, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(fast.command, slow.command, rtol=1e-10, atol=1e-10)
    assert fast.residual.shape == (3000, 1)


def test_two_modes_and_shapes():
    model = lq.DisturbanceModel.stack([MODEL, V(1.0, 0.5, 5.0, fs=FS)])
    d = model.simulate(1000, seed=0)
    ctrl = lq.integrator([0.3, 0.5], fs=FS)
    res = lq.simulate(ctrl, d, lq.Loop(FS, 2), [0.1, 0.2], seed=1)
    assert res.residual.shape == res.command.shape == res.measurement.shape == (1000, 2)
    res1 = lq.simulate(lq.integrator(0.3, fs=FS), d[:, 0], lq.Loop(FS, 2))
    assert res1.residual.shape == (1000,)
    np.testing.assert_array_equal(
        lq.simulate(ctrl, d, lq.Loop(FS, 2), 0.1, seed=5).residual,
        lq.simulate(ctrl, d, lq.Loop(FS, 2), 0.1, seed=5).residual)


def test_time_varying_og_switches_the_loop():
    """OG stepping from 1 to 0.5 halfway: each half matches its constant-OG run."""
    d = MODEL.simulate(4000, seed=3)[:, 0]
    ctrl = lq.integrator(0.5, fs=FS)
    og = np.where(np.arange(4000) < 2000, 1.0, 0.5)
    res = lq.simulate(ctrl, d, lq.Loop(FS, 2), og=og)
    first = lq.simulate(ctrl, d[:2000], lq.Loop(FS, 2, 1.0))
    np.testing.assert_allclose(res.residual[:2000], first.residual, rtol=1e-12, atol=1e-12)
    # measurement at k uses og_k: y_k = og_k (d_{k-1} - u_{k-2})
    k = np.arange(2, 4000)
    np.testing.assert_allclose(res.measurement[k], og[k] * (d[k - 1] - res.command[k - 2]),
                               atol=1e-10)


def test_saturation_clips_commands():
    d = 50.0 * np.ones(500)
    res = lq.simulate(lq.integrator(0.5, fs=FS), d, lq.Loop(FS, 2), saturation=10.0)
    assert np.max(np.abs(res.command)) == pytest.approx(10.0)
    np.testing.assert_allclose(res.residual[100:], 40.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(d=[0.0, np.nan, 1.0]), "^d must not contain NaN"),
    (dict(d=np.zeros((3, 2, 2))), r"^d must have shape \(n_steps,\)"),
    (dict(noise_var=-1.0), "noise_var"),
    (dict(noise=np.zeros(5)), "noise"),
    (dict(noise=np.zeros(10), noise_var=1.0), "either noise_var or noise"),
    (dict(og=np.zeros(10)), "og"),
    (dict(og=np.ones(4)), "og"),
    (dict(saturation=0.0), "saturation"),
    (dict(seed="x"), "seed"),
    (dict(loop=None), "loop"),
    (dict(controller=np.eye(2)), "controller"),
])
def test_simulate_bad_input(kwargs, match):
    args = dict(controller=lq.integrator(0.3, fs=FS), d=np.zeros(10),
                loop=lq.Loop(FS, 2))
    args.update(kwargs)
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.simulate(**args)


def test_simulate_rate_mismatch():
    with pytest.raises(lq.LqgDesignError, match="dt"):
        lq.simulate(lq.integrator(0.3, fs=1000.0), np.zeros(10), lq.Loop(FS, 2))


def test_a_diverging_frame_by_frame_run_warns_once():
    # an og series of 3 puts the integrator at gain 0.9 past its limit (poles of modulus
    # sqrt(2.7)): over 3000 frames the signals overflow. One warning of the simulator's,
    # naming the frame, and none of numpy's overflow warnings
    d = MODEL.simulate(3000, seed=3)[:, 0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = lq.simulate(lq.integrator(0.9, fs=FS), d, lq.Loop(FS, 2), NOISE_VAR, seed=4,
                          og=np.full(3000, 3.0))
    assert len(caught) == 1 and caught[0].category is lq.UnstableLoopWarning
    first = int(np.argmax(~np.isfinite(run.residual)))
    assert str(caught[0].message) == (f"the closed loop diverged: the simulated signals "
                                      f"overflowed from frame {first} on")
    assert not np.isfinite(run.rms()[0])
