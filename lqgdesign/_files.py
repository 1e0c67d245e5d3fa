"""File plumbing shared by every stage that reads or writes files (private): atomic writes,
suffix checks, the checks of metadata values read back, and the readers of the toolbox's
FITS and NPZ files with their integrity checks (FITS checksums, the SHA-256 of an NPZ's
arrays), which turn whatever astropy or numpy report about a damaged file into one
:class:`DataFileError` line."""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import stat
import tempfile
import warnings

import numpy as np
from astropy.io import fits
from astropy.io.fits.verify import VerifyWarning

from .errors import DataFileError, LqgDesignError


def atomic_write(path, write) -> None:
    """``write(file)`` into a temporary file next to ``path``, then rename it onto ``path``.

    A failure at any point leaves no partial file behind (and an existing
    ``path`` unchanged); an ``OSError`` becomes a :class:`LqgDesignError` naming ``path``.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".",
                                   suffix=".part")
    except OSError as exc:
        raise LqgDesignError(f"cannot write path {path!r}: {exc}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        # have had (an existing file's mode, else rw for the owner, read for the others).
        try:
            mode = stat.S_IMODE(os.stat(path).st_mode)
        except FileNotFoundError:
            mode = 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise LqgDesignError(f"cannot write path {path!r}: {exc}") from None
        raise


def as_path(value, name: str = "path") -> str:
    """``value`` (a str, bytes or os.PathLike) as a str path, or the error naming ``name``."""
    try:
        path = os.fspath(value)
    except TypeError:
        raise LqgDesignError(f"{name} must be a str or os.PathLike, got {value!r}") from None
    return os.fsdecode(path) if isinstance(path, bytes) else path


def path_kind(path, suffixes) -> tuple[str, str]:
    """``(path as str, its lower-case suffix)``, the suffix checked to be one of ``suffixes``."""
    path = as_path(path)
    kind = os.path.splitext(path)[1].lower()
    if kind not in suffixes:
        raise LqgDesignError(
            f"path {path!r} must end in one of {', '.join(suffixes)} (the suffix picks the format)")
    return path, kind


def existing_file(path, suffixes) -> tuple[str, str]:
    """:func:`path_kind` for a file to read: :class:`DataFileError` if it is not there."""
    path, kind = path_kind(path, suffixes)
    if not os.path.isfile(path):
        raise DataFileError(f"path {path!r}: no such file (or not a regular file)")
    return path, kind


def file_real(path, key, value) -> float:
    """A metadata value read from ``path`` that must be a finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not np.isfinite(value) or value <= 0:
        raise DataFileError(f"path {path!r}: {key} must be a finite number > 0, got {value!r}")
    return float(value)


def file_int(path, key, value, minimum) -> int:
    """A metadata value read from ``path`` that must be an integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise DataFileError(f"path {path!r}: {key} must be an integer >= {minimum}, "
                            f"got {value!r}")
    return value


def file_str(path, key, value) -> str:
    """A metadata value read from ``path`` that must be a string."""
    if not isinstance(value, str):
        raise DataFileError(f"path {path!r}: {key} must be a string, got {value!r}")
    return value


def file_sha256(path) -> str:
    """The SHA-256 of a file's bytes, in hexadecimal (:class:`LqgDesignError` if unreadable)."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    except (OSError, TypeError) as exc:
        raise LqgDesignError(f"path {path!r} cannot be read for its SHA-256: {exc}") from None
    return digest.hexdigest()


def set_card(header, key, value, comment) -> None:
    """``header[key] = (value, comment)``, without the comment when the card cannot hold both
    (astropy would truncate it with a warning, a long ``UNITS`` string for one)."""
    header[key] = (value, comment)
    with warnings.catch_warnings():
        warnings.simplefilter("error", VerifyWarning)
        try:
            _ = header.cards[key].image         # formats the card: where astropy warns
        except VerifyWarning:
            header[key] = (value, "")


# -- reading the toolbox's files ---------------------------------------------------------------

def check_verify(verify) -> bool:
    """The ``verify`` option of a loader: ``True`` or ``False``."""
    if not isinstance(verify, (bool, np.bool_)):
        raise LqgDesignError(f"verify must be True or False, got {verify!r}")
    return bool(verify)


def one_line(text) -> str:
    """``text`` with every run of white space (newlines included) made one space."""
    return " ".join(str(text).split())


@contextlib.contextmanager
def warnings_as_errors():
    """Inside: a warning about the data (astropy's, numpy's, a ``UserWarning`` or a
    ``RuntimeWarning``) is raised as an exception, so that it reaches the caller as a refusal
    instead of the user's terminal; warnings about the libraries themselves (deprecations)
    are silenced, as they say nothing about the file."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for category in (DeprecationWarning, PendingDeprecationWarning, FutureWarning):
            warnings.simplefilter("ignore", category)
        yield


def _unchecked(hint) -> str:
    return f"if it is trusted, {hint}(path, verify=False) reads it in Python without the check"


def _os_failure(path, exc) -> DataFileError | None:
    """The refusal of a file the system cannot read (permissions, an I/O error), or None:
    astropy and numpy raise OSError without an errno for a bad file, which is not this."""
    if isinstance(exc, OSError) and exc.errno is not None:
        return DataFileError(f"path {path!r} cannot be read: {exc.strerror or exc}")
    return None


def _fits_failure(path, exc, hint) -> DataFileError:
    """One line, in the reader's terms, for what astropy raised (or warned) on ``path``."""
    if unreadable := _os_failure(path, exc):
        return unreadable
    text = str(exc)
    sums = re.search(r"(Checksum|Datasum) verification failed for HDU \('([^']*)', \d+\)", text)
    if sums:
        return DataFileError(
            f"path {path!r} fails its {sums[1].upper()} check (HDU {sums[2] or 'PRIMARY'}): "
            f"the file was changed or damaged after it was written; {_unchecked(hint)}")
    hdu = re.search(r"Error validating header for HDU #(\d+)", text)
    if hdu:
        return DataFileError(f"path {path!r} is truncated or corrupt: HDU {hdu[1]} (counted "
                             "from 0) is incomplete or unreadable")
    size = re.search(r"actual file length \((\d+)\) is smaller than the expected size "
                     r"\((\d+)\)", text)
    if size:
        return DataFileError(f"path {path!r} is truncated: {size[1]} bytes, where its headers "
                             f"announce {size[2]}")
    if "Missing padding" in text:
        return DataFileError(f"path {path!r} is truncated or corrupt: a header ends before "
                             "its 2880-byte FITS block does")
    first = text.strip().splitlines()[0].strip().rstrip(":") if text.strip() else ""
    if isinstance(exc, Warning) or type(exc).__module__.startswith("astropy"):
        # astropy's words about the header, without its class names or its advice
        first = re.split(r"[.,;:] ", first)[0]
        return DataFileError(f"path {path!r} is not a readable FITS file (truncated or "
                             f"corrupt): a header breaks the FITS standard"
                             f"{f' ({first[:120]})' if first else ''}")
    return DataFileError(f"path {path!r} is not a readable FITS file (truncated or corrupt): "
                         f"{type(exc).__name__}{': ' if first else ''}{one_line(first)}")


def read_fits(path, names, *, verify, hint, check_format) -> tuple:
    """The primary header and the data of the HDUs ``names`` of a FITS file, checked.

    ``check_format(header)`` sees the primary header first (a file of another layout is
    refused for that, not for its checksums). With ``verify``, every HDU must carry
    ``CHECKSUM`` and ``DATASUM`` cards (the FITS checksum convention) and both must match;
    without it they are not looked at. Anything astropy reports (a truncated or corrupt file:
    its warnings are raised) becomes one :class:`DataFileError` line naming ``path``.

    Returns
    -------
    (dict, dict)
        The primary header's cards ``{key: value}`` (every card parsed here, so that a
        damaged one is refused here too; ``COMMENT`` and ``HISTORY`` left out), and
        ``{name: copy of the HDU's data, or None}``.
    """
    try:
        # the file is opened here, so that it is closed even when astropy fails half way
        with warnings_as_errors(), open(path, "rb") as f, \
                fits.open(f, memmap=False, lazy_load_hdus=False, checksum=verify) as hdul:
            header = {k: v for k, v in hdul[0].header.items() if k not in ("COMMENT", "HISTORY")}
            check_format(header)
            if verify:
                for i, hdu in enumerate(hdul):
                    lacks = [k for k in ("CHECKSUM", "DATASUM") if k not in hdu.header]
                    if lacks:
                        raise DataFileError(
                            f"path {path!r}: HDU {i} ({hdu.name}) carries no "
                            f"{'/'.join(lacks)} card, so the file cannot be checked for "
                            f"changes (they were removed, or another tool rewrote the file); "
                            f"{_unchecked(hint)}")
            found = [h.name for h in hdul]
            data = {}
            for name in names:
                if name not in found:
                    raise DataFileError(f"path {path!r}: no {name} HDU (found {found})")
                raw = hdul[name].data
                data[name] = None if raw is None else np.array(raw)
    except DataFileError:
        raise
    except Exception as exc:  # noqa: BLE001 - anything astropy cannot read is a bad file
        raise _fits_failure(path, exc, hint) from None
    return header, data


def read_npz(path) -> dict:
    """Every array of an ``.npz`` archive, read with ``allow_pickle=False``.

    :class:`DataFileError` (one line naming ``path``) for a file that is not an archive
    (a plain ``.npy`` included), a damaged one (zip CRC), or an object array. Members that
    are not ``.npy`` arrays are left out (the toolbox reads none).
    """
    try:
        # the file is opened here, so that it is closed even when numpy fails half way
        with warnings_as_errors(), open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            if not isinstance(z, np.lib.npyio.NpzFile):  # pragma: no cover - np.load contract
                raise DataFileError(f"path {path!r} is not an .npz archive")
            arrays = {k: z[k] for k in z.files}
    except DataFileError:
        raise
    except AttributeError:
        # A plain .npy file loads as an array, which has no context manager.
        raise DataFileError(f"path {path!r} is not an .npz archive") from None
    except Exception as exc:  # noqa: BLE001 - anything numpy cannot read is a bad file
        if unreadable := _os_failure(path, exc):
            raise unreadable from None
        raise DataFileError(f"path {path!r} is not a readable .npz archive: "
                            f"{type(exc).__name__}: {one_line(exc)}") from None
    return {k: a for k, a in arrays.items() if isinstance(a, np.ndarray)}


def array_digest(arrays) -> str:
    """SHA-256, in hexadecimal, of named arrays (the integrity check of an NPZ file).

    The digest runs over the arrays in the sorted order of their names; each contributes
    the UTF-8 bytes of ``name``, a NUL byte, its numpy dtype string (``dtype.str``, e.g.
    ``<f8``), a NUL byte, its shape as comma-separated integers, a NUL byte, then its data
    in C order. A changed value, dtype, shape or name, or an added or removed array,
    changes it.
    """
    digest = hashlib.sha256()
    for name in sorted(arrays):
        a = np.asarray(arrays[name])
        shape = ",".join(str(n) for n in a.shape)
        digest.update(f"{name}\0{a.dtype.str}\0{shape}\0".encode())
        digest.update(a.tobytes(order="C"))
    return digest.hexdigest()


def check_digest(path, stored, arrays, *, verify, hint) -> None:
    """Refuse ``path`` unless ``stored`` is the :func:`array_digest` of ``arrays``.

    ``stored`` is None when the file carries no digest (written before NPZ files had one,
    or by another tool): refused as well. Nothing is checked without ``verify``.
    """
    if not verify:
        return
    if stored is None:
        raise DataFileError(
            f"path {path!r} carries no SHA-256 of its arrays (written by an lqgdesign older "
            f"than this check, or by another tool), so it cannot be checked for changes; "
            f"{_unchecked(hint)}")
    if stored != array_digest(arrays):
        raise DataFileError(
            f"path {path!r} fails its SHA-256 check: the file was changed or damaged after it "
            f"was written; {_unchecked(hint)}")
