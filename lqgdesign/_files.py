"""File plumbing shared by every stage that reads or writes files (private): atomic writes,
suffix checks, and the checks of metadata values read back."""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
import tempfile

import numpy as np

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


def path_kind(path, suffixes) -> tuple[str, str]:
    """``(path as str, its lower-case suffix)``, the suffix checked to be one of ``suffixes``."""
    try:
        path = os.fspath(path)
    except TypeError:
        raise LqgDesignError(f"path must be a str or os.PathLike, got {path!r}") from None
    if isinstance(path, bytes):
        path = os.fsdecode(path)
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
