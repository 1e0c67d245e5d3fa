"""Sweeps: reproducible per point on every scheduler, resumable output, clear errors."""

import sys

import cloudpickle
import numpy as np
import pandas as pd
import pytest

import lqgdesign as lq

# the workers of a local cluster cannot import this test module: ship its functions by value
cloudpickle.register_pickle_by_value(sys.modules[__name__])

CALLS = []


def _point(gain, freq, rng):
    """A small design-like computation with a random part: an integrator's exact residual on
    a vibration of random amplitude, plus a random draw."""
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


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_output_is_written_and_resumed(tmp_path, suffix):
    path = tmp_path / f"sweep{suffix}"
    full = lq.sweep(_point, GRID, scheduler="serial", seed=2, output=path, progress=False)
    read = pd.read_csv(path) if suffix == ".csv" else pd.read_parquet(path)
    assert (read.pop("seed") == 2).all()
    pd.testing.assert_frame_equal(read, full, check_exact=True)
    # drop two points from the file, as an interrupted sweep would leave it
    partial = full.drop(index=[1, 4])
    partial.insert(1, "seed", 2)
    if suffix == ".csv":
        partial.to_csv(path, index=False)
    else:
        partial.to_parquet(path, index=False)
    CALLS.clear()
    again = lq.sweep(_point, GRID, scheduler="serial", seed=2, output=path, progress=False)
    assert CALLS == [(0.2, 20.0), (0.6, 5.0)]          # only the missing points ran
    pd.testing.assert_frame_equal(again, full, check_exact=True)
    with pytest.raises(lq.LqgDesignError, match="other parameters"):
        lq.sweep(_point, {"gain": [0.3], "freq": [5.0]}, scheduler="serial", output=path,
                 seed=2, progress=False)
    with pytest.raises(lq.LqgDesignError, match="seed 2"):
        lq.sweep(_point, GRID, scheduler="serial", output=path, seed=3, progress=False)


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
    with pytest.raises(lq.LqgDesignError, match="not a sweep"):
        lq.sweep(_point, GRID, scheduler="serial", output=bad, progress=False)
    with pytest.raises(lq.LqgDesignError, match="seed"):
        lq.sweep(_point, GRID, scheduler="serial", seed=-1, progress=False)
    with pytest.raises(lq.LqgDesignError, match="n_workers"):
        lq.sweep(_point, GRID, n_workers=0, progress=False)
    with pytest.raises(lq.LqgDesignError, match="n_workers"):
        lq.sweep(_point, GRID, scheduler="serial", n_workers=2, progress=False)
    with pytest.raises(lq.LqgDesignError, match="func"):
        lq.sweep(42, GRID, scheduler="serial", progress=False)
