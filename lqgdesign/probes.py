"""Known excitations added to the commands, for measuring the optical gain in closed loop.

A probe ``s_k`` is added to the controller's command: the applied (and recorded)
command is ``u_k = C(y)_k + s_k``, the controller itself does not see it. Without
a probe the optical-gain mismatch cannot be identified from closed-loop telemetry
(docs/equations.md); with one, ``y_k = -og u_{k-delay} + v_k`` and the probe is
independent of ``v``, which is what :func:`lqgdesign.identify.optical_gain` uses.
The probe family is that of the dither-based optical-gain measurement of pyramid
WFSs (Esposito et al. 2020): a sine per mode at a chosen frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as v
from .errors import LqgDesignError

__all__ = ["MIN_PROBE_PERIODS", "SineProbe", "probe_frames"]

#: fewest whole probe periods an OG estimate needs
MIN_PROBE_PERIODS = 20


@dataclass(frozen=True, eq=False)
class SineProbe:
    """A sine on every mode: ``s_{k,i} = amplitude_i cos(2 pi freq k / fs + phase_i)``.

    Parameters
    ----------
    freq : float
        Frequency in Hz (> 0, below fs/2 of the loop it is used on).
    amplitude : float or sequence of float
        Amplitude per mode (> 0, at most 1e100 like any sample), in the units of the
        commands (mas for tip-tilt).
    phase : float or sequence of float
        Phase per mode in radians (default 0; ``(0, -pi/2)`` gives a cosine on tip
        and a sine on tilt, the seed's circle of the PSF centre).
    """

    freq: float
    amplitude: float | tuple[float, ...] = 1.0
    phase: float | tuple[float, ...] = 0.0

    def __post_init__(self):
        object.__setattr__(self, "freq", v.positive("freq", self.freq))
        for name in ("amplitude", "phase"):
            value = getattr(self, name)
            arr = np.asarray(value, dtype=float) if v._is_numeric(value) else None
            if arr is None or arr.ndim > 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
                raise LqgDesignError(f"{name} must be a finite scalar or one value per mode, "
                                     f"got {value!r}")
            if name == "amplitude" and (np.any(arr <= 0) or np.any(arr > v.MAX_SAMPLE)):
                raise LqgDesignError(f"amplitude must be > 0 (a probe with power) and <= "
                                     f"{v.MAX_SAMPLE:g} (a command sample), got {value!r}")
            object.__setattr__(self, name, float(arr) if arr.ndim == 0 else tuple(arr.tolist()))

    def series(self, n_steps, *, fs, n_modes: int = 1) -> np.ndarray:
        """The probe of frames ``0 .. n_steps - 1``, shape (n_steps, n_modes).

        Parameters
        ----------
        n_steps : int
            Number of frames (>= 1).
        fs : float
            Loop rate in Hz; ``freq`` must be below ``fs / 2``.
        n_modes : int
            Number of modes (>= 1); scalar amplitude and phase apply to every one.
        """
        n_steps = v.integer("n_steps", n_steps, minimum=1)
        fs = v.positive("fs", fs)
        if self.freq >= fs / 2:
            raise LqgDesignError(f"freq must be below fs/2 = {fs / 2:g} Hz, got {self.freq:g}")
        n_modes = v.integer("n_modes", n_modes, minimum=1)
        amp = v.per_mode("amplitude", self.amplitude, n_modes)
        ph = v.per_mode("phase", self.phase, n_modes, allow_zero=True, allow_negative=True)
        k = np.arange(n_steps)[:, None]
        return amp * np.cos(2 * np.pi * self.freq * k / fs + ph)


def probe_frames(n_steps, delay, *, fs, freq) -> int:
    """Frames ``M`` an OG estimate uses: the most whole probe periods that fit.

    Of ``n_steps`` recorded frames, ``n_steps - delay`` pair a measurement with a
    command ``delay`` frames earlier, and first differencing takes one more; ``M``
    is the frame count closest to a whole number of periods of ``freq`` within that.

    Parameters
    ----------
    n_steps : int
        Frames recorded.
    delay : int
        Loop delay in frames.
    fs : float
        Loop rate in Hz.
    freq : float
        Probe frequency in Hz.

    Raises
    ------
    LqgDesignError
        Bad arguments (``n_steps`` and ``delay`` integers >= 1, ``fs`` > 0, ``freq`` in
        (0, fs/2)), or fewer than :data:`MIN_PROBE_PERIODS` periods fit.
    """
    n_steps = v.integer("n_steps", n_steps, minimum=1)
    delay = v.integer("delay", delay, minimum=1)
    fs, freq = v.positive("fs", fs), v.positive("freq", freq)
    if freq >= fs / 2:
        raise LqgDesignError(f"freq must be below fs/2 = {fs / 2:g} Hz, got {freq:g}")
    periods = int(np.floor((n_steps - delay - 1) * freq / fs))
    if periods < MIN_PROBE_PERIODS:
        raise LqgDesignError(
            f"the record must span at least {MIN_PROBE_PERIODS} probe periods "
            f"({MIN_PROBE_PERIODS * fs / freq:.0f} frames at {freq:g} Hz), got {periods}")
    return int(round(periods * fs / freq))
