"""The worked example in docs/example.md runs and prints what the file says it prints."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "example.md"


def test_worked_example_prints_its_documented_output(capsys):
    text = EXAMPLE.read_text()
    code = re.search(r"```python\n(.*?)```", text, flags=re.S).group(1)
    shown = re.search(r"Output.*?\n```\n(.*?)```", text, flags=re.S).group(1).splitlines()
    exec(compile(code, str(EXAMPLE), "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == len(shown)
    # every line is exact but the last, one random run: its rms is compared to the
    # documented one within 0.05 mas (the run's scatter is about 0.01 mas)
    assert printed[:-1] == shown[:-1]
    number = lambda line: float(re.search(r"([\d.]+) mas", line).group(1))  # noqa: E731
    assert abs(number(printed[-1]) - number(shown[-1])) <= 0.05


def test_readme_script_runs(capsys):
    readme = (EXAMPLE.parents[1] / "README.md").read_text()
    code = re.search(r"## In a script\n+```python\n(.*?)```", readme, flags=re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    # it prints the LQG's exact residual variance and the bound: the LQG built on the true
    # model reaches the bound (relative 1e-9, as tests/test_lqg.py checks in general)
    var, bound = (float(x) for x in re.findall(r"\[([\d.e+-]+)\]", printed))
    assert abs(var / bound - 1) < 1e-9


@pytest.mark.parametrize("name", ["telemetry_to_controller", "optical_gains", "split"])
def test_tutorial_runs(name, tmp_path, monkeypatch, capsys):
    # the tutorial's code blocks, in order, in a fresh folder (they write files)
    path = EXAMPLE.parent / "tutorials" / f"{name}.md"
    code = "\n".join(re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S))
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(path), "exec"), {})
    assert capsys.readouterr().out.strip()
