"""Bandwidth of a tip-tilt mirror from sine tests (the circle drawn by the PSF centre).

The test: at each frequency ``f`` the mirror is commanded ``A sin(w t)`` on tip and
``A cos(w t)`` on tilt, ``w = 2 pi f``, ``t = k / fs`` from the first recorded frame,
and a camera records the PSF centre at the command rate. A mirror with the same response
``G(f)`` on both axes makes the centre draw a circle of diameter ``2 A |G(f)|``.

Per frequency and axis the centre is fitted, by robust least squares (soft-L1 loss,
scale from the median absolute deviation, :func:`scipy.optimize.least_squares`), as

    x_k = a cos(w t_k) + b sin(w t_k) + c_0 + c_1 t_k + c_2 t_k^2 + n_k,

the polynomial absorbing a slow drift of the centre and the loss the outliers; frames
with a non-finite centre are dropped (finite centres must be at most 1e100 in magnitude,
the toolbox's limit on samples, for the fit to square them). Tip gives
``G = (b + j a) / A``, tilt ``G = (a - j b) / A``; the radius is the mean of the two
``|G| A`` and its standard error ``s sqrt(2 / N) / sqrt(2)`` (``s`` the robust residual
scale, ``N`` frames). No circle is fitted (NaN, with the reason) when the record holds
fewer than :data:`MIN_PERIODS` periods, ``f`` is not in (0, fs/2), fewer than half the
frames (or :data:`MIN_FRAMES`) have a centre, the centre is constant on an axis (the
mirror did not move), the radius is below :data:`MIN_SNR` standard errors, or the two
axes disagree (amplitudes differing by more than :data:`MAX_AXIS_MISMATCH` relative, or
phases by more than the same in radians): then the centre does not draw a circle.

:meth:`SineTest.fit` fits ``log |G|`` of an :class:`lqgdesign.Actuator` (first or second
order, the toolbox's ZOH model at ``fs``) to the measured gains, weighted by their
relative precision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize as so
from scipy.ndimage import uniform_filter1d

from .. import _validate as v
from .._linalg import spectral_radius
from .._linsim import lsim
from ..actuator import Actuator
from ..errors import LqgDesignError

__all__ = ["MAX_AXIS_MISMATCH", "MIN_FRAMES", "MIN_PERIODS", "MIN_SNR", "SINE_TEST_MODELS",
           "SineTest", "simulate_sine_test", "sine_test"]

#: fewest periods of the test frequency a record must hold
MIN_PERIODS = 3
#: smallest radius, in standard errors, for a circle
MIN_SNR = 5.0
#: largest relative difference of the tip and tilt amplitudes (and phase difference, rad)
MAX_AXIS_MISMATCH = 0.3
#: fewest frames with a centre (twice the five parameters of the per-axis fit)
MIN_FRAMES = 10
#: models :meth:`SineTest.fit` can fit
SINE_TEST_MODELS = ("first-order", "second-order")
#: most frames of one record :func:`simulate_sine_test` builds (a few arrays of this length)
MAX_SIMULATED_FRAMES = 10**7


@dataclass(frozen=True, eq=False)
class SineTest:
    """The circles of a sine test (:func:`sine_test`).

    Attributes
    ----------
    freqs : (n,) array
        Test frequencies in Hz.
    diameter : (n,) array
        Circle diameter (units of the centroids), NaN where no circle could be fitted.
    gain : (n,) array
        ``diameter / (2 amplitude)``, the mirror's ``|G(f)|``.
    gain_std : (n,) array
        Standard error of ``gain``.
    phase : (n,) array
        Phase of ``G(f)`` in radians (mean of the two axes).
    reason : tuple of str
        Empty where a circle was fitted, else why not.
    amplitude : float
        Commanded amplitude.
    fs : float
        Frame rate in Hz.
    """

    freqs: np.ndarray
    diameter: np.ndarray
    gain: np.ndarray
    gain_std: np.ndarray
    phase: np.ndarray
    reason: tuple
    amplitude: float
    fs: float

    @property
    def usable(self) -> np.ndarray:
        """Boolean mask of the frequencies with a fitted circle."""
        return np.isfinite(self.diameter)

    def fit(self, *, model: str = "first-order") -> Actuator:
        """The actuator whose ``|G(f)|`` best fits the measured gains (module docstring).

        Parameters
        ----------
        model : str
            ``"first-order"`` (bandwidth fitted) or ``"second-order"`` (bandwidth and
            damping fitted).
        """
        if model not in SINE_TEST_MODELS:
            raise LqgDesignError(f"model must be one of {SINE_TEST_MODELS}, got {model!r}")
        ok = self.usable
        n_par = 1 if model == "first-order" else 2
        if ok.sum() < n_par + 1:
            raise LqgDesignError(
                f"a {model} fit needs at least {n_par + 1} frequencies with a circle, got "
                f"{int(ok.sum())}: {self._why()}")
        f, g = self.freqs[ok], self.gain[ok]
        # 1 / relative error, capped at 1e12 (a noise-free circle may carry a zero error)
        w = 1.0 / np.maximum(self.gain_std[ok] / g, 1e-12)

        def make(p):
            if n_par == 1:
                return Actuator(math.exp(p[0]))
            return Actuator(math.exp(p[0]), order=2, damping=math.exp(p[1]))

        def residual(p):
            return w * (np.log(np.abs(make(p).response(f, fs=self.fs))) - np.log(g))

        # start: the first frequency where the gain falls below 1/sqrt(2), else the top one
        below = np.flatnonzero(g < 1 / math.sqrt(2))
        start = [math.log(f[below[0]] if below.size else f[-1])] + ([math.log(0.7)] * (n_par - 1))
        res = so.least_squares(residual, start, method="lm", xtol=1e-12)
        return make(res.x)

    def _why(self) -> str:
        lost = [f"{f:g} Hz: {r}" for f, r in zip(self.freqs, self.reason, strict=True) if r]
        return "; ".join(lost) if lost else "all frequencies fitted"


def sine_test(freqs, centroids, *, fs, amplitude) -> SineTest:
    """Fit the circle drawn by the PSF centre at each test frequency (module docstring).

    Parameters
    ----------
    freqs : (n,) array
        Test frequencies in Hz (finite, > 0).
    centroids : sequence of n arrays of shape (n_i, 2)
        PSF centre positions (tip, tilt) of each test, sampled at ``fs``; non-finite
        entries are lost frames.
    fs : float
        Frame rate in Hz (> 0) of the commands and the camera.
    amplitude : float
        Commanded amplitude (> 0), in the units of the centroids.
    """
    fs = v.positive("fs", fs)
    amp = v.positive("amplitude", amplitude)
    f = _test_freqs(freqs)
    if not isinstance(centroids, (list, tuple)) or len(centroids) != f.size:
        raise LqgDesignError(
            f"centroids must be a list of {f.size} arrays of shape (n_i, 2), one per frequency")
    out = {k: np.full(f.size, np.nan) for k in ("diameter", "gain", "std", "phase")}
    reasons = []
    for i, (fi, c) in enumerate(zip(f, centroids, strict=True)):
        if not v._is_numeric(c):
            raise LqgDesignError(f"centroids[{i}] must be a real numeric array of shape (n_i, 2) "
                                 f"(tip, tilt), got {type(c).__name__} of {np.asarray(c).dtype}")
        c = np.asarray(c, dtype=float)
        if c.ndim != 2 or c.shape[1] != 2:
            raise LqgDesignError(
                f"centroids[{i}] must have shape (n_i, 2) (tip, tilt), got {c.shape}")
        finite = np.abs(c[np.isfinite(c)])
        if finite.size and finite.max() > v.MAX_SAMPLE:
            raise LqgDesignError(
                f"centroids[{i}] must have finite entries of magnitude <= {v.MAX_SAMPLE:g} "
                f"(the fit squares them), got {finite.max():.3g}")
        why, fit = _circle(fi, c, fs, amp)
        reasons.append(why)
        if not why:
            radius, std, phase = fit
            out["diameter"][i], out["gain"][i] = 2 * radius, radius / amp
            out["std"][i], out["phase"][i] = std / amp, phase
    for arr in out.values():
        arr.setflags(write=False)
    f.setflags(write=False)
    return SineTest(f, out["diameter"], out["gain"], out["std"], out["phase"], tuple(reasons),
                    amp, fs)


def _test_freqs(freqs) -> np.ndarray:
    """The test frequencies, checked: a finite 1-D array, every value > 0 Hz."""
    f = v.matrix("freqs", freqs, ndim=1)
    if np.any(f <= 0):
        raise LqgDesignError("freqs must be > 0 Hz")
    return f


def _circle(f, c, fs, amp):
    """``(reason, (radius, its standard error, phase))``; reason empty when fitted."""
    n = c.shape[0]
    if f >= fs / 2:
        return f"frequency at or above fs/2 = {fs / 2:g} Hz", None
    if n * f / fs < MIN_PERIODS:
        return f"record of {n / fs:.3g} s holds fewer than {MIN_PERIODS} periods", None
    t = np.arange(n) / fs
    good = np.all(np.isfinite(c), axis=1)
    if good.sum() < max(n / 2, MIN_FRAMES):
        return f"PSF centre lost in {n - good.sum()} of {n} frames", None
    t, c = t[good], c[good]
    # a centre that never moves on an axis carries no circle (and leaves the fit no scale)
    still = [name for name, x in zip(("tip", "tilt"), c.T, strict=True)
             if np.ptp(x) <= 1e-12 * np.max(np.abs(x))]
    if still:
        return (f"PSF centre constant on {' and '.join(still)} over the {t.size} frames: "
                "the mirror did not move"), None
    wt = 2 * np.pi * f * t
    tn = (t - t.mean()) / max(np.ptp(t), 1e-300)
    X = np.column_stack([np.cos(wt), np.sin(wt), np.ones_like(t), tn, tn * tn])
    coef, scale = [], []
    for axis in range(2):
        # fitted in units of the axis' largest value, so that neither tiny nor huge centres
        # (up to MAX_SAMPLE) underflow or overflow in the squares of the fit
        unit = np.max(np.abs(c[:, axis]))
        x = c[:, axis] / unit
        beta = np.linalg.lstsq(X, x, rcond=None)[0]
        # a noise-free record has no residual scale: one of the signal's instead
        s0 = 1.4826 * np.median(np.abs(x - X @ beta)) or 1e-12
        res = so.least_squares(lambda b, x=x, s0=s0: (X @ b - x) / s0, beta, loss="soft_l1",
                               f_scale=2.0)
        r = x - X @ res.x
        coef.append(res.x[:2] * unit)
        # robust scale, corrected for the degrees of freedom of the fit
        scale.append(1.4826 * np.median(np.abs(r)) * math.sqrt(r.size / (r.size - X.shape[1]))
                     * unit)
    (a_x, b_x), (a_y, b_y) = coef
    g_tip, g_tilt = complex(b_x, a_x) / amp, complex(a_y, -b_y) / amp
    rad = (abs(g_tip) + abs(g_tilt)) / 2 * amp
    std = math.sqrt((scale[0] ** 2 + scale[1] ** 2) / 2) * math.sqrt(2 / t.size) / math.sqrt(2)
    if rad < MIN_SNR * std:
        return f"no circle above the noise (radius {rad:.3g} < {MIN_SNR:g} x {std:.3g})", None
    mismatch = abs(abs(g_tip) - abs(g_tilt)) / max(abs(g_tip), abs(g_tilt))
    dphase = abs(np.angle(g_tip / g_tilt)) if abs(g_tilt) > 0 else math.pi
    if mismatch > MAX_AXIS_MISMATCH or dphase > MAX_AXIS_MISMATCH:
        return (f"not a circle: tip and tilt amplitudes differ by {mismatch:.0%} and phases by "
                f"{dphase:.2f} rad"), None
    return "", (rad, std, float(np.angle(g_tip + g_tilt)))


def simulate_sine_test(actuator, freqs, *, fs, amplitude, periods: float = 20.0,
                       noise: float = 0.0, drift: float = 0.0, outliers: float = 0.0,
                       lost=(), seed=None) -> list:
    """Centroid records of a simulated sine test of ``actuator`` (input of :func:`sine_test`).

    Each record holds ``ceil(periods fs / f)`` frames (at least 64), after a lead-in (two
    periods, and the time for the actuator's slowest transient to decay by ``e^-30``)
    that is dropped.

    Parameters
    ----------
    actuator : Actuator
        The mirror tested (its discrete model at ``fs``).
    freqs : (n,) array
        Test frequencies in Hz (> 0).
    fs : float
        Frame rate in Hz (> 0).
    amplitude : float
        Commanded amplitude (> 0).
    periods : float
        Periods per record (> 0; at most ``1e7`` frames per record).
    noise : float
        Standard deviation of the white centroid noise per axis, relative to ``amplitude``
        (>= 0).
    drift : float
        Rms excursion of a slow random drift of the centre (a random walk, smoothed over
        a tenth of the record), relative to ``amplitude`` (>= 0).
    outliers : float
        Fraction of frames (in [0, 0.5)) whose centre is off by up to ``10 amplitude``.
    lost : sequence of int
        Indices of the tests in which the PSF centre is lost (all frames NaN but a few).
    seed : None, int or numpy.random.Generator
        Source of the noise, drift and outliers.
    """
    if not isinstance(actuator, Actuator):
        raise LqgDesignError(f"actuator must be an lqgdesign.Actuator, got "
                             f"{type(actuator).__name__}")
    fs, amp = v.positive("fs", fs), v.positive("amplitude", amplitude)
    f = _test_freqs(freqs)
    per = v.positive("periods", periods)
    sn = v.positive("noise", noise, allow_zero=True)
    sd = v.positive("drift", drift, allow_zero=True)
    po = v.positive("outliers", outliers, allow_zero=True)
    if po >= 0.5:
        raise LqgDesignError(f"outliers must be in [0, 0.5), got {outliers!r}")
    if isinstance(lost, (str, bytes)) or not np.iterable(lost):
        raise LqgDesignError(f"lost must be a sequence of test indices, got {lost!r}")
    lost = {v.integer("lost", i) for i in lost}
    if lost and max(lost) >= f.size:
        raise LqgDesignError(f"lost must hold test indices in [0, {f.size}), got {sorted(lost)}")
    gen = v.rng(seed)
    mats = actuator.matrices(fs=fs)
    # the lead-in lets the actuator's slowest transient decay by e^-30
    rho = spectral_radius(mats[0]) if mats[0].size else 0.0
    settle = 0.0 if rho == 0 else (30 / -math.log(rho) if rho < 1 else math.inf)
    out = []
    frames = np.maximum(64, np.ceil(per * fs / f))
    lead = np.ceil(2 * fs / f) + np.ceil(settle) + actuator.delay
    worst = int(np.argmax(frames + lead))
    if frames[worst] + lead[worst] > MAX_SIMULATED_FRAMES:
        raise LqgDesignError(
            f"the record at {f[worst]:g} Hz would hold {frames[worst] + lead[worst]:.3g} frames "
            f"({frames[worst]:.3g} for periods = {per:g}, a lead-in of {lead[worst]:.3g} "
            f"for the actuator to settle); simulate_sine_test builds at most "
            f"{MAX_SIMULATED_FRAMES:g}")
    for i, fi in enumerate(f):
        n, lead_i = int(frames[i]), int(lead[i])
        k = np.arange(-lead_i, n)
        w = 2 * np.pi * fi * k / fs
        cmd = amp * np.column_stack([np.sin(w), np.cos(w)])
        pos = np.column_stack([lsim(*mats, cmd[:, [j]])[:, 0] for j in range(2)])[lead_i:]
        if sd > 0:
            walk = np.cumsum(gen.standard_normal((n, 2)), axis=0)
            walk = uniform_filter1d(walk, size=max(1, n // 10), axis=0, mode="nearest")
            walk -= walk.mean(axis=0)
            pos = pos + walk / max(walk.std(), 1e-300) * sd * amp
        pos = pos + gen.standard_normal((n, 2)) * sn * amp
        if po > 0:
            hit = gen.random(n) < po
            pos[hit] += gen.uniform(-10, 10, (hit.sum(), 2)) * amp
        if i in lost:
            keep = gen.random(n) < 0.1
            pos[~keep] = np.nan
        out.append(pos)
    return out

