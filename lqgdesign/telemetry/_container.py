"""The closed-loop telemetry record and its pseudo-open-loop (POL) reconstruction.

Telemetry is recorded under the loop convention of the toolbox (design note,
``lqgdesign.loop``)::

    y_k = og * (d_{k-delay+1} - u_{k-delay}) + w_k,   u_k computed at the end of frame k,

so adding the command back to the measurement, rescaled by the estimated
optical gain, gives the pseudo-open-loop measurement (the "POLC" idea of
B. L. Ellerbroek and C. R. Vogel, "Simulations of closed-loop wavefront
reconstruction for multiconjugate adaptive optics on giant telescopes",
Proc. SPIE 5169, 2003)::

    p_k = y_k / og_est + u_{k-delay}
        = (og / og_est) (d_{k-delay+1} - u_{k-delay}) + u_{k-delay} + w_k / og_est,

which is ``d_{k-delay+1} + w_k / og`` when ``og_est == og``.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from .._files import existing_file, one_line
from .._results import SimulationResult
from ..errors import DataFileError, LqgDesignError
from ..loop import Loop, require_loop
from ..models import Psd
from ._io import read_fields, write_fields
from ._spectra import welch_psd

__all__ = ["PLAIN_SUFFIXES", "Telemetry", "load_plain_telemetry", "load_telemetry",
           "save_telemetry"]

_SIGNALS = ("pol", "measurements", "commands")


@dataclass(frozen=True, eq=False, repr=False)
class Telemetry:
    """Closed-loop telemetry: measurements ``y_k`` and commands ``u_k`` of one loop.

    Parameters
    ----------
    measurements : (n_steps,) or (n_steps, n_modes) array
        Finite: ``y_k``, the reconstructed (OG-compensated) measurement of frame k,
        in ``units``.
    commands : array of the same shape
        Finite: ``u_k``, the command computed at the end of frame k from
        ``y_0 .. y_k``, in ``units``.
    fs : float
        Frame rate in Hz (> 0).
    delay : int
        Total loop delay in frames (>= 1; MICADO: 2), as in
        ``y_k = og (d_{k-delay+1} - u_{k-delay}) + w_k``.
    og_est : float or sequence of n_modes floats
        The optical gain the POL reconstruction divides by (> 0; 1: the
        reconstructor's gain is taken as right).
    units : str
        Non-empty printable ASCII without leading or trailing spaces (it goes
        into a FITS header, which strips them), e.g. "mas".

    Attributes
    ----------
    measurements, commands : read-only float64 arrays
        Shaped as given (n_steps >= delay + 1).
    og_est : read-only (n_modes,) float64 array
        The scalar broadcast to every mode.
    """

    measurements: np.ndarray
    commands: np.ndarray
    fs: float
    delay: int = 2
    og_est: np.ndarray = 1.0
    units: str = "mas"

    def __post_init__(self):
        fs = v.positive("fs", self.fs)
        delay = v.integer("delay", self.delay, minimum=1)
        y = v.series("measurements", self.measurements)
        if y.shape[0] <= delay:
            raise LqgDesignError(
                f"measurements must have more than delay = {delay} samples (the first POL "
                f"sample is frame {delay}), got {y.shape[0]}")
        u = v.series("commands", self.commands)
        if np.shape(self.commands) != np.shape(self.measurements):
            raise LqgDesignError(
                f"commands must have the same shape as measurements {np.shape(self.measurements)},"
                f" got {np.shape(self.commands)}")
        if y.shape[1] == 0:
            raise LqgDesignError("measurements must have at least one mode (column), "
                                 f"got shape {np.shape(self.measurements)}")
        og_est = v.per_mode("og_est", self.og_est, y.shape[1])
        units = self.units
        if not isinstance(units, str) or not units or units != units.strip() \
                or not units.isascii() or not units.isprintable():
            raise LqgDesignError("units must be a non-empty printable ASCII string without "
                                 f"leading or trailing spaces, such as 'mas', got {units!r}")
        one_d = np.ndim(self.measurements) == 1
        y, u = (np.array(a[:, 0] if one_d else a, dtype=float) for a in (y, u))
        for arr in (y, u, og_est):
            arr.setflags(write=False)
        for name, value in (("measurements", y), ("commands", u), ("fs", fs),
                            ("delay", delay), ("og_est", og_est), ("units", units)):
            object.__setattr__(self, name, value)

    @classmethod
    def from_simulation(cls, result: SimulationResult, loop: Loop, *, og_est=1.0,
                        units: str = "mas") -> Telemetry:
        """The telemetry ``(y, u)`` of a run of :func:`lqgdesign.simulate` on ``loop``.

        The loop's true ``og`` is not recorded (real telemetry does not know it);
        ``og_est`` is what the POL reconstruction will assume.

        Parameters
        ----------
        result : SimulationResult
            The run.
        loop : Loop
            The loop it ran on (its rate and delay are recorded).
        og_est : float or sequence of float
            Optical gain the POL reconstruction divides by (> 0).
        units : str
            Units of the signals, e.g. "mas".
        """
        if not isinstance(result, SimulationResult):
            raise LqgDesignError(
                f"result must be a lqgdesign.SimulationResult, got {type(result).__name__}")
        require_loop(loop)
        if result.fs != loop.fs:
            raise LqgDesignError(
                f"loop.fs ({loop.fs:g} Hz) must equal the simulation's rate result.fs "
                f"({result.fs:g} Hz)")
        return cls(result.measurement, result.command, fs=loop.fs, delay=loop.delay,
                   og_est=og_est, units=units)

    # -- shape ---------------------------------------------------------------------------

    @property
    def n_steps(self) -> int:
        """Number of frames recorded."""
        return self.measurements.shape[0]

    @property
    def n_modes(self) -> int:
        """Number of modes (1 for a 1-D record)."""
        return 1 if self.measurements.ndim == 1 else self.measurements.shape[1]

    def __repr__(self) -> str:
        return (f"Telemetry(n_steps={self.n_steps}, n_modes={self.n_modes}, fs={self.fs:g}, "
                f"delay={self.delay}, og_est={self.og_est.tolist()}, units={self.units!r})")

    # -- pseudo-open loop ------------------------------------------------------------------

    def pol(self) -> np.ndarray:
        """Pseudo-open-loop measurements, one row per reconstructable frame.

        ``p_k = y_k / og_est + u_{k-delay}`` for ``k = delay .. n_steps - 1``; the
        first ``delay`` frames would need commands from before the record and
        are dropped (not zero-filled). Row ``i`` is ``p_{i+delay}`` and estimates
        the disturbance ``d_{i+1}`` (frame ``i + 1``, see :meth:`pol_indices`)::

            pol[i] = (og / og_est) (d_{i+1} - u_i) + u_i + w_{i+delay} / og_est

        i.e. ``d_{i+1} + w_{i+delay} / og`` when ``og_est`` equals the true ``og``.

        Returns
        -------
        array (n_steps - delay,) or (n_steps - delay, n_modes), like ``measurements``.
        """
        og = self.og_est[0] if self.measurements.ndim == 1 else self.og_est
        return self.measurements[self.delay:] / og + self.commands[:-self.delay]

    def pol_indices(self) -> np.ndarray:
        """Index j of the disturbance d_j each POL row estimates: 1 .. n_steps - delay."""
        return np.arange(1, self.n_steps - self.delay + 1)

    def pol_times(self) -> np.ndarray:
        """Time in seconds, from the start of frame 0, of the frames :meth:`pol_indices` names."""
        return self.pol_indices() / self.fs

    # -- spectra ----------------------------------------------------------------------------

    def psd(self, *, signal: str = "pol", nperseg=None, window="hann", overlap=0.5,
            detrend="constant") -> Psd:
        """One-sided Welch PSD, in ``units``^2/Hz on [0, fs/2], of the POL or a raw signal.

        Parameters
        ----------
        signal : str
            "pol" (default, :meth:`pol`), "measurements" or "commands".
        nperseg : int, optional
            Segment length, as :func:`lqgdesign.telemetry.welch_psd` (default:
            1024 samples at 500 Hz, clipped to the record).
        window : str
            Window name (default Hann).
        overlap : float
            Fraction of a segment shared with the next (default 50 %).
        detrend : str
            Detrending of each segment (default: its mean removed).

        Returns
        -------
        Psd, usable by :func:`lqgdesign.residual_variance` and
        :func:`lqgdesign.minimum_variance`.
        """
        if signal not in _SIGNALS:
            raise LqgDesignError(f"signal must be one of {_SIGNALS}, got {signal!r}")
        x = {"pol": self.pol, "measurements": lambda: self.measurements,
             "commands": lambda: self.commands}[signal]()
        if x.shape[0] < 2:
            raise LqgDesignError(
                f"the {signal} record has {x.shape[0]} sample(s); a PSD needs at least 2")
        return welch_psd(x, fs=self.fs, nperseg=nperseg, window=window, overlap=overlap,
                         detrend=detrend)

    def disturbance_psd(self, noise_var) -> Psd:
        """Estimate of the disturbance PSD: the POL's Welch PSD minus the white noise.

        ``S_d = max(S_p - 2 noise_var / fs, 1e-6 max_f S_p)`` per mode (the one-sided level
        of a white noise of variance ``noise_var`` is ``2 noise_var / fs``; the floor keeps
        the estimate positive where the noise dominates). It has the Welch resolution of
        :meth:`psd`: a narrow line is spread over a bin.

        Parameters
        ----------
        noise_var : float or (n_modes,) array
            Variance of the measurement noise in the POL (>= 0), per mode.
        """
        nv = v.per_mode("noise_var", noise_var, self.n_modes, allow_zero=True)
        p = self.psd()
        vals = p.values - 2 * nv / self.fs
        return Psd(p.freqs, np.maximum(vals, 1e-6 * p.values.max(axis=0)), self.fs)

    # -- files ------------------------------------------------------------------------------

    def save(self, path) -> None:
        """Write to ``path`` (``.fits`` or ``.npz``) atomically (:func:`save_telemetry`).

        Parameters
        ----------
        path : str or os.PathLike
            Target file; the suffix picks the format.
        """
        save_telemetry(self, path)

    @classmethod
    def load(cls, path, *, verify=True) -> Telemetry:
        """Read a file written by :meth:`save` (:func:`load_telemetry`).

        Parameters
        ----------
        path : str or os.PathLike
            A ``.fits`` or ``.npz`` telemetry file.
        verify : bool
            True (default): the file must prove it is unchanged since it was written (FITS
            checksum cards, an NPZ's SHA-256), and a file without that proof is refused.
            False: the check is skipped and the values in the file, changed or not, are
            returned. Details in :func:`load_telemetry`.

        Raises
        ------
        DataFileError
            As :func:`load_telemetry`: a missing, damaged or inconsistent file, or one
            that fails or lacks its integrity check (with ``verify``).
        """
        return load_telemetry(path, verify=verify)


def save_telemetry(telemetry: Telemetry, path) -> None:
    """Write ``telemetry`` to ``path``; the suffix (``.fits`` or ``.npz``) picks the format.

    The layouts are those of :mod:`lqgdesign.telemetry._io`; the write is atomic.

    Parameters
    ----------
    telemetry : Telemetry
        The record.
    path : str or os.PathLike
        Target file, ending in ``.fits`` or ``.npz``.

    Raises
    ------
    LqgDesignError
        Unknown suffix, or the file cannot be written (the message names ``path``);
        nothing is left at ``path`` in that case (an existing file is kept).
    """
    if not isinstance(telemetry, Telemetry):
        raise LqgDesignError(f"telemetry must be a Telemetry, got {type(telemetry).__name__}")
    write_fields(path, {k: getattr(telemetry, k) for k in
                        ("measurements", "commands", "fs", "delay", "og_est", "units")})


def load_telemetry(path, *, verify=True) -> Telemetry:
    """Read a telemetry file written by :func:`save_telemetry` (or by any tool, same layout,
    checksums included).

    Parameters
    ----------
    path : str or os.PathLike
        A ``.fits`` or ``.npz`` telemetry file.
    verify : bool
        True (default): the file must prove it is unchanged since it was written: every
        HDU of a FITS file must carry ``CHECKSUM`` and ``DATASUM`` cards that match its
        bytes, and an NPZ file the ``sha256`` of its arrays that matches them; a file
        without them (checksum cards removed, a file rewritten by another tool, an NPZ
        written by an lqgdesign older than this check) is refused like a damaged one.
        False: these checks are skipped, and the samples and header values in the file,
        changed or not, are what is returned; the other checks (layout, shapes, finite
        samples, metadata ranges) still apply. Pass False only for a file you know was
        edited on purpose.

    Raises
    ------
    DataFileError
        The file is missing, unreadable, truncated or corrupt, fails or lacks its
        integrity check (with ``verify``), lacks a key, or holds wrong shapes,
        non-finite samples or out-of-range metadata.
    LqgDesignError
        Unknown suffix, or ``verify`` not a boolean.
    """
    fields = read_fields(path, verify=verify)
    try:
        return Telemetry(**fields)
    except LqgDesignError as exc:
        raise DataFileError(f"path {os.fsdecode(path)!r}: {exc}") from None


#: suffixes of the plain arrays :func:`load_plain_telemetry` reads
PLAIN_SUFFIXES = (".npy", ".csv")


def load_plain_telemetry(path, *, fs, delay, og_est=1.0, units: str = "mas") -> Telemetry:
    """Telemetry from a plain array file: measurements and commands side by side.

    The file holds a 2-D array of ``n_steps`` rows and ``2 n_modes`` columns: the
    measurements ``y_k`` of every mode, then the commands ``u_k`` in the same mode order.
    ``.npy`` is read with ``allow_pickle=False``; ``.csv`` is comma-separated numbers,
    lines starting with ``#`` ignored.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.npy`` or ``.csv`` file.
    fs : float
        Frame rate in Hz (> 0).
    delay : int
        Loop delay in frames (>= 1).
    og_est : float or sequence of float
        The optical gain the POL reconstruction divides by (> 0).
    units : str
        Units of the samples.

    Raises
    ------
    DataFileError
        A missing or unreadable file, an empty one (no rows, e.g. a ``.csv`` of comment
        lines only), or an array that is not 2-D with an even number of columns, or holds
        non-finite samples.
    LqgDesignError
        Unknown suffix, bad ``fs``, ``delay``, ``og_est`` or ``units``, or a record of
        ``delay`` frames or fewer.
    """
    path, kind = existing_file(path, PLAIN_SUFFIXES)
    try:
        with warnings.catch_warnings(record=True) as caught:
            # numpy warns (UserWarning) on a .csv with no data and returns an empty array:
            # that is refused below, in the toolbox's words, instead of reaching the user
            warnings.simplefilter("always")
            if kind == ".npy":
                # opened here, so that it is closed whatever np.load makes of it (a zip
                # archive under a .npy name included)
                with open(path, "rb") as f:
                    data = np.load(f, allow_pickle=False)
                    if isinstance(data, np.lib.npyio.NpzFile):
                        data.close()
                        raise DataFileError(f"path {path!r} is an .npz archive, not a .npy "
                                            "array")
            else:
                data = np.loadtxt(path, delimiter=",", comments="#", ndmin=2)
    except DataFileError:
        raise
    except OSError as exc:
        if exc.errno is None:
            raise DataFileError(f"path {path!r} is not a readable {kind} array: "
                                f"{type(exc).__name__}: {one_line(exc)}") from None
        raise DataFileError(f"path {path!r} cannot be read: {exc.strerror or exc}") from None
    except Exception as exc:  # noqa: BLE001 - anything numpy cannot read is a bad file
        raise DataFileError(f"path {path!r} is not a readable {kind} array: "
                            f"{type(exc).__name__}: {one_line(exc)}") from None
    data = np.asarray(data)
    if data.size == 0:
        raise DataFileError(f"path {path!r} holds no samples (shape {data.shape}): an empty "
                            "file, or only comment lines")
    about_data = [w for w in caught if not issubclass(
        w.category, (DeprecationWarning, PendingDeprecationWarning, FutureWarning))]
    if about_data:
        raise DataFileError(f"path {path!r} is not a readable {kind} array: "
                            f"{about_data[0].category.__name__}: {one_line(about_data[0].message)}")
    if data.dtype.kind not in "biuf" or data.ndim != 2 or data.shape[1] % 2 or \
            data.shape[1] == 0:
        raise DataFileError(f"path {path!r} must hold a real 2-D array with 2 n_modes columns "
                            f"(measurements, then commands), got dtype {data.dtype}, shape "
                            f"{data.shape}")
    if not np.all(np.isfinite(data)):
        raise DataFileError(f"path {path!r} holds NaN or infinite samples")
    m = data.shape[1] // 2
    return Telemetry(data[:, :m], data[:, m:], fs=fs, delay=delay, og_est=og_est, units=units)
