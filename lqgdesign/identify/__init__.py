"""Identification of POL disturbance models: AR, subspace, noise floor, diagnostics.

Every identification function takes the POL measurement sequence ``pol``
(disturbance plus white measurement noise, shape (n_steps,) or
(n_steps, n_modes)) and its rate ``fs``, removes the mean, and returns a
:class:`~lqgdesign.models.DisturbanceModel` of the measured sequence in
innovation form, ``DisturbanceModel.from_innovation(InnovationForm(A, C, K, cov, fs))``.
"""

from .ar import ArInfo, ar, stabilize_roots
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
from .stabilize import IdentificationWarning, StabilityCorrection, stable_least_squares
from .subspace import SubspaceInfo, default_horizon, subspace, subspace_singular_values

__all__ = [
    "ArInfo", "IdentificationWarning", "LjungBox", "OrderSelection", "StabilityCorrection",
    "SubspaceInfo", "aic", "ar", "bic", "count_params", "default_horizon", "innovations",
    "ljung_box", "noise_variance", "prediction_error", "select_order", "stabilize_roots",
    "stable_least_squares", "subspace", "subspace_singular_values",
]

# refine.py and denoise.py are written by another helper at the same time; until they
# exist the rest of the package must still import, so only these two are guarded.
try:
    from .refine import refine  # noqa: E402, F401
except ImportError:  # pragma: no cover - transient, while refine.py is being written
    pass
else:
    __all__.append("refine")
try:
    from .denoise import remove_noise  # noqa: E402, F401
except ImportError:  # pragma: no cover - transient, while denoise.py is being written
    pass
else:
    __all__.append("remove_noise")
