"""The hybrid controller: block-diagonal, and every part of the toolbox takes it."""

import warnings

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.controllers import from_rtc_form, hybrid, split_filter, to_rtc_form, with_split

FS = 500.0
LOOP = lq.Loop(FS, delay=2)
V = lq.DisturbanceModel.vibration


def _parts():
    tt = V(2.0, 0.3, 10.0, fs=FS) + V(45.0, 0.01, 2.0, fs=FS)
    tip_tilt = lq.DisturbanceModel.stack([tt, V(1.0, 0.5, 8.0, fs=FS)])
    rest = lq.DisturbanceModel.stack([V(0.8, 0.7, 5.0, fs=FS), V(0.6, 0.7, 3.0, fs=FS),
                                      V(0.5, 0.7, 2.0, fs=FS)])
    lqg_tt = lq.lqg(tip_tilt, LOOP, [1.0, 1.0])
    integ = lq.integrator([0.4, 0.35, 0.3], fs=FS, leak=[0.99, 0.995, 1.0])
    return tip_tilt, rest, lqg_tt, integ


def test_hybrid_is_its_blocks_side_by_side():
    tip_tilt, rest, lqg_tt, integ = _parts()
    ctrl = hybrid([lqg_tt, integ])
    model = lq.DisturbanceModel.stack([tip_tilt, rest])
    nv = np.array([1.0, 1.0, 0.5, 0.5, 0.5])
    want = np.concatenate([lq.residual_variance(lqg_tt, tip_tilt, LOOP, nv[:2]),
                           lq.residual_variance(integ, rest, LOOP, nv[2:])])
    np.testing.assert_allclose(lq.residual_variance(ctrl, model, LOOP, nv), want, rtol=1e-10)
    d = model.simulate(3000, seed=1)
    w = np.random.default_rng(2).standard_normal(d.shape) * np.sqrt(nv)
    run = lq.simulate(ctrl, d, LOOP, noise=w)
    a = lq.simulate(lqg_tt, d[:, :2], LOOP, noise=w[:, :2])
    b = lq.simulate(integ, d[:, 2:], LOOP, noise=w[:, 2:])
    np.testing.assert_allclose(run.residual, np.hstack([a.residual, b.residual]),
                               atol=1e-10 * np.max(np.abs(d)))
    # per-mode margins of a decoupled hybrid are its blocks' margins
    margins = lq.margins(integ, LOOP)
    got = lq.margins(hybrid([lq.integrator(0.5, fs=FS), integ]), LOOP)[1:]
    for x, y in zip(got, margins, strict=True):
        assert x.og_range == pytest.approx(y.og_range, rel=1e-9, nan_ok=True)
        assert x.phase_margin_deg == pytest.approx(y.phase_margin_deg, rel=1e-9)


def test_hybrid_on_interleaved_modes_is_the_permuted_hybrid():
    # LQG on modes 1 and 3, integrators on 0, 2, 4: the frequency response is the
    # consecutive hybrid's with rows and columns permuted, and the modes stay decoupled
    _, _, lqg_tt, integ = _parts()
    ctrl = hybrid([lqg_tt, integ], modes=[[1, 3], [0, 2, 4]])
    ref = hybrid([lqg_tt, integ])
    order = [1, 3, 0, 2, 4]                   # mode of the result at each consecutive place
    z = np.exp(2j * np.pi * np.array([0.3, 12.0, 110.0]) / FS)
    H, R = np.asarray(ctrl(z)), np.asarray(ref(z))
    for a, i in enumerate(order):
        for b, j in enumerate(order):
            np.testing.assert_allclose(H[i, j], R[a, b], atol=1e-12)
    assert np.max(np.abs(H[1, 0])) == 0.0 and np.max(np.abs(H[1, 1])) > 0
    assert lq.controllers.is_decoupled(hybrid([integ, lq.integrator(0.2, fs=FS)],
                                              modes=[[3, 0, 1], [2]]))
    for bad in ([[0, 1], [2, 3]], [[0, 1], [2, 3, 3]], [[0, 1], [2, 3, 5]], [[0, 1.0],
                [2, 3, 4]], [[0, 1]], "01234"):
        with pytest.raises(lq.LqgDesignError, match="modes must"):
            hybrid([lqg_tt, integ], modes=bad)


def test_hybrid_in_rtc_form_and_with_the_split():
    _, _, lqg_tt, integ = _parts()
    ctrl = hybrid([lqg_tt, integ])
    z = np.exp(2j * np.pi * np.array([0.3, 12.0, 110.0]) / FS)
    back = from_rtc_form(*to_rtc_form(ctrl), fs=FS)
    assert np.max(np.abs(back(z) - ctrl(z))) <= 1e-10 * np.max(np.abs(ctrl(z)))
    split = with_split(ctrl, split_filter(10.0, fs=FS))
    assert split.noutputs == 10
    H = np.asarray(split(z))
    np.testing.assert_allclose(H[0::2] + H[1::2], np.asarray(ctrl(z)), atol=1e-10)


def test_hybrid_bad_input():
    _, _, lqg_tt, integ = _parts()
    with pytest.raises(lq.LqgDesignError, match="non-empty"):
        hybrid([])
    with pytest.raises(lq.LqgDesignError, match="non-empty"):
        hybrid(integ)
    with pytest.raises(lq.LqgDesignError, match=r"controllers\[1\]"):
        hybrid([lqg_tt, 0.5])
    with pytest.raises(lq.LqgDesignError, match="rate"):
        hybrid([lqg_tt, lq.integrator(0.5, fs=1000.0)])
    with pytest.raises(lq.LqgDesignError, match=r"controllers\[0\]"):
        hybrid([with_split(integ, split_filter(10.0, fs=FS)), integ])


def test_margins_of_one_mode_ignore_the_other_modes_states():
    # a pure integrator on mode 2 has a pole at 1 that mode 0's loop neither drives nor
    # sees: mode 0's margins are those of its own integrator (og range 1/g at delay 2)
    ctrl = hybrid([lq.integrator(0.4, fs=FS, leak=0.99), lq.integrator([0.35, 0.3], fs=FS)])
    for m, g, leak in zip(lq.margins(ctrl, LOOP), (0.4, 0.35, 0.3), (0.99, 1.0, 1.0),
                          strict=True):
        alone = lq.margins(lq.integrator(g, fs=FS, leak=leak), LOOP)[0]
        assert m.stable and alone.stable
        assert m.og_range == pytest.approx(alone.og_range, rel=1e-9)
        assert m.phase_margin_deg == pytest.approx(alone.phase_margin_deg, rel=1e-9)
    assert lq.margins(lq.integrator(0.5, fs=FS), LOOP)[0].og_range[1] == pytest.approx(2.0)


def test_per_mode_route_equals_the_whole_loop():
    # a decoupled controller on a PSD table is scored mode by mode when its realisation
    # splits into independent blocks; a decoupled realisation that does not (a similarity
    # transform mixes the states) takes the whole loop; both give the whole loop's numbers
    import control

    from lqgdesign.analysis._closed_loop import closed_loop_matrices
    from lqgdesign.analysis._variance import _output_variance

    psd = lq.Psd.from_model(lq.DisturbanceModel.stack([V(1.0, 0.5, 3.0, fs=FS),
                                                       V(20.0, 0.05, 2.0, fs=FS)]))
    nv = np.array([0.1, 0.2])
    integ = lq.integrator([0.4, 0.3], fs=FS, leak=[1.0, 0.99])
    T = np.array([[1.0, 0.5], [0.3, 1.0]])
    mixed = control.ss(T @ integ.A @ np.linalg.inv(T), T @ integ.B,
                       integ.C @ np.linalg.inv(T), integ.D, 1 / FS)
    cl = closed_loop_matrices(integ, LOOP)
    whole = _output_variance(cl, cl.C[:2], cl.D[:2], psd, nv)
    for ctrl in (integ, mixed, hybrid([lq.integrator(0.4, fs=FS),
                                       lq.integrator(0.3, fs=FS, leak=0.99)])):
        np.testing.assert_allclose(lq.residual_variance(ctrl, psd, LOOP, nv), whole, rtol=1e-10)
    # one unstable mode makes the whole loop's variance infinite, on every route
    assert np.all(np.isinf(lq.residual_variance(lq.integrator([0.4, 1.5], fs=FS), psd, LOOP, nv)))


def test_design_hybrid_from_pol():
    # tip and tilt with a vibration under LQG, two smooth modes under integrators: the LQG
    # blocks are design() on each column (deterministic, so identical), the integrator gains
    # those of the exact model to within the flat optimum (residual within 2 %)
    tt = V(1.5, 0.4, 6.0, fs=FS) + V(37.0, 0.002, 3.0, fs=FS)
    model = lq.DisturbanceModel.stack([tt, tt, V(0.7, 0.7, 5.0, fs=FS), V(0.5, 0.7, 3.0, fs=FS)])
    nv = np.array([0.2, 0.2, 0.5, 0.5])
    rng = np.random.default_rng(3)
    n = 12_000
    pol = model.simulate(n, seed=rng) + rng.standard_normal((n, 4)) * np.sqrt(nv)
    opts = {"orders": (4, 8), "fudges": (1.0, 3.0), "fine": False}
    hyb = lq.tune.design_hybrid(pol, fs=FS, delay=2, lqg_modes=[1, 0], noise_var=nv, **opts)
    assert hyb.lqg_modes == (0, 1) and hyb.integrator_modes == (2, 3)
    assert lq.controllers.is_decoupled(hyb.controller)
    z = np.exp(2j * np.pi * np.array([0.5, 37.0]) / FS)
    for i, des in zip(hyb.lqg_modes, hyb.designs, strict=True):
        alone = lq.design(pol[:, i], fs=FS, delay=2, noise_var=nv[i], **opts)
        np.testing.assert_allclose(np.asarray(hyb.controller(z))[i, i],
                                   np.ravel(alone.controller(z)), rtol=1e-10)
        assert des.order == alone.order
    exact = lq.residual_variance(hyb.controller, model, LOOP, nv)
    best = lq.best_integrator_gain(model, LOOP, nv, leak=hyb.leak)[2:]
    rest = lq.DisturbanceModel.stack([model.mode(2), model.mode(3)])
    ref = lq.residual_variance(lq.integrator(best, fs=FS, leak=hyb.leak), rest, LOOP, nv[2:])
    np.testing.assert_array_less(exact[2:], 1.02 * ref)
    # the replay's scatter is that of a mean square of the replayed residual E p, whose
    # variance is the residual plus the noise through E (||E||^2 < 2 at these gains): 4 sigma
    # of a sample variance of n frames
    sigma = np.sqrt(2 / n) * (exact[2:] + 2 * nv[2:])
    np.testing.assert_array_less(np.abs(hyb.predicted_variance[2:] - exact[2:]), 4 * sigma)
    # LQG on the vibrating modes beats the integrator on them
    integ = lq.residual_variance(lq.integrator(lq.best_integrator_gain(model, LOOP, nv),
                                               fs=FS), model, LOOP, nv)
    assert np.all(exact[:2] < 0.5 * integ[:2])


def test_design_hybrid_in_parallel_processes_gives_the_same_design():
    # jobs=2 spawns two workers on one BLAS thread each: same choices, same controller to
    # the rounding of the BLAS
    rng = np.random.default_rng(8)
    tt = V(1.5, 0.4, 6.0, fs=FS) + V(37.0, 0.002, 3.0, fs=FS)
    pol = lq.DisturbanceModel.stack([tt, tt]).simulate(6000, seed=rng) \
        + 0.4 * rng.standard_normal((6000, 2))
    opts = {"fs": FS, "noise_var": 0.16, "orders": (4, 8), "fudges": (1.0, 3.0), "fine": False}
    one = lq.tune.design_hybrid(pol, jobs=1, **opts)
    two = lq.tune.design_hybrid(pol, jobs=2, **opts)
    assert [d.order for d in one.designs] == [d.order for d in two.designs]
    assert [d.fudge for d in one.designs] == [d.fudge for d in two.designs]
    z = np.exp(2j * np.pi * np.array([0.5, 37.0, 150.0]) / FS)
    np.testing.assert_allclose(np.asarray(two.controller(z)), np.asarray(one.controller(z)),
                               rtol=1e-8, atol=1e-12)


def test_design_hybrid_bad_input():
    pol = np.random.default_rng(0).standard_normal((2048, 3))
    for bad in ([3], [0, 0], [-1], [[0, 1]]):
        with pytest.raises(lq.LqgDesignError, match="lqg_modes"):
            lq.tune.design_hybrid(pol, fs=FS, lqg_modes=bad, noise_var=1.0)
    for leak in (0.0, 1.5, np.nan):
        with pytest.raises(lq.LqgDesignError, match="leak"):
            lq.tune.design_hybrid(pol, fs=FS, lqg_modes=[], leak=leak, noise_var=1.0)
    # all modes under integrators, stable over the og range
    hyb = lq.tune.design_hybrid(pol, fs=FS, lqg_modes=[], noise_var=1.0, og_range=(0.5, 2.0))
    assert hyb.designs == () and hyb.gains.shape == (3,)
    assert all(m.og_range[1] > 2.0 for m in lq.margins(hyb.controller, LOOP))


@pytest.mark.parametrize("n_modes", [1, 2, 5])
def test_design_hybrid_for_one_to_n_modes(n_modes):
    # issue 16, item 1: the default lqg_modes are the tip-tilt columns the record has, so a
    # one-mode record (1-D) gets its mode under LQG; each LQG block is design() on its column
    tt = V(1.5, 0.4, 6.0, fs=FS) + V(37.0, 0.002, 3.0, fs=FS)
    model = lq.DisturbanceModel.stack([tt] * min(n_modes, 2)
                                      + [V(0.7, 0.7, 5.0, fs=FS)] * (n_modes - 2))
    rng = np.random.default_rng(10 + n_modes)
    n = 4000
    pol = model.simulate(n, seed=rng) + 0.4 * rng.standard_normal((n, n_modes))
    if n_modes == 1:
        pol = pol[:, 0]
    opts = {"fs": FS, "noise_var": 0.16, "orders": (4, 8), "fudges": (1.0, 3.0), "fine": False}
    hyb = lq.tune.design_hybrid(pol, **opts)
    lqg_modes = tuple(range(min(n_modes, 2)))
    assert hyb.lqg_modes == lqg_modes
    assert hyb.integrator_modes == tuple(range(len(lqg_modes), n_modes))
    assert hyb.controller.ninputs == hyb.controller.noutputs == n_modes
    assert hyb.predicted_variance.shape == (n_modes,)
    z = np.exp(2j * np.pi * np.array([0.5, 37.0]) / FS)
    cols = pol.reshape(n, -1)
    for i in lqg_modes:
        alone = lq.design(cols[:, i], **{**opts, "noise_var": 0.16})
        np.testing.assert_allclose(np.asarray(hyb.controller(z)).reshape(n_modes, n_modes, -1)
                                   [i, i], np.ravel(alone.controller(z)), rtol=1e-8)
    exact = lq.residual_variance(hyb.controller, model, LOOP, 0.16)
    assert np.all(np.isfinite(exact))


def test_design_hybrid_repairs_the_record_once():
    # glitches on an LQG mode and on an integrator mode: one warning for the record, and
    # the integrator's replayed gain is the clean record's (the repair replaces 2 of 6000
    # samples by their interpolation; measured gain change 8e-5 relative, against 0.02
    # instead of 0.33 without the repair)
    tt = V(1.5, 0.4, 6.0, fs=FS) + V(37.0, 0.002, 3.0, fs=FS)
    model = lq.DisturbanceModel.stack([tt, tt, V(0.7, 0.7, 5.0, fs=FS)])
    rng = np.random.default_rng(21)
    n = 6000
    clean = model.simulate(n, seed=rng) + 0.4 * rng.standard_normal((n, 3))
    pol = clean.copy()
    pol[1000, 0] = 1e6
    pol[2000, 2] = -1e6
    opts = {"fs": FS, "noise_var": 0.16, "orders": (4, 8), "fudges": (1.0, 3.0), "fine": False}
    ref = lq.tune.design_hybrid(clean, **opts)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        hyb = lq.tune.design_hybrid(pol, **opts)
    (w,) = [w for w in caught if issubclass(w.category, lq.OutlierWarning)]
    assert "2 outlying samples in modes 0, 2" in str(w.message)
    assert "frames 1000, 2000" in str(w.message)
    assert np.array_equal(np.argwhere(hyb.outliers), [[1000, 0], [2000, 2]])
    assert np.flatnonzero(hyb.designs[0].outliers).tolist() == [1000]
    assert not hyb.designs[1].outliers.any() and not ref.outliers.any()
    np.testing.assert_allclose(hyb.gains, ref.gains, rtol=1e-3)
    exact = lq.residual_variance(hyb.controller, model, LOOP, 0.16)
    best = lq.residual_variance(ref.controller, model, LOOP, 0.16)
    # the LQG blocks on the repaired column: the clean record's design to within 1 %
    # (measured 5e-5)
    np.testing.assert_array_less(exact, 1.01 * best)
    # refused like design(): a step names the frame and the mode
    step = clean.copy()
    step[3000:, 2] += 50.0
    with pytest.raises(lq.LqgDesignError, match="pol mode 2 jumps at frame 3000"):
        lq.tune.design_hybrid(step, **opts)
