"""Controller files: the RTC form and the design's provenance, round trips, astropy alone,
refusal of bad files, atomic saves."""

from __future__ import annotations

import hashlib
import json
import os

import control
import numpy as np
import pytest
from astropy.io import fits

import lqgdesign as lq
from lqgdesign._files import array_digest
from lqgdesign.controllers import (
    CONTROLLER_FORMAT,
    from_rtc_form,
    load,
    save,
    split_filter,
    to_rtc_form,
    with_split,
)
from lqgdesign.errors import DataFileError, LqgDesignError

FS = 500.0
LOOP = lq.Loop(FS, delay=2)
SUFFIXES = [".fits", ".npz"]
Z = np.exp(2j * np.pi * np.array([0.2, 3.0, 47.0, 210.0]) / FS)


@pytest.fixture(scope="module")
def design():
    model = lq.DisturbanceModel.vibration(30.0, 0.01, 5.0, fs=FS)
    rng = np.random.default_rng(0)
    pol = model.simulate(8000, seed=rng)[:, 0] + rng.standard_normal(8000)
    return lq.design(pol, fs=FS, delay=2, noise_var=1.0, orders=(2, 4), fine=False)


def _same_response(a, b):
    ha, hb = np.asarray(a(Z)), np.asarray(b(Z))
    assert np.max(np.abs(ha - hb)) <= 1e-12 * np.max(np.abs(ha))


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_round_trip_with_the_design(tmp_path, design, suffix):
    tel = tmp_path / "pol.npz"
    tel.write_bytes(b"telemetry bytes")
    path = tmp_path / f"ctrl{suffix}"
    save(design.controller, path, design=design, telemetry=tel)
    back = load(path)
    _same_response(design.controller, back.controller)
    # bit-exact RTC matrices, and the header's provenance
    for stored, written in zip(back.rtc, to_rtc_form(design.controller), strict=True):
        assert stored.tobytes() == written.tobytes()
    assert (back.fs, back.delay, back.n_modes, back.split) == (FS, 2, 1, False)
    assert back.outputs == ("u[0]",)
    h = back.header
    assert h["ORDER1"] == design.order and h["FUDGE1"] == design.fudge
    assert h["NOISE1"] == 1.0 and h["KIND1"] == "LQG" and h["METHOD"] == "subspace"
    assert h["TELSHA"] == hashlib.sha256(b"telemetry bytes").hexdigest()
    assert h["SWVER"] == lq.__version__ and "OGLO" not in h


def test_fits_read_with_astropy_alone_gives_the_controller(tmp_path, design):
    path = tmp_path / "ctrl.fits"
    save(design.controller, path, design=design)
    with fits.open(path, checksum=True) as hdul:
        assert hdul[0].header["LQGFMT"] == CONTROLLER_FORMAT
        fs = hdul[0].header["FS"]
        A1, B1, C1 = (np.array(hdul[k].data) for k in ("A1", "B1", "C1"))
    # s_k = A1 s_{k-1} + B1 y_k, u_k = C1 s_k, run by hand against the controller's response
    y = np.random.default_rng(1).standard_normal(300)
    s, u = np.zeros(A1.shape[0]), np.empty(300)
    for k in range(300):
        s = A1 @ s + B1[:, 0] * y[k]
        u[k] = C1[0] @ s
    want = control.forced_response(design.controller, U=y).outputs
    np.testing.assert_allclose(u, np.ravel(want), atol=1e-10 * np.max(np.abs(want)))
    _same_response(from_rtc_form(A1, B1, C1, fs=fs), design.controller)


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_split_hybrid_and_robust_controllers(tmp_path, suffix):
    integ = lq.integrator([0.4, 0.3], fs=FS, leak=[1.0, 0.99])
    split = with_split(integ, split_filter(10.0, fs=FS))
    path = tmp_path / f"split{suffix}"
    save(split, path, delay=2)
    back = load(path)
    assert back.split and back.outputs == ("u_slow[0]", "u_fast[0]", "u_slow[1]", "u_fast[1]")
    _same_response(split, back.controller)
    # a hybrid design: per-mode kinds, gains and leaks
    rng = np.random.default_rng(2)
    pol = rng.standard_normal((4096, 2)) + np.cumsum(rng.standard_normal((4096, 2)), 0) * 0.05
    hyb = lq.tune.design_hybrid(pol, fs=FS, lqg_modes=[1], noise_var=1.0, orders=(2,),
                                fudges=(1.0,), fine=False, og_range=(0.5, 2.0))
    save(hyb.controller, path, design=hyb)
    h = load(path).header
    assert (h["KIND1"], h["KIND2"]) == ("integrator", "LQG")
    # provenance floats: 15 significant digits in FITS, exact in NPZ
    assert h["GAIN1"] == pytest.approx(hyb.gains[0], rel=1e-14)
    assert h["LEAK1"] == 0.99 and h["ORDER2"] == 2
    assert (h["OGLO"], h["OGHI"]) == (0.5, 2.0)


def test_small_noise_variances_fit_a_fits_header(tmp_path):
    # a FITS value holds 20 characters: provenance floats are kept to 15 significant digits
    # (a bright star's noise, 1e-3 mas^2 and below, has 17 in its repr)
    rng = np.random.default_rng(5)
    pol = rng.standard_normal((4096, 2)) * 0.03
    nv = np.array([1.2345678901234567e-3, 9.87654321098765e-6])
    hyb = lq.tune.design_hybrid(pol, fs=FS, lqg_modes=[], noise_var=nv)
    save(hyb.controller, tmp_path / "c.fits", design=hyb)
    h = load(tmp_path / "c.fits").header
    np.testing.assert_allclose([h["NOISE1"], h["NOISE2"]], nv, rtol=1e-14)
    assert "OGLO" not in h
    # and an integrator-only design made robust records its og_range
    hyb = lq.tune.design_hybrid(pol, fs=FS, lqg_modes=[], noise_var=nv, og_range=(0.5, 2.0))
    save(hyb.controller, tmp_path / "c.npz", design=hyb)
    h = load(tmp_path / "c.npz").header
    assert (h["OGLO"], h["OGHI"]) == (0.5, 2.0) and h["NOISE1"] == nv[0]


def test_bad_arguments(tmp_path, design):
    with pytest.raises(LqgDesignError, match="delay must be given"):
        save(design.controller, tmp_path / "c.fits")
    with pytest.raises(LqgDesignError, match="match the design"):
        save(design.controller, tmp_path / "c.fits", delay=3, design=design)
    with pytest.raises(LqgDesignError, match="must end in"):
        save(design.controller, tmp_path / "c.txt", design=design)
    with pytest.raises(LqgDesignError, match="controller must be"):
        save(np.eye(2), tmp_path / "c.fits", delay=2)
    with pytest.raises(LqgDesignError, match="telemetry"):
        save(design.controller, tmp_path / "c.fits", design=design,
             telemetry=tmp_path / "missing.fits")
    with pytest.raises(LqgDesignError, match="design is for 1 mode"):
        save(lq.integrator([0.3, 0.3], fs=FS), tmp_path / "c.fits", design=design)
    with pytest.raises(LqgDesignError, match="noise_source must be 'given' or 'estimated'"):
        save(design.controller, tmp_path / "c.fits", design=design, noise_source="guessed")
    with pytest.raises(LqgDesignError, match="noise_source needs the design"):
        save(design.controller, tmp_path / "c.fits", delay=2, noise_source="given")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_noise_source_round_trips(tmp_path, design, suffix):
    for source in ("given", "estimated"):
        save(design.controller, tmp_path / f"{source}{suffix}", design=design,
             noise_source=source)
        assert load(tmp_path / f"{source}{suffix}").header["NOISESRC"] == source


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_corrupt_truncated_and_foreign_files_refused(tmp_path, design, suffix):
    path = tmp_path / f"ctrl{suffix}"
    save(design.controller, path, design=design)
    good = path.read_bytes()
    if suffix == ".fits":
        with fits.open(path) as hdul:
            at = hdul["A1"].fileinfo()["datLoc"] + 3
    else:
        at = len(good) // 2
    for bad in (good[: len(good) // 2], good[:100], b"not a file at all" * 50):
        path.write_bytes(bad)
        with pytest.raises(DataFileError, match="ctrl"):
            load(path)
    # one flipped byte in the data of A1: the checksum (FITS) or the zip CRC
    flipped = bytearray(good)
    flipped[at] ^= 0x01
    path.write_bytes(bytes(flipped))
    with pytest.raises(DataFileError):
        load(path)
    with pytest.raises(DataFileError, match="no such file"):
        load(tmp_path / f"missing{suffix}")
    tel = lq.Telemetry(np.zeros((10, 1)), np.zeros((10, 1)), fs=FS, delay=2)
    tel.save(path)
    with pytest.raises(DataFileError):
        load(path)


def _rewrite_fits(path, change):
    with fits.open(path) as hdul:
        hdus = [h.copy() for h in hdul]
    change(hdus)
    fits.HDUList(hdus).writeto(path, overwrite=True, checksum=True)


@pytest.mark.parametrize("change, match", [
    (lambda h: h[0].header.__setitem__("NMODES", 2), "disagree"),
    (lambda h: h[0].header.__setitem__("SPLIT", True), "disagree"),
    (lambda h: h[0].header.__delitem__("DELAY"), "lacks DELAY"),
    (lambda h: h[0].header.__setitem__("FS", -1.0), "FS"),
    (lambda h: h[0].header.__setitem__("LQGVER", 99), "not supported"),
    (lambda h: h[0].header.__setitem__("OUT1", "u[7]"), "labels"),
    (lambda h: h.pop(2), "no B1"),
    (lambda h: h[1].data.__setitem__((0, 0), np.nan), "NaN"),
])
def test_inconsistent_fits_refused(tmp_path, design, change, match):
    path = tmp_path / "ctrl.fits"
    save(design.controller, path, design=design)
    _rewrite_fits(path, change)
    with pytest.raises(DataFileError, match=match):
        load(path)


def _rewrite_npz(path, arrays):
    """Write ``arrays`` as an NPZ controller file with its SHA256 recomputed (when its header
    is a JSON object), so that only the loader's own checks can catch the change."""
    arrays = dict(arrays)
    try:
        header = json.loads(str(arrays["header"]))
    except ValueError:
        header = None
    if isinstance(header, dict):
        header.pop("SHA256", None)
        canonical = np.array(json.dumps(header, sort_keys=True))
        header["SHA256"] = array_digest({**arrays, "header": canonical})
        arrays["header"] = np.array(json.dumps(header))
    np.savez(path, **arrays)


def test_inconsistent_npz_refused(tmp_path, design):
    path = tmp_path / "ctrl.npz"
    save(design.controller, path, design=design)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for key, value, match in (("header", np.array("{not json"), "JSON"),
                              ("header", np.array("[1, 2]"), "JSON object"),
                              ("B1", np.zeros((3, 3)), "disagree"),
                              ("A1", np.array(["a"]), "real 2-D")):
        _rewrite_npz(path, arrays | {key: value})
        with pytest.raises(DataFileError, match=match):
            load(path)
    _rewrite_npz(path, {k: v for k, v in arrays.items() if k != "C1"})
    with pytest.raises(DataFileError, match="lacks C1"):
        load(path)


def test_interrupted_save_leaves_no_file(tmp_path, design, monkeypatch):
    from lqgdesign.controllers import _files

    def interrupt(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(_files, "_write_fits", interrupt)
    with pytest.raises(KeyboardInterrupt):
        save(design.controller, tmp_path / "ctrl.fits", design=design)
    assert os.listdir(tmp_path) == []


# -- the initial state S0 and the caller's provenance cards -------------------------------

CARDS = {"PREVSHA": "ab" * 32, "GUARD": "accepted: held-out score new 1.5 vs running 3 " * 3
         + "(it's quoted)", "MARGIN": 0.02, "S0FRAME": 1250, "SCORE1": 1.25, "SWAP": True,
         "GUARD-LO": -7}


def _bumpless_state(design):
    """The design's RTC state after 2 s of its own loop (transfer_state, rtc=True)."""
    model = lq.DisturbanceModel.vibration(30.0, 0.01, 5.0, fs=FS)
    run = lq.simulate(design.controller, model.simulate(1000, seed=3), LOOP, 1.0, seed=4)
    tel = lq.Telemetry.from_simulation(run, LOOP)
    return lq.controllers.transfer_state(design.controller, tel, rtc=True)


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_state_and_cards_round_trip(tmp_path, design, suffix):
    state = _bumpless_state(design)
    n = to_rtc_form(design.controller)[0].shape[0]
    assert state.shape == (n,) and np.all(state != 0)
    path = tmp_path / f"ctrl{suffix}"
    save(design.controller, path, design=design, state=state, cards=CARDS)
    back = load(path)
    assert back.state.tobytes() == state.tobytes()            # bit for bit, float64
    with pytest.raises(ValueError):
        back.state[0] = 0.0                                     # read-only, as the matrices
    h = back.header
    assert h["STATE"] is True and h["ORDER1"] == design.order
    assert {k: h[k] for k in CARDS} == CARDS                    # every value exact here
    # read back without the toolbox: astropy's own HDU, its checksums verified; numpy's
    # array, under the SHA256 that the documented rule gives
    if suffix == ".fits":
        with fits.open(path, checksum=True) as hdul:
            assert [x.name for x in hdul] == ["PRIMARY", "A1", "B1", "C1", "S0"]
            assert "CHECKSUM" in hdul["S0"].header and "DATASUM" in hdul["S0"].header
            assert hdul["S0"].header["BITPIX"] == -64
            np.testing.assert_array_equal(hdul["S0"].data, state)
            assert hdul[0].header["STATE"] is True and hdul[0].header["S0FRAME"] == 1250
    else:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        assert sorted(arrays) == ["A1", "B1", "C1", "S0", "header"]
        np.testing.assert_array_equal(arrays["S0"], state)
        header = json.loads(str(arrays["header"]))
        stored = header.pop("SHA256")
        canonical = np.array(json.dumps(header, sort_keys=True))
        assert stored == array_digest({**arrays, "header": canonical})


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_file_without_state_keeps_the_old_layout(tmp_path, design, suffix):
    path = tmp_path / f"ctrl{suffix}"
    save(design.controller, path, design=design)
    back = load(path)
    assert back.state is None and "STATE" not in back.header
    if suffix == ".fits":
        with fits.open(path) as hdul:
            assert [x.name for x in hdul] == ["PRIMARY", "A1", "B1", "C1"]
    else:
        with np.load(path) as z:
            assert sorted(z.files) == ["A1", "B1", "C1", "header"]
    # an empty state of a static controller (no RTC state but its command)
    static = control.ss([], [], [], [[0.5]], 1.0 / FS)
    n = to_rtc_form(static)[0].shape[0]
    save(static, path, delay=2, state=np.arange(n, dtype=float))
    np.testing.assert_array_equal(load(path).state, np.arange(n))


@pytest.mark.parametrize("state, match", [
    (np.zeros(3), r"4 state\(s\).*got shape \(3,\)"),
    (np.zeros((4, 1)), r"got shape \(4, 1\)"),
    (np.zeros(5), r"got shape \(5,\)"),
    ([0.0, np.nan, 0.0, 0.0], "finite"),
    ([0.0, np.inf, 0.0, 0.0], "finite"),
    ("abcd", "real vector"),
    ([1j, 0, 0, 0], "real vector"),
])
def test_bad_state_refused(tmp_path, state, match):
    ctrl = lq.integrator([0.4, 0.3], fs=FS)          # RTC form: 2 + 2 states
    assert to_rtc_form(ctrl)[0].shape[0] == 4
    with pytest.raises(LqgDesignError, match=match):
        save(ctrl, tmp_path / "c.fits", delay=2, state=state)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("cards, match", [
    ([("GUARD", "x")], "cards must be a mapping"),
    ({"guard": "x"}, "standard FITS keyword"),
    ({"TOOLONGKEY": 1}, "standard FITS keyword"),
    ({"A B": 1}, "standard FITS keyword"),
    ({1: 1}, "standard FITS keyword"),
    ({"NSTATES": 3}, "controller file's own cards"),
    ({"STATE": False}, "controller file's own cards"),
    ({"TELSHA": "ab"}, "controller file's own cards"),
    ({"ORDER9": 4}, "controller file's own cards"),
    ({"FUDGE": 1.0}, "controller file's own cards"),
    ({"SHA256": "ab"}, "controller file's own cards"),
    ({"NAXIS2": 3}, "FITS standard reserves"),
    ({"EXTNAME": "S0"}, "FITS standard reserves"),
    ({"CHECKSUM": "x"}, "FITS standard reserves"),
    ({"COMMENT": "x"}, "FITS standard reserves"),
    ({"GUARD": None}, "str, int, float or bool"),
    ({"GUARD": [1.0]}, "str, int, float or bool"),
    ({"GUARD": "two\nlines"}, "one line of printable ASCII"),
    ({"GUARD": "caf\u00e9"}, "one line of printable ASCII"),
    ({"GUARD": "trailing "}, "cannot be stored exactly"),
    ({"GUARD": "&" * 90}, "cannot be stored exactly"),
    ({"MARGIN": float("nan")}, "finite"),
    ({"S0FRAME": 2**64}, "64-bit"),
])
def test_bad_cards_refused(tmp_path, cards, match):
    with pytest.raises(LqgDesignError, match=match):
        save(lq.integrator(0.4, fs=FS), tmp_path / "c.npz", delay=2, cards=cards)
    assert os.listdir(tmp_path) == []


def test_numpy_card_values_stored_as_plain_ones(tmp_path):
    path = tmp_path / "c.npz"
    save(lq.integrator(0.4, fs=FS), path, delay=2,
         cards={"N": np.int64(3), "X": np.float32(0.5), "OK": np.bool_(True)})
    h = load(path).header
    assert (h["N"], h["X"], h["OK"]) == (3, 0.5, True)
    assert type(h["N"]) is int and type(h["OK"]) is bool


def test_inconsistent_state_in_a_fits_file_refused(tmp_path, design):
    path = tmp_path / "ctrl.fits"
    state = np.arange(to_rtc_form(design.controller)[0].shape[0], dtype=float)
    save(design.controller, path, design=design, state=state)
    good = path.read_bytes()
    for change, match in (
            (lambda h: h.pop(4), "no S0 HDU"),
            (lambda h: h.__setitem__(4, fits.ImageHDU(state[:-1], name="S0")), "NSTATES"),
            (lambda h: h[4].data.__setitem__(0, np.nan), "NaN"),
            (lambda h: h[0].header.__setitem__("STATE", 1), "STATE must be a boolean")):
        path.write_bytes(good)
        _rewrite_fits(path, change)
        with pytest.raises(DataFileError, match=match):
            load(path)
    # a changed S0 fails its checksum; without STATE the HDU is not read (state None)
    path.write_bytes(good)
    with fits.open(path) as hdul:
        hdul["S0"].data[0] += 1.0
        hdul.writeto(tmp_path / "changed.fits", output_verify="ignore")
    with pytest.raises(DataFileError, match="DATASUM|CHECKSUM"):
        load(tmp_path / "changed.fits")
    path.write_bytes(good)
    _rewrite_fits(path, lambda h: h[0].header.remove("STATE"))
    assert load(path).state is None


def test_inconsistent_state_in_an_npz_file_refused(tmp_path, design):
    path = tmp_path / "ctrl.npz"
    state = np.arange(to_rtc_form(design.controller)[0].shape[0], dtype=float)
    save(design.controller, path, design=design, state=state)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    _rewrite_npz(path, {k: x for k, x in arrays.items() if k != "S0"})
    with pytest.raises(DataFileError, match="lacks S0"):
        load(path)
    for value, match in ((state[:-1], "NSTATES"), (np.array(["a"] * state.size), "real"),
                         (np.full(state.size, np.inf), "NaN or infinite")):
        _rewrite_npz(path, arrays | {"S0": value})
        with pytest.raises(DataFileError, match=match):
            load(path)
    # a changed S0 under the old SHA256 is refused
    np.savez(path, **(arrays | {"S0": state + 1.0}))
    with pytest.raises(DataFileError, match="SHA-256|SHA256"):
        load(path)
