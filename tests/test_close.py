"""CLOSE, the correlation-locking gain update of the integrator, in the simulator."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.tune import Close
from lqgdesign.tune._close import _largest_stable_gain

FS = 500.0
LOOP = lq.Loop(FS, delay=2)


def test_update_matches_a_hand_computed_sequence():
    p, qm, qp, sp = 0.3, 0.01, 0.02, 0.1
    state = Close(p=p, q=(qm, qp), setpoint=sp, lag=2).start([0.2], LOOP, 1.0)
    ys = [1.0, 2.0, -1.0, 0.5]
    got = [float(state.step(np.array([y]))[0]) for y in ys]
    # by hand: C_0 = 1, 0.7 + 0.3 * 4 = 1.9, 0.7 * 1.9 + 0.3 = 1.63, 0.7 * 1.63 + 0.3 * 0.25
    # = 1.216; C_delta from frame 2 (lag 2): y_2 y_0 = -1, then 0.7 (-1) + 0.3 (0.5 x 2) = -0.4
    x2 = -1.0 / 1.63 - sp
    g2 = 0.2 * (1 + qm * x2)
    x3 = -0.4 / 1.216 - sp
    g3 = g2 * (1 + qm * x3)
    np.testing.assert_allclose(got, [0.2, 0.2, g2, g3], rtol=1e-14)
    up = Close(p=1.0, q=(qm, qp), setpoint=-0.5, lag=1).start([1.0], lq.Loop(FS, 1), 1.0)
    up.step(np.array([1.0]))
    assert float(up.step(np.array([1.0]))[0]) == pytest.approx(1 + qp * 1.5)   # x > 0: q_plus


def test_default_lag_is_the_critical_lag():
    # the integrator's phase crossover is at omega = pi / (2 delay - 1): half a period of the
    # oscillation of an over-gained loop is 2 delay - 1 frames
    for delay in (1, 2, 3):
        assert Close().start([0.1], lq.Loop(FS, delay), 1.0).lag == 2 * delay - 1
        g_max = lq.margins(lq.integrator(1e-3, fs=FS), lq.Loop(FS, delay))[0].og_range[1]
        # the loop at the stability limit oscillates at that frequency: L = -1 there
        w = np.pi / (2 * delay - 1)
        L = lq.analysis.open_loop(lq.integrator(1e-3 * g_max, fs=FS), lq.Loop(FS, delay),
                                  [w * FS / (2 * np.pi)])
        assert complex(L[0]) == pytest.approx(-1.0, abs=1e-6)


def test_a_frozen_update_reproduces_the_fixed_gain_loop():
    # with a vanishing step the adaptive route is the plain integrator, run by the
    # simulator's own routes
    model = lq.DisturbanceModel.vibration(2.0, 0.3, 10.0, fs=FS)
    d = model.simulate(4000, seed=1)[:, 0]
    ref = lq.simulate(lq.integrator(0.3, fs=FS), d, LOOP, 0.5, seed=2)
    run = lq.simulate(lq.integrator(0.3, fs=FS), d, LOOP, 0.5, seed=2,
                      adapt=Close(q=1e-15))
    np.testing.assert_allclose(run.residual, ref.residual, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.gains, 0.3, rtol=1e-10)
    assert ref.gains is None


@pytest.mark.parametrize("og", [1.0, 2.0])
def test_close_reaches_the_best_fixed_gain(og):
    # windshake-like plateau, a vibration and noise; from gain 0.05 the residual after
    # 5000 frames is within 10 % of the best fixed gain's on the same data
    model = (lq.DisturbanceModel.vibration(1.2, 0.3, 20.0, fs=FS)
             + lq.DisturbanceModel.vibration(0.3, 0.7, 10.0, fs=FS))
    loop = LOOP.with_og(og)
    d = model.simulate(15_000, seed=3)[:, 0]
    best = lq.best_integrator_gain(model, loop, 0.5)[0]
    run = lq.simulate(lq.integrator(0.05, fs=FS), d, loop, 0.5, seed=4, adapt=Close())
    ref = lq.simulate(lq.integrator(best, fs=FS), d, loop, 0.5, seed=4)
    assert np.mean(run.residual[5000:] ** 2) < 1.1 * np.mean(ref.residual[5000:] ** 2)
    assert run.gains.shape == d.shape and run.gains[0] == 0.05


@pytest.mark.parametrize(("make", "match"), [
    (lambda: Close(p=0.0), "^p must"),
    (lambda: Close(p=1.5), "^p must"),
    (lambda: Close(q=0.0), "^q must"),
    (lambda: Close(q=0.5), "^q must"),
    (lambda: Close(q=(1e-3, 1e-3, 1e-3)), "^q must"),
    (lambda: Close(setpoint=1.0), "^setpoint must"),
    (lambda: Close(setpoint="a"), "^setpoint must"),
    (lambda: Close(lag=0), "^lag must"),
    (lambda: Close().start([0.0], LOOP, 1.0), "^gains must"),
    (lambda: Close().start([1.2], LOOP, 1.0), r"^gains must be in \(0, g_max\].*g_max = \[1\.0\]"),
    (lambda: Close().start([0.1], 2, 1.0), "^loop must"),
    (lambda: Close().start([0.1], LOOP, 1.5), "^leak must"),
    (lambda: Close().start([0.1, 0.2], LOOP, [0.9, 0.9, 0.9]), "^leak must"),
    (lambda: lq.simulate(lq.integrator(1.2, fs=FS), np.zeros(10), LOOP, adapt=Close()),
     "^gains must be in"),
    (lambda: lq.simulate(control.ss(1.5, 0.3, 1.5, 0.3, 1 / FS), np.zeros(10), LOOP,
                         adapt=Close()), r"leak in \(0, 1\]"),
    (lambda: lq.simulate(lq.lqg(lq.DisturbanceModel.vibration(2.0, 0.3, 1.0, fs=FS), LOOP, 0.5),
                         np.zeros(10), LOOP, adapt=Close()), "integrator"),
    (lambda: lq.simulate(lq.integrator(0.3, fs=FS), np.zeros(10), LOOP, adapt=0.3), "adapt"),
])
def test_bad_input(make, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        make()


# ------------------------------------------------------------------ the bounds on the gain
def _spectral_radius(g, delay, leak):
    """Largest closed-loop pole modulus at og = 1: roots of z^delay - leak z^(delay-1) + g."""
    return np.max(np.abs(np.roots(np.r_[1.0, -leak, np.zeros(delay - 2), g]
                                  if delay > 1 else [1.0, g - leak])))


@pytest.mark.parametrize("delay", [1, 2, 3, 4, 6])
@pytest.mark.parametrize("leak", [0.3, 0.9, 0.999, 1.0])
def test_largest_stable_gain_against_the_poles_and_the_margins(delay, leak):
    g_max = _largest_stable_gain(delay, leak)
    # route 1: bisection on the spectral radius of the closed loop (np.roots); the radius
    # crosses 1 transversally, so 60 halvings pin the crossing to rounding
    lo, hi = 0.0, 3.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _spectral_radius(mid, delay, leak) < 1 else (lo, mid)
    assert g_max == pytest.approx(lo, rel=1e-9)
    # route 2: the og margin of the frequency response (analysis.margins) times the gain
    g = 0.1
    og_hi = lq.margins(lq.integrator(g, fs=FS, leak=leak), lq.Loop(FS, delay))[0].og_range[1]
    assert g_max == pytest.approx(g * og_hi, rel=1e-6)
    # the closed forms
    if delay == 1:
        assert g_max == 1 + leak
    if delay == 2:
        assert g_max == 1.0
    if leak == 1.0:
        assert g_max == pytest.approx(2 * np.sin(np.pi / (2 * (2 * delay - 1))), rel=1e-15)


def test_a_step_is_bounded_whatever_the_statistics():
    # p = 1: C_delta / C_0 = y_{k-1} / y_k, here +-1e8; clipped to +-1 the step factor is
    # 1 +- q, and the gain is capped at g_max = 2 (delay 1, leak 1)
    q = 0.1
    state = Close(p=1.0, q=q, lag=1).start([0.5], lq.Loop(FS, 1), 1.0)
    got = [float(state.step(np.array([y]))[0]) for y in (1.0, 1e-8, -1e-16, -1e-24)]
    want = [0.5, 0.5 * (1 + q), 0.5 * (1 + q) * (1 - q), 0.5 * (1 + q) ** 2 * (1 - q)]
    np.testing.assert_allclose(got, want, rtol=1e-15)
    state = Close(p=1.0, q=q, lag=1).start([1.95], lq.Loop(FS, 1), 1.0)
    for y in (1.0, 1.0, 1.0):
        g = float(state.step(np.array([y]))[0])
    assert g == 2.0
    # statistics that overflowed (a diverged loop) leave the gain as it is
    state = Close(p=0.5, lag=1).start([0.3], LOOP, 1.0)
    for y in (1.0, np.inf, np.inf):
        g = float(state.step(np.array([y]))[0])
    assert g == 0.3


def _issue_model():
    return (lq.DisturbanceModel.vibration(1.0, 0.5, 5.0, fs=FS)
            + lq.DisturbanceModel.vibration(30.0, 0.02, 1.0, fs=FS))


@pytest.mark.parametrize("settings", [{"p": 1.0}, {"p": 1.0, "q": 0.1}, {"p": 0.9, "q": 0.1}])
def test_issue_reproductions_stay_in_range_and_converge(settings):
    # issue 16 item 7: these drove the gain to -0.53, -11.3 and NaN (rms 1e126, inf, NaN).
    # Now the gain stays in (0, g_max = 1] and the residual is near the best fixed gain's on
    # the same data (measured 1.04 to 1.29 times its rms over four draws)
    model, loop = _issue_model(), lq.Loop(FS, 2, og=0.8)
    d = model.simulate(4000, seed=1)[:, 0]
    run = lq.simulate(lq.integrator(0.4, fs=FS), d, loop, 0.1, seed=0, adapt=Close(**settings))
    assert np.all(run.gains > 0) and np.all(run.gains <= 1.0)
    best = lq.best_integrator_gain(model, loop, 0.1)[0]
    ref = lq.simulate(lq.integrator(best, fs=FS), d, loop, 0.1, seed=0)
    assert run.rms()[0] < 1.5 * ref.rms()[0]


def _grid_record(n_steps=2000):
    """Columns: three disturbances (the issue's; a line at fs / 6, the frequency where the
    loop at g_max oscillates; a windshake-like plateau) x initial gain (0.05, g_max = 1)
    x og (0.8, 1)."""
    models = [_issue_model(), lq.DisturbanceModel.vibration(FS / 6, 0.005, 3.0, fs=FS),
              lq.DisturbanceModel.vibration(1.2, 0.3, 20.0, fs=FS)
              + lq.DisturbanceModel.vibration(0.3, 0.7, 10.0, fs=FS)]
    d = np.column_stack([m.simulate(n_steps, seed=i)[:, 0] for i, m in enumerate(models)])
    d = np.tile(d, 4)
    g0 = np.repeat([0.05, 1.0, 0.05, 1.0], 3)
    og = np.broadcast_to(np.repeat([0.8, 0.8, 1.0, 1.0], 3), d.shape)
    return d, g0, og


@pytest.mark.parametrize("p", [1e-4, 0.3, 0.9, 1.0])
def test_gain_stays_in_range_over_the_accepted_settings(p):
    # the whole accepted range of (q, setpoint) at its edges, for each p: every frame's gain in
    # (0, g_max] and a finite run, for og <= 1 (where g_max is stable); 2000 frames (the old
    # update left the range within 200 frames at q = 0.1, within 1600 at p = 1, q = 1e-3)
    d, g0, og = _grid_record()
    for q in (1e-6, 0.1, (0.1, 1e-6), (1e-6, 0.1)):
        for setpoint in (-0.99, 0.99):
            with warnings.catch_warnings():
                warnings.simplefilter("error")            # no divergence warning either
                run = lq.simulate(lq.integrator(g0, fs=FS), d, LOOP, 0.1, seed=2, og=og,
                                  adapt=Close(p=p, q=q, setpoint=setpoint))
            assert np.all(run.gains > 0) and np.all(run.gains <= 1.0), (q, setpoint)
            assert np.all(np.isfinite(run.residual)), (q, setpoint)


def test_gain_stays_in_range_with_a_leak_a_longer_delay_and_other_lags():
    # delay 3 and leak 0.95: g_max from the phase condition (0.68, no closed form)
    loop = lq.Loop(FS, delay=3)
    g_max = _largest_stable_gain(3, 0.95)
    d, _, og = _grid_record(1500)
    g0 = np.tile([0.05, g_max, 0.05, g_max], 3)[: d.shape[1]]
    for p, q, setpoint, lag in [(1.0, 0.1, -0.99, 1), (1.0, 0.1, 0.99, 10), (0.3, 0.1, 0.0, 1),
                                (0.9, (1e-6, 0.1), -0.99, None), (0.3, (0.1, 1e-6), 0.99, 10)]:
        run = lq.simulate(lq.integrator(g0, fs=FS, leak=0.95), d, loop, 0.1, seed=3, og=og,
                          adapt=Close(p=p, q=q, setpoint=setpoint, lag=lag))
        assert np.all(run.gains > 0) and np.all(run.gains <= g_max)
        assert np.all(np.isfinite(run.residual))


@pytest.mark.parametrize("og", [1.5, 2.0])
def test_above_og_1_the_range_holds_but_the_loop_may_diverge(og):
    # g_max is the limit at og = 1: at og > 1 the gains in (g_max / og, g_max] are unstable
    d = _issue_model().simulate(4000, seed=4)[:, 0]
    loop = lq.Loop(FS, 2, og=og)
    # the defaults pull the gain from 0.9 below 1 / og and the loop settles
    run = lq.simulate(lq.integrator(0.9, fs=FS), d, loop, 0.1, seed=5, adapt=Close())
    assert np.all(run.gains > 0) and np.all(run.gains <= 1.0)
    assert run.gains[-1] < 1 / og and np.all(np.isfinite(run.residual))
    # a nearly frozen gain of 1 diverges (poles of modulus sqrt(og)): one warning from the
    # simulator, numpy's overflow kept quiet, and the gains still in range
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = lq.simulate(lq.integrator(1.0, fs=FS), d, loop, 0.1, seed=5,
                          adapt=Close(q=1e-6))
    assert [str(w.message)[:28] for w in caught] == ["the closed loop diverged: th"]
    assert caught[0].category is lq.UnstableLoopWarning
    assert not np.all(np.isfinite(run.residual))
    assert np.all(run.gains > 0) and np.all(run.gains <= 1.0)
