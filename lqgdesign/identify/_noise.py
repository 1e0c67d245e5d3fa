"""White measurement-noise floor of POL telemetry, per mode.

The POL sequence is ``p = d + w`` with ``w`` white of variance ``sigma_w^2``, whose
one-sided PSD is flat at ``2 sigma_w^2 / fs``. Tip-tilt disturbances (turbulence,
windshake) fall steeply with frequency, so at high frequency the PSD of ``p`` is
the noise floor except at a few narrow vibration peaks. The estimate is

    sigma_w^2 = (fs / 2) * median_{f in band} S_p(f) / b,

with ``S_p`` Welch's PSD estimate (:func:`lqgdesign.telemetry.welch_psd`: Hann
window, 50 % overlap, segments of 256 samples or an eighth of the record, rounded
down to even, mean removed; the bins at 0 and ``fs/2`` are not used) and
``b = median(chi2_nu) / nu`` the median bias of a PSD bin with
``nu = 2 n_segments`` degrees of freedom (P. D. Welch, IEEE Trans. Audio
Electroacoust. 15 (1967) 70; P. Stoica and R. Moses, *Spectral Analysis of
Signals*, 2005, ch. 2). The median, not the mean, makes a few bins taken by
vibration peaks (e.g. 200 Hz at fs = 500 Hz) harmless.

The band: with ``fmin`` given, the median is over ``[fmin, fs/2)`` and ``b`` is
the median bias above. Without it, the bins of ``[fs/8, fs/2)`` are cut into
(up to) six equal bands of an odd number of bins and the smallest band median
is kept: disturbance power adds to the floor, never removes from it, so the
lowest band is the one least lifted by the disturbance (the tail of the
low-frequency part, the broad skirts of strong vibrations). The minimum of
medians is biased low; ``b`` is then the median of ``min_bands median_bins
chi2_nu / nu`` for independent bins, from the order-statistic distribution
``P(median <= x) = sum_{k > n_b / 2} C(n_b, k) F(x)^k (1 - F(x))^{n_b - k}``
(``F`` the chi-square CDF), so white noise is estimated without bias. The
estimate is still biased upwards where the disturbance stays above the noise
over all of ``[fs/8, fs/2)`` (bright guide star, many vibrations): on the
benchmark's 40-state tip-tilt model with nine vibrations per axis it is 1.3 to
1.7 times the true floor. Six bands trade that bias against the scatter of a
minimum over many small bands (measured on white noise, 15 000 samples at
500 Hz: mean 0.98, sd 2.5 % with six bands; mean 0.97, sd 3.6 % with twelve).
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import optimize, stats

from .. import _validate as v
from ..errors import LqgDesignError
from ..telemetry import welch_psd
from ._predictor import _centred

__all__ = ["NOISE_MIN_STEPS", "noise_variance"]

#: shortest record accepted (samples)
NOISE_MIN_STEPS = 256
#: Welch segment length (samples), or n_steps // 8 when shorter
SEGMENT = 256
#: fewest PSD bins a band may hold (with fmin), and per band (without)
MIN_BINS = 8
BINS_PER_BAND = 5
#: most bands of [fs/8, fs/2) searched for the floor
MAX_BANDS = 6


def noise_variance(pol, *, fs, fmin=None) -> np.ndarray:
    """Variance of the white measurement noise in ``pol``, per mode (see the module docstring).

    Parameters
    ----------
    pol : (n_steps,) or (n_steps, n_modes) array
        POL measurement sequence, ``n_steps >= 256``; its mean is removed.
    fs : float
        Sampling rate in Hz (> 0).
    fmin : float, optional
        Lower edge in Hz of the band taken as noise floor, in (0, fs/2).

    Returns
    -------
    (n_modes,) array
        Variances, in the units of ``pol`` squared.
    """
    y, fs = _centred(pol, fs, min_steps=NOISE_MIN_STEPS, why="Welch PSD of the noise floor")
    n = y.shape[0]
    nperseg = min(SEGMENT, n // 8)
    nperseg -= nperseg % 2                    # welch_psd takes even segments (grid ends at fs/2)
    # each segment's mean is removed (module docstring) without scipy's per-segment detrend
    # call: the periodic Hann window's DFT is zero from the second bin on, so a segment's
    # mean changes only the bins at 0 and fs / nperseg, which no band below uses unless an
    # fmin that low is given
    lowest = fs / 8 if fmin is None else v.positive("fmin", fmin)
    detrend = "constant" if lowest < 2 * fs / nperseg else False
    psd = welch_psd(y, fs=fs, nperseg=nperseg, window="hann", overlap=0.5, detrend=detrend)
    f, S = psd.freqs, psd.values
    n_seg = 1 + (n - nperseg) // (nperseg - nperseg // 2)
    nu = 2 * n_seg
    # the DC and Nyquist bins are real-valued periodogram bins (chi-square with half the
    # degrees of freedom of the others): leave them out (DC is below every band anyway)
    keep = (f > 0) & (f < fs / 2 * (1 - 1e-12))
    if fmin is not None:
        fmin = v.positive("fmin", fmin)
        if fmin >= fs / 2:
            raise LqgDesignError(f"fmin must be in (0, fs/2) = (0, {fs / 2:g}) Hz, got {fmin:g}")
        band = (f >= fmin) & keep
        if band.sum() < MIN_BINS:
            raise LqgDesignError(
                f"fmin must leave at least {MIN_BINS} PSD bins of width {fs / nperseg:g} Hz "
                f"below fs/2 = {fs / 2:g} Hz, got fmin = {fmin:g}")
        return np.median(S[band], axis=0) / (stats.chi2.median(nu) / nu) * fs / 2
    idx = np.flatnonzero((f >= fs / 8) & keep)
    n_bands = max(1, min(MAX_BANDS, idx.size // BINS_PER_BAND))
    per = idx.size // n_bands
    per -= 1 - per % 2                        # odd: the median is one order statistic
    medians = np.array([np.median(S[idx[b * per:(b + 1) * per]], axis=0)
                        for b in range(n_bands)])
    return np.min(medians, axis=0) / _min_median_bias(nu, per, n_bands) * fs / 2


@functools.lru_cache(maxsize=64)   # a few record lengths recur (a supervisor's windows)
def _min_median_bias(nu: int, n_bins: int, n_bands: int) -> float:
    """Median of ``min`` over ``n_bands`` of the median of ``n_bins`` iid ``chi2_nu / nu``."""
    k = n_bins // 2 + 1                       # the median is the k-th smallest (n_bins odd)

    def cdf_min(x):
        cdf_med = stats.binom.sf(k - 1, n_bins, stats.chi2.cdf(x * nu, nu))
        return 1.0 - (1.0 - cdf_med) ** n_bands

    return float(optimize.brentq(lambda x: cdf_min(x) - 0.5, 1e-3, 10.0))
