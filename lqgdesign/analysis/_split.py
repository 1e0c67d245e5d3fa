"""The two-actuator loop: a split controller driving a slow and a fast actuator.

A split controller (:func:`lqgdesign.controllers.with_split`) sends ``u_slow`` to the slow
actuator ``G_s`` and ``u_fast`` to the fast one ``G_f`` (:class:`lqgdesign.Actuator`),
and the correction is the sum of both positions, per mode::

    c = G_s u_slow + G_f u_fast,   r_k = d_k - c_{k-1},
    y_k = og (d_{k-delay+1} - c_{k-delay}) + w_k.

From ``y`` to ``c`` this is an ordinary controller, :func:`split_correction`, so every
one-actuator analysis (residual variance and PSD, rejection, margins, OG sweep) applies
to it exactly. The strokes (actuator positions ``a_s = G_s u_slow``, ``a_f = G_f u_fast``)
are further outputs of the same closed loop, and their variances and PSDs come by the
same exact routes (Stein equation for a model, the PSD table for a Psd).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from .. import _validate as v
from ..actuator import Actuator
from ..controllers._base import (
    as_statespace,
    controller_matrices,
    is_decoupled,
    series_matrices,
)
from ..errors import LqgDesignError
from ..loop import Loop, require_loop
from ..models import require_disturbance
from ._closed_loop import closed_loop_matrices
from ._margins import margins as loop_margins
from ._transfer import _output_psd
from ._variance import _check_rate, _output_variance

__all__ = ["SplitAnalysis", "split_analysis", "split_correction", "stroke_psd"]


def _actuated(controller, slow, fast, fs=None):
    """``(A, B, Cc, Dc, Ca, Da, fs)``: from ``y`` to the correction ``c`` (m rows) and to the
    positions ``[a_s0, a_f0, a_s1, a_f1, ..]`` (2 m rows), with shared states; the
    controller's rate must be ``fs`` when given."""
    for name, act in (("slow", slow), ("fast", fast)):
        if not isinstance(act, Actuator):
            raise LqgDesignError(f"{name} must be an lqgdesign.Actuator, got "
                                 f"{type(act).__name__}")
    A, B, C, D = controller_matrices(controller, fs=fs, split=True)
    m = B.shape[1]
    if D.shape[0] != 2 * m:
        raise LqgDesignError(
            "controller must be a split controller (lqgdesign.controllers.with_split: "
            f"u_slow and u_fast per mode), got {D.shape[0]} outputs for {m} inputs")
    fs = 1.0 / controller.dt
    # actuator bank: inputs [u_s0, u_f0, ..], outputs [a_s0, a_f0, ..]
    blocks = [slow.matrices(fs=fs), fast.matrices(fs=fs)] * m
    bank = tuple(sla.block_diag(*[b[k] for b in blocks]) for k in range(4))
    As, Bs, Ca, Da = series_matrices((A, B, C, D), bank)
    S = np.kron(np.eye(m), np.ones((1, 2)))          # c_i = a_s,i + a_f,i
    return As, Bs, S @ Ca, S @ Da, Ca, Da, fs


def split_correction(controller, *, slow, fast) -> control.StateSpace:
    """The controller from ``y`` to the total correction ``c = G_s u_slow + G_f u_fast``.

    With ideal actuators it is the unsplit controller (``u_slow + u_fast = u``). Pass it,
    with the same ``loop``, to any analysis of a one-actuator loop.

    Parameters
    ----------
    controller : control.StateSpace
        A split controller (:func:`lqgdesign.controllers.with_split`).
    slow : Actuator
        The slow actuator, driven by ``u_slow``.
    fast : Actuator
        The fast actuator, driven by ``u_fast``.
    """
    A, B, C, D, _, _, fs = _actuated(controller, slow, fast)
    return as_statespace(A, B, C, D, fs, name="split_correction")


def _stroke_rows(controller, slow, fast, loop):
    """The correction controller, its closed loop and the loop's rows for the positions."""
    require_loop(loop)
    A, B, C, D, Ca, Da, fs = _actuated(controller, slow, fast, loop.fs)
    correction = as_statespace(A, B, C, D, fs, name="split_correction")
    cl = closed_loop_matrices(correction, loop)
    m = cl.n_modes
    Cy, Dy = cl.C[2 * m:], cl.D[2 * m:]               # y rows of the closed loop
    rows_C = Da @ Cy
    rows_C[:, :A.shape[0]] += Ca                      # the correction's states come first
    return correction, cl, rows_C, Da @ Dy


@dataclass(frozen=True, eq=False)
class SplitAnalysis:
    """The exact stationary figures of a two-actuator loop (:func:`split_analysis`).

    Attributes
    ----------
    correction : control.StateSpace
        :func:`split_correction`: the equivalent one-actuator controller.
    residual_variance : (n_modes,) array
        Variance of ``r``; inf if the loop is unstable.
    stroke_rms : (n_modes, 2) array
        Rms position of the slow (column 0) and fast (column 1) actuator.
    margins : list of Margins
        Per-mode margins of the loop (empty for a controller coupling modes).
    stable : bool
        True when the closed loop is stable.
    """

    correction: control.StateSpace
    residual_variance: np.ndarray
    stroke_rms: np.ndarray
    margins: list
    stable: bool


def split_analysis(controller, disturbance, loop: Loop, noise_var, *, slow,
                   fast) -> SplitAnalysis:
    """Residual variance, stroke rms per actuator and margins of a two-actuator loop.

    Parameters
    ----------
    controller : control.StateSpace
        A split controller (:func:`lqgdesign.controllers.with_split`).
    disturbance : DisturbanceModel or Psd
        The disturbance on the controller's modes.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    noise_var : float or (n_modes,) array
        Variance of the measurement noise (>= 0).
    slow : Actuator
        The slow actuator, driven by ``u_slow``.
    fast : Actuator
        The fast actuator, driven by ``u_fast``.

    Examples
    --------
    With ideal actuators the split changes nothing in the loop, and the strokes add up
    to the command:

    >>> import lqgdesign as lq
    >>> from lqgdesign.controllers import split_filter, with_split
    >>> fs, loop = 500.0, lq.Loop(500.0, delay=2)
    >>> model = lq.DisturbanceModel.vibration(2.0, 0.3, 10.0, fs=fs)
    >>> ctrl = lq.lqg(model, loop, 1.0)
    >>> split = with_split(ctrl, split_filter(10.0, fs=fs))
    >>> out = lq.analysis.split_analysis(split, model, loop, 1.0, slow=lq.Actuator.ideal(),
    ...                                  fast=lq.Actuator.ideal())
    >>> bool(abs(out.residual_variance[0] / lq.residual_variance(ctrl, model, loop, 1.0)[0]
    ...          - 1) < 1e-9)
    True
    """
    require_disturbance(disturbance)
    _check_rate(disturbance, loop)
    correction, cl, Ca, Da = _stroke_rows(controller, slow, fast, loop)
    m = cl.n_modes
    if disturbance.n_modes != m:
        raise LqgDesignError(f"controller has {m} channel(s), the disturbance "
                             f"{disturbance.n_modes}")
    nv = v.per_mode("noise_var", noise_var, m, allow_zero=True)
    if not cl.stable:
        inf = np.full(m, np.inf)
        return SplitAnalysis(correction, inf, np.full((m, 2), np.inf), [], False)
    var = _output_variance(cl, np.vstack([cl.C[:m], Ca]), np.vstack([cl.D[:m], Da]),
                           disturbance, nv)
    strokes = np.sqrt(var[m:]).reshape(m, 2)
    marg = loop_margins(correction, loop) if is_decoupled(correction) else []
    return SplitAnalysis(correction, var[:m], strokes, marg, True)


def stroke_psd(controller, disturbance, loop: Loop, noise_var, *, slow, fast,
               freqs=None) -> np.ndarray:
    """One-sided PSDs of the actuator positions, shape (n_freqs, n_modes, 2), units^2/Hz.

    Column 0 of the last axis is the slow actuator, 1 the fast one; the residual's PSD is
    ``residual_psd(split_correction(controller, ...), ...)``.

    Parameters
    ----------
    controller : control.StateSpace
        A split controller (:func:`lqgdesign.controllers.with_split`).
    disturbance : DisturbanceModel or Psd
        Evaluated at ``freqs`` for a model; a Psd is used on its own grid.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    noise_var : float or (n_modes,) array
        Variance of the measurement noise (>= 0).
    slow : Actuator
        The slow actuator.
    fast : Actuator
        The fast actuator.
    freqs : (n_freqs,) array, optional
        Frequencies in Hz in [0, fs/2]; required for a model, None for a Psd.
    """
    _check_rate(require_disturbance(disturbance), loop)
    _, cl, Ca, Da = _stroke_rows(controller, slow, fast, loop)
    out = _output_psd(cl, Ca, Da, disturbance, noise_var, freqs)
    return out.reshape(out.shape[0], cl.n_modes, 2)
