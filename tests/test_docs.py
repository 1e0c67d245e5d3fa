"""The documentation's code runs and says what its prose says.

The tutorials and the worked example are executed pages (MyST text notebooks, run by myst-nb
when the documentation is built, see docs/conf.py); here their cells run as one script in a
fresh folder, so that a break shows in the test suite, and the claims the prose makes
about the printed numbers are checked against independent routes.
"""

from __future__ import annotations

import io
import os
import re
import warnings
from contextlib import redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

import lqgdesign as lq

DOCS = Path(__file__).resolve().parents[1] / "docs"
# every tutorial and the worked example: pages whose code runs at build time
EXECUTED = ["example"] + sorted(f"tutorials/{p.stem}" for p in (DOCS / "tutorials").glob("*.md")
                                if p.name != "index.md")


def _cells(page: str) -> tuple[str, list[str]]:
    text = (DOCS / f"{page}.md").read_text()
    return text, re.findall(r"```\{code-cell\}[^\n]*\n(.*?)```", text, flags=re.S)


@dataclass
class Run:
    text: str        # the page's source
    ns: dict         # the namespace its cells ran in
    printed: str     # what they printed
    figures: int     # how many figures they drew


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Run a page's cells in order in a fresh folder (they write files), once per page for
    every test of this module. A warning (but deprecations, which a notebook kernel does not
    show) fails, as it fails the documentation build."""
    done: dict = {}
    plt.switch_backend("Agg")                  # no window, whatever the machine has

    def _run(page: str) -> Run:
        if page in done:
            return done[page]
        text, cells = _cells(page)
        folder, here, show = tmp_path_factory.mktemp("page"), os.getcwd(), plt.show
        plt.show = lambda *a, **k: None        # figures stay open, to be counted
        plt.close("all")
        ns: dict = {}
        out = io.StringIO()
        try:
            os.chdir(folder)
            with warnings.catch_warnings(record=True) as caught, redirect_stdout(out):
                warnings.simplefilter("always")
                for cell in cells:
                    exec(compile(cell, str(DOCS / f"{page}.md"), "exec"), ns)
            figures = len(plt.get_fignums())
        finally:
            os.chdir(here)
            plt.show = show
            plt.close("all")
        shown = [w for w in caught
                 if not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning))]
        assert not shown, f"{page} warns: {shown[0].message}"
        done[page] = Run(text, ns, out.getvalue(), figures)
        return done[page]

    return _run


@pytest.mark.parametrize("page", EXECUTED)
def test_page_is_an_executed_notebook(page):
    # myst-nb executes a page only with its notebook header: a page of plain ```python
    # blocks would build silently without outputs. Code lines fit the page's code box
    # (78 characters at the theme's width) without a scroll bar.
    text, cells = _cells(page)
    assert text.startswith("---\nfile_format: mystnb\nkernelspec:\n")
    assert cells and "```python" not in text
    assert max(len(line) for cell in cells for line in cell.splitlines()) <= 78


@pytest.mark.parametrize("page", EXECUTED)
def test_page_prints_and_draws(page, run):
    # what docs/conf.py's check asks of every executed page, here on the test suite's run
    out = run(page)
    assert out.printed.strip() and out.figures >= 1
    assert not re.search(r"\bnan\b", out.printed, flags=re.I)   # no NaN figure


def test_worked_example(run):
    out = run("example")
    text, ns, printed = out.text, out.ns, out.printed
    assert len(printed.splitlines()) == 5 and out.figures == 1
    rms, ctrl, cautious = ns["rms"], ns["ctrl"], ns["cautious"]
    # the nominal LQG on the true model reaches the bound (relative 1e-9, as
    # tests/test_lqg.py checks in general)
    assert abs(rms(ctrl) / ns["bound"] - 1) < 1e-9
    # the prose's "goes unstable once the true optical gain exceeds 1.4": the margin's upper
    # end, to the one decimal the prose gives
    upper = float(re.search(r"exceeds ([\d.]+) times", text).group(1))
    assert round(lq.margins(ctrl, ns["loop"])[0].og_range[1], 1) == upper
    # "a 40 % larger residual": the prose rounds to a round ten
    larger = float(re.search(r"for a (\d+) % larger residual", text).group(1))
    assert abs(100 * (rms(cautious) / rms(ctrl) - 1) - larger) <= 5
    # the 200 000-frame simulation against the exact rms: its scatter is about 0.01 mas
    simulated = float(re.search(r"simulated rms ([\d.]+) mas", printed).group(1))
    assert abs(simulated - rms(ctrl)) <= 0.05


def test_telemetry_to_controller(run):
    out = run("tutorials/telemetry_to_controller")
    ns = out.ns
    assert out.figures == 2 and "LQG / bound" in out.printed
    # the controller read back from the file, designed on 16 s of telemetry, is within 10 %
    # of the bound on the true model: the target tests/test_design.py holds design() to
    # (1.015 here); the best integrator, which cannot touch the vibrations, is far off
    assert np.all(ns["lqg"] / ns["bound"] < 1.1)
    assert np.all(ns["integ"] / ns["bound"] > 10)


def test_optical_gains(run):
    out = run("tutorials/optical_gains")
    ns = out.ns
    assert out.figures == 1 and "unstable" in out.printed
    # what the prose says of the figure: the robust design is stable over the interval it
    # was asked to hold, the nominal one is lost inside it; both on the exact og sweep
    inside = np.linspace(0.5, 2.0, 7)
    sweep = {name: lq.analysis.og_sweep(ns[name].controller, ns["psd"], ns["sc"].loop,
                                        ns["sc"].noise_var[0], inside)
             for name in ("nominal", "robust")}
    assert sweep["robust"].stable.all() and not sweep["nominal"].stable.all()


def test_split(run):
    out = run("tutorials/split")
    ns = out.ns
    assert out.figures == 2 and "sine test" in out.printed
    # "the pair acts as one ideal mirror and the residual is the unsplit controller's": the
    # compensation is exact for a known slow mirror and an ideal fast one, so the two agree
    # to rounding (1e-14 here)
    pair = lq.analysis.split_analysis(ns["split"]["compensated split"], ns["psd"],
                                      ns["sc"].loop, ns["nv"], slow=ns["slow"],
                                      fast=ns["fast"])
    unsplit = lq.residual_variance(ns["des"].controller, ns["psd"], ns["sc"].loop, ns["nv"])
    assert abs(pair.residual_variance[0] / unsplit[0] - 1) < 1e-9
    # the sine test's circles have gain errors of 0.01 to 0.9 % (test.gain_std / gain), so
    # the fitted bandwidth is good to a few tenths of a percent: 2 % is several of its
    # standard errors
    assert abs(ns["fit"].bandwidth / ns["slow"].bandwidth - 1) < 0.02


def test_readme_script_runs(capsys):
    readme = (DOCS.parent / "README.md").read_text()
    code = re.search(r"## In a script\n+```python\n(.*?)```", readme, flags=re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    # it prints the LQG's exact residual variance and the bound: the LQG built on the true
    # model reaches the bound (relative 1e-9, as tests/test_lqg.py checks in general)
    var, bound = (float(x) for x in re.findall(r"\[([\d.e+-]+)\]", printed))
    assert abs(var / bound - 1) < 1e-9


def test_supervised_night(run):
    out = run("tutorials/supervised_night")
    ns = out.ns
    assert out.figures == 1 and "drift" in out.printed
    night, sup_run, fixed = ns["night"], ns["run"], ns["fixed"]
    ratios = {name: lq.analysis.block_ratios(r.residual, ns["bound"], fs=night.fs, start=10.0)
              for name, r in (("supervised", sup_run), ("integrator", fixed))}
    sup, integ = ratios["supervised"].ratio, ratios["integrator"].ratio
    # what the prose says: near the bound except in the first block (the integrator's first
    # second) and the block the line appears in (30 s); the integrator far off everywhere
    starts = ratios["supervised"].starts
    quiet = (starts >= 20.0) & (starts != 30.0)
    assert np.all(sup[quiet] < 1.3) and np.all(integ > 20)
    # the drift statistic asks for the early update within a second of the line's onset
    updates = sup_run.updates
    drift = updates["time"][updates["trigger"] == "drift"]
    assert drift.size and 30.0 < drift.min() <= 31.0
