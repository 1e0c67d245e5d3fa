"""Controller files: the RTC form an RTC loads, with the design's provenance (FITS or NPZ).

FITS layout (format ``lqgdesign-controller``, version 1), readable by any FITS tool:

- primary HDU, no data; header ``LQGFMT``, ``LQGVER``, ``FS`` [Hz], ``DELAY`` [frames],
  ``NMODES``, ``NSTATES`` (of the RTC form), ``SPLIT`` (two outputs per mode, slow then
  fast), ``OUT1 .. OUTp`` (the output labels: ``u[i]``, or ``u_slow[i]`` and
  ``u_fast[i]``), ``SWVER`` (the lqgdesign version that wrote it), ``TELSHA`` (SHA-256 of
  the input telemetry file, when given), and from the design when given: ``NOISEi``
  (noise variance of mode i), ``KINDi`` (``LQG`` or ``integrator``), ``ORDERi``,
  ``HORIZi`` and ``FUDGEi`` (LQG modes), ``GAINi`` and ``LEAKi`` (integrator modes),
  ``METHOD``, ``OGLO`` / ``OGHI`` (the og_range of a robust design); these provenance
  values are rounded to 15 significant digits (a FITS value holds 20 characters), ``FS`` is
  stored exactly (refused if it cannot be);
- image HDUs ``A1``, ``B1``, ``C1``: the RTC form ``s_k = A1 s_{k-1} + B1 y_k``,
  ``u_k = C1 s_k`` (:func:`lqgdesign.controllers.to_rtc_form`), float64.

Every HDU carries ``CHECKSUM``/``DATASUM``, checked on reading (as for telemetry files).
NPZ layout: arrays ``A1``, ``B1``, ``C1`` and one 0-d string array ``header`` holding the
primary header's keys and values as JSON (no object arrays: read with
``allow_pickle=False``). Writing is atomic (a temporary file, then ``os.replace``).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from types import MappingProxyType

import control
import numpy as np
from astropy.io import fits
from astropy.utils.exceptions import AstropyWarning

from .._files import atomic_write, existing_file, file_int, file_real, file_sha256, path_kind
from .._version import VERSION
from ..errors import DataFileError, LqgDesignError
from ._base import controller_matrices
from ._rtc import from_rtc_form, to_rtc_form

__all__ = ["CONTROLLER_FORMAT", "CONTROLLER_FORMAT_VERSION", "CONTROLLER_SUFFIXES",
           "ControllerFile", "load", "save"]

CONTROLLER_FORMAT = "lqgdesign-controller"
CONTROLLER_FORMAT_VERSION = 1
CONTROLLER_SUFFIXES = (".fits", ".npz")
_MATRICES = ("A1", "B1", "C1")


@dataclass(frozen=True, eq=False)
class ControllerFile:
    """A controller read back by :func:`load`, with its header.

    Attributes
    ----------
    controller : control.StateSpace
        The controller (``from_rtc_form(A1, B1, C1, fs=FS)``).
    fs : float
        Loop rate in Hz.
    delay : int
        Loop delay in frames the controller was designed for.
    n_modes : int
        Number of measured modes.
    split : bool
        Two outputs per mode (slow, fast).
    outputs : tuple of str
        Output labels.
    rtc : (A1, B1, C1) tuple of arrays
        The RTC matrices exactly as stored.
    header : mapping
        Every primary-header key and value as written (design provenance included).
    """

    controller: control.StateSpace
    fs: float
    delay: int
    n_modes: int
    split: bool
    outputs: tuple
    rtc: tuple
    header: MappingProxyType


def save(controller, path, *, delay=None, design=None, telemetry=None) -> None:
    """Write ``controller`` in its RTC form to ``path`` (``.fits`` or ``.npz``), atomically.

    Parameters
    ----------
    controller : control.StateSpace
        The controller (or a split controller, two outputs per mode).
    path : str or os.PathLike
        Target file; the suffix picks the layout of the module docstring.
    delay : int, optional
        Loop delay in frames (>= 1) the controller is for; taken from ``design.loop``
        when omitted. One of the two is required.
    design : Design or HybridDesign, optional
        The result that made the controller (:func:`lqgdesign.design`,
        :func:`lqgdesign.tune.design_hybrid`): its noise variances, orders, fudges, gains,
        method and og_range go in the header.
    telemetry : str or os.PathLike, optional
        The telemetry file the design came from: its SHA-256 goes in the header.

    Raises
    ------
    LqgDesignError
        Not a controller, an unknown suffix, no delay, a design for another number of
        modes or another delay, an unreadable telemetry file, or a write that fails
        (nothing is left at ``path`` then).
    """
    A, B, C, D = controller_matrices(controller, split=True)
    path, kind = path_kind(path, CONTROLLER_SUFFIXES)
    m = B.shape[1]
    header = {"LQGFMT": CONTROLLER_FORMAT, "LQGVER": CONTROLLER_FORMAT_VERSION,
              "FS": 1.0 / controller.dt, "DELAY": _delay(delay, design), "NMODES": m}
    A1, B1, C1 = to_rtc_form(controller)
    header["NSTATES"] = A1.shape[0]
    header["SPLIT"] = C1.shape[0] == 2 * m
    for i, label in enumerate(_labels(m, header["SPLIT"]), start=1):
        header[f"OUT{i}"] = label
    header["SWVER"] = VERSION
    if telemetry is not None:
        try:
            header["TELSHA"] = file_sha256(telemetry)
        except LqgDesignError as exc:
            raise LqgDesignError(f"telemetry: {exc}") from None
    if design is not None:
        header |= _design_header(design, m)
    writer = _write_fits if kind == ".fits" else _write_npz
    atomic_write(path, lambda f: writer(header, (A1, B1, C1), f))


def load(path) -> ControllerFile:
    """Read a controller file written by :func:`save`, checked for consistency.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.fits`` or ``.npz`` controller file.

    Raises
    ------
    DataFileError
        A missing, unreadable, truncated or corrupt file (checksum), another format or
        version, a missing key, or matrices whose shapes or values disagree with the
        header (non-finite, ``B1`` columns other than ``NMODES``, ``C1`` rows other than
        ``NMODES`` or twice that as ``SPLIT`` says).
    LqgDesignError
        Unknown suffix.
    """
    path, kind = existing_file(path, CONTROLLER_SUFFIXES)
    header, mats = _read_fits(path) if kind == ".fits" else _read_npz(path)
    missing = [k for k in ("FS", "DELAY", "NMODES", "NSTATES", "SPLIT") if k not in header]
    if missing:
        raise DataFileError(f"path {path!r}: header lacks {', '.join(missing)}")
    fs = file_real(path, "FS", header["FS"])
    delay = file_int(path, "DELAY", header["DELAY"], 1)
    m = file_int(path, "NMODES", header["NMODES"], 1)
    n = file_int(path, "NSTATES", header["NSTATES"], 0)
    split = header["SPLIT"]
    if not isinstance(split, bool):
        raise DataFileError(f"path {path!r}: SPLIT must be a boolean, got {split!r}")
    A1, B1, C1 = mats
    p = 2 * m if split else m
    if A1.shape != (n, n) or B1.shape != (n, m) or C1.shape != (p, n):
        raise DataFileError(
            f"path {path!r}: A1 {A1.shape}, B1 {B1.shape}, C1 {C1.shape} disagree with the "
            f"header (NSTATES = {n}, NMODES = {m}, SPLIT = {split}: want ({n}, {n}), "
            f"({n}, {m}), ({p}, {n}))")
    if not all(np.all(np.isfinite(x)) for x in mats):
        raise DataFileError(f"path {path!r}: the RTC matrices hold NaN or infinite values")
    labels = tuple(header.get(f"OUT{i}") for i in range(1, p + 1))
    if labels != _labels(m, split):
        raise DataFileError(f"path {path!r}: output labels {labels} disagree with NMODES = "
                            f"{m}, SPLIT = {split}")
    controller = from_rtc_form(A1, B1, C1, fs=fs)
    for x in mats:
        x.setflags(write=False)
    return ControllerFile(controller, fs, delay, m, split, labels, tuple(mats),
                          MappingProxyType(header))


def _check_format(path, header) -> None:
    if header.get("LQGFMT") != CONTROLLER_FORMAT:
        raise DataFileError(f"path {path!r}: LQGFMT must be {CONTROLLER_FORMAT!r}, got "
                            f"{header.get('LQGFMT')!r}")
    if header.get("LQGVER") != CONTROLLER_FORMAT_VERSION:
        raise DataFileError(f"path {path!r}: LQGVER {header.get('LQGVER')!r} is not supported "
                            f"(this lqgdesign reads version {CONTROLLER_FORMAT_VERSION})")


def _labels(m, split) -> tuple:
    return tuple(f"u_{kind}[{i}]" for i in range(m) for kind in ("slow", "fast")) if split \
        else tuple(f"u[{i}]" for i in range(m))


def _delay(delay, design) -> int:
    loop = getattr(design, "loop", None)
    if delay is None:
        if loop is None:
            raise LqgDesignError("delay must be given (the loop delay in frames, >= 1, the "
                                 "controller is for), or a design that holds its loop")
        return int(loop.delay)
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 1:
        raise LqgDesignError(f"delay must be an integer >= 1, got {delay!r}")
    if loop is not None and loop.delay != delay:
        raise LqgDesignError(f"delay ({delay}) must match the design's ({loop.delay})")
    return int(delay)


def _design_header(design, m) -> dict:
    """The header cards of a Design (one model for every mode) or a HybridDesign."""
    nv = np.atleast_1d(np.asarray(getattr(design, "noise_var", ()), dtype=float))
    if nv.size != m:
        raise LqgDesignError(f"design is for {nv.size} mode(s), the controller has {m}")
    out = {f"NOISE{i + 1}": float(x) for i, x in enumerate(nv)}
    if hasattr(design, "designs"):                       # HybridDesign
        parts = dict(zip(design.lqg_modes, design.designs, strict=True))
        gains = dict(zip(design.integrator_modes, design.gains, strict=True))
        methods = {d.method for d in design.designs}
    else:
        parts, gains, methods = dict.fromkeys(range(m), design), {}, {design.method}
    for i in range(m):
        if i in parts:
            d = parts[i]
            out |= {f"KIND{i + 1}": "LQG", f"ORDER{i + 1}": int(d.order),
                    f"HORIZ{i + 1}": int(d.horizon), f"FUDGE{i + 1}": float(d.fudge)}
        else:
            out |= {f"KIND{i + 1}": "integrator", f"GAIN{i + 1}": float(gains[i]),
                    f"LEAK{i + 1}": float(design.leak)}
    if methods:
        out["METHOD"] = "+".join(sorted(methods))
    og_range = design.og_range
    if og_range is not None:
        out["OGLO"], out["OGHI"] = float(og_range[0]), float(og_range[1])
    return out


_COMMENTS = {"LQGFMT": "file layout: lqgdesign controller", "LQGVER": "version of the layout",
             "FS": "[Hz] loop rate", "DELAY": "[frames] loop delay designed for",
             "NMODES": "number of measured modes", "NSTATES": "states of the RTC form",
             "SPLIT": "two outputs per mode (slow, fast)", "SWVER": "lqgdesign version",
             "TELSHA": "", "METHOD": "identification method",
             "OGLO": "og_range lower end (robust design)",
             "OGHI": "og_range upper end (robust design)", "OUT": "output label",
             "NOISE": "noise variance of the mode", "KIND": "controller of the mode",
             "ORDER": "identification order", "HORIZ": "subspace horizon (0: AR)",
             "FUDGE": "fudge factor", "GAIN": "integrator gain", "LEAK": "integrator leak"}


def _write_fits(header, mats, f) -> None:
    hdr = fits.Header()
    for key, value in header.items():
        card = key if len(key) <= 8 else f"HIERARCH {key}"
        if isinstance(value, float) and key != "FS":
            # provenance: 15 significant digits always fit the 20-character value field
            value = float(f"{value:.15g}")
        hdr[card] = (value, _COMMENTS.get(key, _COMMENTS.get(key.rstrip("0123456789"), "")))
        if isinstance(value, float) and fits.Card.fromstring(hdr.cards[card].image).value \
                != value:
            raise LqgDesignError(f"{key} = {value!r} cannot be stored exactly in a FITS header "
                                 "(use .npz)")
    hdr.add_comment("s_k = A1 s_{k-1} + B1 y_k, u_k = C1 s_k (the RTC form).")
    hdr.add_comment("y_k = og (d_{k-DELAY+1} - u_{k-DELAY}) + w_k; the correction subtracts.")
    hdus = [fits.PrimaryHDU(header=hdr)]
    for name, data in zip(_MATRICES, mats, strict=True):
        hdus.append(fits.ImageHDU(np.ascontiguousarray(data, dtype=np.float64), name=name))
    fits.HDUList(hdus).writeto(f, checksum=True)


def _read_fits(path):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", AstropyWarning)
            with fits.open(path, memmap=False, lazy_load_hdus=False, checksum=True) as hdul:
                header = {k: v for k, v in hdul[0].header.items()
                          if k not in ("SIMPLE", "BITPIX", "NAXIS", "EXTEND", "COMMENT",
                                       "CHECKSUM", "DATASUM", "")}
                _check_format(path, header)
                names = [h.name for h in hdul]
                mats = []
                for name in _MATRICES:
                    if name not in names:
                        raise DataFileError(f"path {path!r}: no {name} HDU (found {names})")
                    mats.append(_matrix(path, name, hdul[name].data))
    except DataFileError:
        raise
    except Exception as exc:  # noqa: BLE001 - anything astropy cannot read is a bad file
        raise DataFileError(f"path {path!r} is not a readable FITS file: "
                            f"{type(exc).__name__}: {exc}") from None
    return header, mats


def _write_npz(header, mats, f) -> None:
    np.savez(f, header=np.array(json.dumps(header)),
             **{name: np.asarray(x, dtype=np.float64) for name, x in zip(_MATRICES, mats,
                                                                        strict=True)})


def _read_npz(path):
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except AttributeError:
        raise DataFileError(f"path {path!r} is not an .npz archive") from None
    except Exception as exc:  # noqa: BLE001 - anything numpy cannot read is a bad file
        raise DataFileError(f"path {path!r} is not a readable .npz archive: "
                            f"{type(exc).__name__}: {exc}") from None
    missing = [k for k in ("header", *_MATRICES) if k not in arrays]
    if missing:
        raise DataFileError(f"path {path!r}: archive lacks {', '.join(missing)}")
    try:
        header = json.loads(str(arrays["header"].item()))
    except (ValueError, TypeError) as exc:
        raise DataFileError(f"path {path!r}: header is not valid JSON: {exc}") from None
    if not isinstance(header, dict):
        raise DataFileError(f"path {path!r}: header must be a JSON object")
    _check_format(path, header)
    return header, [_matrix(path, name, arrays[name]) for name in _MATRICES]


def _matrix(path, name, data) -> np.ndarray:
    if data is None:
        data = np.zeros((0, 0))
    data = np.asarray(data)
    if data.dtype.kind not in "biuf" or data.ndim != 2:
        raise DataFileError(f"path {path!r}: {name} must be a real 2-D array, got dtype "
                            f"{data.dtype}, shape {data.shape}")
    return np.array(data, dtype=np.float64)
