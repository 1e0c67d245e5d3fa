"""The figures the command line and the report print: an rms or a ratio of variances, or the
reason it has none (never NaN, never a negative number)."""

from __future__ import annotations

import numpy as np

# helpers of the report and the command line, not public API
__all__: list[str] = []

#: what a table's ``n/a`` means (printed under the table when one appears)
NOT_AVAILABLE_NOTE = (
    "n/a: the variance is not > 0 (a replayed variance is the record's residual power minus "
    "the noise share of the POL, ``mean(r^2) - noise part``: it falls to 0 or below when the "
    "noise variance used is larger than the record's), or not a number")


def rms_text(variance, spec: str = ".4g") -> str:
    """``sqrt(variance)`` formatted with ``spec``; ``"unstable"`` for ``+inf`` (the replay of
    an unstable loop), ``"n/a"`` for a variance that is not > 0 or not a number."""
    x = float(variance)
    if x == np.inf:
        return "unstable"
    if not (np.isfinite(x) and x > 0):
        return "n/a"
    return format(np.sqrt(x), spec)


def ratio_text(numerator, denominator, spec: str = ".3f") -> str:
    """``numerator / denominator`` of two variances formatted with ``spec``; ``"unstable"``
    when the numerator is ``+inf``, ``"n/a"`` when either is not a finite number > 0."""
    a, b = float(numerator), float(denominator)
    if a == np.inf and np.isfinite(b) and b > 0:
        return "unstable"
    if not (np.isfinite(a) and a > 0 and np.isfinite(b) and b > 0):
        return "n/a"
    return format(a / b, spec)


def not_available(*texts) -> bool:
    """Whether any of the formatted figures is ``n/a``."""
    return any(t == "n/a" for t in texts)


def number_text(value, spec: str = ".3f") -> str:
    """A figure formatted with ``spec``; ``"unstable"`` for ``+inf`` (a diverged run's
    mean square, or a ratio of one), ``"n/a"`` for NaN, ``-inf`` or anything that is not a
    number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return "n/a"
    if x == np.inf:
        return "unstable"
    if not np.isfinite(x):
        return "n/a"
    return format(x, spec)
