"""The HTML report in a real browser: headless Chromium renders it, every figure has ink, and it
prints to PDF. Skipped, with the reason, where Chromium is not installed (Debian: the
``chromium`` package; ``.ci/run`` installs it when it can)."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest
from matplotlib import image

import lqgdesign as lq
import lqgdesign.report
from lqgdesign.controllers import split_filter, with_split

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser",
                                                "google-chrome")) if p), None)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium on this machine: "
                                "install Debian's chromium package to run the browser check")
WIDTH = 1200
# flags for a headless run as root on a machine without network or display
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--force-device-scale-factor=1"]
BOXES = """<script>
const out = document.createElement("pre"); out.id = "boxes";
out.textContent = JSON.stringify({height: document.documentElement.scrollHeight,
  figures: [...document.querySelectorAll("figure")].map(f => {
    const r = f.getBoundingClientRect();
    return [r.left, r.top + window.scrollY, r.width, r.height]; })});
document.body.appendChild(out);
</script></body>"""


def _chromium(tmp_path, *args):
    profile = tmp_path / "profile"
    cmd = [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


@pytest.fixture(scope="module", params=["two modes, split", "one mode"])
def page(request, tmp_path_factory):
    """The report of a split two-mode controller (seven figures, strokes included), and of a
    one-mode controller designed on 1-D telemetry (six)."""
    sc = lq.scenarios.micado(duration=12.0, seed=2)
    one = request.param == "one mode"
    d, nv = (sc.d[:, 0], sc.noise_var[0]) if one else (sc.d, sc.noise_var)
    run = lq.simulate(lq.integrator(0.3, fs=500.0, n_modes=1 if one else 2), d, sc.loop, nv,
                      seed=3)
    tel = lq.Telemetry.from_simulation(run, sc.loop)
    hyb = lq.tune.design_hybrid(tel, lqg_modes=[0], orders=(8, 16), fudges=(1.0, 10.0),
                                fine=False)
    ctrl = hyb.controller if one else with_split(hyb.controller, split_filter(10.0, fs=500.0))
    html = lq.report.controller_report(ctrl, loop=sc.loop, telemetry=tel, design=hyb,
                                       source="int.fits")
    path = tmp_path_factory.mktemp("report") / "report.html"
    lq.report.save_report(html, path)
    return path, 6 if one else 7


def assert_renders_with_ink(html: str, tmp_path) -> int:
    """Render ``html`` in Chromium at WIDTH: every ``<figure>`` is laid out at full size and
    drawn (dark lines and text, coloured curves) in a screenshot of the whole page. The boxes
    are measured at the screenshot's width (the default window is narrower, where text wraps
    differently). Returns the number of figures."""
    page, probe = tmp_path / "page.html", tmp_path / "probe.html"
    page.write_text(html)
    probe.write_text(html.replace("</body>", BOXES, 1))
    dom = _chromium(tmp_path, "--dump-dom", f"--window-size={WIDTH},1000", probe.as_uri())
    assert dom.returncode == 0, dom.stderr[-2000:]
    boxes = json.loads(dom.stdout.split('<pre id="boxes">')[1].split("</pre>")[0])
    assert len(boxes["figures"]) == html.count("<figure>")
    height = int(boxes["height"]) + 10
    shot = tmp_path / "page.png"
    res = _chromium(tmp_path, f"--screenshot={shot}", f"--window-size={WIDTH},{height}",
                    page.as_uri())
    assert res.returncode == 0 and shot.exists(), res.stderr[-2000:]
    img = image.imread(shot)[..., :3]
    assert img.shape[0] >= height - 10 and img.std() > 0.05          # the page is not blank
    for left, top, w, h in boxes["figures"]:
        assert w > 400 and h > 150                                    # laid out at full size
        crop = img[int(top):int(top + h), int(left):int(left + w)]
        dark = np.mean(crop.mean(axis=2) < 0.5)                       # lines, text, markers
        colour = np.mean(np.ptp(crop, axis=2) > 0.2)                  # coloured curves
        assert crop.std() > 0.05 and dark > 0.002 and colour > 0.001, (top, dark, colour)
    return len(boxes["figures"])


def test_every_figure_renders_with_ink(page, tmp_path):
    page, n_figures = page
    assert assert_renders_with_ink(page.read_text(), tmp_path) == n_figures


def test_prints_to_pdf(page, tmp_path):
    page, _ = page
    pdf = tmp_path / "report.pdf"
    res = _chromium(tmp_path, f"--print-to-pdf={pdf}", "--no-pdf-header-footer", page.as_uri())
    assert res.returncode == 0 and pdf.exists(), res.stderr[-2000:]
    data = pdf.read_bytes()
    assert data[:5] == b"%PDF-" and data.count(b"/Type /Page") >= 3 and len(data) > 50_000
