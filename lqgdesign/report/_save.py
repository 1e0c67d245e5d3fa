"""Writing figures and tables to files, atomically."""

from __future__ import annotations

import csv
import io
import os

from .._files import atomic_write

__all__ = ["save_csv", "save_figure"]


def save_figure(fig, path, *, dpi=None) -> None:
    """Write a matplotlib figure atomically; the format follows the suffix (default PNG).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or os.PathLike
        Target file; its suffix (``.png``, ``.svg``, ``.pdf``, ...) picks the format.
    dpi : float, optional
        Resolution of raster formats (default: the figure's).
    """
    ext = os.path.splitext(os.fspath(path))[1].lstrip(".").lower() or "png"
    atomic_write(path, lambda f: fig.savefig(f, format=ext, dpi=dpi or "figure"))


def save_csv(rows, path, *, header) -> None:
    """Write a table as CSV (UTF-8, one header row) atomically: never half written.

    Parameters
    ----------
    rows : iterable of sequences
        The table's rows.
    path : str or os.PathLike
        Target file.
    header : sequence of str
        Column names.
    """
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(header)
    writer.writerows(rows)
    atomic_write(path, lambda f: f.write(text.getvalue().encode()))
