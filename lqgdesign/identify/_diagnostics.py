"""Diagnostics of identified models on data: innovations, prediction error, AIC/BIC, Ljung-Box.

Every model here is a :class:`~lqgdesign.models.DisturbanceModel` of the measured
(POL) sequence ``p``, as the identification functions return. Its steady-state
Kalman predictor (innovation form)::

    xh_{k+1} = A xh_k + K e_k,    p_k = C xh_k + e_k,    E[e e^T] = Sigma_e

is run on the data from ``xh_0 = 0``; the start-up transient of the predictor is
left out of every statistic (the burn-in rule of :mod:`lqgdesign.identify._predictor`,
shared by every stage of identification). As in identification, the mean
of ``pol`` is removed first: the models describe zero-mean fluctuations.

References: H. Akaike, IEEE Trans. Autom. Control 19 (1974) 716 (AIC);
G. Schwarz, Ann. Stat. 6 (1978) 461 (BIC); G. M. Ljung and G. E. P. Box,
Biometrika 65 (1978) 297 (portmanteau test).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import stats

from .. import _validate as v
from .._linsim import lsim
from ..errors import LqgDesignError
from ..models import DisturbanceModel
from ._predictor import _centred, _check_model, _innovations, burn_in, predictor_form

__all__ = ["LjungBox", "aic", "bic", "count_params", "innovations", "ljung_box",
           "prediction_error"]


def innovations(model: DisturbanceModel, pol) -> np.ndarray:
    """Innovation sequence ``e_k = p_k - C xh_k`` of the model's predictor on ``pol``.

    Parameters
    ----------
    model : DisturbanceModel
        Model of the measured sequence (as identification returns).
    pol : (n_steps,) or (n_steps, n_modes) array
        The measured sequence; its mean is removed.

    Returns
    -------
    (n_steps, n_modes) array, including the start-up transient (``xh_0 = 0``).
    """
    y = v.series("pol", pol)
    model = _check_model(model, y.shape[1])
    y, _ = _centred(y, model.fs)
    return _innovations(predictor_form(model), y)


def prediction_error(model: DisturbanceModel, pol, *, steps: int = 1,
                     start: int | None = None) -> np.ndarray:
    """Variance of the ``steps``-ahead prediction error of the model's predictor on ``pol``.

    The prediction of ``p_{k+s-1}`` from ``p_0 .. p_{k-1}`` is ``C A^{s-1} xh_k``;
    the error variance is averaged over the record after the predictor's burn-in
    (the identification stage's burn-in rule), or from sample ``start`` on. For
    ``steps = 1`` it is the innovation variance on the data.

    Parameters
    ----------
    model : DisturbanceModel
        Model of the measured sequence (as identification returns).
    pol : (n_steps,) or (n_steps, n_modes) array
        The measured sequence; its mean is removed.
    steps : int
        Prediction horizon ``s`` (>= 1).
    start : int, optional
        First sample whose prediction error is averaged, in ``[steps - 1, n_steps - 2]``:
        the predictor runs from ``xh_0 = 0`` over the whole record, so the samples before
        ``start`` (for instance the training part of a record) warm it up. Default: the
        end of the burn-in.

    Returns
    -------
    (n_modes,) array.
    """
    steps = v.integer("steps", steps, minimum=1)
    y = v.series("pol", pol)
    model = _check_model(model, y.shape[1])
    y, _ = _centred(y, model.fs, min_steps=steps + 8,
                    why=f"steps + 8 for steps = {steps}")
    if start is not None:
        start = v.integer("start", start, minimum=0)
        if not steps - 1 <= start <= y.shape[0] - 2:
            raise LqgDesignError(f"start must be in [steps - 1, n_steps - 2] = "
                                 f"[{steps - 1}, {y.shape[0] - 2}], got {start}")
    form = predictor_form(model)
    err = prediction_errors(form.A, form.C, form.K, y, steps)
    skip = burn_in(form, err.shape[0]) if start is None else start - steps + 1
    return np.mean(err[skip:] ** 2, axis=0)


def prediction_errors(A, C, K, y, steps) -> np.ndarray:
    """The ``steps``-ahead prediction errors of the predictor ``(A, C, K)`` on the centred
    ``y``, shape (n_steps - steps + 1, n_modes): row ``k`` is ``y_{k+s-1} - C A^{s-1} xh_k``
    (``xh_0 = 0``)."""
    H = C @ np.linalg.matrix_power(A, steps - 1)
    pred = lsim(A - K @ C, K, H, np.zeros((C.shape[0],) * 2), y)   # pred[k] = p^_{k+s-1}
    return y[steps - 1:] - pred[:y.shape[0] - steps + 1]


def count_params(model: DisturbanceModel) -> int:
    """Free parameters of a general innovation-form model: ``2 n m + m (m + 1) / 2``.

    ``A, C, K`` carry ``n^2 + 2 n m`` numbers of which ``n^2`` are fixed by the
    choice of state basis (Ljung 1999, ch. 4), and ``Sigma_e`` has
    ``m (m + 1) / 2``. Pass ``n_params`` explicitly for structured models (an AR
    of order p per mode has ``p + 1`` per mode).

    Parameters
    ----------
    model : DisturbanceModel
        The model.
    """
    n, m = model.n_states, model.n_modes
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


def aic(model: DisturbanceModel, pol, *, n_params: int | None = None) -> float:
    """Akaike information criterion ``-2 log L + 2 k`` of the model on ``pol``.

    ``log L = -(N / 2) (m log 2 pi + log det Sigma^ + m)`` is the Gaussian
    log-likelihood of the innovations with their sample covariance ``Sigma^``
    (``N`` samples after burn-in); ``k`` is ``n_params`` (default
    :func:`count_params`).

    Parameters
    ----------
    model : DisturbanceModel
        Model of the measured sequence (as identification returns).
    pol : (n_steps,) or (n_steps, n_modes) array
        The measured sequence; its mean is removed.
    n_params : int, optional
        Number of free parameters ``k`` (>= 0; default :func:`count_params`).
    """
    ll, _ = _loglik(model, pol)
    k = count_params(model) if n_params is None else v.integer("n_params", n_params, minimum=0)
    return -2.0 * ll + 2.0 * k


def bic(model: DisturbanceModel, pol, *, n_params: int | None = None) -> float:
    """Bayesian (Schwarz) information criterion ``-2 log L + k log N`` (see :func:`aic`).

    Parameters
    ----------
    model : DisturbanceModel
        Model of the measured sequence (as identification returns).
    pol : (n_steps,) or (n_steps, n_modes) array
        The measured sequence; its mean is removed.
    n_params : int, optional
        Number of free parameters ``k`` (>= 0; default :func:`count_params`).
    """
    ll, n_eff = _loglik(model, pol)
    k = count_params(model) if n_params is None else v.integer("n_params", n_params, minimum=0)
    return -2.0 * ll + k * math.log(n_eff)


class LjungBox(NamedTuple):
    """Ljung-Box portmanteau statistic and p-value per column (unpacks as a pair).

    Attributes
    ----------
    statistic : (n_cols,) array
        The statistic ``Q`` of each column.
    pvalue : (n_cols,) array
        Its chi-square tail probability.
    """

    statistic: np.ndarray
    pvalue: np.ndarray


def ljung_box(residuals, lags: int, *, n_params: int = 0) -> LjungBox:
    """Ljung-Box test of whiteness of each column of ``residuals``.

    ``Q = N (N + 2) sum_{k=1}^{h} r_k^2 / (N - k)`` with ``r_k`` the sample
    autocorrelation at lag ``k`` (mean removed) and ``h = lags``; under the null
    of white residuals ``Q`` is chi-square with ``h - n_params`` degrees of
    freedom (Ljung & Box 1978). Small p-values reject whiteness.

    Parameters
    ----------
    residuals : (n_steps,) or (n_steps, n_cols) array
        E.g. :func:`innovations` after the predictor's transient.
    lags : int
        Number of autocorrelation lags ``h``, 1 <= lags < n_steps.
    n_params : int
        Fitted parameters to subtract from the degrees of freedom, 0 <= n_params < lags.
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
