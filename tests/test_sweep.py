"""Sweeps: reproducible per point on every scheduler, resumable output that carries the
sweep's identity, clear errors."""

import json
import os
import re
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import lqgdesign as lq

# this module is not installed: sweep ships its functions to the local cluster's workers by
# value (tests/test_cluster.py does the same on workers started in another folder)

CALLS = []
STOP = []                 # a (gain, freq) at which _point interrupts its sweep, as Ctrl-C


def _point(gain, freq, rng):
    """A small design-like computation with a random part: an integrator's exact residual on
    a vibration of random amplitude, plus a random draw."""
    if STOP and (gain, freq) == STOP[0]:
        raise KeyboardInterrupt
    CALLS.append((gain, freq))
    loop = lq.Loop(500.0)
    model = lq.DisturbanceModel.vibration(freq, 0.05, rng.uniform(1.0, 3.0), fs=500.0)
    var = lq.residual_variance(lq.integrator(gain, fs=500.0), model, loop, 0.1)[0]
    return {"variance": float(var), "draw": float(rng.standard_normal())}


GRID = {"gain": [0.2, 0.4, 0.6], "freq": [5.0, 20.0]}


def test_points_and_seeds():
    out = lq.sweep(_point, GRID, scheduler="serial", seed=3, progress=False)
    assert list(out.columns) == ["point", "gain", "freq", "variance", "draw"]
    assert out["point"].tolist() == list(range(6))
    assert out[["gain", "freq"]].values.tolist() == [[g, f] for g in GRID["gain"]
                                                      for f in GRID["freq"]]
    seqs = np.random.SeedSequence(3).spawn(6)
    for i, seq in enumerate(seqs):
        rng = np.random.default_rng(seq)
        rng.uniform(1.0, 3.0)
        assert out["draw"][i] == rng.standard_normal()


def test_identical_on_every_scheduler_and_worker_count():
    serial = lq.sweep(_point, GRID, scheduler="serial", seed=1, progress=False)
    one = lq.sweep(_point, GRID, n_workers=1, seed=1, progress=False)
    two = lq.sweep(_point, GRID, n_workers=2, seed=1, progress=False)
    pd.testing.assert_frame_equal(one, two, check_exact=True)
    pd.testing.assert_frame_equal(serial, two, check_exact=True)


def _read(path):
    return pd.read_csv(path) if str(path).endswith(".csv") else pd.read_parquet(path)


def _identity(path):
    """The identity an output carries: its CSV sidecar, or its Parquet file metadata."""
    if str(path).endswith(".csv"):
        return json.loads((path.parent / (path.name + ".json")).read_text())
    return json.loads(pq.read_schema(path).metadata[b"lqgdesign.sweep"])


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_output_is_written_and_resumed(tmp_path, suffix):
    path = tmp_path / f"sweep{suffix}"
    full = lq.sweep(_point, GRID, scheduler="serial", seed=2, output=path, progress=False)
    read = _read(path)
    assert (read.pop("seed") == 2).all()
    pd.testing.assert_frame_equal(read, full, check_exact=True)
    assert _identity(path) == {"sweep": 1, "function": "_point", "grid": GRID, "seed": 2}
    # an interrupted sweep leaves the points done so far; started again, it runs the others
    path.unlink()
    STOP.append((0.4, 20.0))                           # point 3
    try:
        with pytest.raises(KeyboardInterrupt):
            lq.sweep(_point, GRID, scheduler="serial", seed=2, output=path, progress=False)
    finally:
        STOP.clear()
    assert _read(path)["point"].tolist() == [0, 1, 2]
    CALLS.clear()
    again = lq.sweep(_point, GRID, scheduler="serial", seed=2, output=path, progress=False)
    assert CALLS == [(0.4, 20.0), (0.6, 5.0), (0.6, 20.0)]          # only the missing points
    pd.testing.assert_frame_equal(again, full, check_exact=True)
    CALLS.clear()
    lq.sweep(_point, GRID, scheduler="serial", seed=2, output=path, progress=False)
    assert CALLS == []                                                # nothing left to run


def _other(gain, freq, rng):
    return 0.0


def _ok(a, b, rng):
    return float(a * b)


def _other_ab(a, rng):
    return float(a)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_another_sweeps_output_is_refused_naming_the_difference(tmp_path, suffix):
    # the call: another function on the same output returned the first one's rows
    first = tmp_path / f"s1{suffix}"
    lq.sweep(_ok, {"a": [1, 2], "b": [0.5]}, scheduler="serial", output=first, progress=False)
    with pytest.raises(lq.LqgDesignError, match=r"function '_ok' there, '_other_ab' here"):
        lq.sweep(_other_ab, {"a": [1, 2]}, scheduler="serial", output=first, progress=False)
    path = tmp_path / f"sweep{suffix}"
    lq.sweep(_point, GRID, scheduler="serial", seed=2, output=path, progress=False)
    before = path.read_bytes()
    cases = [
        ((_other, GRID, 2), "function '_point' there, '_other' here"),
        ((_point, GRID, 3), "seed 2 there, 3 here"),
        ((_point, {"gain": [0.2, 0.4, 0.6]}, 2), r"grid keys \['gain', 'freq'\] there, "
                                                 r"\['gain'\] here"),
        ((_point, {"gain": [0.2, 0.4, 0.6, 0.8], "freq": [5.0, 20.0]}, 2),
         r"grid\['gain'\] \[0.2, 0.4, 0.6\] there, \[0.2, 0.4, 0.6, 0.8\] here"),
        # the same values in another type are another sweep (func may tell 5 from 5.0)
        ((_point, {"gain": [0.2, 0.4, 0.6], "freq": [5, 20]}, 2),
         r"grid\['freq'\] \[5.0, 20.0\] there, \[5, 20\] here"),
        ((_point, [{"gain": 0.2, "freq": 5.0}], 2), "grid given as a mapping of values there"),
    ]
    for (func, grid, seed), match in cases:
        with pytest.raises(lq.LqgDesignError, match=match):
            lq.sweep(func, grid, scheduler="serial", seed=seed, output=path, progress=False)
    assert path.read_bytes() == before                  # a refusal writes nothing
    assert _identity(path)["function"] == "_point"


def test_a_list_of_points_is_resumed_by_its_points(tmp_path):
    path = tmp_path / "points.csv"
    grid = [{"gain": 0.2, "freq": 5.0}, {"gain": 0.3, "freq": 7.0}]
    first = lq.sweep(_point, grid, scheduler="serial", output=path, progress=False)
    CALLS.clear()
    again = lq.sweep(_point, grid, scheduler="serial", output=path, progress=False)
    assert CALLS == []
    pd.testing.assert_frame_equal(first, again, check_exact=True)
    with pytest.raises(lq.LqgDesignError, match="2 grid points there, 1 here"):
        lq.sweep(_point, grid[:1], scheduler="serial", output=path, progress=False)
    with pytest.raises(lq.LqgDesignError, match=r"grid point 1 \{'gain': 0.3, 'freq': 7.0\} "
                                                r"there, \{'gain': 0.3, 'freq': 8.0\} here"):
        lq.sweep(_point, [grid[0], {"gain": 0.3, "freq": 8.0}], scheduler="serial",
                 output=path, progress=False)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_an_output_without_identity_is_refused_naming_it(tmp_path, suffix):
    path = tmp_path / f"sweep{suffix}"
    table = lq.sweep(_point, GRID, scheduler="serial", output=path, progress=False)
    if suffix == ".csv":
        (tmp_path / "sweep.csv.json").unlink()
        match = r"sweep.csv' has no sweep identity \(no '.*sweep.csv.json' beside it\)"
    else:
        table.insert(1, "seed", 0)
        table.to_parquet(path, index=False)              # the same rows, without metadata
        match = r"sweep.parquet' has no sweep identity \(no 'lqgdesign.sweep' in its metadata"
    before = path.read_bytes()
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.sweep(_point, GRID, scheduler="serial", output=path, progress=False)
    assert path.read_bytes() == before


def test_the_sidecar_is_consistent_with_its_csv(tmp_path):
    path = tmp_path / "out.csv"
    side = tmp_path / "out.csv.json"
    # no point succeeds: neither file is written
    with pytest.raises(lq.SweepError):
        lq.sweep(_fails_at_gain_04, {"gain": [0.4], "freq": [5.0]}, scheduler="serial",
                 output=path, progress=False)
    assert not path.exists() and not side.exists()
    # a stale sidecar without its CSV is replaced by the new sweep's before its first row
    side.write_text(json.dumps({"sweep": 1, "function": "gone", "grid": {"x": [1]},
                                "seed": 9}))
    lq.sweep(_point, GRID, scheduler="serial", seed=4, output=path, progress=False)
    assert _identity(path) == {"sweep": 1, "function": "_point", "grid": GRID, "seed": 4}
    # written once: resuming leaves it as it is
    stamp = side.stat().st_mtime_ns
    lq.sweep(_point, GRID, scheduler="serial", seed=4, output=path, progress=False)
    assert side.stat().st_mtime_ns == stamp
    # an unreadable sidecar is refused, naming it
    side.write_text("{not json")
    with pytest.raises(lq.LqgDesignError, match=r"its identity '.*out.csv.json' cannot be read"):
        lq.sweep(_point, GRID, scheduler="serial", seed=4, output=path, progress=False)


@pytest.mark.parametrize("edit, match", [
    # (line of the CSV, column, new text), what the refusal says
    ((3, "point", "0"), r"holds point 0 twice \(line 2 and line 3\)"),
    ((2, "point", "0.7"), r"line 2: point must be a whole number >= 0, got '0.7'"),
    ((4, "point", ""), r"line 4: point must be a whole number >= 0, got ''"),
    ((3, "point", "-1"), r"line 3: point must be a whole number >= 0, got '-1'"),
    ((2, "point", "6"), r"line 2: point 6 is beyond this grid's 6 points \(0 to 5\)"),
    ((2, "seed", "zz"), r"line 2: seed must be a whole number >= 0, got 'zz'"),
    ((5, "seed", ""), r"line 5: seed must be a whole number >= 0, got ''"),
    ((3, "seed", "7"), r"line 3: seed 7, not the seed 0 of its identity"),
    ((2, "gain", "0.25"), r"line 2: point 0 has other parameters than this grid's"),
])
def test_an_edited_csv_is_refused(tmp_path, edit, match):
    path = tmp_path / "sweep.csv"
    lq.sweep(_point, GRID, scheduler="serial", output=path, progress=False)
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    line, column, text = edit
    cells = lines[line - 1].split(",")
    cells[header.index(column)] = text
    lines[line - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(lq.LqgDesignError, match=match) as info:
        lq.sweep(_point, GRID, scheduler="serial", output=path, progress=False)
    assert type(info.value) is lq.LqgDesignError


def test_an_edited_parquet_is_refused(tmp_path):
    path = tmp_path / "sweep.parquet"
    lq.sweep(_point, GRID, scheduler="serial", output=path, progress=False)
    table = pq.read_table(path)
    frame = table.to_pandas()
    for column, values, match in [
        ("point", [0, 0, 2, 3, 4, 5], r"holds point 0 twice \(row 0 and row 1\)"),
        ("point", [0.0, 0.7, 2.0, 3.0, 4.0, 5.0], r"row 0: point must be a whole number"),
    ]:
        edited = frame.assign(**{column: values})
        out = pa.Table.from_pandas(edited, preserve_index=False)
        pq.write_table(out.replace_schema_metadata(table.schema.metadata), path)
        with pytest.raises(lq.LqgDesignError, match=match):
            lq.sweep(_point, GRID, scheduler="serial", output=path, progress=False)


def _label(name, rng):
    return {"length": len(name)}


def test_string_parameters_resume_exactly(tmp_path):
    path = tmp_path / "labels.csv"
    grid = {"name": ["01", "", "NA", "None"]}
    first = lq.sweep(_label, grid, scheduler="serial", output=path, progress=False)
    again = lq.sweep(_label, grid, scheduler="serial", output=path, progress=False)
    assert first["length"].tolist() == again["length"].tolist() == [2, 0, 2, 4]


def _bad_returns(gain, freq, rng):
    if gain == 0.2:
        return {"gain": 1.0}                 # would overwrite the parameter
    if gain == 0.4:
        return [1.0, 2.0]                    # not a scalar
    return 1.0


def test_bad_returns_are_failing_points_and_the_others_run():
    with pytest.raises(lq.SweepError) as info:
        lq.sweep(_bad_returns, GRID, scheduler="serial", progress=False)
    assert [f[0] for f in info.value.failures] == [0, 1, 2, 3]
    assert "names a parameter" in info.value.failures[0][2]
    assert "scalars" in info.value.failures[2][2]
    assert info.value.results["point"].tolist() == [4, 5]


def _fails_at_gain_04(gain, freq, rng):
    if gain == 0.4:
        raise RuntimeError("boom")
    return float(gain * freq)


def test_a_failing_point_is_reported_and_the_others_kept(tmp_path):
    path = tmp_path / "out.csv"
    with pytest.raises(lq.SweepError, match=r"point 2 \{'gain': 0.4, 'freq': 5.0\}: "
                                            r"RuntimeError: boom") as info:
        lq.sweep(_fails_at_gain_04, GRID, scheduler="serial", output=path, progress=False)
    assert info.value.results["point"].tolist() == [0, 1, 4, 5]
    assert [f[0] for f in info.value.failures] == [2, 3]
    assert pd.read_csv(path)["value"].tolist() == [1.0, 4.0, 3.0, 12.0]


def test_progress_bar(capsys):
    lq.sweep(_point, {"gain": [0.3], "freq": [5.0, 6.0]}, scheduler="serial")
    err = capsys.readouterr().err
    assert "[sweep]" in err and "2/2 points" in err


@pytest.mark.parametrize("grid, match", [
    ({}, "empty"), ([], "empty"), ({"gain": []}, "at least one value"),
    ({"gain": [0.1, np.nan], "freq": [5.0]}, "finite"),
    ({"gain": [[0.1]], "freq": [5.0]}, "numbers, strings or bools"),
    ({"gain": 0.1, "freq": [5.0]}, "sequence"),
    ({"gain": [0.1], "freq": [5.0], "leak": [1.0]}, "leak"),
    ({"gain": [0.1], "rng": [1]}, "rng"),
    ([{"gain": 0.1, "freq": 5.0}, {"gain": 0.2}], "keys"),
    ("gain", "mapping"),
])
def test_bad_grids(grid, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        lq.sweep(_point, grid, scheduler="serial", progress=False)


def test_bad_options(tmp_path):
    with pytest.raises(lq.LqgDesignError, match="scheduler"):
        lq.sweep(_point, GRID, scheduler="threads", progress=False)
    with pytest.raises(lq.LqgDesignError, match="output"):
        lq.sweep(_point, GRID, scheduler="serial", output=tmp_path / "x.json", progress=False)
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(lq.LqgDesignError, match="bad.csv' has no sweep identity"):
        lq.sweep(_point, GRID, scheduler="serial", output=bad, progress=False)
    with pytest.raises(lq.LqgDesignError, match="output must be a str or os.PathLike"):
        lq.sweep(_point, GRID, scheduler="serial", output=42, progress=False)
    with pytest.raises(lq.LqgDesignError, match="folder .* does not exist"):
        lq.sweep(_point, GRID, scheduler="serial", output=tmp_path / "no" / "x.csv",
                 progress=False)
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(lq.LqgDesignError, match="is a folder"):
        lq.sweep(_point, GRID, scheduler="serial", output=tmp_path / "d.csv", progress=False)
    with pytest.raises(lq.LqgDesignError, match="seed"):
        lq.sweep(_point, GRID, scheduler="serial", seed=-1, progress=False)
    with pytest.raises(lq.LqgDesignError, match="n_workers"):
        lq.sweep(_point, GRID, n_workers=0, progress=False)
    with pytest.raises(lq.LqgDesignError, match="n_workers"):
        lq.sweep(_point, GRID, scheduler="serial", n_workers=2, progress=False)
    with pytest.raises(lq.LqgDesignError, match="func"):
        lq.sweep(42, GRID, scheduler="serial", progress=False)


@pytest.mark.parametrize("address", ["tcp://", "tcp://127.0.0.1", "tcp://:8786",
                                     "tcp://127.0.0.1:0", "tcp://127.0.0.1:99999",
                                     "tcp://127.0.0.1:abc", "tcp://127.0.0.1:8786/x",
                                     "tcp://[::1"])
def test_malformed_scheduler_addresses_are_refused_at_once(address):
    with pytest.raises(lq.LqgDesignError, match=r"scheduler must be .* 'tcp://host:port' "
                                                r"address \(a host and a port 1 to 65535\)"):
        lq.sweep(_point, GRID, scheduler=address, progress=False)


def test_a_silent_scheduler_is_refused_within_the_connect_timeout():
    # a port this test held and released, so that nothing listens there (rather than
    # assuming a fixed port is free on the machine); distributed alone retries for 30 s
    # and raises OSError
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{probe.getsockname()[1]}"
    t0 = time.perf_counter()
    with pytest.raises(lq.LqgDesignError, match=rf"scheduler '{address}': no Dask "
                                                r"scheduler answered within 5 s"):
        lq.sweep(_point, GRID, scheduler=address, progress=False)
    # 5 s of retries, plus the client's start and stop on a loaded 2-core machine
    assert time.perf_counter() - t0 < 15.0


def test_a_service_that_is_not_dask_is_refused_quietly(tmp_path):
    # a real listener that answers like an SSH server: refused as not a Dask scheduler, and
    # nothing else on stderr (a half-made distributed Client used to print a traceback when
    # it was collected, seconds after the refusal); run in its own interpreter so that its
    # exit is seen too
    script = tmp_path / "not_dask.py"
    script.write_text(textwrap.dedent("""
        import socket, threading
        import lqgdesign as lq

        server = socket.socket()
        server.bind(("127.0.0.1", 0))
        server.listen()

        def answer():
            while True:
                conn, _ = server.accept()
                conn.sendall(b"SSH-2.0-OpenSSH_9.2\\r\\n" + b"x" * 64)

        threading.Thread(target=answer, daemon=True).start()
        address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
        try:
            lq.sweep(lambda a, rng: {"x": a}, {"a": [1]}, scheduler=address,
                     progress=False)
        except lq.LqgDesignError as exc:
            print(exc)
        import gc, time
        gc.collect()
        time.sleep(1.0)
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "no Dask scheduler answered" in done.stdout
    assert done.stderr.strip() == ""


def test_a_server_that_never_answers_is_refused_within_the_timeout(tmp_path):
    # an HTTP server takes the connection and waits for a request: distributed's handshake
    # had no deadline there (it hung for minutes); the identity call has one
    server = subprocess.Popen([sys.executable, "-m", "http.server", "0", "--bind",
                               "127.0.0.1"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, cwd=tmp_path,
                              env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        port = int(re.search(r"port (\d+)", server.stdout.readline()).group(1))
        t0 = time.perf_counter()
        with pytest.raises(lq.LqgDesignError, match=r"no Dask scheduler answered within 5 s "
                                                    r"\(TimeoutError\)"):
            lq.sweep(_point, GRID, scheduler=f"tcp://127.0.0.1:{port}", progress=False)
        assert time.perf_counter() - t0 < 15.0       # 5 s, on a loaded 2-core machine
    finally:
        server.kill()
        server.wait()


def test_functions_shipped_from_several_threads_keep_their_modules_by_value(monkeypatch):
    """Sweeps started from several threads at once (tests/test_cluster.py does it): while
    one pickles a function with this (uninstalled) module by value, another must not take
    the module out of cloudpickle's global by-value registry. Each dump is slowed down so
    that, unserialised, the first to finish would unregister it under the others."""
    import threading

    import cloudpickle

    from lqgdesign import _sweep

    real_dumps, seen = cloudpickle.dumps, []

    def slow_dumps(obj, *args, **kwargs):
        time.sleep(0.05)
        seen.append(__name__ in cloudpickle.list_registry_pickle_by_value())
        return real_dumps(obj, *args, **kwargs)

    monkeypatch.setattr(cloudpickle, "dumps", slow_dumps)
    threads = [threading.Thread(target=_sweep._shipped, args=(_point,)) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert seen == [True] * 4
    assert __name__ not in cloudpickle.list_registry_pickle_by_value()
