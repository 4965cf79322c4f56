"""How a workflow tells its caller what it does: notes, progress bars, spinners (silent by default).

The CLI passes its stderr versions (``gmctl.cli.common.hooks()``); from Python the defaults
say nothing. This module imports nothing heavy, so the CLI can build hooks before a command runs.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass, field
from typing import Callable, Iterator

#: ``advance(n=1)``: a progress bar's step.
Advance = Callable[..., None]


def _no_note(message: str) -> None:
    """Say nothing."""


@contextmanager
def _no_progress(description: str, total: int | None) -> Iterator[Advance]:
    yield lambda n=1: None


def _no_status(message: str) -> AbstractContextManager:
    return nullcontext()


@dataclass(frozen=True)
class Hooks:
    """Callbacks of a workflow.

    Attributes
    ----------
    info : callable
        ``info(message)``: a note for the user (the CLI writes it on stderr).
    progress : callable
        ``with progress(description, total) as advance:`` a progress bar (``total`` None:
        unknown); ``advance(n=1)`` moves it.
    status : callable
        ``with status(message):`` a spinner while something long runs.
    """

    info: Callable[[str], None] = field(default=_no_note)
    progress: Callable[[str, int | None], AbstractContextManager[Advance]] = field(default=_no_progress)
    status: Callable[[str], AbstractContextManager] = field(default=_no_status)


#: The silent hooks (the default of every workflow function).
SILENT = Hooks()

__all__ = ["SILENT", "Advance", "Hooks"]
