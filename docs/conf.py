"""Sphinx configuration of the lqgdesign documentation (``sphinx-build -W docs docs/_build``)."""

from __future__ import annotations

import importlib.metadata

project = "lqgdesign"
author = "the lqgdesign developers"
release = importlib.metadata.version("lqgdesign")
version = release
copyright = "2026, the lqgdesign developers"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_generated"]
myst_heading_anchors = 3

autosummary_generate = True
autosummary_ignore_module_all = False    # document what each __all__ lists
autodoc_default_options = {"members": False}
autodoc_typehints = "none"              # the numpydoc sections state the types
numpydoc_show_class_members = False     # attributes are listed in each class docstring
numpydoc_class_members_toctree = False

html_theme = "pydata_sphinx_theme"
html_title = f"lqgdesign {release}"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
html_static_path = []
templates_path = ["_templates"]


# -- the studies' figures: their quick runs, made at build time (LQGDESIGN_DOCS_STUDIES=0
#    skips them and leaves a note instead)
def _study_figures():
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).parent
    out = here / "_generated"
    out.mkdir(exist_ok=True)
    names = ["micado_psd", "magnitude_sweep", "og_mismatch", "line_width", "bench_case",
             "astigmatism", "split_cutoff", "slow_tt_bandwidth"]
    lines = []
    for name in names:
        folder = out / "studies" / name
        if os.environ.get("LQGDESIGN_DOCS_STUDIES", "1") != "0":
            folder.mkdir(parents=True, exist_ok=True)
            subprocess.run([sys.executable, str(here.parent / "studies" / f"{name}.py"),
                            "--quick", "--output", str(folder)], check=True,
                           capture_output=True)
        pngs = sorted(folder.glob("*.png")) if folder.is_dir() else []
        lines.append(f"## {name}\n")
        lines += [f"![{name}](studies/{name}/{p.name})\n" for p in pngs] or [
            "(figures not built: LQGDESIGN_DOCS_STUDIES=0)\n"]
    (out / "studies.md").write_text("\n".join(lines))


_study_figures()


def _reexported() -> set:
    """Top-level names of classes that a stage's page documents too: their top-level pages
    are not indexed (one description per object)."""
    import inspect

    import lqgdesign

    out = set()
    for name in lqgdesign.__all__:
        obj = getattr(lqgdesign, name)
        if not inspect.isclass(obj):
            continue
        for stage in ("analysis", "controllers", "disturbances", "identify", "scenarios",
                      "telemetry", "tune"):
            if name in getattr(lqgdesign, stage).__all__:
                out.add(f"lqgdesign.{name}")
    return out


autosummary_context = {"reexported": _reexported()}
