"""lqgdesign: data-driven LQG design and analysis for adaptive-optics tip-tilt and low-order modes.

The loop convention, units and code layout are stated once in ``docs/conventions.md``.
Stages: :mod:`~lqgdesign.disturbances` and :mod:`~lqgdesign.scenarios`,
:mod:`~lqgdesign.telemetry`, :mod:`~lqgdesign.identify`, :mod:`~lqgdesign.controllers`,
:mod:`~lqgdesign.analysis`, :mod:`~lqgdesign.simulate`, :mod:`~lqgdesign.tune`,
:mod:`~lqgdesign.report`.
"""

from . import analysis, controllers, disturbances, identify, scenarios, telemetry, tune
from .analysis import closed_loop, margins, minimum_variance, residual_variance
from .controllers import from_rtc_form, integrator, kalman_predictor, lqg, to_rtc_form
from .errors import DataFileError, LqgDesignError, RiccatiError, UnstableError
from .loop import Loop
from .models import DisturbanceModel, InnovationForm, Psd
from .simulate import SimulationResult, simulate
from .telemetry import Telemetry
from .tune import Design, design
from .tune.gain import best_integrator_gain

__version__ = "0.1.0"

__all__ = [
    "DataFileError", "Design", "DisturbanceModel", "InnovationForm", "Loop", "LqgDesignError",
    "Psd", "RiccatiError", "SimulationResult", "Telemetry", "UnstableError", "analysis",
    "best_integrator_gain", "closed_loop", "controllers", "design", "disturbances",
    "from_rtc_form", "identify", "integrator", "kalman_predictor", "lqg", "margins",
    "minimum_variance", "residual_variance", "scenarios", "simulate", "telemetry",
    "to_rtc_form", "tune",
]
