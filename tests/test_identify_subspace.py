"""Subspace identification: vibration frequencies, prediction error, multi-output, correction."""

import warnings

import numpy as np
import pytest

from lqgdesign import DisturbanceModel, LqgDesignError
from lqgdesign._linalg import spectral_radius
from lqgdesign.identify import (
    IdentificationWarning,
    prediction_error,
    stable_least_squares,
    subspace,
    subspace_singular_values,
)
from lqgdesign.identify._subspace import _lq

FS = 500.0
N = 15_000
NOISE_VAR = 1.0
# (frequency Hz, damping, rms): lightly damped vibrations on a low-frequency plateau
VIBRATIONS = [(20.0, 0.001, 8.0), (60.0, 0.0003, 5.0), (150.0, 0.0002, 3.0)]


def _disturbance(vibrations=VIBRATIONS):
    model = DisturbanceModel.vibration(1.0, 0.7, 20.0, fs=FS)   # low-frequency component
    for f, zeta, rms in vibrations:
        model = model + DisturbanceModel.vibration(f, zeta, rms, fs=FS)
    return model


def _record(model, n, gen, noise_var=NOISE_VAR):
    noise = np.sqrt(noise_var) * gen.standard_normal((n, model.n_modes))
    return model.simulate(n, seed=gen) + noise


def _frequencies(A, fmin=5.0):
    f = np.abs(np.angle(np.linalg.eigvals(A))) * FS / (2 * np.pi)
    return np.sort(f[f > fmin])[::2]                          # one per conjugate pair


@pytest.fixture(scope="module")
def scenario():
    true = _disturbance()
    gen = np.random.default_rng(11)
    return true, _record(true, N, gen) + 5.0, _record(true, N, gen)   # offset: mean removed


@pytest.fixture(scope="module")
def cva_fit(scenario):
    true, y, _ = scenario
    return subspace(y, true.n_states, fs=FS)


def test_vibration_frequencies(scenario, cva_fit):
    true, _, _ = scenario
    model = cva_fit.model
    # Tolerance 0.05 Hz: the asymptotic standard deviation of an AR(2) pole angle is
    # sqrt((1 - r) / N) (Box & Jenkins 1976, ch. 7), i.e. sd(f) ~ sqrt(zeta f0 fs /
    # (2 pi N)) ~ 0.013 Hz for the widest vibration here: 0.05 Hz is ~4 sd (a sweep over
    # 12 other seeds gave a largest error of 0.027 Hz).
    np.testing.assert_allclose(_frequencies(model.A), _frequencies(true.A), rtol=0, atol=0.05)


def test_one_step_prediction_error(scenario, cva_fit):
    true, _, y_val = scenario
    model = cva_fit.model
    form = true.innovation_form(NOISE_VAR)
    true_p = DisturbanceModel.from_innovation(form)
    pe = prediction_error(model, y_val)
    pe_true = prediction_error(true_p, y_val)
    # on the same validation record the optimal predictor's error cancels the sampling
    # noise: the identified predictor is within 2 % of it (it measures ~0.2 % above)
    assert 0.99 < pe[0] / pe_true[0] < 1.02
    # against the true innovation variance: sampling sd sqrt(2/N) ~ 1.2 %; 5 % is > 3 sd
    np.testing.assert_allclose(pe, np.diag(form.innovation_cov), rtol=0.05)
    # the model's own innovation covariance (D D^T) is the in-sample one: also within 5 %
    np.testing.assert_allclose(model.D @ model.D.T, form.innovation_cov, rtol=0.05)
    assert spectral_radius(model.A) < 1
    # the predictor exists and is stable (Kalman gain K = B D^-1)
    K = model.B @ np.linalg.inv(model.D)
    assert spectral_radius(model.A - K @ model.C) < 1


def test_n4sid_weighting(scenario):
    true, y, y_val = scenario
    model = subspace(y, true.n_states, fs=FS, weighting="n4sid").model
    np.testing.assert_allclose(_frequencies(model.A), _frequencies(true.A), rtol=0, atol=0.05)
    pe_true = prediction_error(DisturbanceModel.from_innovation(true.innovation_form(NOISE_VAR)),
                               y_val)
    assert prediction_error(model, y_val)[0] / pe_true[0] < 1.03


def test_singular_values(scenario, cva_fit):
    true, y, _ = scenario
    info = cva_fit
    s = info.singular_values
    assert s.shape == (info.horizon,)
    assert np.all(np.diff(s) <= 1e-12) and s[0] <= 1 + 1e-9 and s[-1] >= 0
    # canonical correlations: a clear gap after the true order
    n = true.n_states
    assert s[n - 1] > 5 * s[n]
    np.testing.assert_allclose(subspace_singular_values(y, info.horizon, fs=FS), s, rtol=1e-10)
    # default horizon stated in the docstring: max(3 ceil(order / m), 30)
    assert info.horizon == 30


def test_multi_output_joint():
    """Tip and tilt sharing vibrations through a mixing matrix, identified jointly."""
    a = _disturbance([(20.0, 0.001, 8.0), (60.0, 0.0003, 5.0)])
    b = _disturbance([(90.0, 0.0005, 4.0)])
    both = DisturbanceModel.stack([a, b])
    mix = np.array([[1.0, 0.4], [0.3, 1.0]])
    true = DisturbanceModel(both.A, both.B, mix @ both.C, mix @ both.D, FS)
    gen = np.random.default_rng(12)
    nv = np.array([1.0, 2.0])
    y = true.simulate(N, seed=gen) + np.sqrt(nv) * gen.standard_normal((N, 2))
    y_val = true.simulate(N, seed=gen) + np.sqrt(nv) * gen.standard_normal((N, 2))
    model = subspace(y, true.n_states, fs=FS).model
    assert model.n_modes == 2 and model.n_states == true.n_states
    np.testing.assert_allclose(_frequencies(model.A), _frequencies(true.A), rtol=0, atol=0.05)
    true_p = DisturbanceModel.from_innovation(true.innovation_form(nv))
    ratio = prediction_error(model, y_val) / prediction_error(true_p, y_val)
    assert np.all(ratio < 1.02), ratio
    # the joint model captures the cross-correlation of the innovations
    cov_true = true.innovation_form(nv).innovation_cov
    cov = model.D @ model.D.T
    corr = cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])
    corr_true = cov_true[0, 1] / np.sqrt(cov_true[0, 0] * cov_true[1, 1])
    assert abs(corr - corr_true) < 0.05       # sd of a sample correlation ~ 1/sqrt(N) ~ 0.008


def test_unstable_raw_estimate_is_corrected():
    """A short noisy record with a small horizon gives an unstable least-squares A."""
    true = _disturbance()
    found = 0
    for seed in range(5):
        y = _record(true, 1000, np.random.default_rng(seed))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            info = subspace(y, true.n_states, fs=FS, horizon=10)
        model = info.model
        c = info.correction
        # a correction is always announced, and only then
        assert c.corrected == any(issubclass(w.category, IdentificationWarning) for w in caught)
        assert spectral_radius(model.A) < 1
        if not c.corrected:
            continue
        found += 1
        assert c.rho_raw == pytest.approx(spectral_radius(info.A_raw), rel=1e-12)
        assert c.rho_raw >= c.max_radius and c.rho <= c.max_radius + 1e-12
        np.testing.assert_allclose(
            c.relative_change,
            np.linalg.norm(model.A - info.A_raw) / np.linalg.norm(info.A_raw), rtol=1e-10)
        assert 0 < c.relative_change < 1
    assert found >= 1


def test_stable_least_squares_beats_shrinking():
    """The convex refit is stable and fits at least as well as radial shrinking."""
    gen = np.random.default_rng(3)
    n = 6
    # true A with a real pole at 1.003 and a pair of modulus 1.001: its least-squares
    # estimate from slightly noisy data is unstable
    blocks = [np.array([[1.003]]), 1.001 * np.array([[np.cos(0.3), np.sin(0.3)],
                                                      [-np.sin(0.3), np.cos(0.3)]]),
              np.diag([0.5, -0.2, 0.8])]
    T = gen.standard_normal((n, n))
    A_true = T @ np.block([[blocks[0], np.zeros((1, 5))],
                           [np.zeros((2, 1)), blocks[1], np.zeros((2, 3))],
                           [np.zeros((3, 3)), blocks[2]]]) @ np.linalg.inv(T)
    X = gen.standard_normal((200, n))
    Y = X @ A_true + 1e-3 * gen.standard_normal((200, n))
    A, c = stable_least_squares(X, Y, max_radius=0.999)
    A_raw = np.linalg.lstsq(X, Y, rcond=None)[0]
    assert c.corrected and c.rho_raw == pytest.approx(spectral_radius(A_raw), rel=1e-10)
    assert spectral_radius(A) <= 0.999 + 1e-12
    # radial shrinking of the unstable modes is feasible: the refit's residual is <= it
    lam, V = np.linalg.eig(A_raw)
    lam_s = np.where(np.abs(lam) >= 0.999, lam * 0.999 / np.abs(lam), lam)
    A_shrunk = np.real(V @ np.diag(lam_s) @ np.linalg.inv(V))
    res_shrunk = np.linalg.norm(X @ A_shrunk - Y) / np.linalg.norm(Y)
    assert c.residual <= res_shrunk * (1 + 1e-6)
    assert c.residual >= c.residual_raw
    # the stable modes are kept
    stable = np.sort_complex(lam[np.abs(lam) < 0.999])
    lam_new = np.linalg.eigvals(A)
    for z in stable:
        assert np.min(np.abs(lam_new - z)) < 1e-8
    # nothing to do for a stable estimate
    A2, c2 = stable_least_squares(X, X @ np.diag([0.5] * n))
    assert not c2.corrected and c2.relative_change == 0.0


@pytest.mark.parametrize("kwargs, match", [
    ({"order": 0}, "order"),
    ({"fs": 0.0}, "fs"),
    ({"weighting": "magic"}, "weighting"),
    ({"horizon": 2}, "horizon"),
    ({"max_radius": 1.5}, "max_radius"),
])
def test_bad_arguments(scenario, kwargs, match):
    _, y, _ = scenario
    args = {"order": 8, "fs": FS, **kwargs}
    with pytest.raises(LqgDesignError, match=match):
        subspace(y[:3000], args.pop("order"), **args)


def test_too_short():
    y = np.random.default_rng(0).standard_normal(200)
    # order 8, one mode: minimum horizon 9 needs 20 * 9 + 2 * 9 - 1 = 197 samples, so
    # 196 fail and the default horizon is reduced to fit 200
    with pytest.raises(LqgDesignError, match="at least 197 samples"):
        subspace(y[:196], 8, fs=FS)
    with warnings.catch_warnings():
        # order 8 on 200 white samples may well need the stability correction: not the point
        warnings.simplefilter("ignore", IdentificationWarning)
        assert subspace(y, 8, fs=FS).horizon == 9


def test_minimum_horizon_two_modes():
    y = np.random.default_rng(1).standard_normal((3000, 2))
    # order 5 from 2 outputs: Gamma_up has (i - 1) 2 rows >= 5 only for i >= 4
    with pytest.raises(LqgDesignError, match=r"horizon must be >= ceil\(.*\) \+ 1 = 4"):
        subspace(y, 5, fs=FS, horizon=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentificationWarning)   # white data: not the point
        assert subspace(y, 5, fs=FS, horizon=4).model.n_states == 5


def test_nan_and_constant():
    y = np.random.default_rng(0).standard_normal((3000, 2))
    y[5, 1] = np.inf
    with pytest.raises(LqgDesignError, match="NaN or infinite"):
        subspace(y, 4, fs=FS)
    with pytest.raises(LqgDesignError, match="constant"):
        subspace(np.ones(3000), 4, fs=FS)
    with pytest.raises(LqgDesignError, match="horizon"):
        subspace_singular_values(np.ones(3000), 0, fs=FS)
    with pytest.raises(LqgDesignError, match="shape"):
        subspace(np.zeros((3000, 2, 1)), 4, fs=FS)


@pytest.mark.parametrize("m", [1, 2])
def test_projection_blocks_are_those_of_the_lq_factorisation(m):
    """The blocks of L the identification uses (all of L_11 and L_21, the first block column
    of L_22) and the future covariance's factor, from the Hankel Gram, against the LQ
    factorisation of the Hankel matrix itself (QR of its transpose)."""
    gen = np.random.default_rng(m)
    y = np.cumsum(gen.standard_normal((3000, m)), axis=0) * 0.05 + gen.standard_normal((3000, m))
    y -= y.mean(axis=0)
    i = 25
    j = y.shape[0] - 2 * i + 1
    H = np.hstack([y[s:s + j] for s in range(2 * i)]) / np.sqrt(j)   # (j, 2 i m)
    R = np.linalg.qr(H, mode="r")
    L_ref = (np.where(np.diag(R) < 0, -1.0, 1.0)[:, None] * R).T
    L, Lf = _lq(y, i)
    im = i * m
    scale = np.max(np.abs(L_ref))
    np.testing.assert_allclose(L[:, :im + m], L_ref[:, :im + m], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(Lf @ Lf.T, L_ref[im:] @ L_ref[im:].T, rtol=0,
                               atol=1e-12 * scale**2)
