"""Tests of the warm-started re-design, ``lqgdesign.design(..., previous=...)``."""

import dataclasses

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.errors import LqgDesignError
from lqgdesign.tune import design
from lqgdesign.tune._design import (
    WARM_FUDGE_SPAN,
    WARM_HORIZON_FACTOR,
    WARM_MAX_STEPS,
    WARM_SE_BATCHES,
    _neighbour_orders,
    _Search,
    previous_from_header,
)

FS = 500.0
N = 4096
NOISE = 0.5
# a reduced full search keeps the file fast; benchmarks/bench_warm.py runs the default
ORDERS = (2, 4, 6, 8, 12)


@pytest.fixture(scope="module")
def case():
    """A plateau plus two lines; the previous design is the full search on another record."""
    true = (lq.DisturbanceModel.vibration(0.5, 0.8, 5.0, fs=FS)
            + lq.DisturbanceModel.vibration(23.0, 0.01, 3.0, fs=FS)
            + lq.DisturbanceModel.vibration(71.0, 0.005, 1.5, fs=FS))
    records = []
    for seed in (11, 12):
        gen = np.random.default_rng(seed)
        records.append(true.simulate(N, seed=gen)[:, 0]
                       + np.sqrt(NOISE) * gen.standard_normal(N))
    prev = design(records[0], fs=FS, delay=2, orders=ORDERS)
    full = design(records[1], fs=FS, delay=2, orders=ORDERS)
    messages = []
    warm = design(records[1], fs=FS, delay=2, previous=prev, progress=messages.append)
    return true, records, prev, full, warm, messages


def test_warm_start_matches_the_full_search(case):
    true, _, _, full, warm, _ = case
    loop = lq.Loop(FS, 2)
    v_full = lq.residual_variance(full.controller, true, loop, NOISE)[0]
    v_warm = lq.residual_variance(warm.controller, true, loop, NOISE)[0]
    # the target: the warm start's true residual within 2 % of the full search's
    assert v_warm <= 1.02 * v_full
    # and both near the minimum-variance bound of the true model (an independent yardstick;
    # 4096 samples of a 71 Hz line of damping 0.005 leave a few per cent of estimation loss)
    bound = lq.minimum_variance(true, loop, NOISE)[0]
    assert v_warm / bound < 1.1


def test_warm_start_evaluates_few_candidates(case):
    _, _, prev, full, warm, messages = case
    c = warm.candidates
    assert set(c["stage"]) == {"warm"}
    # the walk screens three orders around the previous one, at most WARM_MAX_STEPS more
    # and one longer horizon by their held-out prediction error (rows without a fudge);
    # one model is denoised and scored, at the fudge's parabola (two sides and its vertex)
    screened = c[np.isnan(c["fudge"])]
    scored = c[~np.isnan(c["fudge"])]
    assert len(set(screened["order"])) <= 3 + WARM_MAX_STEPS
    assert prev.order in set(screened["order"])
    assert screened.size <= 3 + WARM_MAX_STEPS + 1
    assert np.all(np.isnan(screened["score"])) and np.all(np.isfinite(screened["prediction_error"]))
    assert {(int(o), int(h)) for o, h in zip(scored["order"], scored["horizon"], strict=True)} \
        == {(warm.order, warm.horizon)}
    assert scored.size <= 4
    assert c.size * 5 < full.candidates.size
    # every model at the previous horizon but the one longer horizon tried
    longer = screened[screened["horizon"] != prev.horizon]
    assert longer.size <= 1
    assert np.all(longer["horizon"] == round(prev.horizon * WARM_HORIZON_FACTOR))
    assert any(m.startswith("warm:") for m in messages)
    assert not any("falling back" in m for m in messages)


def test_warm_screen_is_the_held_out_prediction_error(case):
    """The screen of the chosen model, recomputed by the public prediction_error on the
    record (the training part warms the predictor up), and the chosen model near the best
    screened one."""
    _, records, _, _, warm, _ = case
    c = warm.candidates
    screened = c[np.isnan(c["fudge"])]
    start = N - int(round(0.3 * N))
    mine = screened[(screened["order"] == warm.order) & (screened["horizon"] == warm.horizon)]
    again = lq.identify.prediction_error(warm.pol_model, records[1], steps=2, start=start)
    np.testing.assert_allclose(mine["prediction_error"], [np.sum(again)], rtol=1e-10)
    # the preferred order is the lowest within one standard error of the lowest screen (a
    # fraction of a per cent on 1200 held-out frames), so never above the lowest screen's
    low = screened[np.argmin(screened["prediction_error"])]
    assert mine["prediction_error"][0] <= 1.02 * low["prediction_error"]
    assert warm.order <= low["order"] or warm.horizon != low["horizon"]
    # the scored rows carry their model's screen
    scored = c[~np.isnan(c["fudge"])]
    np.testing.assert_array_equal(scored["prediction_error"], mine["prediction_error"][0])


def test_warm_fudge_is_the_minimum_of_a_fine_scan(case):
    _, records, prev, _, warm, _ = case
    # the held-out score of the warm start's model on a fine grid of the span it searches,
    # computed here by the replay itself (not by the search's parabola)
    loop = lq.Loop(FS, 2)
    data = records[1] - records[1].mean()
    start = N - int(round(0.3 * N))
    fudges = prev.fudge * 10.0 ** np.linspace(-WARM_FUDGE_SPAN, WARM_FUDGE_SPAN, 61)

    def score(f):
        ctrl = lq.lqg(warm.model, loop, warm.filter_noise_var, fudge=f)
        return float(np.sum(lq.analysis.replay_variance(ctrl, data, loop, warm.noise_var,
                                                        start=start)))

    scan = [score(f) for f in fudges]
    assert score(warm.fudge) == pytest.approx(float(np.sum(warm.predicted_variance)), rel=1e-9)
    # a parabola through points 0.15 decade apart lands within a few hundredths of a decade
    # of a smooth minimum, where the score is flat to a few 1e-4 (the grid itself is 0.01
    # decade fine)
    assert score(warm.fudge) <= min(scan) * (1 + 1e-3)


@pytest.mark.parametrize("order", [3, 40])
def test_warm_walk_skips_the_upper_neighbour_when_the_lower_one_is_preferred(case, order):
    _, records, prev, _, _, _ = case
    des = design(records[1], fs=FS, delay=2,
                 previous={"order": order, "horizon": prev.horizon, "fudge": prev.fudge})
    c = des.candidates
    at_prev = c[np.isnan(c["fudge"]) & (c["horizon"] == prev.horizon)]
    lower, _, upper = _neighbour_orders(order)
    screen = {int(o): float(s)
              for o, s in zip(at_prev["order"], at_prev["prediction_error"], strict=True)}
    if upper not in screen:
        # the walk went down: the lower neighbour was preferred, not worse than the previous
        # order by more than a standard error (far below 5 % on 1200 held-out frames)
        assert screen[lower] < 1.05 * screen[order] and des.order <= lower
    else:
        assert screen[lower] > screen[order]
    # both branches taken: an order far above the plateau and two lines' needs (a few
    # states each) walks down, one far below them up
    assert (upper not in screen) == (order == 40)


def test_preferred_is_the_lowest_order_within_one_standard_error():
    """The warm walk's rule on made-up screens: per-frame squared errors of three orders."""
    gen = np.random.default_rng(3)
    n_val = 2000
    base = gen.chisquare(1, n_val)
    wobble = gen.standard_normal(n_val)
    wobble -= wobble.mean()               # no effect on the mean, much on its scatter
    search = _Search(np.zeros((4000, 1)), 2000, FS, lq.Loop(FS, 2), np.ones(1), "subspace",
                     lambda msg: None)

    def put(key, errors):
        search.screens[key], search.errors[key] = float(np.mean(errors)), errors

    put((8, 30), base + 0.02 * wobble)
    put((10, 30), base)
    put((12, 30), base - 0.05)
    d = search.errors[(8, 30)] - search.errors[(12, 30)]
    means = d.reshape(WARM_SE_BATCHES, -1).mean(axis=1)
    se = np.std(means, ddof=1) / np.sqrt(WARM_SE_BATCHES)
    assert search.screen_error((8, 30), (12, 30)) == pytest.approx(se, rel=1e-12)
    assert 1e-4 < se < 1e-3                       # 0.02 / sqrt(2000), about
    keys = [(8, 30), (10, 30), (12, 30)]
    # order 12 is lower by 0.05, a hundred standard errors: preferred
    assert search.preferred(keys) == (12, 30)
    # lower by 1e-5 only: order 8 is within one standard error of it and preferred; order
    # 10 differs from it by a constant (a zero standard error): not within
    put((12, 30), base - 1e-5)
    assert search.preferred(keys) == (8, 30)
    search.screens[(8, 30)] = np.inf
    assert search.preferred(keys) == (12, 30)
    assert search.preferred([(8, 30)]) is None


def test_previous_as_a_mapping_gives_the_same_design(case):
    _, records, prev, _, warm, _ = case
    header = {"order": float(prev.order), "horizon": prev.horizon, "fudge": prev.fudge}
    again = design(records[1], fs=FS, delay=2, previous=header)
    # no randomness and the same neighbourhood: the same candidates and controller
    assert again.order == warm.order and again.fudge == warm.fudge
    np.testing.assert_array_equal(again.candidates["score"], warm.candidates["score"])
    np.testing.assert_array_equal(again.controller.A, warm.controller.A)


def test_previous_without_horizon_uses_the_default(case):
    _, records, prev, _, _, _ = case
    des = design(records[1], fs=FS, delay=2, previous={"order": prev.order, "fudge": 1.0})
    assert set(des.candidates["stage"]) == {"warm"}
    # lq.identify.default_horizon at every order tried (30 at these small orders), but the
    # one longer horizon tried at the best of them
    n_train = N - int(round(0.3 * N))
    c = des.candidates[np.isnan(des.candidates["fudge"])]
    default = np.array([lq.identify.default_horizon(int(o), 1, n_train) for o in c["order"]])
    other = c["horizon"] != default
    assert np.sum(other) <= 1
    assert np.all(c["horizon"][other] == np.round(default[other] * WARM_HORIZON_FACTOR))


def test_warm_start_falls_back_to_the_full_search(case):
    _, records, _, _, _, _ = case
    messages = []
    # no model of 3000 states can be fitted to 2867 training samples
    des = design(records[1], fs=FS, delay=2, orders=(2, 4), fine=False,
                 previous={"order": 3000, "horizon": 0, "fudge": 1.0},
                 progress=messages.append)
    assert any("falling back to the full search" in m for m in messages)
    assert "coarse" in set(des.candidates["stage"])
    assert des.order in (2, 4)


def test_warm_start_ar(case):
    _, records, _, _, _, _ = case
    des = design(records[1], fs=FS, delay=2, method="ar",
                 previous={"order": 6, "horizon": 123, "fudge": 1.0})
    assert set(des.candidates["stage"]) == {"warm"}
    assert np.all(des.candidates["horizon"] == 0)        # AR has no horizon
    # 6 and its neighbours a factor 1.25 away: 6 / 1.25 = 4.8 -> 5, 6 x 1.25 = 7.5 -> 8
    assert set(des.candidates["order"]) >= {5, 6, 8}


@pytest.mark.parametrize("previous, match", [
    ({"order": 0, "horizon": 30, "fudge": 1.0}, "previous order must be an integer >= 1"),
    ({"order": 2.5, "horizon": 30, "fudge": 1.0}, "previous order must be an integer"),
    ({"order": 8, "horizon": -1, "fudge": 1.0}, "previous horizon must be an integer >= 0"),
    ({"order": 8, "horizon": 30, "fudge": 0.0}, r"previous fudge must be finite and > 0"),
    ({"order": 8, "horizon": 30, "fudge": -2.0}, r"previous fudge must be finite and > 0"),
    ({"order": 8, "horizon": 30, "fudge": np.nan}, r"previous fudge must be finite and > 0"),
    ({"order": 8, "horizon": 30}, r"missing \['fudge'\]"),
    ({"order": 8, "fudge": 1.0, "gain": 0.5}, r"unknown \['gain'\]"),
    ([8, 30, 1.0], "previous must be None, a Design or a mapping"),
    ("ORDER1", "previous must be None, a Design or a mapping"),
])
def test_rejects_bad_previous(case, previous, match):
    _, records, _, _, _, _ = case
    with pytest.raises(LqgDesignError, match=match):
        design(records[1], fs=FS, delay=2, previous=previous)


def test_rejects_a_design_of_another_method_or_number_of_modes(case):
    _, records, prev, _, _, _ = case
    with pytest.raises(LqgDesignError, match="method asked .method='ar'.*'subspace' design"):
        design(records[1], fs=FS, delay=2, method="ar", previous=prev)
    two = dataclasses.replace(prev, noise_var=np.full(2, NOISE))
    with pytest.raises(LqgDesignError, match=r"design of 1 mode\(s\).*got a design of 2"):
        design(records[1], fs=FS, delay=2, previous=two)


def test_previous_from_a_controller_file(case, tmp_path):
    _, records, prev, _, warm, _ = case
    path = tmp_path / "ctrl.npz"
    lq.controllers.save(prev.controller, path, design=prev)
    header = lq.controllers.load(path).header
    got = previous_from_header(header, 0)
    # the file keeps the provenance to 15 significant digits
    assert got["order"] == prev.order and got["horizon"] == prev.horizon
    assert got["fudge"] == pytest.approx(prev.fudge, rel=1e-14)
    des = design(records[1], fs=FS, delay=2, previous=got)
    assert des.order == warm.order and des.fudge == pytest.approx(warm.fudge, rel=1e-6)


@pytest.mark.parametrize("header, mode, match", [
    ({"NMODES": 1, "KIND1": "LQG", "ORDER1": 8, "HORIZ1": 30, "FUDGE1": 1.0}, 1,
     r"mode must be in \[0, 0\]"),
    ({"NMODES": 1, "KIND1": "integrator", "GAIN1": 0.4, "LEAK1": 1.0}, 0, "not an LQG"),
    ({"NMODES": 1, "KIND1": "LQG"}, 0, "ORDER1 and FUDGE1"),
    ({"ORDER1": 8}, -1, "mode must be an integer >= 0"),
    ([("ORDER1", 8)], 0, "header must be a controller file's header"),
])
def test_previous_from_header_refuses(header, mode, match):
    with pytest.raises(LqgDesignError, match=match):
        previous_from_header(header, mode)


def test_previous_order_too_large_for_the_record_walks_down(case):
    """A previous order the record cannot hold (its horizon is clipped below the order):
    that model is not built, its lower neighbour is, and the walk goes on from there."""
    _, records, _, _, _, _ = case
    short = records[1][:1280]
    messages = []
    des = design(short, fs=FS, delay=2, previous={"order": 48, "horizon": 46, "fudge": 1.0},
                 progress=messages.append)
    c = des.candidates
    screened = c[np.isnan(c["fudge"])]
    assert np.isinf(screened["prediction_error"][screened["order"] == 48]).all()
    assert des.order < 48 and set(c["stage"]) == {"warm"}
    assert not any("falling back" in m for m in messages)
