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
cluster (refused when its scheduler does not answer within 5 s); ``"serial"``, this
process, one point after another. The workers need this toolbox and the installed
libraries ``func`` uses, not the files it comes from: ``func`` is shipped by value
(cloudpickle) together with every module of this process that is not installed (the
script run, a study or test module it imports). Cached helpers in such a module must be
plain functions (a module-level dict as the cache, filled once per worker), not
``functools.lru_cache`` wrappers, which pickle by reference to a module the workers lack.

``output`` (``.csv`` or ``.parquet``) is rewritten atomically after every point, with a
``seed`` column. It carries the sweep's identity: the function's qualified name
(``__qualname__``, without its module, so that a script run or imported is one sweep),
the grid's keys and values as given, and the seed; in the file metadata of a Parquet
file, in the sidecar ``OUTPUT.json`` of a CSV file (written before the CSV's first
version and never changed afterwards, so that the CSV is never paired with another
sweep's identity). A sweep started again with the same output skips the points already in
it, so that an interrupted sweep resumes where it stopped, only when the identities match;
otherwise it refuses, naming the difference. An existing output without an identity, with
a point twice, or with a point number or seed that is not a whole number is refused too.
A CSV file gives its result columns back with pandas' type inference; Parquet keeps the
types. A point that raises, or whose worker dies, is reported with its parameters
(:class:`SweepError`) after all others have run and been kept.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import inspect
import io
import itertools
import json
import math
import os
import re
import sys
import sysconfig
import threading
import time
from collections.abc import Mapping, Sequence
from urllib.parse import urlsplit

import numpy as np
from threadpoolctl import threadpool_limits

from . import _validate as v
from ._files import as_path, atomic_write
from .errors import LqgDesignError

__all__ = ["SWEEP_FORMATS", "SweepError", "sweep"]

#: output formats of :func:`sweep`, by file suffix
SWEEP_FORMATS = (".csv", ".parquet")

# seconds to wait for an existing cluster's scheduler: distributed's default (30 s) is long
# for a wrong address, and a scheduler that is up answers within milliseconds
_CONNECT_TIMEOUT = 5.0

# a Parquet output's identity, under this key of its file metadata; the identity's layout
_IDENTITY_KEY = b"lqgdesign.sweep"
_IDENTITY_VERSION = 1

# on a worker: the functions unpickled from their payload, by digest, so that a worker
# loads a sweep's function once and its module-level caches last for all its points
_LOADED: dict[bytes, object] = {}
# held while a function is pickled with its uninstalled modules by value (_shipped)
_SHIPPING = threading.Lock()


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

    Point ``i`` of ``n`` runs ``func(**points[i], rng=default_rng(SeedSequence(seed)
    .spawn(n)[i]))``.

    Parameters
    ----------
    func : callable
        ``func(**point, rng=numpy.random.Generator)`` returning a mapping of result
        names to scalars, or a scalar. It must accept every key of the grid and ``rng``.
        On a cluster it is shipped by value with the modules that are not installed.
    grid : mapping of str to sequence, or sequence of mappings
        The values of each parameter (their Cartesian product), or the points themselves
        (all with the same keys). Values are scalars: numbers (finite), strings, bools.
    scheduler : None, str
        None (a local cluster of processes), ``"serial"``, or a Dask scheduler address
        ``"tcp://host:port"`` (refused when it does not answer within 5 s).
    seed : int
        Root of the per-point seeds (>= 0).
    output : str or os.PathLike, optional
        A ``.csv`` or ``.parquet`` file in an existing folder: written after every point,
        with the sweep's identity (function name, grid, seed), and read to skip the points
        already done when that identity matches.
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
        take, a bad or silent scheduler, a bad output or one holding another sweep (all
        before any point runs); :class:`SweepError` when some points failed or their
        workers died (after the others ran and were written).
    """
    import pandas as pd

    points, given = _points(grid)
    _check_func(func, points[0].keys())
    seed = v.integer("seed", seed)
    if n_workers is not None:
        v.integer("n_workers", n_workers, minimum=1)
        if scheduler is not None:
            raise LqgDesignError("n_workers sets the local cluster's size: give it only with "
                                 f"scheduler=None, got scheduler={scheduler!r}")
    _check_scheduler(scheduler)
    identity = {"sweep": _IDENTITY_VERSION, "function": _function_name(func), "grid": given,
                "seed": seed}
    path, done = _resume(output, points, identity)
    seqs = np.random.SeedSequence(seed).spawn(len(points))
    todo = [i for i in range(len(points)) if i not in done]
    rows, failures = dict(done), []
    # a new CSV output gets its sidecar just before its first version (none if no point
    # succeeds); a resumed one already has the matching sidecar, left as it is
    state = {"sidecar": bool(done)}
    bar = _Progress(len(points), len(done), progress)

    def record(i, ok, value):
        if ok:
            rows[i] = {"point": i, **points[i], **value}
            if path is not None:
                _write(path, _frame(rows, pd), identity, sidecar=not state["sidecar"])
                state["sidecar"] = True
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


def _run_shipped(payload, point, seq):
    """:func:`_run_point` on a worker, of the function pickled in ``payload``."""
    key = hashlib.sha256(payload).digest()
    func = _LOADED.get(key)
    if func is None:
        import cloudpickle
        try:
            func = cloudpickle.loads(payload)
        except Exception as exc:  # noqa: BLE001 - reported as the point's failure
            return False, (f"the function could not be loaded on the worker "
                           f"({type(exc).__name__}: {exc})")
        if len(_LOADED) >= 8:                 # a long-lived worker keeps the latest sweeps'
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[key] = func
    return _run_point(func, point, seq)


def _shipped(func) -> bytes:
    """``func`` pickled for workers that have the installed packages only: the modules of
    this process that are not installed (scripts, study and test modules) go by value."""
    import cloudpickle

    # cloudpickle's by-value registry is global: two sweeps started from two threads must
    # not unregister a module while the other pickles with it (it would go by reference,
    # and a worker could not import it)
    with _SHIPPING:
        mine = [m for m in _uninstalled_modules()
                if m.__name__ not in cloudpickle.list_registry_pickle_by_value()]
        for module in mine:
            cloudpickle.register_pickle_by_value(module)
        try:
            return cloudpickle.dumps(func)
        finally:
            for module in mine:
                cloudpickle.unregister_pickle_by_value(module)


def _uninstalled_modules():
    """The top-level modules and packages of ``sys.modules`` that are neither in the
    Python installation's folders nor part of an installed distribution (an editable
    install counts as installed): a worker started elsewhere cannot import them."""
    from importlib.metadata import packages_distributions

    paths = sysconfig.get_paths()
    roots = {os.path.realpath(paths[k]) for k in ("stdlib", "platstdlib", "purelib",
                                                  "platlib")}
    installed = packages_distributions()
    found = []
    for name, module in list(sys.modules.items()):
        if "." in name or name.startswith("__") or name in installed:
            continue
        file = getattr(module, "__file__", None)
        if not isinstance(file, str) or not file.endswith(".py"):
            continue                               # built-in, extension or namespace
        real = os.path.realpath(file)
        if not any(real.startswith(root + os.sep) for root in roots):
            found.append(module)
    return found


@contextlib.contextmanager
def _client(scheduler, n_workers):
    """A Dask client, closed on exit: of a new LocalCluster of ``n_workers`` single-threaded
    worker processes (one per core for None) when ``scheduler`` is None, else of the
    cluster at the ``tcp://`` address ``scheduler`` (:func:`_connect`)."""
    from distributed import Client, LocalCluster

    if scheduler is None:
        workers = (os.cpu_count() or 1) if n_workers is None else n_workers
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster, set_as_default=False)
    else:
        cluster, client = None, _connect(scheduler)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _run_dask(func, points, seqs, todo, scheduler, n_workers, record):
    from distributed import as_completed

    with _client(scheduler, n_workers) as client:
        payload = _shipped(func)
        # one batch: the scheduler sees the whole group at once (and queues it when it is
        # larger than the cluster, instead of handing each worker several points)
        batch = client.map(_run_shipped, [payload] * len(todo), [points[i] for i in todo],
                           [seqs[i] for i in todo], pure=False)
        futures = dict(zip(batch, todo, strict=True))
        for fut in as_completed(batch, loop=client.loop):
            try:
                ok, value = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost point is a failure; others run
                ok, value = False, _lost(exc)
            record(futures[fut], ok, value)


def _connect(scheduler):
    """A client of the scheduler at ``scheduler``, or the toolbox's error within
    :data:`_CONNECT_TIMEOUT` seconds."""
    from distributed import Client

    # the address is asked who it is first: a Client built against a service that is not
    # Dask fails too, but leaves a half-made client whose clean-up prints a traceback later
    try:
        identity = asyncio.run(_identity(scheduler))
        kind = identity.get("type") if isinstance(identity, dict) else None
        if kind != "Scheduler":
            reason = f"it answered as {kind or 'something else'}, not as a Dask scheduler"
        else:
            return Client(scheduler, timeout=_CONNECT_TIMEOUT, set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - refused, unreachable, timed out, not Dask
        text = " ".join(str(exc).split())[:200]
        reason = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    raise LqgDesignError(f"scheduler {scheduler!r}: no Dask scheduler answered within "
                         f"{_CONNECT_TIMEOUT:g} s ({reason}); start one (dask scheduler) "
                         "or check the address")


async def _identity(address):
    """What the server at ``address`` says it is (Dask's ``identity`` call), within
    :data:`_CONNECT_TIMEOUT` seconds."""
    from distributed.core import rpc

    remote = rpc(address, timeout=_CONNECT_TIMEOUT)
    try:
        return await asyncio.wait_for(remote.identity(), _CONNECT_TIMEOUT)
    finally:
        await remote.close_rpc()


def _lost(exc) -> str:
    """The failure message of a point whose task raised outside ``func``."""
    from distributed import KilledWorker

    text = " ".join(str(exc).split())
    if isinstance(exc, KilledWorker):
        return ("its worker died while running it (distributed.KilledWorker; the workers' "
                "logs say why)")
    return f"{type(exc).__name__}: {text}"


def _check_scheduler(scheduler):
    if scheduler in (None, "serial"):
        return
    if isinstance(scheduler, str) and scheduler.startswith("tcp://"):
        try:
            parts = urlsplit(scheduler)
            port = parts.port
        except ValueError:                               # e.g. 'tcp://[::1': no address
            parts, port = None, None
        if parts is not None and parts.hostname and port and not (
                parts.path or parts.query or parts.fragment or parts.username):
            return
    raise LqgDesignError(
        f"scheduler must be None (a local cluster), 'serial' or a 'tcp://host:port' "
        f"address (a host and a port 1 to 65535), got {scheduler!r}")


def _points(grid) -> tuple[list[dict], object]:
    """The grid's points, checked, in order, and the grid as given (with plain scalars)."""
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
        given = dict(zip(keys, values, strict=True))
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
        given = [dict(p) for p in points]
    else:
        raise LqgDesignError("grid must be a mapping of parameter -> values or a sequence of "
                             f"points, got {type(grid).__name__}")
    for k in keys:
        if not isinstance(k, str) or not k.isidentifier() or k in ("rng", "point"):
            raise LqgDesignError(f"grid keys must be identifiers other than 'rng' and "
                                 f"'point', got {k!r}")
    return points, given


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


def _function_name(func) -> str:
    """The identity's name of ``func``: its ``__qualname__`` (a callable object's type's)."""
    name = getattr(func, "__qualname__", None)
    return name if isinstance(name, str) else type(func).__qualname__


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


def _sidecar(path) -> str:
    """The identity file of a CSV output: ``OUTPUT.json`` beside it."""
    return path + ".json"


def _identity_text(identity) -> str:
    return json.dumps(identity, indent=1) + "\n"


def _write(path, frame, identity, *, sidecar):
    """The output's new version (with its identity: the sidecar first when asked)."""
    frame = frame.copy()
    frame.insert(1, "seed", identity["seed"])
    if _format(path) == ".csv":
        if sidecar:
            text = _identity_text(identity).encode()
            atomic_write(_sidecar(path), lambda f: f.write(text))
        atomic_write(path, lambda f: f.write(frame.to_csv(index=False).encode()))
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(frame, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[_IDENTITY_KEY] = _identity_text(identity).encode()
        buf = io.BytesIO()
        pq.write_table(table.replace_schema_metadata(meta), buf)
        atomic_write(path, lambda f: f.write(buf.getvalue()))


def _resume(output, points, identity):
    """``(path, {point: row})`` of the points already in ``output``, after checking that
    it holds this sweep (see the module docstring); everything before any point runs."""
    if output is None:
        return None, {}
    path = as_path(output, "output")
    ext = _format(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise LqgDesignError(f"output {path!r}: its folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise LqgDesignError(f"output {path!r}: its folder {folder!r} is not writable")
    if os.path.isdir(path) or (ext == ".csv" and os.path.isdir(_sidecar(path))):
        raise LqgDesignError(f"output {path!r} (or its sidecar {_sidecar(path)!r}) is a "
                             "folder: give a file name")
    if not os.path.exists(path):
        return path, {}
    import pandas as pd

    stored = _stored_identity(path, ext)
    diff = _difference(stored, identity)
    if diff:
        raise LqgDesignError(f"output {path!r} holds another sweep ({diff}): it is not "
                             "resumed; give another output file, or this sweep's function, "
                             "grid and seed")
    try:
        if ext == ".csv":
            old = pd.read_csv(path)
            # the values as written, for exact checks ("01" stays "01", "" stays blank)
            text = pd.read_csv(path, dtype=str, keep_default_na=False)
        else:
            import pyarrow.parquet as pq
            old = text = pq.read_table(path).to_pandas()
    except Exception as exc:  # noqa: BLE001 - any unreadable file gets the toolbox's error
        reason = " ".join(str(exc).split())
        raise LqgDesignError(f"output {path!r} exists but cannot be read to resume: "
                             f"{reason}") from None
    keys = list(points[0])
    missing = [c for c in ("point", "seed", *keys) if c not in old.columns]
    if missing:
        raise LqgDesignError(f"output {path!r} lacks the column(s) {missing} of a sweep of "
                             f"{keys}: it is not resumed")
    done, where = {}, {}
    for r, (row, raw) in enumerate(zip(old.to_dict("records"), text.to_dict("records"),
                                       strict=True)):
        line = f"line {r + 2}" if ext == ".csv" else f"row {r}"   # CSV: after its header
        i = _whole(path, line, "point", raw["point"])
        s = _whole(path, line, "seed", raw["seed"])
        if s != identity["seed"]:
            raise LqgDesignError(f"output {path!r} {line}: seed {s}, not the seed "
                                 f"{identity['seed']} of its identity: it is not resumed")
        if i >= len(points):
            raise LqgDesignError(f"output {path!r} {line}: point {i} is beyond this grid's "
                                 f"{len(points)} points (0 to {len(points) - 1})")
        if i in where:
            raise LqgDesignError(f"output {path!r} holds point {i} twice ({where[i]} and "
                                 f"{line}): it is not resumed")
        if any(_differs(raw[k], points[i][k]) for k in keys):
            raise LqgDesignError(f"output {path!r} {line}: point {i} has other parameters "
                                 f"than this grid's {points[i]}: it is not resumed")
        where[i] = line
        row.pop("seed")
        done[i] = {**row, "point": i, **points[i]}
    return path, done


def _stored_identity(path, ext):
    """The identity an existing output carries (refused when it has none)."""
    if ext == ".csv":
        side = _sidecar(path)
        if not os.path.isfile(side):
            raise LqgDesignError(f"output {path!r} has no sweep identity (no {side!r} beside "
                                 "it): it is not resumed; give another output file, or "
                                 "remove it to start again")
        try:
            with open(side, encoding="utf-8") as f:
                return json.load(f)
        except (OSError, ValueError) as exc:
            reason = " ".join(str(exc).split())
            raise LqgDesignError(f"output {path!r}: its identity {side!r} cannot be read "
                                 f"({reason}): it is not resumed") from None
    import pyarrow.parquet as pq
    try:
        meta = pq.read_schema(path).metadata or {}
    except Exception as exc:  # noqa: BLE001 - any unreadable file gets the toolbox's error
        reason = " ".join(str(exc).split())
        raise LqgDesignError(f"output {path!r} exists but cannot be read to resume: "
                             f"{reason}") from None
    if _IDENTITY_KEY not in meta:
        raise LqgDesignError(f"output {path!r} has no sweep identity (no "
                             f"{_IDENTITY_KEY.decode()!r} in its metadata): it is not "
                             "resumed; give another output file, or remove it to start again")
    try:
        return json.loads(meta[_IDENTITY_KEY])
    except ValueError:
        raise LqgDesignError(f"output {path!r}: its identity cannot be read: it is not "
                             "resumed") from None


def _canonical(x) -> str:
    """JSON text, order kept: ``True``, ``1`` and ``1.0`` differ, as they may for func."""
    return json.dumps(x)


def _short(x, limit=80) -> str:
    text = repr(x)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _difference(stored, identity) -> str | None:
    """What differs between a stored identity and this sweep's, in words (None: nothing)."""
    if not isinstance(stored, dict) or stored.get("sweep") != _IDENTITY_VERSION \
            or not {"function", "grid", "seed"} <= stored.keys():
        return "its identity is not one this toolbox writes"
    for field in ("function", "seed"):
        if _canonical(stored[field]) != _canonical(identity[field]):
            return f"{field} {stored[field]!r} there, {identity[field]!r} here"
    old, new = stored["grid"], identity["grid"]
    if _canonical(old) == _canonical(new):
        return None
    if isinstance(old, dict) and isinstance(new, dict):
        if list(old) != list(new):
            return f"grid keys {list(old)} there, {list(new)} here"
        k = next(k for k in new if _canonical(old[k]) != _canonical(new[k]))
        return f"grid[{k!r}] {_short(old[k])} there, {_short(new[k])} here"
    if isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            return f"{len(old)} grid points there, {len(new)} here"
        j = next(j for j in range(len(new)) if _canonical(old[j]) != _canonical(new[j]))
        return f"grid point {j} {_short(old[j])} there, {_short(new[j])} here"

    def kind(g):
        return "a mapping of values" if isinstance(g, dict) else "a list of points"
    return f"grid given as {kind(old)} there, as {kind(new)} here"


def _whole(path, line, column, raw) -> int:
    """A point number or seed read back from an output: a whole number >= 0."""
    if isinstance(raw, str):
        if re.fullmatch(r"[0-9]+", raw.strip()):
            return int(raw)
    elif isinstance(raw, (int, np.integer)) and not isinstance(raw, (bool, np.bool_)) \
            and raw >= 0:
        return int(raw)
    raise LqgDesignError(f"output {path!r} {line}: {column} must be a whole number >= 0, "
                         f"got {raw!r}: it is not resumed")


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
