"""Tip-tilt measurement noise of a modulated pyramid WFS versus guide-star magnitude.

Photons detected per frame (all four pupil images)::

    N = F0 * dlambda * 10^(-0.4 m) * A * tau / fs,     A = pi/4 D^2 (1 - eps^2)

Normalised tilt signal of a circularly modulated pyramid in its linear regime
(geometric optics, tilt ``alpha`` smaller than the modulation radius
``r_mod``; Ragazzoni 1996, J. Mod. Opt. 43, 289; Verinaud 2004, Opt. Commun.
233, 27): ``s = (2 / pi) arcsin(alpha / r_mod) ~ 2 alpha / (pi r_mod)``. The
global tilt is the average over the ``n_sub`` sub-apertures of the pupil
images, so its signal noise is that of one normalised difference over all the
photons (quad-cell law, e.g. Rousset 1999 in "Adaptive Optics in Astronomy",
ch. 5)::

    var(s) = F^2 / N + n_pix sigma_ro^2 / N^2,    n_pix = 4 (pi/4) n_sub^2 (1 - eps^2)

with ``F^2`` the excess-noise factor (variance multiplier of photon noise:
2 for an EMCCD at high gain, 1 for a CCD or CMOS) and ``sigma_ro`` the read
noise per pixel. The angle noise per axis is ``var(alpha) = (pi r_mod / 2)^2 var(s)``,
``r_mod = modulation * lambda / D``: it goes as ``1 / N`` while photon noise
dominates and as ``1 / N^2`` (read-noise floor) at faint magnitudes.

The defaults are nominal values for the MICADO SCAO pyramid, assumed here (not
measured); set ``calibration = (magnitude, rms_mas)`` to scale the whole curve
by one factor so that it passes through a measured point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..errors import LqgDesignError
from ._atmosphere import ELT_DIAMETER, MAS_PER_RAD
from ._modal import noll_indices

__all__ = ["PyramidNoise"]

#: Magnitudes accepted (a guard against unit mistakes, e.g. a flux passed as a magnitude).
MAGNITUDE_RANGE = (-5.0, 25.0)


@dataclass(frozen=True)
class PyramidNoise:
    """Noise model of a modulated pyramid WFS on tip-tilt (every constant a parameter).

    Parameters
    ----------
    zero_point : float
        Photon flux density of a magnitude-0 star in the sensing band,
        photons/s/m^2/nm (> 0). Default 7.0e7: Vega R band, ``f_lambda = 2.18e-9``
        erg/s/cm^2/A at 641 nm (Bessell, Castelli & Plez 1998, A&A 333, 231,
        table A2) divided by ``h c / lambda``.
    bandwidth : float
        Sensing bandwidth in nm (> 0). Default 300 (about 600-900 nm).
    wavelength : float
        Central sensing wavelength in m (> 0), for the modulation radius. Default 700 nm.
    throughput : float
        End-to-end transmission including detector QE, in (0, 1]. Default 0.3 (assumed).
    diameter : float
        Pupil diameter in m (> 0). Default 38.5 (ELT).
    obstruction : float
        Central obstruction ratio, in [0, 1). Default 0.28 (ELT).
    fs : float
        Frame rate in Hz (> 0). Default 500.
    modulation : float
        Modulation radius in lambda/D (> 0). Default 4 (assumed).
    read_noise : float
        Detector read noise, electrons rms per pixel per frame (>= 0). Default 0.3 (assumed).
    excess_noise : float
        Excess-noise factor ``F^2`` (>= 1), multiplying the photon-noise variance. Default 2
        (EMCCD at high gain).
    n_subapertures : int
        Sub-apertures across the pupil diameter (>= 1). Default 96 (assumed).
    calibration : (magnitude, rms_mas) or None
        If given, the noise rms per axis at that magnitude (mas, > 0; magnitude in
        [-5, 25]); the model is scaled by one constant to pass through it. Default None.
    """

    zero_point: float = 7.0e7
    bandwidth: float = 300.0
    wavelength: float = 700e-9
    throughput: float = 0.3
    diameter: float = ELT_DIAMETER
    obstruction: float = 0.28
    fs: float = 500.0
    modulation: float = 4.0
    read_noise: float = 0.3
    excess_noise: float = 2.0
    n_subapertures: int = 96
    calibration: tuple[float, float] | None = None

    def __post_init__(self):
        for name in ("zero_point", "bandwidth", "wavelength", "diameter", "fs", "modulation"):
            object.__setattr__(self, name, v.positive(name, getattr(self, name)))
        tau = v.positive("throughput", self.throughput)
        if tau > 1:
            raise LqgDesignError(f"throughput must be in (0, 1], got {tau:g}")
        object.__setattr__(self, "throughput", tau)
        eps = v.positive("obstruction", self.obstruction, allow_zero=True)
        if eps >= 1:
            raise LqgDesignError(f"obstruction must be in [0, 1), got {eps:g}")
        object.__setattr__(self, "obstruction", eps)
        object.__setattr__(self, "read_noise",
                           v.positive("read_noise", self.read_noise, allow_zero=True))
        f2 = v.positive("excess_noise", self.excess_noise)
        if f2 < 1:
            raise LqgDesignError(f"excess_noise must be >= 1 (a variance factor), got {f2:g}")
        object.__setattr__(self, "excess_noise", f2)
        object.__setattr__(self, "n_subapertures",
                           v.integer("n_subapertures", self.n_subapertures, minimum=1))
        if self.calibration is not None:
            try:
                mag, rms = self.calibration
            except (TypeError, ValueError):
                raise LqgDesignError(
                    f"calibration must be (magnitude, rms_mas) or None, got {self.calibration!r}"
                ) from None
            object.__setattr__(self, "calibration",
                               (_magnitude(mag, "calibration magnitude"),
                                v.positive("calibration rms", rms)))

    @property
    def n_pixels(self) -> float:
        """Pixels read in the four pupil images: ``4 (pi/4) n_sub^2 (1 - eps^2)``."""
        return np.pi * self.n_subapertures**2 * (1 - self.obstruction**2)

    def photons(self, magnitude) -> np.ndarray:
        """Photons detected per frame for the given magnitude(s).

        Parameters
        ----------
        magnitude : float or array_like
            Guide-star magnitude(s) in the sensing band, finite and in [-5, 25].
        """
        m = _magnitude(magnitude)
        area = np.pi / 4 * self.diameter**2 * (1 - self.obstruction**2)
        return (self.zero_point * self.bandwidth * 10 ** (-0.4 * m) * area * self.throughput
                / self.fs)

    def variance(self, magnitude) -> np.ndarray:
        """Noise variance per axis per frame, mas^2, at the given magnitude(s).

        Parameters
        ----------
        magnitude : float or array_like
            Guide-star magnitude(s) in the sensing band, finite and in [-5, 25].
        """
        var = self._model(magnitude)
        if self.calibration is not None:
            mag, rms = self.calibration
            var = var * (rms**2 / self._model(mag))
        return var

    def modal_variance(self, magnitude, modes) -> np.ndarray:
        """Noise variance per frame of Noll modes, nm^2 of wavefront, shape (n_modes,).

        From the tilt noise (:meth:`variance`, ``alpha = 4 a / D``) by a propagation law
        in the radial order ``n``: below the modulation radius the modulated pyramid
        measures slopes (Verinaud 2004), and the noise of a slope sensor on a Zernike
        mode falls as ``(n + 1)^-2`` (Rigaut & Gendron 1992, A&A 261, 677); beyond it,
        where ``(n + 1) / 2`` cycles per pupil exceed ``modulation`` (lambda/D), the
        pyramid measures the phase itself and the noise is the same on every mode::

            var_j = var(a_tip) (2 / min(n + 1, max(2 modulation, 2)))^2.

        An order-of-magnitude model (the pyramid's exact sensitivity curve depends on
        its optics); it keeps tip-tilt exactly at :meth:`variance`.

        Parameters
        ----------
        magnitude : float
            Guide-star magnitude in the sensing band, finite and in [-5, 25].
        modes : sequence of int
            Noll indices (>= 2).
        """
        tilt = float(self.variance(float(_magnitude(magnitude))))
        a_tip = tilt / MAS_PER_RAD**2 * (self.diameter / 4) ** 2 * 1e18
        orders = np.array([noll_indices(v.integer("modes", j, minimum=2))[0]
                           for j in np.atleast_1d(np.asarray(modes, dtype=object))])
        if orders.size == 0:
            raise LqgDesignError("modes must hold at least one Noll index >= 2")
        # the cap is never below tip-tilt's n + 1 = 2, so tip-tilt keeps var(a_tip)
        return a_tip * (2.0 / np.minimum(orders + 1, max(2 * self.modulation, 2.0))) ** 2

    def series(self, n_steps, magnitude, *, seed=None) -> np.ndarray:
        """White Gaussian noise to add to tip and tilt measurements, shape (n_steps, 2), mas.

        Parameters
        ----------
        n_steps : int
            Number of frames (>= 1).
        magnitude : float
            Guide-star magnitude in the sensing band, one value, finite and in [-5, 25].
        seed : None, int or numpy.random.Generator
            Source of the random draws: None (fresh entropy), a non-negative integer
            seed, or a generator (used as it is).
        """
        n_steps = v.integer("n_steps", n_steps, minimum=1)
        sigma = np.sqrt(float(self.variance(float(_magnitude(magnitude)))))
        return sigma * v.rng(seed).standard_normal((n_steps, 2))

    def _model(self, magnitude):
        n = self.photons(magnitude)
        var_s = self.excess_noise / n + self.n_pixels * self.read_noise**2 / n**2
        r_mod = self.modulation * self.wavelength / self.diameter * MAS_PER_RAD
        return (np.pi * r_mod / 2) ** 2 * var_s


def _magnitude(value, name: str = "magnitude"):
    if not v._is_numeric(value):
        raise LqgDesignError(f"{name} must be a real number or array, got {value!r}")
    m = np.asarray(value, dtype=float)
    lo, hi = MAGNITUDE_RANGE
    if not np.all(np.isfinite(m)) or np.any(m < lo) or np.any(m > hi):
        raise LqgDesignError(f"{name} must be finite and in [{lo:g}, {hi:g}], got {value!r}")
    return m if m.ndim else float(m)
