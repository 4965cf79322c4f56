"""Shared pieces of the command line: options, output, input, progress.

The only place besides the command modules that knows click and rich.
stdout carries data (JSON / NDJSON with a ``schema`` field); everything for
people (tables, progress, logs) goes to stderr.
"""

from __future__ import annotations

import json
import os
import sys
from contextlib import contextmanager
from pathlib import Path

import click
import numpy as np

from gmctl.errors import InputError

DEFAULT_STORE = "store"


# ----------------------------------------------------------------- options
def json_option(f):
    """``--json``: print data on stdout instead of a table on stderr."""
    return click.option("--json", "as_json", is_flag=True, help="Print JSON on stdout instead of a table.")(f)


def seed_option(f):
    """``--seed``: the random seed, recorded with every result."""
    return click.option("--seed", type=int, default=0, show_default=True,
                        help="Random seed; the same seed gives the same result.")(f)


def store_option(f):
    """``--store``: the store folder (env ``GMCTL_STORE``, default ``./store``)."""
    return click.option("--store", "store_dir", type=click.Path(file_okay=False, path_type=Path),
                        envvar="GMCTL_STORE", default=DEFAULT_STORE, show_default=True,
                        help="Store folder (also GMCTL_STORE).")(f)


def wait_option(f):
    """``--wait SECONDS``: how long to wait for the store's writer lock (0: fail at once, exit 5)."""
    return click.option("--wait", "wait_s", type=click.FloatRange(min=0), default=0.0, show_default=True,
                        metavar="SECONDS", help="Wait this long for the store's writer lock.")(f)


# ------------------------------------------------------------------ output
def _default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def to_json(record) -> str:
    """One record as compact JSON (numpy arrays become lists)."""
    return json.dumps(record, default=_default, separators=(",", ":"), allow_nan=False)


def emit(record) -> None:
    """Print one record as one line of JSON on stdout, flushed (pipelines read it at once).

    When the reader has gone (``gmctl plan ... | head``) there is no one left to work for:
    exit 0 quietly, as a well-behaved pipeline stage does.
    """
    try:
        sys.stdout.write(to_json(record) + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        # later flushes (at exit) must not fail again on the closed pipe
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        raise SystemExit(0) from None


def console():
    """A rich console on stderr."""
    from rich.console import Console

    return Console(stderr=True)


def info(message: str) -> None:
    """A log line for people, on stderr."""
    click.echo(message, err=True)


@contextmanager
def progress(description: str, total: int | None):
    """A rich progress bar on stderr when it is a terminal; silent otherwise (cron).

    Yields a callable ``advance(n=1)``.
    """
    if not sys.stderr.isatty():
        yield lambda n=1: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console(), transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda n=1: bar.advance(task, n)


@contextmanager
def status(message: str):
    """A rich spinner with a message on stderr when it is a terminal; silent otherwise (cron)."""
    if not sys.stderr.isatty():
        yield
        return
    with console().status(message):
        yield


# ------------------------------------------------------------------- input
def read_text(source: str) -> str:
    """Read a whole file, or stdin for ``-``; an unreadable file is an ``InputError``."""
    if source == "-":
        return sys.stdin.read()
    try:
        return Path(source).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"file not found: {source}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {source}: {exc}") from None


def read_json(source: str, what: str = "record") -> dict:
    """Read one JSON object from a file or stdin (``-``)."""
    text = read_text(source)
    try:
        record = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"malformed JSON in {_name(source)} at line {exc.lineno} column {exc.colno}: "
                         f"{exc.msg}; the input must be one JSON {what}") from None
    if not isinstance(record, dict):
        raise InputError(f"{_name(source)}: expected a JSON object ({what}), got {type(record).__name__}")
    return record


def iter_ndjson(source: str, what: str = "record"):
    """Yield ``(line_number, dict)`` for each non-blank line of NDJSON (file or ``-``).

    A malformed line raises ``InputError`` naming its line number.
    """
    if source == "-":
        stream = sys.stdin
    else:
        try:
            stream = open(source, encoding="utf-8")
        except FileNotFoundError:
            raise InputError(f"file not found: {source}") from None
        except OSError as exc:
            raise InputError(f"cannot read {source}: {exc}") from None
    try:
        for number, line in enumerate(stream, start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as exc:
                raise InputError(f"malformed JSON on line {number} of {_name(source)}: {exc.msg}; "
                                 f"each line must be one JSON {what}") from None
            if not isinstance(record, dict):
                raise InputError(f"line {number} of {_name(source)}: expected a JSON object ({what})")
            yield number, record
    except UnicodeDecodeError:
        raise InputError(f"{_name(source)} is not UTF-8 text; expected NDJSON") from None
    finally:
        if stream is not sys.stdin:
            stream.close()


def _name(source: str) -> str:
    return "stdin" if source == "-" else source


def debug_enabled() -> bool:
    """GMCTL_DEBUG=1 shows tracebacks of internal errors."""
    return os.environ.get("GMCTL_DEBUG", "") not in ("", "0")
