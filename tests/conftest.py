"""Shared fixtures: the independent reference values of the loop convention, and the
studies' scripts loaded as modules."""

from __future__ import annotations

import importlib.util
import json
import os
import sys
from pathlib import Path

# One BLAS thread per test process: pytest-xdist runs a worker on every CPU, and each
# worker's OpenBLAS threads would oversubscribe the cores (on two cores the whole suite took
# 1.7 times as long with two threads per worker). Set before numpy loads its BLAS, so that
# the processes the tests start (the command line, Dask workers) inherit it; when any of
# these is given in the environment, none is set (OpenBLAS reads its own before OMP's).
_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_GIVEN = [v for v in _THREADS if v in os.environ]
if not _GIVEN:
    os.environ.update(dict.fromkeys(_THREADS, "1"))

import numpy as np  # noqa: E402  (after the thread setting above)
import pytest  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

import lqgdesign as lq  # noqa: E402

if not _GIVEN:
    threadpool_limits(limits=1)        # in case a plugin loaded numpy before this file

REFERENCE = Path(__file__).parent / "data" / "reference_loop_cases.json"


@pytest.fixture(scope="session")
def reference():
    with open(REFERENCE) as fh:
        return json.load(fh)


def reference_model(case) -> lq.DisturbanceModel:
    return lq.DisturbanceModel(*(np.array(case["model"][k]) for k in "ABCD"), fs=case["fs"])


@pytest.fixture(scope="session")
def load_study():
    """``load_study(name)``: the script ``studies/NAME.py`` as a module (its folder on the
    path while it loads, for the helpers it imports beside it)."""
    def load(name):
        path = Path(__file__).parents[1] / "studies" / f"{name}.py"
        sys.path.insert(0, str(path.parent))
        try:
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        finally:
            sys.path.remove(str(path.parent))
        return module

    return load
