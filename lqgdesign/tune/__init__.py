"""Automatic design: integrator gain, the search of order, horizon and fudge, ``design()``.

``design(pol, fs=..., ...)`` first repairs the record's glitches
(:func:`lqgdesign.identify.find_outliers`, with one :class:`lqgdesign.OutlierWarning`),
then identifies POL models of several orders (and subspace horizons) on the first part
of the record, removes the measurement noise, builds the LQG controller for several
fudge factors and scores each by replaying the held-out rest of the record through its
closed loop; the best candidate is returned as a :class:`Design`.
"""

from ._close import Close
from ._design import (
    CANDIDATE_DTYPE,
    COARSE_FUDGES,
    COARSE_ORDERS,
    DESIGN_HOLDOUT,
    DESIGN_METHODS,
    DESIGN_MIN_STEPS,
    HORIZON_TIMES,
    PILOT_ORDER,
    ROBUST_SCORE_POINTS,
    WARM_EXCLUDE_MARGIN,
    WARM_FUDGE_GAIN,
    WARM_FUDGE_SPAN,
    WARM_FUDGE_STEP,
    WARM_HORIZON_FACTOR,
    WARM_MAX_STEPS,
    WARM_SE_BATCHES,
    Design,
    design,
    previous_from_header,
)
from ._gain import best_integrator_gain
from ._hybrid import HYBRID_GAIN_GRID, HYBRID_LEAK, HybridDesign, design_hybrid
from ._integrator import ROBUST_GRID_POINTS, IntegratorTuning, tune_integrator
from ._probe import ProbeDesign, design_probe
from ._robust import CHECK_POINTS, OPT_POINTS, RobustLqg, robust_lqg
from ._supervisor import (
    DRIFT_DOF_FACTOR,
    DRIFT_RATE,
    DRIFT_SPAN,
    DRIFT_WAIT,
    FALLBACK_PEAK,
    OG_MAX_REL_STD,
    PROBE_COST,
    PROBE_FREQ_STEP,
    RETUNE_DAMPINGS,
    RETUNE_GAINS,
    RETUNE_LINE_CONTRAST,
    RETUNE_WAIT,
    Supervisor,
    Update,
)

__all__ = [
    "CANDIDATE_DTYPE", "CHECK_POINTS", "COARSE_FUDGES", "COARSE_ORDERS", "Close", "DESIGN_HOLDOUT",
    "DESIGN_METHODS", "DESIGN_MIN_STEPS", "DRIFT_DOF_FACTOR", "DRIFT_RATE", "DRIFT_SPAN",
    "DRIFT_WAIT", "Design", "FALLBACK_PEAK", "HORIZON_TIMES", "HYBRID_GAIN_GRID", "HYBRID_LEAK",
    "HybridDesign", "IntegratorTuning", "OG_MAX_REL_STD", "OPT_POINTS", "PILOT_ORDER",
    "PROBE_COST", "PROBE_FREQ_STEP", "RETUNE_DAMPINGS", "RETUNE_GAINS", "RETUNE_LINE_CONTRAST",
    "RETUNE_WAIT", "ProbeDesign", "ROBUST_GRID_POINTS", "ROBUST_SCORE_POINTS", "RobustLqg",
    "Supervisor", "Update", "WARM_EXCLUDE_MARGIN", "WARM_FUDGE_GAIN", "WARM_FUDGE_SPAN",
    "WARM_FUDGE_STEP", "WARM_HORIZON_FACTOR", "WARM_MAX_STEPS", "WARM_SE_BATCHES",
    "best_integrator_gain", "design", "design_hybrid", "design_probe", "previous_from_header",
    "robust_lqg", "tune_integrator",
]
