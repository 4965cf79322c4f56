"""Every command and subcommand has help with an example; errors are one clean line."""

from __future__ import annotations

import subprocess
import sys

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


# ------------------------------------------------------------------ start-up: --help loads no heavy library
#: Libraries that make start-up slow (seconds on a loaded machine); --help must not import them.
HEAVY = ("sklearn", "pybullet", "trimesh", "h5py", "jsonschema", "rich")
# report and evolve are left out: their --help shows defaults defined beside code that needs the
# core (report: the evaluation's DEFAULT_GRASPS; evolve: the protocol's settings).
_PROBE = """
import sys
sys.argv = ["gmctl", *{args!r}, "--help"]
from gmctl.cli.main import main
try:
    main()
except SystemExit:
    pass
print(" ".join(sorted(name for name in {heavy!r} if name in sys.modules)), file=sys.stderr)
"""


def _help_imports(args: tuple[str, ...]) -> set[str]:
    """The heavy libraries a fresh interpreter has imported after ``gmctl ARGS --help``."""
    done = subprocess.run([sys.executable, "-c", _PROBE.format(args=list(args), heavy=HEAVY)],
                          capture_output=True, text=True, timeout=120)
    assert "Usage:" in done.stdout, done.stderr
    return set(done.stderr.split("\n")[-2].split())


@pytest.mark.parametrize("path", [(), ("plan",), ("execute",), ("dream",), ("ik",), ("quality",), ("train",),
                                  ("store", "log"), ("objects", "show"), ("experience", "add"), ("export",),
                                  ("render",), ("hand",)], ids=lambda p: " ".join(p) or "gmctl")
def test_help_imports_no_heavy_library(path):
    assert _help_imports(path) == set()


def test_the_probe_sees_a_heavy_import():
    # the check can fail: report's --help still loads the core (HEAVY_HELP)
    assert {"sklearn", "pybullet", "trimesh"} <= _help_imports(("report",))


def test_ik_choices_are_the_workflow_s():
    from gmctl.cli.ik import IK_HEURISTICS
    from gmctl.workflow.ik import IK_HEURISTICS as WORKFLOW_HEURISTICS

    assert IK_HEURISTICS == WORKFLOW_HEURISTICS


def test_dream_presets_are_the_schedules_keys():
    from gmctl.manifold.evolve import PRESETS
    from gmctl.manifold.schedule import SCHEDULES

    assert sorted(SCHEDULES) == sorted(PRESETS)
