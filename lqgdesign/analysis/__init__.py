"""Analysis of a loop: closed loop, transfer functions, margins, variances, bounds."""

from .closed_loop import ClosedLoop, closed_loop, closed_loop_matrices
from .variance import minimum_variance, residual_variance

__all__ = ["ClosedLoop", "closed_loop", "closed_loop_matrices", "minimum_variance",
           "residual_variance"]
