"""The test suite as the measured checkout's own ``make test`` runs it: wall time and tests passed.

The ``test`` target of the Makefile in the current folder runs with this interpreter (``BIN``) and
its install step taken as done (``make -o .venv/.installed``: nothing is installed or rebuilt), so
``python -m bench --baseline DIR --same-bench bench_suite`` times the baseline's suite with the
baseline's own command (a8b8c91 ran its 560 tests in one process; main runs two workers), both
sides alternating on the same machine. Issue 9 asks for 90 s where a8b8c91 took 166 s: 0.54x
a8b8c91 measured back to back. The suites differ in size, so the time per passed test is printed
too. A failing test is reported (stderr), not fatal: the baseline's suite may fail where it no
longer matches its environment.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

from bench.util import figure

#: pytest's last line: "1110 passed, 2 skipped in 99.95s (0:01:39)"
_SUMMARY = re.compile(r"(?P<count>\d+) (?P<outcome>passed|failed|errors?|skipped|xfailed|xpassed)\b")


def outcome_counts(output: str) -> dict[str, int]:
    """The counts of pytest's summary line (the last line naming them) in ``output``.

    Returns
    -------
    dict of str to int
        ``passed``, ``failed``, ``error``, ``skipped`` ...: the counts printed (0 when absent).

    Raises
    ------
    ValueError
        ``output`` holds no summary line (pytest did not run to the end).
    """
    for line in reversed(output.splitlines()):
        if " in " in line and _SUMMARY.search(line):
            counts = {"passed": 0, "failed": 0, "error": 0, "skipped": 0}
            for match in _SUMMARY.finditer(line):
                outcome = "error" if match["outcome"].startswith("error") else match["outcome"]
                counts[outcome] = int(match["count"])
            return counts
    raise ValueError("no pytest summary line in the output of make test")


def run() -> None:
    folder = Path.cwd()
    command = ["make", "-s", "--no-print-directory", "-o", ".venv/.installed", "test",
               f"BIN={Path(sys.executable).parent}"]
    # bytecode kept, as on a CI machine: the baseline's make test does not clear this as main's does
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    start = time.perf_counter()
    done = subprocess.run(command, cwd=folder, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - start
    try:
        counts = outcome_counts(done.stdout)
    except ValueError:
        raise SystemExit(f"bench_suite: `make test` in {folder} printed no pytest summary (exit {done.returncode}):\n"
                         f"{(done.stdout + done.stderr)[-2000:]}") from None
    if counts["failed"] or counts["error"]:
        print(f"bench_suite: {counts['failed']} failed and {counts['error']} errors in {folder}'s suite; its time "
              "still counts", file=sys.stderr, flush=True)
    figure("make test: wall", wall, "s", target="90 s where a8b8c91 took 166 s: 0.54x a8b8c91's with --baseline")
    figure("make test: tests passed", counts["passed"], "")
    figure("make test: wall per passed test", 1000 * wall / max(counts["passed"], 1), "ms")
