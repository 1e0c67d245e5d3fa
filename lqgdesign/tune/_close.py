"""CLOSE: the correlation-locking update of an integrator's modal gain, run in the simulator.

CLOSE (V. Deo et al., "A correlation-locking adaptive filtering technique for minimum
variance integral control in adaptive optics", A&A 650, A41, 2021) drives each mode's
integrator gain from its own measurement. Per frame ``k`` and mode, with running
averages of factor ``p``::

    C_0     <- (1 - p) C_0     + p y_k^2
    C_delta <- (1 - p) C_delta + p y_k y_{k-delta}
    rho      = C_delta / C_0, clipped to [-1, 1]
    g       <- min(g_max, g (1 + q_sign x)),   x = rho - setpoint,

``q_sign`` being ``q_minus`` when ``x < 0`` (gain too high: the measurement
oscillates, its correlation at the critical lag goes negative) and ``q_plus`` when
``x > 0`` (gain too low: the measurement is slow and correlated). The averages start
at their first products.

The bounds on the gain. ``rho`` estimates a correlation coefficient, which lies in
[-1, 1]; the ratio of the running averages does not: by Cauchy-Schwarz it is bounded only
by ``(1 - p)^(-delta/2)`` (1.7 at the defaults, 32 at ``p = 0.9``, unbounded at ``p = 1``
where it is ``y_{k-delta} / y_k``), and unclipped a single step at ``q = 0.1`` made the gain
negative (issue 16). Clipped, ``|x| < 2`` since the set point is in (-1, 1), so a step
multiplies the gain by a factor in ``(1 - 2 q, 1 + 2 q)``, within (0.8, 1.2) for every
accepted ``q``: the gain stays positive (it is also held above the smallest normal float, so
that a long run of down-steps cannot underflow it to 0). It is then capped at ``g_max``,
the largest stable gain of the integrator ``u_k = leak u_{k-1} + g y_k`` behind the loop's
delay at ``og = 1``: with ``w_c`` in (0, pi] the root of
``(delay - 1) w + arg(e^{j w} - leak) = pi``, ``g_max = |e^{j w_c} - leak|`` (``1 + leak`` at
delay 1, 1 at delay 2, ``2 sin(pi / (2 (2 delay - 1)))`` at leak 1). Where
``|C_delta / C_0| <= 1`` and the gain stays below ``g_max`` the update is the paper's. At
the defaults the ratio passes 1 in about 6 % of the frames (the running averages'
transients), and the clip changes the trajectory a little there: on the runs of
``tests/test_close.py`` and ``benchmarks/bench_close.py`` the gains after 5000 frames move
by at most 0.005, the final gains by at most 0.0006 and the residual variance over frames
5000 on by at most 2e-4 of itself. With ``q = 1e-3`` the gain changes by a factor of about
``e`` per 1000 frames at the most.

What is guaranteed, for every accepted ``(p, q, setpoint, lag)``: every frame's gain is in
``(0, g_max]``. The adaptation does not know the true optical gain, so ``g_max`` is the
limit at ``og = 1``: for a true ``og <= 1`` every frozen-gain loop the update passes through
is stable (marginally so at ``g_max`` with ``og = 1``). What is not: the stability of the
time-varying loop (a gain that jumps by up to 20 % per frame, ``p`` near 1 and ``q`` near
0.1, is not a frozen loop; measured finite on the whole accepted grid in
``tests/test_close.py``), and, for ``og > 1``, the loop at gains in ``(g_max / og, g_max]``,
which is unstable: there the measurement oscillates at the critical lag, ``rho`` goes to
about -1 and the gain falls by a factor ``1 - q_minus (1 + setpoint)`` per frame, but the
signals grow meanwhile: at ``og = 2`` with the defaults, from gain 0.9 the gain takes 990
frames to fall below the true limit 0.5 and the residual peaks at 1e74 before the loop
settles (from 1.0: 1300 frames, 1e117; with ``q = 0.1``, 20 frames and 1e3). A set point
near -1 asks for an anti-correlated measurement and holds the gain near ``g_max`` (at
``og = 1`` the loop then sits at its stability limit; at ``og > 1`` it diverges); one near
+1 drives it towards 0 (the open loop). A run whose
signals overflow ends with one UnstableLoopWarning from the simulator.

The critical lag. An integrator ``g / (1 - z^-1)`` behind a total delay of ``delay``
frames (this toolbox's ``delay``, the MICADO value 2) reaches its phase crossover at
``omega = pi / (2 delay - 1)`` rad/frame: an over-gained loop oscillates with a period
of ``2 (2 delay - 1)`` frames, and the measurement's autocorrelation is most negative
at half of it, ``delta = 2 delay - 1`` frames (3 at MICADO's delay 2). That is the
default lag; a simulator that counts the delay without the WFS integration frame
writes the same lag as ``2 delay' + 1``.

Defaults: ``p = 0.3`` and ``q = 1e-3``, the paper's 500 Hz values (as the issue
gives them); the set point 0 (a measurement decorrelated at the critical lag) is this
toolbox's choice, checked by ``benchmarks/bench_close.py`` against the best fixed gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize as so

from .. import _validate as v
from ..errors import LqgDesignError
from ..loop import Loop, require_loop

__all__ = ["Close"]

_TINY = np.finfo(float).tiny        # the gain's floor: a long run of down-steps cannot reach 0


@dataclass(frozen=True)
class Close:
    """Settings of the CLOSE gain update (module docstring), for ``simulate(..., adapt=)``.

    For every accepted setting the gain of every frame stays in ``(0, g_max]``, ``g_max``
    the largest stable gain of the integrator at the loop's delay and ``og = 1`` (module
    docstring, with what that does and does not guarantee at ``og != 1``).

    Parameters
    ----------
    p : float
        Factor of the running averages, in (0, 1].
    q : float or (float, float)
        Multiplicative step: one value, or ``(q_minus, q_plus)`` for ``x < 0`` and
        ``x > 0`` (each in (0, 0.1]).
    setpoint : float
        Target of ``rho`` (``C_delta / C_0`` clipped to [-1, 1]), in (-1, 1).
    lag : int, optional
        The critical lag ``delta`` in frames (>= 1); default ``2 delay - 1``.
    """

    p: float = 0.3
    q: float | tuple[float, float] = 1e-3
    setpoint: float = 0.0
    lag: int | None = None

    def __post_init__(self):
        p = v.positive("p", self.p)
        if p > 1:
            raise LqgDesignError(f"p must be in (0, 1], got {self.p!r}")
        q = np.atleast_1d(np.asarray(self.q, dtype=float)) if v._is_numeric(self.q) else None
        if q is None or q.ndim != 1 or q.size not in (1, 2) or not np.all(np.isfinite(q)) \
                or np.any(q <= 0) or np.any(q > 0.1):
            raise LqgDesignError(f"q must be a step in (0, 0.1] or a pair (q_minus, q_plus) of "
                                 f"such steps, got {self.q!r}")
        try:
            setpoint = float(self.setpoint)
        except (TypeError, ValueError):
            setpoint = np.nan
        if not -1 < setpoint < 1:
            raise LqgDesignError(f"setpoint must be in (-1, 1), got {self.setpoint!r}")
        if self.lag is not None:
            v.integer("lag", self.lag, minimum=1)
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "q", float(q[0]) if q.size == 1 else (float(q[0]), float(q[1])))
        object.__setattr__(self, "setpoint", setpoint)

    def start(self, gains, loop: Loop, leak) -> _CloseState:
        """The running state of the update for the integrator ``u_k = leak u_{k-1} + g y_k``
        in ``loop``.

        Parameters
        ----------
        gains : (n_modes,) array
            Initial gains, in ``(0, g_max]`` for each mode (``g_max`` the largest stable
            gain at the loop's delay, ``og = 1`` and the mode's leak: module docstring).
        loop : Loop
            The loop: its delay sets the default lag and ``g_max``. Its ``og`` (the true
            mismatch, unknown to the controller) is not used: ``g_max`` is the limit at
            ``og = 1``.
        leak : float or (n_modes,) array
            The integrator's leak per mode, in (0, 1].
        """
        loop = require_loop(loop)
        g = np.array(v.matrix("gains", gains, ndim=1))
        if g.size == 0 or np.any(g <= 0):
            raise LqgDesignError(f"gains must be > 0 for every mode, got {gains!r}")
        leak = v.per_mode("leak", leak, g.size)
        if np.any(leak > 1):
            raise LqgDesignError(f"leak must be in (0, 1], got {leak!r}")
        g_max = np.array([_largest_stable_gain(loop.delay, a) for a in leak])
        if np.any(g > g_max * (1 + 8 * np.finfo(float).eps)):      # g_max to rounding
            raise LqgDesignError(
                f"gains must be in (0, g_max] for every mode, g_max = {g_max.tolist()!r} the "
                f"largest stable gain at delay {loop.delay}, og 1 and leak {leak.tolist()!r}; "
                f"got {g.tolist()!r}")
        lag = self.lag if self.lag is not None else 2 * loop.delay - 1
        q = (self.q, self.q) if isinstance(self.q, float) else self.q
        return _CloseState(self.p, q[0], q[1], self.setpoint, lag, np.minimum(g, g_max), g_max)


def _largest_stable_gain(delay: int, leak: float = 1.0) -> float:
    """The largest gain ``g`` for which ``u_k = leak u_{k-1} + g y_k`` behind ``delay``
    frames is stable at ``og = 1`` (the loop is stable for ``0 < g < g_max``).

    The closed-loop poles are the roots of ``z^delay - leak z^(delay-1) + g``; at
    ``g -> 0+`` they are inside the unit circle. A root on it, ``z = e^{j w}``, needs
    ``g = |e^{j w} - leak|`` and the phase condition
    ``phi(w) = (delay - 1) w + arg(e^{j w} - leak) = pi``. ``phi`` increases strictly on
    ``(0, pi]`` (from 0, or pi/2 at leak 1, to ``delay pi``) and so does ``|e^{j w} - leak|``,
    so the first crossing is the root ``w_c`` of ``phi = pi`` and
    ``g_max = |e^{j w_c} - leak|``. Closed forms: ``1 + leak`` at delay 1 (``w_c = pi``),
    1 at delay 2 for every leak (the roots' product), and
    ``2 sin(pi / (2 (2 delay - 1)))`` at leak 1 (``w_c = pi / (2 delay - 1)``).

    Parameters
    ----------
    delay : int
        Total loop delay in frames (>= 1).
    leak : float
        The integrator's leak, in (0, 1].
    """
    n = v.integer("delay", delay, minimum=1)
    a = v.positive("leak", leak)
    if a > 1:
        raise LqgDesignError(f"leak must be in (0, 1], got {leak!r}")
    if n == 1:
        return 1.0 + a
    if n == 2:
        return 1.0
    if a == 1:
        return 2 * math.sin(math.pi / (2 * (2 * n - 1)))

    def phase(w):
        return (n - 1) * w + math.atan2(math.sin(w), math.cos(w) - a) - math.pi

    w = so.brentq(phase, 1e-300, math.pi, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return math.hypot(math.cos(w) - a, math.sin(w))


class _CloseState:
    """The averages, the last ``lag`` measurements and the gains of a running CLOSE update."""

    def __init__(self, p, q_minus, q_plus, setpoint, lag, gains, g_max):
        self.p, self.q_minus, self.q_plus, self.setpoint, self.lag = (p, q_minus, q_plus,
                                                                      setpoint, lag)
        self.gains = gains
        self.g_max = g_max
        self.past = np.zeros((lag, gains.size))     # ring: y_j in row j % lag, j = k-lag..k-1
        self.k = 0
        self.c0 = None
        self.cd = None

    @np.errstate(over="ignore", invalid="ignore")       # statistics of a diverging loop
    def step(self, y) -> np.ndarray:
        """Take the measurement ``y_k`` of every mode; return the gains for frame ``k + 1``."""
        p = self.p
        self.c0 = y * y if self.c0 is None else (1 - p) * self.c0 + p * y * y
        slot = self.k % self.lag                    # holds y_{k-lag}
        if self.k >= self.lag:
            prod = y * self.past[slot]
            self.cd = prod if self.cd is None else (1 - p) * self.cd + p * prod
            rho = np.divide(self.cd, self.c0, out=np.zeros(y.shape), where=self.c0 > 0)
            # a correlation coefficient is in [-1, 1]; statistics that overflowed (NaN, from
            # a diverging loop) leave the gain as it is
            x = np.minimum(np.maximum(rho, -1.0), 1.0) - self.setpoint
            x = np.where(np.isnan(x), 0.0, x)
            g = self.gains * (1 + np.where(x < 0, self.q_minus, self.q_plus) * x)
            self.gains = np.minimum(np.maximum(g, _TINY), self.g_max)
        self.past[slot] = y
        self.k += 1
        return self.gains
