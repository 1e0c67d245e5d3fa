"""The slow/fast split of the command (M5 slow tip-tilt mirror, M4 fast mirror).

Split filter
    A second-order all-pole low-pass of unit DC gain, run inside the controller::

        alpha0 z_k + alpha1 z_{k-1} + alpha2 z_{k-2} = u_k,   alpha0 + alpha1 + alpha2 = 1,

    ``F(z) = 1 / (alpha0 + alpha1 z^-1 + alpha2 z^-2)``. Its poles are those of the
    continuous ``s^2 + 2 zeta w_n s + w_n^2`` mapped by ``z = exp(s / fs)``, and ``w_n`` is
    solved (Brent) so that ``|F|`` is exactly ``1/sqrt(2)`` at the cut-off frequency.
    Per mode the slow mirror receives ``u_slow = z_k = F u`` and the fast one
    ``u_fast = u_k - z_k``, so ``u_slow + u_fast = u`` exactly.

Conditioning at low cut-offs: the delta form
    The ``alpha`` grow like ``(fs / (2 pi cutoff))^2`` and cancel to 1 in their sum, so a
    recursion on them (or the companion realisation ``[z_{k-1}, z_{k-2}]``) loses about
    ``2 log10(fs / (2 pi cutoff))`` digits: the DC gain is off by ``1e-4`` at 1e-4 Hz and 500
    Hz, and meaningless below. With ``e_i = p_i - 1 = expm1(s_i / fs)`` (exact to rounding)
    the same filter is written in the difference ``Delta = 1 - z^-1``::

        F(z) = e_1 e_2 / ((1 - p_1 z^-1) (1 - p_2 z^-1)),
        1 - p_i e^{-j theta} = -expm1(s_i / fs - j theta),

    which is what the cut-off is solved on, and it is realised on the states
    ``x_k = [z_{k-1}, (z_{k-1} - z_{k-2}) / h]``, ``h = sqrt(e_1 e_2 / (p_1 p_2))``::

        A = [[1 - e_1 e_2, g], [-g, p_1 p_2]],   B = [e_1 e_2; g],   g = sqrt(e_1 e_2 p_1 p_2),
        z_k = A[0] x_k + B[0] u_k,

    whose ``A - I`` has entries of order ``h`` (``~ 2 pi cutoff / fs``) and a condition of
    order 1 at that scale: the DC gain and ``|F|`` at the cut-off lose only about
    ``log10(fs / (2 pi cutoff))`` digits (the rounding of the entries of ``A`` near 1;
    measured, at most ``0.5 eps fs / (2 pi cutoff)``, on a log grid of cut-offs in
    ``tests/test_split.py``). The filter is accepted for ``cutoff >= 1e-7 fs`` (5e-5 Hz at
    500 Hz, a time constant of an hour), where that error is under 2e-10; lower cut-offs
    are refused.

Compensated split
    With a model ``G_s`` of the slow actuator, ``u_fast = u - G_s F u``: the fast path also
    supplies what the slow mirror lags behind, and the total correction
    ``G_s F u + u_fast`` is ``u`` whatever the cut-off (with an ideal fast mirror and an
    exact model).

Composition in RTC form (``split_rtc_form``)
    With the controller ``s_k = A1 s_{k-1} + B1 y_k``, ``u_k = C1 s_k`` and the filter state
    ``x_F,k = [z_k, (z_k - z_{k-1}) / h, u_k]`` per mode (the delta-form state one frame on),
    the state ``[s_k; x_F,k]`` obeys, with ``u_k = C1 A1 s_{k-1} + C1 B1 y_k``::

        [z_k; (z_k - z_{k-1}) / h] = A [z_{k-1}; (z_{k-1} - z_{k-2}) / h] + B u_k

        A3 = [[A1,           0  ],      B3 = [[B1          ],
              [P C1 A1,      A_F]],           [P C1 B1     ]],
        C3 = outputs [z_k; u_k - z_k] per mode,

    with per mode ``P = [B; 1]`` (where ``u_k`` enters ``x_F``) and
    ``A_F = [[A, 0], [0, 0]]``. The form printed in the source of the method runs the same
    composition on ``x_F,k = [z_k, z_{k-1}, u_k]`` with ``P = [1/alpha0; 0; 1]`` and
    ``A_F = [[-alpha1/alpha0, -alpha2/alpha0, 0], [1, 0, 0], [0, 0, 0]]``; it is the same
    filter, with the conditioning of the ``alpha`` above. Two remarks on that form: its
    ``-alpha1, -alpha2`` hold only for ``alpha0 = 1``, and the composed input matrix has
    one column per mode (the controller has one input per mode), not two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla
import scipy.optimize as so

from .. import _validate as v
from ..actuator import Actuator
from ..errors import LqgDesignError
from ._base import as_statespace, controller_matrices, series_matrices

__all__ = ["SplitFilter", "split_filter", "split_rtc_form", "with_split"]


#: The smallest accepted cut-off, as a fraction of ``fs`` (module docstring: there the
#: rounding of the delta-form realisation is under 2e-10 on the DC gain and ``|F(cutoff)|``).
_MIN_CUTOFF = 1e-7


@dataclass(frozen=True, eq=False)
class SplitFilter:
    """The split filter of :func:`split_filter`.

    Attributes
    ----------
    alpha : (3,) array
        ``(alpha0, alpha1, alpha2)``, summing to 1 (unit DC gain) up to the rounding of
        entries of order ``(fs / (2 pi cutoff))^2`` (module docstring).
    cutoff : float
        -3 dB frequency in Hz.
    damping : float
        Damping ratio of the continuous prototype.
    fs : float
        Frame rate in Hz.
    lowpass : control.StateSpace
        ``F(z)`` from ``u`` to ``z``, in delta form (states ``[z_{k-1}, (z_{k-1} -
        z_{k-2}) / h]``, module docstring).
    """

    alpha: np.ndarray
    cutoff: float
    damping: float
    fs: float
    lowpass: control.StateSpace


def split_filter(cutoff, *, fs, damping: float = 1 / math.sqrt(2)) -> SplitFilter:
    """Second-order low-pass for the slow/fast split, -3 dB at ``cutoff`` (module docstring).

    Parameters
    ----------
    cutoff : float
        -3 dB frequency in Hz, in ``[1e-7 fs, fs/2)`` (the filter's rounding grows like
        ``eps fs / cutoff``; see the module docstring).
    fs : float
        Frame rate in Hz (> 0).
    damping : float
        Damping ratio of the continuous prototype (> 0; ``1/sqrt(2)`` is Butterworth-like).

    Examples
    --------
    >>> import numpy as np
    >>> import lqgdesign as lq
    >>> f = lq.controllers.split_filter(10.0, fs=500.0)
    >>> bool(np.isclose(f.alpha.sum(), 1.0))
    True
    >>> gain = abs(f.lowpass(np.exp(2j * np.pi * 10.0 / 500.0)))
    >>> print(f"{gain:.6f}")
    0.707107
    """
    fs = v.positive("fs", fs)
    fc = v.positive("cutoff", cutoff)
    if not _MIN_CUTOFF * fs <= fc < fs / 2:
        raise LqgDesignError(f"cutoff must be in [{_MIN_CUTOFF:g} fs, fs/2) = "
                             f"[{_MIN_CUTOFF * fs:g}, {fs / 2:g}) Hz, got {fc:g}")
    zeta = v.positive("damping", damping)
    theta = 2 * math.pi * fc / fs

    def excess(log_wn):                       # |F(e^{j theta})|^2 - 1/2, in delta form
        s = _poles(math.exp(log_wn), zeta, fs)
        e = np.expm1(s)
        return abs(np.prod(e) / np.prod(np.expm1(s - 1j * theta))) ** 2 - 0.5

    lo = math.log(2 * math.pi * fc * 1e-3)
    # the continuous poles stay within the Nyquist strip: w_n sqrt(1 - zeta^2) < pi fs
    hi = math.log(math.pi * fs / math.sqrt(max(1 - zeta * zeta, 1e-12)) * 0.999)
    grid = np.linspace(lo, hi, 400)
    vals = np.array([excess(g) for g in grid])
    up = np.flatnonzero((vals[:-1] < 0) & (vals[1:] >= 0))
    if up.size == 0:
        raise LqgDesignError(
            f"cutoff {fc:g} Hz cannot be the -3 dB point of a second-order all-pole filter "
            f"of damping {zeta:g} at fs = {fs:g} Hz: choose a lower cutoff")
    i = up[0]
    wn = math.exp(so.brentq(excess, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-14))
    s = _poles(wn, zeta, fs)
    e = np.expm1(s)
    ee = float(np.real(e[0] * e[1]))                 # (1 - p1)(1 - p2) > 0
    pp = math.exp(float(np.real(s[0] + s[1])))       # p1 p2
    # alpha = [1, -(p1 + p2), p1 p2] / ((1 - p1)(1 - p2)), with p1 + p2 = 2 + e1 + e2
    alpha = np.array([1.0, -(2.0 + float(np.real(e[0] + e[1]))), pp]) / ee
    g = math.sqrt(ee * pp)
    A = np.array([[1.0 - ee, g], [-g, pp]])
    B = np.array([[ee], [g]])
    lowpass = control.ss(A, B, A[:1], B[:1], 1.0 / fs, inputs=["u"], outputs=["z"],
                         name="split_lowpass")
    alpha.setflags(write=False)
    return SplitFilter(alpha, fc, zeta, fs, lowpass)


def _poles(wn, zeta, fs):
    """The prototype's poles over ``fs``, roots of ``s^2 + 2 zeta w_n s + w_n^2``, each to
    rounding (the small real root from the product of the two, not by cancellation)."""
    w = wn / fs
    if zeta < 1:
        s1 = complex(-zeta * w, w * math.sqrt(1 - zeta * zeta))
        return np.array([s1, s1.conjugate()])
    big = -w * (zeta + math.sqrt(zeta * zeta - 1))
    return np.array([big, w * w / big], dtype=complex)


def _require_split(split) -> SplitFilter:
    if not isinstance(split, SplitFilter):
        raise LqgDesignError(
            f"split must be a SplitFilter (lqgdesign.controllers.split_filter), got "
            f"{type(split).__name__}")
    return split


def _post_filter(split: SplitFilter, compensate: Actuator | None):
    """Per mode, ``(A, B, C, D)`` from ``u`` to ``[u_slow, u_fast]``."""
    F = split.lowpass
    Af, Bf, Cf, Df = (np.asarray(getattr(F, k), dtype=float) for k in "ABCD")
    if compensate is None:
        return Af, Bf, np.vstack([Cf, -Cf]), np.vstack([Df, 1.0 - Df])
    Ag, Bg, Cg, Dg = compensate.matrices(fs=split.fs)
    nf, ng = Af.shape[0], Ag.shape[0]
    A = np.block([[Af, np.zeros((nf, ng))], [Bg @ Cf, Ag]])
    B = np.vstack([Bf, Bg @ Df])
    # slow: z = Cf xf + Df u; fast: u - (Cg xg + Dg z)
    C = np.block([[Cf, np.zeros((1, ng))], [-Dg @ Cf, -Cg]])
    D = np.vstack([Df, 1.0 - Dg @ Df])
    return A, B, C, D


def with_split(controller, split, *, compensate=None) -> control.StateSpace:
    """The controller followed by the split: from ``y`` to ``[u_slow, u_fast]`` per mode.

    Outputs are ordered per mode, ``u_slow[0], u_fast[0], u_slow[1], u_fast[1], ..``, and
    named so; states are the controller's, then the filter's (and the actuator model's)
    per mode. ``u_slow = F u``; ``u_fast = u - F u``, or ``u - G_s F u`` with
    ``compensate`` (see the module docstring).

    Parameters
    ----------
    controller : control.StateSpace
        Any controller from ``y`` to ``u`` (one output per mode) at the filter's rate.
    split : SplitFilter
        From :func:`split_filter`.
    compensate : Actuator, optional
        Model of the slow actuator for the compensated split; None for the plain split.
    """
    split = _require_split(split)
    if compensate is not None and not isinstance(compensate, Actuator):
        raise LqgDesignError(
            f"compensate must be an lqgdesign.Actuator (the slow mirror's model) or None, "
            f"got {type(compensate).__name__}")
    A, B, C, D = controller_matrices(controller, fs=split.fs)
    m = D.shape[0]
    bank = tuple(sla.block_diag(*[part] * m) for part in _post_filter(split, compensate))
    # as_statespace names the two outputs per mode u_slow[i], u_fast[i]
    return as_statespace(*series_matrices((A, B, C, D), bank), split.fs, name="split_controller")


def split_rtc_form(A1, B1, C1, split):
    """The RTC form ``(A3, B3, C3)`` of a controller's RTC form followed by the split.

    ``S_k = A3 S_{k-1} + B3 y_k``, ``[u_slow; u_fast] = C3 S_k`` (outputs per mode as in
    :func:`with_split`), with ``S_k = [s_k; x_F,k]`` and ``x_F,k = [z_k, (z_k - z_{k-1}) / h,
    u_k]`` per mode, the delta form of the filter (the module docstring gives the blocks).

    Parameters
    ----------
    A1 : (n, n) array
        RTC state matrix of the controller.
    B1 : (n, m) array
        RTC input matrix.
    C1 : (m, n) array
        RTC output matrix.
    split : SplitFilter
        From :func:`split_filter`.
    """
    split = _require_split(split)
    A1, B1, C1 = v.matrix("A1", A1), v.matrix("B1", B1), v.matrix("C1", C1)
    n = A1.shape[0]
    if A1.shape != (n, n) or B1.shape[0] != n or C1.shape[1] != n or B1.shape[1] != C1.shape[0]:
        raise LqgDesignError(
            f"A1 must be square, B1 (n, m) and C1 (m, n) with n = {n}: got {A1.shape}, "
            f"{B1.shape}, {C1.shape}")
    m = C1.shape[0]
    # per mode, the delta-form filter one frame on: [z_k; (z_k - z_{k-1}) / h] = A x + B u_k
    Af = np.asarray(split.lowpass.A, dtype=float)
    Bf = np.asarray(split.lowpass.B, dtype=float).reshape(2, 1)
    P = np.kron(np.eye(m), np.vstack([Bf, [[1.0]]]))                       # (3m, m)
    AF = np.kron(np.eye(m), sla.block_diag(Af, 0.0))
    A3 = np.block([[A1, np.zeros((n, 3 * m))], [P @ C1 @ A1, AF]])
    B3 = np.vstack([B1, P @ C1 @ B1])
    C3 = np.hstack([np.zeros((2 * m, n)),
                    np.kron(np.eye(m), np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 1.0]]))])
    return A3, B3, C3
