"""``gmctl ik``: records, object check, exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import assert_clean_error, copy_small_store, run_cli

from gmctl.errors import EXIT_FAILURE, EXIT_INPUT
from gmctl.hand.kinematics import forward_kinematics
from gmctl.schemas import validate

#: A pinch of the box's top end (box 0.05 x 0.09 x 0.14 centred): thumb on the +x face,
#: the coupled fingers on the -x face, the palm above the box. Reachable without collision.
BOX_PINCH = {
    "positions": [[-0.025, 0.033, 0.05], [0.025, 0.0, 0.05], [-0.025, -0.033, 0.05]],
    "normals": [[-1, 0, 0], [1, 0, 0], [-1, 0, 0]],
    "object": "box",
}


@pytest.fixture(scope="module")
def store(tmp_path_factory, small_store_template):
    """Generation 0 of ``gmctl dream --samples 3000 --trees 3 --depth 6`` (the session's, copied)."""
    return copy_small_store(small_store_template, tmp_path_factory.mktemp("ik") / "store")


def _ik(store, record, *args):
    return run_cli(["ik", "-", "--store", store, "--json", *args], input=json.dumps(record))


def test_box_pinch_is_realised_and_checked(store):
    result = _ik(store, BOX_PINCH)
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["schema"] == "gmctl.ik/1"
    assert record["valid"] is True and record["reason"] is None
    assert record["object"] == "box" and record["object_checked"] is True
    assert record["error_after_m"] < 1e-3 <= record["error_before_m"] + 1e-3
    pose = np.array(record["pose"])
    np.testing.assert_allclose(pose[:3, 3], record["position"])
    # the fingertips of the returned joints, placed by the returned pose, are on the contacts
    tips, _ = forward_kinematics(np.array(record["joints"]))
    placed = tips @ pose[:3, :3].T + pose[:3, 3]
    assert np.mean(np.linalg.norm(placed - np.array(BOX_PINCH["positions"]), axis=1)) == \
        pytest.approx(record["error_after_m"], abs=1e-9)
    assert record["heuristic"] == "forest" and record["generation"] == 0 and record["seed"] == 0
    assert len(record["code"]) == 6


def test_centre_only_skips_the_object_check(store):
    theta = np.array([0.0, 0.3, 0.5, 0.3, 0.5, 0.3, 0.5])
    tips, pads = forward_kinematics(theta)
    record = {"positions": tips.tolist(), "normals": (-pads).tolist(), "center": [0.0, 0.0, 0.2]}
    result = _ik(store, record, "--heuristic", "kdtree", "--seed", "4")
    assert result.exit_code == 0, result.stderr
    out = result.json()
    validate(out)
    assert out["object_checked"] is False and out["object"] is None
    assert out["object_collision"] == []
    assert out["heuristic"] == "kdtree" and out["seed"] == 4
    assert out["error_after_m"] < 1e-4


def test_unreachable_contacts_exit_1_with_a_record(store):
    record = {"positions": [[0.3, 0, 0], [-0.3, 0, 0], [0, 0.3, 0]],
              "normals": [[1, 0, 0], [-1, 0, 0], [0, 1, 0]], "center": [0, 0, 0]}
    result = _ik(store, record)
    assert result.exit_code == EXIT_FAILURE
    out = result.json()
    validate(out)
    assert out["valid"] is False and out["reason"] == "error_above_tolerance"


def test_same_seed_same_record(store):
    first, second = _ik(store, BOX_PINCH, "--seed", "3"), _ik(store, BOX_PINCH, "--seed", "3")
    assert first.stdout == second.stdout


def test_table_is_the_output(store):
    result = run_cli(["ik", "-", "--store", store], input=json.dumps(BOX_PINCH))
    assert result.exit_code == 0, result.stderr
    assert "error before" in result.stdout


@pytest.mark.parametrize("text, words", [
    ("{not json", ["malformed JSON"]),
    (json.dumps({"positions": [[0, 0, 0]], "normals": [[1, 0, 0]] * 3, "center": [0, 0, 0]}), ["positions"]),
    (json.dumps({**BOX_PINCH, "center": [0, 0, 0]}), ["object", "center"]),
    (json.dumps({**BOX_PINCH, "normals": [[0, 0, 0]] * 3}), ["zero length"]),
    (json.dumps({**BOX_PINCH, "object": "no_such_thing"}), ["unknown object"]),
])
def test_malformed_record_exits_3(store, text, words):
    result = run_cli(["ik", "-", "--store", store, "--json"], input=text)
    assert_clean_error(result, EXIT_INPUT, *words)
    assert result.stdout == ""


def test_help_has_an_example(cli):
    result = cli(["ik", "--help"])
    assert result.exit_code == 0
    assert "Example:" in result.stdout and "gmctl ik" in result.stdout


def test_ndjson_gives_one_record_a_line_and_exit_1_if_one_is_invalid(store):
    """plan's grasp records piped in (NDJSON): each line's result is the one it gives alone."""
    unreachable = {"positions": [[0.3, 0, 0], [-0.3, 0, 0], [0, 0.3, 0]],
                   "normals": [[1, 0, 0], [-1, 0, 0], [0, 1, 0]], "center": [0, 0, 0]}
    alone = [_ik(store, record).json() for record in (BOX_PINCH, unreachable)]
    both = run_cli(["ik", "-", "--store", store, "--json"],
                   input=json.dumps(BOX_PINCH) + "\n" + json.dumps(unreachable) + "\n")
    assert both.exit_code == EXIT_FAILURE  # one of them is not valid; both are printed
    assert [json.loads(line) for line in both.stdout.splitlines()] == alone
    valid = run_cli(["ik", "-", "--store", store, "--json"], input=json.dumps(BOX_PINCH) + "\n" + json.dumps(BOX_PINCH))
    assert valid.exit_code == 0 and [json.loads(line) for line in valid.stdout.splitlines()] == [alone[0]] * 2
    tables = run_cli(["ik", "-", "--store", store], input=json.dumps(BOX_PINCH) + "\n\n" + json.dumps(BOX_PINCH))
    assert tables.exit_code == 0 and "ik of line 1 " in tables.stdout and "ik of line 3 " in tables.stdout


def test_a_grasp_record_of_a_scaled_mesh_is_solved_on_that_mesh(store, tmp_path):
    """plan --mesh part_mm.stl --scale 0.001 | gmctl ik -: the record's source and scale give the
    object (ik looked the mesh's stem up as a built-in name, and failed); the same contacts on the
    built-in box give the same result."""
    from gmctl.objects import load_object

    mesh = tmp_path / "part_mm.stl"
    load_object("box").mesh.copy().apply_scale(1000.0).export(mesh)  # a CAD part in millimetres
    planned = run_cli(["plan", "--mesh", mesh, "--scale", "0.001", "-n", "1", "--store", store])
    assert planned.exit_code in (0, EXIT_FAILURE), planned.stderr
    (grasp,) = planned.ndjson()
    result = run_cli(["ik", "-", "--store", store, "--json"], input=json.dumps(grasp))
    assert result.exit_code in (0, EXIT_FAILURE), result.stderr
    solved = result.json()
    validate(solved)
    assert solved["object"] == "part_mm" and solved["object_checked"] is True
    on_box = _ik(store, {**grasp, "object": "box"}).json()
    assert {k: v for k, v in solved.items() if k != "object"} == {k: v for k, v in on_box.items() if k != "object"}


def test_a_bad_line_names_its_line_and_bootstraps_no_empty_store(tmp_path):
    empty = tmp_path / "store"
    text = json.dumps(BOX_PINCH) + "\n" + json.dumps({**BOX_PINCH, "object": "no_such_thing"}) + "\n"
    result = run_cli(["ik", "-", "--store", empty, "--json"], input=text)
    assert_clean_error(result, EXIT_INPUT, "line 2", "unknown object")
    assert result.stdout == "" and not empty.exists()
