"""Controller files: the RTC form an RTC loads, with the design's provenance (FITS or NPZ).

FITS layout (format ``lqgdesign-controller``, version 1), readable by any FITS tool:

- primary HDU, no data; header ``LQGFMT``, ``LQGVER``, ``FS`` [Hz], ``DELAY`` [frames],
  ``NMODES``, ``NSTATES`` (of the RTC form), ``SPLIT`` (two outputs per mode, slow then
  fast), ``OUT1 .. OUTp`` (the output labels: ``u[i]``, or ``u_slow[i]`` and
  ``u_fast[i]``), ``SWVER`` (the lqgdesign version that wrote it), ``TELSHA`` (SHA-256 of
  the input telemetry file, when given), and from the design when given: ``NOISEi``
  (noise variance of mode i), ``KINDi`` (``LQG`` or ``integrator``), ``ORDERi``,
  ``HORIZi`` and ``FUDGEi`` (LQG modes), ``GAINi`` and ``LEAKi`` (integrator modes),
  ``METHOD``, ``OGLO`` / ``OGHI`` (the og_range of a robust design), ``NOISESRC``
  (``given`` or ``estimated``: where the noise variances came from); these provenance
  values are rounded to 15 significant digits (a FITS value holds 20 characters), ``FS`` is
  stored exactly (refused if it cannot be); ``STATE`` (true) when the file holds the
  initial state ``S0``; then the caller's own provenance cards (``save(cards=)``, e.g.
  ``lqgdesign redesign``'s ``PREVSHA``, ``GUARD``, ``MARGIN``, ``SCOREi``, ``SCORENEW``,
  ``SCORERUN``, ``S0FRAME``): standard FITS keywords of at most 8 characters, none of the
  layout's own, with a string, integer, float (rounded as above) or boolean value;
- image HDUs ``A1``, ``B1``, ``C1``: the RTC form ``s_k = A1 s_{k-1} + B1 y_k``,
  ``u_k = C1 s_k`` (:func:`lqgdesign.controllers.to_rtc_form`), float64;
- with ``STATE``, an image HDU ``S0`` of ``NSTATES`` float64 values: the RTC state the
  controller starts from, ``s_{k-1} = S0`` at its first frame ``k`` (for a bumpless switch:
  :func:`lqgdesign.controllers.transfer_state` with ``rtc=True``, whose ``k`` is the frame
  after the telemetry's last one).

Every HDU carries ``CHECKSUM``/``DATASUM``, checked on reading (as for telemetry files): a
changed byte, header card or matrix entry is refused, and so is a file whose checksum cards
were removed, unless it is read with ``verify=False``.
NPZ layout: arrays ``A1``, ``B1``, ``C1`` (and ``S0`` with ``STATE``) and one 0-d string
array ``header`` holding the primary header's keys and values as JSON (no object arrays:
read with ``allow_pickle=False``), among them ``SHA256``: the SHA-256 of every array of the archive,
the header standing in as the 0-d string array of ``json.dumps(header, sort_keys=True)``
without ``SHA256`` (so any changed value, matrix entry or key, or an added array, changes
it), by the rule of ``lqgdesign._files.array_digest``, checked on reading the same way as
the FITS checksums. Writing is atomic (a temporary file, then ``os.replace``).

The initial state and the caller's cards are optional additions to version 1, not a new
version: a file without them is the file written before they existed, and an older reader
reads a file with them (the extra HDU or array is covered by its checks and otherwise
ignored). An ``S0`` HDU or array without ``STATE`` is ignored too (``state`` None).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import control
import numpy as np
from astropy.io import fits

from .. import _validate as v
from .._files import (
    array_digest,
    atomic_write,
    check_digest,
    check_verify,
    existing_file,
    file_int,
    file_real,
    file_sha256,
    one_line,
    path_kind,
    read_fits,
    read_npz,
    set_card,
)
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
_STATE = "S0"
#: the layout's own primary-header cards (module docstring), which ``cards`` may not set
_OWN_CARDS = frozenset({"LQGFMT", "LQGVER", "FS", "DELAY", "NMODES", "NSTATES", "SPLIT",
                        "SWVER", "TELSHA", "METHOD", "OGLO", "OGHI", "NOISESRC", "STATE",
                        "SHA256"})
#: the layout's numbered cards (``OUT1``, ``ORDER2``, ...): a stem followed by digits or not
_OWN_FAMILIES = ("OUT", "NOISE", "KIND", "ORDER", "HORIZ", "FUDGE", "GAIN", "LEAK")
#: keywords the FITS standard gives a structural meaning (``NAXISn`` too), and those of the
#: checksum and long-string conventions: a card of that name would break or change the file
_FITS_RESERVED = frozenset({"SIMPLE", "BITPIX", "NAXIS", "EXTEND", "XTENSION", "PCOUNT",
                            "GCOUNT", "GROUPS", "END", "BSCALE", "BZERO", "BLANK", "EXTNAME",
                            "EXTVER", "EXTLEVEL", "INHERIT", "CHECKSUM", "DATASUM", "COMMENT",
                            "HISTORY", "CONTINUE", "HIERARCH", "LONGSTRN"})
#: a standard FITS keyword: 1 to 8 of upper-case letters, digits, hyphen and underscore
_KEYWORD = re.compile(r"[A-Z0-9_-]{1,8}")
#: the largest integer a card may hold (a signed 64-bit integer, as an RTC reads it)
_INT_MAX = 2**63 - 1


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
        Every primary-header key and value as written (design provenance and the cards of
        ``save(cards=)`` included), but not the integrity cards (``CHECKSUM``,
        ``DATASUM``; ``SHA256`` of an NPZ).
    state : (NSTATES,) array or None
        The initial RTC state ``S0`` (``save(state=)``), read-only, checked like the
        matrices; None when the file holds none.
    """

    controller: control.StateSpace
    fs: float
    delay: int
    n_modes: int
    split: bool
    outputs: tuple
    rtc: tuple
    header: MappingProxyType
    state: np.ndarray | None = None


def save(controller, path, *, delay=None, design=None, telemetry=None,
         noise_source=None, state=None, cards=None) -> None:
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
    noise_source : {"given", "estimated"}, optional
        Where the design's noise variances came from (given by the user, e.g. from the
        guide star's flux, or estimated from the record's white floor): ``NOISESRC`` in the
        header.
    state : (n_states,) array_like, optional
        The RTC form's initial state ``S0`` (module docstring), ``n_states`` the RTC form's
        state count (``to_rtc_form(controller)[0].shape[0]``, ``NSTATES``): the state the
        RTC starts the controller from, ``s_{k-1} = S0`` at its first frame ``k``, e.g.
        :func:`lqgdesign.controllers.transfer_state` with ``rtc=True`` for a bumpless
        switch. Written as the ``S0`` HDU (FITS) or array (NPZ), under the file's integrity
        check, with ``STATE = T`` in the header.
    cards : mapping, optional
        Extra provenance cards ``{keyword: value}`` for the primary header, after the
        layout's own: each keyword a standard FITS keyword (1 to 8 upper-case letters,
        digits, ``-`` or ``_``) that is none of the layout's own cards (``FS``,
        ``NSTATES``, ``STATE``, ``TELSHA``, ``ORDERi``, ... of the module docstring, any
        index ``i``) nor one the FITS standard reserves (``NAXIS``, ``EXTNAME``,
        ``CHECKSUM``, ``COMMENT``, ...); each value a bool, an integer of at most 64 bits,
        a finite float (rounded to 15 significant digits in a FITS file, as the design's
        provenance) or a one-line string of printable ASCII that a FITS header stores
        exactly (no trailing space; a long one takes CONTINUE cards). Read back in
        :attr:`ControllerFile.header`.

    Raises
    ------
    LqgDesignError
        Not a controller, an unknown suffix, no delay, a design for another number of
        modes or another delay, an unreadable telemetry file, a state that is not a finite
        vector of ``n_states`` values, a card refused as above, or a write that fails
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
    if noise_source is not None:
        if noise_source not in ("given", "estimated"):
            raise LqgDesignError(
                f"noise_source must be 'given' or 'estimated', got {noise_source!r}")
        if design is None:
            raise LqgDesignError("noise_source needs the design whose noise variances it "
                                 "describes (design=)")
        header["NOISESRC"] = noise_source
    if state is not None:
        state = _check_state(state, A1.shape[0])
        header["STATE"] = True
    header |= _check_cards(cards)
    writer = _write_fits if kind == ".fits" else _write_npz
    atomic_write(path, lambda f: writer(header, (A1, B1, C1), f, state))


def load(path, *, verify=True) -> ControllerFile:
    """Read a controller file written by :func:`save`, checked for integrity and consistency.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.fits`` or ``.npz`` controller file.
    verify : bool
        True (default): the file must prove it is unchanged since :func:`save` wrote it:
        every HDU of a FITS file must carry ``CHECKSUM`` and ``DATASUM`` cards that match
        its bytes, and an NPZ file the ``SHA256`` of its matrices and header that matches
        them; a file without them (checksum cards removed, a file rewritten by another
        tool, an NPZ written by an lqgdesign older than this check) is refused like a
        damaged one. False: these checks are skipped, and the values in the file, changed
        or not, are what is returned; the other checks (layout, shapes, finite values)
        still apply. Pass False only for a file you know was edited on purpose.

    Raises
    ------
    DataFileError
        A missing, unreadable, truncated or corrupt file, a failed or missing integrity
        check (with ``verify``), another format or version, a missing key, matrices
        whose shapes or values disagree with the header (non-finite, ``B1`` columns other
        than ``NMODES``, ``C1`` rows other than ``NMODES`` or twice that as ``SPLIT``
        says), or, with ``STATE``, a missing, non-finite or wrong-length ``S0``.
    LqgDesignError
        Unknown suffix, or ``verify`` not a boolean.
    """
    verify = check_verify(verify)
    path, kind = existing_file(path, CONTROLLER_SUFFIXES)
    header, mats, state = (_read_fits if kind == ".fits" else _read_npz)(path, verify)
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
    if state is not None:
        state = _file_state(path, state, n)
    controller = from_rtc_form(A1, B1, C1, fs=fs)
    for x in (*mats, *([] if state is None else [state])):
        x.setflags(write=False)
    return ControllerFile(controller, fs, delay, m, split, labels, tuple(mats),
                          MappingProxyType(header), state)


def _check_state(state, n) -> np.ndarray:
    """``save(state=)`` checked: a finite float64 vector of the RTC form's ``n`` states."""
    if not v._is_numeric(state):
        raise LqgDesignError(f"state must be a real vector of the RTC form's {n} state(s) "
                             f"(NSTATES), got {type(state).__name__}")
    arr = np.array(state, dtype=np.float64)
    if arr.shape != (n,):
        raise LqgDesignError(f"state must be a vector of the RTC form's {n} state(s) "
                             f"(NSTATES, to_rtc_form(controller)), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise LqgDesignError("state must be finite (no NaN or infinite values)")
    return arr


def _check_cards(cards) -> dict:
    """``save(cards=)`` checked (see :func:`save`): ``{keyword: plain value}``."""
    if cards is None:
        return {}
    if not isinstance(cards, Mapping):
        raise LqgDesignError(f"cards must be a mapping of FITS keywords to values, got "
                             f"{type(cards).__name__}")
    out = {}
    for key, value in cards.items():
        if not isinstance(key, str) or not _KEYWORD.fullmatch(key):
            raise LqgDesignError(
                f"cards: keyword {key!r} must be a standard FITS keyword (1 to 8 upper-case "
                "letters, digits, '-' or '_')")
        stem = key.rstrip("0123456789")
        if key in _OWN_CARDS or stem in _OWN_FAMILIES:
            raise LqgDesignError(f"cards: {key} is one of the controller file's own cards "
                                 "(set by save from its other arguments)")
        if key in _FITS_RESERVED or (stem == "NAXIS" and key != stem):
            raise LqgDesignError(f"cards: {key} is a keyword the FITS standard reserves")
        out[key] = _card_value(key, value)
    return out


def _card_value(key, value):
    """A card's value as a plain bool, int, float or str, refused when it cannot be one."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        if abs(int(value)) > _INT_MAX:
            raise LqgDesignError(f"cards: {key} = {value} must fit a signed 64-bit integer")
        return int(value)
    if isinstance(value, (float, np.floating)):
        if not np.isfinite(value):
            raise LqgDesignError(f"cards: {key} must be finite, got {value!r}")
        return float(value)
    if isinstance(value, str):
        if not all(" " <= c <= "~" for c in value):
            raise LqgDesignError(f"cards: {key} must be one line of printable ASCII (what a "
                                 f"FITS header holds), got {value!r}")
        hdr = fits.Header()
        hdr[key] = value
        if fits.Header.fromstring(hdr.tostring())[key] != value:
            # FITS drops trailing spaces; a long string's trailing '&' reads as a CONTINUE
            raise LqgDesignError(f"cards: {key} = {value!r} cannot be stored exactly in a FITS "
                                 "header (a trailing space, or a long string ending in '&')")
        return value
    raise LqgDesignError(f"cards: {key} must be a str, int, float or bool, got "
                         f"{type(value).__name__}")


def _file_state(path, data, n) -> np.ndarray:
    """The ``S0`` of a file checked: NSTATES finite values (an empty HDU holds none)."""
    data = np.zeros(0) if data is None else np.asarray(data)
    if data.dtype.kind not in "biuf" or data.shape != (n,):
        raise DataFileError(f"path {path!r}: S0 must be a real vector of NSTATES = {n} "
                            f"values, got dtype {data.dtype}, shape {data.shape}")
    if not np.all(np.isfinite(data)):
        raise DataFileError(f"path {path!r}: the initial state S0 holds NaN or infinite "
                            "values")
    return np.array(data, dtype=np.float64)


def _has_state(path, header) -> bool:
    """``STATE`` of a file's header: True, False or absent (False)."""
    flag = header.get("STATE", False)
    if not isinstance(flag, bool):
        raise DataFileError(f"path {path!r}: STATE must be a boolean, got {flag!r}")
    return flag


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
             "NOISESRC": "noise variances given or estimated",
             "OGLO": "og_range lower end (robust design)",
             "OGHI": "og_range upper end (robust design)", "OUT": "output label",
             "NOISE": "noise variance of the mode", "KIND": "controller of the mode",
             "ORDER": "identification order", "HORIZ": "subspace horizon (0: AR)",
             "FUDGE": "fudge factor", "GAIN": "integrator gain", "LEAK": "integrator leak",
             "STATE": "initial RTC state s_0 in HDU S0"}


def _write_fits(header, mats, f, state=None) -> None:
    hdr = fits.Header()
    for key, value in header.items():
        card = key if len(key) <= 8 else f"HIERARCH {key}"
        if isinstance(value, float) and key != "FS":
            # provenance: 15 significant digits always fit the 20-character value field
            value = float(f"{value:.15g}")
        set_card(hdr, card, value,
                 _COMMENTS.get(key, _COMMENTS.get(key.rstrip("0123456789"), "")))
        if isinstance(value, float) and fits.Card.fromstring(hdr.cards[card].image).value \
                != value:
            raise LqgDesignError(f"{key} = {value!r} cannot be stored exactly in a FITS header "
                                 "(use .npz)")
    hdr.add_comment("s_k = A1 s_{k-1} + B1 y_k, u_k = C1 s_k (the RTC form).")
    hdr.add_comment("y_k = og (d_{k-DELAY+1} - u_{k-DELAY}) + w_k; the correction subtracts.")
    hdus = [fits.PrimaryHDU(header=hdr)]
    for name, data in zip(_MATRICES, mats, strict=True):
        hdus.append(fits.ImageHDU(np.ascontiguousarray(data, dtype=np.float64), name=name))
    if state is not None:
        hdus.append(fits.ImageHDU(np.ascontiguousarray(state, dtype=np.float64), name=_STATE))
    fits.HDUList(hdus).writeto(f, checksum=True)


_CONTROLLER_LOADER = "lqgdesign.controllers.load"
_STRUCTURAL = ("SIMPLE", "BITPIX", "NAXIS", "EXTEND", "CHECKSUM", "DATASUM", "")


def _read_fits(path, verify):
    names = list(_MATRICES)

    def check_format(hdr):
        # read_fits sees the primary header before it reads the HDUs of ``names``
        _check_format(path, hdr)
        if _has_state(path, hdr):
            names.append(_STATE)

    hdr, data = read_fits(path, names, verify=verify, hint=_CONTROLLER_LOADER,
                          check_format=check_format)
    header = {k: x for k, x in hdr.items() if k not in _STRUCTURAL}
    return (header, [_matrix(path, name, data[name]) for name in _MATRICES],
            data[_STATE] if _STATE in data else None)


def _hashed(header, arrays) -> dict:
    """What the ``SHA256`` of an NPZ controller file covers (module docstring): every array
    of the archive, with the header as its canonical JSON, without ``SHA256`` itself."""
    canonical = json.dumps({k: x for k, x in header.items() if k != "SHA256"}, sort_keys=True)
    return {**{k: x for k, x in arrays.items() if k != "header"}, "header": np.array(canonical)}


def _write_npz(header, mats, f, state=None) -> None:
    arrays = {name: np.asarray(x, dtype=np.float64) for name, x in zip(_MATRICES, mats,
                                                                       strict=True)}
    if state is not None:
        arrays[_STATE] = np.asarray(state, dtype=np.float64)
    header = header | {"SHA256": array_digest(_hashed(header, arrays))}
    np.savez(f, header=np.array(json.dumps(header)), **arrays)


def _read_npz(path, verify):
    arrays = read_npz(path)
    missing = [k for k in ("header", *_MATRICES) if k not in arrays]
    if missing:
        raise DataFileError(f"path {path!r}: archive lacks {', '.join(missing)}")
    try:
        header = json.loads(str(arrays["header"].item()))
    except (ValueError, TypeError) as exc:
        raise DataFileError(f"path {path!r}: header is not valid JSON: {one_line(exc)}") \
            from None
    if not isinstance(header, dict):
        raise DataFileError(f"path {path!r}: header must be a JSON object")
    _check_format(path, header)
    stored = header.pop("SHA256", None)
    check_digest(path, stored if stored is None or isinstance(stored, str) else "",
                 _hashed(header, arrays), verify=verify, hint=_CONTROLLER_LOADER)
    state = None
    if _has_state(path, header):
        if _STATE not in arrays:
            raise DataFileError(f"path {path!r}: archive lacks S0 (its header says STATE)")
        state = arrays[_STATE]
    return header, [_matrix(path, name, arrays[name]) for name in _MATRICES], state


def _matrix(path, name, data) -> np.ndarray:
    if data is None:
        data = np.zeros((0, 0))
    data = np.asarray(data)
    if data.dtype.kind not in "biuf" or data.ndim != 2:
        raise DataFileError(f"path {path!r}: {name} must be a real 2-D array, got dtype "
                            f"{data.dtype}, shape {data.shape}")
    return np.array(data, dtype=np.float64)
