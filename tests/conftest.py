"""Shared fixtures: run the real CLI entry point in-process."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest
from click.testing import CliRunner


@dataclass
class CliResult:
    exit_code: int
    stdout: str
    stderr: str

    def json(self):
        return json.loads(self.stdout)

    def ndjson(self):
        return [json.loads(line) for line in self.stdout.splitlines() if line.strip()]


def run_cli(args, input=None, env=None) -> CliResult:
    """Run ``gmctl ARGS`` through ``gmctl.cli.main.main`` (the console script's path),
    so the exit codes and one-line errors are those a user sees."""
    from gmctl.cli.main import main

    runner = CliRunner()
    with runner.isolation(input=input, env=env) as streams:
        out, err = streams[0], streams[1]
        try:
            main([str(a) for a in args])
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        stdout = out.getvalue().decode()
        stderr = err.getvalue().decode() if err is not None else ""
    return CliResult(code, stdout, stderr)


@pytest.fixture(scope="session")
def samples():
    """3000 uniform collision-free configurations (a small generation 0)."""
    from gmctl.hand.collision import sample_free

    return sample_free(3000, seed=5)


@pytest.fixture(scope="session")
def forest(samples):
    """The forest R trained on ``samples`` (the paper's settings), its reach standardised as a
    generation's is (gmctl.heuristic.scaling; the default alpha assumes it)."""
    from gmctl.heuristic.scaling import standardised
    from gmctl.heuristic.training import train_forest

    return standardised(train_forest(samples, seed=0), samples)


@pytest.fixture(scope="session")
def box():
    from gmctl.objects import load_object

    return load_object("box")


@pytest.fixture(scope="session")
def box_tree(box):
    """The HFTS of the box with the default parameters."""
    from gmctl.planner.hfts import build_hierarchy

    return build_hierarchy(box)


@pytest.fixture
def cli():
    """The CLI runner: ``cli(["hand", "--json"])`` -> CliResult."""
    return run_cli


def assert_clean_error(result: CliResult, exit_code: int, *needles: str) -> None:
    """A failed command: the exit code, one line on stderr, no traceback, the words."""
    assert result.exit_code == exit_code, (result.exit_code, result.stderr)
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) >= 1
    error_lines = [line for line in lines if line.startswith("gmctl: error")]
    assert len(error_lines) == 1, result.stderr
    for needle in needles:
        assert needle.lower() in result.stderr.lower(), (needle, result.stderr)
