"""The supervisor on the command line: ``redesign`` (one guarded, warm-started update from a
telemetry dump and the running controller's file, with the state for a bumpless switch),
``supervise`` (a simulated night) and ``simulate`` on a night. Short records and nights."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign import demo
from lqgdesign.cli import main
from lqgdesign.controllers import load

CASE = "atm+windshake+vibrations"
DUMP = 2.5          # s: 1250 frames, just above the design minimum (1026), a quick design


def run_cli(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line(text):
    assert text.count("\n") == 1 and text.endswith("\n"), repr(text)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A dump recorded under an integrator, the integrator's file (no design in its header),
    and the controller redesign accepted from them."""
    folder = tmp_path_factory.mktemp("redesign")
    tel, prev, new = folder / "int.npz", folder / "int_ctrl.fits", folder / "new.npz"
    assert main(["simulate", "integrator:0.3", "--scenario", f"micado:{CASE}", "--duration",
                 str(DUMP), "--seed", "3", "-o", str(tel)]) == 0
    lq.controllers.save(lq.integrator(0.3, fs=500.0, n_modes=2), prev, delay=2)
    code = main(["redesign", str(tel), "--previous", str(prev), "-o", str(new), "--quick"])
    assert code == 0
    return folder, tel, prev, new


def rtc_shadow_state(A1, B1, C1, y, u):
    """The RTC recursion s_k = A1 s_{k-1} + B1 y_k over the record, from zero, with every
    state that is a copy of a command (the output rows C1 picks and the rows equal to them:
    the LQG's command buffer) overwritten by the command applied: the state the new
    controller takes over with, written out independently of transfer_state."""
    out_rows = [int(np.flatnonzero(c)[0]) for c in C1]         # C1 = [0, I]: s[n + j] = u_j
    rows = np.hstack([A1, B1])
    memory = [(i, j) for j, r in enumerate(out_rows) for i in range(A1.shape[0])
              if np.array_equal(rows[i], rows[r])]
    s = np.zeros(A1.shape[0])
    for k in range(y.shape[0]):
        s = A1 @ s + B1 @ y[k]
        for i, j in memory:
            s[i] = u[k, j]
    return s


def test_redesign_writes_the_new_controller_with_its_state(files, capsys):
    folder, tel, prev, new = files
    cf = load(new)
    record = lq.Telemetry.load(tel)
    h = cf.header
    assert h["PREVSHA"] == lq._files.file_sha256(prev)
    assert h["TELSHA"] == lq._files.file_sha256(tel)
    assert h["GUARD"].startswith("accepted: held-out score new")
    assert h["S0FRAME"] == record.n_steps and h["KIND1"] == h["KIND2"] == "LQG"
    with np.load(new) as z:
        s0 = z["S0"]
    assert s0.shape == (h["NSTATES"],)
    y = record.measurements.reshape(-1, 2)
    u = record.commands.reshape(-1, 2)
    # the memory rows copy the applied commands exactly; the estimator part is a sum of
    # ~1250 products, rounding to 1e-12 of the state's scale
    expect = rtc_shadow_state(*cf.rtc, y, u)
    scale = np.max(np.abs(expect))
    np.testing.assert_allclose(s0, expect, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(s0, lq.controllers.transfer_state(cf.controller, record),
                               rtol=0, atol=1e-10 * scale)
    assert np.array_equal(s0[-2:], u[-1])          # s_{N-1} ends with u_{N-1} (C1 = [0, I])
    # the swap is worth it: on the case's true PSD the new controller's residual is far
    # below the integrator's (4 vs 47 mas rms), and so is the held-out score the guard saw
    sc = lq.scenarios.micado(CASE, duration=1.0, seed=0)             # its exact PSD only
    exact = lq.residual_variance(cf.controller, sc.total_psd(), sc.loop, sc.noise_var)
    integ = lq.residual_variance(lq.integrator(0.3, fs=500.0, n_modes=2), sc.total_psd(),
                                 sc.loop, sc.noise_var)
    assert np.all(exact < 0.05 * integ)
    assert 0 < h["SCORE1"] + h["SCORE2"] < 0.05 * np.sum(integ)
    # the guard's two sums (Update.scores): the new one's is its modes' scores, and it beat
    # the running integrator's by the margin; both as GUARD states them (4 digits)
    assert h["SCORENEW"] == pytest.approx(h["SCORE1"] + h["SCORE2"], rel=1e-9)
    assert h["SCORENEW"] < (1 - 0.02) * h["SCORERUN"]
    assert f"new {h['SCORENEW']:.4g} vs running {h['SCORERUN']:.4g}" in h["GUARD"]


def test_redesign_keeps_the_running_controller_and_writes_nothing(files, capsys):
    # a dump recorded under the redesigned controller itself, warm-started from its header:
    # a new controller cannot be twice as good as the one just designed on the same process
    folder, _, _, new = files
    tel2, out = folder / "lqg.npz", folder / "kept.fits"
    assert main(["simulate", str(new), "--scenario", f"micado:{CASE}", "--duration", str(DUMP),
                 "--seed", "5", "-o", str(tel2)]) == 0
    capsys.readouterr()
    code, stdout, err = run_cli(["redesign", tel2, "--previous", new, "-o", out,
                                 "--margin", "0.5"], capsys)
    assert code == 0
    one_line(stdout)
    assert stdout.startswith(f"kept {new}: refused: held-out score") and "not written" in stdout
    assert not out.exists() and err == ""
    assert not [p for p in os.listdir(folder) if p.startswith(".kept")]


@pytest.mark.parametrize("argv, name", [
    (["--margin", "1"], "--margin"),
    (["--og-range", "2:1"], "--og-range"),
    (["-o", "{folder}/x.txt"], "-o/--output"),
    (["-o", "{tel}"], "the telemetry"),
    (["-o", "{prev}"], "--previous"),
    (["--noise-var", "-1"], "--noise-var"),
])
def test_redesign_refuses_bad_options_before_work(files, capsys, argv, name):
    folder, tel, prev, _ = files
    argv = [a.format(folder=folder, tel=tel, prev=prev) for a in argv]
    if "-o" not in argv:
        argv += ["-o", str(folder / "never.npz")]
    code, stdout, err = run_cli(["redesign", tel, "--previous", prev, *argv], capsys)
    assert code == 2 and stdout == ""
    one_line(err)
    assert name in err
    assert not (folder / "never.npz").exists()


def test_redesign_refuses_bad_input(files, capsys, tmp_path):
    folder, tel, prev, _ = files
    short = tmp_path / "short.npz"
    record = lq.Telemetry.load(tel)
    lq.Telemetry(record.measurements[:1000], record.commands[:1000], fs=500.0,
                 delay=2).save(short)
    other = tmp_path / "delay3.npz"
    lq.controllers.save(lq.integrator(0.3, fs=500.0, n_modes=2), other, delay=3)
    split = tmp_path / "split.npz"
    lq.controllers.save(lq.controllers.with_split(
        lq.integrator(0.3, fs=500.0, n_modes=2), lq.controllers.split_filter(5.0, fs=500.0)),
        split, delay=2)
    for argv, words in (([short, "--previous", prev], "at least 1024 POL samples"),
                        ([tel, "--previous", other], "must match the controller"),
                        ([tel, "--previous", split], "split controller"),
                        ([tel, "--previous", tmp_path / "none.npz"], "none.npz")):
        code, stdout, err = run_cli(["redesign", *argv, "-o", tmp_path / "n.npz"], capsys)
        assert code == 2 and stdout == "", argv
        one_line(err)
        assert words in err, err
        assert not (tmp_path / "n.npz").exists()


def test_supervise_writes_its_outputs(tmp_path, capsys):
    prefix = tmp_path / "night"
    code, stdout, err = run_cli(
        ["supervise", "--scenario", "micado:night-stationary", "--duration", "7", "--window",
         "3", "--interval", "3", "--latency", "0.5", "--quick", "--seed", "2", "-o", prefix],
        capsys)
    assert code == 0, err
    updates_csv, tel_path, figure = (tmp_path / f"night{s}" for s in
                                     ("_updates.csv", "_telemetry.fits", "_bound.png"))
    with open(updates_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    # the first update at the end of the first window (3 s), then every 3 s or on drift
    assert len(rows) >= 2 and float(rows[0]["time"]) == pytest.approx(3.0)
    assert rows[0]["trigger"] == "first" and rows[0]["accepted"] == "True"
    assert {"order_0", "order_1", "fudge_1", "og_est_0", "predicted_1", "reason"} <= set(rows[0])
    tel = lq.Telemetry.load(tel_path)
    assert tel.n_steps == 3500 and tel.fs == 500.0 and tel.delay == 2
    assert figure.stat().st_size > 10_000
    assert "update(s)" in stdout and "median" in stdout


def test_supervise_refuses_bad_options(tmp_path, capsys):
    base = ["supervise", "--duration", "9", "-o", tmp_path / "r"]
    for argv, words in ((["--scenario", "micado:night-foo"], "--scenario"),
                        (["--scenario", "micado:night", "--window", "1"], "design minimum"),
                        (["--scenario", "micado:night", "--interval", "0"], "--interval"),
                        (["--scenario", "micado:night", "--window", "20"], "at most"),
                        (["--scenario", "micado:night", "--window", "3", "--latency", "-1"],
                         "--latency"),
                        # og reaches 2 at 90 s: the loop og g z^-2 / (1 - z^-1) is stable
                        # for og g < 1 (delay 2), so g < 0.5
                        (["--scenario", "micado:night-og-drift", "--duration", "100",
                          "--window", "3", "--gain", "0.6"], "stable for --gain in (0, 0.5)")):
        code, stdout, err = run_cli([*base, *argv], capsys)
        assert code == 2 and stdout == ""
        one_line(err)
        assert words in err, err
    code, _, err = run_cli(["supervise", "--scenario", "micado:night", "-o", tmp_path], capsys)
    assert code == 2 and "give a prefix" in err
    assert os.listdir(tmp_path) == []


def test_simulate_on_a_night(tmp_path, capsys):
    # og-drift: the true og is the night's (1 before 30 s) times --og; the loop equation
    # y_k = og (d_{k-1} - u_{k-2}) + w_k (delay 2) holds with og 1.5 up to the noise
    path = tmp_path / "n.npz"
    code, stdout, _ = run_cli(["simulate", "integrator:0.3", "--scenario",
                               "micado:night-og-drift", "--duration", "4", "--og", "1.5",
                               "--seed", "7", "-o", path], capsys)
    assert code == 0 and "x the night's" in stdout
    tel = lq.Telemetry.load(path)
    sc_seed, _ = (np.random.default_rng(s) for s in np.random.SeedSequence(7).spawn(2))
    night = lq.scenarios.micado_night("og-drift", duration=4.0, seed=sc_seed)
    y, u, d = tel.measurements, tel.commands, night.d
    w = y[2:] - 1.5 * (d[1:-1] - u[:-2])
    # the residual of the equation is the WFS noise: its variance is the night's noise_var
    # (8000 samples: a relative scatter of 2 sqrt(2 / 8000) = 3 % at two sigma)
    np.testing.assert_allclose(w.var(axis=0), night.noise_var, rtol=0.06)


def test_demo_night_is_near_the_frozen_bound(tmp_path):
    # a 40 s default night (one 10 s block from 30 s, settled: the only earlier event is at
    # 0 s), updates every 10 s on 5 s windows: the supervised residual is within the
    # issue's 1.3 of the frozen-time bound on a settled block (measured 1.0 to 1.06 on the
    # 120 s night), and far below the integrator's at its best fixed gain (the lines' ratio
    # is 20 or more for an integrator)
    res = demo.run_night(duration=40.0, seed=2, interval=10.0, window=5.0, latency=0.5)
    assert res.starts.tolist() == [30.0] and res.after.tolist() == [True]
    sup, integ = res.ratios["supervised"], res.ratios["integrator"]
    assert np.all(sup < 1.3) and np.all(sup > 0.8)
    assert np.all(integ > 5 * sup)
    assert res.updates["accepted"][0] and res.updates["time"][0] == pytest.approx(5.0)
    text = demo.night_table(res)
    assert "supervised" in text and "LQG designed once" in text and "integrator" in text
    out = tmp_path / "night.png"
    lq.report.save_figure(demo.results_figure([], night=res), out)
    assert out.stat().st_size > 10_000


@pytest.mark.parametrize("argv, words", [
    (["--cases", "atm,foo"], "--cases"),
    (["--cases", "none", "--night", "none"], "nothing to show"),
    (["--jobs", "0"], "--jobs"),
    (["--interval", "0"], "--interval"),
])
def test_demo_refuses_bad_options(tmp_path, capsys, argv, words):
    code, stdout, err = run_cli(["demo", *argv, "--output", tmp_path / "d.png"], capsys)
    assert code == 2 and stdout == ""
    one_line(err)
    assert words in err and not (tmp_path / "d.png").exists()


def test_the_state_is_covered_by_the_file_checks(files, tmp_path):
    # S0 rides in the controller file (FITS HDU or NPZ array) under its integrity checks:
    # a file whose S0 was changed is refused by controllers.load like any damaged file
    from astropy.io import fits

    _, tel, _, new = files
    cf = load(new)
    with np.load(new) as z:
        s0 = z["S0"]
        arrays = {k: z[k] for k in z.files}
    assert cf.header["STATE"] is True and np.array_equal(cf.state, s0)
    # the same controller in FITS (the RTC form of the file's controller has NMODES more
    # states than the file's: its own state, from the same dump)
    s1 = lq.controllers.transfer_state(cf.controller, lq.Telemetry.load(tel), rtc=True)
    path = tmp_path / "c.fits"
    lq.controllers.save(cf.controller, path, delay=2, state=s1, cards={"GUARD": "test"})
    assert np.array_equal(fits.getdata(path, "S0"), s1) and load(path).header["GUARD"] == "test"
    with fits.open(path) as hdul:
        hdul["S0"].data[0] += 1.0
        hdul.writeto(tmp_path / "changed.fits", output_verify="ignore")
    with pytest.raises(lq.errors.DataFileError):
        load(tmp_path / "changed.fits")
    arrays["S0"] = s0 + 1.0
    np.savez(tmp_path / "changed.npz", **arrays)
    with pytest.raises(lq.errors.DataFileError):
        load(tmp_path / "changed.npz")
