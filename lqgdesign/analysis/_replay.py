"""The residual variance a controller would have given on a recorded POL sequence.

Replaying a record of the POL measurement ``p_k = d_{k-delay+1} + n_k`` (``n`` white
of variance ``noise_var`` per mode) through the closed loop as if it were the
disturbance, with no measurement noise, gives the residual ``E p = E d + E n``
(``E`` the rejection, :func:`rejection`). The loop the controller would run has
``r = E d + N w`` instead (``N`` the noise transfer, ``w`` the measurement noise,
of the same variance as ``n``). The two noise terms are independent of ``d``, and
their variances are exact: ``noise_var_j ||E_ij||_2^2`` and ``noise_var_j ||N_ij||_2^2``
(H2 norms, from Stein equations of the closed loop). Hence the estimate

    var(r_i) = mean_k (E p)_{i,k}^2 - sum_j noise_var_j (||E_ij||^2 - ||N_ij||^2),

a time-domain average over the record: no PSD estimate, so no resolution limit on
narrow vibration lines. It assumes a white noise of known variance ``noise_var`` in the
POL and the same variance for ``w`` in the loop replayed. A POL reconstructed with the
right optical gain (``og_est = og``) holds ``w / og``: for a loop at another ``og``, give
the variance of the POL's noise and read the result as that loop's with ``w`` of that
variance; its statistical scatter is that of a sample variance of
the residual, largely common to all controllers replayed on one record, which
is what ranking candidates needs.
"""

from __future__ import annotations

import numpy as np

from .. import _validate as v
from .._linalg import stein
from .._linsim import lsim
from ..errors import LqgDesignError
from ..loop import Loop, require_loop
from ._closed_loop import closed_loop_matrices

__all__ = ["replay_variance"]


def replay_variance(controller, pol, loop: Loop, noise_var, *, start: int = 0) -> np.ndarray:
    """Residual variance of ``controller`` estimated by replaying the POL record ``pol``.

    The closed loop runs from rest over the whole record and the mean square of
    the residual is taken from sample ``start`` on, then corrected for the noise
    of the POL as the module docstring states. ``inf`` for an unstable loop.

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    pol : (n_steps,) or (n_steps, n_modes) array
        The POL measurement sequence (as :meth:`lqgdesign.Telemetry.pol` gives),
        used as it is (remove its mean first if the loop should not see it).
    loop : Loop
        Rate, delay and true optical-gain mismatch of the loop to predict.
    noise_var : float or (n_modes,) array
        Variance of the white measurement noise in ``pol`` and in the loop (>= 0).
    start : int
        First sample of the average (>= 0, at most ``n_steps - 2``): the samples
        before it warm the loop up (for instance a design's training part).

    Returns
    -------
    (n_modes,) array
    """
    require_loop(loop)
    p = v.series("pol", pol, min_length=2, max_abs=v.MAX_SAMPLE)
    start = v.integer("start", start, minimum=0)
    if start > p.shape[0] - 2:
        raise LqgDesignError(
            f"start must be in [0, n_steps - 2] = [0, {p.shape[0] - 2}], got {start}")
    cl = closed_loop_matrices(controller, loop)
    m = cl.n_modes
    if p.shape[1] != m:
        raise LqgDesignError(f"pol must have {m} column(s) (one per controller channel), "
                             f"got shape {np.shape(pol)}")
    nv = v.per_mode("noise_var", noise_var, m, allow_zero=True)
    if not cl.stable:
        return np.full(m, np.inf)
    A, B_d, C, D_d = cl.block("r", "d")
    _, B_w, _, D_w = cl.block("r", "w")
    r = lsim(A, B_d, C, D_d, p)[start:]
    # the two H2 terms share A and C, and the Stein equation is linear in its right-hand
    # side: one solve with B_d W B_d^T - B_w W B_w^T gives their difference
    X = stein(A, (B_d * nv) @ B_d.T - (B_w * nv) @ B_w.T)
    noise = np.diag(C @ X @ C.T + (D_d * nv) @ D_d.T - (D_w * nv) @ D_w.T)
    return np.mean(r**2, axis=0) - noise
