"""Identification of POL disturbance models: AR, subspace, noise floor, diagnostics.

Every identification function takes the POL measurement sequence ``pol``
(disturbance plus white measurement noise, shape (n_steps,) or
(n_steps, n_modes)) and its rate ``fs``, removes the mean, and returns a
:class:`~lqgdesign.models.DisturbanceModel` of the measured sequence in
innovation form, ``DisturbanceModel.from_innovation(InnovationForm(A, C, K, cov, fs))``.
"""

from .ar import ArInfo, ar, stabilize_roots
from .denoise import NoiseRemoval, remove_noise
from .diagnostics import (
    LjungBox,
    OrderSelection,
    aic,
    bic,
    count_params,
    innovations,
    ljung_box,
    prediction_error,
    select_order,
)
from .noise import noise_variance
from .refine import RefineResult, refine
from .stabilize import IdentificationWarning, StabilityCorrection, stable_least_squares
from .subspace import SubspaceInfo, default_horizon, subspace, subspace_singular_values

__all__ = [
    "ArInfo", "IdentificationWarning", "LjungBox", "NoiseRemoval", "OrderSelection",
    "RefineResult", "StabilityCorrection", "SubspaceInfo", "aic", "ar", "bic", "count_params",
    "default_horizon", "innovations", "ljung_box", "noise_variance", "prediction_error",
    "refine", "remove_noise", "select_order", "stabilize_roots", "stable_least_squares",
    "subspace", "subspace_singular_values",
]
