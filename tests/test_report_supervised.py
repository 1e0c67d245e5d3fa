"""The report of a supervised run, built from a short real one: a 40 s MICADO night with a
wind gust at 12 s and the optical gain drifting from 1 to 1.3 between 20 and 30 s, run from
the integrator under a real Supervisor (3 s windows, a small search, a probe measuring og).
The numbers the page shows are checked against the run's own arrays recomputed here, the
updates table against ``run.updates``, and the page is rendered in headless Chromium
(skipped without it, as in ``test_report_browser.py``)."""

from __future__ import annotations

import re
from html.parser import HTMLParser

import numpy as np
import pytest
from matplotlib.figure import Figure
from test_report_browser import CHROMIUM, assert_renders_with_ink

import lqgdesign as lq
import lqgdesign.report
from lqgdesign.analysis import frozen_bound
from lqgdesign.controllers import hybrid
from lqgdesign.errors import LqgDesignError
from lqgdesign.report import supervised_figure, supervised_report, supervised_summary
from lqgdesign.tune import Supervisor

FS = 500.0
BLOCK, START, LAG = 10.0, 10.0, 10.0        # three 10 s blocks from 10 s in a 40 s night
#: the first design's search (the later ones are warm-started from it): kept small, the
#: test is about the report
SMALL = {"orders": (8,), "fudges": (0.3, 1.0), "fine": False}


@pytest.fixture(scope="module")
def supervised():
    """The run, its night and the night's frozen-time bound (1 s grid)."""
    night = lq.scenarios.micado_night(duration=40.0, seed=3, windshake=[(12.0, 1.0),
                                                                       (14.0, 2.0)],
                                      og=[(20.0, 1.0), (30.0, 1.3)])
    sup = Supervisor(interval=10.0, window=3.0, latency=0.5, noise_var=night.noise_var,
                     probe=lq.SineProbe(95.0, 1.0), design_options=SMALL)
    start = hybrid([lq.integrator(0.4, fs=FS) for _ in range(2)])
    run = lq.simulate(start, night.d, night.loop, night.noise_var, og=night.og, seed=4,
                      supervisor=sup)
    return run, night, frozen_bound(night, step=1.0)


@pytest.fixture(scope="module")
def page(supervised):
    run, night, frozen = supervised
    return supervised_report(run, night=night, frozen=frozen, block=BLOCK, start=START,
                             lag=LAG, source="micado:night (test)")


class _Tables(HTMLParser):
    """The page's tables, by the id of the section holding them: lists of rows of cell text
    (header row first)."""

    def __init__(self):
        super().__init__()
        self.tables, self._section, self._row, self._cell = {}, None, None, None

    def handle_starttag(self, tag, attrs):
        if tag == "section":
            self._section = dict(attrs)["id"]
        elif tag == "table":
            self.tables.setdefault(self._section, []).append([])
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = ""

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr":
            self.tables[self._section][-1].append(self._row)

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data


def _no_nan(html) -> bool:
    """Whether the page's text (tables, prose, warnings; the figures' SVG left out) holds
    no NaN."""
    text = re.sub(r"<svg.*?</svg>", "", html, flags=re.S)
    return re.search(r"\bnan\b", re.sub(r"<[^>]+>", " ", text), flags=re.I) is None


def _tables(html):
    parser = _Tables()
    parser.feed(html)
    return parser.tables


def _recomputed_blocks(r, frozen, fs, block, start):
    """Mean squares and mean bounds of the blocks, written out: frames
    round(t fs) <= k < round((t + block) fs), the bound linear in t between grid points."""
    starts = np.arange(start, r.shape[0] / fs - block + 1e-9, block)
    ms, bound = [], []
    for s in starts:
        k = np.arange(round(s * fs), round((s + block) * fs))
        ms.append(np.mean(r[k] ** 2, axis=0))
        bound.append([np.mean(np.interp(k / fs, frozen.times, frozen.variance[:, i]))
                      for i in range(r.shape[1])])
    return starts, np.array(ms), np.array(bound)


def test_target_figures_are_the_run_recomputed(supervised, page):
    run, night, frozen = supervised
    r = run.residual
    starts, ms, bound = _recomputed_blocks(r, frozen, FS, BLOCK, START)
    assert starts.tolist() == [10.0, 20.0, 30.0]
    ratio = ms / bound
    # settled: 10 s or more after the latest event (0 and 12 s here) and none inside
    events = np.array(night.events)
    assert events.tolist() == [0.0, 12.0, 20.0]
    settled = np.array([s - events[events <= s].max() >= LAG
                        and not np.any((events > s) & (events < s + BLOCK)) for s in starts])
    assert settled.tolist() == [False, False, True]
    want = {"median": np.median(ratio, axis=0), "worst": ratio[settled].max(axis=0),
            "mean": ratio.mean(axis=0), "night": ms.sum(axis=0) / bound.sum(axis=0)}
    s = supervised_summary(run, night=night, frozen=frozen, block=BLOCK, start=START, lag=LAG)
    # the same sums in another order: equal to rounding
    np.testing.assert_allclose(s.blocks.ratio, ratio, rtol=1e-12)
    np.testing.assert_allclose(s.median, want["median"], rtol=1e-12)
    np.testing.assert_allclose(s.worst_after, want["worst"], rtol=1e-12)
    np.testing.assert_allclose(s.mean, want["mean"], rtol=1e-12)
    np.testing.assert_allclose(s.night_ratio, want["night"], rtol=1e-12)
    # the supervisor at work: near the bound after its first swap (small search, 3 s
    # windows: measured 1.0-1.4), far below the integrator it started from (100 x worse)
    assert np.all(want["median"] < 2.0) and np.all(want["median"] > 0.9)
    # the page prints them to 3 decimals, mode by mode
    rows = _tables(page)["targets"][0]
    assert rows[0][:2] == ["mode", "median block ratio"]
    for i in range(2):
        shown = [float(x) for x in rows[1 + i][1:]]
        np.testing.assert_allclose(
            shown, [want[k][i] for k in ("median", "worst", "mean", "night")], atol=5e-4)
    # the blocks' table: ratio and rms per mode, and the settled flag
    blocks = _tables(page)["residual"][0]
    assert [b[0] for b in blocks[1:]] == ["10", "20", "30"]
    assert [b[1] for b in blocks[1:]] == ["no", "no", "yes"]
    got = np.array([[float(x) for x in b[2:4]] for b in blocks[1:]])
    np.testing.assert_allclose(got, ratio, atol=5e-4)
    got = np.array([[float(x) for x in b[4:6]] for b in blocks[1:]])
    np.testing.assert_allclose(got, np.sqrt(ms), rtol=5e-4)           # 4 significant digits
    assert _no_nan(page)
    # the warnings: a median above 1.1, a settled block above 1.3 (issue 17's targets)
    for i in range(2):
        assert (f"mode {i}: the median block ratio" in page) == (want["median"][i] > 1.1)
        assert (f"mode {i}: the block at 30 s" in page) == (want["worst"][i] > 1.3)


def test_updates_table_rows_are_the_updates(supervised, page):
    run, _, _ = supervised
    up = run.updates
    # 3 s windows every 10 s in 40 s: at 3, 13, 23, 33 s, plus any drift trigger
    assert up.size >= 4 and up["accepted"][0] and up["trigger"][0] == "first"
    rows = _tables(page)["updates"][0]
    assert rows[0] == ["time s", "applied s", "trigger", "accepted", "reason", "order",
                       "fudge", "og_est", "predicted variance"]
    assert len(rows) - 1 == up.size
    for row, u in zip(rows[1:], up, strict=True):
        assert float(row[0]) == pytest.approx(u["time"], rel=1e-6)
        if np.isfinite(u["applied"]):
            assert float(row[1]) == pytest.approx(u["applied"], rel=1e-6)
            # the latency, 0.5 s, after the end of the window
            assert u["applied"] == pytest.approx(u["time"] + 0.5)
        else:
            assert row[1] == ("run ended first" if u["accepted"] else "not applied")
        assert row[2] == u["trigger"] and row[3] == ("yes" if u["accepted"] else "no")
        assert row[4] == u["reason"]                    # unescaped by the parser
        assert [int(x) for x in row[5].split(", ")] == u["order"].tolist()
        for cell, name in zip(row[6:], ("fudge", "og_est", "predicted"), strict=True):
            # printed to 4 significant digits
            np.testing.assert_allclose([float(x) for x in cell.split(", ")], u[name],
                                       rtol=5e-4)


def test_figure_draws_the_run_and_marks_swaps_and_events(supervised):
    run, night, frozen = supervised
    fig = supervised_figure(run, night=night, frozen=frozen, block=BLOCK, start=START,
                            lag=LAG)
    ax0, ax1, ax_ratio, ax_og = fig.axes
    # the 1 s curve: the residual's mean square on 1 s blocks, at the blocks' centres
    starts, ms, bound = _recomputed_blocks(run.residual, frozen, FS, 1.0, 0.0)
    for i, ax in enumerate((ax0, ax1)):
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        curve = lines["residual, mean square on 1 s"]
        np.testing.assert_allclose(curve.get_xdata(), starts + 0.5)
        np.testing.assert_allclose(curve.get_ydata(), ms[:, i], rtol=1e-12)
        np.testing.assert_allclose(lines["frozen-time bound"].get_ydata(), bound[:, i],
                                   rtol=1e-12)
    # every panel: one vertical line per swap (at `applied`) and per event
    up = run.updates
    swaps = sorted(up["applied"][up["accepted"] & np.isfinite(up["applied"])])
    for ax in fig.axes:
        vertical = [ln for ln in ax.get_lines() if ln.get_xdata()[0] == ln.get_xdata()[-1]
                    and len(ln.get_xdata()) == 2 and ln.get_ydata()[0] != ln.get_ydata()[1]]
        green = sorted(ln.get_xdata()[0] for ln in vertical if ln.get_color() == "C2")
        dotted = sorted(ln.get_xdata()[0] for ln in vertical if ln.get_linestyle() == ":")
        np.testing.assert_allclose(green, swaps)
        np.testing.assert_allclose(dotted, night.events)
    # the og panel: the true og of every frame and the updates' estimates
    lines = {ln.get_label(): ln for ln in ax_og.get_lines()}
    np.testing.assert_array_equal(lines["true og"].get_ydata(), night.og)
    dots = [ln for ln in ax_og.get_lines() if ln.get_marker() == "."]
    for i, ln in enumerate(dots):
        np.testing.assert_array_equal(ln.get_xdata(), up["time"])
        np.testing.assert_array_equal(ln.get_ydata(), up["og_est"][:, i])
    # without the night, the true og is the frozen-time bound's, on its grid
    fig = supervised_figure(run, frozen=frozen, block=BLOCK, start=START)
    true = {ln.get_label(): ln for ln in fig.axes[-1].get_lines()}["true og"]
    np.testing.assert_array_equal(true.get_xdata(), frozen.times)
    np.testing.assert_array_equal(true.get_ydata(), frozen.og)
    np.testing.assert_allclose(frozen.og, np.interp(frozen.times, np.arange(night.og.size) / FS,
                                                    night.og), rtol=1e-12)


def test_without_a_bound_or_after_a_divergence_the_figures_say_why(supervised, tmp_path):
    run, night, frozen = supervised
    html = supervised_report(run, block=BLOCK, start=START)
    rows = _tables(html)["targets"]
    assert all(c == "n/a" for r in rows[0][1:] for c in r[1:])
    assert rows[1][1] == ["n/a: no frozen-time bound given (pass night= or frozen=)"]
    assert _no_nan(html)
    # a real supervised run that diverges before its first window: an unstable integrator
    # (gain 2.5 with a delay of 2 frames) on 4 s, the window 6 s
    d = night.d[:2000]
    with pytest.warns(lq.errors.UnstableLoopWarning):
        bad = lq.simulate(hybrid([lq.integrator(2.5, fs=FS) for _ in range(2)]), d,
                          night.loop, night.noise_var, seed=1,
                          supervisor=Supervisor(interval=5.0, window=6.0))
    assert bad.updates.size == 0 and not np.all(np.isfinite(bad.residual))
    # the bound of the whole night covers its first 4 s
    html = supervised_report(bad, frozen=frozen, block=1.0, start=0.0, lag=1.0)
    tables = _tables(html)
    assert "unstable" in [c for r in tables["targets"][0][1:] for c in r]
    assert "the run diverged: its residual is not finite" in html
    assert "no update was made" in html
    assert _no_nan(html)
    lq.report.save_report(html, tmp_path / "bad.html")


def test_bad_input_refused(supervised):
    run, night, frozen = supervised
    plain = lq.simulate(lq.integrator(0.4, fs=FS, n_modes=2), night.d[:1000], night.loop,
                        night.noise_var, seed=1)
    with pytest.raises(LqgDesignError, match="supervisor"):
        supervised_report(plain)
    with pytest.raises(LqgDesignError, match="frozen must be a FrozenBound"):
        supervised_summary(run, frozen=night)
    with pytest.raises(LqgDesignError, match="night must be the run's night"):
        supervised_summary(run, night=lq.scenarios.micado_night(
            duration=4.0, seed=1, equivalent_layer=True))
    with pytest.raises(LqgDesignError, match="block"):
        supervised_summary(run, frozen=frozen, block=0.0)
    for short in (0.0, 1e-4, 100.0):            # not > 0, under a frame, over the run
        with pytest.raises(LqgDesignError, match="short_block"):
            supervised_summary(run, frozen=frozen, short_block=short)
    with pytest.raises(LqgDesignError, match="loop"):
        supervised_report(run, frozen=frozen, loop=lq.Loop(1000.0, 2))
    used = Figure()
    used.subplots()
    for fig in (used, "figure"):                 # a figure already drawn in, not a figure
        with pytest.raises(LqgDesignError, match="fig must be an empty matplotlib Figure"):
            supervised_figure(run, frozen=frozen, fig=fig)


def test_figure_draws_in_the_figure_given(supervised):
    run, night, frozen = supervised
    given = Figure()
    assert supervised_figure(run, frozen=frozen, fig=given) is given
    ours = supervised_figure(run, frozen=frozen)
    assert len(given.axes) == len(ours.axes) == 4      # two modes, ratios, og
    for a, b in zip(given.axes, ours.axes, strict=True):
        assert len(a.lines) == len(b.lines)
        for la, lb in zip(a.lines, b.lines, strict=True):
            np.testing.assert_array_equal(la.get_xydata(), lb.get_xydata())


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium on this machine: install Debian's "
                    "chromium package to run the browser check")
def test_page_renders_in_a_browser_with_ink(page, tmp_path):
    assert assert_renders_with_ink(page, tmp_path) == 2


def test_controller_report_shows_the_supervisors_provenance_cards(supervised, tmp_path):
    # a controller file as `lqgdesign redesign` writes it: the design's cards from
    # controllers.save, plus the supervisor's (previous file, guard, scores, state frame)
    run, night, _ = supervised
    tel = lq.Telemetry(run.measurement[-1500:, 0], run.command[-1500:, 0], fs=FS, delay=2)
    des = lq.design(tel, orders=(8,), fudges=(1.0,), fine=False)
    path = tmp_path / "new.fits"
    lq.controllers.save(des.controller, path, design=des)
    header = dict(lq.controllers.load(path).header) | {
        "PREVSHA": "ab" * 32, "GUARD": run.updates["reason"][0], "MARGIN": 0.02,
        "GUARDLO": 0.5, "GUARDHI": 2.0, "SCORE1": 16.5, "S0FRAME": 1500}
    html = lq.report.controller_report(des.controller, loop=night.loop, header=header)
    rows = dict(tuple(r) for r in _tables(html)["inputs"][0][1:])
    assert rows["design (per mode)"] == (f"order {des.order}; horizon {des.horizon}; fudge "
                                         f"{des.fudge}")
    assert rows["replaces (SHA-256)"] == "ab" * 32
    assert rows["supervisor's guard"] == (f"{run.updates['reason'][0]} (margin 0.02); stable "
                                          "over og (0.5, 2.0)")
    assert rows["held-out score per mode"] == "16.5"
    assert rows["initial state S0"].startswith("for frame 1500 ")
    plain = lq.report.controller_report(des.controller, loop=night.loop)
    assert "supervisor's guard" not in plain and "design (per mode)" not in plain
    with pytest.raises(LqgDesignError, match="header must be a mapping"):
        lq.report.controller_report(des.controller, loop=night.loop, header=["ORDER1"])


def test_controller_report_margins_of_an_unstable_loop_are_na_with_the_reason():
    # a neighbour of the n/a rule: an integrator of gain 2.5 at a delay of 2 frames is
    # unstable (the stability limit of k / (z (z - 1)) is k = 1), whose margins are NaN
    loop = lq.Loop(FS, 2)
    ctrl = lq.integrator(2.5, fs=FS)
    (mg,) = lq.analysis.margins(ctrl, loop)
    assert not mg.stable and np.isnan(mg.phase_margin_deg)
    html = lq.report.controller_report(ctrl, loop=loop)
    rows = _tables(html)["margins"]
    # og low and high, phase margin, crossover, delay margin: n/a; the modulus margin
    # min |1 + L| is defined for any loop
    assert rows[0][1][1] == "NO" and rows[0][1][2:7] == ["n/a"] * 5
    assert float(rows[0][1][7]) == pytest.approx(mg.modulus_margin, abs=0.005)
    assert rows[1][1][0].startswith("n/a: the margins of an unstable loop")
    assert _no_nan(html) and "the nominal loop is UNSTABLE" in html
