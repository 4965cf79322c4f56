"""The store's writer lock: ``fcntl.flock`` on ``STORE/LOCK``.

Dreaming and training hold it while they write; readers (plan, report) and experience
writers (each writes its own file) take none. The holder writes its pid, host, command line
and start time into the file so that a refused writer can say who holds it. The kernel
releases a flock when its process dies, so a killed ``gmctl dream`` never leaves a stale lock.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import stat
import sys
import time
from pathlib import Path
from typing import Any

from gmctl.errors import InputError, LockedError, StoreError
from gmctl.store.h5io import utc_now

#: Seconds between attempts while waiting for the lock.
POLL_INTERVAL_S = 0.05
#: The holder note is written in place, padded to this many bytes: the lock file is never truncated.
HOLDER_BYTES = 512


def _command_line() -> str:
    """``gmctl dream --store x`` (the program's base name, then its arguments)."""
    argv = list(sys.argv) or ["python"]
    program = Path(argv[0])
    name = program.parent.name if program.name == "__main__.py" else program.name  # python -m gmctl
    return " ".join([name or "python"] + argv[1:])


def read_holder(lock_path: str | os.PathLike) -> dict:
    """What the holder wrote into the lock file (empty dict if nothing readable)."""
    try:
        fd = os.open(lock_path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        try:
            text = os.read(fd, 4 * HOLDER_BYTES).decode("utf-8")
        finally:
            os.close(fd)
        holder = json.loads(text) if text.strip() else {}
        return holder if isinstance(holder, dict) else {}
    except (OSError, ValueError):
        return {}


def describe_holder(holder: dict) -> str:
    """``pid 4242 (gmctl dream) since 2026-...`` (what is known of it)."""
    if not holder.get("pid"):
        return "another process (it has not written its name yet)"
    text = f"pid {holder['pid']}"
    host = holder.get("host")
    if host and host != socket.gethostname():
        text += f" on {host}"
    command = str(holder.get("command", "")).strip()
    if command:
        if len(command) > 60:
            command = command[:57] + "..."
        text += f" ({command})"
    if holder.get("since"):
        text += f" since {holder['since']}"
    return text


class WriterLock:
    """An exclusive, non-reentrant flock on a lock file.

    Parameters
    ----------
    path : path-like
        The lock file (created if missing, never deleted: deleting a flocked file races).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._fd: int | None = None
        self._pid: int | None = None

    @property
    def held(self) -> bool:
        """True when this process holds it through this object."""
        return self._fd is not None and self._pid == os.getpid()

    def acquire(self, timeout: float = 0.0) -> None:
        """Take the lock, polling until ``timeout`` seconds have passed.

        Raises
        ------
        LockedError
            Held by another process after the timeout; the message names the holder.
        StoreError
            The lock file cannot be created (no such folder, no permission).
        """
        if self.held:
            raise RuntimeError(f"{self.path} is already held by this process")
        fd = open_lock_file(self.path)
        deadline = time.monotonic() + max(0.0, float(timeout))
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    os.close(fd)
                    raise StoreError(f"cannot lock {self.path} ({exc.strerror}); the file system "
                                     "may not support flock, use a local folder for the store") from None
                if time.monotonic() >= deadline:
                    os.close(fd)
                    holder = describe_holder(read_holder(self.path))
                    waited = f" after waiting {timeout:g} s" if timeout > 0 else ""
                    raise LockedError(f"{self.path} is held by {holder}{waited}; "
                                      "wait for it or pass --wait SECONDS") from None
                time.sleep(POLL_INTERVAL_S)
        note = {"pid": os.getpid(), "host": socket.gethostname(), "command": _command_line()[:200],
                "since": utc_now()}
        _write_note(fd, json.dumps(note))
        self._fd, self._pid = fd, os.getpid()

    def release(self) -> None:
        """Give the lock up (clear the holder note first, so nobody reads a stale name)."""
        fd = self._fd
        if not self.held or fd is None:
            return
        self._fd, self._pid = None, None
        try:
            _write_note(fd, "")
        except OSError:
            pass
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def __enter__(self):
        return self

    def __exit__(self, *exc: Any):
        self.release()
        return False


def open_lock_file(path: Path) -> int:
    """Open (or create) the lock file for reading and writing, refusing anything but gmctl's own.

    The store's ``LOCK`` must be a regular file with no other name: a symbolic link, a
    folder or a hard link to a file elsewhere is refused, so that taking the lock can never
    write to a file outside the store.

    Returns
    -------
    int
        An open file descriptor.

    Raises
    ------
    StoreError
        The lock file is not a plain file of the store, or cannot be created.
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.EISDIR, errno.ENXIO):
            raise StoreError(f"{path} is not a plain file (a symbolic link, a folder or a device); gmctl "
                             "never writes through it: remove it, gmctl creates a fresh lock file") from None
        raise InputError(f"cannot create the lock file {path} ({exc.strerror}); pass --store DIR "
                         "with a folder you can write to") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:
        os.close(fd)
        what = "has other names (a hard link)" if stat.S_ISREG(info.st_mode) else "is not a plain file"
        raise StoreError(f"{path} {what}; gmctl never writes to a file shared with anything outside the "
                         "store: remove it, gmctl creates a fresh lock file")
    return fd


def _write_note(fd: int, text: str) -> None:
    """Write ``text`` at the start of the lock file, padded with blanks (never truncating it)."""
    data = text.encode("utf-8")[:HOLDER_BYTES - 1]
    os.pwrite(fd, data + b" " * (HOLDER_BYTES - 1 - len(data)) + b"\n", 0)
