"""The worked example in docs/example.md runs and prints what it says."""

from __future__ import annotations

import re
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "example.md"


def test_worked_example_runs(capsys):
    code = re.search(r"```python\n(.*?)```", EXAMPLE.read_text(), flags=re.S).group(1)
    exec(compile(code, str(EXAMPLE), "exec"), {})
    out = capsys.readouterr().out
    assert "integrator g=0.118: 26.36 mas, LQG: 5.09 mas, bound: 5.09 mas" in out
