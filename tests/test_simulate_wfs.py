"""The pyramid in the loop: simulate(..., wfs=PyramidWFS(...)) and simulate_split(..., wfs=).

The measurement is ``y_k = og_k P(d_{k-delay+1} - u_{k-delay}) + w_k`` with ``P`` the
pyramid's response, and the run records the gain the loop saw, ``og_seen``. The routes are
checked against a per-frame reference loop written here with the blur-0 response in closed
form (``R arcsin(a / R)``, saturating), against each other (dense / block, supervised / not,
split without / with strokes), and the small-signal limit against the linear loop.

Tolerances: two recursions of the same stable loop in a different arithmetic order differ
by rounding (1e-16 relative per frame, grown to 1e-14 or so over a few thousand frames), so
1e-12 (a reference with the same products) and 1e-10 (routes through other matrices, as in
test_simulate_blocks) of the signal's largest value are far above it and far below any
modelling difference (a wrong delay, og or response changes the signals at 1e-3 or more).
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
from _answer import Answer  # tests/_answer.py: the stub supervisors' reply

import lqgdesign as lq
from lqgdesign import PyramidWFS
from lqgdesign._results import OG_SEEN_WINDOW
from lqgdesign._simulate import check_wfs_scenario
from lqgdesign.controllers import BlockController, split_filter, with_split

FS = 500.0
LOOP = lq.Loop(FS, 2)
V = lq.DisturbanceModel.vibration
# a tip: a low-frequency plateau and two lines (the MICADO shape, small)
MODEL = V(1.5, 0.4, 3.0, fs=FS) + V(22.0, 0.01, 2.0, fs=FS) + V(60.0, 0.005, 1.0, fs=FS)
NOISE_VAR = 0.05
LQG = lq.lqg(MODEL, LOOP, NOISE_VAR)
LQG2 = control.append(LQG, LQG)
R = 15.0                                   # modulation radius, mas
FRAMES = round(OG_SEEN_WINDOW * FS)        # frames per og_seen window (100)


def _draw(n, seed=1, m=2, scale=1.0):
    d = np.column_stack([MODEL.simulate(n, seed=seed + 7 * j) for j in range(m)]) * scale
    w = np.random.default_rng(seed + 100).standard_normal(d.shape) * np.sqrt(NOISE_VAR) * scale
    return d, w


def _seen_residual(d, u, delay):
    """``e_k = d_{k-delay+1} - u_{k-delay}`` from the recorded series (zeros before 0)."""
    e = np.zeros_like(d)
    e[delay - 1:] += d[:d.shape[0] - delay + 1]
    e[delay:] -= u[:u.shape[0] - delay]
    return e


def _reference(mats, d, w, og, delay, radius, sat=None, s=None):
    """The loop frame by frame with the blur-0 pyramid in closed form and a dense
    controller ``(A, B, C, D)``: ``(r, u, y)``."""
    A, B, C, D = mats
    n, m = d.shape
    s = np.zeros((n, m)) if s is None else s
    x = np.zeros(A.shape[0])
    u = np.zeros((n, m))
    y = np.zeros((n, m))
    for k in range(n):
        e = (d[k - delay + 1] if k >= delay - 1 else 0.0) - (u[k - delay] if k >= delay else 0.0)
        y[k] = og[k] * (radius * np.arcsin(np.clip(e / radius, -1.0, 1.0))) + w[k]
        uk = C @ x + D @ y[k] + s[k]
        x = A @ x + B @ y[k]
        u[k] = uk if sat is None else np.clip(uk, -sat, sat)
    r = d - np.vstack([np.zeros((1, m)), u[:-1]])
    return r, u, y


def _close(a, b, tol):
    scale = np.max(np.abs(b))
    np.testing.assert_allclose(a, b, rtol=0, atol=tol * scale)


def _mats(ctrl):
    return tuple(np.asarray(M, dtype=float) for M in (ctrl.A, ctrl.B, ctrl.C, ctrl.D))


# --- the small-signal limit -------------------------------------------------------------

@pytest.mark.parametrize("wfs", [PyramidWFS(R), PyramidWFS.micado(3.0)],
                         ids=["blur 0", "micado 3 lambda/D"])
def test_small_signals_give_the_linear_loop(wfs):
    # with every |d - u| below R / 50 the pyramid is the identity but for its cubic term:
    # R arcsin(a / R) = a (1 + (a / R)^2 / 6 + ..), 7e-5 relative at R / 50 (the blurred
    # response's, measured below, is 8e-5). A measurement gain off by at most 1e-4 moves the
    # residual rms by that times the loop's sensitivity to og (d ln rms / d ln og = -0.28
    # for this LQG: a 1 % og error moves the rms by 0.28 %, checked below), so at most 3e-5:
    # the 0.2 % target is far above what the pyramid does here (measured: 8e-7) and below
    # what a measurement gain off by 1 % does.
    radius = wfs.modulation
    grid = np.linspace(-radius / 50, radius / 50, 2001)
    grid = grid[grid != 0]
    cubic = np.max(np.abs(wfs.response(grid) / grid - 1))
    assert cubic < 1e-4
    d, w = _draw(6000)
    lin = lq.simulate(LQG2, d, LOOP, noise=w)
    # scale the loop (linear in d and w) so that the linear residual stays within R / 60
    scale = radius / 60 / np.max(np.abs(_seen_residual(d, lin.command, 2)))
    d, w = d * scale, w * scale
    lin = lq.simulate(LQG2, d, LOOP, noise=w)
    pyr = lq.simulate(LQG2, d, LOOP, noise=w, wfs=wfs)
    assert np.max(np.abs(_seen_residual(d, pyr.command, 2))) < radius / 50
    ratio = pyr.rms() / lin.rms()
    assert np.all(np.abs(ratio - 1) < 2e-3), ratio
    # the tolerance sees a 1 % gain error
    off = lq.simulate(LQG2, d, lq.Loop(FS, 2, og=1.01), noise=w)
    assert np.all(np.abs(off.rms() / lin.rms() - 1) > 2e-3)
    # and the gain it saw is 1 but for the cubic term
    assert np.all(np.abs(pyr.og_seen - 1) < 3 * cubic)


def test_without_wfs_the_run_is_unchanged():
    # wfs=None is the loop as it was on every route: the same numbers bit for bit and no
    # og_seen (the frame-by-frame routes keep their expressions when wfs is None)
    d, w = _draw(1500)
    og = np.linspace(0.9, 1.2, d.shape[0])
    blocks = BlockController.from_blocks([LQG, LQG], [[0], [1]], fs=FS)
    runs = [dict(), dict(og=og), dict(saturation=0.5), dict(probe=lq.SineProbe(77.0, 0.1)),
            dict(route="blocks", og=og)]
    for kw in runs:
        for ctrl in (LQG2, blocks):
            a = lq.simulate(ctrl, d, LOOP, noise=w, **kw)
            b = lq.simulate(ctrl, d, LOOP, noise=w, wfs=None, **kw)
            for f in ("residual", "command", "measurement"):
                assert np.array_equal(getattr(a, f), getattr(b, f)), (kw, f)
            assert a.og_seen is None and b.og_seen is None and a.og_seen_times() is None


# --- the loop against an independent reference --------------------------------------------

def test_blur0_pyramid_loop_matches_the_reference_loop():
    # a disturbance that drives the residual beyond R now and then (the arcsin's steep part
    # and its saturation both in play), an og series, a probe and a saturation of the
    # commands: simulate's dense frame route against the closed-form loop above
    n = 3000
    d, w = _draw(n, seed=3, scale=6.0)
    d[:, 0] += 25.0 * np.sin(2 * np.pi * 48.0 * np.arange(n) / FS)
    og = 1.0 + 0.2 * np.sin(np.arange(n) / 200.0)[:, None] * np.array([1.0, -1.0])
    probe = lq.SineProbe(31.0, 0.5)
    s = probe.series(n, fs=FS, n_modes=2)
    run = lq.simulate(LQG2, d, LOOP, noise=w, og=og, saturation=40.0, probe=probe,
                      wfs=PyramidWFS(R), route="joint")
    ref = _reference(_mats(LQG2), d, w, og, 2, R, sat=40.0, s=s)
    e = _seen_residual(d, run.command, 2)
    assert np.mean(np.abs(e) > R) > 0.01          # the response saturated in some frames
    for got, want in zip((run.residual, run.command, run.measurement), ref, strict=True):
        _close(got, want, 1e-12)


@pytest.mark.parametrize("delay", [1, 3])
def test_other_delays_match_the_reference_loop(delay):
    # the responses of delay frames are computed at once (all their commands are known):
    # delays 1 and 3 on both routes, integrators of gains stable at either delay
    n = 1500
    d, w = _draw(n, seed=7, scale=5.0)
    d[:, 1] += 20.0 * np.sin(2 * np.pi * 48.0 * np.arange(n) / FS)
    loop = lq.Loop(FS, delay)
    ctrl = lq.integrator([0.3, 0.2], fs=FS, leak=0.99)
    blocks = BlockController.from_blocks([([[0.99]], [[g]], [[0.99]], [[g]]) for g in (0.3, 0.2)],
                                         [[0], [1]], fs=FS)
    ref = _reference(_mats(ctrl), d, w, np.ones((n, 2)), delay, R)
    for c in (ctrl, blocks):
        run = lq.simulate(c, d, loop, noise=w, wfs=PyramidWFS(R))
        for got, want in zip((run.residual, run.command, run.measurement), ref, strict=True):
            _close(got, want, 1e-12)


def test_close_with_wfs_matches_the_reference_loop():
    # CLOSE adapts the integrator's gain frame by frame; with the recorded gains the
    # integrator u_k = leak u_{k-1} + g_k y_k is replayed on the closed-form pyramid
    n = 2000
    d, w = _draw(n, seed=5, scale=4.0)
    leak = 0.99
    run = lq.simulate(lq.integrator([0.3, 0.5], fs=FS, leak=leak), d, LOOP, noise=w,
                      adapt=lq.tune.Close(), wfs=PyramidWFS(R))
    u_ctrl = np.zeros(2)
    u = np.zeros((n, 2))
    for k in range(n):
        e = (d[k - 1] if k >= 1 else 0.0) - (u[k - 2] if k >= 2 else 0.0)
        yk = R * np.arcsin(np.clip(e / R, -1.0, 1.0)) + w[k]
        u_ctrl = leak * u_ctrl + run.gains[k] * yk
        u[k] = u_ctrl
    _close(run.command, u, 1e-12)
    assert run.og_seen.shape == (n // FRAMES, 2)


# --- og_seen ------------------------------------------------------------------------------

def test_og_seen_is_gain_seen_of_the_measured_residual_per_window():
    # 2550 frames: 25 windows of 100 frames, the last 50 frames left out; an og series
    # multiplies each window's gain by its mean og. Blur 0: the slope of R arcsin(a / R) is
    # 1 / sqrt(1 - (a / R)^2) in closed form; blur > 0: gain_seen on each window alone.
    n = 2550
    d, w = _draw(n, seed=11, scale=8.0)
    og = np.linspace(0.8, 1.3, n)
    for wfs in (PyramidWFS(R), PyramidWFS(R, blur=3.0)):
        run = lq.simulate(LQG2, d, LOOP, noise=w, og=og, wfs=wfs)
        e = _seen_residual(d, run.command, 2)
        assert run.og_seen.shape == (25, 2)
        np.testing.assert_allclose(run.og_seen_times(), 0.2 * np.arange(25), rtol=1e-15)
        want = np.empty((25, 2))
        for i in range(25):
            f = slice(i * FRAMES, (i + 1) * FRAMES)
            for j in range(2):
                if wfs.blur == 0:
                    x2 = (e[f, j] / R) ** 2
                    inside = x2 < 1
                    gain = np.sum(1 / np.sqrt(1 - x2[inside])) / FRAMES
                else:
                    gain = wfs.gain_seen(e[f, j])
                want[i, j] = gain * np.mean(og[f])
        # the closed-form slope against the class's: rounding of a square root (1e-15),
        # grown near |a| = R where the slope is steep (the residual stays well inside)
        np.testing.assert_allclose(run.og_seen, want, rtol=1e-12)
    # a 1-D series gives one gain per window
    one = lq.simulate(LQG, d[:, 0], LOOP, noise=w[:, 0], og=og, wfs=wfs)
    two = lq.simulate(LQG, d[:, :1], LOOP, noise=w[:, :1], og=og, wfs=wfs)
    assert one.og_seen.shape == (25,) and np.array_equal(one.og_seen, two.og_seen[:, 0])
    # the residual is the one the pyramid saw, r shifted by delay - 1: r itself is not it
    on_r = [wfs.gain_seen(run.residual[i * FRAMES:(i + 1) * FRAMES, 0])
            * np.mean(og[i * FRAMES:(i + 1) * FRAMES]) for i in range(25)]
    assert not np.allclose(run.og_seen[:, 0], on_r, rtol=1e-6)


def test_a_large_line_lowers_the_gain_seen():
    # an integrator does not reject a 48 Hz line (its residual is the line, 1.1 times
    # larger): the gain the pyramid gives it is 1 for a small line (0.2 mas: the cubic term
    # at R / 70 is 1e-4), rises while the residual's amplitude nears R (the arcsin steepens:
    # 1.4 at 10 mas) and falls beyond (the arcsin flat past R, as R / amplitude: 0.28 at 40
    # mas). The linear sensor's gain is 1 at any amplitude.
    n = 2500
    wfs = PyramidWFS(R, blur=2.0)
    ctrl = lq.integrator(0.4, fs=FS, leak=0.99)
    line = np.sin(2 * np.pi * 48.0 * np.arange(n) / FS)
    seen = {}
    for amp in (0.2, 10.0, 40.0):
        run = lq.simulate(ctrl, amp * line, LOOP, wfs=wfs)
        seen[amp] = np.mean(run.og_seen[5:])      # after the first second's transient
    assert abs(seen[0.2] - 1) < 1e-3
    assert seen[10.0] > 1.2 and seen[40.0] < 0.5
    # the loop's own residual grows where the gain falls: the integrator at a lower gain
    lin = lq.simulate(ctrl, 40.0 * line, LOOP)
    pyr = lq.simulate(ctrl, 40.0 * line, LOOP, wfs=wfs)
    assert abs(pyr.rms()[0] / lin.rms()[0] - 1) > 0.01


def test_a_diverging_loop_with_wfs_warns_and_keeps_running():
    # a controller unstable on its own (a pole at 1.5) overflows its command whatever the
    # bounded measurement; the pyramid saturates on the infinite residual instead of
    # refusing it, the run ends with the simulator's one warning, and og_seen is NaN from
    # the window of the overflow on
    n = 2500
    ctrl = control.ss([[1.5]], [[1.0]], [[1.0]], [[0.0]], 1 / FS)
    d, w = _draw(n, m=1)
    with pytest.warns(lq.UnstableLoopWarning, match="diverged"):
        run = lq.simulate(ctrl, d[:, 0], LOOP, noise=w[:, 0], wfs=PyramidWFS(R))
    bad = ~np.isfinite(run.residual)
    assert bad[-1] and not bad[0]
    first = int(np.argmax(bad)) // FRAMES
    assert np.all(np.isnan(run.og_seen[first + 1:])) and np.all(np.isfinite(run.og_seen[:first]))


# --- the routes against each other --------------------------------------------------------

def test_block_route_equals_the_dense_route_with_wfs():
    # blocks of two shapes (an LQG per mode on modes 2 and 0, an integrator on mode 1), an
    # og series, a probe and a saturation: the batched frame-by-frame route against the
    # dense one, on the blurred pyramid
    n = 2000
    d, w = _draw(n, seed=13, m=3, scale=5.0)
    og = np.linspace(0.9, 1.4, n)
    integ = ([[0.99]], [[0.4]], [[0.99]], [[0.4]])
    ctrl = BlockController.from_blocks([LQG, integ, LQG], [[2], [1], [0]], fs=FS)
    kw = dict(noise=w, og=og, saturation=30.0, probe=lq.SineProbe(40.0, 0.3),
              wfs=PyramidWFS(R, blur=2.0))
    joint = lq.simulate(ctrl, d, LOOP, route="joint", **kw)
    blocks = lq.simulate(ctrl, d, LOOP, route="blocks", **kw)
    auto = lq.simulate(ctrl, d, LOOP, **kw)
    for f in ("residual", "command", "measurement"):
        _close(getattr(blocks, f), getattr(joint, f), 1e-10)
        assert np.array_equal(getattr(auto, f), getattr(blocks, f))
    np.testing.assert_allclose(blocks.og_seen, joint.og_seen, rtol=1e-10)


@dataclasses.dataclass
class _Supervisor:
    """The supervisor protocol of simulate: accepts ``new`` at its first update (None:
    refuses every update). It stands for lqgdesign.tune.Supervisor where the test is about
    the loop, not the re-design (as in test_simulate_supervised)."""

    new: object = None
    interval: float = 1.0
    window: float = 1.0
    latency: float = 0.0
    probe: object = None
    actuators: object = None
    calls: int = 0

    def observe(self, chunk):
        return False

    def update(self, telemetry, controller, *, valid=None):
        self.calls += 1
        if self.new is None or self.calls > 1:
            return Answer()
        return Answer(self.new, np.zeros(self.new.nstates), True, "first")


def test_supervised_run_with_wfs():
    # a supervisor that refuses: the frame-by-frame route of the same loop; one that swaps
    # the integrator for the LQG at 1 s: the pyramid in the loop throughout, the LQG's
    # residual below the integrator's on the lines after the swap
    n = 2500
    d, w = _draw(n, seed=17, scale=5.0)
    wfs = PyramidWFS.micado(3.0)
    integ = lq.integrator([0.4, 0.4], fs=FS, leak=0.99)
    plain = lq.simulate(integ, d, LOOP, noise=w, wfs=wfs)
    kept = lq.simulate(integ, d, LOOP, noise=w, wfs=wfs, supervisor=_Supervisor())
    for f in ("residual", "command", "measurement"):
        _close(getattr(kept, f), getattr(plain, f), 1e-10)
    np.testing.assert_allclose(kept.og_seen, plain.og_seen, rtol=1e-10)
    sup = _Supervisor(new=LQG2)
    swapped = lq.simulate(integ, d, LOOP, noise=w, wfs=wfs, supervisor=sup)
    assert sup.calls >= 2 and swapped.updates["applied"][0] == pytest.approx(1.0)
    assert np.all(np.isfinite(swapped.residual)) and swapped.og_seen.shape == (25, 2)
    after = slice(int(1.5 * FS), None)
    assert np.all(np.std(swapped.residual[after], axis=0) < np.std(plain.residual[after], axis=0))


def test_simulate_split_with_wfs():
    # the two-actuator loop: without strokes (simulate's loop of the total correction,
    # the actuators replayed) against strokes too large to clip (the frame-by-frame split
    # loop), and a refusing supervisor (the supervised split loop) against both
    n = 2000
    d, w = _draw(n, seed=19, scale=5.0)
    wfs = PyramidWFS(R, blur=2.0)
    split = with_split(LQG2, split_filter(5.0, fs=FS))
    slow, fast = lq.Actuator(30.0), lq.Actuator(300.0)
    free = lq.simulate_split(split, d, LOOP, 0.0, noise=w, slow=slow, fast=fast, wfs=wfs)
    wide = (lq.Actuator(30.0, stroke=1e6), lq.Actuator(300.0, stroke=1e6))
    framed = lq.simulate_split(split, d, LOOP, 0.0, noise=w, slow=wide[0], fast=wide[1],
                               wfs=wfs)
    sup = _Supervisor(actuators=wide)
    supervised = lq.simulate_split(split, d, LOOP, 0.0, noise=w, slow=wide[0], fast=wide[1],
                                   wfs=wfs, supervisor=sup)
    for other in (framed, supervised):
        for f in ("residual", "correction", "measurement", "position"):
            _close(getattr(other, f), getattr(free, f), 1e-10)
        np.testing.assert_allclose(other.og_seen, free.og_seen, rtol=1e-10)
    e = _seen_residual(d, free.correction, 2)
    want = [wfs.gain_seen(e[:FRAMES, j]) for j in range(2)]
    np.testing.assert_allclose(free.og_seen[0], want, rtol=1e-12)
    assert lq.simulate_split(split, d, LOOP, 0.0, noise=w, slow=slow, fast=fast).og_seen is None


# --- bad input ----------------------------------------------------------------------------

@pytest.mark.parametrize("bad", ["pyramid", 15.0, object()])
def test_wfs_that_is_not_a_pyramid_is_refused(bad):
    d, w = _draw(200)
    with pytest.raises(lq.LqgDesignError, match="wfs must be a lqgdesign.PyramidWFS"):
        lq.simulate(LQG2, d, LOOP, noise=w, wfs=bad)
    split = with_split(LQG2, split_filter(5.0, fs=FS))
    with pytest.raises(lq.LqgDesignError, match="wfs must be a lqgdesign.PyramidWFS"):
        lq.simulate_split(split, d, LOOP, 0.0, noise=w, slow=lq.Actuator(30.0),
                          fast=lq.Actuator(300.0), wfs=bad)


def test_check_wfs_scenario():
    tt = lq.scenarios.micado("atm", duration=0.2, seed=1)
    check_wfs_scenario(tt, PyramidWFS(R))             # tip-tilt in mas: accepted
    check_wfs_scenario(dataclasses.replace(tt, modes=(3,)), PyramidWFS(R))
    # the high orders' scenario (micado_high_orders: Noll 4 on, in nm), its fields alone
    high = dataclasses.replace(tt, modes=(4, 5), unit="nm")
    check_wfs_scenario(high, None)                    # no pyramid: anything goes
    with pytest.raises(lq.LqgDesignError, match="scenario is in 'nm'.*wfs"):
        check_wfs_scenario(high, PyramidWFS(R))
    with pytest.raises(lq.LqgDesignError, match=r"modes \[4\] beyond tip-tilt"):
        check_wfs_scenario(dataclasses.replace(tt, modes=(2, 4)), PyramidWFS(R))
    with pytest.raises(lq.LqgDesignError, match="wfs must be a lqgdesign.PyramidWFS"):
        check_wfs_scenario(tt, "pyramid")
    with pytest.raises(lq.LqgDesignError, match="scenario must be"):
        check_wfs_scenario(tt.d, PyramidWFS(R))
