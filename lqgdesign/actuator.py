"""Actuator models: the mirror between the command ``u`` and the correction it applies.

An actuator is a continuous-time low-pass of unit DC gain, defined by its -3 dB
bandwidth ``f_b``:

* first order: ``H(s) = 1 / (1 + s / w_b)``, ``w_b = 2 pi f_b``;
* second order: ``H(s) = w_n^2 / (s^2 + 2 zeta w_n s + w_n^2)`` with
  ``w_n = w_b / sqrt(x)``, ``x = 1 - 2 zeta^2 + sqrt((1 - 2 zeta^2)^2 + 1)``
  (the root of ``|H(j w_b)|^2 = 1/2``; ``x = 1`` at ``zeta = 1/sqrt(2)``).
  For ``zeta >= 1`` the two poles are real, ``-p_1`` and ``-p_2 = -p_1 / r``, and the model
  is the cascade of two first-order lags ``p_1 p_2 / ((s + p_1)(s + p_2))``: with
  ``r = (zeta - sqrt(zeta^2 - 1))^2`` and ``u = (w_b / p_1)^2``, ``|H(j w_b)|^2 = 1/2``
  reads ``(1 + u)(1 + r^2 u) = 2``, so ``u = 2 / (1 + r^2 + sqrt((1 + r^2)^2 + 4 r^2))``
  (the stable root). Its ZOH
  equivalent is written in closed form (``a_i = exp(-p_i T)``, ``d = (p_2 - p_1) T``,
  ``c = p_1 T a_1 (1 - exp(-d)) / d``; slow state first)::

      Phi = [[a_1, c], [0, a_2]],   Gamma = [1 - a_1 - c, 1 - a_2]^T,

  which cancels nowhere, however large ``zeta``: as ``zeta -> inf`` the fast pole
  leaves (``p_2 T ~ 4 zeta^2 w_b T``) and the model tends to the first-order one.

In the loop the command ``u_k``, computed at the end of frame ``k``, is held during
frame ``k + 1`` (zero-order hold), and the correction of frame ``k + 1`` is the
mirror position reached at the end of that frame: ``a_k = H_zoh(z) z u_k`` (the
ZOH equivalent ``Phi = exp(A_c T)``, ``Gamma = int_0^T exp(A_c s) ds B_c``, taken
one sample ahead: ``(Phi, Gamma, C_c Phi, C_c Gamma)``). An infinitely fast
actuator gives ``a_k = u_k``, the loop convention's ideal actuator. The frame
average of the position would add about half a frame of lag; this model leaves it
out. An extra delay of ``n`` frames multiplies by ``z^-n``. The stroke limit clips the
command to ``+-stroke`` before the actuator (simulation only: analysis is linear).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from . import _validate as v
from .errors import LqgDesignError

__all__ = ["ACTUATOR_MAX_DELAY", "ACTUATOR_MIN_BANDWIDTH", "ACTUATOR_ORDERS", "Actuator"]

#: orders of the actuator model
ACTUATOR_ORDERS = (1, 2)
#: smallest finite bandwidth, relative to the frame rate, :meth:`Actuator.matrices` accepts:
#: the discrete poles ``exp(-2 pi f_b / fs)`` are stored to an absolute rounding ``eps``, so
#: the unit DC gain is kept to about ``eps fs / (2 pi f_b)`` (measured: 6e-11 at the limit;
#: 1.13 instead of 1 at 1e-14 Hz and 500 Hz, infinite at 1e-20 Hz)
ACTUATOR_MIN_BANDWIDTH = 1e-7
#: largest extra delay in frames (each frame is one more state; a mirror's latency is a frame
#: or two)
ACTUATOR_MAX_DELAY = 100


@dataclass(frozen=True)
class Actuator:
    """A unit-DC-gain actuator model (see the module docstring).

    Parameters
    ----------
    bandwidth : float
        -3 dB bandwidth in Hz of the continuous model (> 0, and at least
        :data:`ACTUATOR_MIN_BANDWIDTH` times the frame rate it is discretised at; ``inf``
        for an ideal, instantaneous actuator).
    order : int
        1 (first-order low-pass) or 2 (second order).
    damping : float
        Damping ratio of the second-order model (finite, > 0; ignored for order 1);
        from 1 up, two real poles (overdamped), tending to the first-order model as
        it grows.
    stroke : float, optional
        Largest command magnitude (> 0), in the units of the mode; None for no limit.
    delay : int
        Extra delay in frames, in [0, :data:`ACTUATOR_MAX_DELAY`], on top of the loop's.
    """

    bandwidth: float
    order: int = 1
    damping: float = 1 / math.sqrt(2)
    stroke: float | None = None
    delay: int = 0

    def __post_init__(self):
        try:
            bw = float(self.bandwidth)
        except (TypeError, ValueError):
            bw = float("nan")
        if not bw > 0:
            raise LqgDesignError(f"bandwidth must be > 0 Hz (inf: ideal), got {self.bandwidth!r}")
        object.__setattr__(self, "bandwidth", bw)
        if (isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer))
                or self.order not in ACTUATOR_ORDERS):
            raise LqgDesignError(f"order must be one of {ACTUATOR_ORDERS}, got {self.order!r}")
        object.__setattr__(self, "damping", v.positive("damping", self.damping))
        if self.stroke is not None:
            object.__setattr__(self, "stroke", v.positive("stroke", self.stroke))
        object.__setattr__(self, "delay", v.integer("delay", self.delay, minimum=0))
        if self.delay > ACTUATOR_MAX_DELAY:
            raise LqgDesignError(f"delay must be an integer in [0, {ACTUATOR_MAX_DELAY}] frames, "
                                 f"got {self.delay!r}")

    @classmethod
    def ideal(cls, *, stroke: float | None = None) -> Actuator:
        """The instantaneous actuator of the loop convention (``a_k = u_k``).

        Parameters
        ----------
        stroke : float, optional
            Largest command magnitude (> 0); None for no limit.
        """
        return cls(math.inf, stroke=stroke)

    @property
    def is_ideal(self) -> bool:
        """True for an instantaneous actuator with no extra delay."""
        return math.isinf(self.bandwidth) and self.delay == 0

    def continuous(self):
        """``(A_c, B_c, C_c)`` of the continuous model (empty for an ideal actuator).

        Second order: for ``zeta < 1`` the states position and velocity over ``w_n``,
        ``A_c = w_n [[0, 1], [-1, -2 zeta]]``, ``B_c = [0, w_n]^T``; from ``zeta = 1`` up
        the cascade ``[[-p_1, p_1], [0, -p_2]]``, ``B_c = [0, p_2]^T`` (module docstring).

        Raises
        ------
        LqgDesignError
            A damping so large that ``p_2`` exceeds the float range (about 1e150): the
            model is then the first-order one to double precision.
        """
        if math.isinf(self.bandwidth):
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
        wb = 2 * math.pi * self.bandwidth
        if self.order == 1:
            return np.array([[-wb]]), np.array([[wb]]), np.array([[1.0]])
        z = self.damping
        if z >= 1:
            p1, p2, _ = self._real_poles()
            if not math.isfinite(p2):
                raise LqgDesignError(
                    f"damping {z:g} puts the fast pole beyond the float range; the actuator "
                    "is the first-order one to double precision: use order=1")
            return (np.array([[-p1, p1], [0.0, -p2]]), np.array([[0.0], [p2]]),
                    np.array([[1.0, 0.0]]))
        b = 1 - 2 * z * z                          # in (-1, 1]: b + hypot(b, 1) >= 0.41
        wn = wb / math.sqrt(b + math.hypot(b, 1.0))
        # states (position, velocity / w_n): every entry of order w_n, where the companion
        # form's w_n^2 made the ZOH lose eps (w_n T)^2 of the DC gain (1e-7 at 1e10 Hz)
        return (wn * np.array([[0.0, 1.0], [-1.0, -2 * z]]), np.array([[0.0], [wn]]),
                np.array([[1.0, 0.0]]))

    def _real_poles(self) -> tuple[float, float, float]:
        """``(p_1, p_2, 1 / q)`` of an overdamped second order (``zeta >= 1``).

        ``q = 1 / (zeta + sqrt(zeta^2 - 1))`` is the small root of ``q^2 - 2 zeta q + 1``,
        computed without the cancellation of ``zeta - sqrt(zeta^2 - 1)`` and without
        squaring ``zeta``; ``p_2 = p_1 / q^2`` is ``inf`` once it leaves the float range.
        """
        z, wb = self.damping, 2 * math.pi * self.bandwidth
        with np.errstate(over="ignore", divide="ignore"):
            big = np.float64(z) * (1.0 + math.sqrt((1.0 - 1.0 / z) * (1.0 + 1.0 / z)))
            r = float(1.0 / big) ** 2                               # p_1 / p_2, in [0, 1]
            rho = r * r
            u = 2.0 / (1.0 + rho + math.sqrt((1.0 + rho) ** 2 + 4.0 * rho))  # (w_b / p_1)^2
            p1 = wb / math.sqrt(u)
            p2 = float(np.float64(p1) / np.float64(r))
        return p1, p2, float(big)

    def discrete(self, *, fs) -> control.StateSpace:
        """The actuator at frame rate ``fs``: a SISO ``control.StateSpace`` from ``u`` to ``a``.

        Parameters
        ----------
        fs : float
            Frame rate in Hz (> 0).
        """
        return control.ss(*self.matrices(fs=fs), 1.0 / fs, inputs=["u"], outputs=["a"],
                          name="actuator")

    def matrices(self, *, fs):
        """``(A, B, C, D)`` of :meth:`discrete`, shaped (n, n), (n, 1), (1, n), (1, 1).

        Parameters
        ----------
        fs : float
            Frame rate in Hz (> 0).
        """
        fs = v.positive("fs", fs)
        if self.bandwidth < ACTUATOR_MIN_BANDWIDTH * fs:
            raise LqgDesignError(
                f"bandwidth must be >= {ACTUATOR_MIN_BANDWIDTH:g} fs = "
                f"{ACTUATOR_MIN_BANDWIDTH * fs:g} Hz at fs = {fs:g} Hz (below it the discrete "
                f"model loses its unit DC gain to rounding), got {self.bandwidth:g}")
        if self.order == 2 and self.damping >= 1 and not math.isinf(self.bandwidth):
            Phi, Gam = self._overdamped_zoh(1.0 / fs)
            Cc, n = np.array([[1.0, 0.0]]), 2
        else:
            Ac, Bc, Cc = self.continuous()
            n = Ac.shape[0]
            M = np.zeros((n + 1, n + 1))
            M[:n, :n], M[:n, n:] = Ac, Bc
            E = sla.expm(M / fs)
            Phi, Gam = E[:n, :n], E[:n, n:]
        A, B, C, D = Phi, Gam, Cc @ Phi, Cc @ Gam if n else np.ones((1, 1))
        for _ in range(self.delay):                 # z^-1: one more state holding the output
            k = A.shape[0]
            A = np.block([[A, np.zeros((k, 1))], [C, np.zeros((1, 1))]])
            B = np.vstack([B, D])
            C, D = np.hstack([np.zeros((1, k)), np.ones((1, 1))]), np.zeros((1, 1))
        if A.size == 0:
            A, B, C = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
        if not all(np.all(np.isfinite(x)) for x in (A, B, C, D)):
            raise LqgDesignError(
                f"bandwidth {self.bandwidth:g} Hz is too large to discretise at fs = {fs:g} Hz; "
                "use inf for an ideal actuator")
        return A, B, C, D

    def _overdamped_zoh(self, T):
        """``(Phi, Gamma)`` of the cascade of two real lags over a frame ``T`` (closed form
        of the module docstring; valid for every damping >= 1, ``p_2`` infinite included)."""
        p1, p2, s = self._real_poles()
        a1, a2 = math.exp(-p1 * T), math.exp(-p2 * T)
        z = self.damping
        # p_2 - p_1 = w_n (s - 1/s) = 2 w_n sqrt(zeta^2 - 1), w_n = p_1 s
        with np.errstate(over="ignore"):
            d = float(np.float64(2 * p1 * T) * np.float64(s)
                      * np.float64(math.sqrt((z - 1) * (z + 1))))
        phi1 = 1.0 if d == 0 else (-math.expm1(-d) / d if math.isfinite(d) else 0.0)
        c = p1 * T * a1 * phi1                      # the slow state's pull from the fast one
        Phi = np.array([[a1, c], [0.0, a2]])
        Gam = np.array([[-math.expm1(-p1 * T) - c], [-math.expm1(-p2 * T)]])
        return Phi, Gam

    def response(self, freqs, *, fs) -> np.ndarray:
        """Complex frequency response ``a / u`` of :meth:`discrete` at ``freqs`` (Hz).

        Parameters
        ----------
        freqs : array
            Frequencies in Hz, in [0, fs/2].
        fs : float
            Frame rate in Hz (> 0).
        """
        fs = v.positive("fs", fs)
        f = v.frequencies(freqs, fs)
        sys = self.discrete(fs=fs)
        return np.asarray(sys(np.exp(2j * np.pi * f / fs))).reshape(f.shape)
