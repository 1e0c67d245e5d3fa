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
