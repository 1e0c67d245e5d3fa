"""design_hybrid and the analysis at scale: the integrators tuned in one batched replay, the
LQG modes designed on a Dask cluster, the hybrid held as blocks, and the replay and the
residual variance computed block by block, against the dense and per-mode routes."""

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.signal import lfilter

import lqgdesign as lq
from lqgdesign.analysis import closed_loop_matrices
from lqgdesign.analysis._variance import _output_variance
from lqgdesign.controllers import BlockController
from lqgdesign.tune._gain import largest_stable_gain, scan_and_refine
from lqgdesign.tune._hybrid import HYBRID_GAIN_GRID, _integrator_gains

FS = 500.0
V = lq.DisturbanceModel.vibration


def _ar_pol(n, m, seed, noise=0.3):
    """POL of ``m`` AR(1) modes of random poles (0.9 to 0.995) plus white noise."""
    rng = np.random.default_rng(seed)
    poles = rng.uniform(0.9, 0.995, m)
    e = rng.standard_normal((n, m))
    pol = np.column_stack([lfilter([1.0], [1.0, -a], e[:, i]) for i, a in enumerate(poles)])
    return pol + noise * rng.standard_normal((n, m))


def _dense_replay(ctrl, pol, loop, nv, start):
    """replay_variance's dense route, written out: the whole closed loop through lsim and
    one Stein equation (the module docstring's estimate)."""
    from lqgdesign._linalg import stein
    from lqgdesign._linsim import lsim

    cl = closed_loop_matrices(ctrl, loop)
    A, Bd, C, Dd = cl.block("r", "d")
    _, Bw, _, Dw = cl.block("r", "w")
    r = lsim(A, Bd, C, Dd, pol)[start:]
    X = stein(A, (Bd * nv) @ Bd.T - (Bw * nv) @ Bw.T)
    return np.mean(r**2, axis=0) - np.diag(C @ X @ C.T + (Dd * nv) @ Dd.T - (Dw * nv) @ Dw.T)


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_batched_integrator_gains_are_those_of_the_per_mode_search(delay):
    # today's route: scan_and_refine of replay_variance, one mode at a time (Brent's
    # bounded search); the batched route: the same scan, golden section search. Both end
    # within xatol of the minimiser of the same smooth cost (Brent stops when its bracket's
    # half-width is below 2 (sqrt(eps) g + xatol / 3)), so they differ by < 2 xatol; the
    # variance is flat there (second order in the gain): 1e-9 relative
    pol, nv = _ar_pol(3000, 3, seed=delay), np.array([0.09, 0.05, 0.2])
    loop = lq.Loop(FS, delay)
    g_max = largest_stable_gain(loop, leak=0.99)
    start = delay + 100
    gains, var = _integrator_gains(pol, loop, nv, 0.99, g_max, start=start)
    for i in range(3):
        def cost(g, i=i):
            ctrl = lq.integrator(g, fs=FS, leak=0.99)
            return float(lq.analysis.replay_variance(ctrl, pol[:, [i]], loop, nv[i],
                                                     start=start)[0])

        g_ref, v_ref = scan_and_refine(cost, g_max * np.linspace(0.02, 0.98, HYBRID_GAIN_GRID),
                                       xatol=1e-5 * g_max)
        assert abs(gains[i] - g_ref) < 2e-5 * g_max
        np.testing.assert_allclose(var[i], v_ref, rtol=1e-9)
        # and the variance returned is the replay of the gain returned
        np.testing.assert_allclose(var[i], cost(gains[i]), rtol=1e-12)


def test_batched_gains_above_the_stability_limit_are_never_chosen():
    # g_max of og 0.5 is twice that of og 1: the upper half of the scan is unstable at the
    # loop's og 1, where the batched replay must give inf, not a finite overflow
    pol, nv = _ar_pol(2000, 2, seed=5), np.array([0.09, 0.09])
    loop = lq.Loop(FS, 2)
    g_max = largest_stable_gain(loop.with_og(0.5), leak=0.99)
    gains, var = _integrator_gains(pol, loop, nv, 0.99, g_max, start=102)
    assert np.all(gains < largest_stable_gain(loop, leak=0.99)) and np.all(np.isfinite(var))


def test_design_hybrid_holds_blocks_and_builds_the_dense_controller_on_demand():
    pol = _ar_pol(4096, 5, seed=7)
    hyb = lq.tune.design_hybrid(pol, fs=FS, lqg_modes=[2], noise_var=0.09, orders=(2,),
                                fudges=(1.0,), fine=False)
    assert "controller" not in hyb.__dict__            # nothing dense built yet
    assert isinstance(hyb.blocks, BlockController) and hyb.blocks.n_modes == 5
    shapes = sorted((gr.n_blocks, gr.block_modes) for gr in hyb.blocks.groups)
    assert shapes == [(1, 1), (4, 1)]                  # the LQG block, the integrators' group
    integ = next(gr for gr in hyb.blocks.groups if gr.n_blocks == 4)
    assert integ.modes.ravel().tolist() == [0, 1, 3, 4]
    np.testing.assert_array_equal(integ.D.ravel(), hyb.gains)
    # the dense form is today's hybrid of the LQG design and the integrators, the same
    # controller as the blocks' (transfer functions to rounding)
    ctrl = hyb.controller
    assert hyb.controller is ctrl and ctrl.ninputs == 5
    z = np.exp(2j * np.pi * np.array([0.3, 20.0, 200.0]) / FS)
    np.testing.assert_allclose(np.asarray(ctrl(z)), np.asarray(hyb.blocks.statespace()(z)),
                               rtol=1e-12, atol=1e-14)
    # the predicted variances of the integrator modes are their replays
    loop = lq.Loop(FS, 2)
    rest = list(hyb.integrator_modes)
    want = _dense_replay(lq.integrator(hyb.gains, fs=FS, leak=hyb.leak), pol[:, rest] -
                         pol[:, rest].mean(axis=0), loop, 0.09, 102)
    np.testing.assert_allclose(hyb.predicted_variance[rest], want, rtol=1e-10)
    # a HybridDesign given a dense controller keeps it and finds its blocks
    again = lq.tune.HybridDesign(ctrl, *[getattr(hyb, f) for f in (
        "lqg_modes", "integrator_modes", "designs", "gains", "leak", "noise_var",
        "predicted_variance", "og_range", "loop", "time")])
    assert again.controller is ctrl and again.blocks.n_modes == 5


def test_design_hybrid_on_a_local_dask_cluster_gives_the_serial_designs():
    # two tiny LQG modes on a LocalCluster of two single-threaded worker processes: the
    # same choices, the same controllers to the rounding of the BLAS
    rng = np.random.default_rng(8)
    tt = V(1.5, 0.4, 6.0, fs=FS) + V(37.0, 0.002, 3.0, fs=FS)
    pol = lq.DisturbanceModel.stack([tt, tt]).simulate(4096, seed=rng) \
        + 0.4 * rng.standard_normal((4096, 2))
    opts = {"fs": FS, "noise_var": 0.16, "orders": (4,), "fudges": (1.0, 3.0), "fine": False}
    one = lq.tune.design_hybrid(pol, **opts)
    two = lq.tune.design_hybrid(pol, scheduler="local", **opts)
    assert [d.order for d in one.designs] == [d.order for d in two.designs]
    assert [d.fudge for d in one.designs] == [d.fudge for d in two.designs]
    z = np.exp(2j * np.pi * np.array([0.5, 37.0, 150.0]) / FS)
    np.testing.assert_allclose(np.asarray(two.controller(z)), np.asarray(one.controller(z)),
                               rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(two.predicted_variance, one.predicted_variance, rtol=1e-8)


def test_design_hybrid_refuses_a_bad_scheduler():
    pol = np.random.default_rng(0).standard_normal((2048, 2))
    for bad in ("threads", "serial", "tcp://127.0.0.1", "tcp://127.0.0.1:99999", 42):
        with pytest.raises(lq.LqgDesignError, match=r"scheduler must be None .*'local'"):
            lq.tune.design_hybrid(pol, fs=FS, noise_var=1.0, scheduler=bad)
    with pytest.raises(lq.LqgDesignError, match="jobs sets the local processes"):
        lq.tune.design_hybrid(pol, fs=FS, noise_var=1.0, scheduler="local", jobs=2)


def _five_modes():
    """A BlockController of a coupled two-mode block (modes 0 and 3) and three leaky
    integrators, its loop with a different og per mode, a model and its PSD."""
    rng = np.random.default_rng(2)
    A2 = np.array([[0.5, 0.1, 0.0], [0.0, 0.3, 0.2], [0.1, 0.0, 0.2]])
    B2, C2 = 0.1 * rng.standard_normal((3, 2)), 0.1 * rng.standard_normal((2, 3))
    D2 = np.array([[0.3, 0.02], [0.01, 0.25]])
    blocks = [(A2, B2, C2, D2)] + [([[0.99]], [[g]], [[0.99]], [[g]]) for g in (0.2, 0.3, 0.4)]
    ctrl = BlockController.from_blocks(blocks, [[0, 3], [1], [2], [4]], fs=FS)
    loop = lq.Loop(FS, 2, og=np.array([1.0, 0.8, 1.1, 0.9, 1.2]))
    model = lq.DisturbanceModel.stack([
        V(1.5, 0.4, 6.0, fs=FS) + V(37.0, 0.05, 2.0, fs=FS), V(0.7, 0.7, 5.0, fs=FS),
        V(0.5, 0.7, 3.0, fs=FS), lq.DisturbanceModel.ar([0.9], 1.0, fs=FS),
        V(20.0, 0.1, 1.0, fs=FS)])
    return ctrl, loop, model, np.array([0.1, 0.2, 0.05, 0.3, 0.1])


def test_replay_block_by_block_is_the_dense_replay():
    # the same closed loops, one small one per block instead of the whole one: equal to
    # rounding (1e-10 relative, the mean square of 3000 samples and a Stein solve each)
    ctrl, loop, model, nv = _five_modes()
    pol = model.simulate(3000, seed=3) + np.sqrt(nv) * np.random.default_rng(4).standard_normal(
        (3000, 5))
    want = _dense_replay(ctrl.statespace(), pol, loop, nv, 200)
    np.testing.assert_allclose(lq.analysis.replay_variance(ctrl, pol, loop, nv, start=200), want,
                               rtol=1e-10)


def test_a_statespace_of_many_blocks_is_analysed_block_by_block():
    # 40 integrators as one dense StateSpace (32 modes or more: the block route), against
    # the dense replay and the whole closed loop's variance on a PSD, to rounding
    m = 40
    rng = np.random.default_rng(11)
    ctrl = lq.integrator(rng.uniform(0.1, 0.5, m), fs=FS, leak=0.99)
    loop, nv = lq.Loop(FS, 2, og=rng.uniform(0.8, 1.2, m)), rng.uniform(0.05, 0.2, m)
    pol = _ar_pol(1500, m, seed=12)
    np.testing.assert_allclose(lq.analysis.replay_variance(ctrl, pol, loop, nv, start=100),
                               _dense_replay(ctrl, pol, loop, nv, 100), rtol=1e-10)
    model = lq.DisturbanceModel.stack([lq.DisturbanceModel.ar([a], 1.0, fs=FS)
                                       for a in rng.uniform(0.8, 0.99, m)])
    psd = lq.Psd.from_model(model, n_freqs=1025)
    cl = closed_loop_matrices(ctrl, loop)
    want = _output_variance(cl, cl.C[:m], cl.D[:m], psd, nv)
    np.testing.assert_allclose(lq.residual_variance(ctrl, psd, loop, nv), want, rtol=1e-10)


def test_replay_of_a_large_block_beside_integrators_is_the_dense_replay():
    # a two-mode block of 12 states (its closed loop of 18 goes through lsim, block by
    # block) beside two integrators (the batched recursion): the dense replay, to rounding
    rng = np.random.default_rng(6)
    A = rng.standard_normal((12, 12))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    big = (A, 0.05 * rng.standard_normal((12, 2)), 0.05 * rng.standard_normal((2, 12)),
           np.diag([0.3, 0.2]))
    ctrl = BlockController.from_blocks([big, ([[0.99]], [[0.3]], [[0.99]], [[0.3]]),
                                        ([[1.0]], [[0.2]], [[1.0]], [[0.2]])],
                                       [[1, 2], [0], [3]], fs=FS)
    loop, nv = lq.Loop(FS, 3), np.array([0.1, 0.2, 0.3, 0.05])
    pol = _ar_pol(2500, 4, seed=9)
    got = lq.analysis.replay_variance(ctrl, pol, loop, nv, start=150)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, _dense_replay(ctrl.statespace(), pol, loop, nv, 150),
                               rtol=1e-10)


@pytest.mark.parametrize("group", [0, 1])
def test_variances_block_by_block_are_the_dense_ones(group):
    # residual (group 0) and command (1) variances on a PSD (per block through the
    # controller's frequency response) and on a model (per block on its own modes' states),
    # against the whole closed loop's: rounding, 1e-10 relative
    ctrl, loop, model, nv = _five_modes()
    psd = lq.Psd.from_model(model, n_freqs=4097)
    cl = closed_loop_matrices(ctrl.statespace(), loop)
    rows = slice(group * 5, (group + 1) * 5)
    func = lq.residual_variance if group == 0 else lq.analysis.command_variance
    want = _output_variance(cl, cl.C[rows], cl.D[rows], psd, nv)
    np.testing.assert_allclose(func(ctrl, psd, loop, nv), want, rtol=1e-10)
    # the model: the whole loop driven by the model, its Stein equation solved directly
    # (Kronecker form, as each block's is); the dense route's own solver (bilinear, for
    # more than 10 states) is off by 2e-10 on the 0.7 Hz mode, whose poles are at 0.994.
    # Those poles also make the two Kronecker solves differ by 2e-10 with OpenBLAS's
    # Sandybridge kernels (5e-11 with Haswell's): 1e-8 leaves a margin for other machines
    A, B, C, D = cl.driven_by(model, outputs=(cl.C[rows], cl.D[rows]))
    W = np.diag(np.concatenate([np.ones(model.B.shape[1]), nv]))
    X = sla.solve_discrete_lyapunov(A, B @ W @ B.T, method="direct")
    want = np.diag(C @ X @ C.T + D @ W @ D.T)
    np.testing.assert_allclose(func(ctrl, model, loop, nv), want, rtol=1e-8)
    np.testing.assert_allclose(_output_variance(cl, cl.C[rows], cl.D[rows], model, nv), want,
                               rtol=1e-9)


def test_an_unstable_block_makes_every_variance_infinite():
    ctrl, loop, model, nv = _five_modes()
    blocks = [(gr.A[b], gr.B[b], gr.C[b], gr.D[b]) for gr in ctrl.groups
              for b in range(gr.n_blocks)]
    modes = [gr.modes[b] for gr in ctrl.groups for b in range(gr.n_blocks)]
    bad = [(a, b, c, 10.0 * np.asarray(d)) if len(m) == 1 and m[0] == 2 else (a, b, c, d)
           for (a, b, c, d), m in zip(blocks, modes, strict=True)]
    unstable = BlockController.from_blocks(bad, modes, fs=FS)
    pol = model.simulate(1000, seed=1)
    assert np.all(np.isinf(lq.analysis.replay_variance(unstable, pol, loop, nv)))
    for dist in (model, lq.Psd.from_model(model, n_freqs=513)):
        assert np.all(np.isinf(lq.residual_variance(unstable, dist, loop, nv)))


def test_best_integrator_gain_on_a_psd_of_several_modes_is_that_of_each_mode_alone():
    # all modes at once (golden section) against each mode alone (Brent's bounded search):
    # both within xatol = 1e-6 g_max of the minimiser of the same exact variance, so < 2e-6
    # g_max apart; og and leak per mode
    model = lq.DisturbanceModel.stack([V(1.0, 0.5, 5.0, fs=FS), V(12.0, 0.05, 1.0, fs=FS),
                                       lq.DisturbanceModel.ar([0.98], 1.0, fs=FS)])
    psd = lq.Psd.from_model(model, n_freqs=2049)
    og, leak, nv = np.array([1.0, 0.7, 1.3]), np.array([0.99, 1.0, 0.995]), np.array(
        [0.1, 0.3, 0.05])
    loop = lq.Loop(FS, 2, og=og)
    gains = lq.best_integrator_gain(psd, loop, nv, leak=leak)
    for i in range(3):
        alone = lq.Loop(FS, 2, og=og[i])
        ref = lq.best_integrator_gain(psd.mode(i), alone, nv[i], leak=leak[i])[0]
        g_max = min(largest_stable_gain(alone, leak=leak[i]), 10.0)
        assert abs(gains[i] - ref) < 2e-6 * g_max
