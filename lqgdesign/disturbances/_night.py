"""Non-stationary disturbances: vibration lines and rms factors that follow schedules.

Lines
    A :class:`ScheduledVibration` is a resonance whose frequency ``f``, damping ``zeta``
    and rms per axis follow :class:`~lqgdesign.disturbances.Schedule` s. Frozen at time
    ``t`` it is exactly the line of :meth:`lqgdesign.DisturbanceModel.vibration` (the
    lines of :func:`lqgdesign.scenarios.micado`): the AR(2) of unit variance scaled by the
    rms, with the poles ``rho exp(+-j theta)`` of the continuous oscillator
    ``s^2 + 2 zeta w s + w^2`` mapped by ``z = exp(s / fs)``::

        u_k = a1 u_{k-1} + a2 u_{k-2} + sigma e_k,   d_k = rms u_k,
        a1 = 2 rho cos theta,  a2 = -rho^2,  rho = exp(-zeta w / fs),
        theta = w sqrt(1 - zeta^2) / fs,  w = 2 pi f,
        sigma^2 = (1 + a2) ((1 - a2)^2 - a1^2) / (1 - a2)      (var u = 1),

    of one-sided PSD ``S(f) = (2 / fs) rms^2 sigma^2 / |1 - a1 z^-1 - a2 z^-2|^2``,
    ``z = exp(2 j pi f / fs)`` (:func:`scheduled_vibration_psd`,
    :func:`scheduled_vibration_model`).

    In time, each axis runs that AR(2) in its *input-normal* realisation, with the
    parameters of frame ``k`` (time ``k / fs``)::

        x_{k+1} = A_k x_k + B_k e_k,    d_k = rms_k (C_k x_k + sigma_k e_k),

    ``(A, B, C) = (T A_c T^-1, T B_c, C_c T^-1)`` from the companion form ``x = (u_{k-1},
    u_{k-2})`` (``A_c = [[a1, a2], [1, 0]]``, ``B_c = [sigma, 0]^T``, ``C_c = [a1, a2]``)
    with ``T = P^(-1/2)``, ``P = [[1, r], [r, 1]]`` its stationary state covariance
    (``r = a1 / (1 - a2)``). Then ``A A^T + B B^T = I`` for *every* parameter value: the
    state keeps unit covariance however the frequency and the damping move, and ``d_k``
    has variance exactly ``rms_k^2`` at every frame. ``x_0`` is drawn from that
    stationary law (no start-up transient). An rms of 0 switches the axis off (the state
    runs on, so a line switched on appears at its stationary amplitude).

rms factors
    The atmosphere and the windshake follow their rms factor by
    :func:`scheduled_scale`: a stationary series multiplied by the factor at each frame.
    Only the rms follows the schedule; the spectral shape is kept (a stronger wind would
    also move their spectra to higher frequencies, which is not modelled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from .._linsim import lsim
from ..errors import LqgDesignError
from ..models import DisturbanceModel
from ._schedule import Schedule
from ._vibrations import Vibration

__all__ = ["ScheduledVibration", "scheduled_scale", "scheduled_vibration_model",
           "scheduled_vibration_psd", "scheduled_vibration_series"]

#: frames of a line synthesised at once (bounds the memory of long nights)
_CHUNK = 65536


@dataclass(frozen=True, eq=False)
class ScheduledVibration:
    """A vibration line whose frequency, damping and rms per axis follow schedules.

    Each field takes a number (constant) or a list of ``(t_seconds, value)`` pairs
    (:meth:`Schedule.of`). Frozen at time ``t`` the line is
    ``DisturbanceModel.vibration(freq(t), damping(t), rms(t))`` on each axis (the AR(2)
    of the :func:`~lqgdesign.scenarios.micado` lines); in time each axis runs that AR(2)
    in its input-normal realisation with the parameters of the frame, whose state keeps
    unit covariance whatever the parameters do, so the variance of frame k is exactly
    ``rms(k / fs)^2`` (:func:`scheduled_vibration_series`).

    Attributes
    ----------
    freq : Schedule
        Frequency in Hz, > 0 at every time (below fs/2, checked where fs is known).
    damping : Schedule
        Damping ratio ``zeta``, in (0, 1) at every time.
    rms_tip : Schedule
        Standard deviation of the tip vibration in mas, >= 0 at every time (0: off).
    rms_tilt : Schedule
        Standard deviation of the tilt vibration in mas, >= 0 at every time (0: off).
    """

    freq: Schedule
    damping: Schedule
    rms_tip: Schedule
    rms_tilt: Schedule

    def __post_init__(self):
        checks = {"freq": {"minimum": 0.0, "strict": True},
                  "damping": {"minimum": 0.0, "maximum": 1.0, "strict": True},
                  "rms_tip": {"minimum": 0.0}, "rms_tilt": {"minimum": 0.0}}
        for name, rng in checks.items():
            object.__setattr__(self, name, Schedule.of(getattr(self, name), name=name, **rng))

    @classmethod
    def from_vibration(cls, vibration: Vibration) -> ScheduledVibration:
        """The constant line of a :class:`Vibration` (its damping must be < 1).

        Parameters
        ----------
        vibration : Vibration
            The resonance.
        """
        if not isinstance(vibration, Vibration):
            raise LqgDesignError(
                f"vibration must be a Vibration, got {type(vibration).__name__}")
        return cls(vibration.freq, vibration.damping, vibration.rms_tip, vibration.rms_tilt)

    @property
    def events(self) -> tuple:
        """Times (s, increasing) where one of the line's schedules starts a step or a ramp."""
        return tuple(sorted({e for s in self._schedules() for e in s.events}))

    @property
    def is_constant(self) -> bool:
        """True when no parameter of the line changes."""
        return all(s.is_constant for s in self._schedules())

    def _schedules(self):
        return (self.freq, self.damping, self.rms_tip, self.rms_tilt)


def _lines(lines, fs) -> tuple:
    """The lines as a tuple of ScheduledVibration, each below fs/2 at every time."""
    items = [lines] if isinstance(lines, (Vibration, ScheduledVibration)) else list(lines)
    out = []
    for line in items:
        if isinstance(line, Vibration):
            line = ScheduledVibration.from_vibration(line)
        if not isinstance(line, ScheduledVibration):
            raise LqgDesignError(f"lines must be a sequence of Vibration or ScheduledVibration, "
                                 f"got a {type(line).__name__}")
        if line.freq.maximum >= fs / 2:
            raise LqgDesignError(f"freq of a line must stay in (0, fs/2) = (0, {fs / 2:g}) Hz, "
                                 f"got {line.freq.maximum:g}")
        out.append(line)
    return tuple(out)


def _ar2(freq, damping, fs):
    """``a1``, ``a2`` and ``sigma`` of the unit-variance AR(2) line (module docstring)."""
    w = 2 * np.pi * np.asarray(freq, dtype=float)
    zeta = np.asarray(damping, dtype=float)
    rho, theta = np.exp(-zeta * w / fs), w * np.sqrt(1 - zeta**2) / fs
    a1, a2 = 2 * rho * np.cos(theta), -(rho**2)
    sigma = np.sqrt((1 + a2) * ((1 - a2) ** 2 - a1**2) / (1 - a2))
    return a1, a2, sigma


def _input_normal(a1, a2, sigma):
    """The input-normal realisation ``(A, B, C)`` of the unit-variance AR(2), per frame:
    shapes (n, 2, 2), (n, 2), (n, 2) (module docstring)."""
    r = a1 / (1 - a2)                      # lag-1 correlation, |r| < 1 for a stable AR(2)
    p, q = 1 / np.sqrt(1 + r), 1 / np.sqrt(1 - r)
    n = np.size(a1)
    T = 0.5 * np.array([[p + q, p - q], [p - q, p + q]]).reshape(2, 2, n)
    Ti = 0.5 * np.array([[1 / p + 1 / q, 1 / p - 1 / q],
                         [1 / p - 1 / q, 1 / p + 1 / q]]).reshape(2, 2, n)
    T, Ti = np.moveaxis(T, 2, 0), np.moveaxis(Ti, 2, 0)
    Ac = np.zeros((n, 2, 2))
    Ac[:, 0, 0], Ac[:, 0, 1], Ac[:, 1, 0] = a1, a2, 1.0
    A = T @ Ac @ Ti
    B = T[:, :, 0] * np.reshape(sigma, (n, 1))
    C = np.einsum("ni,nij->nj", np.stack([np.broadcast_to(a1, (n,)),
                                         np.broadcast_to(a2, (n,))], axis=1), Ti)
    return A, B, C


def scheduled_vibration_series(lines, n_steps, *, fs, seed=None) -> np.ndarray:
    """A realisation of scheduled lines on tip and tilt, shape (n_steps, 2), mas.

    Each line and axis runs the input-normal AR(2) of the module docstring with every
    schedule at ``t = k / fs``; the lines are summed. The time-varying recursion
    ``x_{k+1} = A_k x_k + B_k e_k`` is solved over each chunk by a parallel prefix scan
    of the affine maps ``x -> A_k x + B_k e_k`` (log2 of the chunk length passes of
    products of contractions, ``||A_k|| <= 1``, so nothing grows).

    Parameters
    ----------
    lines : ScheduledVibration, Vibration or sequence of them
        The lines (none gives a zero series); each frequency below fs/2 at every time.
    n_steps : int
        Number of frames (>= 1).
    fs : float
        Frame rate in Hz (finite, > 0).
    seed : None, int or numpy.random.Generator
        Source of the random draws: first the initial states (per line, tip then tilt),
        then, per chunk of 65536 frames, the driving noise of every line and axis.

    Returns
    -------
    (n_steps, 2) array
    """
    fs = v.positive("fs", fs)
    n_steps = v.integer("n_steps", n_steps, minimum=1)
    lines = _lines(lines, fs)
    gen = v.rng(seed)
    out = np.zeros((n_steps, 2))
    if not lines:
        return out
    x = gen.standard_normal((len(lines), 2, 2))      # (line, axis, state): the stationary law I
    for c0 in range(0, n_steps, _CHUNK):
        c1 = min(n_steps, c0 + _CHUNK)
        t = np.arange(c0, c1) / fs
        e = gen.standard_normal((c1 - c0, len(lines), 2))
        for j, line in enumerate(lines):
            a1, a2, sigma = _ar2(line.freq(t), line.damping(t), fs)
            if np.all(a1 == a1[0]) and np.all(a2 == a2[0]):
                d, x[j] = _constant_run(a1[0], a2[0], sigma[0], e[:, j, :], x[j])
            else:
                A, B, C = _input_normal(a1, a2, sigma)
                xs = _affine_scan(A, B[:, None, :] * e[:, j, :, None], x[j])  # (n + 1, 2, 2)
                d = np.einsum("nj,naj->na", C, xs[:-1]) + sigma[:, None] * e[:, j, :]
                x[j] = xs[-1]
            out[c0:c1] += np.column_stack([line.rms_tip(t), line.rms_tilt(t)]) * d
    return out


def _constant_run(a1, a2, sigma, e, x0):
    """Both axes of a line whose poles do not change over the chunk, by the block LTI
    simulation: outputs (n, 2) before the rms and the final states (2, 2)."""
    A, B, C = (m[0] for m in _input_normal(np.array([a1]), np.array([a2]), np.array([sigma])))
    Z = np.zeros((2, 2))
    Ab = np.block([[A, Z], [Z, A]])
    Bb = np.block([[B[:, None], np.zeros((2, 1))], [np.zeros((2, 1)), B[:, None]]])
    # outputs: the two axes, then the four states (for the state after the chunk)
    Cb = np.vstack([np.block([[C[None, :], np.zeros((1, 2))], [np.zeros((1, 2)), C[None, :]]]),
                    np.eye(4)])
    Db = np.vstack([sigma * np.eye(2), np.zeros((4, 2))])
    y = lsim(Ab, Bb, Cb, Db, e, x0=x0.reshape(4))
    last = Ab @ y[-1, 2:] + Bb @ e[-1]
    return y[:, :2], last.reshape(2, 2)


def _affine_scan(A, u, x0):
    """States ``x_0 .. x_n`` of ``x_{k+1} = A_k x_k + u_k`` for a batch of generators
    sharing ``A``: ``A`` (n, 2, 2), ``u`` (n, g, 2), ``x0`` (g, 2); returns (n + 1, g, 2).

    Hillis-Steele inclusive scan: after the passes, ``(A_k, u_k)`` is the composition of
    the maps 0 .. k, so ``x_{k+1} = A_k x_0 + u_k`` (2 x 2 products written out)."""
    a, b, c, d = (A[:, i, j].copy() for i in (0, 1) for j in (0, 1))
    u0, u1 = u[..., 0].copy(), u[..., 1].copy()
    n, off = a.size, 1
    while off < n:
        # (A_k, u_k) <- (A_k A_{k-off}, A_k u_{k-off} + u_k), from the right end so that
        # every right-hand side is still the previous pass's
        ak, bk, ck, dk = (m[off:, None] for m in (a, b, c, d))
        p0, p1 = u0[:-off], u1[:-off]
        u0[off:], u1[off:] = u0[off:] + ak * p0 + bk * p1, u1[off:] + ck * p0 + dk * p1
        ak, bk, ck, dk = ak[:, 0], bk[:, 0], ck[:, 0], dk[:, 0]
        pa, pb, pc, pd = a[:-off], b[:-off], c[:-off], d[:-off]
        a[off:], b[off:], c[off:], d[off:] = (ak * pa + bk * pc, ak * pb + bk * pd,
                                              ck * pa + dk * pc, ck * pb + dk * pd)
        off *= 2
    xs = np.empty((n + 1,) + x0.shape)
    xs[0] = x0
    xs[1:, :, 0] = a[:, None] * x0[:, 0] + b[:, None] * x0[:, 1] + u0
    xs[1:, :, 1] = c[:, None] * x0[:, 0] + d[:, None] * x0[:, 1] + u1
    return xs


def scheduled_vibration_psd(lines, t, freqs, *, fs) -> np.ndarray:
    """One-sided PSD of the lines frozen at time ``t``: the AR(2) lines of the module
    docstring, ``S(f) = (2 / fs) rms(t)^2 sigma^2 / |1 - a1 z^-1 - a2 z^-2|^2``.

    Parameters
    ----------
    lines : ScheduledVibration, Vibration or sequence of them
        The lines (none gives zeros).
    t : float
        Time in s (finite; schedules hold beyond their ends).
    freqs : (n_freqs,) array
        Frequencies in Hz, in [0, fs/2].
    fs : float
        Frame rate in Hz (finite, > 0).

    Returns
    -------
    (n_freqs, 2) array
        Tip and tilt PSDs in mas^2/Hz.
    """
    fs = v.positive("fs", fs)
    f = v.frequencies(freqs, fs)
    lines = _lines(lines, fs)
    t = _time(t)
    w = 2 * np.pi * f / fs
    c1, c2 = np.cos(w), np.cos(2 * w)
    out = np.zeros((f.size, 2))
    for line in lines:
        a1, a2, sigma = _ar2(line.freq(t), line.damping(t), fs)
        # |1 - a1 z^-1 - a2 z^-2|^2 on the unit circle, in real arithmetic
        den = 1 + a1**2 + a2**2 + 2 * a1 * (a2 - 1) * c1 - 2 * a2 * c2
        shape = (2.0 / fs) * sigma**2 / den
        out += shape[:, None] * np.array([line.rms_tip(t), line.rms_tilt(t)]) ** 2
    return out


def scheduled_vibration_model(lines, t, *, fs) -> DisturbanceModel:
    """The lines frozen at time ``t``, as one two-mode DisturbanceModel.

    ``sum_lines stack([vibration(f(t), zeta(t), rms_tip(t)), vibration(f(t), zeta(t),
    rms_tilt(t))])`` with :meth:`DisturbanceModel.vibration` (the model of
    :func:`~lqgdesign.disturbances.vibration_model`); an axis switched off at ``t``
    (rms 0) keeps the block with a zero output row.

    Parameters
    ----------
    lines : ScheduledVibration, Vibration or sequence of them
        The lines (at least one).
    t : float
        Time in s (finite).
    fs : float
        Frame rate in Hz (finite, > 0).
    """
    fs = v.positive("fs", fs)
    lines = _lines(lines, fs)
    if not lines:
        raise LqgDesignError("lines must hold at least one line for a model")
    t = _time(t)
    model = None
    for line in lines:
        axes = []
        for rms in (line.rms_tip(t), line.rms_tilt(t)):
            unit = DisturbanceModel.vibration(line.freq(t), line.damping(t), 1.0, fs=fs)
            axes.append(DisturbanceModel(unit.A, unit.B, rms * unit.C, rms * unit.D, fs))
        block = DisturbanceModel.stack(axes)
        model = block if model is None else model + block
    return model


def scheduled_scale(d, factor, *, fs) -> np.ndarray:
    """A stationary series with its rms following a schedule: ``d_k factor(k / fs)``.

    Only the rms follows the factor; the spectral shape of ``d`` is kept, so frozen at
    time ``t`` the PSD is ``factor(t)^2`` times that of ``d``.

    Parameters
    ----------
    d : (n_steps,) or (n_steps, n_modes) array
        The stationary series, finite.
    factor : float, list of (t_seconds, value) pairs or Schedule
        The rms factor, >= 0 at every time (0 switches the component off).
    fs : float
        Frame rate in Hz (finite, > 0).

    Returns
    -------
    array
        The scaled series, in ``d``'s shape.
    """
    fs = v.positive("fs", fs)
    arr = np.asarray(v.series("d", d), dtype=float)
    sched = Schedule.of(factor, name="factor", minimum=0.0)
    out = arr * sched.sample(arr.shape[0], fs=fs)[:, None]
    return out.reshape(np.shape(d))


def _time(t) -> float:
    try:
        tt = float(t)
    except (TypeError, ValueError):
        raise LqgDesignError(f"t must be a time in s, got {t!r}") from None
    if not np.isfinite(tt):
        raise LqgDesignError(f"t must be a finite time in s, got {t!r}")
    return tt
