"""The RTC form of a controller and exact conversions to and from the standard form.

RTC form, as MICADO's real-time computer runs it::

    s_k = A1 s_{k-1} + B1 y_k,    u_k = C1 s_k.

Standard form: ``x_{k+1} = A x_k + B y_k``, ``u_k = C x_k + D y_k``.

* RTC to standard, with ``x_k = s_{k-1}``: ``A = A1``, ``B = B1``, ``C = C1 A1``,
  ``D = C1 B1``.
* Standard to RTC, with ``s_k = [x_{k+1}; u_k]``: ``A1 = [[A, 0], [C, 0]]``,
  ``B1 = [B; D]``, ``C1 = [0, I]`` (``m`` more states than the standard form,
  exact for every controller, including those with a singular ``A``).

A split controller (:func:`lqgdesign.controllers.with_split`, outputs ``u_slow`` and
``u_fast`` per mode) converts the same way, with two rows of ``C1`` per mode.
"""

from __future__ import annotations

import control
import numpy as np

from .. import _validate as v
from ..errors import LqgDesignError
from ._base import as_statespace, controller_matrices

__all__ = ["from_rtc_form", "to_rtc_form"]


def to_rtc_form(controller: control.StateSpace):
    """RTC matrices ``(A1, B1, C1)`` of a controller (see the module docstring).

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` (or a split controller).
    """
    A, B, C, D = controller_matrices(controller, split=True)
    n, m = A.shape[0], D.shape[0]
    A1 = np.zeros((n + m, n + m))
    A1[:n, :n] = A
    A1[n:, :n] = C
    B1 = np.vstack([B, D])
    C1 = np.hstack([np.zeros((m, n)), np.eye(m)])
    return A1, B1, C1


def from_rtc_form(A1, B1, C1, *, fs) -> control.StateSpace:
    """Controller ``StateSpace`` of the RTC form ``s_k = A1 s_{k-1} + B1 y_k``, ``u_k = C1 s_k``.

    Parameters
    ----------
    A1 : (n, n) array
        RTC state matrix.
    B1 : (n, m) array
        RTC input matrix (one column per mode).
    C1 : (m, n) or (2 m, n) array
        RTC output matrix (two rows per mode for a split controller).
    fs : float
        Loop rate in Hz (> 0), not the period: the controller's ``dt`` is ``1 / fs``.
    """
    fs = v.positive("fs", fs)
    A1, B1, C1 = v.matrix("A1", A1), v.matrix("B1", B1), v.matrix("C1", C1)
    n = A1.shape[0]
    if A1.shape != (n, n):
        raise LqgDesignError(f"A1 must be square, got shape {A1.shape}")
    if B1.shape[0] != n or C1.shape[1] != n:
        raise LqgDesignError(
            f"B1 must have {n} rows and C1 {n} columns, got {B1.shape} and {C1.shape}")
    if C1.shape[0] not in (B1.shape[1], 2 * B1.shape[1]):
        raise LqgDesignError(
            f"C1 rows ({C1.shape[0]}) must equal B1 columns ({B1.shape[1]}), one per mode, or "
            "be twice as many (a split controller)")
    return as_statespace(A1, B1, C1 @ A1, C1 @ B1, fs, name="rtc")
