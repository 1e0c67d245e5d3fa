"""The options of the studies that run on ``lqgdesign.sweep`` (shared, not a study):
``--scheduler`` and ``--workers``, and the scheduler they give."""

from __future__ import annotations


def add_sweep_options(parser) -> None:
    """``--scheduler`` (serial, or an existing cluster's address) and ``--workers``."""
    parser.add_argument("--scheduler", default=None,
                        help="'serial', or a Dask scheduler's tcp://host:port address "
                             "(default: a local cluster; serial with --quick)")
    parser.add_argument("--workers", type=int, default=None,
                        help="workers of the local cluster (default: one per core)")


def scheduler(args):
    """The sweep's scheduler: the one given; else serial for ``--quick`` without
    ``--workers``; else a local cluster (None)."""
    if args.scheduler is not None:
        return args.scheduler
    return "serial" if args.quick and args.workers is None else None
