"""Shared pieces of the command line: options, output, input, progress.

The only place besides the command modules that knows click and rich.
stdout carries the result the user asked for: JSON / NDJSON with a ``schema`` field,
or a table (CSV with ``--csv``); progress displays, logs and notes go to stderr (a live
display is drawn on stdout's terminal when stdout is one: :func:`live_console`), and
``-q/--quiet`` silences the notes.
"""

from __future__ import annotations

import csv
import errno
import json
import math
import os
import re
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Callable, Iterable, Iterator, NoReturn, cast

import click
import numpy as np

if TYPE_CHECKING:
    from rich.console import Console

from gmctl.cli.interrupt import raise_if_interrupted
from gmctl.errors import EmptyInputError, InputError
from gmctl.workflow.hooks import Hooks

DEFAULT_STORE = "store"


# ----------------------------------------------------------------- options
def json_option(f: Callable) -> Callable:
    """``--json``: print JSON on stdout instead of a table."""
    return click.option("--json", "as_json", is_flag=True, help="Print JSON on stdout instead of a table.")(f)


def always_json_option(f: Callable) -> Callable:
    """``--json`` accepted (hidden) by a command whose output is always JSON: typed out of habit
    from the commands that print tables, it must not be an error."""
    return click.option("--json", is_flag=True, hidden=True, expose_value=False,
                        help="Accepted for symmetry with other commands; the output is always JSON.")(f)


def csv_option(f: Callable) -> Callable:
    """``--csv``: print the table as CSV on stdout."""
    return click.option("--csv", "as_csv", is_flag=True, help="Print the table as CSV on stdout.")(f)


#: Set by ``-q/--quiet`` (any command, or the group): notes and progress stay silent.
QUIET = {"on": False}


def _set_quiet(ctx: click.Context, param: click.Parameter | None, value: Any) -> Any:
    if value:
        QUIET["on"] = True
    return value


def quiet_option() -> click.Option:
    """``-q/--quiet``: no notes or progress on stderr (errors are still shown)."""
    return click.Option(["-q", "--quiet"], is_flag=True, expose_value=False, is_eager=True,
                        callback=_set_quiet, help="No notes or progress on stderr (errors still shown).")


#: Largest seed and count gmctl accepts: what an int64 in the store can hold.
MAX_INT64 = 2**63 - 1


class FiniteFloat(click.ParamType):
    """A float that is finite and within ``[low, high]`` (open at an end with ``low_open``, ``high_open``).

    click's FloatRange lets NaN through (every comparison with NaN is false); this does not.
    """

    name = "number"

    def __init__(self, low: float | None = None, high: float | None = None, low_open: bool = False,
                 high_open: bool = False):
        self.low, self.high, self.low_open, self.high_open = low, high, low_open, high_open

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float:
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        if self.low is not None and (number < self.low or (self.low_open and number == self.low)):
            self.fail(f"{value} must be {'>' if self.low_open else '>='} {self.low:g}", param, ctx)
        if self.high is not None and (number > self.high or (self.high_open and number == self.high)):
            self.fail(f"{value} must be {'<' if self.high_open else '<='} {self.high:g}", param, ctx)
        return number


def seed_option(f: Callable) -> Callable:
    """``--seed``: the random seed (0 .. 2^63-1), recorded with every result."""
    return click.option("--seed", type=click.IntRange(0, MAX_INT64), default=0, show_default=True,
                        help="Random seed (0 to 2^63-1); the same seed gives the same result.")(f)


def planner_options(f: Callable) -> Callable:
    """``--iterations`` and ``--attempts``: the planner's settings (``gmctl plan``, ``report``, ``evolve``)."""
    from gmctl.defaults import PLANNER_ATTEMPTS as DEFAULT_ATTEMPTS
    from gmctl.defaults import PLANNER_ITERATIONS as DEFAULT_ITERATIONS

    f = click.option("--attempts", type=click.IntRange(1, 10**4), default=DEFAULT_ATTEMPTS, show_default=True,
                     help="Searches per grasp until one is realised validly.")(f)
    return click.option("--iterations", type=click.IntRange(0, 10**5), default=DEFAULT_ITERATIONS,
                        show_default=True, help="Hill-climbing iterations per HFTS level.")(f)


def store_option(f: Callable) -> Callable:
    """``--store``: the store folder (env ``GMCTL_STORE``, default ``./store``)."""
    return click.option("--store", "store_dir", type=click.Path(file_okay=False, path_type=Path),
                        envvar="GMCTL_STORE", default=DEFAULT_STORE, show_default=True,
                        help="Store folder (also GMCTL_STORE).")(f)


def wait_option(f: Callable) -> Callable:
    """``--wait SECONDS``: how long to wait for the store's writer lock (0: fail at once, exit 5)."""
    return click.option("--wait", "wait_s", type=FiniteFloat(low=0), default=0.0, show_default=True,
                        metavar="SECONDS", help="Wait this long for the store's writer lock.")(f)


# ------------------------------------------------------------------ output
def _default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def to_json(record: dict) -> str:
    """One record as compact JSON (numpy arrays become lists)."""
    return json.dumps(record, default=_default, separators=(",", ":"), allow_nan=False)


def emit(record: dict) -> None:
    """Print one record as one line of JSON on stdout, flushed (pipelines read it at once).

    When the reader has gone (``gmctl plan ... | head``) there is no one left to work for:
    exit 0 quietly, as a well-behaved pipeline stage does. A Ctrl-C that a library swallowed
    stops the command here, after the record: it describes finished work (a generation that
    dream or evolve has written is in the store), so it is printed rather than lost.
    """
    with writing_stdout():
        if LIVE_CONSOLES and LIVE_CONSOLES[-1].file is sys.stdout:
            # a live display on stdout's terminal: the record goes above it (see live_console)
            LIVE_CONSOLES[-1].print(to_json(record), markup=False, highlight=False, emoji=False, soft_wrap=True)
        else:
            sys.stdout.write(to_json(record) + "\n")
            sys.stdout.flush()
    raise_if_interrupted()


def _discard_stdout() -> None:
    """Point stdout at the null device: the flush at exit must not fail again."""
    try:
        fd = sys.stdout.fileno()
    except (OSError, ValueError):  # no descriptor (gmctl.cli.streams.ClosedStdout, a test's buffer)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


@contextmanager
def writing_stdout() -> Iterator[None]:
    """Writing the result to stdout.

    When the reader has gone (``gmctl plan ... | head``), exit 0 quietly, as a well-behaved
    pipeline stage does. When the device fails (a full disk: ``> /dev/full``), one line says
    that stdout could not be written (exit 3), not that the command's input was wrong.
    """
    try:
        yield
    except BrokenPipeError:
        _discard_stdout()
        raise SystemExit(0) from None
    except OSError as exc:
        _discard_stdout()
        if exc.errno == errno.EBADF:
            hint = "redirect it to a file, or to /dev/null to drop the output"
        elif exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            hint = "free space there, or redirect stdout to another file"
        else:
            hint = "redirect stdout to another file"
        raise InputError(f"cannot write the output to stdout: {exc.strerror or exc}; {hint}") from None


class _GuardedStdout:
    """sys.stdout for rich's consoles of results: its writes go through :func:`writing_stdout`."""

    def write(self, text: str) -> int:
        with writing_stdout():
            return sys.stdout.write(text)

    def flush(self) -> None:
        with writing_stdout():
            sys.stdout.flush()

    def isatty(self) -> bool:
        return sys.stdout.isatty()

    def fileno(self) -> int:
        return sys.stdout.fileno()

    @property
    def encoding(self) -> str:
        return getattr(sys.stdout, "encoding", None) or "utf-8"


def console() -> Console:
    """A rich console on stderr (for displays that are not the result)."""
    from rich.console import Console

    return Console(stderr=True)


def table_console() -> Console:
    """A rich console on stdout, for a table the user asked for.

    On a terminal it fits the window; into a file or a pipe it prints plain text, wide
    enough that columns do not wrap.
    """
    from rich.console import Console

    # rich needs only write, flush, isatty, fileno and encoding of its file
    return Console(file=cast(IO[str], _GuardedStdout()), width=None if sys.stdout.isatty() else 200, soft_wrap=False)


def print_table(title: str, columns: Any, rows: Any, as_csv: bool = False, notes: Any = (), right: Any = ()) -> None:
    """The table the user asked for, on stdout: rich text, or CSV with ``as_csv``.

    Parameters
    ----------
    title : str
        Shown above the table (not in CSV).
    columns : sequence of str
        Column headers (the CSV header row).
    rows : sequence of sequence of str
        The cells, already formatted.
    notes : sequence of str
        Lines printed under the table (on stderr with ``as_csv``, so the CSV stays pure).
    right : collection of str
        Columns to right-justify (numbers).
    """
    if as_csv:
        with writing_stdout():
            writer = csv.writer(sys.stdout, lineterminator="\n")
            writer.writerow(list(columns))
            writer.writerows([list(row) for row in rows])
            sys.stdout.flush()
        for note in notes:
            info(note)
        return
    from rich.table import Table

    table = Table(title=title)
    for column in columns:
        table.add_column(column, justify="right" if column in right else "left", overflow="fold")
    for row in rows:
        table.add_row(*row)
    out = table_console()
    out.print(table)
    for note in notes:
        out.print(note, markup=False, highlight=False)


#: The consoles of the live displays (progress bars, spinners) running on stderr, newest last.
LIVE_CONSOLES: list[Console] = []


def info(message: str) -> None:
    """A note for people, on stderr (silent with ``-q``).

    While a progress bar or spinner runs, the note goes through its console, which prints it on a
    line of its own above the display; written past it, the note would land at the end of the
    display's line and stay there, mangled, after the display is gone.
    """
    if QUIET["on"]:
        return
    if LIVE_CONSOLES:
        LIVE_CONSOLES[-1].print(message, markup=False, highlight=False, emoji=False, soft_wrap=True)
    else:
        click.echo(message, err=True)


@contextmanager
def live_console() -> Iterator[Console]:
    """A console for a live display (progress bar, spinner); ``info`` and ``emit`` print through
    it while the block runs, on a line of their own above the display.

    On stderr, unless stdout is a terminal too: the display is then drawn on stdout's terminal,
    so that the records printed meanwhile reach stdout through it (written past the display, a
    record began at the end of the bar's line, and the bar's text stayed glued to it).
    """
    if sys.stdout.isatty():
        from rich.console import Console

        out = Console(file=sys.stdout)
    else:
        out = console()
    LIVE_CONSOLES.append(out)
    try:
        yield out
    finally:
        LIVE_CONSOLES.remove(out)


@contextmanager
def progress(description: str, total: int | None,
             text: str = "{task.description}") -> Iterator[Callable[..., None]]:
    """A rich progress bar when stderr is a terminal (drawn as :func:`live_console` says);
    silent otherwise (cron).

    ``text`` is the bar's label, a rich template (``"evolving: generation {task.completed}"``).
    Yields a callable ``advance(n=1, to=None)``: n steps on, or to step ``to``; each call raises
    a Ctrl-C that a library swallowed (:func:`gmctl.cli.interrupt.raise_if_interrupted`).
    """
    if QUIET["on"] or not sys.stderr.isatty():
        yield lambda n=1, to=None: raise_if_interrupted()
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    # redirect_stdout=False: rich would otherwise capture stdout into its display, and records
    # printed meanwhile (`gmctl plan > grasps.ndjson` at a terminal) would never reach the file
    with live_console() as out, Progress(TextColumn(text), BarColumn(), MofNCompleteColumn(),
                                         TimeElapsedColumn(), console=out, transient=True,
                                         redirect_stdout=False, redirect_stderr=False) as bar:
        task = bar.add_task(description, total=total)

        def advance(n: int = 1, to: int | None = None) -> None:
            raise_if_interrupted()
            if to is None:
                bar.advance(task, n)
            else:
                bar.update(task, completed=to)

        yield advance


@contextmanager
def status(message: str) -> Iterator[None]:
    """A rich spinner with a message on stderr when it is a terminal; silent otherwise (cron)."""
    if QUIET["on"] or not sys.stderr.isatty():
        yield
        return
    from rich.live import Live
    from rich.spinner import Spinner

    # a Live display of our own: Console.status() would capture stdout (see progress())
    with live_console() as out, Live(Spinner("dots", text=message), console=out, transient=True,
                                     redirect_stdout=False, redirect_stderr=False):
        yield


def hooks(prefix: str = "") -> Hooks:
    """The workflow hooks of a command: notes (after ``prefix``, e.g. ``"gmctl dream: "``), progress
    bars and spinners on stderr."""
    return Hooks(info=(lambda message: info(prefix + message)) if prefix else info, progress=progress,
                 status=status)


# ------------------------------------------------------------------- input
# A byte order mark (Notepad, PowerShell) is dropped: RFC 8259 lets a JSON reader ignore it.
BOM = "\ufeff"
# stdin decodes bytes that are not UTF-8 to lone surrogates (surrogateescape) instead of failing
_UNDECODED = re.compile("[\ud800-\udfff]")


def _not_utf8(source: str) -> InputError:
    return InputError(f"{source_name(source)} is not UTF-8 text; save it as UTF-8")


def _decoded(text: str, source: str) -> str:
    if _UNDECODED.search(text):
        raise _not_utf8(source)
    return text


def stdin_is_terminal() -> bool:
    """Whether stdin is a terminal: a person at the keyboard, nothing piped or redirected in."""
    return sys.stdin.isatty()


def input_source(source: str | None, hint: str) -> str:
    """The input a command reads: ``source`` (a file or ``-``), else stdin.

    Given nothing while nothing is piped in (stdin a terminal), a command would wait silently
    for typed input: a usage error says what to give instead (``hint``, e.g. "pipe grasp
    records into it (gmctl plan ... | gmctl execute)"). ``-`` at a terminal reads
    what is typed or pasted there, after a note on how to end it.
    """
    if source is None:
        if stdin_is_terminal():
            raise click.UsageError(f"no input: {hint}, give FILE, or give - to type or paste records here",
                                   ctx=click.get_current_context(silent=True))
        return "-"
    if source == "-" and stdin_is_terminal():
        info("reading records typed or pasted here, one JSON a line; Ctrl-D ends them")
    return source


def read_text(source: str) -> str:
    """Read a whole file, or stdin for ``-`` (without a leading byte order mark); an unreadable
    file, or one that is not UTF-8, is an ``InputError``."""
    try:
        text = sys.stdin.read() if source == "-" else Path(source).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"file not found: {source}") from None
    except UnicodeDecodeError:
        raise _not_utf8(source) from None
    except OSError as exc:
        raise InputError(f"cannot read {source}: {exc}") from None
    return _decoded(text, source).removeprefix(BOM)


def _refuse_constant(name: str) -> NoReturn:
    raise ValueError(f"{name} is not a number JSON allows; numbers must be finite")


def parse_json(text: str) -> Any:
    """Strict JSON: NaN and Infinity are refused, and so is nesting too deep to parse.

    Raises
    ------
    json.JSONDecodeError
        Malformed JSON.
    ValueError
        A NaN or Infinity constant, or nesting too deep (message says which).
    """
    try:
        return json.loads(text, parse_constant=_refuse_constant)
    except RecursionError:
        raise ValueError("nested too deeply to be a gmctl record") from None


def read_json_text(text: str, source: str, what: str = "record", line: int | None = None) -> dict:
    """The one JSON object ``text`` holds, read from ``source`` (or its line ``line`` of NDJSON),
    both named in errors."""
    where = source_name(source) if line is None else f"line {line} of {source_name(source)}"
    must = f"the input must be one JSON {what}" if line is None else f"each line must be one JSON {what}"
    try:
        record = parse_json(text)
    except json.JSONDecodeError as exc:
        at = f" at line {exc.lineno} column {exc.colno}" if line is None else ""
        raise InputError(f"malformed JSON {'in' if line is None else 'on'} {where}{at}: {exc.msg}; {must}") from None
    except ValueError as exc:
        raise InputError(f"{where}: {exc}; {must}") from None
    if not isinstance(record, dict):
        raise InputError(f"{where}: expected a JSON object ({what}), got {type(record).__name__}")
    return record


def read_json_records(source: str, what: str = "record") -> list[tuple[int | None, dict]]:
    """Read one JSON object (over any number of lines) or NDJSON (one object a line, as
    ``gmctl plan`` prints its grasps) from a file or stdin (``-``), all of it before any is used.

    Returns
    -------
    list of (int or None, dict)
        ``(line, record)`` pairs in input order; ``line`` is None for a single object.
    """
    text = read_text(source)
    if not text.strip():
        raise EmptyInputError(f"{source_name(source)} is empty; give one JSON {what}, or one a line (NDJSON)")
    try:
        parse_json(text)
        several = False
    except json.JSONDecodeError as exc:
        several = exc.msg == "Extra data"  # a whole value, then more: NDJSON
    except ValueError:
        several = False
    if not several:
        return [(None, read_json_text(text, source, what))]
    records: list[tuple[int | None, dict]] = []
    # split at newlines only: str.splitlines would also split inside a string holding U+2028
    for number, line in enumerate(text.split("\n"), start=1):
        if line.strip():
            records.append((number, read_json_text(line, source, what, number)))
    return records


def each_record(records: Iterable[tuple[int | None, Any]], source: str, step: Callable[[Any], Any]) -> list:
    """``step(record)`` of every ``(line, record)`` pair (``read_json_records``), in order, all of them
    before any is used; an ``InputError`` of a line of NDJSON names it (``line 2 of stdin: ...``)."""
    results = []
    for line, record in records:
        try:
            results.append(step(record))
        except InputError as exc:
            if line is None:
                raise
            raise type(exc)(f"line {line} of {source_name(source)}: {exc}") from None
    return results


def iter_ndjson(source: str, what: str = "record") -> Iterator[tuple[int, Any]]:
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
            line = _decoded(line, source)
            if number == 1:
                line = line.removeprefix(BOM)
            if line.strip():
                yield number, read_json_text(line, source, what, number)
    except UnicodeDecodeError:
        raise _not_utf8(source) from None
    finally:
        if stream is not sys.stdin:
            stream.close()


def source_name(source: str) -> str:
    """How messages name an input: ``stdin`` for ``-``, else the file's path as given."""
    return "stdin" if source == "-" else source


def debug_enabled() -> bool:
    """GMCTL_DEBUG=1 shows tracebacks of internal errors."""
    return os.environ.get("GMCTL_DEBUG", "") not in ("", "0")
