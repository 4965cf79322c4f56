"""Every command and subcommand has help with an example; errors are one clean line."""

from __future__ import annotations

import json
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


#: Commands whose output is not JSON: export's format is --format, hand urdf writes XML.
WITHOUT_JSON = {("export",), ("hand", "urdf")}


@pytest.mark.parametrize("path,command", [(p, c) for p, c in _all_commands() if not isinstance(c, click.Group)],
                         ids=lambda v: " ".join(v) if isinstance(v, tuple) else "")
def test_every_command_accepts_json(cli, path, command):
    """--json, typed out of habit, is never an error: a command whose output is always JSON takes
    it (hidden from its help), the others print JSON instead of their table."""
    names = {opt for param in command.params for opt in getattr(param, "opts", [])}
    assert ("--json" in names) != (path in WITHOUT_JSON), f"gmctl {' '.join(path)}"
    if path not in WITHOUT_JSON:
        assert cli([*path, "--json", "--help"]).exit_code == 0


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
HEAVY = ("sklearn", "pybullet", "trimesh", "h5py", "jsonschema", "rich", "numba")
#: One interpreter shows the help of each command in turn and says, per command, whether it printed
#: its usage and which heavy libraries its help loaded. What one help imports stays loaded for the
#: next, which is why the probe stops after a help that loaded a heavy library (the next ones are
#: shown by a fresh interpreter): each help is judged with no heavy library loaded before it, and a
#: help's light imports load everything they import, so they hide no heavy import from a later one.
#: The control, once every help is shown: the same interpreter imports the planner, which loads the
#: heavy libraries, and says which it sees.
_PROBE = """
import contextlib, importlib, io, json, sys
from gmctl.cli.main import main
for args in {paths!r}:
    shown = io.StringIO()
    sys.argv = ["gmctl", *args, "--help"]
    with contextlib.redirect_stdout(shown):
        try:
            main()
        except SystemExit:
            pass
    heavy = sorted(name for name in {heavy!r} if name in sys.modules)
    print(json.dumps({{"path": args, "usage": "Usage:" in shown.getvalue(), "heavy": heavy}}), flush=True)
    if heavy:
        break
else:
    importlib.import_module({control!r})
    print(json.dumps({{"control": sorted(name for name in {heavy!r} if name in sys.modules)}}), flush=True)
"""
#: What the control imports: the planner needs numba, pybullet and trimesh (scikit-learn only when it
#: builds a hierarchy: ``gmctl.lazy``).
CONTROL = "gmctl.planner.plan"
HELP_PATHS = [(), *(path for path, _ in _all_commands())]


@pytest.fixture(scope="module")
def help_imports() -> dict:
    """For every command path: ``{"usage": printed its usage, "heavy": heavy libraries its --help
    loaded}``, and under ``"control"`` the heavy libraries the probe saw after importing CONTROL;
    from as few fresh interpreters as ``_PROBE`` needs (one when no help loads any)."""
    found: dict = {}
    while "control" not in found:
        remaining = [list(path) for path in HELP_PATHS if path not in found]
        done = subprocess.run([sys.executable, "-c", _PROBE.format(paths=remaining, heavy=HEAVY, control=CONTROL)],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        lines = [json.loads(line) for line in done.stdout.splitlines()]
        assert lines, done.stderr
        found.update({tuple(line["path"]) if "path" in line else "control": line.get("control", line)
                      for line in lines})
    return found


@pytest.mark.parametrize("path", HELP_PATHS, ids=lambda p: " ".join(p) or "gmctl")
def test_help_imports_no_heavy_library(help_imports, path):
    assert help_imports[path]["usage"], path
    assert help_imports[path]["heavy"] == []


def test_the_probe_sees_a_heavy_import(help_imports):
    # the check can fail: the probe that judged the helps sees what importing the planner loads
    assert {"numba", "pybullet", "trimesh"} <= set(help_imports["control"])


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


@pytest.mark.parametrize("args", [[], ["store"], ["experience"]], ids=["gmctl", "store", "experience"])
def test_a_group_typed_alone_shows_its_help_not_an_error_line(cli, args):
    result = cli(args)
    assert result.exit_code == 2
    assert result.stderr.startswith("Usage: gmctl") and "Commands:" in result.stderr
    assert "gmctl: error" not in result.stderr and result.stdout == ""
