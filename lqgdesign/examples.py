"""The embedded default example of the loop core (no data files needed).

A tip-tilt-like single mode at 500 Hz, delay 2: a low-frequency component (an
overdamped 0.3 Hz and a 1.2 Hz resonance standing in for turbulence and
windshake) plus vibrations at 20, 60 and 200 Hz, with moderate noise. The
numbers are those of the case ``low-frequency-plus-three-vibrations-500Hz`` of
the reference data, so the demo's figures can be checked independently.
"""

from __future__ import annotations

from .loop import Loop
from .models import DisturbanceModel

#: (frequency Hz, damping, rms mas) of each component
COMPONENTS = ((0.3, 0.9, 9.0), (1.2, 0.3, 40.0), (20.0, 0.01, 14.0), (60.0, 0.005, 14.0),
              (200.0, 0.002, 14.0))
#: measurement noise variance, mas^2 per frame
NOISE_VAR = 1.0
FS = 500.0
DELAY = 2


def tiptilt_example() -> tuple[DisturbanceModel, Loop, float]:
    """``(model, loop, noise_var)`` of the embedded default example."""
    model = None
    for freq, damping, rms in COMPONENTS:
        block = DisturbanceModel.vibration(freq, damping, rms, FS)
        model = block if model is None else model + block
    return model, Loop(FS, DELAY), NOISE_VAR
