"""Telescope windshake on tip and tilt, from a PSD table.

The default table is the ESO model of ELT windshake for a wind of 8 m/s on M2,
as shipped by the public TIPTOP repository (file
``tiptop/data/morfeo_windshake8ms_psd_2022_1k.fits``, MIT license, copied to
``lqgdesign/data/elt_windshake_psd_8ms.fits`` with ``LICENSE-TIPTOP.txt``):
primary HDU of shape (3, n) holding frequency (Hz), tip and tilt one-sided PSD
of the Noll Zernike coefficient in nm^2/Hz. A Noll tilt coefficient ``a``
(length) is the angle ``alpha = 4 a / D`` (Noll 1976, JOSA 66, 207), so the
table converts to mas^2/Hz with the factor ``(4e-9 / D * MAS_PER_RAD)^2``.

Continuous PSD assumed between and outside the table (stated, since the first
point, 0.25 Hz, carries most of the power):

- linear interpolation between table points;
- flat continuation ``S(f) = S(f_0)`` on ``[0, f_0]`` (a stationary process
  with finite variance has a finite PSD at 0; the table gives no hint of the
  shape below ``f_0``);
- zero above the last table frequency.

Its integral is ``f_0 S(f_0) + trapezoid(table)``: for the default table 434 nm
rms tip and 12.3 um rms tilt (8.3 and 263 mas). (The README's 390 nm and
10.4 um are the rectangle sum ``df * sum(S)``, which omits ``[0, f_0 / 2]``.)

"rms" of a tip-tilt pair below is the per-axis rms ``sqrt((var_tip + var_tilt) / 2)``;
scaling multiplies both axes by one factor, keeping the table's shape and
tip/tilt ratio.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import numpy as np

from .. import _validate as v
from .._files import read_fits
from ..errors import DataFileError, LqgDesignError
from ..models import Psd
from ._atmosphere import ELT_DIAMETER, MAS_PER_RAD
from ._psd_series import DEFAULT_GRID, fft_grid, grid_size, sampled_psd, synthesize

__all__ = ["Windshake"]


@dataclass(frozen=True, eq=False)
class Windshake:
    """A tip-tilt windshake PSD table, mas^2/Hz on sky.

    Parameters
    ----------
    freqs : (n,) array
        Table frequencies in Hz, finite, > 0 and strictly increasing.
    values : (n, 2) array
        One-sided PSD of tip and tilt at ``freqs``, mas^2/Hz, finite and >= 0; at
        least 2 rows, one per frequency.
    """

    freqs: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        f = v.matrix("freqs", self.freqs, ndim=1)
        vals = v.series("values", self.values, n_modes=2, min_length=2)
        if f.size != vals.shape[0]:
            raise LqgDesignError(
                f"values must have one row per frequency ({f.size}), got shape {vals.shape}")
        if f[0] <= 0 or np.any(np.diff(f) <= 0):
            raise LqgDesignError("freqs must be > 0 Hz and strictly increasing")
        if np.any(vals < 0):
            raise LqgDesignError("values must be >= 0 (a PSD)")
        for name, a in (("freqs", f), ("values", vals)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_fits(cls, path, *, diameter=ELT_DIAMETER) -> Windshake:
        """Read a table laid out as the TIPTOP windshake file (see module docstring).

        Parameters
        ----------
        path : str or path-like
            FITS file whose primary HDU has shape (3, n >= 2): frequency (Hz), tip
            and tilt one-sided PSD of the Noll coefficients (nm^2/Hz), all finite. A
            file that cannot be read or has another layout raises
            :class:`~lqgdesign.errors.DataFileError`.
        diameter : float
            Pupil diameter D in m (finite, > 0), converting the Noll coefficients to
            angle (``4 a / D``). Default 38.5 (ELT).
        """
        D = v.positive("diameter", diameter)
        # an external table: no checksum cards to verify, but a truncated or corrupt file is
        # still refused in one line (the shared reader raises astropy's warnings)
        _, hdus = read_fits(path, ("PRIMARY",), verify=False, hint="",
                            check_format=lambda header: None)
        if hdus["PRIMARY"] is None:
            raise DataFileError(f"path {str(path)!r}: the primary HDU holds no table")
        data = np.asarray(hdus["PRIMARY"], dtype=float)
        if data.ndim != 2 or data.shape[0] != 3 or data.shape[1] < 2:
            raise DataFileError(
                f"path {str(path)!r}: primary HDU must have shape (3, n >= 2) (frequency, tip, "
                f"tilt), got {data.shape}")
        if not np.all(np.isfinite(data)):
            raise DataFileError(f"path {str(path)!r}: the table contains NaN or infinite values")
        scale = (4e-9 / D * MAS_PER_RAD) ** 2
        try:
            return cls(data[0], data[1:].T * scale)
        except LqgDesignError as exc:
            raise DataFileError(f"path {str(path)!r}: {exc}") from None

    @classmethod
    def elt(cls, *, diameter=ELT_DIAMETER) -> Windshake:
        """The ELT windshake PSD, 8 m/s on M2 (ESO, via TIPTOP; MIT).

        Parameters
        ----------
        diameter : float
            Pupil diameter D in m (finite, > 0) used to convert the table to angle on
            sky (see :meth:`from_fits`). Default 38.5 (ELT).
        """
        ref = resources.files("lqgdesign") / "data" / "elt_windshake_psd_8ms.fits"
        with resources.as_file(ref) as path:
            return cls.from_fits(path, diameter=diameter)

    # ------------------------------------------------------------------ scaling
    def rms(self) -> float:
        """Per-axis rms ``sqrt((var_tip + var_tilt) / 2)``, mas."""
        return float(np.sqrt(np.mean(self.variance())))

    def scaled(self, factor) -> Windshake:
        """The same table with the amplitude multiplied by ``factor`` (> 0).

        Parameters
        ----------
        factor : float
            Amplitude (rms) factor, finite and > 0; the PSD is multiplied by
            ``factor**2``.
        """
        factor = v.positive("factor", factor)
        return Windshake(self.freqs, self.values * factor**2)

    def scaled_to(self, rms) -> Windshake:
        """The table scaled (one factor for both axes) to a per-axis rms ``rms`` (> 0, mas).

        For the MICADO study's "10 times the atmospheric tilt", pass
        ``10 * sqrt(mean(AtmosphericTilt.variance()))``.

        Parameters
        ----------
        rms : float
            Target per-axis rms ``sqrt((var_tip + var_tilt) / 2)`` in mas, finite and > 0.
        """
        return self.scaled(v.positive("rms", rms) / self.rms())

    # ------------------------------------------------------------------ results
    def psd(self, freqs) -> np.ndarray:
        """Continuous one-sided PSD at ``freqs`` (Hz, >= 0), shape (n_freqs, 2), mas^2/Hz.

        Parameters
        ----------
        freqs : array_like
            Frequencies in Hz, 1-D (a scalar is promoted), finite and >= 0. The
            PSD is flat below the first table point and zero above the last.
        """
        f = v.matrix("freqs", freqs, ndim=1)
        if np.any(f < 0):
            raise LqgDesignError("freqs must be >= 0 Hz")
        out = np.column_stack([np.interp(f, self.freqs, self.values[:, i], right=0.0)
                               for i in range(2)])
        return out

    def variance(self) -> np.ndarray:
        """Exact integral of :meth:`psd` over [0, inf), per axis, mas^2."""
        return self.freqs[0] * self.values[0] + np.trapezoid(self.values, self.freqs, axis=0)

    def sampled_psd(self, *, fs, n_grid: int = DEFAULT_GRID, n_alias: int = 4) -> Psd:
        """PSD of the frame-averaged windshake sampled at ``fs`` (see ``psd_series``).

        On the grid ``j fs / n_grid``, ``j = 0 .. n_grid/2``; see
        :func:`lqgdesign.disturbances.sampled_psd`.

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
        f = fft_grid(fs=fs, n_grid=n_grid)
        return Psd(f, sampled_psd(self.psd, f, fs=fs, n_alias=n_alias), fs)

    def series(self, n_steps, *, fs, seed=None) -> np.ndarray:
        """Frame-averaged windshake at ``fs``, shape (n_steps, 2), mas; PSD ``sampled_psd``.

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
