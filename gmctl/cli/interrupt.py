"""Ctrl-C is never lost: an interrupt a library swallowed is raised again at the next step.

Python turns SIGINT into a ``KeyboardInterrupt`` wherever the main thread happens to be, and some
libraries gmctl calls catch it with everything else and go on: trimesh's ``nearby_faces`` (the
physics' closest points) falls back to another query on ``except BaseException``, and in other
runs the interrupt vanished inside compiled code without reaching a Python frame. ``gmctl
execute`` at a terminal then ignored about one Ctrl-C in six and ran to the end. While
:func:`sticky_interrupts` is active, a SIGINT is also remembered, and
:func:`raise_if_interrupted` (called for every record printed and every progress step) raises it
again, so a command stops at the latest one step after the key press.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Any, Iterator

#: Whether a SIGINT arrived while :func:`sticky_interrupts` was active.
_PENDING = {"on": False}


def _on_sigint(signum: int, frame: Any) -> None:
    _PENDING["on"] = True
    raise KeyboardInterrupt


@contextmanager
def sticky_interrupts() -> Iterator[None]:
    """Remember a SIGINT for :func:`raise_if_interrupted` while the block runs.

    Only in the main thread (the only one that can set a signal handler) and only where SIGINT
    has Python's default handler: a parent that made this process ignore it (``nohup``, a
    background job of a shell without job control) is obeyed. The previous handler is restored
    afterwards (the tests run many commands in one process); :func:`interrupted` still says
    whether a SIGINT came until the next block begins.
    """
    _PENDING["on"] = False
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    previous = signal.signal(signal.SIGINT, _on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def interrupted() -> bool:
    """Whether a SIGINT arrived during the last :func:`sticky_interrupts` block: an error that
    followed it is the interrupt's doing, not a bug (once in 44 trials, a ``KeyboardInterrupt``
    raised inside numba's dispatch came out as an error of a numba dispatcher)."""
    return _PENDING["on"]


def raise_if_interrupted() -> None:
    """Raise ``KeyboardInterrupt`` if a SIGINT arrived (see :func:`sticky_interrupts`).

    Raises
    ------
    KeyboardInterrupt
        A SIGINT arrived since :func:`sticky_interrupts` began, whether or not the
        ``KeyboardInterrupt`` it raised then reached the command.
    """
    if interrupted():
        raise KeyboardInterrupt
