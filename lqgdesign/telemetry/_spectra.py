"""Welch PSD estimation of a sampled record, returned as a :class:`~lqgdesign.Psd` table.

The estimate is Welch's averaged modified periodogram (P. D. Welch, "The use of
fast Fourier transform for the estimation of power spectra", IEEE Trans. Audio
Electroacoust. AU-15, 70-73, 1967), computed by :func:`scipy.signal.welch` with
``scaling="density"``: for segments ``x_s`` (after detrending) of length ``N``
and window ``w``,

    S(f_j) = c_j / (fs * sum(w^2)) * mean_s |sum_n w_n x_s[n] exp(-2i pi j n / N)|^2,

``f_j = j fs / N`` for ``j = 0 .. N/2``, ``c_j = 2`` (one-sided) at every bin.
scipy leaves the bins ``f = 0`` and ``f = fs/2`` at the two-sided value
(``c_j = 1``); here they are doubled too, so the table is the one-sided density
``2 S_two(f)`` at every frequency, like :meth:`lqgdesign.DisturbanceModel.psd`
(white noise of variance s^2 is flat at ``2 s^2 / fs`` up to and including
``fs/2``). With that, the trapezoid integral of the table
(:meth:`lqgdesign.Psd.variance`) equals the Parseval mean square of the windowed
segments exactly, ``mean_s sum(w^2 x_s^2) / sum(w^2)``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

from .. import _validate as v
from ..errors import LqgDesignError
from ..models import Psd

__all__ = ["DEFAULT_RESOLUTION", "default_nperseg", "welch_psd"]

#: Frequency resolution the default segment length aims at, in Hz.
DEFAULT_RESOLUTION = 0.5


def default_nperseg(n_samples: int, *, fs: float) -> int:
    """Default Welch segment length: a power of two near ``fs / 0.5 Hz``, clipped to the record.

    At 500 Hz this is 1024 samples, a resolution of 0.49 Hz; a record shorter
    than that gets the largest power of two that fits in it. A power of two is
    even, so the frequency grid ends exactly at ``fs / 2``.

    Parameters
    ----------
    n_samples : int
        Length of the record (>= 2).
    fs : float
        Sampling rate in Hz (> 0).
    """
    fs = v.positive("fs", fs)
    n_samples = v.integer("n_samples", n_samples, minimum=2)
    target = 2 ** max(1, round(math.log2(fs / DEFAULT_RESOLUTION)))
    largest = 2 ** int(math.floor(math.log2(n_samples)))
    return int(min(target, largest))


def welch_psd(x, *, fs, nperseg=None, window="hann", overlap=0.5,
              detrend="constant") -> Psd:
    """One-sided Welch PSD of a record, in (units of ``x``)^2 / Hz, on [0, fs/2].

    Parameters
    ----------
    x : (n_samples,) or (n_samples, n_modes) array
        The record, finite; one column per mode.
    fs : float
        Sampling rate in Hz (> 0).
    nperseg : int, optional
        Segment length, even, 2 <= nperseg <= n_samples. Default
        :func:`default_nperseg` (1024 at 500 Hz, 0.49 Hz resolution).
    window : str or tuple
        A window :func:`scipy.signal.get_window` knows (default Hann).
    overlap : float
        Fraction in [0, 1) of a segment shared by consecutive segments (default
        0.5; ``noverlap = floor(overlap * nperseg)``).
    detrend : str or False
        "constant", "linear" or False: what is removed from each segment.

    Returns
    -------
    Psd
        ``nperseg / 2 + 1`` frequencies ``j fs / nperseg`` and values of shape
        (n_freqs, n_modes); see the module docstring for the exact estimator.
    """
    fs = v.positive("fs", fs)
    data = v.series("x", x, min_length=2, max_abs=v.MAX_SAMPLE)
    n = data.shape[0]
    if nperseg is None:
        nperseg = default_nperseg(n, fs=fs)
    nperseg = v.integer("nperseg", nperseg, minimum=2)
    if nperseg % 2 or nperseg > n:
        raise LqgDesignError(
            f"nperseg must be even and in [2, {n}] (the number of samples), got {nperseg}")
    try:
        overlap = float(overlap)
    except (TypeError, ValueError):
        raise LqgDesignError(f"overlap must be a number in [0, 1), got {overlap!r}") from None
    if not 0 <= overlap < 1:
        raise LqgDesignError(f"overlap must be in [0, 1), got {overlap!r}")
    if detrend not in ("constant", "linear", False):
        raise LqgDesignError(
            f"detrend must be 'constant', 'linear' or False, got {detrend!r}")
    try:
        win = signal.get_window(window, nperseg)
    except (TypeError, ValueError) as exc:
        raise LqgDesignError(f"window must be a window scipy.signal.get_window knows, "
                             f"got {window!r} ({exc})") from None
    noverlap = min(int(math.floor(overlap * nperseg)), nperseg - 1)
    freqs, values = signal.welch(data, fs=fs, window=win, nperseg=nperseg, noverlap=noverlap,
                                 detrend=detrend, return_onesided=True, scaling="density",
                                 axis=0)
    # scipy's bins at 0 and fs/2 are two-sided values: double them (module docstring).
    values = np.array(values, dtype=float)
    values[0] *= 2.0
    values[-1] *= 2.0
    # The grid j * fs / nperseg, written so that its last point is fs / 2 exactly.
    grid = np.arange(nperseg // 2 + 1) * (fs / nperseg)
    grid[-1] = fs / 2
    if not np.allclose(grid, freqs, rtol=0, atol=1e-9 * fs):  # pragma: no cover - scipy contract
        raise LqgDesignError("internal error: scipy.signal.welch returned an unexpected grid")
    return Psd(grid, values, fs)
