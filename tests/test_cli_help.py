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
#: The control: a fresh interpreter that imports the planner loads the heavy libraries.
_IMPORT_PROBE = """
import sys
import {module}
print(" ".join(sorted(name for name in {heavy!r} if name in sys.modules)), file=sys.stderr)
"""


def _heavy_loaded(code: str, expect_usage: bool = True) -> set[str]:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    if expect_usage:
        assert "Usage:" in done.stdout, done.stderr
    return set(done.stderr.split("\n")[-2].split())


def _help_imports(args: tuple[str, ...]) -> set[str]:
    """The heavy libraries a fresh interpreter has imported after ``gmctl ARGS --help``."""
    return _heavy_loaded(_PROBE.format(args=list(args), heavy=HEAVY))


@pytest.mark.parametrize("path", [(), *(path for path, _ in _all_commands())], ids=lambda p: " ".join(p) or "gmctl")
def test_help_imports_no_heavy_library(path):
    assert _help_imports(path) == set()


def test_the_probe_sees_a_heavy_import():
    # the check can fail: the planner needs scikit-learn, pybullet and trimesh
    loaded = _heavy_loaded(_IMPORT_PROBE.format(module="gmctl.planner.plan", heavy=HEAVY), expect_usage=False)
    assert {"sklearn", "pybullet", "trimesh"} <= loaded


def test_evolve_and_report_help_show_the_defaults_the_protocols_use():
    from gmctl.cli.evolve import PRESET_NAMES
    from gmctl.cli.evolve import command as evolve_command
    from gmctl.cli.report import command as report_command
    from gmctl.report import evaluate
    from gmctl.workflow import evolve, rstar

    shown = {param.name: param.default for param in evolve_command.params}
    settings = evolve.EvolveSettings()
    assert PRESET_NAMES == evolve.preset_names()
    assert shown["objects"] == ",".join(settings.objects) == "rivella,box"
    assert (shown["grasps"], shown["max_generations"]) == (settings.grasps, settings.max_generations) == (20, 300)
    assert (shown["evaluate_grasps"], shown["evaluate_attempts"]) == (settings.evaluate_grasps,
                                                                       settings.evaluate_attempts) == (100, 1)
    assert (shown["p5_objects"], shown["p5_grasps"]) == (",".join(rstar.P5_OBJECTS), rstar.P5_GRASPS)
    assert (shown["stable_window"], shown["stable_fraction"]) == (settings.stability.window,
                                                                   settings.stability.fraction)
    assert {param.name: param.default for param in report_command.params}["grasps"] == evaluate.DEFAULT_GRASPS == 10


def test_ik_choices_are_the_workflow_s():
    from gmctl.cli.ik import IK_HEURISTICS
    from gmctl.workflow.ik import IK_HEURISTICS as WORKFLOW_HEURISTICS

    assert IK_HEURISTICS == WORKFLOW_HEURISTICS


def test_dream_presets_are_the_schedules_keys():
    from gmctl.manifold.evolve import PRESETS
    from gmctl.manifold.schedule import SCHEDULES

    assert sorted(SCHEDULES) == sorted(PRESETS)
