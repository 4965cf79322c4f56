"""``gmctl execute``: grasp records in, outcome records out, successes recorded as one batch."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import assert_clean_error
from test_execute import ball_grasp_record

from gmctl.objects import load_object
from gmctl.schemas import validate
from gmctl.store import Store


@pytest.fixture(scope="module")
def ball():
    return load_object("ball")


@pytest.fixture(scope="module")
def good(ball):
    return ball_grasp_record(ball)


@pytest.fixture(scope="module")
def far(good):
    pose = np.array(good["pose"])
    pose[:3, 3] += [0.0, 0.0, 0.5]
    return {**good, "pose": pose.tolist()}


def ndjson(*records):
    return "".join(json.dumps(r) + "\n" for r in records)


def batches(store_dir):
    return Store(store_dir).experience_batches()


def test_successes_are_printed_and_recorded_as_one_batch(cli, tmp_path, good, far, ball):
    store = tmp_path / "store"
    result = cli(["execute", "-", "--store", store], input=ndjson(good, far, good))
    assert result.exit_code == 0, result.stderr
    outcomes = result.ndjson()
    assert [o["line"] for o in outcomes] == [1, 2, 3]
    assert [o["index"] for o in outcomes] == [good.get("index"), far.get("index"), good.get("index")]
    for outcome in outcomes:
        validate(outcome)
    assert [o["success"] for o in outcomes] == [True, False, True]
    assert [o["reason"] for o in outcomes] == [None, "no_contact", None]
    assert outcomes[0]["object"] == {"name": "ball", "mesh_hash": ball.mesh_hash, "source": "builtin", "scale": 1.0}
    assert outcomes[0]["quality"] > 0.01 and outcomes[0]["force_closure"]
    assert outcomes[0]["planned_quality"] == good["quality"]
    assert (outcomes[0]["generation"], outcomes[0]["seed"]) == (0, 7)
    assert "2/3 grasps succeeded; recorded batch" in result.stderr

    names = batches(store)
    assert len(names) == 1 and names[0] in result.stderr
    experiences = Store(store).load_experiences()
    assert len(experiences) == 2
    np.testing.assert_allclose(experiences.joints[0], outcomes[0]["joints"])
    assert experiences.object.tolist() == ["ball", "ball"]
    assert experiences.mesh_hash.tolist() == [ball.mesh_hash] * 2
    assert experiences.source.tolist() == ["simulation"] * 2
    assert experiences.generation.tolist() == [0, 0] and experiences.seed.tolist() == [7, 7]
    np.testing.assert_allclose(experiences.quality, [outcomes[0]["quality"], outcomes[2]["quality"]])
    assert np.all(np.isfinite(experiences.r)) and np.all(experiences.r < 0.01)
    assert Store(store).pending_batches() == names


def test_reads_a_file(cli, tmp_path, good):
    path = tmp_path / "grasps.ndjson"
    path.write_text(ndjson(good))
    result = cli(["execute", path, "--store", tmp_path / "store", "--no-record"])
    assert result.exit_code == 0, result.stderr
    assert result.ndjson()[0]["success"]


def test_no_record_writes_nothing(cli, tmp_path, good):
    store = tmp_path / "store"
    result = cli(["execute", "--store", store, "--no-record"], input=ndjson(good))
    assert result.exit_code == 0
    assert result.ndjson()[0]["success"]
    assert "1/1 grasps succeeded; nothing recorded (--no-record)" in result.stderr
    assert not store.exists()


def test_no_success_writes_no_batch(cli, tmp_path, far):
    store = tmp_path / "store"
    result = cli(["execute", "--store", store], input=ndjson(far, {**far, "valid": False}))
    assert result.exit_code == 0
    assert [o["reason"] for o in result.ndjson()] == ["no_contact", "invalid_plan"]
    for outcome in result.ndjson():
        validate(outcome)
        assert outcome["positions"] is None and outcome["quality"] is None and not outcome["success"]
    assert "0/2 grasps succeeded; nothing recorded" in result.stderr
    assert batches(store) == []


def test_min_quality_option(cli, tmp_path, good):
    result = cli(["execute", "--store", tmp_path / "s", "--min-quality", "5"], input=ndjson(good))
    assert result.exit_code == 0
    outcome = result.ndjson()[0]
    assert outcome["reason"] == "low_quality" and outcome["force_closure"]
    assert batches(tmp_path / "s") == []


def test_a_byte_order_mark_before_the_first_record_is_ignored(cli, tmp_path, good):
    """Grasps saved by an editor that starts UTF-8 with a byte order mark: from stdin and from a
    file, the same outcomes as without it."""
    plain = cli(["execute", "-", "--no-record", "--store", tmp_path / "s"], input=ndjson(good, good))
    assert plain.exit_code == 0, plain.stderr
    path = tmp_path / "grasps.ndjson"
    path.write_text("\ufeff" + ndjson(good, good), encoding="utf-8")
    for args, text in ((["-"], "\ufeff" + ndjson(good, good)), ([str(path)], None)):
        result = cli(["execute", *args, "--no-record", "--store", tmp_path / "s"], input=text)
        assert result.exit_code == 0, result.stderr
        assert result.ndjson() == plain.ndjson()


def test_malformed_json_on_line_2_fails_and_writes_nothing(cli, tmp_path, good):
    store = tmp_path / "store"
    result = cli(["execute", "--store", store], input=ndjson(good) + "{not json\n" + ndjson(good))
    assert_clean_error(result, 3, "line 2")
    assert result.stdout == ""          # nothing was executed
    assert batches(store) == []


@pytest.mark.parametrize("change, words", [
    ({"joints": [0.0, 9.0, 0, 0, 0, 0, 0]}, "finger1_proximal"),
    ({"pose": np.diag([1.0, 1.0, -1.0, 1.0]).tolist()}, "proper rotation"),
    ({"pose": [[1, 0, 0, 0]]}, "4x4"),
    ({"joints": None}, "joint"),
    ({"object": {"name": "no_such_object"}}, "--mesh"),
])
def test_bad_record_on_line_2_names_it(cli, tmp_path, good, change, words):
    store = tmp_path / "store"
    bad = {**good, **change}
    result = cli(["execute", "--store", store], input=ndjson(good, bad))
    assert_clean_error(result, 3, "line 2", words)
    assert result.stdout == ""
    assert batches(store) == []


def test_mesh_hash_mismatch_is_refused(cli, tmp_path, good):
    record = {**good, "object": {"name": "ball", "mesh_hash": "0" * 64}}
    result = cli(["execute", "--store", tmp_path / "s"], input=ndjson(record))
    assert_clean_error(result, 3, "line 1", "mesh_hash", "ball")


def test_user_mesh_needs_a_matching_hash(cli, tmp_path, good, ball):
    path = tmp_path / "myball.stl"
    ball.mesh.export(path)
    user = load_object(path)
    record = {**good, "object": {"name": "myball", "mesh_hash": user.mesh_hash}}
    # without --mesh the object is unknown
    assert_clean_error(cli(["execute", "--no-record"], input=ndjson(record)), 3, "myball", "--mesh")
    # with the mesh it runs on it
    result = cli(["execute", "--store", tmp_path / "s", "--mesh", path], input=ndjson(record))
    assert result.exit_code == 0, result.stderr
    outcome = result.ndjson()[0]
    assert outcome["success"] and outcome["object"]["mesh_hash"] == user.mesh_hash
    assert outcome["object"]["source"] == str(path) and outcome["object"]["name"] == "myball"
    assert Store(tmp_path / "s").load_experiences().mesh_hash.tolist() == [user.mesh_hash]
    # the same mesh scaled is another mesh: refused
    result = cli(["execute", "--no-record", "--mesh", path, "--scale", "2"], input=ndjson(record))
    assert_clean_error(result, 3, "mesh_hash", "--mesh")


def test_missing_file_is_an_input_error(cli, tmp_path):
    assert_clean_error(cli(["execute", tmp_path / "nope.ndjson", "--no-record"]), 3, "not found")


def test_empty_input_is_a_failure_a_script_notices(cli, tmp_path):
    result = cli(["execute", "--store", tmp_path / "s"], input="")
    assert_clean_error(result, 1, "no grasp records in stdin", "gmctl plan")
    assert result.stdout == "" and not (tmp_path / "s").exists()
    blank = tmp_path / "blank.ndjson"
    blank.write_text("\n\n")
    assert_clean_error(cli(["execute", blank, "--no-record"]), 1, "no grasp records in", "blank.ndjson")


def test_a_record_names_its_mesh_so_execute_needs_no_mesh_option(cli, tmp_path, good, ball):
    path = tmp_path / "part_mm.stl"
    ball.mesh.copy().apply_scale(1000).export(path)  # a mesh in millimetres
    user = load_object(path, scale=0.001)
    record = {**good, "object": {"name": "part_mm", "mesh_hash": user.mesh_hash, "source": str(path),
                                 "scale": 0.001}}
    result = cli(["execute", "--no-record"], input=ndjson(record))
    assert result.exit_code == 0, result.stderr
    (outcome,) = result.ndjson()
    assert outcome["success"] and outcome["object"] == record["object"]
    # and the outcome goes round again: execute takes its own outcome records
    again = cli(["execute", "--no-record"], input=ndjson(outcome))
    assert again.exit_code == 0, again.stderr
    assert again.ndjson()[0]["success"] and again.ndjson()[0]["object"] == record["object"]
    # a source whose mesh changed since is refused by its hash
    ball.mesh.copy().apply_scale(1100).export(path)
    assert_clean_error(cli(["execute", "--no-record"], input=ndjson(record)), 3, "mesh_hash", "part_mm")


def test_help_has_an_example(cli):
    result = cli(["execute", "--help"])
    assert result.exit_code == 0
    assert "Example:" in result.stdout and "gmctl plan" in result.stdout
