"""Telemetry files: bit-exact FITS / NPZ round trips, refusal of bad files, atomic saves."""

from __future__ import annotations

import os
import stat
import warnings
import zipfile

import numpy as np
import pytest
from astropy.io import fits
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lqgdesign._files import array_digest
from lqgdesign.errors import DataFileError, LqgDesignError
from lqgdesign.telemetry import FORMAT_NAME, FORMAT_VERSION, Telemetry

SUFFIXES = [".fits", ".npz"]


def _telemetry(shape=(1000, 2), og_est=(0.8, 1.25), fs=487.3, delay=3, units="arcsec"):
    rng = np.random.default_rng(42)
    # Values spread over many magnitudes and signs, so a lossy path cannot pass by luck.
    y = rng.standard_normal(shape) * np.exp(rng.uniform(-30, 30, shape))
    u = rng.standard_normal(shape)
    return Telemetry(y, u, fs=fs, delay=delay, og_est=og_est, units=units)


def _assert_same(a: Telemetry, b: Telemetry):
    for name in ("measurements", "commands", "og_est"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.dtype == y.dtype == np.float64
        assert np.array_equal(x, y), name
        assert x.tobytes() == y.tobytes(), name      # every bit, -0.0 included
    assert (a.fs, a.delay, a.units) == (b.fs, b.delay, b.units)
    assert type(b.fs) is float and type(b.delay) is int


# -- round trips ------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize(("shape", "og_est"), [((1000,), 0.9), ((1000, 1), (1.1,)),
                                               ((1000, 2), (0.8, 1.25))])
def test_round_trip_is_bit_exact(tmp_path, suffix, shape, og_est):
    tel = _telemetry(shape, og_est)
    path = tmp_path / f"run{suffix}"
    tel.save(path)
    back = Telemetry.load(path)
    _assert_same(tel, back)
    assert np.array_equal(back.pol(), tel.pol())
    assert os.listdir(tmp_path) == [path.name]   # no temporary file left


def test_many_modes_use_hierarch_keys(tmp_path):
    rng = np.random.default_rng(3)
    tel = Telemetry(rng.standard_normal((4, 1200)), rng.standard_normal((4, 1200)), fs=500.0,
                    delay=1, og_est=rng.uniform(0.5, 1.5, 1200))
    path = tmp_path / "many.fits"
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no truncated card, no implicit HIERARCH
        tel.save(path)
    _assert_same(tel, Telemetry.load(path))
    assert fits.getheader(path)["OGEST1200"] == tel.og_est[-1]


_finite = st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=True)
_any_positive = st.floats(min_value=5e-324, max_value=1e300, allow_nan=False,
                          allow_subnormal=True)
# Half the draws with at most 12 significant digits (what real rates and gains look like),
# which FITS must store exactly; the others mostly need 17 digits and may be refused.
_positive = st.one_of(_any_positive, _any_positive.map(lambda x: float(f"{x:.12g}")))


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(y=arrays(np.float64, st.tuples(st.integers(4, 30), st.integers(1, 3)), elements=_finite),
       fs=_positive, og=_positive, delay=st.integers(1, 3),
       suffix=st.sampled_from(SUFFIXES))
def test_round_trip_property(tmp_path, y, fs, og, delay, suffix):
    """Any finite samples and rates survive bit for bit, or FITS refuses a header value it
    would round (and then leaves no file)."""
    tel = Telemetry(y, y[::-1], fs=fs, delay=delay, og_est=og, units="mas")
    path = tmp_path / f"prop{suffix}"
    short = all(len(repr(x)) <= 18 for x in (fs, og))
    try:
        tel.save(path)
    except LqgDesignError as exc:
        assert suffix == ".fits" and not short and "exactly" in str(exc)
        assert not path.exists()
        return
    _assert_same(tel, Telemetry.load(path))
    path.unlink()


@pytest.mark.parametrize("suffix", [".FITS", ".Npz"])
def test_suffix_is_case_insensitive_and_str_paths_work(tmp_path, suffix):
    tel = _telemetry()
    path = str(tmp_path / f"run{suffix}")
    tel.save(path)
    _assert_same(tel, Telemetry.load(path))


def test_fits_is_plain_fits(tmp_path):
    """Any FITS reader sees the data and the documented header keys."""
    tel = _telemetry()
    path = tmp_path / "run.fits"
    tel.save(path)
    with fits.open(path, checksum=True) as hdul:
        hdr = hdul[0].header
        assert hdr["LQGFMT"] == FORMAT_NAME and hdr["LQGVER"] == FORMAT_VERSION
        assert hdr["FS"] == tel.fs and hdr["DELAY"] == 3 and hdr["UNITS"] == "arcsec"
        assert hdr["NSTEPS"] == 1000 and hdr["NMODES"] == 2
        assert (hdr["OGEST1"], hdr["OGEST2"]) == (0.8, 1.25)
        assert all(hdr.comments[k] for k in ("FS", "DELAY", "UNITS", "OGEST1", "NMODES"))
        assert hdul["MEASUREMENTS"].header["BUNIT"] == "arcsec"
        assert hdul["MEASUREMENTS"].header["NAXIS1"] == 2      # modes on the fast FITS axis
        assert np.array_equal(hdul["MEASUREMENTS"].data, tel.measurements)
        assert np.array_equal(hdul["COMMANDS"].data, tel.commands)


def test_npz_is_plain_npz(tmp_path):
    tel = _telemetry()
    path = tmp_path / "run.npz"
    tel.save(path)
    with np.load(path, allow_pickle=False) as z:
        assert str(z["format"]) == FORMAT_NAME and int(z["version"]) == FORMAT_VERSION
        assert float(z["fs"]) == tel.fs and int(z["delay"]) == 3 and str(z["units"]) == "arcsec"
        assert np.array_equal(z["measurements"], tel.measurements)


def test_new_file_gets_ordinary_permissions(tmp_path):
    path = tmp_path / "run.npz"
    _telemetry().save(path)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o644


def test_fits_refuses_a_value_it_would_round(tmp_path):
    # 23 characters in repr: the 20-character FITS value field would drop digits.
    tel = _telemetry(fs=1.2345678901234567e-250)
    with pytest.raises(LqgDesignError, match="FS"):
        tel.save(tmp_path / "run.fits")
    assert os.listdir(tmp_path) == []
    tel.save(tmp_path / "run.npz")
    assert Telemetry.load(tmp_path / "run.npz").fs == tel.fs


# -- bad files --------------------------------------------------------------------------------

def _good_file(tmp_path, suffix, name="good"):
    path = tmp_path / f"{name}{suffix}"
    _telemetry().save(path)
    return path


def _rewrite_fits(src, dst, edit):
    """Copy a FITS file, letting ``edit(hdul)`` change it; checksums recomputed so that only
    the loader's own checks can catch the change."""
    with fits.open(src) as hdul:
        hdus = fits.HDUList([h.copy() for h in hdul])
    edit(hdus)
    hdus.writeto(dst, checksum=True)
    return dst


def _rewrite_npz(src, dst, edit, sign=True):
    """Copy an NPZ file, letting ``edit(arrays)`` change it; its sha256 recomputed (unless
    ``sign`` is False) so that only the loader's own checks can catch the change."""
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    edit(arrays)
    if sign and "sha256" in arrays:
        arrays["sha256"] = np.array(array_digest({k: v for k, v in arrays.items()
                                                  if k != "sha256"}))
    np.savez(dst, **arrays)
    return dst


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_random_bytes_refused(tmp_path, suffix):
    path = tmp_path / f"noise{suffix}"
    path.write_bytes(np.random.default_rng(0).bytes(20_000))
    with pytest.raises(DataFileError, match="noise"):
        Telemetry.load(path)


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("keep", [0.0, 0.01, 0.3, 0.5, 0.9, 0.999])
def test_truncated_file_refused(tmp_path, suffix, keep):
    raw = _good_file(tmp_path, suffix).read_bytes()
    cut = tmp_path / f"cut{suffix}"
    cut.write_bytes(raw[:int(keep * len(raw))])
    with pytest.raises(DataFileError):
        Telemetry.load(cut)


def test_fits_cut_at_any_block_boundary_refused(tmp_path):
    """A FITS file cut at a 2880-byte block boundary (whole HDUs or data blocks missing)."""
    raw = _good_file(tmp_path, ".fits").read_bytes()
    assert len(raw) % 2880 == 0
    cut = tmp_path / "cut.fits"
    for n_blocks in range(len(raw) // 2880):
        cut.write_bytes(raw[:n_blocks * 2880])
        with pytest.raises(DataFileError):
            Telemetry.load(cut)


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_flipped_byte_refused(tmp_path, suffix):
    raw = bytearray(_good_file(tmp_path, suffix).read_bytes())
    raw[len(raw) // 2] ^= 0x10        # inside the measurements (FITS checksum / zip CRC)
    bad = tmp_path / f"flip{suffix}"
    bad.write_bytes(bytes(raw))
    with pytest.raises(DataFileError):
        Telemetry.load(bad)


def test_missing_file_refused(tmp_path):
    for suffix in SUFFIXES:
        with pytest.raises(DataFileError, match="no such file"):
            Telemetry.load(tmp_path / f"absent{suffix}")


@pytest.mark.parametrize("key", ["LQGFMT", "LQGVER", "FS", "DELAY", "NSTEPS", "NMODES",
                                 "UNITS", "OGEST1", "OGEST2"])
def test_fits_missing_key_refused(tmp_path, key):
    bad = _rewrite_fits(_good_file(tmp_path, ".fits"), tmp_path / "bad.fits",
                        lambda h: h[0].header.remove(key))
    with pytest.raises(DataFileError, match=key):
        Telemetry.load(bad)


@pytest.mark.parametrize("hdu", ["MEASUREMENTS", "COMMANDS"])
def test_fits_missing_hdu_refused(tmp_path, hdu):
    bad = _rewrite_fits(_good_file(tmp_path, ".fits"), tmp_path / "bad.fits",
                        lambda h: h.remove(h[hdu]))
    with pytest.raises(DataFileError, match=hdu):
        Telemetry.load(bad)


@pytest.mark.parametrize("key", ["format", "version", "measurements", "commands", "fs",
                                 "delay", "og_est", "units", "n_modes"])
def test_npz_missing_key_refused(tmp_path, key):
    bad = _rewrite_npz(_good_file(tmp_path, ".npz"), tmp_path / "bad.npz",
                       lambda a: a.pop(key))
    with pytest.raises(DataFileError, match=key):
        Telemetry.load(bad)


def _fits_data(name, value):
    def edit(h):
        h[name].data = value
    return edit


def _set_header(key, value):
    def edit(h):
        h[0].header[key] = value
    return edit


_N = 1000
FITS_BAD = {
    "commands shorter": (_fits_data("COMMANDS", np.zeros((_N - 1, 2))), "shape"),
    "commands 3 modes": (_fits_data("COMMANDS", np.zeros((_N, 3))), "shape"),
    "3-D data": (_fits_data("MEASUREMENTS", np.zeros((_N, 2, 1))), "shape"),
    "NaN sample": (_fits_data("MEASUREMENTS", np.where(np.arange(_N * 2).reshape(_N, 2) == 7,
                                                       np.nan, 1.0)), "NaN"),
    "inf command": (_fits_data("COMMANDS", np.full((_N, 2), np.inf)), "commands"),
    "NSTEPS wrong": (_set_header("NSTEPS", _N + 1), "n_steps"),
    "NMODES wrong": (_set_header("NMODES", 1), "n_modes"),
    "fs zero": (_set_header("FS", 0.0), "FS"),
    "fs negative": (_set_header("FS", -500.0), "FS"),
    "fs text": (_set_header("FS", "fast"), "FS"),
    "delay zero": (_set_header("DELAY", 0), "DELAY"),
    "delay float": (_set_header("DELAY", 2.5), "DELAY"),
    "og_est negative": (_set_header("OGEST2", -1.0), "OGEST2"),
    "units empty": (_set_header("UNITS", ""), "units"),
    "format": (_set_header("LQGFMT", "something-else"), "LQGFMT"),
    "version": (_set_header("LQGVER", FORMAT_VERSION + 1), "LQGVER"),
    "text data": (_fits_data("MEASUREMENTS", None), "MEASUREMENTS"),
}


@pytest.mark.parametrize("case", sorted(FITS_BAD))
def test_fits_bad_content_refused(tmp_path, case):
    edit, match = FITS_BAD[case]
    bad = _rewrite_fits(_good_file(tmp_path, ".fits"), tmp_path / "bad.fits", edit)
    with pytest.raises(DataFileError, match=match):
        Telemetry.load(bad)


def _set(key, value):
    def edit(a):
        a[key] = np.asarray(value)
    return edit


NPZ_BAD = {
    "commands shorter": (_set("commands", np.zeros((_N - 1, 2))), "shape"),
    "commands 3 modes": (_set("commands", np.zeros((_N, 3))), "shape"),
    "3-D data": (_set("measurements", np.zeros((_N, 2, 1))), "shape"),
    "NaN sample": (_set("measurements", np.where(np.arange(_N * 2).reshape(_N, 2) == 7,
                                                 np.nan, 1.0)), "NaN"),
    "text data": (_set("measurements", np.full((_N, 2), "x")), "measurements"),
    "n_modes wrong": (_set("n_modes", 3), "n_modes"),
    "og_est length": (_set("og_est", [1.0]), "og_est"),
    "og_est zero": (_set("og_est", [1.0, 0.0]), "og_est"),
    "fs zero": (_set("fs", 0.0), "fs"),
    "fs negative": (_set("fs", -1.0), "fs"),
    "fs nan": (_set("fs", np.nan), "fs"),
    "fs vector": (_set("fs", [500.0, 500.0]), "fs"),
    "delay zero": (_set("delay", 0), "delay"),
    "delay float": (_set("delay", 2.0), "delay"),
    "units number": (_set("units", 3), "units"),
    "format": (_set("format", "other"), "format"),
    "version": (_set("version", FORMAT_VERSION + 1), "version"),
}


@pytest.mark.parametrize("case", sorted(NPZ_BAD))
def test_npz_bad_content_refused(tmp_path, case):
    edit, match = NPZ_BAD[case]
    good = _good_file(tmp_path, ".npz")
    bad = _rewrite_npz(good, tmp_path / "bad.npz", edit)
    with pytest.raises(DataFileError, match=match):
        Telemetry.load(bad)
    # unsigned: refused by its SHA-256 by default (the layout's name and version are read
    # first: a file of another layout is named as such), by the same check without it
    _rewrite_npz(good, bad, edit, sign=False)
    with pytest.raises(DataFileError, match=match if case in ("format", "version")
                       else "SHA-256"):
        Telemetry.load(bad)
    with pytest.raises(DataFileError, match=match):
        Telemetry.load(bad, verify=False)


def test_npz_with_pickled_object_refused(tmp_path):
    bad = _rewrite_npz(_good_file(tmp_path, ".npz"), tmp_path / "bad.npz",
                       lambda a: a.__setitem__("units", np.array(["mas", None], dtype=object)))
    with pytest.raises(DataFileError):
        Telemetry.load(bad)


def test_npy_under_npz_name_refused(tmp_path):
    bad = tmp_path / "plain.npz"
    with open(bad, "wb") as f:
        np.save(f, np.zeros(10))
    with pytest.raises(DataFileError, match="npz"):
        Telemetry.load(bad)


def test_zip_without_arrays_refused(tmp_path):
    bad = tmp_path / "other.npz"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("readme.txt", "not telemetry")
    with pytest.raises(DataFileError, match="lacks"):
        Telemetry.load(bad)


# -- paths and failed saves ----------------------------------------------------------------

@pytest.mark.parametrize("name", ["run.txt", "run", "run.fits.gz", "run.npy"])
def test_unknown_suffix_refused(tmp_path, name):
    path = tmp_path / name
    with pytest.raises(LqgDesignError, match=r"path .*\.fits.*\.npz"):
        _telemetry().save(path)
    with pytest.raises(LqgDesignError, match=r"path .*\.fits.*\.npz"):
        Telemetry.load(path)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_save_into_missing_or_non_directory_fails_cleanly(tmp_path, suffix):
    (tmp_path / "afile").write_text("x")
    for parent in (tmp_path / "absent", tmp_path / "afile"):
        with pytest.raises(LqgDesignError, match="cannot write path"):
            _telemetry().save(parent / f"run{suffix}")
    assert sorted(os.listdir(tmp_path)) == ["afile"]


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs POSIX permissions that bind (root writes anywhere)")
def test_save_into_read_only_directory_fails_cleanly(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(LqgDesignError, match="cannot write path"):
            _telemetry().save(folder / "run.fits")
        assert os.listdir(folder) == []
    finally:
        folder.chmod(0o755)


class _Boom(RuntimeError):
    pass


def _half_then_fail(*args, **kwargs):
    """A writer that gets half way (bytes on disk) and then raises."""
    f = next(a for a in args if hasattr(a, "write"))
    f.write(b"SIMPLE  =                    T" + b" " * 5000)
    f.flush()
    raise _Boom("simulated failure mid-write")


def _half_then_oserror(*args, **kwargs):
    f = next(a for a in args if hasattr(a, "write"))
    f.write(b"\0" * 5000)
    raise OSError(28, "No space left on device")


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize(("failure", "error"), [(_half_then_fail, _Boom),
                                                (_half_then_oserror, LqgDesignError)])
def test_failed_save_leaves_nothing(tmp_path, monkeypatch, suffix, failure, error):
    if suffix == ".fits":
        monkeypatch.setattr(fits.HDUList, "writeto", failure)
    else:
        monkeypatch.setattr(np, "savez", failure)
    with pytest.raises(error):
        _telemetry().save(tmp_path / f"run{suffix}")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_failed_save_keeps_existing_file(tmp_path, monkeypatch, suffix):
    old = _telemetry(shape=(50, 2))
    path = tmp_path / f"run{suffix}"
    old.save(path)
    before = path.read_bytes()
    if suffix == ".fits":
        monkeypatch.setattr(fits.HDUList, "writeto", _half_then_fail)
    else:
        monkeypatch.setattr(np, "savez", _half_then_fail)
    with pytest.raises(_Boom):
        _telemetry().save(path)
    assert path.read_bytes() == before and os.listdir(tmp_path) == [path.name]
    monkeypatch.undo()
    _assert_same(old, Telemetry.load(path))


def test_save_replaces_existing_file(tmp_path):
    path = tmp_path / "run.fits"
    _telemetry(shape=(50, 2)).save(path)
    new = _telemetry(shape=(80,), og_est=2.0)
    new.save(path)
    _assert_same(new, Telemetry.load(path))


def test_plain_arrays(tmp_path):
    from lqgdesign.telemetry import load_plain_telemetry

    rng = np.random.default_rng(3)
    data = rng.standard_normal((500, 4))
    np.save(tmp_path / "t.npy", data)
    np.savetxt(tmp_path / "t.csv", data, delimiter=",", header="y0,y1,u0,u1")
    for name in ("t.npy", "t.csv"):
        tel = load_plain_telemetry(tmp_path / name, fs=500.0, delay=2)
        np.testing.assert_allclose(tel.measurements, data[:, :2], rtol=1e-15)
        np.testing.assert_allclose(tel.commands, data[:, 2:], rtol=1e-15)
    bad = data.copy()
    bad[3, 1] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    np.save(tmp_path / "odd.npy", data[:, :3])
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object))
    (tmp_path / "text.csv").write_text("1,2\nthree,4\n")
    for name, match in (("nan.npy", "NaN"), ("odd.npy", "2 n_modes"), ("obj.npy", "readable"),
                        ("text.csv", "readable"), ("missing.npy", "no such file")):
        with pytest.raises(DataFileError, match=match):
            load_plain_telemetry(tmp_path / name, fs=500.0, delay=2)
    for kwargs, match in (({"fs": 500.0, "delay": None}, "delay"),
                          ({"fs": -1.0, "delay": 2}, "fs"), ({"fs": 500.0, "delay": 600}, "delay")):
        with pytest.raises(LqgDesignError, match=match):
            load_plain_telemetry(tmp_path / "t.npy", **kwargs)
    with pytest.raises(LqgDesignError, match="must end in"):
        load_plain_telemetry(tmp_path / "t.txt", fs=500.0, delay=2)


@pytest.mark.parametrize("n", [8, 50, 60, 100])
def test_long_units_saved_without_warning(tmp_path, n):
    # a units string too long for its comment: the card keeps the value, astropy stays quiet
    tel = _telemetry(shape=(20, 2), units="m" * n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tel.save(tmp_path / "u.fits")
        back = Telemetry.load(tmp_path / "u.fits")
    assert back.units == tel.units
    assert fits.getheader(tmp_path / "u.fits", "MEASUREMENTS")["BUNIT"] == tel.units
