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

from gmctl.errors import InputError, StoreError

TEMP_PREFIX = ".tmp-"


def write_h5_atomic(path: str | os.PathLike, fill: Callable[[h5py.File], None], *,
                    overwrite: bool = False, in_store: bool = True) -> Path:
    """Create the HDF5 file ``path`` atomically.

    Parameters
    ----------
    path : path-like
        Final name of the file. Its folder is created if needed.
    fill : callable
        ``fill(h5file)`` writes the datasets and attributes into the open file.
    overwrite : bool
        Allow replacing an existing file (default False: immutable files are written once).
    in_store : bool
        A file of the store (default): its folder and name must not be symbolic links. False
        for a file the user named (``hand sample -o``), whose folder may be a link.

    Returns
    -------
    Path
        The final path.

    Raises
    ------
    FileExistsError
        If ``path`` exists and ``overwrite`` is False.
    StoreError
        The folder or the name is a symbolic link (nothing is ever written through one).
    InputError
        The folder cannot be created or written (a file in its place, no permission).
    """
    path = Path(path)
    make_folder(path.parent, allow_link=not in_store)
    if in_store and path.is_symlink():
        raise StoreError(f"{path} is a symbolic link; gmctl never writes through links in the store: "
                         "remove it")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists and is never rewritten")
    temp = path.parent / f"{TEMP_PREFIX}{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
    try:
        try:
            # O_EXCL | O_NOFOLLOW: the temporary name is ours alone, never someone's link
            os.close(os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644))
        except OSError as exc:
            raise InputError(f"cannot write in {path.parent} ({exc.strerror}); pass --store DIR "
                             "with a folder you can write to") from None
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


def make_folder(folder: Path, allow_link: bool = False) -> None:
    """Create ``folder`` (and its parents) as real folders; refuse a link or a file in its place.

    Raises
    ------
    StoreError
        ``folder`` is a symbolic link or a file.
    InputError
        It cannot be created (a parent is a file, no permission, a name too long).
    """
    if folder.is_symlink() and not allow_link:
        raise StoreError(f"{folder} is a symbolic link; gmctl never writes through links in the store: "
                         "replace it with a folder")
    if folder.exists() and not folder.is_dir():
        raise StoreError(f"{folder} is a file where gmctl needs a folder; move it out of the store "
                         "(gmctl store verify lists what is wrong)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the folder {folder} ({exc.strerror}); pass --store DIR "
                         "with a folder you can write to") from None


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
