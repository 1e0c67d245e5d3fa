"""Diagnostics: innovations, k-step prediction error, AIC/BIC, Ljung-Box, order selection."""

import numpy as np
import pytest
from scipy import stats

from lqgdesign import DisturbanceModel, Loop, LqgDesignError, minimum_variance
from lqgdesign.identify import (
    aic,
    ar,
    bic,
    count_params,
    innovations,
    ljung_box,
    prediction_error,
    select_order,
)
from lqgdesign.identify._predictor import burn_in, predictor_form
from lqgdesign.models import InnovationForm

FS = 500.0
N = 20_000
NOISE_VAR = 0.5


@pytest.fixture(scope="module")
def vib():
    """A vibration plus a low-frequency component, measured with white noise."""
    true = DisturbanceModel.vibration(30.0, 0.01, 3.0, fs=FS) + DisturbanceModel.vibration(
        2.0, 0.5, 5.0, fs=FS)
    gen = np.random.default_rng(21)
    y = true.simulate(N, seed=gen) + np.sqrt(NOISE_VAR) * gen.standard_normal((N, 1))
    # the POL model of p = d + w, built two ways: innovation form, and the raw
    # disturbance with the noise as an extra input (D D^T > 0, not innovation form)
    innov = DisturbanceModel.from_innovation(true.innovation_form(NOISE_VAR))
    raw = DisturbanceModel(true.A, np.hstack([true.B, np.zeros((true.n_states, 1))]), true.C,
                           np.hstack([true.D, [[np.sqrt(NOISE_VAR)]]]), FS)
    return true, innov, raw, y


def test_innovations_of_the_true_model(vib):
    true, innov, raw, y = vib
    form = true.innovation_form(NOISE_VAR)
    e = innovations(innov, y)
    e = e[burn_in(predictor_form(innov), N):]
    # sample variance of N white samples: sd sqrt(2/N) ~ 1 %; 4 sd
    np.testing.assert_allclose(np.var(e), form.innovation_cov[0, 0], rtol=4 * np.sqrt(2 / N))
    # both realisations of the same POL model have the same predictor
    np.testing.assert_allclose(innovations(raw, y), innovations(innov, y), atol=1e-6)
    # true innovations are white: the Ljung-Box test does not reject at 0.1 %
    assert ljung_box(e, 20).pvalue[0] > 1e-3


def test_k_step_prediction_error_matches_minimum_variance(vib):
    """The 2-step prediction error variance of p is the delay-2 bound plus the noise."""
    true, innov, raw, y = vib
    pe1 = prediction_error(innov, y, steps=1)
    pe2 = prediction_error(raw, y, steps=2)
    form = true.innovation_form(NOISE_VAR)
    # independent route: the minimum-variance bound of the analysis module, which adds the
    # (delay - 1) = 1 predicted innovation term and subtracts noise_var
    bound2 = minimum_variance(true, Loop(FS, delay=2), NOISE_VAR)[0] + NOISE_VAR
    # sd of a variance estimate from N correlated (MA(1)) errors: < 2 sqrt(2/N) ~ 2 %
    np.testing.assert_allclose(pe1, form.innovation_cov[0, 0], rtol=0.04)
    np.testing.assert_allclose(pe2, bound2, rtol=0.06)
    assert pe2[0] > pe1[0]


@pytest.mark.parametrize("steps", [1, 2, 3])
def test_prediction_error_from_a_start_sample(steps):
    """An AR(1) record ``p_t = a p_{t-1} + e_t``: its ``s``-step predictor is ``a^s p_{t-s}``
    in closed form, so the error averaged from ``start`` on is known sample by sample."""
    a, n, start = 0.9, 4000, 2800
    gen = np.random.default_rng(5)
    e = gen.standard_normal(n)
    p = np.empty(n)
    p[0] = e[0]
    for t in range(1, n):
        p[t] = a * p[t - 1] + e[t]
    p -= p.mean()      # prediction_error removes the mean; the closed form runs on the same
    # innovation form: x+ = a x + a e, p = x + e (x_t = a p_{t-1})
    model = DisturbanceModel.from_innovation(
        InnovationForm(np.array([[a]]), np.array([[1.0]]), np.array([[a]]),
                       np.array([[1.0]]), FS))
    direct = np.mean((p[start:] - a**steps * p[start - steps:n - steps]) ** 2)
    got = prediction_error(model, p, steps=steps, start=start)
    np.testing.assert_allclose(got, [direct], rtol=1e-12)
    # the default: from the end of the burn-in (here steps - 1 + n_states samples)
    assert prediction_error(model, p, steps=steps)[0] != pytest.approx(got[0], rel=1e-9)
    for bad in (steps - 2, n - 1, 2.5):
        with pytest.raises(LqgDesignError, match="start"):
            prediction_error(model, p, steps=steps, start=bad)


def test_ljung_box_null_distribution():
    """Under whiteness Q is chi2(h): mean h, p-values uniform (independent replicates)."""
    gen = np.random.default_rng(22)
    res = gen.standard_normal((400, 300))           # 300 white series of 400 samples
    q, p = ljung_box(res, 10)
    assert q.shape == (300,)
    # mean of 300 chi2(10) values: sd sqrt(20 / 300) ~ 0.26; 4 sd ~ 1 (plus small-N bias)
    assert abs(np.mean(q) - 10) < 1.2
    assert stats.kstest(p, "uniform").pvalue > 1e-3
    # dof correction shifts the p-value the right way
    assert np.all(ljung_box(res[:, :3], 10, n_params=3).pvalue <= p[:3])
    # a correlated series is rejected
    ar1 = np.zeros(400)
    for k in range(1, 400):
        ar1[k] = 0.5 * ar1[k - 1] + res[k, 0]
    assert ljung_box(ar1, 10).pvalue[0] < 1e-6


def test_wrong_model_fails_whiteness(vib):
    _, _, _, y = vib
    wrong = ar(y, 1, fs=FS).model
    e = innovations(wrong, y)
    assert ljung_box(e[100:], 20).pvalue[0] < 1e-6


def test_aic_bic_relation_and_counts(vib):
    _, innov, _, y = vib
    k = count_params(innov)
    assert k == 2 * innov.n_states * 1 + 1
    n_eff = N - burn_in(predictor_form(innov), N)
    diff = aic(innov, y) - bic(innov, y)
    np.testing.assert_allclose(diff, 2 * k - k * np.log(n_eff), rtol=1e-12)
    assert bic(innov, y, n_params=0) == pytest.approx(aic(innov, y, n_params=0), rel=1e-12)


def test_bic_selects_true_ar_order():
    true = DisturbanceModel.ar([1.2, -0.75, 0.2], 1.0, fs=FS)
    y = true.simulate(N, seed=23)
    sel = select_order(y, [1, 2, 3, 4, 5, 6, 8], fs=FS, method="ar", criterion="bic",
                       options={"method": "burg"})
    # BIC is consistent; with N = 20000 and a third coefficient of 0.2 (~28 standard
    # errors) under-fitting is excluded and over-fitting costs log(N) ~ 10 per parameter
    assert sel.best_order == 3
    assert sel.model.n_states == 3
    assert np.argmin(sel.scores) == 2
    np.testing.assert_array_equal(sel.orders, [1, 2, 3, 4, 5, 6, 8])
    assert sel.criterion == "bic"


def test_prediction_criterion_rejects_underfit():
    true = DisturbanceModel.ar([1.2, -0.75, 0.2], 1.0, fs=FS)
    y = true.simulate(N, seed=24)
    sel = select_order(y, [1, 2, 3, 6], fs=FS, method="ar", criterion="prediction")
    assert sel.best_order >= 3
    assert sel.scores[0] > sel.scores[2] and sel.scores[1] > sel.scores[2]


def test_select_order_subspace(vib):
    true, _, _, y = vib
    sel = select_order(y[:8000], [2, 3, 4, 5, 6, 8], fs=FS, method="subspace")
    # true order 4: BIC's log(N) ~ 9 per parameter outweighs the likelihood gain of
    # spurious states (measured: ~+10 to +70 above order 4), under-fitting costs > 900
    assert sel.best_order == true.n_states
    assert sel.scores[0] - sel.scores[2] > 100
    cv = select_order(y[:8000], [2, 4], fs=FS, method="subspace", criterion="prediction")
    assert cv.best_order == 4 and cv.scores[0] > 1.5 * cv.scores[1]


@pytest.mark.parametrize("kwargs, match", [
    ({"orders": []}, "orders"),
    ({"orders": [0, 2]}, "orders"),
    ({"method": "arma"}, "method"),
    ({"criterion": "aic2"}, "criterion"),
    ({"holdout": 1.0}, "holdout"),
    ({"holdout": 0.0}, "holdout"),
])
def test_select_order_bad_arguments(vib, kwargs, match):
    _, _, _, y = vib
    args = {"orders": [1, 2], **kwargs}
    with pytest.raises(LqgDesignError, match=match):
        select_order(y[:2000], args.pop("orders"), fs=FS, **args)


@pytest.mark.parametrize("method", ["ar", "subspace"])
def test_select_order_unknown_option(vib, method):
    """Options go to the identification function: an unknown keyword is a TypeError."""
    _, _, _, y = vib
    with pytest.raises(TypeError, match="no_such_option"):
        select_order(y[:2000], [1, 2], fs=FS, method=method, options={"no_such_option": 1})


def test_bad_arguments(vib):
    _, innov, _, y = vib
    with pytest.raises(LqgDesignError, match="steps"):
        prediction_error(innov, y, steps=0)
    with pytest.raises(LqgDesignError, match="column"):
        innovations(innov, np.column_stack([y, y]))
    with pytest.raises(LqgDesignError, match="model"):
        innovations("not a model", y)
    with pytest.raises(LqgDesignError, match="lags"):
        ljung_box(y[:50], 50)
    with pytest.raises(LqgDesignError, match="n_params"):
        ljung_box(y[:50], 5, n_params=5)
    with pytest.raises(LqgDesignError, match="NaN"):
        prediction_error(innov, np.full(100, np.nan))
    with pytest.raises(LqgDesignError, match="constant"):
        aic(innov, np.ones(100))
    no_noise = DisturbanceModel(innov.A, innov.B, innov.C, np.zeros((1, 1)), FS)
    with pytest.raises(LqgDesignError, match="positive definite"):
        innovations(no_noise, y)
