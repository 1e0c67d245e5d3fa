"""Argument checks shared by the public functions (private).

Each check raises :class:`~lqgdesign.errors.LqgDesignError` with a message that
names the argument and the allowed range, and returns the cleaned value.
"""

from __future__ import annotations

import numpy as np

from .errors import LqgDesignError

#: largest sample magnitude the computations on a record accept (:func:`centred_series`, and
#: :func:`series` with ``max_abs``): squares of samples (1e200) summed over any record, and
#: periodograms ``|sum_k x_k e^{-j w k}|^2 <= (n 1e100)^2``, stay far below the float range
#: (1.8e308), which a single sample above about 1e154 already overflows (measured on a
#: 3000-frame POL: Welch PSD, noise estimate, AR and subspace identification)
MAX_SAMPLE = 1e100


def positive(name: str, value, *, allow_zero: bool = False) -> float:
    """A finite real scalar > 0 (or >= 0 with ``allow_zero``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LqgDesignError(f"{name} must be a real number, got {value!r}") from None
    bound = ">= 0" if allow_zero else "> 0"
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise LqgDesignError(f"{name} must be finite and {bound}, got {value!r}")
    return v


def integer(name: str, value, *, minimum: int = 0) -> int:
    """An integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise LqgDesignError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise LqgDesignError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def per_mode(name: str, value, n_modes: int, *, allow_zero: bool = False,
             allow_negative: bool = False) -> np.ndarray:
    """A scalar or one value per mode, returned as a float array of length ``n_modes``."""
    arr = np.asarray(value, dtype=float) if _is_numeric(value) else None
    if arr is None or arr.ndim > 1 or (arr.ndim == 1 and arr.size not in (1, n_modes)):
        raise LqgDesignError(
            f"{name} must be a scalar or a sequence of {n_modes} values, got {value!r}")
    arr = np.broadcast_to(arr.reshape(-1) if arr.ndim else arr, (n_modes,)).astype(float)
    if not np.all(np.isfinite(arr)):
        raise LqgDesignError(f"{name} must be finite, got {value!r}")
    if not allow_negative:
        bad = arr < 0 if allow_zero else arr <= 0
        if np.any(bad):
            bound = ">= 0" if allow_zero else "> 0"
            raise LqgDesignError(f"{name} must be {bound} for every mode, got {value!r}")
    return arr


def matrix(name: str, value, *, ndim: int = 2) -> np.ndarray:
    """A finite real array of exactly ``ndim`` dimensions (scalars and vectors promoted)."""
    if not _is_numeric(value):
        raise LqgDesignError(f"{name} must be a real numeric array, got {type(value).__name__}")
    arr = np.array(value, dtype=float)
    if arr.ndim < ndim:
        arr = arr.reshape(arr.shape + (1,) * (ndim - arr.ndim)) if arr.ndim else arr.reshape(
            (1,) * ndim)
    if arr.ndim != ndim:
        raise LqgDesignError(f"{name} must have {ndim} dimensions, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise LqgDesignError(f"{name} must not contain NaN or infinite values")
    return arr


def series(name: str, value, *, n_modes: int | None = None, min_length: int = 1,
           max_abs: float | None = None) -> np.ndarray:
    """A finite time series of shape (n_steps,) or (n_steps, n_modes), returned 2-D.

    With ``max_abs`` (normally :data:`MAX_SAMPLE`), a sample larger in magnitude is
    refused as too large for the computation; without it any finite sample is kept (a
    record stored, not computed on).
    """
    if not _is_numeric(value):
        raise LqgDesignError(f"{name} must be a real numeric array, got {type(value).__name__}")
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise LqgDesignError(
            f"{name} must have shape (n_steps,) or (n_steps, n_modes), got {np.shape(value)}")
    if arr.shape[1] == 0:
        raise LqgDesignError(f"{name} must have at least one column (mode), got shape "
                             f"{np.shape(value)}")
    if n_modes is not None and arr.shape[1] != n_modes:
        raise LqgDesignError(
            f"{name} must have {n_modes} column(s) (one per mode), got shape {np.shape(value)}")
    if arr.shape[0] < min_length:
        raise LqgDesignError(
            f"{name} must have at least {min_length} samples, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise LqgDesignError(f"{name} must not contain NaN or infinite samples")
    if max_abs is not None:
        big = np.abs(arr)
        k, j = np.unravel_index(np.argmax(big), big.shape)
        if big[k, j] > max_abs:
            raise LqgDesignError(
                f"{name} must have samples of magnitude <= {max_abs:g} (larger ones overflow "
                f"the computation), got {arr[k, j]:.3g} at sample {k} of mode {j}")
    return arr


def centred_series(name: str, value, *, min_length: int = 2, why: str = "",
                   max_abs: float | None = MAX_SAMPLE) -> np.ndarray:
    """:func:`series` with its mean removed; a constant (zero-variance) mode is refused.

    ``why`` says where ``min_length`` comes from, for the error message; samples larger
    than ``max_abs`` in magnitude (:data:`MAX_SAMPLE`, the identification's and the
    design's limit) are refused.
    """
    arr = series(name, value, max_abs=max_abs)
    if arr.shape[0] < min_length:
        raise LqgDesignError(
            f"{name} must have at least {min_length} samples{' (' + why + ')' if why else ''}, "
            f"got {arr.shape[0]}")
    size = np.max(np.abs(arr), axis=0)
    arr = arr - arr.mean(axis=0)
    # rounding leaves ~1e-16 relative wiggle on a constant after the mean is removed
    const = np.flatnonzero(np.max(np.abs(arr), axis=0) <= 1e-12 * size)
    if const.size:
        raise LqgDesignError(
            f"{name} must vary (variance > 0) in every mode; mode(s) {const.tolist()} are "
            "constant")
    return arr


def frequencies(freqs, fs: float) -> np.ndarray:
    """A finite 1-D array of frequencies (Hz) within [0, fs/2]."""
    f = matrix("freqs", freqs, ndim=1)
    if np.any(f < 0) or np.any(f > fs / 2 * (1 + 1e-12)):
        raise LqgDesignError(f"freqs must lie in [0, fs/2] = [0, {fs / 2:g}] Hz")
    return f


def rng(seed) -> np.random.Generator:
    """The one way randomness enters: ``None``, an integer seed or a ``numpy.random.Generator``."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
                        and seed >= 0):
        return np.random.default_rng(seed)
    raise LqgDesignError(
        f"seed must be None, a non-negative integer or a numpy.random.Generator, got {seed!r}")


def _is_numeric(value) -> bool:
    try:
        arr = np.asarray(value)
    except Exception:  # noqa: BLE001 - anything numpy cannot read is not numeric
        return False
    return arr.dtype.kind in "biuf"
