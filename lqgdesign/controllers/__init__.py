"""Controllers: discrete ``control.StateSpace`` systems from measurement ``y`` to command ``u``."""

from .base import controller_matrices, is_decoupled
from .integrator import integrator
from .lqg import KalmanPredictor, kalman_predictor, lqg, lqg_from_predictor
from .rtc import from_rtc_form, to_rtc_form

__all__ = ["KalmanPredictor", "controller_matrices", "from_rtc_form", "integrator",
           "is_decoupled", "kalman_predictor", "lqg", "lqg_from_predictor", "to_rtc_form"]
