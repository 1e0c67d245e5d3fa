"""The command line: simulate -> design -> analyze round trip, every command, exit codes, bad
files, interruptions."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.cli import main
from lqgdesign.controllers import load

CASE = "atm+windshake+vibrations"
DURATION = 16.0          # 8000 frames: enough for design() (1024 at least), quick to run


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """An integrator run saved as telemetry, and the controller and report designed from it."""
    folder = tmp_path_factory.mktemp("cli")
    tel, ctrl, rep = folder / "int.fits", folder / "ctrl.fits", folder / "report.html"
    assert main(["simulate", "integrator:0.3", "--scenario", f"micado:{CASE}", "--duration",
                 str(DURATION), "--seed", "4", "-o", str(tel)]) == 0
    assert main(["design", str(tel), "-o", str(ctrl), "--report", str(rep), "--quick",
                 "--jobs", "1", "--quiet"]) == 0
    return folder, tel, ctrl, rep


def test_round_trip_matches_design_from_python(files):
    _, tel, ctrl, _ = files
    cf = load(ctrl)
    assert cf.n_modes == 2 and cf.delay == 2 and cf.fs == 500.0 and not cf.split
    # design() from Python on the same telemetry, axis by axis, the same (quick) search
    record = lq.Telemetry.load(tel)
    sc = lq.scenarios.micado(CASE, duration=DURATION, seed=0)       # the exact PSD only
    psd, loop, nv = sc.total_psd(), sc.loop, sc.noise_var
    cli = lq.residual_variance(cf.controller, psd, loop, nv)
    for axis in range(2):
        des = lq.design(record.pol()[:, axis], fs=500.0, delay=2, fine=False)
        python = lq.residual_variance(des.controller, psd.mode(axis), loop, nv[axis])[0]
        assert cli[axis] == pytest.approx(python, rel=0.05)
    # and far better than the integrator that recorded the telemetry
    integ = lq.residual_variance(lq.integrator(0.3, fs=500.0, n_modes=2), psd, loop, nv)
    assert np.all(cli < 0.1 * integ)


def test_report_is_complete(files):
    _, _, _, rep = files
    page = rep.read_text()
    for title in ("Inputs and provenance", "POL spectrum and identified model",
                  "Search of order and fudge factor", "Rejection and noise transfer functions",
                  "Open-loop and residual PSDs", "Stability margins",
                  "Robustness to optical-gain mismatch", "Closed-loop trace",
                  "Residual against the bound", "Warnings"):
        assert title in page, title
    # six figures inline; nothing fetched (namespace URIs in the SVGs are names, not links)
    assert page.count("<svg") == 6
    for fetch in ('src="http', "src='http", 'href="http', "url(http", "@import", "<script"):
        assert fetch not in page, fetch


def test_analyze_and_simulate_the_controller(files, capsys):
    folder, tel, ctrl, _ = files
    assert main(["analyze", str(ctrl)]) == 0
    out = capsys.readouterr().out
    assert "og high" in out and "LQG" in out
    rep = folder / "analysis.html"
    assert main(["analyze", str(ctrl), "--telemetry", str(tel), "--og-range", "0.5:2",
                 "--report", str(rep)]) == 0
    out = capsys.readouterr().out
    assert "replayed rms" in out and "og sweep" in out and rep.exists()
    run = folder / "lqg.npz"
    assert main(["simulate", str(ctrl), "--scenario", f"micado:{CASE}", "--duration", "8",
                 "--og", "0.8", "-o", str(run)]) == 0
    assert lq.Telemetry.load(run).n_steps == 4000


def test_split_design_and_plain_array_input(files, tmp_path, capsys):
    _, tel, _, _ = files
    record = lq.Telemetry.load(tel)
    data = np.hstack([record.measurements, record.commands])
    np.save(tmp_path / "t.npy", data)
    np.savetxt(tmp_path / "t.csv", data[:3000], delimiter=",", header="y0,y1,u0,u1")
    out = tmp_path / "split.npz"
    assert main(["design", str(tmp_path / "t.npy"), "--fs", "500", "--delay", "2", "-o",
                 str(out), "--split", "10", "--modes", "1", "--quick", "--jobs", "1"]) == 0
    text = capsys.readouterr().out
    assert "integrator" in text and "split at 10 Hz" in text
    cf = load(out)
    assert cf.split and cf.header["KIND1"] == "integrator" and cf.header["KIND2"] == "LQG"
    assert main(["simulate", str(out), "--scenario", f"micado:{CASE}", "--duration", "4",
                 "-o", str(tmp_path / "run.fits")]) == 0
    # a plain file without --fs / --delay is refused, naming the options
    assert main(["design", str(tmp_path / "t.csv"), "-o", str(tmp_path / "c.fits")]) == 2
    assert "--fs and --delay" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["design"], "required"),
    (["design", "missing.fits", "-o", "c.fits"], "no such file"),
    (["design", "{bad}", "-o", "c.txt"], "must end in"),
    (["design", "{tel}", "-o", "c.fits", "--og-range", "3:1"], "og-range"),
    (["design", "{tel}", "-o", "c.fits", "--og-range", "a:b"], "og-range"),
    (["design", "{tel}", "-o", "c.fits", "--og-range", "1e-300:2"], "0.001 <= LO < HI <= 1000"),
    (["design", "{tel}", "-o", "c.fits", "--og-range", "0.5:1e9"], "0.001 <= LO < HI <= 1000"),
    (["design", "{tel}", "-o", "c.fits", "--modes", "5", "--quiet"], "--modes"),
    (["design", "{bad}", "-o", "c.fits"], "not a readable FITS"),
    (["design", "{tel}", "-o", "nowhere/c.fits"], "does not exist"),
    (["analyze", "{bad}"], "not a readable FITS"),
    (["analyze", "{tel}"], "LQGFMT"),
    (["simulate", "integrator:x", "--scenario", "micado:atm", "-o", "r.fits"], "integrator"),
    (["simulate", "integrator:0.3", "--scenario", "keck:atm", "-o", "r.fits"], "scenario"),
    (["simulate", "integrator:0.3", "--scenario", "micado:atm", "--duration", "-1", "-o",
      "r.fits"], "duration"),
    (["simulate", "integrator:0.3", "--scenario", "micado:atm", "--seed", "-1", "-o",
      "r.fits"], "--seed"),
    (["simulate", "integrator:0.3:1:2", "--scenario", "micado:atm", "-o", "r.fits"],
     "integrator"),
    (["study", "no_such_study"], "not one of"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_input_exits_2_with_one_line(files, tmp_path, capsys, argv, message):
    _, tel, _, _ = files
    bad = tmp_path / "bad.fits"
    bad.write_bytes(b"SIMPLE  =                    T" + b"\0" * 100)
    argv = [a.format(tel=tel, bad=bad) for a in argv]
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert main(argv) == 2
    finally:
        os.chdir(cwd)
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.fits"]     # nothing written


def test_internal_error_and_interruption_exit_1_and_leave_no_file(files, tmp_path,
                                                                  monkeypatch, capsys):
    _, tel, _, _ = files
    from lqgdesign import _files

    def boom(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(lq.tune, "design_hybrid", boom)
    assert main(["design", str(tel), "-o", str(tmp_path / "c.fits"), "--quiet"]) == 1
    assert "internal error: RuntimeError: boom" in capsys.readouterr().err
    monkeypatch.undo()
    # Ctrl-C in the middle of writing the telemetry file
    real = _files.os.replace

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(_files.os, "replace", interrupted)
    assert main(["simulate", "integrator:0.3", "--scenario", "micado:atm", "--duration", "2",
                 "-o", str(tmp_path / "r.fits")]) == 1
    assert "interrupted" in capsys.readouterr().err
    monkeypatch.setattr(_files.os, "replace", real)
    assert list(tmp_path.iterdir()) == []


def test_study_command_runs_a_study(tmp_path, capsys):
    assert main(["study", "micado_psd", "--quick", "--output", str(tmp_path)]) == 0
    assert (tmp_path / "micado_psd.png").exists()


def test_installed_entry_point(tmp_path):
    exe = shutil.which("lqgdesign")
    cmd = [exe] if exe else [sys.executable, "-m", "lqgdesign.cli"]
    ok = subprocess.run(cmd + ["--help"], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and "design" in ok.stdout and "analyze" in ok.stdout
    bad = subprocess.run(cmd + ["analyze", str(tmp_path / "none.fits")], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "no such file" in bad.stderr
