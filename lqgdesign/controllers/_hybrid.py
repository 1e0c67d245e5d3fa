"""The hybrid controller: chosen modes under LQG, the other modes under leaky integrators.

MICADO's baseline: an LQG on the low-order modes (tip-tilt) and a leaky integrator on every
other mode. :func:`hybrid` puts the controllers of consecutive groups of modes side by side,
in mode order, as one block-diagonal ``control.StateSpace``::

    A = diag(A_1, .., A_g),  B = diag(B_1, ..),  C = diag(C_1, ..),  D = diag(D_1, ..),

so mode ``i`` of the result is mode ``i - m_1 - .. - m_{j-1}`` of group ``j``. It is a
controller like any other: analysis, simulation, the RTC form and the split take it.
"""

from __future__ import annotations

import control
import scipy.linalg as sla

from ..errors import LqgDesignError
from ._base import as_statespace, controller_matrices

__all__ = ["hybrid"]


def hybrid(controllers) -> control.StateSpace:
    """One block-diagonal controller from controllers of consecutive groups of modes.

    Parameters
    ----------
    controllers : sequence of control.StateSpace
        In mode order: each a controller from ``y`` to ``u`` for one or more modes
        (an LQG on tip-tilt, :func:`lqgdesign.integrator` with one gain and leak per mode
        for the rest, ...), all at the same rate.

    Examples
    --------
    An LQG on tip and tilt, leaky integrators on three more modes:

    >>> import lqgdesign as lq
    >>> fs, loop = 500.0, lq.Loop(500.0)
    >>> tt = lq.DisturbanceModel.vibration(2.0, 0.3, 10.0, fs=fs)
    >>> lqg_tt = lq.lqg(lq.DisturbanceModel.stack([tt, tt]), loop, 1.0)
    >>> rest = lq.integrator([0.4, 0.3, 0.3], fs=fs, leak=0.99)
    >>> ctrl = lq.controllers.hybrid([lqg_tt, rest])
    >>> ctrl.ninputs, lq.controllers.is_decoupled(ctrl)
    (5, True)
    """
    if isinstance(controllers, control.StateSpace) or not hasattr(controllers, "__len__") \
            or len(controllers) == 0:
        raise LqgDesignError("controllers must be a non-empty sequence of controllers "
                             "(control.StateSpace), one per group of modes, in mode order")
    mats, dts = [], []
    for i, ctrl in enumerate(controllers):
        try:
            mats.append(controller_matrices(ctrl))
        except LqgDesignError as exc:
            raise LqgDesignError(f"controllers[{i}]: {exc}") from None
        dts.append(ctrl.dt)
    if any(abs(dt / dts[0] - 1) > 1e-9 for dt in dts):
        raise LqgDesignError(f"controllers must share one rate, got dt = {dts}")
    A, B, C, D = (sla.block_diag(*[mm[k] for mm in mats]) for k in range(4))
    n, m = sum(mm[0].shape[0] for mm in mats), sum(mm[3].shape[0] for mm in mats)
    # reshape: block_diag gives (0, 0)-shaped blocks when no group has states
    return as_statespace(A.reshape(n, n), B.reshape(n, m), C.reshape(m, n), D.reshape(m, m),
                         1.0 / dts[0], name="hybrid")
