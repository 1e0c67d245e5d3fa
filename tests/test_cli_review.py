"""Issue 16, the command line and the report: one test per reproduction of items 1, 2, 3, 13,
14, 15, 16, 17 (simulate of an unstable integrator) and 18 (--noise-var)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign import cli
from lqgdesign.cli import main
from lqgdesign.controllers import load
from lqgdesign.identify import noise_variance
from lqgdesign.report._numbers import ratio_text, rms_text

FS = 500.0
N_STEPS = 2048           # design() needs 1024 POL samples and more; short keeps the tests quick
REPORT_SECTIONS = ("Inputs and provenance", "POL spectrum and identified model",
                   "Search of order and fudge factor", "Rejection and noise transfer functions",
                   "Open-loop and residual PSDs", "Stability margins",
                   "Robustness to optical-gain mismatch", "Closed-loop trace",
                   "Residual against the bound", "Warnings")


def record(n_modes, *, noise_var, seed):
    """Integrator-loop telemetry of ``n_modes`` modes (1-D arrays for one mode), each a slow
    AR(1) drift plus a 20 + 13 i Hz line. The drift's high-frequency tail (innovation 1e-3,
    pole 0.99: at most 7e-6 mas^2/Hz above fs/8) stays far under the noise floors used here
    (2 noise_var / fs >= 2e-4), so the record's white floor is its noise."""
    models = [lq.DisturbanceModel.ar([0.99], 1e-3, fs=FS)
              + lq.DisturbanceModel.vibration(20.0 + 13.0 * i, 0.02, 1.0, fs=FS)
              for i in range(n_modes)]
    dist = models[0] if n_modes == 1 else lq.DisturbanceModel.stack(models)
    d = dist.simulate(N_STEPS, seed=seed)
    d = d[:, 0] if n_modes == 1 else d
    loop = lq.Loop(FS, 2)
    run = lq.simulate(lq.integrator(0.3, fs=FS, n_modes=n_modes), d, loop, noise_var,
                      seed=seed + 100)
    tel = lq.Telemetry.from_simulation(run, loop)
    assert tel.measurements.ndim == (1 if n_modes == 1 else 2)
    return tel


def run_cli(argv, capsys, cwd=None):
    """main(argv) in ``cwd``: (exit code, stdout, stderr)."""
    old = os.getcwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        code = main([str(a) for a in argv])
    finally:
        os.chdir(old)
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line(err):
    """The error is exactly one line on stderr, and no traceback or third-party warning."""
    assert err.count("\n") == 1 and err.endswith("\n"), repr(err)
    assert "Traceback" not in err and "Warning" not in err, err
    return err.strip()


def numbers(text):
    """Every number printed in ``text`` (NaN and inf included, to be refused)."""
    return [float(x) for x in re.findall(r"(?<![\w.])-?(?:\d+\.?\d*(?:e[-+]?\d+)?|nan|inf)"
                                         r"(?![\w.])", text, flags=re.I)]


def no_progress(err):
    """The design's progress bar never appeared: the refusal came before the work."""
    return re.search(r"(^|\r)design:", err, flags=re.M) is None


def page_text(path):
    """The report's text without its inline figures."""
    return re.sub(r"<svg.*?</svg>", "", path.read_text(), flags=re.S)


@pytest.fixture(scope="module")
def designs(tmp_path_factory):
    """1, 2 and 5 modes: telemetry (noise 0.05), and a controller and report from ``design``
    (one LQG mode each, the others integrators: quick; every mode appears in the report).
    AR identification: on 2048 frames the subspace search refits unstable candidates under a
    stability constraint (about 9 s a mode, against 0.3 to 1.5 s); the subspace route through
    the command line is tested by tests/test_cli_commands.py."""
    folder = tmp_path_factory.mktemp("review")
    out = {}
    for n_modes, lqg in ((1, None), (2, ["1"]), (5, ["2"])):
        tel = record(n_modes, noise_var=0.05, seed=n_modes)
        paths = {k: folder / f"{k}{n_modes}.{ext}" for k, ext in
                 (("tel", "fits"), ("ctrl", "fits"), ("report", "html"))}
        tel.save(paths["tel"])
        argv = ["design", paths["tel"], "-o", paths["ctrl"], "--report", paths["report"],
                "--quick", "--method", "ar", "--jobs", "1"] + (["--modes", *lqg] if lqg else [])
        code = main([str(a) for a in argv])
        assert code == 0
        out[n_modes] = tel, paths
    return folder, out


# ------------------------------------------------------------------ item 1: 1 to N modes
@pytest.mark.parametrize("n_modes", [1, 2, 5])
def test_design_report_and_analyze_for_1_2_and_5_modes(designs, n_modes, capsys):
    folder, made = designs
    tel, paths = made[n_modes]
    capsys.readouterr()
    cf = load(paths["ctrl"])
    assert cf.n_modes == n_modes and cf.fs == FS and cf.delay == 2
    text = page_text(paths["report"])
    for title in REPORT_SECTIONS:
        assert title in text, title
    assert not re.search(r"\bnan\b", text, flags=re.I)
    # each per-mode figure has a panel per mode (up to REPORT_MODES), titled "mode i"
    page = paths["report"].read_text()
    assert page.count("<svg") == 6
    for i in range(min(n_modes, lq.report.REPORT_MODES)):
        assert f"mode {i}" in page
    # analyze on the record it was designed on: margins, replay, bound, sweep; a report
    rep = folder / f"analysis{n_modes}.html"
    code, out, err = run_cli(["analyze", paths["ctrl"], "--telemetry", paths["tel"],
                              "--report", rep], capsys)
    assert code == 0, err
    table = out.split("against")[1]
    rows = [line.split() for line in table.splitlines()[2:2 + n_modes]]
    assert [int(r[0]) for r in rows] == list(range(n_modes))
    for r in rows:
        replayed, bound, ratio = (float(x) for x in r[1:4])
        # rms printed with 4 digits (5e-4 relative each), the ratio with 3 decimals
        assert replayed > 0 and bound > 0 and ratio == pytest.approx(
            (replayed / bound) ** 2, rel=3e-3, abs=1e-3)
    assert all(np.isfinite(x) and x >= 0 for x in numbers(table))
    assert rep.exists() and not re.search(r"\bnan\b", page_text(rep), flags=re.I)


def test_one_mode_report_from_python_with_split(designs):
    """The report of a split one-mode controller: strokes section, 1-D telemetry."""
    _, made = designs
    tel, paths = made[1]
    cf = load(paths["ctrl"])
    ctrl = lq.controllers.with_split(cf.controller, lq.controllers.split_filter(10.0, fs=FS))
    page = lq.report.controller_report(ctrl, loop=lq.Loop(FS, 2), telemetry=tel)
    assert "Split actuators: strokes" in page and page.count("<svg") == 6


# ------------------------------------------------------------------ item 2: output == input
def test_output_equal_to_an_input_or_another_output_is_refused(designs, tmp_path, capsys):
    _, made = designs
    src_tel, src_ctrl = made[2][1]["tel"], made[2][1]["ctrl"]
    same = tmp_path / "same.fits"
    shutil.copy(src_tel, same)
    before = same.read_bytes()
    for spelling in ("same.fits", "./same.fits", str(same)):
        t0 = time.perf_counter()
        code, _, err = run_cli(["design", "same.fits", "-o", spelling, "--quick"], capsys,
                               cwd=tmp_path)
        assert code == 2 and "-o/--output" in one_line(err) and "destroy the input" in err
        assert no_progress(err)                      # refused before the design started
        print(f"design -o same: {time.perf_counter() - t0:.2f} s")
    assert same.read_bytes() == before
    # simulate with the controller as its output
    ctrl = tmp_path / "ctrl.fits"
    shutil.copy(src_ctrl, ctrl)
    before = ctrl.read_bytes()
    code, _, err = run_cli(["simulate", ctrl, "--scenario", "micado:atm", "--duration", "2",
                            "-o", ctrl], capsys)
    assert code == 2 and "destroy the input" in one_line(err)
    assert ctrl.read_bytes() == before
    # the report and the controller output are one file (a symbolic or a hard link)
    for link in (os.symlink, os.link):
        target, rep = tmp_path / f"c_{link.__name__}.fits", tmp_path / f"r_{link.__name__}.html"
        target.write_bytes(b"old")
        link(target, rep)
        code, _, err = run_cli(["design", same, "-o", target, "--report", rep, "--quick"],
                               capsys)
        assert code == 2 and "--report" in one_line(err) and "-o/--output" in err
        assert target.read_bytes() == b"old"
    # analyze: a report onto the controller it analyses
    rep = tmp_path / "onto_ctrl.html"
    os.symlink(ctrl, rep)
    code, _, err = run_cli(["analyze", ctrl, "--report", rep], capsys)
    assert code == 2 and "destroy the input" in one_line(err)
    assert ctrl.read_bytes() == before


# ------------------------------------------------------------------ items 14 and 15
def _listing(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("argv, option", [
    (["--report", "adir.html"], "--report"),                     # the report is a folder
    (["--split", "0"], "--split"),
    (["--split", "-5"], "--split"),
    (["--split", "250"], "--split"),
    (["--modes", "5"], "--modes"),
    (["--modes", "0", "0"], "--modes"),
    (["--jobs", "0"], "--jobs"),
    (["--noise-var", "x"], "--noise-var"),
    (["--noise-var", "0.05,0.05,0.05"], "--noise-var"),
    (["--noise-var", "-1"], "--noise-var"),
])
def test_bad_options_are_refused_before_the_design_and_write_nothing(designs, tmp_path,
                                                                     capsys, argv, option):
    _, made = designs
    shutil.copy(made[2][1]["tel"], tmp_path / "two.fits")
    (tmp_path / "adir.html").mkdir()
    before = _listing(tmp_path)
    t0 = time.perf_counter()
    code, out, err = run_cli(["design", "two.fits", "-o", "out.fits", "--quick", *argv],
                             capsys, cwd=tmp_path)
    seconds = time.perf_counter() - t0
    assert code == 2 and one_line(err).startswith(f"lqgdesign: error: {option}"), err
    assert no_progress(err) and out == ""            # the design never started
    assert _listing(tmp_path) == before              # no out.fits, no temporary file
    print(f"{' '.join(argv)}: refused in {seconds:.2f} s")


@pytest.mark.parametrize("where", ["folder", "read-only"])
def test_output_into_a_folder_or_a_read_only_folder(designs, tmp_path, capsys, where):
    _, made = designs
    shutil.copy(made[2][1]["tel"], tmp_path / "two.fits")
    if where == "folder":
        (tmp_path / "c.fits").mkdir()
        output = "c.fits"
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        output = "ro/c.fits"
        if os.geteuid() == 0:                         # root ignores the mode: make it immutable
            if shutil.which("chattr") is None or subprocess.run(
                    ["chattr", "+i", str(ro)], capture_output=True).returncode != 0:
                pytest.skip("running as root without chattr +i: no folder is read-only")
        else:
            ro.chmod(0o555)
    before = _listing(tmp_path)
    try:
        code, _, err = run_cli(["design", "two.fits", "-o", output, "--quick"], capsys,
                               cwd=tmp_path)
    finally:
        if where == "read-only":
            subprocess.run(["chattr", "-i", str(tmp_path / "ro")], capture_output=True)
            (tmp_path / "ro").chmod(0o755)
    assert code == 2 and one_line(err).startswith("lqgdesign: error: -o/--output"), err
    assert ("is a folder" if where == "folder" else "cannot write in folder") in err
    assert no_progress(err) and _listing(tmp_path) == before
    if where == "read-only":
        assert list((tmp_path / "ro").iterdir()) == []


def test_outputs_are_written_all_or_none(tmp_path):
    """_Outputs.commit: when the second move fails, the first target gets its old content
    back and no temporary file is left (the real file system, no mock)."""
    first, second = tmp_path / "a.fits", tmp_path / "b.html"
    first.write_bytes(b"old")
    with cli._Outputs([]) as out:
        out.add(first, "-o", (".fits",))
        out.add(second, "--report", (".html",))
        out.stage(first, lambda p: open(p, "wb").write(b"new"))
        out.stage(second, lambda p: open(p, "wb").write(b"page"))
        second.mkdir()                    # appears after the checks: the move onto it fails
        (second / "x").write_bytes(b"")
        with pytest.raises(lq.LqgDesignError, match="cannot write"):
            out.commit()
    assert first.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.fits", "b.html"]


# ------------------------------------------------------------------ item 13
def test_study_output_that_is_a_file_is_refused(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("keep")
    code, _, err = run_cli(["study", "micado_psd", "--quick", "--output", afile], capsys)
    assert code == 2 and "--output" in one_line(err) and "is a file" in err
    assert afile.read_text() == "keep" and _listing(tmp_path) == ["afile"]


def test_demo_output_checked_before_the_run(tmp_path, capsys):
    (tmp_path / "fig.png").mkdir()
    for argv, option in ((["--output", "fig.png"], "--output"),
                         (["--output", "fig.txt"], "--output"),
                         (["--duration", "-1"], "--duration")):
        code, out, err = run_cli(["demo", *argv], capsys, cwd=tmp_path)
        assert code == 2 and one_line(err).startswith(f"lqgdesign: error: {option}"), err
        assert out == ""                                 # no progress line: nothing ran
    assert _listing(tmp_path) == ["fig.png"]


# ------------------------------------------------------------------ item 16: one line
def test_bad_files_give_one_line(designs, tmp_path, capsys):
    _, made = designs
    data = made[2][1]["tel"].read_bytes()
    (tmp_path / "trunc.fits").write_bytes(data[:10000])
    damaged = bytearray(data)
    damaged[-200] ^= 0x10                                # one bit of the last data block
    (tmp_path / "badsum.fits").write_bytes(bytes(damaged))
    (tmp_path / "empty.csv").write_text("")
    for argv in (["design", "trunc.fits", "-o", "c.fits"],
                 ["design", "badsum.fits", "-o", "c.fits"],
                 ["design", "empty.csv", "--fs", "500", "--delay", "2", "-o", "c.fits"],
                 ["analyze", "badsum.fits"]):
        with warnings.catch_warnings():
            warnings.simplefilter("always")              # a warning would reach stderr
            code, _, err = run_cli(argv, capsys, cwd=tmp_path)
        assert code == 2, (argv, err)
        one_line(err)
    assert "c.fits" not in _listing(tmp_path)


def test_toolbox_warnings_one_line_third_party_silent(capsys):
    with cli._terminal_warnings():
        warnings.warn("a toolbox\nwarning\n", lq.errors.LqgDesignWarning, stacklevel=1)
        warnings.warn("overflow encountered", RuntimeWarning, stacklevel=1)
        np.log(np.zeros(1))                              # numpy's own RuntimeWarning
    err = capsys.readouterr().err
    assert err == "lqgdesign: warning: a toolbox warning\n"
    cli._say("checksum failed\n  in HDU 1\n")
    assert capsys.readouterr().err == "lqgdesign: checksum failed in HDU 1\n"


# ------------------------------------------------------------------ items 16 and 17: simulate
def test_unstable_integrator_is_refused_before_simulating(tmp_path, capsys):
    # delay 2, leak 1: the integrator's loop is stable for 0 < og g < 1 (design note)
    for argv, stable in ((["integrator:5"], "(0, 1)"),
                         (["integrator:0.5", "--og", "2.5"], "(0, 0.4)")):
        code, _, err = run_cli(["simulate", *argv, "--scenario", "micado:atm", "--duration",
                                "2", "-o", tmp_path / "r.fits"], capsys)
        assert code == 2 and "unstable at gain" in one_line(err) and stable in err, err
        assert "NaN" not in err
    assert _listing(tmp_path) == []


def test_unstable_simulate_on_the_terminal_is_one_line(tmp_path):
    exe = shutil.which("lqgdesign")
    cmd = [exe] if exe else [sys.executable, "-m", "lqgdesign.cli"]
    res = subprocess.run(cmd + ["simulate", "integrator:5", "--scenario", "micado:atm",
                                "--duration", "2", "-o", str(tmp_path / "r.fits")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert "unstable at gain 5" in res.stderr and not (tmp_path / "r.fits").exists()


# ------------------------------------------------------------------ item 3: another record
def test_analyze_against_another_record_uses_that_records_noise(designs, tmp_path, capsys):
    # designed on a record with noise 2.0; analysed on one of noise 0.05 (40 x lower)
    noisy, quiet = tmp_path / "noisy.fits", tmp_path / "quiet.fits"
    record(1, noise_var=2.0, seed=11).save(noisy)
    record(1, noise_var=0.05, seed=12).save(quiet)
    ctrl = tmp_path / "c.fits"
    code, _, err = run_cli(["design", noisy, "-o", ctrl, "--quick", "--method", "ar",
                            "--jobs", "1", "--quiet"], capsys)
    assert code == 0, err
    assert load(ctrl).header["NOISE1"] > 1.0
    code, out, err = run_cli(["analyze", ctrl, "--telemetry", quiet], capsys)
    assert code == 0, err
    nv = float(re.search(r"noise variance ([\d.e+-]+), estimated", out).group(1))
    # the quiet record's noise (the estimator's log-sd is 0.10 at 1024 frames, about 0.08 at
    # 2048: 30 % is more than 3 sd), not the design record's 40 x larger one
    assert nv == pytest.approx(0.05, rel=0.3)
    table = out.split("against")[1]
    values = numbers(table)
    assert values and all(np.isfinite(x) and x >= 0 for x in values)
    assert "n/a" not in table and "nan" not in out.lower()


def test_figures_never_print_nan_or_negative():
    assert rms_text(4.0) == "2" and ratio_text(2.0, 4.0) == "0.500"
    assert rms_text(-0.3) == rms_text(np.nan) == ratio_text(-1.0, 2.0) == "n/a"
    assert ratio_text(1.0, np.nan) == ratio_text(1.0, 0.0) == "n/a"
    assert rms_text(np.inf) == ratio_text(np.inf, 1.0) == "unstable"


# ------------------------------------------------------------------ item 18: --noise-var
def test_noise_var_precedence_provenance_and_refusal(designs, tmp_path, capsys):
    folder, made = designs
    tel, paths = made[1]
    pol = tel.pol()
    floor = float(noise_variance(pol - pol.mean(), fs=FS)[0])
    # the fixture's design estimated the noise: the file and the report say so
    assert load(paths["ctrl"]).header["NOISE1"] == pytest.approx(floor, rel=1e-9)
    assert load(paths["ctrl"]).header["NOISESRC"] == "estimated"
    assert "estimated from the record" in page_text(paths["report"])
    # given: the design uses it, the file records it, the report and the summary say so
    ctrl, rep = tmp_path / "given.fits", tmp_path / "given.html"
    code, out, err = run_cli(["design", paths["tel"], "-o", ctrl, "--report", rep,
                              "--noise-var", "0.04", "--quick", "--method", "ar", "--jobs",
                              "1"], capsys)
    assert code == 0, err
    assert "noise variance given with --noise-var" in out
    assert load(ctrl).header["NOISE1"] == 0.04
    assert load(ctrl).header["NOISESRC"] == "given"
    assert re.search(r"0\.04 \(given with --noise-var\)", page_text(rep))
    # analyze: --noise-var first, then the record's estimate; the file's NOISEi only when no
    # record is given
    code, out, _ = run_cli(["analyze", ctrl, "--telemetry", paths["tel"], "--noise-var",
                            "0.06"], capsys)
    assert code == 0 and "noise variance 0.06, given with --noise-var" in out
    code, out, _ = run_cli(["analyze", ctrl, "--telemetry", paths["tel"]], capsys)
    assert code == 0 and f"noise variance {floor:.3g}, estimated" in out
    code, out, _ = run_cli(["analyze", ctrl], capsys)
    assert code == 0 and "noise variance the design assumed" in out and "0.04" in out
    code, _, err = run_cli(["analyze", ctrl, "--noise-var", "0.06"], capsys)
    assert code == 2 and "--noise-var needs --telemetry" in one_line(err)
    # a variance the record cannot hold (the POL's white floor is about 0.05): refused
    # before the design, naming --noise-var, for design and analyze
    for argv in (["design", paths["tel"], "-o", tmp_path / "x.fits", "--quick"],
                 ["analyze", ctrl, "--telemetry", paths["tel"]]):
        code, out, err = run_cli(argv + ["--noise-var", str(10 * floor)], capsys)
        assert code == 2 and one_line(err).startswith("lqgdesign: error: --noise-var"), err
        assert "can hold" in err and no_progress(err)
    assert not (tmp_path / "x.fits").exists()


# ------------------------------------------------------------------ item 5 through the CLI
def test_a_glitch_is_repaired_once_for_the_design_the_report_and_analyze(tmp_path, capsys):
    # one bad frame in the measurements: design warns once (one line), the report says the
    # figures are of the repaired record, and analyze against the spiked record gives what
    # it gives against the clean one (the same repaired POL, to rounding)
    tel = record(1, noise_var=0.05, seed=11)
    y = np.array(tel.measurements)
    y[1000] = 1e6
    spiked = lq.Telemetry(y, tel.commands, fs=FS, delay=2)
    tel.save(tmp_path / "clean.fits")
    spiked.save(tmp_path / "spiked.fits")
    code, _, err = run_cli(["design", tmp_path / "spiked.fits", "-o", tmp_path / "c.fits",
                            "--report", tmp_path / "r.html", "--quick", "--method", "ar",
                            "--jobs", "1", "--quiet"], capsys)
    assert code == 0, err
    [line] = err.strip().splitlines()
    assert line.startswith("lqgdesign: warning: telemetry POL: 1 outlying sample") \
        and "frame 1000" in line
    assert "repaired as glitches before the design" in page_text(tmp_path / "r.html")
    printed = {}
    for name in ("clean", "spiked"):
        code, out, err = run_cli(["analyze", tmp_path / "c.fits", "--telemetry",
                                  tmp_path / f"{name}.fits"], capsys)
        assert code == 0, err
        row = next(x for x in out.splitlines() if x.strip().startswith("0 ")
                   and len(x.split()) == 4)
        printed[name] = [float(x) for x in row.split()[1:]]
    # the repaired sample is the AR interpolation, not the clean value: the replayed rms
    # and the bound of the two records agree to a few percent (one sample of 2048)
    np.testing.assert_allclose(printed["spiked"], printed["clean"], rtol=0.03)


@pytest.mark.parametrize("argv, option", [
    (["simulate", "integrator:0.4", "--scenario", "micado:atm", "-o", "s.fits",
      "--duration", "1e9"], "--duration"),
    (["simulate", "integrator:0.4", "--scenario", "micado:atm", "-o", "s.fits",
      "--duration", "0.001"], "--duration"),
    (["simulate", "integrator:0.4", "--scenario", "micado:atm", "-o", "s.fits",
      "--magnitude", "40"], "--magnitude"),
    (["demo", "--duration", "1e9", "--output", "d.png"], "--duration"),
    (["demo", "--magnitude", "nan", "--output", "d.png"], "--magnitude"),
])
def test_scenario_options_are_refused_in_their_names_before_the_work(argv, option, tmp_path,
                                                                     capsys):
    # a huge --duration asked numpy for 4 TiB (internal error, exit 1); a short one or a
    # magnitude out of range was refused in the scenario's names (duration, magnitude)
    code, _, err = run_cli(argv, capsys, cwd=tmp_path)
    assert code == 2
    assert one_line(err).startswith(f"lqgdesign: error: {option} must be in")
    assert list(tmp_path.iterdir()) == []


def test_a_scenario_longer_than_memory_allows_is_refused():
    with pytest.raises(lq.LqgDesignError, match="duration must be at most 20000 s"):
        lq.scenarios.micado("atm", duration=1e9)


@pytest.mark.parametrize("rows", [10, 200])
def test_a_short_record_is_refused_with_the_designs_minimum(rows, tmp_path, capsys):
    # 10 rows were refused by the glitch check's minimum (64), 200 by the design's (1024):
    # one minimum, the design's, whatever the length
    np.savetxt(tmp_path / "few.csv", np.random.default_rng(0).standard_normal((rows, 2)),
               delimiter=",")
    code, _, err = run_cli(["design", tmp_path / "few.csv", "--fs", "500", "--delay", "2",
                            "-o", tmp_path / "c.fits"], capsys)
    assert code == 2
    assert f"at least {lq.tune.DESIGN_MIN_STEPS} POL samples" in one_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["few.csv"]
