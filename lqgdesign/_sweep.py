"""Parameter sweeps on a distributed engine (Dask), reproducible point by point.

A sweep runs ``func(**point, rng=generator)`` at every point of a grid. The points are
numbered in grid order (the Cartesian product of a mapping of value lists, the last key
varying fastest, or an explicit list of points), and point ``i`` draws its randomness
from ``numpy.random.default_rng(numpy.random.SeedSequence(seed).spawn(n)[i])``: its result
does not depend on where or in which order it runs, so a sweep gives the same numbers on
any scheduler and any number of workers, given the same machine and libraries: every
point runs its BLAS on one thread, serially as on the local cluster's single-threaded
workers (an existing cluster must run one thread per worker for this to hold). ``func`` returns a
mapping of result names to scalars (or one scalar, the column ``value``).

Schedulers: None, a ``dask.distributed.LocalCluster`` of processes on this machine (one
single-threaded worker per core, or ``n_workers``); ``"tcp://host:port"``, an existing
cluster; ``"serial"``, this process, one point after another.

``output`` (``.csv`` or ``.parquet``) is rewritten atomically after every point, with a
``seed`` column; a sweep started again with the same output skips the points already in it
(same number, same parameters, same seed), so an interrupted sweep resumes where it
stopped. A CSV file gives its result columns back with pandas' type inference; Parquet
keeps the types. A point that raises is
reported with its parameters after all others have run and been kept.
"""

from __future__ import annotations

import inspect
import io
import itertools
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from . import _validate as v
from ._files import atomic_write
from .errors import LqgDesignError

__all__ = ["SWEEP_FORMATS", "SweepError", "sweep"]

#: output formats of :func:`sweep`, by file suffix
SWEEP_FORMATS = (".csv", ".parquet")


class SweepError(LqgDesignError):
    """Some points of a sweep failed; ``results`` holds the others, ``failures`` the failed
    points as ``(point, parameters, error message)``."""

    def __init__(self, message, results, failures):
        super().__init__(message)
        self.results = results
        self.failures = failures


def sweep(func, grid, *, scheduler=None, seed=0, output=None, n_workers=None,
          progress: bool = True):
    """Run ``func`` at every point of ``grid`` (see the module docstring).

    Parameters
    ----------
    func : callable
        ``func(**point, rng=numpy.random.Generator)`` returning a mapping of result
        names to scalars, or a scalar. It must accept every key of the grid and ``rng``,
        and be importable by the workers (or defined in the script run).
    grid : mapping of str to sequence, or sequence of mappings
        The values of each parameter (their Cartesian product), or the points themselves
        (all with the same keys). Values are scalars: numbers (finite), strings, bools.
    scheduler : None, str
        None (a local cluster of processes), ``"serial"``, or a Dask scheduler address.
    seed : int
        Root of the per-point seeds (>= 0).
    output : str or os.PathLike, optional
        A ``.csv`` or ``.parquet`` file: written after every point, and read to skip the
        points already done.
    n_workers : int, optional
        Workers of the local cluster (>= 1; default one per core).
    progress : bool
        Show a progress bar on standard error.

    Returns
    -------
    pandas.DataFrame
        One row per point, in point order: ``point``, the parameters, the results.

    Raises
    ------
    LqgDesignError
        For an empty grid, a non-finite or non-scalar value, a key that ``func`` does not
        take, a bad scheduler or output; :class:`SweepError` when some points failed
        (after the others ran and were written).
    """
    import pandas as pd

    points = _points(grid)
    _check_func(func, points[0].keys())
    seed = v.integer("seed", seed)
    if n_workers is not None:
        v.integer("n_workers", n_workers, minimum=1)
        if scheduler is not None:
            raise LqgDesignError("n_workers sets the local cluster's size: give it only with "
                                 f"scheduler=None, got scheduler={scheduler!r}")
    if scheduler not in (None, "serial") and not (isinstance(scheduler, str)
                                                   and scheduler.startswith("tcp://")):
        raise LqgDesignError(
            f"scheduler must be None (a local cluster), 'serial' or a 'tcp://host:port' "
            f"address, got {scheduler!r}")
    path, done = _resume(output, points, seed)
    seqs = np.random.SeedSequence(seed).spawn(len(points))
    todo = [i for i in range(len(points)) if i not in done]
    rows, failures = dict(done), []
    bar = _Progress(len(points), len(done), progress)

    def record(i, ok, value):
        if ok:
            rows[i] = {"point": i, **points[i], **value}
            if path is not None:
                _write(path, _frame(rows, pd), seed)
        else:
            failures.append((i, dict(points[i]), value))
        bar.step()

    if todo:
        if scheduler == "serial":
            for i in todo:
                record(i, *_run_point(func, points[i], seqs[i]))
        else:
            _run_dask(func, points, seqs, todo, scheduler, n_workers, record)
    bar.close()
    frame = _frame(rows, pd)
    if failures:
        lines = [f"point {i} {params}: {msg}" for i, params, msg in sorted(failures)]
        raise SweepError(f"{len(failures)} of {len(points)} sweep points failed (the others "
                         "are kept" + (f" in {path}" if path else "") + "):\n  "
                         + "\n  ".join(lines), frame, sorted(failures))
    return frame


def _run_point(func, point, seq):
    """``(True, result)`` or ``(False, error message)``: the body of every point's task.

    BLAS runs on one thread, wherever the point runs: a multi-threaded BLAS may sum in
    another order and change the last bits (``design()`` then picks another candidate).
    """
    try:
        with threadpool_limits(limits=1):
            value = func(**point, rng=np.random.default_rng(seq))
        return True, _result_row(value, point)
    except Exception as exc:  # noqa: BLE001 - a failing point is reported, the rest run on
        return False, f"{type(exc).__name__}: {exc}"


def _run_dask(func, points, seqs, todo, scheduler, n_workers, record):
    from distributed import Client, LocalCluster, as_completed

    if scheduler is None:
        workers = (os.cpu_count() or 1) if n_workers is None else n_workers
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        cluster, client = None, Client(scheduler)
    try:
        futures = {client.submit(_run_point, func, points[i], seqs[i], pure=False): i
                   for i in todo}
        for fut in as_completed(list(futures)):
            record(futures[fut], *fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _points(grid) -> list[dict]:
    """The grid's points, checked, in order."""
    if isinstance(grid, Mapping):
        if not grid:
            raise LqgDesignError("grid must not be empty: give at least one parameter")
        keys = list(grid)
        values = []
        for k in keys:
            vals = grid[k]
            if isinstance(vals, (str, bytes)) or not isinstance(vals, (Sequence, np.ndarray)):
                raise LqgDesignError(f"grid[{k!r}] must be a sequence of values, got {vals!r}")
            if len(vals) == 0:
                raise LqgDesignError(f"grid[{k!r}] must hold at least one value")
            values.append([_scalar(k, x) for x in vals])
        points = [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*values)]
    elif isinstance(grid, Sequence) and not isinstance(grid, (str, bytes)):
        if len(grid) == 0:
            raise LqgDesignError("grid must not be empty: give at least one point")
        points = []
        for j, p in enumerate(grid):
            if not isinstance(p, Mapping) or not p:
                raise LqgDesignError(f"grid[{j}] must be a non-empty mapping of parameters")
            points.append({k: _scalar(k, x) for k, x in p.items()})
        keys = list(points[0])
        for j, p in enumerate(points):
            if list(p) != keys:
                raise LqgDesignError(f"grid[{j}] has keys {list(p)}; every point must have "
                                     f"the keys of grid[0], {keys}")
    else:
        raise LqgDesignError("grid must be a mapping of parameter -> values or a sequence of "
                             f"points, got {type(grid).__name__}")
    for k in keys:
        if not isinstance(k, str) or not k.isidentifier() or k in ("rng", "point"):
            raise LqgDesignError(f"grid keys must be identifiers other than 'rng' and "
                                 f"'point', got {k!r}")
    return points


def _scalar(key, x):
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        if not math.isfinite(x):
            raise LqgDesignError(f"grid[{key!r}] values must be finite, got {x!r}")
        return float(x)
    if isinstance(x, str):
        return x
    raise LqgDesignError(f"grid[{key!r}] values must be numbers, strings or bools, got {x!r}")


def _check_func(func, keys):
    if not callable(func):
        raise LqgDesignError(f"func must be callable, got {func!r}")
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return
    params = sig.parameters
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return
    missing = [k for k in (*keys, "rng") if k not in params]
    if missing:
        raise LqgDesignError(f"func takes no parameter(s) {missing}: the grid's keys and "
                             "'rng' must be parameters of func")


def _result_row(value, point):
    """The result columns of one point: scalars, under names that are not parameters."""
    if not isinstance(value, Mapping):
        value = {"value": value}
    row = {}
    for k, x in value.items():
        if isinstance(x, np.generic):
            x = x.item()
        if not isinstance(x, (int, float, str, bool)) and x is not None:
            raise LqgDesignError(f"func must return scalars, got {k!r} = {x!r}")
        if str(k) in point or str(k) in ("point", "seed"):
            raise LqgDesignError(f"func returned {k!r}, which names a parameter or the "
                                 "'point'/'seed' column: rename the result")
        row[str(k)] = x
    return row


def _frame(rows, pd):
    return pd.DataFrame([rows[i] for i in sorted(rows)])


def _format(path):
    ext = os.path.splitext(path)[1].lower()
    if ext not in SWEEP_FORMATS:
        raise LqgDesignError(f"output must end in one of {SWEEP_FORMATS}, got {path!r}")
    return ext


def _write(path, frame, seed):
    frame = frame.copy()
    frame.insert(1, "seed", seed)
    if _format(path) == ".csv":
        atomic_write(path, lambda f: f.write(frame.to_csv(index=False).encode()))
    else:
        buf = io.BytesIO()
        frame.to_parquet(buf, index=False)
        atomic_write(path, lambda f: f.write(buf.getvalue()))


def _resume(output, points, seed):
    """``(path, {point: row})`` of the points already in ``output``."""
    if output is None:
        return None, {}
    path = os.fspath(output)
    ext = _format(path)
    if not os.path.exists(path):
        return path, {}
    import pandas as pd
    try:
        if ext == ".csv":
            old = pd.read_csv(path)
            # the parameters as written, for an exact comparison ("01" stays "01")
            text = pd.read_csv(path, dtype=str, keep_default_na=False)
        else:
            old = text = pd.read_parquet(path)
    except Exception as exc:  # noqa: BLE001 - any unreadable file gets the toolbox's error
        raise LqgDesignError(f"output {path!r} exists but cannot be read to resume: "
                             f"{exc}") from None
    keys = list(points[0])
    if any(k not in old.columns for k in ("point", "seed", *keys)):
        raise LqgDesignError(f"output {path!r} is not a sweep of these parameters: it has "
                             f"columns {list(old.columns)}, needs 'point', 'seed' and {keys}")
    done = {}
    for row, raw in zip(old.to_dict("records"), text.to_dict("records"), strict=True):
        i = int(row["point"])
        if int(row["seed"]) != seed:
            raise LqgDesignError(f"output {path!r} was made with seed {int(row['seed'])}, "
                                 f"not {seed}: use another output file")
        if not 0 <= i < len(points) or any(_differs(raw[k], points[i][k]) for k in keys):
            raise LqgDesignError(f"output {path!r} holds point {i} with other parameters "
                                 "than this grid's: use another output file")
        row.pop("seed")
        done[i] = {**row, "point": i, **points[i]}
    return path, done


def _differs(stored, wanted) -> bool:
    """True when a parameter read back from an output file (CSV text, or a Parquet value)
    is not the grid's value."""
    if isinstance(stored, str) and not isinstance(wanted, str):
        try:
            return (stored != str(wanted)) if isinstance(wanted, bool) else \
                float(stored) != float(wanted)
        except ValueError:
            return True
    if isinstance(wanted, bool):
        return bool(stored) != wanted
    if isinstance(wanted, (int, float)):
        return not isinstance(stored, (int, float, np.number)) or float(stored) != wanted
    return str(stored) != wanted


class _Progress:
    """A text progress bar on standard error (redrawn in place on a terminal)."""

    def __init__(self, total, done, enabled):
        self.total, self.done, self.enabled = total, done, enabled
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.shown = -1
        self._draw()

    def step(self):
        self.done += 1
        self._draw()

    def _draw(self):
        if not self.enabled:
            return
        pct = int(100 * self.done / self.total)
        if not self.tty and pct // 10 == self.shown // 10 and self.done < self.total:
            return
        self.shown = pct
        full = int(30 * self.done / self.total)
        line = (f"[sweep] |{'#' * full}{'.' * (30 - full)}| {self.done}/{self.total} points "
                f"{time.perf_counter() - self.t0:.0f} s")
        sys.stderr.write(("\r" + line) if self.tty else (line + "\n"))
        sys.stderr.flush()

    def close(self):
        if self.enabled and self.tty:
            sys.stderr.write("\n")
            sys.stderr.flush()
