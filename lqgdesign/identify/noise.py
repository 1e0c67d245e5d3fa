"""White measurement-noise floor of POL telemetry, per mode.

The POL sequence is ``p = d + w`` with ``w`` white of variance ``sigma_w^2``, whose
one-sided PSD is flat at ``2 sigma_w^2 / fs``. Tip-tilt disturbances (turbulence,
windshake) fall steeply with frequency, so at high frequency the PSD of ``p`` is
the noise floor except at a few narrow vibration peaks. The estimate is

    sigma_w^2 = (fs / 2) * median_{f in band} S_p(f) / b,

with ``S_p`` Welch's PSD estimate (Hann window, 50 % overlap, mean removed) and
``b = median(chi2_nu) / nu`` the median bias of a PSD bin with
``nu = 2 n_segments`` degrees of freedom (P. D. Welch, IEEE Trans. Audio
Electroacoust. 15 (1967) 70; P. Stoica and R. Moses, *Spectral Analysis of
Signals*, 2005, ch. 2). The median, not the mean, makes a few bins taken by
vibration peaks (e.g. 200 Hz at fs = 500 Hz) harmless.

The band: with ``fmin`` given, ``[fmin, fs/2)``. Without it, the range
``[fs/8, fs/2)`` is cut into four equal bands and the smallest band median is
kept: disturbance power adds to the floor, never removes from it, so the
lowest band is the one least contaminated by a disturbance tail that has not
fully fallen below the floor at fs/8. The estimate is biased upwards when the
disturbance stays above the noise over the whole upper half of the band
(bright guide star, very fast turbulence); pass a larger ``fmin`` then.
"""

from __future__ import annotations

import numpy as np
from scipy import signal, stats

from .. import _validate as v
from ..errors import LqgDesignError
from .diagnostics import _centred

#: shortest record accepted (samples)
MIN_STEPS = 256
#: Welch segment length (samples), or n_steps // 8 when shorter
SEGMENT = 256
#: fewest PSD bins a band may hold
MIN_BINS = 8


def noise_variance(pol, fs, fmin=None) -> np.ndarray:
    """Variance of the white measurement noise in ``pol``, per mode (see the module docstring).

    Parameters
    ----------
    pol : (n_steps,) or (n_steps, n_modes), n_steps >= 256; mean removed.
    fs : float > 0, sampling rate in Hz.
    fmin : float in (0, fs/2), optional, lower edge of the band taken as noise floor.

    Returns
    -------
    (n_modes,) array of variances, in the units of ``pol`` squared.
    """
    y, fs = _centred(pol, fs, min_steps=MIN_STEPS, why="Welch PSD of the noise floor")
    n = y.shape[0]
    nperseg = min(SEGMENT, n // 8)
    f, S = signal.welch(y, fs=fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                        detrend="constant", axis=0)
    n_seg = 1 + (n - nperseg) // (nperseg - nperseg // 2)
    nu = 2 * n_seg
    bias = stats.chi2.median(nu) / nu
    keep = f < fs / 2 * (1 - 1e-12)           # the Nyquist bin is not doubled: leave it out
    if fmin is None:
        edges = np.linspace(fs / 8, fs / 2, 5)
        bands = [(f >= lo) & (f < hi) & keep for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    else:
        fmin = v.positive("fmin", fmin)
        if fmin >= fs / 2:
            raise LqgDesignError(f"fmin must be in (0, fs/2) = (0, {fs / 2:g}) Hz, got {fmin:g}")
        bands = [(f >= fmin) & keep]
    if min(int(b.sum()) for b in bands) < MIN_BINS:
        raise LqgDesignError(
            f"fmin must leave at least {MIN_BINS} PSD bins of width {fs / nperseg:g} Hz below "
            f"fs/2 = {fs / 2:g} Hz, got fmin = {fmin}")
    medians = np.array([np.median(S[b], axis=0) for b in bands])   # (n_bands, n_modes)
    return np.min(medians, axis=0) / bias * fs / 2
