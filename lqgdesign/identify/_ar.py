"""Autoregressive models of the POL measurement sequence.

An AR model of order p of one mode, ``p_k = sum_{i=1}^{p} a_i p_{k-i} + e_k`` with
``e`` white of variance ``sigma^2``, is already in innovation form with the state
``x_k = [p_{k-1}, ..., p_{k-p}]``::

    x_{k+1} = A x_k + K e_k,   p_k = C x_k + e_k,
    A = companion(a),  C = [a_1 .. a_p],  K = [1, 0, .., 0]^T,

and a vector AR (``joint=True``), ``p_k = sum_i Phi_i p_{k-i} + e_k``, is the same
with blocks: ``C = [Phi_1 .. Phi_p]``, ``A`` block companion, ``K = [I; 0; ..]``.
The mean of ``pol`` is removed before fitting.

Estimators (P. Stoica and R. Moses, *Spectral Analysis of Signals*, Prentice
Hall 2005, ch. 3; S. M. Kay, *Modern Spectral Estimation*, Prentice Hall 1988, ch. 7):

``"ls"``
    Forward-backward least squares (the modified covariance method): the
    coefficients minimise the sum of the squared forward errors
    ``p_k - sum a_i p_{k-i}`` and backward errors ``p_k - sum a_i p_{k+i}``.
    Not stable by construction: roots of ``z^p - a_1 z^{p-1} - .. - a_p`` outside
    the unit circle are reflected to ``1 / conj(z)`` (which keeps the shape of
    the spectrum), roots still at or beyond ``max_radius`` are shrunk radially
    onto it, and an :class:`IdentificationWarning` says so; ``sigma^2`` is then
    the forward-backward mean square error of the corrected coefficients.
``"burg"``
    Burg's recursion on the reflection coefficients ``k_m = -2 f.b / (f.f + b.b)``
    (``|k_m| <= 1``: stable by construction), ``sigma^2`` from the recursion.
``"yule-walker"``
    Levinson-Durbin on the biased sample autocovariance (positive definite
    Toeplitz matrix: stable by construction).
``joint=True``
    Vector AR by forward least squares (only ``"ls"``); if unstable, the
    coefficients are scaled ``Phi_i -> c^i Phi_i``, which scales every root by
    ``c``, to bring the spectral radius to ``max_radius`` (with a warning).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.lib.stride_tricks import sliding_window_view

from .. import _validate as v
from .._linalg import spectral_radius
from ..errors import LqgDesignError
from ..models import DisturbanceModel, InnovationForm
from ._predictor import _centred
from ._result import IdentificationResult
from ._stabilize import MAX_RADIUS, IdentificationWarning

__all__ = ["AR_METHODS", "ArResult", "ar", "stabilize_roots"]

AR_METHODS = ("ls", "burg", "yule-walker")
#: samples needed per AR coefficient of one equation (n_steps >= 10 x coefficients)
SAMPLES_PER_COEFF = 10


@dataclass(frozen=True, eq=False)
class ArResult(IdentificationResult):
    """An AR fit: the model and the details of the fit.

    Attributes
    ----------
    model : DisturbanceModel
        The AR model in innovation form (``DisturbanceModel.from_innovation``).
    coeffs : array
        (n_modes, order) per-mode coefficients ``a_i``, or (order, m, m) ``Phi_i``
        for a joint fit.
    innovation_cov : (n_modes, n_modes) array
        Covariance of ``e``.
    method : str
        Estimator used.
    corrected : (n_modes,) int array
        One entry per mode (one for a joint fit): roots reflected or shrunk to make
        the model stable (always 0 for Burg and Yule-Walker).
    """

    coeffs: np.ndarray
    innovation_cov: np.ndarray
    method: str
    corrected: np.ndarray


def ar(pol, order, *, fs, method: str = "ls", joint: bool = False,
       max_radius: float = MAX_RADIUS) -> ArResult:
    """AR model of the measured sequence ``p``, as a DisturbanceModel in innovation form.

    Parameters
    ----------
    pol : (n_steps,) or (n_steps, n_modes) array
        POL measurement sequence; its mean is removed.
    order : int
        The AR order ``p`` (lags per mode, >= 1).
    fs : float
        Sampling rate in Hz (> 0).
    method : str
        ``"ls"`` (forward-backward least squares), ``"burg"`` or ``"yule-walker"``.
    joint : bool
        Identify a vector AR of all modes together (least squares) instead of
        one AR per mode stacked with :meth:`DisturbanceModel.stack`.
    max_radius : float
        Largest root modulus kept by the least-squares correction, in (0, 1)
        (see the module docstring).

    Returns
    -------
    ArResult
        ``.model`` is the DisturbanceModel (``DisturbanceModel.from_innovation``).

    Raises
    ------
    LqgDesignError
        For ``order < 1``, an unknown method, ``fs <= 0``, NaN/inf or constant
        data, or ``n_steps < 10 * order`` (``10 * order * n_modes`` for ``joint``).
    """
    order = v.integer("order", order, minimum=1)
    if method not in AR_METHODS:
        raise LqgDesignError(f"method must be one of {AR_METHODS}, got {method!r}")
    if joint and method != "ls":
        raise LqgDesignError(f"method must be 'ls' for joint=True (vector AR), got {method!r}")
    r = v.positive("max_radius", max_radius)
    if r >= 1:
        raise LqgDesignError(f"max_radius must be in (0, 1), got {max_radius!r}")
    m = v.series("pol", pol).shape[1]
    n_coef = order * (m if joint else 1)
    y, fs = _centred(pol, fs, min_steps=SAMPLES_PER_COEFF * n_coef,
                     why=f"{SAMPLES_PER_COEFF} x {n_coef} coefficients per equation")
    if joint:
        phi, cov, n_fix = _var_ls(y, order, r)
        A, C, K = _block_companion(phi)
        model = DisturbanceModel.from_innovation(InnovationForm(A, C, K, cov, fs))
        return ArResult(model, phi, cov, method, np.array([n_fix]))
    fit = {"ls": _fb_ls, "burg": _burg, "yule-walker": _yule_walker}[method]
    coeffs, variances, fixes = [], [], []
    for j in range(m):
        a, s2, n_fix = fit(y[:, j], order, r) if method == "ls" else (*fit(y[:, j], order), 0)
        coeffs.append(a)
        variances.append(s2)
        fixes.append(n_fix)
    models = []
    for a, s2 in zip(coeffs, variances, strict=True):
        A, C, K = _block_companion(a[:, None, None])
        models.append(DisturbanceModel.from_innovation(InnovationForm(A, C, K, [[s2]], fs)))
    model = models[0] if m == 1 else DisturbanceModel.stack(models)
    return ArResult(model, np.array(coeffs), np.diag(variances), method, np.array(fixes))


def _block_companion(phi):
    """``A, C, K`` of the innovation form of a (vector) AR with coefficients ``phi`` (p, m, m)."""
    p, m, _ = phi.shape
    C = np.hstack(list(phi))
    A = np.zeros((p * m, p * m))
    A[:m] = C
    A[m:, :-m] = np.eye((p - 1) * m)
    K = np.zeros((p * m, m))
    K[:m] = np.eye(m)
    return A, C, K


def _fb_regression(x, p):
    """Forward and backward regressors and targets stacked: ``target ~ regressors @ a``."""
    W = sliding_window_view(x, p + 1)             # row t: x_t .. x_{t+p}
    reg = np.vstack([W[:, p - 1::-1], W[:, 1:]])  # [x_{k-1} .. x_{k-p}] ; [x_{k+1} .. x_{k+p}]
    target = np.concatenate([W[:, p], W[:, 0]])
    return reg, target


def _fb_ls(x, p, r):
    reg, target = _fb_regression(x, p)
    a, n_fix = stabilize_roots(np.linalg.lstsq(reg, target, rcond=None)[0], max_radius=r)
    if n_fix:
        warnings.warn(
            f"least-squares AR({p}) had {n_fix} root(s) with modulus >= {r:g}; "
            "reflected inside the unit circle (and shrunk to max_radius where needed)",
            IdentificationWarning, stacklevel=3)
    s2 = float(np.mean((target - reg @ a) ** 2))
    return a, s2, n_fix


def stabilize_roots(coeffs, *, max_radius: float = MAX_RADIUS) -> tuple[np.ndarray, int]:
    """AR coefficients whose characteristic polynomial has every root within ``max_radius``.

    The polynomial is ``z^p - a_1 z^{p-1} - .. - a_p``.

    A root ``z`` with ``|z| > 1`` is reflected to ``1 / conj(z)``: the factor
    ``|1 - z e^{-jw}|^2 = |z|^2 |1 - e^{-jw} / conj(z)|^2`` changes by a constant only,
    so the shape of the AR spectrum is kept. A root still at
    or beyond ``max_radius`` is moved radially onto it (frequency kept). Returns
    the new coefficients and the number of roots changed.

    Parameters
    ----------
    coeffs : (p,) array
        AR coefficients ``a_1 .. a_p``.
    max_radius : float
        Largest root modulus kept, in (0, 1).
    """
    a = v.matrix("coeffs", coeffs, ndim=1)
    roots = np.roots(np.concatenate([[1.0], -a]))
    bad = np.abs(roots) >= max_radius
    if not np.any(bad):
        return a, 0
    out = np.abs(roots) > 1
    roots[out] = 1 / np.conj(roots[out])
    big = np.abs(roots) > max_radius
    roots[big] *= max_radius / np.abs(roots[big])
    return -np.real(np.poly(roots))[1:], int(bad.sum())


def _burg(x, p):
    ef, eb = x[1:].copy(), x[:-1].copy()
    c = np.array([1.0])                           # prediction-error filter 1 + c_1 z^-1 + ..
    s2 = float(x @ x / x.size)
    for _ in range(p):
        k = -2.0 * (ef @ eb) / (ef @ ef + eb @ eb)
        c = np.concatenate([c, [0.0]])
        c = c + k * c[::-1]
        s2 *= 1.0 - k * k
        ef, eb = (ef + k * eb)[1:], (eb + k * ef)[:-1]
    return -c[1:], s2


def _yule_walker(x, p):
    n = x.size
    r = np.array([x[: n - k] @ x[k:] for k in range(p + 1)]) / n
    a = sla.solve_toeplitz(r[:p], r[1:])
    return a, float(r[0] - a @ r[1:])


def _var_ls(y, p, r):
    """Vector AR by forward least squares, shrunk (``Phi_i -> c^i Phi_i``) if unstable."""
    n, m = y.shape
    W = sliding_window_view(y, p + 1, axis=0)      # (n - p, m, p + 1): y_t .. y_{t+p}
    reg = W[:, :, p - 1::-1].transpose(0, 2, 1).reshape(n - p, p * m)  # y_{k-1} .. y_{k-p}
    target = W[:, :, p]
    coef = np.linalg.lstsq(reg, target, rcond=None)[0]   # (p m, m)
    phi = coef.reshape(p, m, m).transpose(0, 2, 1)       # phi[i] = Phi_{i+1}
    A, _, _ = _block_companion(phi)
    rho = spectral_radius(A)
    n_fix = 0
    if rho >= r:
        c = r / rho
        phi = phi * (c ** np.arange(1, p + 1))[:, None, None]
        n_fix = 1
        warnings.warn(
            f"least-squares vector AR({p}) had spectral radius {rho:.6g} >= {r:g}; "
            f"roots scaled by {c:.6g}", IdentificationWarning, stacklevel=3)
    coef = phi.transpose(0, 2, 1).reshape(p * m, m)
    e = target - reg @ coef
    cov = e.T @ e / e.shape[0]
    return phi, (cov + cov.T) / 2, n_fix
