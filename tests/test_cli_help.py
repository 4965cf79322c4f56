"""Every command and subcommand has help with an example; errors are one clean line."""

from __future__ import annotations

import click
import pytest
from helpers import assert_clean_error

from gmctl.cli.main import SUBCOMMANDS
from gmctl.cli.main import cli as group


def _all_commands():
    ctx = click.Context(group)
    for name in SUBCOMMANDS:
        command = group.get_command(ctx, name)
        yield (name,), command
        if isinstance(command, click.Group):
            for sub in command.list_commands(ctx):
                yield (name, sub), command.get_command(ctx, sub)


@pytest.mark.parametrize("path,command", list(_all_commands()), ids=lambda v: " ".join(v) if isinstance(v, tuple) else "")
def test_help_has_an_example(cli, path, command):
    result = cli([*path, "--help"])
    assert result.exit_code == 0, result.stderr
    assert "Example" in result.stdout, f"gmctl {' '.join(path)} --help has no example"
    assert "gmctl " in result.stdout.split("Example", 1)[1]


def test_top_level_help_lists_every_command(cli):
    result = cli(["--help"])
    assert result.exit_code == 0
    for name in SUBCOMMANDS:
        assert name in result.stdout


def test_unknown_command_is_a_usage_error(cli):
    assert_clean_error(cli(["nonsense"]), 2, "nonsense")


def test_unknown_option_is_a_usage_error(cli):
    assert_clean_error(cli(["report", "--frobnicate"]), 2, "frobnicate")


def test_version(cli):
    result = cli(["--version"])
    assert result.exit_code == 0 and "gmctl" in result.stdout
