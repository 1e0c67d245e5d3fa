"""Telemetry files: FITS (the AO convention) and NumPy ``.npz``, chosen by suffix.

FITS layout (format ``lqgdesign-telemetry``, version 1), readable by any FITS tool:

- primary HDU, no data; header ``LQGFMT``, ``LQGVER``, ``FS`` [Hz], ``DELAY``
  [frames], ``NSTEPS``, ``NMODES``, ``UNITS`` and ``OGEST1 .. OGESTn`` (the
  estimated optical gain per mode), each with a comment, and COMMENT cards
  stating the loop convention;
- image HDU ``MEASUREMENTS``: ``y_k``, float64, shape (n_steps,) or
  (n_steps, n_modes) (FITS axes NAXIS1 = n_modes, NAXIS2 = n_steps), ``BUNIT``;
- image HDU ``COMMANDS``: ``u_k``, same shape.

Every HDU carries ``CHECKSUM``/``DATASUM`` (the FITS checksum convention of
R. Seaman, W. Pence and A. Rots, part of the FITS standard since version 4.0),
checked on reading, so a flipped byte or an edited header card is refused rather than
read as data, and a file whose checksum cards were removed is refused too (unless read
with ``verify=False``); a cut file fails astropy's size checks (its warnings are turned
into errors). Modes past 999 use HIERARCH keys ``OGEST1000``, ... (a FITS keyword has at
most 8 characters).

NPZ layout: arrays ``measurements``, ``commands`` and 0-d metadata arrays
``format``, ``version``, ``fs``, ``delay``, ``units``, ``n_modes``, with
``og_est`` (n_modes,), and ``sha256``, a 0-d string: the SHA-256 of all the other
arrays (names, dtypes, shapes and data; the rule is that of
``lqgdesign._files.array_digest``), checked on reading the same way as the FITS
checksums; no object arrays (read with ``allow_pickle=False``).

Writing goes to a temporary file in the target's folder, then ``os.replace``:
a failed save leaves no partial file (and an existing file untouched).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from astropy.io import fits

from .._files import (
    array_digest,
    atomic_write,
    check_digest,
    check_verify,
    existing_file,
    file_int,
    file_real,
    file_str,
    path_kind,
    read_fits,
    read_npz,
    set_card,
)
from ..errors import DataFileError, LqgDesignError

# read_fields and write_fields are the container's plumbing, not public
__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "SUFFIXES"]

FORMAT_NAME = "lqgdesign-telemetry"
FORMAT_VERSION = 1
SUFFIXES = (".fits", ".npz")

_NPZ_KEYS = ("format", "version", "measurements", "commands", "fs", "delay", "og_est",
             "units", "n_modes")


def write_fields(path, fields) -> None:
    """Write telemetry fields to ``path``; the suffix (``.fits`` or ``.npz``) picks the format.

    Parameters
    ----------
    path : str or os.PathLike
        Target file, ending in ``.fits`` or ``.npz``.
    fields : mapping
        ``measurements``, ``commands`` (arrays of one shape), ``fs``, ``delay``,
        ``og_est`` (one value per mode) and ``units``, already validated (as a
        :class:`~lqgdesign.telemetry.Telemetry` holds them).

    Raises
    ------
    LqgDesignError
        Unknown suffix, or the file cannot be written (the message names ``path``);
        nothing is left at ``path`` in that case (an existing file is kept).
    """
    path, kind = path_kind(path, SUFFIXES)
    y = fields["measurements"]
    tel = SimpleNamespace(**fields, n_steps=y.shape[0], n_modes=1 if y.ndim == 1 else y.shape[1])
    writer = _write_fits if kind == ".fits" else _write_npz
    atomic_write(path, lambda f: writer(tel, f))


def read_fields(path, *, verify=True) -> dict:
    """Read the telemetry fields of a file in either layout, checked for consistency.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.fits`` or ``.npz`` file in the layout of the module docstring.
    verify : bool
        Check the file's integrity (FITS checksums, the NPZ SHA-256), refusing a file
        without them (default); False reads the values as they are.

    Returns
    -------
    dict
        ``measurements``, ``commands``, ``fs``, ``delay``, ``og_est``, ``units``.

    Raises
    ------
    DataFileError
        The file is missing, unreadable, truncated or corrupt, fails or lacks its
        integrity check (with ``verify``), lacks a key, or holds wrong shapes.
    LqgDesignError
        Unknown suffix, or ``verify`` not a boolean.
    """
    verify = check_verify(verify)
    path, kind = existing_file(path, SUFFIXES)
    fields = (_read_fits if kind == ".fits" else _read_npz)(path, verify)
    y, u = fields.pop("measurements"), fields.pop("commands")
    n_modes = fields.pop("n_modes")
    n_steps = fields.pop("n_steps", y.shape[0])
    if y.ndim not in (1, 2) or y.shape != u.shape:
        raise DataFileError(f"path {path!r}: measurements {y.shape} and commands {u.shape} "
                            "must share one shape (n_steps,) or (n_steps, n_modes)")
    if (1 if y.ndim == 1 else y.shape[1]) != n_modes or y.shape[0] != n_steps:
        raise DataFileError(f"path {path!r}: data of shape {y.shape} disagree with the "
                            f"metadata n_steps={n_steps}, n_modes={n_modes}")
    return dict(fields, measurements=y, commands=u)


# -- FITS ---------------------------------------------------------------------------------

def _write_fits(tel, f) -> None:
    hdr = fits.Header()
    hdr["LQGFMT"] = (FORMAT_NAME, "file layout: lqgdesign closed-loop telemetry")
    hdr["LQGVER"] = (FORMAT_VERSION, "version of the file layout")
    hdr["FS"] = (tel.fs, "[Hz] frame rate")
    hdr["DELAY"] = (tel.delay, "[frames] total loop delay")
    hdr["NSTEPS"] = (tel.n_steps, "number of frames recorded")
    hdr["NMODES"] = (tel.n_modes, "number of modes (columns)")
    set_card(hdr, "UNITS", tel.units, "units of measurements and commands")
    for i, og in enumerate(tel.og_est, start=1):
        key = f"OGEST{i}" if i < 1000 else f"HIERARCH OGEST{i}"
        hdr[key] = (float(og), f"optical gain estimate, mode {i}")
    hdr.add_comment("y_k = og (d_{k-DELAY+1} - u_{k-DELAY}) + w_k; u_k from y_0..y_k.")
    hdr.add_comment("POL: p_k = y_k / OGEST + u_{k-DELAY} estimates d_{k-DELAY+1}.")
    _check_exact(hdr, tel)
    hdus = [fits.PrimaryHDU(header=hdr)]
    for name, data, what in (("MEASUREMENTS", tel.measurements, "y_k, measurement of frame k"),
                             ("COMMANDS", tel.commands, "u_k, command at end of frame k")):
        hdu = fits.ImageHDU(np.ascontiguousarray(data, dtype=np.float64), name=name)
        set_card(hdu.header, "BUNIT", tel.units, "data units")
        hdu.header.add_comment(what)
        hdus.append(hdu)
    fits.HDUList(hdus).writeto(f, checksum=True)


def _check_exact(hdr: fits.Header, tel) -> None:
    """Refuse a float the 20-character FITS value field would round (bit-exact round trips)."""
    values = [("FS", tel.fs)] + [(f"OGEST{i}", og) for i, og in enumerate(tel.og_est, 1)]
    for key, value in values:
        card = hdr.cards[key]
        if fits.Card.fromstring(card.image).value != value:
            raise LqgDesignError(f"{key} = {value!r} cannot be stored exactly in a FITS header "
                                 "(use .npz, or a value with fewer digits)")


_TELEMETRY_LOADER = "Telemetry.load"


def _read_fits(path: str, verify: bool) -> dict:
    def check_format(hdr):
        _check_format(path, hdr.get("LQGFMT"), hdr.get("LQGVER"), "LQGFMT", "LQGVER")

    hdr, data = read_fits(path, ("MEASUREMENTS", "COMMANDS"), verify=verify, hint=_TELEMETRY_LOADER,
                          check_format=check_format)
    arrays = {}
    for name, x in data.items():
        if x is None or x.dtype.kind not in "biuf":
            raise DataFileError(f"path {path!r}: HDU {name} holds no real array")
        arrays[name.lower()] = np.array(x, dtype=np.float64)
    missing = [k for k in ("FS", "DELAY", "NSTEPS", "NMODES", "UNITS") if k not in hdr]
    if missing:
        raise DataFileError(f"path {path!r}: header lacks {', '.join(missing)}")
    n_modes = file_int(path, "NMODES", hdr["NMODES"], 1)
    og_keys = [f"OGEST{i}" for i in range(1, n_modes + 1)]
    missing = [k for k in og_keys if k not in hdr]
    if missing:
        raise DataFileError(f"path {path!r}: header lacks {', '.join(missing[:5])}"
                            f"{' ...' if len(missing) > 5 else ''} (one OGESTi per mode)")
    return dict(arrays, fs=file_real(path, "FS", hdr["FS"]),
                delay=file_int(path, "DELAY", hdr["DELAY"], 1),
                n_steps=file_int(path, "NSTEPS", hdr["NSTEPS"], 1), n_modes=n_modes,
                og_est=np.array([file_real(path, k, hdr[k]) for k in og_keys]),
                units=file_str(path, "UNITS", hdr["UNITS"]))


# -- NPZ ----------------------------------------------------------------------------------

def _write_npz(tel, f) -> None:
    arrays = {"format": np.array(FORMAT_NAME), "version": np.array(FORMAT_VERSION),
              "measurements": np.asarray(tel.measurements), "commands": np.asarray(tel.commands),
              "fs": np.array(tel.fs), "delay": np.array(tel.delay),
              "og_est": np.asarray(tel.og_est), "units": np.array(tel.units),
              "n_modes": np.array(tel.n_modes)}
    np.savez(f, **arrays, sha256=np.array(array_digest(arrays)))


def _read_npz(path: str, verify: bool) -> dict:
    arrays = read_npz(path)
    missing = [k for k in _NPZ_KEYS if k not in arrays]
    if missing:
        raise DataFileError(f"path {path!r}: archive lacks {', '.join(missing)}")

    def scalar(key):
        a = arrays[key]
        if a.ndim != 0:
            raise DataFileError(f"path {path!r}: {key} must be a scalar, got shape {a.shape}")
        return a.item()

    _check_format(path, scalar("format"), scalar("version"), "format", "version")
    stored = arrays.pop("sha256", None)
    if stored is not None:
        stored = stored.item() if stored.ndim == 0 and stored.dtype.kind == "U" else ""
    check_digest(path, stored, arrays, verify=verify, hint=_TELEMETRY_LOADER)
    data = {}
    for key in ("measurements", "commands"):
        if arrays[key].dtype.kind not in "biuf":
            raise DataFileError(f"path {path!r}: {key} must be a real array, "
                                f"got dtype {arrays[key].dtype}")
        data[key] = np.array(arrays[key], dtype=np.float64)
    og = arrays["og_est"]
    if og.dtype.kind not in "biuf" or og.ndim != 1:
        raise DataFileError(f"path {path!r}: og_est must be a real 1-D array (one per mode), "
                            f"got dtype {og.dtype}, shape {og.shape}")
    n_modes = file_int(path, "n_modes", scalar("n_modes"), 1)
    if og.size != n_modes:
        raise DataFileError(f"path {path!r}: og_est has {og.size} value(s), n_modes={n_modes}")
    return dict(data, fs=file_real(path, "fs", scalar("fs")),
                delay=file_int(path, "delay", scalar("delay"), 1), n_modes=n_modes,
                og_est=np.array(og, dtype=np.float64),
                units=file_str(path, "units", scalar("units")))


def _check_format(path, name, version, name_key, version_key) -> None:
    if name != FORMAT_NAME:
        raise DataFileError(f"path {path!r}: {name_key} must be {FORMAT_NAME!r}, got {name!r}")
    if isinstance(version, bool) or not isinstance(version, int) or version != FORMAT_VERSION:
        raise DataFileError(f"path {path!r}: {version_key} {version!r} is not supported "
                            f"(this lqgdesign reads version {FORMAT_VERSION})")
