"""Atmospheric Zernike modes beyond tip-tilt: variances and frozen-flow temporal PSDs.

Modes are Noll's (R. J. Noll 1976, JOSA 66, 207): index ``j >= 2``, radial order ``n``,
azimuthal order ``m``, ``Z_j = sqrt(n + 1) R_n^m(r)`` for ``m = 0`` and
``sqrt(2 (n + 1)) R_n^m(r) cos(m theta)`` (even ``j``) or ``sin(m theta)`` (odd ``j``),
unit rms on a circular pupil of diameter ``D`` (no central obstruction here; the tip-tilt
model :class:`AtmosphericTilt` has one). Their Fourier transforms give the filter

    |Q_j(k)|^2 = (n + 1) [2 J_{n+1}(pi D k) / (pi D k)]^2 A_j(theta_k),
    A_j = 1 (m = 0),  2 cos^2(m theta_k) (even j),  2 sin^2(m theta_k) (odd j).

Variance (phase, rad^2 at the wavelength of ``r0``), von Karman spectrum
``W(k) = c r0^(-5/3) (k^2 + 1/L0^2)^(-11/6)``, ``c`` = :data:`VK_CONSTANT`::

    sigma_j^2 = c (D / r0)^(5/3) int_0^inf 2 pi y (y^2 + (D/L0)^2)^(-11/6)
                (n + 1) [2 J_{n+1}(pi y) / (pi y)]^2 dy,

which for an infinite outer scale is Noll's closed form :func:`noll_variance`.

Temporal PSD under frozen flow (J.-M. Conan, G. Rousset and P.-Y. Madec 1995, JOSA A 12,
1559): a layer of speed ``v`` blowing at angle ``psi`` from the x (tip) axis, ``f = k_par v``,
one-sided::

    S_j(f) = c (D / r0)^(5/3) (D / v) [G_n(q) +- cos(2 m psi) H_nm(q)],   q = f D / v,
    G_n(q)  = 4 int_0^inf (u + (D/L0)^2)^(-11/6) F_n(sqrt(u)) dx,
    F_n(y)  = (n + 1) [2 J_{n+1}(pi y) / (pi y)]^2,
    H_nm(q) = the same with the factor cos(2 m atan(x / q)),   u = q^2 + x^2,

``+`` for even ``j``, ``-`` for odd ``j``, ``H = 0`` for ``m = 0`` (the ``sin 2m psi`` term
is odd in ``x`` and vanishes); layers add with their Cn2 weights. ``G`` and ``H`` are
integrated (trapezoid, nodes resolving the ``1/q`` scale and the Bessel oscillation) on
``q`` in ``[1e-4, 100]`` at 160 points per decade (the single-layer notches need it:
half-decade band powers are then within 0.7 % of a 320-point table, and within 2.2 % of
:class:`AtmosphericTilt` for tip-tilt on the ESO 35-layer profile, 3.2 % for one layer),
interpolated log-log, and continued by power laws: above ``q = 100`` the Kolmogorov
``q^(-17/3)`` (Conan et al. 1995, all radial orders), its constant the mean over the last
half-decade (the Bessel ripple averages out); below ``1e-4`` the slope of the first two
points (flat for a finite outer scale; ``q^(-2/3)`` for tip-tilt and flat above for an
infinite one).

Units: wavefront nm (phase times ``lambda_r0 / 2 pi``), PSDs one-sided in nm^2/Hz.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.special import gamma, jv

from .. import _validate as v
from ..errors import LqgDesignError
from ..models import Psd
from ._atmosphere import ELT_DIAMETER, VK_CONSTANT, Atmosphere, _temporal_freqs
from ._psd_series import DEFAULT_GRID, fft_grid, sampled_psd

__all__ = ["NOLL_RESIDUALS", "ModalAtmosphere", "noll_indices", "noll_residual", "noll_variance"]

#: Noll (1976) Table IV: ``Delta_J`` for J = 1 .. 21, (D/r0)^(5/3) rad^2 (Kolmogorov)
NOLL_RESIDUALS = (1.0299, 0.582, 0.134, 0.111, 0.0880, 0.0648, 0.0587, 0.0525, 0.0463, 0.0401,
                  0.0377, 0.0352, 0.0328, 0.0304, 0.0279, 0.0267, 0.0255, 0.0243, 0.0232,
                  0.0220, 0.0208)

_Q_LO, _Q_HI, _PER_DECADE = 1e-4, 100.0, 160


def noll_indices(j) -> tuple[int, int]:
    """Radial and azimuthal orders ``(n, m)`` of Noll's mode ``j`` (>= 1).

    Parameters
    ----------
    j : int
        Noll index (1 piston, 2 and 3 tip and tilt, 4 defocus, 5 and 6 astigmatism, ...).

    Examples
    --------
    >>> from lqgdesign.disturbances import noll_indices
    >>> [noll_indices(j) for j in (2, 3, 4, 5, 6, 7, 11)]
    [(1, 1), (1, 1), (2, 0), (2, 2), (2, 2), (3, 1), (4, 0)]
    """
    j = v.integer("j", j, minimum=1)
    n = int((np.sqrt(8 * (j - 1) + 1) - 1) // 2)
    p = j - n * (n + 1) // 2                      # 1 .. n + 1 within the radial order
    k = n % 2
    return n, 2 * ((p + k) // 2) - k


def noll_variance(j) -> float:
    """Variance of Noll's coefficient ``a_j`` in Kolmogorov turbulence, in ``(D/r0)^(5/3)`` rad^2.

    Noll (1976, eq. A2 with ``i = j``)::

        c 2^(-5/3) (n + 1) pi^(8/3) Gamma(14/3) Gamma(n - 5/6)
        / (Gamma(17/6)^2 Gamma(n + 23/6)),     c = 0.0229 (VK_CONSTANT).

    Parameters
    ----------
    j : int
        Noll index (>= 2; piston's variance is infinite).

    Examples
    --------
    Tip (and tilt): 0.449 ``(D/r0)^(5/3)`` (design note).

    >>> from lqgdesign.disturbances import noll_variance
    >>> print(f"{noll_variance(2):.3f}")
    0.449
    """
    n, _ = noll_indices(v.integer("j", j, minimum=2))
    return float(VK_CONSTANT * 2 ** (-5 / 3) * (n + 1) * np.pi ** (8 / 3) * gamma(14 / 3)
                 * gamma(n - 5 / 6) / (gamma(17 / 6) ** 2 * gamma(n + 23 / 6)))


def noll_residual(n_corrected) -> float:
    """Noll's ``Delta_J``: the Kolmogorov phase variance left after removing modes 1..J,
    in ``(D/r0)^(5/3)`` rad^2 (the fitting error of a perfect corrector of ``J`` modes).

    Noll's Table IV (:data:`NOLL_RESIDUALS`) up to ``J = 21``, and his asymptote
    ``0.2944 J^(-sqrt(3)/2)`` above (1976, eq. 4; 1.5 % above the table at ``J = 21``).
    (Subtracting the closed-form variances from ``Delta_1`` instead would carry their
    0.2 % differences from the table into a small remainder.)

    Parameters
    ----------
    n_corrected : int
        ``J``, the number of modes removed counting piston (>= 1).

    Examples
    --------
    >>> from lqgdesign.disturbances import noll_residual
    >>> print(f"{noll_residual(3):.3f}")
    0.134
    """
    J = v.integer("n_corrected", n_corrected, minimum=1)
    if J > len(NOLL_RESIDUALS):
        return float(0.2944 * J ** (-np.sqrt(3) / 2))
    return NOLL_RESIDUALS[J - 1]


@dataclass(frozen=True, eq=False)
class ModalAtmosphere:
    """Zernike modes ``j >= 2`` of the turbulence on a circular pupil, in nm of wavefront.

    Parameters
    ----------
    modes : sequence of int
        Noll indices (>= 2), in the order of the outputs.
    atmosphere : Atmosphere
        Turbulence conditions (``r0`` along the line of sight, ``L0``, the profile).
    diameter : float
        Pupil diameter in m (> 0).
    """

    modes: tuple = (2, 3)
    atmosphere: Atmosphere = field(default_factory=Atmosphere)
    diameter: float = ELT_DIAMETER

    def __post_init__(self):
        js = tuple(v.integer("modes", j, minimum=2) for j in np.atleast_1d(
            np.asarray(self.modes, dtype=object)))
        if not js:
            raise LqgDesignError("modes must hold at least one Noll index >= 2")
        object.__setattr__(self, "modes", js)
        if not isinstance(self.atmosphere, Atmosphere):
            raise LqgDesignError(
                f"atmosphere must be an Atmosphere, got {type(self.atmosphere).__name__}")
        object.__setattr__(self, "diameter", v.positive("diameter", self.diameter))

    @property
    def n_modes(self) -> int:
        """Number of modes."""
        return len(self.modes)

    @property
    def _scale(self) -> float:
        """``c (D / r0)^(5/3)`` times ``(lambda_r0 / 2 pi)^2`` in nm^2."""
        atm = self.atmosphere
        nm_per_rad = atm.wavelength / (2 * np.pi) * 1e9
        return VK_CONSTANT * (self.diameter / atm.r0_los()) ** (5 / 3) * nm_per_rad**2

    @property
    def _beta(self) -> float:
        return self.diameter / self.atmosphere.L0

    def variance(self) -> np.ndarray:
        """Variance of each mode, nm^2 (the radial integral of the module docstring)."""
        out = []
        for j in self.modes:
            n, _ = noll_indices(j)
            y = _radial_nodes(self._beta)
            integrand = 2 * np.pi * y * (y**2 + self._beta**2) ** (-11 / 6) * _filter(n, y)
            out.append(np.trapezoid(integrand, y))
        return self._scale * np.array(out)

    def psd(self, freqs) -> np.ndarray:
        """One-sided temporal PSD of each mode, shape (n_freqs, n_modes), nm^2/Hz.

        Continuous time, before frame averaging and sampling.

        Parameters
        ----------
        freqs : array_like
            Frequencies in Hz, 1-D, finite and >= 0 (> 0 for an infinite outer scale).
        """
        f = _temporal_freqs(freqs, self.atmosphere)
        prof, D = self.atmosphere.profile, self.diameter
        out = np.zeros((f.size, self.n_modes))
        orders = [noll_indices(j) for j in self.modes]
        for w, speed, psi in zip(prof.weights, prof.wind_speed,
                                 np.radians(prof.wind_direction), strict=True):
            q = f * D / speed
            # G_n and H_nm at this layer's q, once for all the modes that share them
            kernels = {nm: _kernel_eval(q, *nm, self._beta)
                       for nm in {(n, 0) for n, _ in orders} | set(orders)}
            for col, (j, (n, m)) in enumerate(zip(self.modes, orders, strict=True)):
                g = kernels[(n, 0)]
                if m:
                    sign = 1.0 if j % 2 == 0 else -1.0
                    g = g + sign * np.cos(2 * m * psi) * kernels[(n, m)]
                out[:, col] += w * D / speed * g
        return self._scale * out

    def sampled_psd(self, *, fs, n_grid: int = DEFAULT_GRID, n_alias: int = 4) -> Psd:
        """PSD of the frame-averaged modes sampled at ``fs`` (what the loop sees), nm^2/Hz.

        See :func:`lqgdesign.disturbances.sampled_psd`; needs a finite ``L0``.

        Parameters
        ----------
        fs : float
            Frame rate in Hz (> 0).
        n_grid : int
            Points per period of the frequency grid (even, >= 2).
        n_alias : int
            Folded bands kept on each side of ``[0, fs/2]`` (>= 0).
        """
        fs = v.positive("fs", fs)
        if self.atmosphere.L0 == np.inf:
            raise LqgDesignError("L0 must be finite for a sampled PSD (it diverges at 0 Hz)")
        f = fft_grid(fs=fs, n_grid=n_grid)
        return Psd(f, sampled_psd(self.psd, f, fs=fs, n_alias=n_alias), fs)


def _filter(n, y):
    """``(n + 1) [2 J_{n+1}(pi y) / (pi y)]^2``, its limit at 0 (1 for n = 0, else 0)."""
    y = np.asarray(y, dtype=float)
    z = np.pi * np.where(y > 0, y, 1.0)
    out = (n + 1) * (2 * jv(n + 1, z) / z) ** 2
    return np.where(y > 0, out, 1.0 if n == 0 else 0.0)


def _radial_nodes(beta):
    """Nodes in ``y = D k`` resolving the outer scale, the core and the Bessel tail; from
    ``1e-12`` for an infinite outer scale (the integrand goes as ``y^(-2/3)`` for tip-tilt:
    what lies below is ``3 y^(1/3)``, 1e-4 relative)."""
    lo = 1e-6 * beta if beta > 0 else 1e-12
    return np.unique(np.concatenate([np.geomspace(lo, 4.0, 4000),
                                     np.linspace(4.0, 400.0, 40001)]))


@lru_cache(maxsize=64)
def _kernels(n, beta):
    """``(q grid, {m: values})``: ``G_n`` (key 0) and ``H_nm`` for every ``m > 0`` of radial
    order ``n`` (module docstring). They share their nodes and the Bessel factor, the costly
    part, which is evaluated once per node set."""
    q_grid = np.geomspace(_Q_LO, _Q_HI, int(round(_PER_DECADE * np.log10(_Q_HI / _Q_LO))) + 1)
    ms = [m for m in range(n % 2, n + 1, 2) if m]
    vals = {m: np.empty(q_grid.size) for m in [0, *ms]}
    for i, q in enumerate(q_grid):
        # geometric nodes for the 1/q (or outer-scale) core, then a step of 0.05 in x
        # (40 per period of the Bessel factor's oscillation) out to where u^(-10/3) has
        # fallen below 1e-8 of its peak
        s = max(q, beta, 1e-3)
        top = 6 * s + 60.0
        x = np.unique(np.concatenate([[0.0], np.geomspace(1e-4 * s, max(10 * s, 2.0), 600),
                                      np.linspace(0.0, top, int(top / 0.05) + 1)]))
        u = q * q + x * x
        h = (u + beta * beta) ** (-11 / 6) * _filter(n, np.sqrt(u))
        vals[0][i] = 4 * np.trapezoid(h, x)
        if ms:
            angle = np.arctan2(x, q)
        for m in ms:
            vals[m][i] = 4 * np.trapezoid(h * np.cos(2 * m * angle), x)
    return q_grid, vals


def _kernel(n, m, beta):
    """``(q grid, values)`` of ``G_n`` (m = 0) or ``H_nm`` (module docstring)."""
    q_grid, vals = _kernels(n, beta)
    return q_grid, vals[m]


def _kernel_eval(q, n, m, beta):
    """``G_n(q)`` (m = 0) or ``H_nm(q)``, interpolated and continued (module docstring)."""
    q_grid, vals = _kernel(n, m, float(beta))
    q = np.asarray(q, dtype=float)
    log_q = np.log(np.clip(q, q_grid[0], q_grid[-1]))
    # log-log interpolation where the kernel keeps one sign (G always; H mostly)
    pos = np.all(vals > 0)
    out = (np.exp(np.interp(log_q, np.log(q_grid), np.log(vals))) if pos
           else np.interp(log_q, np.log(q_grid), vals))
    hi = q > q_grid[-1]
    if np.any(hi):
        tail = q_grid >= q_grid[-1] / np.sqrt(10)
        const = np.mean(vals[tail] * q_grid[tail] ** (17 / 3))
        out[hi] = const * q[hi] ** (-17 / 3)
    lo = (q < q_grid[0]) & (q > 0)
    if np.any(lo) and pos:
        slope = np.log(vals[1] / vals[0]) / np.log(q_grid[1] / q_grid[0])
        out[lo] = vals[0] * (q[lo] / q_grid[0]) ** slope
    elif np.any(lo):
        out[lo] = vals[0]
    out[q == 0] = vals[0]
    return out
