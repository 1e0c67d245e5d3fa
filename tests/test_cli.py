"""The front door: ``lqgdesign demo`` runs and its table matches the analysis."""

from __future__ import annotations

import re

import numpy as np

import lqgdesign as lq
from lqgdesign.cli import main
from lqgdesign.examples import tiptilt_example


def test_demo_prints_table_and_writes_figure(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["demo", "--output", str(out)]) == 0
    text = capsys.readouterr().out
    assert out.exists() and out.stat().st_size > 10_000
    rows = dict(re.findall(r"^(best integrator|LQG on the true model|minimum-variance bound)"
                           r".*?([0-9.]+)\s*$", text, flags=re.M))
    model, loop, nv = tiptilt_example()
    bound = float(np.sqrt(lq.minimum_variance(model, loop, nv)[0]))
    assert float(rows["minimum-variance bound"]) == np.round(bound, 3)
    assert float(rows["LQG on the true model"]) == np.round(bound, 3)
    assert float(rows["best integrator"]) > 2 * bound
