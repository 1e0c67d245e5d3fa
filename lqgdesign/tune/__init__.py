"""Automatic design: the search of model order and fudge factor, and the one-call ``design()``.

``design(pol, fs, ...)`` identifies POL models of several orders on the first part
of the record, removes the measurement noise, builds the LQG controller for
several fudge factors and scores each on the held-out rest of the record; the
best candidate is returned as a :class:`Design`.
"""

from .design import CANDIDATE_DTYPE, Design, design

__all__ = ["CANDIDATE_DTYPE", "Design", "design"]
