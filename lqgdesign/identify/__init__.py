"""Identification of POL disturbance models: AR, subspace, refinement, noise, diagnostics;
and of the loop's hardware: the optical gain (probe) and a mirror's bandwidth (sine test);
and the glitches of a record (``find_outliers``, ``repair_outliers``,
``repair_telemetry``).

The identification functions work from the POL measurement sequence ``pol``
(disturbance plus white measurement noise, shape (n_steps,) or (n_steps, n_modes)),
whose mean they remove: ``ar``, ``subspace`` and ``select_order`` fit it at the
rate ``fs``; ``refine`` tunes a model of it on it; ``remove_noise`` takes a model of
it and the noise variance. Each returns an :class:`IdentificationResult`:
``result.model`` is a :class:`~lqgdesign.models.DisturbanceModel` in innovation form,
``DisturbanceModel.from_innovation(InnovationForm(A, C, K, cov, fs))`` (of ``pol``, or
of the disturbance alone for ``remove_noise``), and the other attributes are the
diagnostics of that method.
"""

from ._ar import AR_METHODS, ArResult, ar, stabilize_roots
from ._denoise import NoiseRemovalResult, remove_noise
from ._diagnostics import (
    LjungBox,
    aic,
    bic,
    count_params,
    innovations,
    ljung_box,
    prediction_error,
)
from ._noise import NOISE_MIN_STEPS, noise_variance
from ._optical_gain import OpticalGainEstimate, optical_gain
from ._order import SELECT_ORDER_HOLDOUT, OrderSelectionResult, select_order
from ._outliers import (
    OUTLIER_AR_ORDER,
    OUTLIER_BLOCK,
    OUTLIER_MAX_BURST,
    OUTLIER_MAX_FRACTION,
    OUTLIER_MIN_STEPS,
    OUTLIER_THRESHOLD,
    find_outliers,
    repair_outliers,
    repair_telemetry,
)
from ._refine import REFINE_HOLDOUT, RefineResult, refine
from ._result import IdentificationResult
from ._sine_test import (
    MAX_AXIS_MISMATCH,
    MIN_FRAMES,
    MIN_PERIODS,
    MIN_SNR,
    SINE_TEST_MODELS,
    SineTest,
    simulate_sine_test,
    sine_test,
)
from ._stabilize import (
    MAX_RADIUS,
    IdentificationWarning,
    StabilityCorrection,
    stable_least_squares,
)
from ._subspace import (
    WEIGHTINGS,
    SubspaceResult,
    default_horizon,
    subspace,
    subspace_singular_values,
)

__all__ = [
    "AR_METHODS", "MAX_AXIS_MISMATCH", "MAX_RADIUS", "MIN_FRAMES", "MIN_PERIODS", "MIN_SNR",
    "NOISE_MIN_STEPS", "OUTLIER_AR_ORDER", "OUTLIER_BLOCK", "OUTLIER_MAX_BURST",
    "OUTLIER_MAX_FRACTION", "OUTLIER_MIN_STEPS", "OUTLIER_THRESHOLD", "REFINE_HOLDOUT",
    "SELECT_ORDER_HOLDOUT", "SINE_TEST_MODELS",
    "WEIGHTINGS", "ArResult", "OpticalGainEstimate", "SineTest",
    "IdentificationResult", "IdentificationWarning", "LjungBox", "NoiseRemovalResult",
    "OrderSelectionResult", "RefineResult", "StabilityCorrection", "SubspaceResult", "aic",
    "ar", "bic", "count_params", "default_horizon", "find_outliers", "innovations",
    "ljung_box",
    "noise_variance", "optical_gain", "prediction_error", "refine", "remove_noise",
    "repair_outliers", "repair_telemetry",
    "select_order", "simulate_sine_test", "sine_test",
    "stabilize_roots", "stable_least_squares", "subspace", "subspace_singular_values",
]
