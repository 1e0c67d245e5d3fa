"""Sweeps on a real, external Dask cluster: ``dask scheduler`` and ``dask worker`` started as
processes in a temporary folder, with the installed toolbox and not the studies' scripts.

The studies' point functions come from scripts that such workers cannot import; the
sweep must give the serial run's numbers there, and a worker that dies must be one failed
point, the others kept.
"""

from __future__ import annotations

import importlib
import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import lqgdesign as lq

STUDIES = Path(__file__).parents[1] / "studies"
START_TIMEOUT = 60.0       # s for the scheduler and both workers to be up on a loaded machine


def _tail(path, n=15):
    try:
        return "\n".join(Path(path).read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


def _stop(proc):
    """Stop a process this test started and its children (its own process group)."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=10)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    # a worker's children may outlive a parent that exited first
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """The address of a scheduler (on a free port) with two single-threaded workers."""
    folder = tmp_path_factory.mktemp("cluster")
    env = {k: x for k, x in os.environ.items() if k != "PYTHONPATH"}
    env.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               # the dying-worker test: a task whose worker dies is not retried elsewhere, and
               # a worker holds only the task it runs (a group of more than twice the
               # cluster's threads is queued on the scheduler), so that none dies with it
               DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0",
               DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")
    procs = []

    def start(name, *args):
        log = open(folder / f"{name}.log", "wb")          # noqa: SIM115 - closed below
        procs.append((subprocess.Popen([sys.executable, "-m", "dask", *args], cwd=folder,
                                       env=env, stdout=log, stderr=subprocess.STDOUT,
                                       start_new_session=True), log))

    def fail(what):
        pytest.fail(f"{what} within {START_TIMEOUT:g} s; scheduler log:\n"
                    f"{_tail(folder / 'scheduler.log')}\nworker log:\n"
                    f"{_tail(folder / 'worker.log')}")

    from distributed import Client

    try:
        info = folder / "scheduler.json"
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", "0",
              "--no-dashboard", "--scheduler-file", str(info))
        deadline = time.monotonic() + START_TIMEOUT
        address = None
        while address is None:
            try:
                address = json.loads(info.read_text())["address"]
            except (OSError, ValueError, KeyError):    # not written yet, or half written
                if time.monotonic() > deadline or procs[0][0].poll() is not None:
                    fail("no scheduler address")
                time.sleep(0.1)
        start("worker", "worker", address, "--nworkers", "2", "--nthreads", "1",
              "--no-dashboard")
        with Client(address, timeout=START_TIMEOUT, set_as_default=False) as client:
            try:
                client.wait_for_workers(2, timeout=max(deadline - time.monotonic(), 1.0))
            except TimeoutError:
                fail("not two workers")
            # what the point functions come from is not importable there
            assert set(client.run(importlib.util.find_spec, "magnitude_sweep").values()) \
                == {None}
        yield address
    finally:
        for proc, log in reversed(procs):
            _stop(proc)
            log.close()


@pytest.fixture(scope="module")
def studies():
    """The studies' modules, imported by name (as line_width imports magnitude_sweep)."""
    sys.path.insert(0, str(STUDIES))
    try:
        return {name: importlib.import_module(name)
                for name in ("magnitude_sweep", "bench_case", "line_width", "lqg_parameters")}
    finally:
        sys.path.remove(str(STUDIES))


def _sweeps(studies):
    """(function, grid, seed) of a small sweep of every study's point function: each kind
    of helper (a cached one, one from another script) once."""
    ms, bc = studies["magnitude_sweep"], studies["bench_case"]
    return [
        # the cached high-order PSDs (an lru_cache helper before issue 16)
        (ms.high_order_point, {"magnitude": [11.25, 15.25], "quick": [True]}, 1),
        (ms.tip_tilt_point, {"case": ["atm"], "magnitude": [13.25], "controller": ["LQG"],
                             "quick": [True]}, 2),
        # vibration_ratio (an lru_cache helper before issue 16) in the vibrations case
        (bc.bench_point, [{"case": "atm+windshake+vibrations", "line_fraction": 0.3,
                           "vibration_scale": 0.1, "design_lqg": False, "quick": True}], 8),
        # a point function of a script that imports another script
        (studies["line_width"].damping_point, {"damping": [1e-3], "quick": [True]}, 3),
        (studies["lqg_parameters"].case_point, {"case": ["atm"], "magnitude": [13.25],
                                                "quick": [True]}, 6),
    ]


def test_study_point_functions_give_the_serial_numbers_on_an_external_cluster(cluster,
                                                                              studies):
    sweeps = _sweeps(studies)
    # the cluster's sweeps run while this process runs the serial ones (same numbers
    # whatever the load: each point has its seed and one BLAS thread)
    with ThreadPoolExecutor(len(sweeps)) as pool:
        remote = [pool.submit(lq.sweep, f, g, scheduler=cluster, seed=s, progress=False)
                  for f, g, s in sweeps]
        serial = [lq.sweep(f, g, scheduler="serial", seed=s, progress=False)
                  for f, g, s in sweeps]
        for (func, _, _), ours, theirs in zip(sweeps, serial, remote, strict=True):
            theirs = theirs.result()
            # design times (lqg_parameters' tip_s, tilt_s) are the one thing that may differ
            timed = [c for c in ours.columns if c.endswith("_s")]
            # the same code and libraries, one BLAS thread each: equal to rounding (numpy's
            # vectorised reductions may round the last bit differently with the arrays'
            # memory alignment, which differs between processes); integers exactly
            pd.testing.assert_frame_equal(theirs.drop(columns=timed), ours.drop(columns=timed),
                                          check_exact=False, rtol=1e-12, atol=0,
                                          obj=func.__qualname__)
    # the numbers are the studies' (not, say, all NaN): a fainter star, a larger residual
    assert serial[0]["ho_rms_nm"].is_monotonic_increasing
    assert (serial[1]["tt_rms_mas"] > 0).all() and serial[4]["tip_order"].isin([4, 8]).all()


def _dies_at_two(k, rng):
    if k == 2:
        os._exit(3)                       # the worker process dies, as on an out-of-memory kill
    return {"double": 2 * k, "draw": float(rng.standard_normal())}


def test_a_worker_that_dies_is_a_failed_point_and_the_others_are_kept(cluster, tmp_path):
    path = tmp_path / "out.csv"
    grid = {"k": [0, 1, 2, 3, 4, 5]}             # more than 4 tasks: queued, one per worker
    with pytest.raises(lq.SweepError, match=r"1 of 6 sweep points failed") as info:
        lq.sweep(_dies_at_two, grid, scheduler=cluster, output=path, progress=False)
    (point, params, message), = info.value.failures
    assert (point, params) == (2, {"k": 2}) and message.startswith("its worker died")
    # the others ran, each with its own seed, and were written
    seqs = np.random.SeedSequence(0).spawn(6)
    kept = [0, 1, 3, 4, 5]
    draws = [np.random.default_rng(seqs[i]).standard_normal() for i in kept]
    for table in (info.value.results, pd.read_csv(path)):
        assert table["point"].tolist() == kept
        assert table["double"].tolist() == [2 * k for k in kept]
        assert table["draw"].tolist() == draws
