"""The optical-gain mismatch from closed-loop telemetry with a sine probe on the commands.

Write the measurement as ``y_k = -og x_k + v_k`` with ``x_k = u_{k-delay}`` the applied
command (probe included, as the telemetry records it) and ``v_k = og d_{k-delay+1} + w_k``.
Without a probe ``og`` is not identifiable (docs/equations.md). With a sine probe
``s`` at ``f0``, independent of ``v``, the Fourier coefficients at ``f0`` of ``y`` and ``x``
over ``M`` frames satisfy ``Y = -og X + V``; since ``s`` is independent of ``v``,

    og^ = -Re(Y conj(X)) / |X|^2

has an error ``-Re(V conj(X)) / |X|^2`` of mean zero (to ``O(1/M)``) and variance
``E|V|^2 / (2 |X_s|^2)``, ``X_s`` the probe-driven part of ``X``: the Cramer-Rao bound of
:func:`lqgdesign.analysis.og_crb` when the probe sits on a frequency of the record (so
``M`` is cut to a whole number of probe periods). Both series are first differenced,
which leaves ``Y / X`` unchanged at ``f0`` but keeps the leakage of the large
low-frequency part of ``v`` (windshake) out of the probe's frequency. The standard error
uses ``E|V|^2 = M Phi_v(f0)``, with ``Phi_v`` the PSD of ``y + og^ x`` near ``f0`` (Welch
estimate, the probe's own bins left out). No controller and no disturbance model enter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..errors import LqgDesignError
from ..probes import SineProbe, probe_frames
from ..telemetry import Telemetry, welch_psd

__all__ = ["OpticalGainEstimate", "optical_gain"]

#: half-width in Hz of the band around the probe where the PSD of v is averaged
NOISE_BAND = 2.0
#: smallest ratio of the probe line's power in the commands to their PSD near it
MIN_LINE_CONTRAST = 10.0


@dataclass(frozen=True, eq=False)
class OpticalGainEstimate:
    """Result of :func:`optical_gain`.

    Attributes
    ----------
    og : (n_modes,) array
        Estimated optical-gain mismatch of each mode (the ``og`` of the loop
        convention; ``Telemetry(og_est=og)`` then reconstructs the POL right).
    std : (n_modes,) array
        Its standard error.
    freq : float
        Probe frequency in Hz.
    n_frames : int
        Frames used (a whole number of probe periods).
    """

    og: np.ndarray
    std: np.ndarray
    freq: float
    n_frames: int


def optical_gain(telemetry: Telemetry, probe: SineProbe) -> OpticalGainEstimate:
    """Estimate the optical-gain mismatch per mode from telemetry recorded with a sine probe.

    Parameters
    ----------
    telemetry : Telemetry
        Measurements and the applied commands (probe included), as
        :meth:`lqgdesign.Telemetry.from_simulation` records a run of
        ``simulate(..., probe=probe)``.
    probe : SineProbe
        The probe that was added to the commands.

    Returns
    -------
    OpticalGainEstimate

    Raises
    ------
    LqgDesignError
        ``probe`` not a SineProbe, at or above fs/2 or with amplitudes for another number
        of modes, a record shorter than :data:`lqgdesign.probes.MIN_PROBE_PERIODS` probe
        periods, samples above 1e100 in magnitude, constant commands or measurements, or
        commands without the probe's line (the probe absent, or at another frequency).

    Notes
    -----
    The estimate is unbiased to first order in ``std / og``; its bias is of the
    order of ``-og (std / og)^2`` (a few per cent at 20 % precision), negligible for
    the precisions a probe is designed for (:func:`lqgdesign.tune.design_probe`).
    """
    if not isinstance(telemetry, Telemetry):
        raise LqgDesignError(f"telemetry must be a Telemetry, got {type(telemetry).__name__}")
    if not isinstance(probe, SineProbe):
        raise LqgDesignError(f"probe must be a SineProbe, got {type(probe).__name__}")
    fs, dl, f0 = telemetry.fs, telemetry.delay, probe.freq
    if f0 >= fs / 2:
        raise LqgDesignError(f"probe.freq must be below fs/2 = {fs / 2:g} Hz, got {f0:g}")
    y = v.series("measurements", telemetry.measurements, max_abs=v.MAX_SAMPLE)[dl:]
    x = v.series("commands", telemetry.commands, max_abs=v.MAX_SAMPLE)[:-dl]
    m = y.shape[1]
    # a probe with one amplitude per mode of another telemetry was not applied to this one
    v.per_mode("probe.amplitude", probe.amplitude, m)
    try:
        M = probe_frames(telemetry.n_steps, dl, fs=fs, freq=f0)
    except LqgDesignError as exc:
        raise LqgDesignError(f"telemetry is too short: {exc}") from None
    # the last M + 1 frames, M as close as the rate allows to a whole number of periods
    y, x = np.diff(y[-(M + 1):], axis=0), np.diff(x[-(M + 1):], axis=0)
    for name, arr in (("commands", x), ("measurements", y)):
        still = np.flatnonzero(np.all(arr == 0, axis=0))
        if still.size:
            what = (f"they carry no probe at {f0:g} Hz" if name == "commands" else
                    "the sensor shows no signal to hold against the probe")
            raise LqgDesignError(
                f"telemetry: the {name} of mode(s) {still.tolist()} are constant over the last "
                f"{M} frames: {what}")
    phasor = np.exp(-2j * np.pi * f0 * np.arange(M) / fs)
    Y, X = phasor @ y, phasor @ x
    if np.any(np.abs(X) == 0):
        raise LqgDesignError(
            f"telemetry: the commands of mode(s) {np.flatnonzero(np.abs(X) == 0).tolist()} "
            f"carry no probe: no line at {f0:g} Hz")
    og = -np.real(Y * np.conj(X)) / np.abs(X) ** 2
    resid = y + og * x                       # the differenced v, probe removed
    nperseg = min(2 ** int(np.floor(np.log2(M / 8))), 4096)
    psd = welch_psd(np.hstack([resid, x]), fs=fs, nperseg=nperseg)   # v, then the commands
    df = fs / nperseg
    band = (np.abs(psd.freqs - f0) <= max(NOISE_BAND, 3 * df)) & (np.abs(psd.freqs - f0) > 1.5 * df)
    if not np.any(band):
        raise LqgDesignError("probe.freq leaves no PSD bins near it to estimate the noise")
    # two-sided, per radian/sample, near the probe
    phi, phi_x = np.split(np.mean(psd.values[band], axis=0) * fs / 2, 2)
    contrast = np.abs(X) ** 2 / (M * phi_x)
    if np.any(contrast < MIN_LINE_CONTRAST):
        raise LqgDesignError(
            f"probe: the commands hold no line at {f0:g} Hz well above their spectrum "
            f"(power ratio {np.min(contrast):.3g} < {MIN_LINE_CONTRAST:g}): was this probe "
            "applied?")
    std = np.sqrt(M * phi / (2 * np.abs(X) ** 2))
    for arr in (og, std):
        arr.setflags(write=False)
    return OpticalGainEstimate(og, std, f0, M)
