"""stdin, stdout and stderr that a shell closed (``<&-``, ``>&-``, ``2>&-``).

A closed descriptor 0, 1 or 2 is taken by the next file the process opens, a store's HDF5 file
say, and what pybullet or numba print from compiled code (pybullet's "build time" line) could
then be written into that file. Python also leaves ``sys.stdin``, ``sys.stdout`` or
``sys.stderr`` None, which every reader and writer tripped over (exit 70, "a bug"). So each
closed one is opened on the null device before anything else: a closed stdin reads as empty
(the commands that need records say so), stderr's notes are dropped, and the result a command
writes to a closed stdout is one error line (as ``cat >&-`` fails), not silently dropped.
"""

from __future__ import annotations

import errno
import io
import os
import sys

#: Why a write to a stdout that was closed fails (the message of :func:`gmctl.cli.common.writing_stdout`).
CLOSED = "it is closed"


class ClosedStdout(io.TextIOBase):
    """``sys.stdout`` when the shell closed it: every write fails with EBADF (it has no
    descriptor: descriptor 1 is the null device, where a compiled library's print goes)."""

    encoding = "utf-8"

    def write(self, text: str) -> int:
        raise OSError(errno.EBADF, CLOSED)

    def isatty(self) -> bool:
        return False


def _free(fd: int) -> bool:
    """Whether descriptor ``fd`` is closed (no file holds it)."""
    try:
        os.fstat(fd)
    except OSError:
        return True
    return False


def open_closed_streams() -> None:
    """Give Python a stream for each of stdin, stdout and stderr it found closed at start-up, and
    open their descriptors on the null device (see the module's docstring)."""
    for fd, name in ((0, "stdin"), (1, "stdout"), (2, "stderr")):
        if getattr(sys, name) is not None:
            continue
        if _free(fd):  # taken since start-up (by a library's file) it is left alone
            devnull = os.open(os.devnull, os.O_RDONLY if fd == 0 else os.O_WRONLY)  # the lowest free: fd
            if devnull != fd:
                os.dup2(devnull, fd)
                os.close(devnull)
        if fd == 0:
            sys.stdin = open(os.devnull, encoding="utf-8")
        elif fd == 1:
            sys.stdout = ClosedStdout()
        else:
            sys.stderr = open(os.devnull, "w", encoding="utf-8")
