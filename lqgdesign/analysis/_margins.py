"""Stability and stability margins, from the frequency response of the open loop.

For each mode of a decoupled controller, ``L(f) = og z^{-delay} C(z)`` is
evaluated on a dense grid from 0 to fs/2 and every crossing is refined by
root finding on the state-space response:

* gain margins: the loop stays stable when the optical gain is scaled by a
  factor ``k`` in ``(gain_margin_lower, gain_margin_upper)``; the bounds are
  ``1 / |L|`` at the phase crossovers (``L`` real and negative), and are checked
  against the closed-loop eigenvalues;
* phase margin: the smallest rotation of ``L`` (lead or lag) that puts a gain
  crossover ``|L| = 1`` on -1, ``|180 deg + arg L|`` wrapped, smallest over crossovers;
* delay margin: the smallest extra delay (s) that puts a crossover on -1,
  ``lag / (2 pi f_c)`` with ``lag = (arg L + 180 deg) mod 360 deg``;
* modulus margin: ``min_f |1 + L(f)|``, the distance of the Nyquist locus to -1.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import brentq, minimize_scalar

from .._linalg import Response
from ..controllers._base import controller_matrices, is_decoupled, mode_matrices
from ..errors import LqgDesignError
from ..loop import Loop, require_loop
from ._closed_loop import closed_loop_matrices

__all__ = ["Margins", "is_stable", "margins"]


@dataclass(frozen=True)
class Margins:
    """Stability margins of one mode's loop (see the module docstring).

    ``gain_margin_upper`` is ``inf`` and ``gain_margin_lower`` 0 when no phase
    crossover limits them; ``phase_margin_deg`` and ``delay_margin_s`` are ``inf``
    without gain crossover. ``stable`` refers to the nominal loop; the margins
    of an unstable loop are reported as NaN.

    Attributes
    ----------
    stable : bool
        Whether the nominal closed loop is stable.
    gain_margin_upper, gain_margin_lower : float
        Factors on the optical gain at which the loop becomes unstable.
    phase_margin_deg : float
        Phase margin in degrees.
    crossover_hz : float
        Gain-crossover frequency of the phase margin, Hz.
    delay_margin_s, delay_margin_frames : float
        Smallest extra delay that destabilises the loop, in seconds and frames.
    modulus_margin : float
        ``min_f |1 + L(f)|``.
    """

    stable: bool
    gain_margin_upper: float
    gain_margin_lower: float
    phase_margin_deg: float
    crossover_hz: float
    delay_margin_s: float
    delay_margin_frames: float
    modulus_margin: float

    @property
    def og_range(self) -> tuple[float, float]:
        """Interval of OG scaling factors keeping the loop stable."""
        return (self.gain_margin_lower, self.gain_margin_upper)


def is_stable(controller, loop: Loop) -> bool:
    """True when the closed loop's spectral radius is below 1.

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    """
    return closed_loop_matrices(controller, loop).stable


def margins(controller, loop: Loop, *, n_grid: int = 20001) -> list[Margins]:
    """Margins of each mode, one :class:`Margins` per mode.

    Parameters
    ----------
    controller : control.StateSpace
        Decoupled discrete controller from ``y`` to ``u`` at the loop rate.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    n_grid : int
        Points of the uniform frequency grid on which crossings are bracketed
        (a quarter as many log-spaced points are added).

    Raises
    ------
    LqgDesignError
        If the controller couples modes (margins are then not per-loop quantities).
    """
    require_loop(loop)
    A, B, C, D = controller_matrices(controller, fs=loop.fs)
    if not is_decoupled(controller):
        raise LqgDesignError("controller must be decoupled across modes for per-mode margins")
    m = D.shape[0]
    og = loop.og_vector(m)
    out = []
    for i in range(m):
        sub = Loop(loop.fs, loop.delay, og[i])
        sisoc = mode_matrices(A, B, C, D, i)
        out.append(_siso_margins(sisoc, sub, n_grid))
    return out


def _siso_margins(mats, loop: Loop, n_grid: int, response=Response) -> Margins:
    """Margins of one mode's loop ``(A, b, c, d)``; ``response(A, b, c, d)`` factorises the
    controller once (:class:`~lqgdesign._linalg.Response`), and the grid and every root-finder
    evaluation of ``L(f) = og z^{-delay} C(z)`` reuse that factorisation."""
    fs, og, dl = loop.fs, float(loop.og), loop.delay
    ctrl = control.ss(*mats, 1.0 / fs)
    stable = closed_loop_matrices(ctrl, loop).stable
    H = response(*mats)

    def L(f):
        # the grid, vectorised over the frequencies
        z = np.exp(2j * np.pi * np.atleast_1d(f) / fs)
        return og * z ** (-dl) * H.siso(z)

    def L1(x):
        # one frequency, for the root finders
        z = np.exp(2j * np.pi * float(x) / fs)
        return og * z ** (-dl) * complex(H.at(z)[0, 0])

    f = np.unique(np.concatenate([np.linspace(0, fs / 2, n_grid),
                                  np.geomspace(fs * 1e-7, fs / 2, n_grid // 4)]))
    with np.errstate(divide="ignore", invalid="ignore"):
        Lf = L(f)
    ok = np.isfinite(Lf)
    f, Lf = f[ok], Lf[ok]

    def root(g, values, j):
        # brentq on [f_j, f_j+1] given the grid's values of opposite signs at the ends: the
        # one-point route differs from the grid's by rounding, which decides the sign where
        # g is ~0 at a grid point (Im L at fs/2 for a real controller)
        a, b, ga, gb = f[j], f[j + 1], values[j], values[j + 1]
        return brentq(lambda x: ga if x == a else gb if x == b else g(x), a, b,
                      xtol=1e-12 * fs)

    def crossings(values):
        idx = np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]
        return idx

    # phase crossovers: Im L = 0 with Re L < 0, plus the real end points
    ks = []
    for j in crossings(Lf.imag):
        fc = root(lambda x: L1(x).imag, Lf.imag, j)
        val = L1(fc)
        if val.real < 0:
            ks.append(-1.0 / val.real)
    for end in (0, -1):
        if abs(Lf[end].imag) <= 1e-12 * max(abs(Lf[end]), 1e-300) and Lf[end].real < 0:
            ks.append(-1.0 / Lf[end].real)
    upper = min((k for k in ks if k > 1.0), default=np.inf)
    lower = max((k for k in ks if k < 1.0), default=0.0)

    # gain crossovers: the phase lag in [0, 2 pi) that would put L(fc) on -1
    mag = np.abs(Lf) - 1.0
    pm, fcross, dm = np.inf, np.nan, np.inf
    for j in crossings(mag):
        fc = root(lambda x: abs(L1(x)) - 1.0, mag, j)
        lag = (np.angle(L1(fc)) + np.pi) % (2 * np.pi)
        if min(lag, 2 * np.pi - lag) < np.radians(pm):
            pm, fcross = float(np.degrees(min(lag, 2 * np.pi - lag))), float(fc)
        if fc > 0:
            dm = min(dm, lag / (2 * np.pi * fc))

    # modulus margin: grid minimum, refined
    dist = np.abs(1.0 + Lf)
    j = int(np.argmin(dist))
    lo, hi = f[max(j - 1, 0)], f[min(j + 1, f.size - 1)]
    mm = float(dist[j])
    if hi > lo:
        res = minimize_scalar(lambda x: abs(1.0 + L1(x)), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-10 * fs})
        mm = min(mm, float(res.fun))
    if not stable:
        nan = float("nan")
        return Margins(False, nan, nan, nan, nan, nan, nan, mm)
    return Margins(True, float(upper), float(lower), pm, fcross, float(dm), float(dm * fs), mm)
