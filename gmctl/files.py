"""Writing one output file atomically (PNG pictures, exports, the URDF).

The data go to a temporary file in the target's folder, are flushed to disk and renamed onto
the target, so a reader never sees half a file and a failure leaves nothing behind. The file
gets the permissions an ordinary ``open(path, "w")`` would give (0666 less the umask), not the
0600 of a temporary file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from gmctl.errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path: Path, overwrite: bool = False) -> Path:
    """Refuse an output file before any work is done: a folder, an existing file, a missing folder.

    Returns
    -------
    Path
        The folder the file goes into.

    Raises
    ------
    InputError
        One line naming the problem and what to do.
    """
    if path.is_dir():
        raise InputError(f"{path} is a folder; give a file name for -o")
    if path.exists() and not overwrite:
        raise _taken(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {path}: the folder {folder} does not exist; create it or choose another -o")
    return folder


def write_atomic(path: str | os.PathLike, data: bytes, overwrite: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
    data : bytes
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        The file exists (and not ``overwrite``), is a folder, or cannot be written.
    """
    path = Path(path)
    folder = check_writable(path, overwrite)
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, 0o666 & ~_umask())
        if overwrite:
            os.replace(temporary, path)
        else:
            _link_into_place(temporary, path)
    except OSError as exc:
        _remove(temporary)
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        _remove(temporary)
        raise
    return path


def _link_into_place(temporary: str, path: Path) -> None:
    """Give the file ``temporary`` the name ``path`` unless that name is taken, even if it was taken
    after the first check: a hard link fails on a taken name, where a rename would replace the file."""
    try:
        os.link(temporary, path)
    except FileExistsError:
        raise _taken(path) from None
    except OSError:  # a file system without hard links: check, then rename
        if os.path.lexists(path):
            raise _taken(path) from None
        os.replace(temporary, path)
        return
    _remove(temporary)


def _taken(path: Path) -> InputError:
    return InputError(f"{path} exists; pass --force to replace it or choose another -o")


def _remove(temporary: str) -> None:
    try:
        os.unlink(temporary)
    except OSError:
        pass
