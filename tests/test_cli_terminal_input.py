"""Commands that read records, typed alone at a terminal: a usage error saying what to give, not a
silent wait for input; ``-`` reads what is typed there, after a note on how to end it."""

from __future__ import annotations

import json

import pytest
from helpers import assert_clean_error

import gmctl.cli.common
from gmctl.errors import EXIT_USAGE

BALL_CONTACTS = {"positions": [[0.035, 0, 0], [-0.0175, 0.0303, 0], [-0.0175, -0.0303, 0]],
                 "normals": [[1, 0, 0], [-0.5, 0.866, 0], [-0.5, -0.866, 0]], "object": "ball"}

READERS = {
    "execute": ["execute"],
    "quality": ["quality"],
    "ik": ["ik"],
    "experience add": ["experience", "add"],
    "export": ["export"],
    "render": ["render", "-o", "grasp.png"],
}


@pytest.fixture
def at_a_terminal(monkeypatch):
    """stdin is a terminal: nothing is piped in."""
    monkeypatch.setattr(gmctl.cli.common, "stdin_is_terminal", lambda: True)


@pytest.mark.parametrize("command", READERS.values(), ids=READERS.keys())
def test_nothing_given_at_a_terminal_is_a_usage_error_naming_what_to_give(cli, tmp_path, monkeypatch,
                                                                         at_a_terminal, command):
    monkeypatch.chdir(tmp_path)
    store = ["--store", tmp_path / "store"] if command[0] in ("execute", "ik", "experience") else []
    result = cli([*command, *store])
    assert_clean_error(result, EXIT_USAGE, "no input", "pipe", "give FILE", "give - to type")
    assert command[0] in result.stderr.split("|")[1]  # the example pipes into this command
    assert list(tmp_path.iterdir()) == []  # no store bootstrapped, no picture


def test_a_dash_at_a_terminal_reads_the_typed_records_after_a_note(cli, at_a_terminal):
    typed = json.dumps(BALL_CONTACTS) + "\n"
    result = cli(["quality", "-"], input=typed)
    assert result.exit_code == 0, result.stderr
    assert result.json()["force_closure"]
    assert "Ctrl-D ends them" in result.stderr


def test_piped_input_needs_no_dash_and_gets_no_note(cli):
    result = cli(["quality"], input=json.dumps(BALL_CONTACTS))
    assert result.exit_code == 0, result.stderr
    assert result.json()["force_closure"] and "Ctrl-D" not in result.stderr
