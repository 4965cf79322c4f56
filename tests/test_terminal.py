"""Commands run as a person runs them: stderr (and stdin) on a pseudo-terminal, stdout redirected.

With stderr a terminal, gmctl shows progress displays there. They must never capture stdout:
``gmctl plan ... > grasps.ndjson`` typed at a terminal must write every record to the file,
the same records as without a terminal.
"""

from __future__ import annotations

import json
import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import pyte
import pytest
from helpers import run_cli
from test_dream import SMALL

#: Fields that measure time: the only ones allowed to differ between two runs of one command.
TIMING_FIELDS = {"time_s", "seconds", "timings", "timings_s", "created"}


def terminal_environment() -> dict[str, str]:
    """The environment of a command run at the terminal, read when it starts: a copy made at import
    missed the session's ``GMCTL_CACHE`` (set by a fixture after collection), so every store of
    these tests built box's hierarchy again."""
    env = {**os.environ, "TERM": "xterm-256color", "COLUMNS": "100", "LINES": "40"}
    env.pop("GMCTL_DEBUG", None)
    return env


def _drain(master: int, procs, timeout: float = 300.0) -> bytes:
    """Everything written to the terminal until every process has ended."""
    seen = bytearray()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 0.1)
        chunk = b""
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: every writer has closed the terminal
                chunk = b""
            seen += chunk
        if not chunk and all(p.poll() is not None for p in procs):
            break
    return bytes(seen)


def at_terminal(commands, stdout_path, stdin_path=None):
    """Run a pipeline of gmctl commands with stderr (and the first stdin) on one terminal.

    Returns
    -------
    codes : list of int
    terminal : str
        What the terminal showed.
    """
    master, slave = pty.openpty()
    procs = []
    stdin = open(stdin_path, "rb") if stdin_path else slave
    with open(stdout_path, "wb") as out:
        for position, args in enumerate(commands):
            last = position == len(commands) - 1
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "gmctl", *map(str, args)],
                stdin=stdin if position == 0 else procs[-1].stdout,
                stdout=out if last else subprocess.PIPE, stderr=slave, env=terminal_environment()))
            if position:
                procs[-2].stdout.close()  # the next stage owns it now
    os.close(slave)
    terminal = _drain(master, procs)
    os.close(master)
    if stdin_path:
        stdin.close()
    return [p.wait() for p in procs], terminal.decode("utf-8", "replace")


def screen(terminal: str) -> list[str]:
    """The lines the terminal shows once everything written to it has been drawn (the non-empty
    ones, trailing blanks cut): a VT100 emulator (pyte) plays the cursor moves and erasures of the
    progress displays, as the user's terminal would. Its lines are long enough that a note the
    terminal would wrap (gmctl draws for 100 columns) stays one line here."""
    display = pyte.Screen(2000, 400)
    pyte.Stream(display).feed(terminal)
    return [line.rstrip() for line in display.display if line.strip()]


def plainly(commands: list[list[object]], stdin_path: Path | None = None) -> tuple[list[int], str]:
    """The same pipeline with no terminal anywhere (as cron runs it), each stage run in this process
    through the CLI's entry point (click's runner; ``helpers.run_cli``) on what the stage before it
    printed: the reference the terminal's run is compared with, without starting Python again.

    Returns
    -------
    codes : list of int
    stdout : str
        What the last stage printed.
    """
    data: bytes | str | None = stdin_path.read_bytes() if stdin_path else None
    codes = []
    for args in commands:
        result = run_cli(args, input=data, env={"GMCTL_DEBUG": None})
        codes.append(result.exit_code)
        data = result.stdout
    return codes, str(data)


def records(source: Path | str) -> list[dict]:
    """The NDJSON records of a file (or of the text printed) with their timing fields removed."""
    def strip(value: object) -> object:
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in TIMING_FIELDS}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    text = source.read_text() if isinstance(source, Path) else source
    return [strip(json.loads(line)) for line in text.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def dreamt_at_a_terminal(tmp_path_factory):
    """``gmctl dream`` bootstrapping a store with its stderr on a terminal, its stdout redirected:
    (store, codes, terminal, stdout file). The store is the one the other tests plan on."""
    root = tmp_path_factory.mktemp("terminal") / "store"
    codes, terminal = at_terminal([["dream", "--store", root, *SMALL, "--json"]], root.parent / "out.json")
    return root, codes, terminal, root.parent / "out.json"


@pytest.fixture(scope="module")
def terminal_store(dreamt_at_a_terminal):
    root, codes, terminal, _ = dreamt_at_a_terminal
    assert codes == [0], terminal
    return root


@pytest.fixture(scope="module")
def planned_at_a_terminal(terminal_store, tmp_path_factory):
    """``gmctl plan -n 3`` on box plainly and at a terminal: (codes, terminal, tty file, plain codes,
    plain file). The plain run first: it caches box's hierarchy in the store (built in this process,
    or taken from its memory of hierarchies, ``hfts._BUILT``), and the terminal's process reads it."""
    folder = tmp_path_factory.mktemp("planned")
    args = [["plan", "--object", "box", "-n", "3", "--store", terminal_store]]
    plain_codes, plain = plainly(args)
    (folder / "plain.ndjson").write_text(plain)
    codes, terminal = at_terminal(args, folder / "tty.ndjson")
    return codes, terminal, folder / "tty.ndjson", plain_codes, folder / "plain.ndjson"


def test_dream_at_a_terminal_writes_its_record_to_the_redirected_stdout(dreamt_at_a_terminal):
    _, codes, terminal, out = dreamt_at_a_terminal
    assert codes == [0], terminal
    assert "sampling C_free" in terminal  # the progress display was on the terminal ...
    (record,) = records(out)  # ... and the record went to the file
    assert record["schema"] == "gmctl.dream/1" and record["generation"] == 0


def test_plan_at_a_terminal_loses_no_record(planned_at_a_terminal):
    codes, terminal, tty, plain_codes, plain = planned_at_a_terminal
    assert codes[0] in (0, 1), terminal
    assert plain_codes == codes
    seen = records(tty)
    assert len(seen) == 3 and all(r["schema"] == "gmctl.grasp/1" for r in seen)
    assert seen == records(plain)


def test_records_printed_on_the_terminal_keep_lines_of_their_own(terminal_store, planned_at_a_terminal):
    """stdout on the terminal too (``gmctl plan`` typed with no redirection): every record is on
    lines of its own above the progress bar; written past the bar, the first record began at the
    end of the bar's line and the bar's text stayed glued to it."""
    import fcntl
    import struct
    import termios

    *_, plain = planned_at_a_terminal
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 9000, 0, 0))  # a record fits a line
    proc = subprocess.Popen([sys.executable, "-m", "gmctl", "plan", "--object", "box", "-n", "3",
                             "--store", str(terminal_store)],
                            stdin=subprocess.DEVNULL, stdout=slave, stderr=slave, env=terminal_environment())
    os.close(slave)
    terminal = _drain(master, [proc]).decode("utf-8", "replace")
    os.close(master)
    assert proc.wait() in (0, 1), terminal
    display = pyte.Screen(9000, 40)
    pyte.Stream(display).feed(terminal)
    shown = [line.rstrip() for line in display.display if line.strip()]
    others = [line for line in shown if not line.startswith("{")]
    assert len(others) == 1 and others[0].startswith("gmctl plan: ") and "valid grasps on box" in others[0], shown
    assert records("\n".join(line for line in shown if line.startswith("{"))) == records(plain)


def test_plan_into_execute_at_a_terminal(terminal_store, tmp_path):
    pipeline = [["plan", "--object", "box", "-n", "3", "--store", terminal_store],
                ["execute", "--store", terminal_store, "--no-record"]]
    codes, terminal = at_terminal(pipeline, tmp_path / "tty.ndjson")
    assert codes[1] == 0, terminal
    plain_codes, plain = plainly(pipeline)
    assert plain_codes[1] == 0
    seen = records(tmp_path / "tty.ndjson")
    assert len(seen) == 3 and all(r["schema"] == "gmctl.outcome/1" for r in seen)
    assert seen == records(plain)
    assert "0/0" not in terminal


def test_execute_reading_a_file_at_a_terminal(terminal_store, planned_at_a_terminal, tmp_path):
    *_, plan = planned_at_a_terminal  # the grasps gmctl plan wrote with no terminal
    args = [["execute", "--store", terminal_store, "--no-record", "-"]]
    codes, terminal = at_terminal(args, tmp_path / "tty.ndjson", stdin_path=plan)
    assert codes == [0], terminal
    plain_codes, plain = plainly(args, stdin_path=plan)
    assert plain_codes == [0]
    assert len(records(tmp_path / "tty.ndjson")) == 3
    assert records(tmp_path / "tty.ndjson") == records(plain)


def test_execute_typed_alone_at_a_terminal_says_what_to_give_instead_of_waiting(tmp_path):
    """Nothing piped in (stdin the terminal) and no FILE: exit 2 at once naming what to give; it
    used to wait, silent, for grasp records typed at the terminal."""
    master, slave = pty.openpty()
    store = tmp_path / "store"
    proc = subprocess.Popen([sys.executable, "-m", "gmctl", "execute", "--store", str(store)],
                            stdin=slave, stdout=slave, stderr=slave, env=terminal_environment())
    os.close(slave)
    try:
        terminal = _drain(master, [proc], timeout=60).decode("utf-8", "replace")
    finally:
        os.close(master)
        if proc.poll() is None:  # still waiting for input: the defect
            proc.kill()
    assert proc.wait() == 2, terminal
    assert [line for line in screen(terminal) if line.startswith("gmctl")] == [
        "gmctl: error: no input: pipe grasp records into it (gmctl plan ... | gmctl execute), give FILE, "
        "or give - to type or paste records here (see 'gmctl execute --help')"]
    assert not store.exists()


def test_ctrl_c_during_execute_leaves_whole_records_and_records_nothing(terminal_store, planned_at_a_terminal,
                                                                          tmp_path):
    """Ctrl-C (the terminal's SIGINT) while execute works through a file: exit 130 with one line,
    the outcomes printed so far whole lines, and no experience batch (it is written at the end),
    so the store is as it was."""
    import signal

    from gmctl.store import Store

    *_, plan = planned_at_a_terminal
    grasps = tmp_path / "grasps.ndjson"
    grasps.write_text(plan.read_text() * 100)  # 300 grasps: seconds of work, cut short
    store = Store(terminal_store)
    before = store.experience_batches()
    master, slave = pty.openpty()
    with open(tmp_path / "out.ndjson", "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "gmctl", "execute", "--store", str(terminal_store), "-"],
                                stdin=open(grasps, "rb"), stdout=out, stderr=slave, env=terminal_environment())
        os.close(slave)
        seen = bytearray()
        deadline = time.monotonic() + 120
        while (tmp_path / "out.ndjson").stat().st_size == 0 and proc.poll() is None and time.monotonic() < deadline:
            if select.select([master], [], [], 0.05)[0]:
                seen += os.read(master, 65536)
        proc.send_signal(signal.SIGINT)
        seen += _drain(master, [proc])
        os.close(master)
    terminal = seen.decode("utf-8", "replace")
    assert proc.wait() == 130, terminal
    assert [line for line in screen(terminal) if line.startswith("gmctl")] == ["gmctl: aborted"]
    outcomes = records(tmp_path / "out.ndjson")  # every line parses: none was cut
    assert 0 < len(outcomes) < 300 and all(r["schema"] == "gmctl.outcome/1" for r in outcomes)
    assert (tmp_path / "out.ndjson").read_bytes().endswith(b"\n")
    assert store.experience_batches() == before and store.verify().sound


def test_report_at_a_terminal_writes_its_table_to_the_file(terminal_store, tmp_path):
    args = [["report", "--store", terminal_store]]
    codes, terminal = at_terminal(args, tmp_path / "tty.txt")
    assert codes == [0], terminal
    plain_codes, plain = plainly(args)
    assert plain_codes == [0]
    text = (tmp_path / "tty.txt").read_text()
    assert "generations in" in text and "P.1" in text  # `gmctl report > report.txt` is not empty
    assert text == plain
    assert "generations in" not in terminal


def test_evolve_at_a_terminal_writes_every_generation_record_to_the_file(tmp_path):
    tiny = ["--samples", "1500", "--grasps", "2", "--iterations", "5", "--attempts", "2", "--trees", "3",
            "--depth", "6", "--m-max", "4", "--generations", "1", "--objects", "box"]
    codes, terminal = at_terminal([["evolve", "--store", tmp_path / "tty", *tiny]], tmp_path / "tty.ndjson")
    assert codes == [0], terminal
    plain_codes, plain = plainly([["evolve", "--store", tmp_path / "plain", *tiny]])
    assert plain_codes == [0]
    seen = records(tmp_path / "tty.ndjson")
    assert [r["generation"] for r in seen] == [1] and all(r["schema"] == "gmctl.evolve/1" for r in seen)
    assert "evolving: generation" in terminal  # the bar was on the terminal, not in the file
    # ... and gone at the end, every note on a line of its own: none was written into the bar's line
    shown = screen(terminal)
    assert shown and all(line.startswith(("empty store", "gmctl evolve:")) for line in shown), shown
    # a batch is named by its writing time and process: the only other fields that may differ
    def comparable(rows):
        return [{k: v for k, v in r.items() if k not in {"batch", "dream_timings_s"}} for r in rows]
    assert comparable(seen) == comparable(records(plain))


#: Notes (``info``) and library warnings printed while each of gmctl's live displays runs.
NOTES_DURING_DISPLAYS = """
import logging, time
from gmctl.cli.common import info, progress, status
from gmctl.cli.evolve import _progress_bar
from gmctl.cli.main import _log_warnings_to_stderr

_log_warnings_to_stderr()
with progress("planning 3 grasps on 1 object(s)", 3) as advance:
    time.sleep(0.15)  # drawn at the start, and redrawn 10 times a second
    info("empty store s: bootstrapping generation 0")
    advance()
    logging.getLogger("gmctl.planner").warning("the store's cache is not writable")
    advance()
    time.sleep(0.15)
with status("waiting for the lock"):
    time.sleep(0.15)
    info("a note beside the spinner")
with _progress_bar(2) as (advance, log):
    time.sleep(0.15)
    log("gmctl evolve: generation 1")
    advance(1)
print("the result")
"""


def test_notes_printed_during_a_progress_display_keep_lines_of_their_own(tmp_path):
    """A note printed while a bar or spinner is drawn goes above it: written past the display, it
    landed at the end of the bar's line (``planning ... 0/3 0:00:00empty store ...``), and stayed
    there when the bar was erased."""
    master, slave = pty.openpty()
    with open(tmp_path / "out.txt", "wb") as out:
        proc = subprocess.Popen([sys.executable, "-c", NOTES_DURING_DISPLAYS], stdin=slave, stdout=out,
                                stderr=slave, env=terminal_environment())
    os.close(slave)
    terminal = _drain(master, [proc], timeout=60).decode("utf-8", "replace")
    os.close(master)
    assert proc.wait() == 0, terminal
    assert "planning 3 grasps" in terminal and "waiting for the lock" in terminal  # the displays were drawn
    assert screen(terminal) == ["empty store s: bootstrapping generation 0",
                                         "gmctl: warning: the store's cache is not writable",
                                         "a note beside the spinner", "gmctl evolve: generation 1"]
    assert (tmp_path / "out.txt").read_text() == "the result\n"
