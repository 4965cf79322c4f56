"""The report's figures, tables and texts, each written as one output file atomically.

They go through ``gmctl.files.write_atomic``: a temporary file of a name no one else has (never
someone's link) beside the target, flushed and renamed onto it, so a reader never sees half a file
and a failure leaves nothing behind. A report rewrites its files on every run.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Iterable, Sequence

from matplotlib.figure import Figure

from gmctl.files import write_atomic


def save_figure(fig: Figure, path: Path, dpi: int) -> Path:
    """``fig`` as ``path``, in the format its suffix names (``.png``, ``.svg``).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : Path
    dpi : int
        Pixels per inch of a raster format.

    Returns
    -------
    Path
    """
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=dpi, format=path.suffix.lstrip("."))
    return write_atomic(path, buffer.getvalue(), overwrite=True)


def save_csv(path: Path, header: Sequence[object], rows: Iterable[Sequence[object]]) -> Path:
    """A CSV table (``csv``'s default dialect) with one header row."""
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow(header)
    writer.writerows(rows)
    return write_atomic(path, text.getvalue().encode("utf-8"), overwrite=True)


def save_text(path: Path, text: str) -> Path:
    """A UTF-8 text file (``paper.md``)."""
    return write_atomic(path, text.encode("utf-8"), overwrite=True)
