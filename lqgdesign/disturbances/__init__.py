"""Physical disturbances: atmosphere (tip-tilt, and Zernike modes beyond), windshake,
vibrations, WFS noise; schedules and the non-stationary lines and rms factors that follow
them.

Every generator returns its modes (tip and tilt in mas on sky, higher modes in nm of
wavefront) and the exact one-sided PSD of the frame-averaged, sampled signal the loop sees.
"""

from ._atmosphere import ELT_DIAMETER, MAS_PER_RAD, Atmosphere, AtmosphericTilt, Profile
from ._modal import NOLL_RESIDUALS, ModalAtmosphere, noll_indices, noll_residual, noll_variance
from ._night import (
    ScheduledVibration,
    scheduled_scale,
    scheduled_vibration_model,
    scheduled_vibration_psd,
    scheduled_vibration_series,
)
from ._psd_series import fft_grid, grid_size, sampled_psd, synthesize
from ._schedule import Schedule
from ._vibrations import Vibration, micado_vibrations, vibration_model, vibration_series
from ._wfs_noise import PyramidNoise
from ._windshake import Windshake

__all__ = [
    "ELT_DIAMETER", "MAS_PER_RAD", "Atmosphere", "AtmosphericTilt", "ModalAtmosphere", "Profile",
    "NOLL_RESIDUALS", "PyramidNoise", "noll_indices", "noll_residual", "noll_variance",
    "Schedule", "ScheduledVibration", "scheduled_scale", "scheduled_vibration_model",
    "scheduled_vibration_psd", "scheduled_vibration_series",
    "Vibration", "Windshake", "fft_grid", "grid_size", "micado_vibrations", "sampled_psd",
    "synthesize", "vibration_model", "vibration_series",
]
