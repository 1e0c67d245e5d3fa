"""The recomputation-interval study in its quick form: it runs as a sweep, writes its table
and figure, prints its optimum, and its numbers carry the issue's point (a supervisor that
recomputes the LQG follows a night that the designed-once controllers do not)."""

import importlib.util
import re
import sys
from pathlib import Path

import pandas as pd


def _load(name):
    path = Path(__file__).parents[1] / "studies" / f"{name}.py"
    sys.path.insert(0, str(path.parent))
    try:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(path.parent))
    return module


def test_recompute_interval_quick(tmp_path, capsys):
    study = _load("recompute_interval")
    assert study.main(["--quick", "--output", str(tmp_path)]) == 0
    table = pd.read_csv(tmp_path / "recompute_interval.csv")
    assert (tmp_path / "recompute_interval.png").read_bytes()[:4] == b"\x89PNG"
    assert set(study.RESULTS) <= set(table.columns)
    # 2 intervals x 1 window x drift on/off, then the three designed-once baselines
    assert len(table) == 7 and set(table["controller"]) == {"supervised", *study.BASELINES}
    assert not table["diverged"].any()
    sup = table[table["controller"] == "supervised"].set_index(["interval", "drift"])
    base = table[table["controller"] != "supervised"].set_index("controller")
    # the quick night's 118 Hz line (on at 14 s) is outside every model designed before it:
    # the designed-once LQG sits at more than ten times the bound on most blocks (measured
    # 18) and the CLOSE integrator, which cannot reject the lines, at a hundred; recomputed
    # every 3 s with the drift trigger, the LQG is back within 50 % of the bound on most of
    # the 3 s blocks (the median's scatter over 1500 frames of a slow residual is about
    # 10 %; measured 1.2)
    adapted = sup.loc[(3.0, True)]
    assert adapted["median_ratio"] < 1.5
    assert base.loc["LQG once", "median_ratio"] > 5 * adapted["median_ratio"]
    assert base.loc["CLOSE integrator", "median_ratio"] > 20 * adapted["median_ratio"]
    # the drift trigger alone (no scheduled update after the first) re-designs for the line;
    # without it the first window's design is kept to the end
    assert sup.loc[(0.0, True), "median_ratio"] < 0.1 * sup.loc[(0.0, False), "median_ratio"]
    assert sup.loc[(0.0, False), "n_updates"] == 1 and sup.loc[(0.0, True), "n_updates"] > 1
    # nothing beats the frozen-time bound beyond the blocks' scatter
    assert (table["median_ratio"] > 0.8).all() and (table["ratio"] > 0.8).all()
    # once settled (3 s or more after the last event) the adapted LQG is near the bound
    assert adapted["settled_ratio"] < 1.5
    # the printed optimum is the supervised point of the smallest night ratio
    out = capsys.readouterr().out
    best = sup["ratio"].idxmin()
    found = re.search(r"optimum by the night's mean: interval (\S+)( s)?, window (\S+) s, "
                      r"drift (on|off)", out)
    assert found is not None
    assert found.group(1) == ("never" if best[0] == 0 else f"{best[0]:g}")
    assert found.group(4) == ("on" if best[1] else "off")
