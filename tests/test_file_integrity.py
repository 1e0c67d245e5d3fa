"""Integrity of the toolbox's files (issue 16, items 4 and 16): a controller or telemetry file
that cannot prove it is unchanged (checksum cards removed, stale or failing checksums, an NPZ
without its SHA-256, one written before NPZ files had one) is refused unless read with
``verify=False``, which then returns the values in the file; and every refusal of a damaged
file is one line, with no astropy or numpy warning reaching the user first."""

from __future__ import annotations

import hashlib
import json
import os
import warnings

import numpy as np
import pytest
from astropy.io import fits

import lqgdesign as lq
from lqgdesign import controllers
from lqgdesign.cli import main
from lqgdesign.errors import DataFileError, LqgDesignError
from lqgdesign.telemetry import load_plain_telemetry

FS = 500.0


@pytest.fixture
def ctrl_fits(tmp_path):
    path = tmp_path / "ctrl.fits"
    controllers.save(lq.integrator([0.4, 0.3], fs=FS, leak=[1.0, 0.99]), path, delay=2)
    return path


@pytest.fixture
def tel():
    rng = np.random.default_rng(7)
    return lq.Telemetry(rng.standard_normal((300, 2)), rng.standard_normal((300, 2)), fs=FS,
                        delay=2, og_est=(1.0, 0.8))


def _strip_checksums(src, dst, change=None):
    """Copy a FITS file without the CHECKSUM/DATASUM cards of any HDU, after ``change(hdus)``."""
    with fits.open(src) as hdul:
        hdus = [h.copy() for h in hdul]
    for h in hdus:
        for key in ("CHECKSUM", "DATASUM"):
            h.header.remove(key, ignore_missing=True)
    if change is not None:
        change(hdus)
    fits.HDUList(hdus).writeto(dst, overwrite=True)
    with fits.open(dst) as hdul:      # the premise: no HDU has either card any more
        assert not any(k in h.header for h in hdul for k in ("CHECKSUM", "DATASUM"))
    return dst


def _one_line_refusal(call, *match):
    """``call()`` raises DataFileError with a one-line message holding every ``match``, and
    no warning (astropy's, numpy's or any other) is emitted on the way."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(DataFileError) as info:
            call()
    assert not caught, [str(w.message) for w in caught]
    msg = str(info.value)
    assert "\n" not in msg and msg == msg.strip(), repr(msg)
    assert "Warning" not in msg and "astropy" not in msg.lower(), msg
    for m in match:
        assert m in msg, (m, msg)
    return msg


def _documented_digest(arrays):
    """The NPZ SHA-256 as the module docstrings define it, written out independently."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.asarray(arrays[name])
        h.update(name.encode("utf-8") + b"\0" + a.dtype.str.encode() + b"\0"
                 + ",".join(map(str, a.shape)).encode() + b"\0")
        h.update(a.tobytes(order="C"))
    return h.hexdigest()


def _npz_arrays(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


# -- FITS without checksums -------------------------------------------------------------------

@pytest.mark.parametrize("what", ["A1", "FS"])
def test_controller_fits_without_checksums_refused_unless_verify_false(ctrl_fits, tmp_path,
                                                                       what):
    good = controllers.load(ctrl_fits)

    def change(hdus):
        if what == "A1":
            hdus[1].data[0, 0] = 0.25           # was 1.0: the integrator state carries on
        else:
            hdus[0].header["FS"] = 250.0

    bad = _strip_checksums(ctrl_fits, tmp_path / "bad.fits", change)
    _one_line_refusal(lambda: controllers.load(bad), "bad.fits", "HDU 0 (PRIMARY)",
                      "CHECKSUM/DATASUM", "verify=False")
    back = controllers.load(bad, verify=False)
    # verify=False returns the values in the file, changed ones included
    if what == "A1":
        assert good.rtc[0][0, 0] == 1.0 and back.rtc[0][0, 0] == 0.25
        np.testing.assert_array_equal(np.delete(back.rtc[0].ravel(), 0),
                                      np.delete(good.rtc[0].ravel(), 0))
        assert back.fs == FS
    else:
        assert back.fs == 250.0 and back.controller.dt == 1 / 250.0
        for x, y in zip(back.rtc, good.rtc, strict=True):
            np.testing.assert_array_equal(x, y)
    # the unchanged file without its checksums: refused too, and then read exactly
    plain = _strip_checksums(ctrl_fits, tmp_path / "plain.fits")
    with pytest.raises(DataFileError, match="CHECKSUM"):
        controllers.load(plain)
    for x, y in zip(controllers.load(plain, verify=False).rtc, good.rtc, strict=True):
        assert x.tobytes() == y.tobytes()


@pytest.mark.parametrize("what", ["sample", "FS"])
def test_telemetry_fits_without_checksums_refused_unless_verify_false(tel, tmp_path, what):
    src = tmp_path / "tel.fits"
    tel.save(src)

    def change(hdus):
        if what == "sample":
            hdus[1].data[10, 1] = 123.0
        else:
            hdus[0].header["FS"] = 250.0

    bad = _strip_checksums(src, tmp_path / "bad.fits", change)
    _one_line_refusal(lambda: lq.Telemetry.load(bad), "bad.fits", "CHECKSUM/DATASUM",
                      "Telemetry.load(path, verify=False)")
    back = lq.Telemetry.load(bad, verify=False)
    want = tel.measurements.copy()
    if what == "sample":
        want[10, 1] = 123.0
    np.testing.assert_array_equal(back.measurements, want)
    np.testing.assert_array_equal(back.commands, tel.commands)
    assert back.fs == (250.0 if what == "FS" else FS)


def test_one_missing_card_is_named(ctrl_fits, tmp_path):
    with fits.open(ctrl_fits) as hdul:
        hdus = [h.copy() for h in hdul]
    del hdus[2].header["DATASUM"]
    fits.HDUList(hdus).writeto(tmp_path / "bad.fits")
    # the B1 header changed (a card less): its CHECKSUM fails first, else DATASUM is missing
    msg = _one_line_refusal(lambda: controllers.load(tmp_path / "bad.fits"), "bad.fits")
    assert "HDU B1" in msg or "HDU 2 (B1) carries no DATASUM" in msg


# -- FITS with checksums that no longer match ----------------------------------------------------

def test_stale_checksums_after_a_header_edit_refused(ctrl_fits, tmp_path):
    # astropy keeps the old cards when a copied header is changed and written plainly
    with fits.open(ctrl_fits) as hdul:
        hdus = [h.copy() for h in hdul]
    hdus[0].header["DELAY"] = 3
    fits.HDUList(hdus).writeto(tmp_path / "stale.fits")
    assert "CHECKSUM" in fits.getheader(tmp_path / "stale.fits")
    _one_line_refusal(lambda: controllers.load(tmp_path / "stale.fits"), "stale.fits",
                      "CHECKSUM check (HDU PRIMARY)", "changed or damaged")
    assert controllers.load(tmp_path / "stale.fits", verify=False).delay == 3


def test_header_value_edited_in_place_refused(tel, tmp_path):
    path = tmp_path / "tel.fits"
    tel.save(path)
    raw = path.read_bytes()
    at = raw.index(b"FS      =")
    card = raw[at:at + 80]
    edited = card.replace(b"500.0", b"250.0")
    assert edited != card
    path.write_bytes(raw.replace(card, edited))
    msg = _one_line_refusal(lambda: lq.Telemetry.load(path), "tel.fits", "CHECKSUM check")
    assert not msg.endswith("\n")
    assert lq.Telemetry.load(path, verify=False).fs == 250.0


@pytest.mark.parametrize("kind", ["controller", "telemetry"])
def test_flipped_data_byte_is_one_line(ctrl_fits, tel, tmp_path, kind):
    path = ctrl_fits if kind == "controller" else tmp_path / "tel.fits"
    if kind == "telemetry":
        tel.save(path)
    name = "A1" if kind == "controller" else "MEASUREMENTS"
    with fits.open(path) as hdul:
        at = hdul[name].fileinfo()["datLoc"] + 5
    raw = bytearray(path.read_bytes())
    raw[at] ^= 0x04
    path.write_bytes(bytes(raw))
    loader = controllers.load if kind == "controller" else lq.Telemetry.load
    _one_line_refusal(lambda: loader(path), path.name, f"(HDU {name})")


@pytest.mark.parametrize("kind", ["controller", "telemetry"])
def test_truncated_fits_is_one_line_without_warnings(ctrl_fits, tel, tmp_path, kind):
    path = ctrl_fits if kind == "controller" else tmp_path / "tel.fits"
    if kind == "telemetry":
        tel.save(path)
    raw = path.read_bytes()
    loader = controllers.load if kind == "controller" else lq.Telemetry.load
    cut = tmp_path / "cut.fits"
    # inside a header, at a block boundary, inside the data, ten bytes short
    for n in (100, 2880, 2880 + 1500, len(raw) // 2, len(raw) - 10):
        cut.write_bytes(raw[:n])
        for verify in (True, False):
            _one_line_refusal(lambda v=verify: loader(cut, verify=v), "cut.fits")


def test_cli_reports_a_damaged_controller_in_one_line(ctrl_fits, tmp_path, capsys):
    raw = ctrl_fits.read_bytes()
    (tmp_path / "cut.fits").write_bytes(raw[:len(raw) - 10])
    stripped = _strip_checksums(ctrl_fits, tmp_path / "plain.fits")
    for path, match in ((tmp_path / "cut.fits", "truncated"), (stripped, "CHECKSUM")):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert main(["analyze", str(path)]) == 2
        assert not caught
        err = capsys.readouterr().err
        assert err.endswith("\n") and len(err.splitlines()) == 1 and match in err, err


# -- NPZ: the SHA-256 of the arrays ----------------------------------------------------------

def test_npz_controller_round_trip_and_digest(tmp_path):
    ctrl = lq.integrator([0.4, 0.3], fs=FS, leak=[1.0, 0.99])
    path = tmp_path / "c.npz"
    controllers.save(ctrl, path, delay=2)
    arrays = _npz_arrays(path)
    header = json.loads(str(arrays["header"]))
    stored = header.pop("SHA256")
    canonical = np.array(json.dumps(header, sort_keys=True))
    assert stored == _documented_digest({**arrays, "header": canonical})
    back = controllers.load(path)
    for x, y in zip(back.rtc, controllers.to_rtc_form(ctrl), strict=True):
        assert x.tobytes() == y.tobytes()
    assert "SHA256" not in back.header and dict(back.header) == header


@pytest.mark.parametrize("what", ["A1 entry", "FS", "ORDER-like key added", "array added",
                                  "A1 as float32", "SHA256 not a string"])
def test_npz_controller_change_refused(tmp_path, what):
    path = tmp_path / "c.npz"
    controllers.save(lq.integrator([0.4, 0.3], fs=FS), path, delay=2)
    arrays = _npz_arrays(path)
    header = json.loads(str(arrays["header"]))
    if what == "A1 entry":
        arrays["A1"] = arrays["A1"].copy()
        arrays["A1"][1, 1] = 0.5
    elif what == "FS":
        header["FS"] = 250.0
    elif what == "ORDER-like key added":
        header["ORDER1"] = 4
    elif what == "array added":
        arrays["D1"] = np.zeros((2, 2))
    elif what == "A1 as float32":
        arrays["A1"] = arrays["A1"].astype(np.float32)
    else:
        header["SHA256"] = 12345
    arrays["header"] = np.array(json.dumps(header))
    np.savez(path, **arrays)
    _one_line_refusal(lambda: controllers.load(path), "c.npz", "SHA-256 check",
                      "lqgdesign.controllers.load(path, verify=False)")
    back = controllers.load(path, verify=False)
    if what == "A1 entry":
        assert back.rtc[0][1, 1] == 0.5
    if what == "FS":
        assert back.fs == 250.0


def test_npz_telemetry_round_trip_and_digest(tel, tmp_path):
    path = tmp_path / "t.npz"
    tel.save(path)
    arrays = _npz_arrays(path)
    stored = str(arrays.pop("sha256"))
    assert stored == _documented_digest(arrays)
    back = lq.Telemetry.load(path)
    for name in ("measurements", "commands", "og_est"):
        assert getattr(back, name).tobytes() == getattr(tel, name).tobytes()
    assert (back.fs, back.delay, back.units) == (tel.fs, tel.delay, tel.units)


@pytest.mark.parametrize("what", ["sample", "fs", "og_est", "units", "array added"])
def test_npz_telemetry_change_refused(tel, tmp_path, what):
    path = tmp_path / "t.npz"
    tel.save(path)
    arrays = _npz_arrays(path)
    if what == "sample":
        arrays["commands"] = arrays["commands"].copy()
        arrays["commands"][5, 0] += 1.0
    elif what == "fs":
        arrays["fs"] = np.array(250.0)
    elif what == "og_est":
        arrays["og_est"] = np.array([1.0, 0.9])
    elif what == "units":
        arrays["units"] = np.array("nm")
    else:
        arrays["extra"] = np.zeros(3)
    np.savez(path, **arrays)
    _one_line_refusal(lambda: lq.Telemetry.load(path), "t.npz", "SHA-256 check",
                      "Telemetry.load(path, verify=False)")
    back = lq.Telemetry.load(path, verify=False)
    if what == "sample":
        assert back.commands[5, 0] == tel.commands[5, 0] + 1.0
    if what == "fs":
        assert back.fs == 250.0


@pytest.mark.parametrize("kind", ["controller", "telemetry"])
def test_npz_of_the_previous_version_refused_unless_verify_false(tel, tmp_path, kind):
    # the previous writers: the same archive without the SHA-256
    path = tmp_path / "old.npz"
    if kind == "controller":
        ctrl = lq.integrator(0.4, fs=FS)
        controllers.save(ctrl, path, delay=2)
        arrays = _npz_arrays(path)
        header = json.loads(str(arrays["header"]))
        del header["SHA256"]
        arrays["header"] = np.array(json.dumps(header))
        loader = controllers.load
    else:
        tel.save(path)
        arrays = _npz_arrays(path)
        del arrays["sha256"]
        loader = lq.Telemetry.load
    np.savez(path, **arrays)
    _one_line_refusal(lambda: loader(path), "old.npz", "no SHA-256",
                      "older than this check", "verify=False")
    back = loader(path, verify=False)
    if kind == "controller":
        for x, y in zip(back.rtc, controllers.to_rtc_form(ctrl), strict=True):
            assert x.tobytes() == y.tobytes()
    else:
        assert back.measurements.tobytes() == tel.measurements.tobytes()


def test_npz_controller_with_a_pickled_header_refused(tmp_path):
    path = tmp_path / "c.npz"
    controllers.save(lq.integrator(0.4, fs=FS), path, delay=2)
    arrays = _npz_arrays(path)
    arrays["header"] = np.array([{"LQGFMT": "lqgdesign-controller"}], dtype=object)
    np.savez(path, **arrays)
    for verify in (True, False):
        _one_line_refusal(lambda v=verify: controllers.load(path, verify=v), "c.npz",
                          "not a readable .npz")


@pytest.mark.parametrize("kind", ["controller", "telemetry"])
def test_truncated_npz_is_one_line(tel, tmp_path, kind):
    path = tmp_path / "x.npz"
    if kind == "controller":
        controllers.save(lq.integrator(0.4, fs=FS), path, delay=2)
    else:
        tel.save(path)
    raw = path.read_bytes()
    loader = controllers.load if kind == "controller" else lq.Telemetry.load
    for n in (0, 30, len(raw) // 2, len(raw) - 5):
        path.write_bytes(raw[:n])
        _one_line_refusal(lambda: loader(path, verify=False), "x.npz")


@pytest.mark.parametrize("verify", [None, 1, "no", np.array([True])])
def test_verify_must_be_a_boolean(ctrl_fits, tel, tmp_path, verify):
    tel.save(tmp_path / "t.npz")
    with pytest.raises(LqgDesignError, match="verify must be True or False"):
        controllers.load(ctrl_fits, verify=verify)
    with pytest.raises(LqgDesignError, match="verify must be True or False"):
        lq.Telemetry.load(tmp_path / "t.npz", verify=verify)


# -- plain arrays --------------------------------------------------------------------------

@pytest.mark.parametrize("content", ["", "# y0,y1,u0,u1\n", "\n\n"])
def test_empty_csv_refused_without_numpy_warning(tmp_path, content):
    path = tmp_path / "empty.csv"
    path.write_text(content)
    _one_line_refusal(lambda: load_plain_telemetry(path, fs=FS, delay=2), "empty.csv",
                      "holds no samples")


def test_empty_npy_and_npz_under_npy_name_refused(tmp_path):
    np.save(tmp_path / "none.npy", np.zeros((0, 4)))
    _one_line_refusal(lambda: load_plain_telemetry(tmp_path / "none.npy", fs=FS, delay=2),
                      "none.npy", "holds no samples")
    with open(tmp_path / "arch.npy", "wb") as f:
        np.savez(f, a=np.zeros((10, 2)))
    # refused, and the archive closed (no ResourceWarning: _one_line_refusal sees none)
    _one_line_refusal(lambda: load_plain_telemetry(tmp_path / "arch.npy", fs=FS, delay=2),
                      "arch.npy", ".npz archive")
    raw = (tmp_path / "arch.npy").read_bytes()
    (tmp_path / "arch.npy").write_bytes(raw[:len(raw) // 2])       # a cut zip: not closed
    _one_line_refusal(lambda: load_plain_telemetry(tmp_path / "arch.npy", fs=FS, delay=2),
                      "arch.npy", "not a readable .npy")


def test_ragged_or_cut_plain_files_are_one_line(tmp_path):
    (tmp_path / "ragged.csv").write_text("1,2,3,4\n5,6\n")
    _one_line_refusal(lambda: load_plain_telemetry(tmp_path / "ragged.csv", fs=FS, delay=2),
                      "ragged.csv")
    np.save(tmp_path / "cut.npy", np.ones((100, 4)))
    raw = (tmp_path / "cut.npy").read_bytes()
    (tmp_path / "cut.npy").write_bytes(raw[:len(raw) // 2])
    _one_line_refusal(lambda: load_plain_telemetry(tmp_path / "cut.npy", fs=FS, delay=2),
                      "cut.npy")


# -- damaged headers, read with and without the integrity check ------------------------------

@pytest.mark.parametrize(("old", "new"), [(b"DELAY   =                    2",
                                           b"DELAY   =                  ='2"),   # unparsable
                                          (b"UNITS   = 'mas     '", b"UNITS   = 'm\xe9s     '"),
                                          (b"END" + b" " * 77, b"END  (" + b" " * 74)])
def test_damaged_header_card_is_one_line(tel, tmp_path, old, new):
    path = tmp_path / "tel.fits"
    tel.save(path)
    raw = path.read_bytes()
    assert old in raw and len(old) == len(new)
    path.write_bytes(raw.replace(old, new, 1))           # the primary header's card
    # astropy parses cards lazily: the reader must parse them all before it lets go
    for verify in (True, False):
        _one_line_refusal(lambda v=verify: lq.Telemetry.load(path, verify=v), "tel.fits")


@pytest.mark.parametrize("kind", ["controller", "telemetry"])
def test_random_bit_flips_refused_or_harmless(ctrl_fits, tel, tmp_path, kind):
    """Any flipped bit of a FITS or NPZ file is refused in one line without a warning, or
    (a bit the format ignores: a zip timestamp, FITS padding read back the same) gives the
    same values as the intact file; a changed value never comes back with verify=True."""
    rng = np.random.default_rng(11)
    for suffix in (".fits", ".npz"):
        path = tmp_path / f"good{suffix}"
        if kind == "controller":
            controllers.save(lq.integrator([0.4, 0.3], fs=FS), path, delay=2)
            loader, key = controllers.load, (lambda r: (r.rtc, r.fs, dict(r.header)))
        else:
            tel.save(path)
            loader, key = lq.Telemetry.load, (lambda r: (r.measurements, r.commands, r.og_est,
                                                         r.fs, r.delay, r.units))
        want = key(loader(path))
        raw = path.read_bytes()
        bad = tmp_path / f"flip{suffix}"
        for at in rng.integers(0, len(raw), 60):
            flipped = bytearray(raw)
            flipped[at] ^= 1 << int(rng.integers(8))
            bad.write_bytes(bytes(flipped))
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    got = key(loader(bad))
                except DataFileError as exc:
                    assert "\n" not in str(exc) and "Warning" not in str(exc), str(exc)
                else:
                    for g, w in zip(got, want, strict=True):
                        assert (np.array_equal(g, w) if isinstance(g, np.ndarray)
                                else repr(g) == repr(w)), (suffix, at)
            assert not caught, [str(w.message) for w in caught]


_READERS = {"tel.fits": lambda p: lq.Telemetry.load(p), "tel.npz": lambda p: lq.Telemetry.load(p),
            "ctrl.fits": lambda p: controllers.load(p), "ctrl.npz": lambda p: controllers.load(p),
            "rec.npy": lambda p: load_plain_telemetry(p, fs=FS, delay=2),
            "rec.csv": lambda p: load_plain_telemetry(p, fs=FS, delay=2)}


@pytest.mark.skipif(not os.path.exists("/proc/self/mem"), reason="needs Linux /proc/self/mem")
@pytest.mark.parametrize("name", sorted(_READERS))
def test_read_error_is_not_called_corrupt(tmp_path, name):
    # /proc/self/mem is a regular file whose reads at offset 0 fail (EIO/EINVAL): a real
    # system read error, which is not a damaged file and is said so
    link = tmp_path / name
    link.symlink_to("/proc/self/mem")
    _one_line_refusal(lambda: _READERS[name](link), name, "cannot be read")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs POSIX permissions that bind (root reads anything)")
def test_unreadable_file_is_not_called_corrupt(tel, tmp_path):
    path = tmp_path / "tel.fits"
    tel.save(path)
    path.chmod(0)
    try:
        _one_line_refusal(lambda: lq.Telemetry.load(path), "tel.fits", "cannot be read",
                          "ermission")
    finally:
        path.chmod(0o644)
