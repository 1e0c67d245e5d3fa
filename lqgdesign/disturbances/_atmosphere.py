"""Atmospheric tip-tilt: temporal PSD under frozen flow, its sampled form, and series.

Model
    Von Karman phase spectrum of each layer, spatial frequency ``k`` in cycles/m
    (Conan, Rousset & Madec 1995, JOSA A 12, 1559, eq. 4)::

        W(k) = 0.0229 r0^(-5/3) (k^2 + 1/L0^2)^(-11/6)      [rad^2 m^2 at the r0 wavelength]

    (``0.0229 = (24/5 Gamma(6/5))^(5/6) Gamma(11/6)^2 / (2 pi^(11/3))``). The
    tilt angle ``alpha_x`` is the least-squares (Z-) tilt of the wavefront
    ``(lambda / 2 pi) phi`` over an annular pupil of diameter ``D`` and
    obstruction ratio ``eps``; its filter, from the Fourier transform of
    ``x`` on the annulus (Noll 1976, JOSA 66, 207, eq. 8 for ``eps = 0``), is::

        |H(k)|^2 = (lambda / 2 pi D)^2 (256 / pi^2) cos^2(theta_k)
                   [J2(pi D k) - eps^2 J2(pi eps D k)]^2 / ((1 - eps^4)^2 (D k)^2)

    For ``eps = 0`` this is ``alpha = 4 a / D`` with ``a`` the Noll tilt coefficient.
    A layer moving at speed ``v`` in direction ``psi`` (from the tip axis x) gives,
    by Taylor's hypothesis (``f = k_par v``; Conan et al. 1995, eq. 17), the
    one-sided temporal PSDs along and across the wind::

        S_par(f)  = (2 / v) int dk_perp W(k) |H|^2 with cos^2 -> k_par^2 / k^2
        S_perp(f) = (2 / v) int dk_perp W(k) |H|^2 with cos^2 -> k_perp^2 / k^2

    and tip = ``cos^2 psi S_par + sin^2 psi S_perp``, tilt = ``sin^2 psi S_par +
    cos^2 psi S_perp`` (the cross term is odd in ``k_perp``). Layers add with
    their Cn2 weights. In the dimensionless ``q = f D / v`` each layer is
    ``S(f) = sigma2 (D / v) G(q)`` with ``G`` depending only on ``D / L0`` and
    ``eps``; ``G`` is integrated numerically once per (D/L0, eps) and cached.

Accuracy (stated, and checked in the tests)
    ``G`` is computed for ``q`` in ``[q_lo, 1000]`` (40 points per decade,
    trapezoid rule on ``k_perp`` nodes resolving both the ``1/q`` scale and the
    Bessel oscillation, 1e-6 tail truncation) and interpolated log-log. Above
    ``q = 1000`` (``f > 1000 v / D``, 150 Hz for v = 5.8 m/s) the Kolmogorov
    asymptote ``G ~ q^(-17/3)`` is used with its analytic constant (Bessel
    oscillation averaged, ``J2^2(x) -> 1 / (pi x)``). The along-wind PSD of a
    single layer has notches (zeros of J2) and, for ``q > 10``, a ripple of up to
    ~10% about that asymptote that averages out over a decade; the grid samples
    but does not resolve them (a sum of layers smooths them). Below ``q_lo``
    the exact low-frequency laws are used: for finite ``L0`` the along-wind PSD
    vanishes as ``f^2`` and the cross-wind PSD is flat; for infinite ``L0`` both
    go as ``f^(-2/3)``; ``q_lo = 1e-3 min(D / L0, 1)`` (``1e-5`` for infinite
    ``L0``). Measured: the integral of the temporal PSD agrees with the direct
    spatial integral (:meth:`AtmosphericTilt.variance`) to 0.2%.

Units: tip and tilt in mas on sky, PSDs one-sided in mas^2/Hz. ``r0`` is given at
zenith at ``wavelength``; along the line of sight at zenith angle ``z`` it is
``r0 cos(z)^(3/5)``, and ``r0`` scales as ``lambda^(6/5)`` (Roddier 1981, Prog.
Optics 19). The tilt angle is achromatic.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources

import numpy as np
from scipy.special import gamma, j0, j1

from .. import _validate as v
from ..errors import DataFileError, LqgDesignError
from ..models import Psd
from ._psd_series import DEFAULT_GRID, fft_grid, grid_size, sampled_psd, synthesize

__all__ = ["ELT_DIAMETER", "MAS_PER_RAD", "Atmosphere", "AtmosphericTilt", "Profile"]

#: milliarcseconds per radian
#: diameter of the ELT primary mirror, m (the default pupil of the disturbance models)
ELT_DIAMETER = 38.5
MAS_PER_RAD = 180.0 / np.pi * 3600e3

#: Von Karman constant ``(24/5 Gamma(6/5))^(5/6) Gamma(11/6)^2 / (2 pi^(11/3))`` ~ 0.0229.
VK_CONSTANT = (24 / 5 * gamma(6 / 5)) ** (5 / 6) * gamma(11 / 6) ** 2 / (2 * np.pi ** (11 / 3))

#: r0 at 500 nm at zenith of the ESO median profile: ``0.98 lambda / seeing`` with
#: seeing 0.644 arcsec (ESO-258292; ``shared/data/README.md``).
ESO_MEDIAN_SEEING = 0.644

_Q_MAX = 1000.0
_PER_DECADE = 40


@dataclass(frozen=True, eq=False)
class Profile:
    """Turbulence profile: layers with Cn2 weights, wind speeds and directions.

    The four arrays must have the same length (>= 1); scalars count as length 1.

    Parameters
    ----------
    heights : (n_layers,) array
        Layer altitudes in m, finite (kept for reference; on-axis tip-tilt does not
        use them).
    weights : (n_layers,) array
        Cn2 fractions, finite, >= 0 with a positive sum; normalised to sum 1.
    wind_speed : (n_layers,) array
        Wind speed of each layer in m/s, finite and > 0.
    wind_direction : (n_layers,) array
        Wind direction of each layer in degrees from the tip (x) axis, finite.
    """

    heights: np.ndarray
    weights: np.ndarray
    wind_speed: np.ndarray
    wind_direction: np.ndarray

    def __post_init__(self):
        arrays = {name: v.matrix(name, getattr(self, name), ndim=1)
                  for name in ("heights", "weights", "wind_speed", "wind_direction")}
        n = arrays["weights"].size
        if n < 1 or any(a.size != n for a in arrays.values()):
            raise LqgDesignError(
                "heights, weights, wind_speed and wind_direction must have the same length "
                f"(>= 1), got {[a.size for a in arrays.values()]}")
        w = arrays["weights"]
        if np.any(w < 0) or w.sum() <= 0:
            raise LqgDesignError("weights must be >= 0 with a positive sum")
        if np.any(arrays["wind_speed"] <= 0):
            raise LqgDesignError("wind_speed must be > 0 m/s for every layer")
        arrays["weights"] = w / w.sum()
        for name, a in arrays.items():
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n_layers(self) -> int:
        """Number of layers."""
        return self.weights.size

    @classmethod
    def single_layer(cls, wind_speed, *, wind_direction=0.0, height=0.0) -> Profile:
        """One layer carrying all the turbulence (the 'equivalent layer').

        Parameters
        ----------
        wind_speed : float
            Wind speed of the layer in m/s, finite and > 0.
        wind_direction : float
            Wind direction in degrees from the tip (x) axis, finite. Default 0.
        height : float
            Altitude of the layer in m, finite (kept for reference). Default 0.
        """
        return cls([height], [1.0], [v.positive("wind_speed", wind_speed)], [wind_direction])

    @classmethod
    def from_json(cls, path) -> Profile:
        """Read a profile file with keys ``heights_m``, ``cn2_weights``, ``wind_speed_m_s``,
        ``wind_direction_deg`` (the layout of ``eso35_median_profile.json``).

        Parameters
        ----------
        path : str or path-like
            JSON file holding those four keys, each a list with one value per layer
            (units m, fraction, m/s, degrees). A file that cannot be opened or parsed,
            or lacks a key, raises :class:`~lqgdesign.errors.DataFileError`; values
            out of range raise as for :class:`Profile`.
        """
        try:
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
            cols = [data[k] for k in ("heights_m", "cn2_weights", "wind_speed_m_s",
                                      "wind_direction_deg")]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise DataFileError(f"path {str(path)!r} is not a readable profile file: {exc}") \
                from None
        return cls(*cols)

    @classmethod
    def eso35_median(cls) -> Profile:
        """ESO 35-layer median profile (ESO-258292, values as in TIPTOP's MICADO_SCAO.ini, MIT)."""
        ref = resources.files("lqgdesign") / "data" / "eso35_median_profile.json"
        with resources.as_file(ref) as path:
            return cls.from_json(path)


@dataclass(frozen=True, eq=False)
class Atmosphere:
    """Turbulence conditions.

    Parameters
    ----------
    r0 : float
        Fried parameter in m at ``wavelength``, at zenith (> 0). Default: the
        ESO median, ``0.98 * 500 nm / 0.644 arcsec = 0.157 m``.
    L0 : float
        Outer scale in m (> 0; ``numpy.inf`` for Kolmogorov).
    zenith_angle : float
        Degrees, in [0, 90). ``r0`` along the line of sight is ``r0 cos(z)^(3/5)``.
    wavelength : float
        Wavelength in m at which ``r0`` is given (> 0).
    profile : Profile
        Turbulence layers. Default: the ESO 35-layer median (:meth:`Profile.eso35_median`).
    """

    r0: float = 0.98 * 500e-9 / (ESO_MEDIAN_SEEING / 206264.80624709636)
    L0: float = 25.0
    zenith_angle: float = 0.0
    wavelength: float = 500e-9
    profile: Profile = field(default_factory=Profile.eso35_median)

    def __post_init__(self):
        object.__setattr__(self, "r0", v.positive("r0", self.r0))
        L0 = float(self.L0) if v._is_numeric(self.L0) else self.L0
        if not (isinstance(L0, float) and (L0 == np.inf or (np.isfinite(L0) and L0 > 0))):
            raise LqgDesignError(f"L0 must be > 0 m (or numpy.inf), got {self.L0!r}")
        object.__setattr__(self, "L0", L0)
        z = v.positive("zenith_angle", self.zenith_angle, allow_zero=True)
        if z >= 90:
            raise LqgDesignError(f"zenith_angle must be in [0, 90) degrees, got {z:g}")
        object.__setattr__(self, "zenith_angle", z)
        object.__setattr__(self, "wavelength", v.positive("wavelength", self.wavelength))
        if not isinstance(self.profile, Profile):
            raise LqgDesignError(
                f"profile must be a Profile, got {type(self.profile).__name__}")

    def r0_los(self, *, wavelength=None) -> float:
        """r0 along the line of sight at ``wavelength`` (default: ``self.wavelength``), m.

        ``r0(lambda, z) = r0 (lambda / lambda_r0)^(6/5) cos(z)^(3/5)``.

        Parameters
        ----------
        wavelength : float or None
            Wavelength in m at which r0 is wanted (finite, > 0). None: the
            atmosphere's own ``wavelength``.
        """
        lam = self.wavelength if wavelength is None else v.positive("wavelength", wavelength)
        return (self.r0 * (lam / self.wavelength) ** 1.2
                * np.cos(np.radians(self.zenith_angle)) ** 0.6)


@dataclass(frozen=True, eq=False)
class AtmosphericTilt:
    """Tip and tilt of the turbulence seen by a telescope, in mas on sky.

    Parameters
    ----------
    atmosphere : Atmosphere
        Turbulence conditions. Default: ``Atmosphere()`` (ESO median at zenith).
    diameter : float
        Pupil diameter D in m (finite, > 0). Default 38.5 (ELT).
    obstruction : float
        Central obstruction ratio, in [0, 1). Default 0 (ELT: 0.28).
    """

    atmosphere: Atmosphere = field(default_factory=Atmosphere)
    diameter: float = ELT_DIAMETER
    obstruction: float = 0.0

    def __post_init__(self):
        if not isinstance(self.atmosphere, Atmosphere):
            raise LqgDesignError(
                f"atmosphere must be an Atmosphere, got {type(self.atmosphere).__name__}")
        object.__setattr__(self, "diameter", v.positive("diameter", self.diameter))
        eps = v.positive("obstruction", self.obstruction, allow_zero=True)
        if eps >= 1:
            raise LqgDesignError(f"obstruction must be in [0, 1), got {eps:g}")
        object.__setattr__(self, "obstruction", eps)

    # ------------------------------------------------------------------ constants
    @property
    def _beta(self) -> float:
        return self.diameter / self.atmosphere.L0

    @property
    def _sigma2(self) -> float:
        """Scale ``(lambda / 2 pi D)^2 c (D / r0)^(5/3) 512 / (pi^2 (1 - eps^4)^2)`` in mas^2."""
        atm, D, eps = self.atmosphere, self.diameter, self.obstruction
        lam = atm.wavelength
        return ((lam / (2 * np.pi * D)) ** 2 * VK_CONSTANT * (D / atm.r0_los()) ** (5 / 3)
                * 512 / (np.pi**2 * (1 - eps**4) ** 2) * MAS_PER_RAD**2)

    # ------------------------------------------------------------------ results
    def variance(self) -> np.ndarray:
        """Tilt variance per axis (tip, tilt), mas^2, from the spatial spectrum directly.

        ``sigma^2 = int d^2k W(k) |H(k)|^2``, computed as the radial integral
        ``sigma2 (pi / 2) int_0^inf x g(x) dx`` (``x = D k``), independent of the wind.
        """
        x = _radial_nodes(self._beta)
        total = 0.5 * np.pi * np.trapezoid(x * _g(x, self._beta, self.obstruction), x)
        return np.full(2, self._sigma2 * total)

    def psd(self, freqs) -> np.ndarray:
        """One-sided temporal PSD of tip and tilt, shape (n_freqs, 2), mas^2/Hz.

        Continuous time, before frame averaging and sampling.

        Parameters
        ----------
        freqs : array_like
            Frequencies in Hz, 1-D (a scalar is promoted), finite and >= 0; > 0 for
            an infinite outer scale (the PSD diverges at 0 Hz).
        """
        f = _temporal_freqs(freqs, self.atmosphere)
        prof, D = self.atmosphere.profile, self.diameter
        q_grid, ga, gc, lo = _kernel(self._beta, self.obstruction)
        out = np.zeros((f.size, 2))
        for w, speed, psi in zip(prof.weights, prof.wind_speed,
                                 np.radians(prof.wind_direction), strict=True):
            q = f * D / speed
            g_par, g_perp = _eval_kernel(q, q_grid, ga, gc, lo, self.obstruction)
            c2, s2 = np.cos(psi) ** 2, np.sin(psi) ** 2
            scale = w * D / speed
            out[:, 0] += scale * (c2 * g_par + s2 * g_perp)
            out[:, 1] += scale * (s2 * g_par + c2 * g_perp)
        return self._sigma2 * out

    def sampled_psd(self, *, fs, n_grid: int = DEFAULT_GRID, n_alias: int = 4) -> Psd:
        """PSD of the frame-averaged tip and tilt sampled at ``fs`` (what the loop sees).

        On the grid ``j fs / n_grid``, ``j = 0 .. n_grid/2``; see
        :func:`lqgdesign.disturbances.sampled_psd`. Needs a finite ``L0``.

        Parameters
        ----------
        fs : float
            Frame rate in Hz (finite, > 0).
        n_grid : int
            Number of points per period of the frequency grid, even and >= 2
            (the table has ``n_grid / 2 + 1`` rows). Default ``2**16``.
        n_alias : int
            Folded bands kept on each side of ``[0, fs/2]`` (>= 0). Default 4.

        Returns
        -------
        Psd
            Two modes (tip, tilt), mas^2/Hz, at rate ``fs``.
        """
        fs = v.positive("fs", fs)
        if self.atmosphere.L0 == np.inf:
            raise LqgDesignError("L0 must be finite for a sampled PSD (it diverges at 0 Hz)")
        f = fft_grid(fs=fs, n_grid=n_grid)
        n_alias = v.integer("n_alias", n_alias, minimum=0)
        # the folded sum needs the PSD at (2 n_alias + 1) n_grid / 2 frequencies; it is
        # evaluated on a log grid of 400 points per decade (10 times finer than the kernel
        # table) and interpolated log-log: the variance changes by < 1e-4 and single
        # values by < 3% (at the deep along-wind notches of single layers)
        f_lo, f_hi = f[1], (n_alias + 1) * fs
        f_log = np.geomspace(f_lo, f_hi, int(np.ceil(400 * np.log10(f_hi / f_lo))) + 1)
        log_s = np.log(self.psd(f_log))
        s_zero = self.psd([0.0])[0]

        def fast(freq):
            out = np.empty((freq.size, 2))
            zero = freq <= 0
            out[zero] = s_zero
            lf = np.log(np.clip(freq[~zero], f_lo, f_hi))
            out[~zero] = np.exp(np.column_stack(
                [np.interp(lf, np.log(f_log), log_s[:, i]) for i in range(2)]))
            return out

        return Psd(f, sampled_psd(fast, f, fs=fs, n_alias=n_alias), fs)

    def series(self, n_steps, *, fs, seed=None) -> np.ndarray:
        """Frame-averaged tip and tilt at ``fs``, shape (n_steps, 2), mas; PSD ``sampled_psd``.

        Parameters
        ----------
        n_steps : int
            Number of frames (>= 1).
        fs : float
            Frame rate in Hz (finite, > 0).
        seed : None, int or numpy.random.Generator
            Source of the random draws: None (fresh entropy), a non-negative integer
            seed, or a generator (used as it is).
        """
        fs = v.positive("fs", fs)
        n_steps = v.integer("n_steps", n_steps, minimum=1)
        return synthesize(self.sampled_psd(fs=fs, n_grid=grid_size(n_steps)), n_steps, seed=seed)


def _temporal_freqs(freqs, atmosphere) -> np.ndarray:
    """The frequencies (Hz) of a temporal PSD, checked: >= 0, and > 0 for an infinite L0."""
    f = v.matrix("freqs", freqs, ndim=1)
    if np.any(f < 0):
        raise LqgDesignError("freqs must be >= 0 Hz")
    if atmosphere.L0 == np.inf and np.any(f == 0):
        raise LqgDesignError(
            "freqs must be > 0 Hz for an infinite outer scale (the PSD diverges at 0)")
    return f


# ---------------------------------------------------------------------- kernel
def _g(x, beta, eps) -> np.ndarray:
    """``(x^2 + beta^2)^(-11/6) [J2(pi x) - eps^2 J2(pi eps x)]^2 / x^2`` (x = D k > 0)."""
    x = np.asarray(x, dtype=float)
    out = np.zeros_like(x)
    pos = x > 0
    xp = x[pos]
    filt = _j2(np.pi * xp)
    if eps > 0:
        filt = filt - eps**2 * _j2(np.pi * eps * xp)
    out[pos] = (xp**2 + beta**2) ** (-11 / 6) * filt**2 / xp**2
    return out


def _j2(x):
    """J2 from J0 and J1 (recurrence ``J2 = 2 J1 / x - J0``), with its series near 0."""
    x = np.asarray(x, dtype=float)
    small = x < 1e-2
    safe = np.where(small, 1.0, x)
    return np.where(small, x**2 / 8 - x**4 / 96, 2 * j1(safe) / safe - j0(safe))


def _radial_nodes(beta) -> np.ndarray:
    """Nodes in ``x = D k`` for the radial integral: log below 1, 1/32 steps to 400."""
    low = min(1e-4, 1e-4 * beta) if beta > 0 else 1e-9
    return np.concatenate([[0.0], np.geomspace(low, 1.0, 600)[:-1], np.arange(1.0, 400.0, 1 / 32)])


def _asymptote(eps):
    """Constants ``A_par, A_perp`` of ``G ~ A q^(-17/3)`` (J2^2(pi x) -> 1/(pi^2 x))."""
    c = 2 * (1 + eps**3) / np.pi**2
    a_par = c * np.sqrt(np.pi) / 2 * gamma(23 / 6) / gamma(13 / 3)
    a_perp = c * np.sqrt(np.pi) / 4 * gamma(17 / 6) / gamma(13 / 3)
    return a_par, a_perp


@lru_cache(maxsize=16)
def _kernel(beta: float, eps: float):
    """``G_par(q), G_perp(q)`` on a log grid of q = f D / v (dimensionless, cached).

    ``G_par(q) = 2 int_0^inf dy g(sqrt(q^2+y^2)) q^2 / (q^2 + y^2)`` and ``G_perp``
    with ``y^2`` in the numerator (the factor 2 folds ``y < 0``).
    """
    q_lo = 1e-3 * min(beta, 1.0) if beta > 0 else 1e-5
    q_grid = np.geomspace(q_lo, _Q_MAX, int(round(np.log10(_Q_MAX / q_lo) * _PER_DECADE)) + 1)
    ga = np.empty_like(q_grid)
    gc = np.empty_like(q_grid)
    for i, q in enumerate(q_grid):
        y_max = max(10 * q, 50.0)
        # q sinh(u) nodes resolve the 1/q scale near y = 0 and decades beyond;
        # 1/8 steps resolve the Bessel oscillation (period ~1 in x)
        y = np.union1d(q * np.sinh(np.linspace(0, np.arcsinh(y_max / q), 400)),
                       np.arange(0.0, y_max, 0.125))
        k2 = q**2 + y**2
        gk = _g(np.sqrt(k2), beta, eps)
        ga[i] = 2 * np.trapezoid(gk * q**2 / k2, y)
        gc[i] = 2 * np.trapezoid(gk * y**2 / k2, y)
    # low-frequency laws below q_lo: along-wind ~ q^2, cross-wind flat (finite L0);
    # both ~ q^(-2/3) (infinite L0)
    lo = (2.0, 0.0) if beta > 0 else (-2 / 3, -2 / 3)
    for arr in (q_grid, ga, gc):
        arr.setflags(write=False)
    return q_grid, ga, gc, lo


def _eval_kernel(q, q_grid, ga, gc, lo, eps):
    """Evaluate ``G_par, G_perp`` at q >= 0: log-log interpolation, exact laws outside."""
    q = np.asarray(q, dtype=float)
    out = []
    a_hi = _asymptote(eps)
    for table, slope, a in zip((ga, gc), lo, a_hi, strict=True):
        res = np.empty_like(q)
        mid = (q >= q_grid[0]) & (q <= q_grid[-1])
        res[mid] = np.exp(np.interp(np.log(q[mid]), np.log(q_grid), np.log(table)))
        low = q < q_grid[0]
        with np.errstate(divide="ignore"):
            res[low] = table[0] * (q[low] / q_grid[0]) ** slope
        high = q > q_grid[-1]
        res[high] = a * q[high] ** (-17 / 3)
        out.append(res)
    return out
