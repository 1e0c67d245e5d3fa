"""lqgdesign: data-driven LQG design and analysis for adaptive-optics tip-tilt and low-order modes.

The loop convention, units and code layout are stated once in ``docs/conventions.md``.
"""

from .analysis import closed_loop, minimum_variance, residual_variance
from .controllers import from_rtc_form, integrator, kalman_predictor, lqg, to_rtc_form
from .errors import DataFileError, LqgDesignError, RiccatiError, UnstableError
from .loop import Loop
from .models import DisturbanceModel, InnovationForm, Psd
from .simulate import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "DataFileError", "DisturbanceModel", "InnovationForm", "Loop", "LqgDesignError", "Psd",
    "RiccatiError", "SimulationResult", "UnstableError", "closed_loop", "from_rtc_form",
    "integrator", "kalman_predictor", "lqg", "minimum_variance", "residual_variance",
    "simulate", "to_rtc_form",
]
