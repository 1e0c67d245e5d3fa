"""Strehl ratio: the figure of merit of the error budget.

Model (design note, "Units and reference figures"):

* high-order wavefront error of rms ``sigma`` (nm): Marechal, ``exp(-(2 pi sigma / lambda)^2)``;
* tip-tilt jitter of ``sigma_tt`` per axis (mas on sky):
  ``1 / (1 + (pi^2 / 2) (sigma_tt / (lambda / D))^2)``, the peak of the diffraction core
  widened by a Gaussian jitter (the core taken as Gaussian);
* the Strehl of the whole loop is their product (independent errors).

Bench estimator: ``SR = max(PSF) / (max(PSF_ref) T)``, with ``T`` the transmission of the
phase plates in the beam (0.85 for two) and the seed's systematic error of 0.83 % (absolute)
reported beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..disturbances import MAS_PER_RAD
from ..errors import LqgDesignError

__all__ = ["BENCH_STREHL_SYSTEMATIC", "PHASE_PLATE_TRANSMISSION", "BenchStrehl",
           "marechal_strehl", "strehl", "strehl_from_psf", "tip_tilt_strehl"]
#: transmission of the bench's two phase plates (design note)
PHASE_PLATE_TRANSMISSION = 0.85
#: systematic error (absolute) of the bench Strehl estimate, from the seed
BENCH_STREHL_SYSTEMATIC = 0.0083


def _nonnegative(name, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float) if v._is_numeric(value) else None
    if arr is None or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise LqgDesignError(f"{name} must be finite and >= 0, got {value!r}")
    return arr


def marechal_strehl(wavefront_rms, *, wavelength) -> np.ndarray:
    """Marechal Strehl ``exp(-(2 pi sigma / lambda)^2)`` of a wavefront error.

    Parameters
    ----------
    wavefront_rms : float or array
        Wavefront rms in nm (>= 0).
    wavelength : float
        Imaging wavelength in m (> 0).
    """
    sigma = _nonnegative("wavefront_rms", wavefront_rms)
    lam = v.positive("wavelength", wavelength)
    with np.errstate(over="ignore"):       # an error of many waves: exp(-inf) = 0, its limit
        return np.exp(-(2 * np.pi * sigma * 1e-9 / lam) ** 2)


def tip_tilt_strehl(variance, *, wavelength, diameter) -> np.ndarray:
    """Strehl of a tip-tilt jitter, ``1 / (1 + (pi^2 / 2) sigma^2 / (lambda / D)^2)``.

    Parameters
    ----------
    variance : float or array
        Residual tip-tilt variance per axis in mas^2 (>= 0), e.g. the output of
        :func:`lqgdesign.residual_variance`.
    wavelength : float
        Imaging wavelength in m (> 0).
    diameter : float
        Telescope diameter in m (> 0).

    Examples
    --------
    At 2200 nm on 38.5 m, ``lambda / D`` is 11.8 mas; a jitter of 3 mas per axis:

    >>> import lqgdesign as lq
    >>> print(f"{lq.analysis.tip_tilt_strehl(9.0, wavelength=2.2e-6, diameter=38.5):.3f}")
    0.758
    """
    var = _nonnegative("variance", variance)
    lam, diam = v.positive("wavelength", wavelength), v.positive("diameter", diameter)
    with np.errstate(over="ignore", under="ignore"):
        lod = np.float64(lam) / np.float64(diam) * MAS_PER_RAD
        lod2 = lod * lod
    if not (np.isfinite(lod2) and lod2 > 0):
        raise LqgDesignError(
            f"wavelength / diameter must give a lambda/D whose square is finite and > 0 in "
            f"mas^2, got {wavelength!r} m / {diameter!r} m = {lod:.3g} mas")
    with np.errstate(over="ignore"):       # a jitter of many lambda/D: 1 / inf = 0, its limit
        return 1.0 / (1.0 + np.pi**2 / 2 * var / lod2)


def strehl(wavefront_rms, tip_tilt_variance, *, wavelength, diameter) -> np.ndarray:
    """Strehl of a residual: Marechal for the high orders times the tip-tilt jitter term.

    Parameters
    ----------
    wavefront_rms : float or array
        High-order wavefront rms in nm (>= 0; tip-tilt excluded).
    tip_tilt_variance : float or array
        Tip-tilt variance per axis in mas^2 (>= 0).
    wavelength : float
        Imaging wavelength in m (> 0).
    diameter : float
        Telescope diameter in m (> 0).
    """
    high = marechal_strehl(wavefront_rms, wavelength=wavelength)
    jitter = tip_tilt_strehl(tip_tilt_variance, wavelength=wavelength, diameter=diameter)
    try:
        np.broadcast_shapes(high.shape, jitter.shape)
    except ValueError:
        raise LqgDesignError(
            f"wavefront_rms and tip_tilt_variance must have broadcastable shapes (one value, or "
            f"one per case), got {high.shape} and {jitter.shape}") from None
    return high * jitter


@dataclass(frozen=True)
class BenchStrehl:
    """A bench Strehl estimate (:func:`strehl_from_psf`).

    Attributes
    ----------
    strehl : float
        ``max(PSF) / (max(PSF_ref) T)``.
    systematic : float
        Its systematic error (absolute), :data:`BENCH_STREHL_SYSTEMATIC`.
    """

    strehl: float
    systematic: float = BENCH_STREHL_SYSTEMATIC

    def __str__(self) -> str:
        return f"SR = {self.strehl:.4f} +- {self.systematic:.4f} (systematic)"


def strehl_from_psf(psf, psf_ref, *, transmission: float = PHASE_PLATE_TRANSMISSION
                    ) -> BenchStrehl:
    """Bench Strehl ``max(PSF) / (max(PSF_ref) T)`` of an image against the reference PSF.

    Both images must be normalised alike (same flux, same pixel scale); ``T`` corrects for
    the phase plates' transmission, which the reference image was taken without.

    Parameters
    ----------
    psf : 2-D array
        The measured PSF image (finite, >= 0, not empty, not all zero).
    psf_ref : 2-D array
        The reference (diffraction-limited) image, of the same shape (finite, >= 0, not
        all zero).
    transmission : float
        Transmission ``T`` of the optics in the measured beam only, in (0, 1].
    """
    peaks = []
    for name, img in (("psf", psf), ("psf_ref", psf_ref)):
        if v._is_numeric(img) and np.ndim(img) != 2:
            raise LqgDesignError(f"{name} must be a 2-D image, got shape {np.shape(img)}")
        arr = v.matrix(name, img)
        if arr.size == 0:
            raise LqgDesignError(f"{name} must be a non-empty image, got shape {arr.shape}")
        if np.any(arr < 0):
            raise LqgDesignError(f"{name} must be >= 0 everywhere (an image)")
        # an image without light has no peak to compare: a dead camera or a closed shutter
        if np.max(arr) <= 0:
            raise LqgDesignError(f"{name} must have a positive peak, got an all-zero image")
        peaks.append(float(np.max(arr)))
    if np.shape(psf) != np.shape(psf_ref):
        raise LqgDesignError(f"psf and psf_ref must have the same shape (same sampling), got "
                             f"{np.shape(psf)} and {np.shape(psf_ref)}")
    t = v.positive("transmission", transmission)
    if t > 1:
        raise LqgDesignError(f"transmission must be in (0, 1], got {transmission!r}")
    with np.errstate(over="ignore"):
        sr = np.float64(peaks[0]) / (np.float64(peaks[1]) * t)
    if not np.isfinite(sr):
        raise LqgDesignError(
            f"psf and psf_ref must be normalised alike: the peak ratio {peaks[0]:.3g} / "
            f"({peaks[1]:.3g} x {t:g}) overflows")
    return BenchStrehl(float(sr))
