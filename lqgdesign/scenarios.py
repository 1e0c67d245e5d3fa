"""Ready-made disturbance scenarios with their exact PSDs (MICADO SCAO tip-tilt and high orders).

:func:`micado` builds the conditions of the MICADO study (design note): ELT
(D = 38.5 m), 500 Hz loop with a 2-frame delay, pyramid WFS at 700 nm, PSF at
2200 nm, ESO 35-layer median profile (or one equivalent layer at 9.79 m/s),
r0 = 0.157 m at 500 nm at zenith seen at 30 deg zenith angle (0.144 m), L0 = 25 m,
plus, by case, the ELT windshake scaled to 10 times the atmospheric tilt rms and
vibrations at 20, 60 and 200 Hz totalling 42 mas rms per axis. The tilt filter
is the unobstructed Noll one (``alpha = 4 a / D``), the convention of the
windshake table and of the design note's figures (about 9.6 mas rms per axis);
the WFS photon budget uses the 0.28 obstruction.

Each component is drawn with exactly the PSD stored in ``Scenario.psds`` (FFT
synthesis for the atmosphere and windshake, the AR(2) state-space model for the
vibrations), so ``minimum_variance(scenario.total_psd(), scenario.loop,
scenario.noise_var)`` is the bound of the very disturbance series in ``.d``.

:func:`micado_high_orders` is the same telescope and turbulence on Zernike modes beyond
tip-tilt (nm of wavefront, :class:`~lqgdesign.disturbances.ModalAtmosphere`), with the
pyramid noise per mode (:meth:`~lqgdesign.disturbances.PyramidNoise.modal_variance`) and,
as an option, vibrations on the two astigmatisms (Noll 5 and 6), which MICADO expects but
whose lines no public document fixes: their frequencies, dampings and amplitudes are the
user's.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from . import _validate as v
from .analysis._strehl import tip_tilt_strehl
from .disturbances._atmosphere import ELT_DIAMETER, Atmosphere, AtmosphericTilt, Profile
from .disturbances._modal import ModalAtmosphere
from .disturbances._psd_series import fft_grid, grid_size, synthesize
from .disturbances._vibrations import MICADO_DAMPING as MICADO_VIBRATION_DAMPING
from .disturbances._vibrations import micado_vibrations, vibration_model
from .disturbances._wfs_noise import PyramidNoise, _magnitude
from .disturbances._windshake import Windshake
from .errors import LqgDesignError
from .loop import Loop
from .models import DisturbanceModel, Psd

__all__ = ["ASTIGMATISM", "MICADO_CASES", "MICADO_DELAY", "MICADO_DIAMETER",
           "MICADO_EQUIVALENT_WIND", "MICADO_FS", "MICADO_HIGH_ORDERS", "MICADO_MAGNITUDE",
           "MICADO_MAX_DURATION",
           "MICADO_PSF_WAVELENGTH", "MICADO_WFS_WAVELENGTH", "MICADO_WINDSHAKE_FACTOR",
           "MICADO_ZENITH", "Scenario", "micado", "micado_high_orders"]

#: The cases of :func:`micado`, each adding one component to the previous.
MICADO_CASES = ("atm", "atm+windshake", "atm+windshake+vibrations")

MICADO_FS = 500.0
#: the guide-star magnitude of the MICADO study's default case
MICADO_MAGNITUDE = 13.25
#: longest scenario in s (1e7 frames at 500 Hz: a few hundred MB per series of two modes;
#: longer would exhaust memory rather than fail cleanly)
MICADO_MAX_DURATION = 20_000.0
MICADO_DELAY = 2
MICADO_DIAMETER = ELT_DIAMETER
MICADO_ZENITH = 30.0
MICADO_WFS_WAVELENGTH = 700e-9
MICADO_PSF_WAVELENGTH = 2200e-9
MICADO_EQUIVALENT_WIND = 9.79
MICADO_WINDSHAKE_FACTOR = 10.0
#: Noll indices of the two astigmatisms (cos 2 theta, sin 2 theta)
ASTIGMATISM = (5, 6)
#: the default modes of :func:`micado_high_orders`: Noll 4 to 21, radial orders 2 to 5
MICADO_HIGH_ORDERS = tuple(range(4, 22))


@dataclass(frozen=True, eq=False)
class Scenario:
    """A noise-free modal disturbance, its loop, noise level and exact PSDs.

    Attributes
    ----------
    case : str
        The components included: one of :data:`MICADO_CASES` for :func:`micado`,
        ``"high-orders"`` or ``"high-orders+vibrations"`` for :func:`micado_high_orders`.
    d : (n_steps, n_modes) array
        The disturbance series d_k (noise free, frame averaged), in ``unit``.
    components : mapping of str to (n_steps, n_modes) array
        Component name -> its series, the parts summed in ``d``.
    psds : mapping of str to Psd
        Component name -> the exact PSD (in ``unit`` squared per Hz, on [0, fs/2]) of its
        series.
    loop : Loop
        Loop rate and delay (500 Hz, 2 frames for :func:`micado`).
    noise_var : (n_modes,) array
        WFS noise variance per mode per frame at ``magnitude``, in ``unit`` squared.
    magnitude : float
        Guide-star magnitude in the sensing band.
    fs : float
        Frame rate in Hz.
    models : mapping of str to DisturbanceModel
        Component name -> state-space model, for the components that have one on every
        mode (the vibrations of :func:`micado`; none for :func:`micado_high_orders`, whose
        lines are on two of its modes).
    wfs_wavelength : float
        Sensing wavelength in m.
    psf_wavelength : float
        Imaging (PSF) wavelength in m, used by :meth:`tip_tilt_strehl`.
    diameter : float
        Pupil diameter in m.
    modes : tuple of int
        Noll index of each column: (2, 3) for tip and tilt.
    unit : str
        ``"mas"`` (tip and tilt on sky) or ``"nm"`` (wavefront, the high orders).
    """

    case: str
    d: np.ndarray
    components: MappingProxyType
    psds: MappingProxyType
    loop: Loop
    noise_var: np.ndarray
    magnitude: float
    fs: float
    models: MappingProxyType
    wfs_wavelength: float
    psf_wavelength: float
    diameter: float
    modes: tuple = (2, 3)
    unit: str = "mas"

    def total_psd(self) -> Psd:
        """PSD of ``d``: the sum of the (independent) components' PSDs."""
        parts = list(self.psds.values())
        return Psd(parts[0].freqs, sum(p.values for p in parts), self.fs)

    def tip_tilt_strehl(self, variance) -> np.ndarray:
        """Strehl ratio at ``psf_wavelength`` for a tip-tilt jitter of ``variance`` mas^2 per
        axis: :func:`lqgdesign.analysis.tip_tilt_strehl` on this scenario's telescope.

        Parameters
        ----------
        variance : float or array_like
            Residual tip-tilt variance per axis in mas^2, finite and >= 0 (e.g. the
            output of :func:`lqgdesign.residual_variance`); the result has its shape.
        """
        if self.unit != "mas":
            raise LqgDesignError(f"tip_tilt_strehl needs a tip-tilt scenario (unit mas), this "
                                 f"one is in {self.unit}: use lqgdesign.analysis.strehl")
        return tip_tilt_strehl(variance, wavelength=self.psf_wavelength,
                               diameter=self.diameter)


def micado(case: str = "atm+windshake+vibrations", *, magnitude=MICADO_MAGNITUDE, duration=10.0,
           seed=None, equivalent_layer: bool = False,
           noise: PyramidNoise | None = None,
           vibration_damping: float = MICADO_VIBRATION_DAMPING) -> Scenario:
    """The MICADO SCAO tip-tilt scenario of one case at one guide-star magnitude.

    Parameters
    ----------
    case : str
        One of ``"atm"``, ``"atm+windshake"``, ``"atm+windshake+vibrations"``
        (the default).
    magnitude : float
        Guide-star magnitude in the sensing band (see ``PyramidNoise``), finite and
        in [-5, 25]. Default 13.25.
    duration : float
        Length of the series in s (finite, > 0, at most :data:`MICADO_MAX_DURATION`);
        ``n_steps = round(duration * 500)``
        must be >= 2. Default 10.
    seed : None, int or numpy.random.Generator
        Source of the random draws: None (fresh entropy), a non-negative integer
        seed, or a generator. The components are drawn in the order atmosphere,
        windshake, vibrations from one generator, so the same seed gives the same
        atmosphere in every case.
    equivalent_layer : bool
        Use one layer at 9.79 m/s instead of the 35-layer profile. Default False.
    noise : PyramidNoise or None
        WFS noise model, with ``fs`` = 500 Hz. Default None: ``PyramidNoise()``.
    vibration_damping : float
        Damping ratio of every vibration line (> 0). Default 0.001, the seed's value; a
        line of damping ``zeta`` at ``f`` has a half-power width ``2 zeta f``, and its part
        that no controller can predict shrinks with it.
    """
    if case not in MICADO_CASES:
        raise LqgDesignError(f"case must be one of {MICADO_CASES}, got {case!r}")
    damping = v.positive("vibration_damping", vibration_damping)
    mag = float(_magnitude(magnitude))
    n_steps = _n_steps(duration)
    noise = _pyramid_noise(noise)
    gen = v.rng(seed)
    n_grid, fs = grid_size(n_steps), MICADO_FS
    tilt = AtmosphericTilt(_atmosphere(equivalent_layer), diameter=MICADO_DIAMETER)
    psds, series, models = {}, {}, {}
    psds["atm"] = tilt.sampled_psd(fs=fs, n_grid=n_grid)
    series["atm"] = synthesize(psds["atm"], n_steps, seed=gen)
    if "windshake" in case:
        atm_rms = float(np.sqrt(np.mean(tilt.variance())))
        ws = Windshake.elt(diameter=MICADO_DIAMETER).scaled_to(MICADO_WINDSHAKE_FACTOR * atm_rms)
        psds["windshake"] = ws.sampled_psd(fs=fs, n_grid=n_grid)
        series["windshake"] = synthesize(psds["windshake"], n_steps, seed=gen)
    if "vibrations" in case:
        model: DisturbanceModel = vibration_model(
            micado_vibrations(damping=damping), fs=fs)
        f = fft_grid(fs=fs, n_grid=n_grid)
        psds["vibrations"] = Psd(f, model.psd(f), fs)
        series["vibrations"] = model.simulate(n_steps, seed=gen)
        models["vibrations"] = model
    return _scenario(case, series, psds, models, np.full(2, float(noise.variance(mag))), mag,
                     modes=(2, 3), unit="mas")


def micado_high_orders(*, modes=MICADO_HIGH_ORDERS, magnitude=MICADO_MAGNITUDE, duration=10.0,
                       seed=None, equivalent_layer: bool = False,
                       noise: PyramidNoise | None = None,
                       astigmatism_vibrations=None) -> Scenario:
    """The MICADO turbulence on Zernike modes beyond tip-tilt, in nm of wavefront.

    The telescope, loop and turbulence of :func:`micado` (ELT pupil without obstruction,
    500 Hz, delay 2, ESO 35-layer profile at 30 deg from zenith), seen on Noll modes
    ``modes``: the exact sampled PSDs of :class:`~lqgdesign.disturbances.ModalAtmosphere`
    and a series drawn with them (FFT synthesis), plus, with ``astigmatism_vibrations``,
    damped lines on the two astigmatisms (AR(2) blocks, as the tip-tilt vibrations). The
    noise is :meth:`PyramidNoise.modal_variance` at ``magnitude``. Building the PSD
    tables of a new radial order takes about a second (once per process).

    Parameters
    ----------
    modes : sequence of int
        Noll indices (>= 4: tip and tilt are :func:`micado`'s), distinct. Default
        :data:`MICADO_HIGH_ORDERS` (radial orders 2 to 5).
    magnitude : float
        Guide-star magnitude in the sensing band, finite and in [-5, 25]. Default 13.25.
    duration : float
        Length of the series in s (finite, > 0, at least 2 frames, at most
        :data:`MICADO_MAX_DURATION`). Default 10.
    seed : None, int or numpy.random.Generator
        Source of the random draws (atmosphere first, then the vibrations).
    equivalent_layer : bool
        Use one layer at 9.79 m/s instead of the 35-layer profile. Default False.
    noise : PyramidNoise or None
        WFS noise model, with ``fs`` = 500 Hz. Default None: ``PyramidNoise()``.
    astigmatism_vibrations : Vibration or sequence of Vibration, optional
        Lines added to the astigmatisms (``modes`` must hold 5 and 6): each
        :class:`~lqgdesign.disturbances.Vibration`'s ``rms_tip`` is read as the rms of
        mode 5 and ``rms_tilt`` as that of mode 6, in nm. Default None: none.
    """
    js = tuple(v.integer("modes", j, minimum=4)
               for j in np.atleast_1d(np.asarray(modes, dtype=object)))
    if not js or len(set(js)) != len(js):
        raise LqgDesignError(f"modes must be distinct Noll indices >= 4, got {modes!r}")
    mag = float(_magnitude(magnitude))
    n_steps = _n_steps(duration)
    noise = _pyramid_noise(noise)
    gen = v.rng(seed)
    n_grid, fs = grid_size(n_steps), MICADO_FS
    atm = ModalAtmosphere(modes=js, atmosphere=_atmosphere(equivalent_layer),
                          diameter=MICADO_DIAMETER)
    psds = {"atm": atm.sampled_psd(fs=fs, n_grid=n_grid)}
    series = {"atm": synthesize(psds["atm"], n_steps, seed=gen)}
    case = "high-orders"
    if astigmatism_vibrations is not None:
        if not set(ASTIGMATISM) <= set(js):
            raise LqgDesignError(f"astigmatism_vibrations need modes to hold the astigmatisms "
                                 f"{ASTIGMATISM}, got modes {js}")
        model = vibration_model(astigmatism_vibrations, fs=fs)
        cols = [js.index(j) for j in ASTIGMATISM]
        f = psds["atm"].freqs
        vib_psd = np.zeros((f.size, len(js)))
        vib_psd[:, cols] = model.psd(f)
        vib = np.zeros((n_steps, len(js)))
        vib[:, cols] = model.simulate(n_steps, seed=gen)
        psds["vibrations"], series["vibrations"] = Psd(f, vib_psd, fs), vib
        case = "high-orders+vibrations"
    nv = np.asarray(noise.modal_variance(mag, js), dtype=float)
    return _scenario(case, series, psds, {}, nv, mag, modes=js, unit="nm")


def _n_steps(duration) -> int:
    duration = v.positive("duration", duration)
    if duration > MICADO_MAX_DURATION:
        raise LqgDesignError(f"duration must be at most {MICADO_MAX_DURATION:g} s "
                             f"({MICADO_MAX_DURATION * MICADO_FS:.0e} frames), got {duration:g} s")
    n_steps = int(round(duration * MICADO_FS))
    if n_steps < 2:
        raise LqgDesignError(
            f"duration must give at least 2 frames at {MICADO_FS:g} Hz, got {duration:g} s")
    return n_steps


def _pyramid_noise(noise) -> PyramidNoise:
    noise = PyramidNoise() if noise is None else noise
    if not isinstance(noise, PyramidNoise) or noise.fs != MICADO_FS:
        raise LqgDesignError(f"noise must be a PyramidNoise at fs = {MICADO_FS:g} Hz")
    return noise


def _atmosphere(equivalent_layer) -> Atmosphere:
    profile = (Profile.single_layer(MICADO_EQUIVALENT_WIND) if equivalent_layer
               else Profile.eso35_median())
    return Atmosphere(zenith_angle=MICADO_ZENITH, profile=profile)


def _scenario(case, series, psds, models, noise_var, magnitude, *, modes, unit) -> Scenario:
    """The read-only Scenario of the MICADO telescope from its components."""
    for arr in series.values():
        arr.setflags(write=False)
    total = sum(series.values())
    total.setflags(write=False)
    noise_var.setflags(write=False)
    return Scenario(case, total, MappingProxyType(series), MappingProxyType(psds),
                    Loop(MICADO_FS, MICADO_DELAY), noise_var, magnitude, MICADO_FS,
                    MappingProxyType(models), MICADO_WFS_WAVELENGTH, MICADO_PSF_WAVELENGTH,
                    MICADO_DIAMETER, modes, unit)
