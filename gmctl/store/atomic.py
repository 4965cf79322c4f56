"""Crash-safe HDF5 writes: write to a temporary name in the same folder, flush, rename.

A reader never sees a half-written file: either the old state or the whole new file.
A write interrupted by an exception (or a kill) leaves at most a ``.tmp-*`` file, which
readers ignore and ``gmctl store verify`` reports.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path
from typing import Callable

import h5py

TEMP_PREFIX = ".tmp-"


def write_h5_atomic(path: str | os.PathLike, fill: Callable[[h5py.File], None], *,
                    overwrite: bool = False) -> Path:
    """Create the HDF5 file ``path`` atomically.

    Parameters
    ----------
    path : path-like
        Final name of the file. Its folder is created if needed.
    fill : callable
        ``fill(h5file)`` writes the datasets and attributes into the open file.
    overwrite : bool
        Allow replacing an existing file (default False: immutable files are written once).

    Returns
    -------
    Path
        The final path.

    Raises
    ------
    FileExistsError
        If ``path`` exists and ``overwrite`` is False.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists and is never rewritten")
    temp = path.parent / f"{TEMP_PREFIX}{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
    try:
        with h5py.File(temp, "w") as h5:
            fill(h5)
            h5.flush()
        with open(temp, "rb+") as fh:
            os.fsync(fh.fileno())
        if not overwrite:
            # link() fails if the name was taken meanwhile: two writers never clobber each other
            os.link(temp, path)
            os.unlink(temp)
        else:
            os.replace(temp, path)
        _fsync_dir(path.parent)
    except BaseException:
        try:
            temp.unlink()
        except FileNotFoundError:
            pass
        raise
    return path


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
