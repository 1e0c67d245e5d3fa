"""Diagnostics of identified models on data: innovations, prediction error, AIC/BIC, Ljung-Box.

Every model here is a :class:`~lqgdesign.models.DisturbanceModel` of the measured
(POL) sequence ``p``, as the identification functions return. Its steady-state
Kalman predictor (innovation form)::

    xh_{k+1} = A xh_k + K e_k,    p_k = C xh_k + e_k,    E[e e^T] = Sigma_e

is run on the data from ``xh_0 = 0``; the start-up transient of the predictor is
left out of every statistic (see :func:`burn_in`). As in identification, the mean
of ``pol`` is removed first: the models describe zero-mean fluctuations.

References: H. Akaike, IEEE Trans. Autom. Control 19 (1974) 716 (AIC);
G. Schwarz, Ann. Stat. 6 (1978) 461 (BIC); G. M. Ljung and G. E. P. Box,
Biometrika 65 (1978) 297 (portmanteau test); L. Ljung, *System Identification*,
2nd ed., Prentice Hall 1999, ch. 16 (order selection, cross-validation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import stats

from .. import _validate as v
from .._linalg import spectral_radius
from .._linsim import lsim
from ..errors import LqgDesignError, RiccatiError
from ..models import DisturbanceModel, InnovationForm

#: relative size of the predictor's start-up transient left out of the statistics
_TRANSIENT_TOL = 1e-3
#: largest condition number of ``D`` for which ``K = B D^{-1}`` is read off directly
_MAX_COND_D = 1e10


def _centred(pol, fs, *, min_steps: int = 2, why: str = "",
             name: str = "pol") -> tuple[np.ndarray, float]:
    """Checked, mean-removed copy of ``pol`` as (n_steps, n_modes), and the checked ``fs``.

    Raises LqgDesignError for a non-positive ``fs``, NaN/inf samples, a wrong
    shape, fewer than ``min_steps`` samples (``why`` says where the bound comes
    from) and a constant (zero-variance) mode; the messages call the record ``name``.
    """
    fs = v.positive("fs", fs)
    return v.centred_series(name, pol, min_length=min_steps, why=why), fs


def _check_model(model, n_modes: int, fs: float | None = None) -> DisturbanceModel:
    if not isinstance(model, DisturbanceModel):
        raise LqgDesignError(f"model must be a DisturbanceModel, got {type(model).__name__}")
    if model.n_modes != n_modes:
        raise LqgDesignError(
            f"pol must have one column per model mode ({model.n_modes}), got {n_modes}")
    if fs is not None and abs(model.fs - fs) > 1e-9 * fs:
        raise LqgDesignError(f"fs ({fs:g} Hz) must equal model.fs ({model.fs:g} Hz)")
    return model


def predictor_form(model: DisturbanceModel, name: str = "model") -> InnovationForm:
    """The innovation form (steady-state Kalman predictor) of a model of ``p``.

    A model with square, well-conditioned ``D`` (condition number below 1e10) and
    ``A - B D^{-1} C`` stable (minimum phase; every model built by
    ``DisturbanceModel.from_innovation``, ``B = K L``, ``D = L``) is its own
    innovation form: ``K = B D^{-1}``, ``Sigma_e = D D^T`` (the Riccati solution
    is ``P = 0``), read off without solving anything. Any other model goes through
    the Riccati equation of ``model.innovation_form(0)``, which needs ``D D^T > 0``
    (a model of the measured sequence includes its white measurement noise).
    ``name`` is the argument named in error messages.
    """
    A, B, C, D = model.A, model.B, model.C, model.D
    if D.shape[0] == D.shape[1] and np.linalg.cond(D) < _MAX_COND_D:
        K = np.linalg.solve(D.T, B.T).T
        if spectral_radius(A - K @ C) < 1.0:
            cov = D @ D.T
            return InnovationForm(A, C, K, (cov + cov.T) / 2, model.fs)
    if np.min(np.linalg.eigvalsh(D @ D.T)) <= 0:
        raise LqgDesignError(
            f"{name}.D D^T must be positive definite: the model must describe the measured "
            "sequence p (disturbance plus white measurement noise)")
    try:
        return model.innovation_form(0.0)
    except RiccatiError as exc:
        raise LqgDesignError(f"{name} has no innovation form: {exc}") from exc


def burn_in(form: InnovationForm, n_steps: int) -> int:
    """Samples left out at the start: the predictor transient decays to ``1e-3`` of its start.

    ``ceil(log(1e-3) / log(rho))`` with ``rho`` the spectral radius of ``A - K C``,
    capped at a quarter of the record.
    """
    rho = spectral_radius(form.A - form.K @ form.C)
    k = 0 if rho < 1e-12 else math.ceil(math.log(_TRANSIENT_TOL) / math.log(rho))
    return int(min(k, n_steps // 4))


def _innovations(form: InnovationForm, y: np.ndarray) -> np.ndarray:
    A, C, K = form.A, form.C, form.K
    return lsim(A - K @ C, K, -C, np.eye(C.shape[0]), y)


def innovations(model: DisturbanceModel, pol) -> np.ndarray:
    """Innovation sequence ``e_k = p_k - C xh_k`` of the model's predictor on ``pol``.

    Parameters
    ----------
    model : DisturbanceModel of the measured sequence (as identification returns).
    pol : (n_steps,) or (n_steps, n_modes) measured sequence; its mean is removed.

    Returns
    -------
    (n_steps, n_modes) array, including the start-up transient (``xh_0 = 0``).
    """
    y = v.series("pol", pol)
    model = _check_model(model, y.shape[1])
    y, _ = _centred(y, model.fs)
    return _innovations(predictor_form(model), y)


def prediction_error(model: DisturbanceModel, pol, steps: int = 1) -> np.ndarray:
    """Variance of the ``steps``-ahead prediction error of the model's predictor on ``pol``.

    The prediction of ``p_{k+s-1}`` from ``p_0 .. p_{k-1}`` is ``C A^{s-1} xh_k``;
    the error variance is averaged over the record after the predictor's burn-in
    (:func:`burn_in`). For ``steps = 1`` it is the innovation variance on the data.

    Returns
    -------
    (n_modes,) array.
    """
    steps = v.integer("steps", steps, minimum=1)
    y = v.series("pol", pol)
    model = _check_model(model, y.shape[1])
    y, _ = _centred(y, model.fs, min_steps=steps + 8,
                    why=f"steps + 8 for steps = {steps}")
    form = predictor_form(model)
    A, C, K = form.A, form.C, form.K
    H = C @ np.linalg.matrix_power(A, steps - 1)
    pred = lsim(A - K @ C, K, H, np.zeros((C.shape[0],) * 2), y)   # pred[k] = p^_{k+s-1}
    err = y[steps - 1:] - pred[:y.shape[0] - steps + 1]
    skip = burn_in(form, err.shape[0])
    return np.mean(err[skip:] ** 2, axis=0)


def count_params(model: DisturbanceModel) -> int:
    """Free parameters of a general innovation-form model: ``2 n m + m (m + 1) / 2``.

    ``A, C, K`` carry ``n^2 + 2 n m`` numbers of which ``n^2`` are fixed by the
    choice of state basis (Ljung 1999, ch. 4), and ``Sigma_e`` has
    ``m (m + 1) / 2``. Pass ``n_params`` explicitly for structured models (an AR
    of order p per mode has ``p + 1`` per mode).
    """
    n, m = model.order, model.n_modes
    return 2 * n * m + m * (m + 1) // 2


def _loglik(model, pol) -> tuple[float, int]:
    y = v.series("pol", pol)
    model = _check_model(model, y.shape[1])
    y, _ = _centred(y, model.fs, min_steps=16)
    form = predictor_form(model)
    e = _innovations(form, y)
    e = e[burn_in(form, e.shape[0]):]
    n_eff, m = e.shape
    cov = e.T @ e / n_eff
    sign, logdet = np.linalg.slogdet(cov)
    if sign <= 0:
        raise LqgDesignError("the model's innovations on pol have a singular covariance")
    return -0.5 * n_eff * (m * math.log(2 * math.pi) + logdet + m), n_eff


def aic(model: DisturbanceModel, pol, n_params: int | None = None) -> float:
    """Akaike information criterion ``-2 log L + 2 k`` of the model on ``pol``.

    ``log L = -(N / 2) (m log 2 pi + log det Sigma^ + m)`` is the Gaussian
    log-likelihood of the innovations with their sample covariance ``Sigma^``
    (``N`` samples after burn-in); ``k`` is ``n_params`` (default
    :func:`count_params`).
    """
    ll, _ = _loglik(model, pol)
    k = count_params(model) if n_params is None else v.integer("n_params", n_params, minimum=0)
    return -2.0 * ll + 2.0 * k


def bic(model: DisturbanceModel, pol, n_params: int | None = None) -> float:
    """Bayesian (Schwarz) information criterion ``-2 log L + k log N`` (see :func:`aic`)."""
    ll, n_eff = _loglik(model, pol)
    k = count_params(model) if n_params is None else v.integer("n_params", n_params, minimum=0)
    return -2.0 * ll + k * math.log(n_eff)


class LjungBox(NamedTuple):
    """Ljung-Box portmanteau statistic and p-value per column (unpacks as a pair)."""

    statistic: np.ndarray
    pvalue: np.ndarray


def ljung_box(residuals, lags: int, n_params: int = 0) -> LjungBox:
    """Ljung-Box test of whiteness of each column of ``residuals``.

    ``Q = N (N + 2) sum_{k=1}^{h} r_k^2 / (N - k)`` with ``r_k`` the sample
    autocorrelation at lag ``k`` (mean removed) and ``h = lags``; under the null
    of white residuals ``Q`` is chi-square with ``h - n_params`` degrees of
    freedom (Ljung & Box 1978). Small p-values reject whiteness.

    Parameters
    ----------
    residuals : (n_steps,) or (n_steps, n_cols), e.g. :func:`innovations` after burn-in.
    lags : int, 1 <= lags < n_steps.
    n_params : int >= 0 and < lags, fitted parameters to subtract from the degrees of freedom.
    """
    r = v.series("residuals", residuals, min_length=3)
    N = r.shape[0]
    lags = v.integer("lags", lags, minimum=1)
    if lags >= N:
        raise LqgDesignError(f"lags must be in [1, n_steps - 1] = [1, {N - 1}], got {lags}")
    n_params = v.integer("n_params", n_params, minimum=0)
    if n_params >= lags:
        raise LqgDesignError(f"n_params must be in [0, lags - 1] = [0, {lags - 1}], got {n_params}")
    r = r - r.mean(axis=0)
    denom = np.sum(r**2, axis=0)
    if np.any(denom == 0):
        raise LqgDesignError("residuals must vary (variance > 0) in every column")
    acf = np.array([np.sum(r[k:] * r[:N - k], axis=0) for k in range(1, lags + 1)]) / denom
    k = np.arange(1, lags + 1)[:, None]
    q = N * (N + 2) * np.sum(acf**2 / (N - k), axis=0)
    return LjungBox(q, stats.chi2.sf(q, lags - n_params))


@dataclass(frozen=True, eq=False)
class OrderSelection:
    """Result of :func:`select_order`.

    Attributes
    ----------
    orders : (n_candidates,) candidate orders, as given.
    scores : (n_candidates,) score of each (lower is better).
    best_order : the order with the lowest score.
    criterion : ``"bic"`` or ``"prediction"``.
    model : the model of ``best_order`` fitted on the whole record.
    """

    orders: np.ndarray
    scores: np.ndarray
    best_order: int
    criterion: str
    model: DisturbanceModel


def select_order(pol, fs, orders, method: str = "subspace", criterion: str = "bic",
                 holdout: float = 0.3, **kwargs) -> OrderSelection:
    """Choose a model order among ``orders`` by BIC or by held-out one-step prediction error.

    ``criterion="bic"`` fits each candidate on the whole record and scores it by
    :func:`bic` (parameter count: ``order + 1`` per mode for a per-mode AR,
    ``order m^2 + m (m + 1) / 2`` for a joint AR, :func:`count_params` for subspace).
    ``criterion="prediction"`` fits on the first ``1 - holdout`` of the record and
    scores by the one-step prediction error variance on the rest, relative to
    the variance of each mode and averaged over modes (cross-validation, Ljung
    1999, ch. 16).

    Parameters
    ----------
    pol, fs : as for the identification functions.
    orders : non-empty sequence of integers >= 1.
    method : ``"subspace"`` (:func:`~lqgdesign.identify.subspace`) or ``"ar"``
        (:func:`~lqgdesign.identify.ar`).
    criterion : ``"bic"`` or ``"prediction"``.
    holdout : fraction in (0, 1) of the record kept for validation (``"prediction"``).
    **kwargs : passed to the identification function (e.g. ``method="burg"`` for AR
        is ``ar_method="burg"`` here, ``weighting=``, ``horizon=``, ``joint=``).
    """
    from .ar import ar
    from .subspace import subspace

    y, fs = _centred(pol, fs)
    cand = np.atleast_1d(np.asarray(orders))
    if cand.ndim != 1 or cand.size == 0 or cand.dtype.kind not in "iu":
        raise LqgDesignError(
            f"orders must be a non-empty sequence of integers >= 1, got {orders!r}")
    cand = np.array([v.integer("orders", int(o), minimum=1) for o in cand])
    if method not in ("subspace", "ar"):
        raise LqgDesignError(f"method must be 'subspace' or 'ar', got {method!r}")
    if criterion not in ("bic", "prediction"):
        raise LqgDesignError(f"criterion must be 'bic' or 'prediction', got {criterion!r}")
    holdout = v.positive("holdout", holdout)
    if holdout >= 1:
        raise LqgDesignError(f"holdout must be in (0, 1), got {holdout!r}")
    m = y.shape[1]
    kw = dict(kwargs)
    if method == "ar" and "ar_method" in kw:
        kw["method"] = kw.pop("ar_method")

    def fit(data, order):
        if method == "ar":
            return ar(data, int(order), fs, **kw)
        return subspace(data, int(order), fs, **kw)

    def count(model, order):
        if method == "subspace":
            return count_params(model)
        if kw.get("joint", False):
            return int(order) * m * m + m * (m + 1) // 2
        return (int(order) + 1) * m

    scores = np.empty(cand.size)
    if criterion == "bic":
        for i, o in enumerate(cand):
            mod = fit(y, o)
            scores[i] = bic(mod, y, n_params=count(mod, o))
    else:
        n_fit = int(round((1 - holdout) * y.shape[0]))
        train, test = y[:n_fit], y[n_fit:]
        var = np.var(test, axis=0)
        for i, o in enumerate(cand):
            scores[i] = float(np.mean(prediction_error(fit(train, o), test) / var))
    best = int(cand[int(np.argmin(scores))])
    return OrderSelection(cand, scores, best, criterion, fit(y, best))
