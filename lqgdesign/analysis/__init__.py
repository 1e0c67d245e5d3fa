"""Analysis of a loop: closed loop, transfer functions, margins, variances, bounds, OG sweeps,
the two-actuator loop, the Strehl ratio, and the frozen-time bound of a non-stationary night."""

from ._closed_loop import ClosedLoop, closed_loop, closed_loop_matrices
from ._frozen import BlockRatios, FrozenBound, after_events, block_ratios, frozen_bound
from ._margins import Margins, is_stable, margins
from ._og import OgSweep, og_bound, og_crb, og_sweep
from ._replay import replay_variance
from ._split import SplitAnalysis, split_analysis, split_correction, stroke_psd
from ._strehl import (
    BENCH_STREHL_SYSTEMATIC,
    PHASE_PLATE_TRANSMISSION,
    BenchStrehl,
    marechal_strehl,
    strehl,
    strehl_from_psf,
    tip_tilt_strehl,
)
from ._transfer import (
    controller_response,
    frequency_grid,
    noise_system,
    noise_transfer,
    open_loop,
    open_loop_system,
    rejection,
    rejection_system,
    residual_psd,
)
from ._variance import command_variance, minimum_variance, residual_variance

__all__ = [
    "BENCH_STREHL_SYSTEMATIC", "PHASE_PLATE_TRANSMISSION", "BenchStrehl", "BlockRatios",
    "ClosedLoop", "FrozenBound", "after_events", "block_ratios", "frozen_bound",
    "Margins", "OgSweep", "SplitAnalysis", "closed_loop", "closed_loop_matrices",
    "command_variance",
    "controller_response", "frequency_grid", "is_stable", "margins", "minimum_variance",
    "noise_system", "noise_transfer", "og_bound", "og_crb", "og_sweep", "open_loop",
    "open_loop_system", "rejection", "rejection_system", "replay_variance", "residual_psd",
    "residual_variance", "split_analysis", "split_correction", "stroke_psd", "marechal_strehl",
    "strehl", "strehl_from_psf", "tip_tilt_strehl",
]
