"""The toolbox's one error hierarchy.

Every error raised on purpose by lqgdesign derives from :class:`LqgDesignError`,
itself a :class:`ValueError`, and its message names the offending argument and
the allowed range. The toolbox's own warnings derive from :class:`LqgDesignWarning`, a
:class:`UserWarning`, and each says in one line what was done.
"""

from __future__ import annotations

__all__ = [
    "DataFileError", "LqgDesignError", "LqgDesignWarning", "OutlierWarning", "RiccatiError",
    "UnstableError", "UnstableLoopWarning",
]


class LqgDesignError(ValueError):
    """Base class of every error lqgdesign raises on purpose."""


class RiccatiError(LqgDesignError):
    """No accurate stabilising solution of a Riccati equation could be found."""


class UnstableError(LqgDesignError):
    """A model or closed loop is unstable where stability is required."""


class DataFileError(LqgDesignError):
    """A file cannot be read as lqgdesign data (missing, corrupt, truncated, inconsistent)."""


class LqgDesignWarning(UserWarning):
    """Base class of every warning lqgdesign issues on purpose (one line, saying what was done)."""


class OutlierWarning(LqgDesignWarning):
    """Outlying samples (glitches) were found in a record and repaired before use."""


class UnstableLoopWarning(LqgDesignWarning, RuntimeWarning):
    """A simulated closed loop is unstable or has diverged (its signals overflow)."""
