"""``gmctl store verify|log|describe|clean`` and ``gmctl experience add``: output and error paths."""

from __future__ import annotations

import json
import multiprocessing
import os

import h5py
import numpy as np
import pytest
from helpers import assert_clean_error

from gmctl.errors import EXIT_FAILURE, EXIT_INPUT, EXIT_LOCKED, EXIT_STORE
from gmctl.objects import load_object
from gmctl.schemas import validate
from gmctl.store import GenerationData, Store

FORK = multiprocessing.get_context("fork")
JOINTS = [0.5, 0.0, 0.3, 0.0, 0.3, 0.0, 0.3]


def make_store(root, generations=2):
    rng = np.random.default_rng(0)
    store = Store(root)
    with store.lock():
        for index in range(generations):
            batch = store.add_experiences({"joints": rng.uniform(-1, 1, (3, 7)), "object": "box",
                                           "code": rng.random((3, 6))}) if index else None
            store.write_generation(GenerationData(
                samples=rng.uniform(-1, 1, (50, 7)), forest_arrays={"a": np.arange(3)},
                holdout=rng.uniform(-1, 1, (5, 7)), seed=3, params={"beta": 1.0}, parent=index - 1,
                n_r=np.ones(3 if index else 0, dtype=int), experience_joints=rng.normal(size=(3 if index else 0, 7)),
                consumed_batches=[batch] if batch else [],
                stats={"new_samples": 3 * index, "components": index, "holdout_error_m": 0.02}))
    return store


def lines(text):
    return [line for line in text.splitlines() if line.strip()]


# ---------------------------------------------------------------- store verify
def test_verify_a_sound_store(cli, tmp_path):
    make_store(tmp_path)
    result = cli(["store", "verify", "--store", tmp_path, "--json"])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["sound"] and record["generations"] == 2 and record["problems"] == []
    assert "sound" in result.stderr
    plain = cli(["store", "verify", "--store", tmp_path])
    assert plain.exit_code == 0 and plain.stdout == ""


def test_verify_damage_exits_4_with_one_line_per_problem(cli, tmp_path):
    make_store(tmp_path)
    path = tmp_path / "generations" / "gen-000001.h5"
    with h5py.File(path, "r") as h5:
        offset = h5["manifold/samples"].id.get_offset()
    with open(path, "r+b") as fh:
        fh.seek(offset)
        fh.write(b"\x00\x01\x02\x03")
    (tmp_path / "experiences" / ".tmp-left.h5.999999999.abcdef01").write_bytes(b"x")
    result = cli(["store", "verify", "--store", tmp_path, "--json"])
    assert_clean_error(result, EXIT_STORE, "damaged", "1 error")
    record = result.json()
    validate(record)
    assert not record["sound"] and record["errors"] == 1 and record["warnings"] == 1
    problem_lines = [line for line in lines(result.stderr) if line.startswith(("error:", "warning:"))]
    assert len(problem_lines) == 2
    assert any("gen-000001.h5" in line and "content_sha256" in line for line in problem_lines)


def test_verify_a_foreign_file(cli, tmp_path):
    make_store(tmp_path, 1)
    with h5py.File(tmp_path / "generations" / "gen-000001.h5", "w") as h5:
        h5["x"] = 1
    result = cli(["store", "verify", "--store", tmp_path])
    assert_clean_error(result, EXIT_STORE, "damaged")
    assert "gen-000001.h5 is not a gmctl file (no schema attribute)" in result.stderr


def test_verify_a_missing_store(cli, tmp_path):
    result = cli(["store", "verify", "--store", tmp_path / "nope"])
    assert_clean_error(result, EXIT_STORE, "is not a store", "--store")


def test_store_folder_from_the_environment(cli, tmp_path):
    make_store(tmp_path, 1)
    result = cli(["store", "log", "--json"], env={"GMCTL_STORE": str(tmp_path)})
    assert result.exit_code == 0 and len(result.ndjson()) == 1


# ---------------------------------------------------------------- store log
def test_log_json_and_table(cli, tmp_path):
    make_store(tmp_path, 3)
    result = cli(["store", "log", "--store", tmp_path, "--json"])
    assert result.exit_code == 0, result.stderr
    records = result.ndjson()
    for record in records:
        validate(record)
    assert [r["generation"] for r in records] == [0, 1, 2]
    assert [r["new_samples"] for r in records] == [0, 3, 6]
    assert [r["experiences"] for r in records] == [0, 3, 3]
    assert records[1]["holdout_error_m"] == 0.02 and records[1]["kdtree_holdout_error_m"] is None
    table = cli(["store", "log", "--store", tmp_path])
    assert table.exit_code == 0 and table.stderr == ""  # the table asked for is the output
    assert "generations in" in table.stdout and "components" in table.stdout
    rows = cli(["store", "log", "--store", tmp_path, "--csv"]).stdout.splitlines()
    assert rows[0] == "gen,created (UTC),samples,experiences,|S_n|,components,seed"
    assert [r.split(",")[4] for r in rows[1:]] == ["0", "3", "6"]


def test_log_of_an_empty_store_and_a_damaged_one(cli, tmp_path):
    result = cli(["store", "log", "--store", tmp_path])
    assert result.exit_code == 0 and "no generations" in result.stderr
    (tmp_path / "generations").mkdir()
    (tmp_path / "generations" / "gen-000000.h5").write_text("not hdf5")
    assert_clean_error(cli(["store", "log", "--store", tmp_path]), EXIT_STORE, "gen-000000.h5",
                       "is not an HDF5 file", "move it out")
    assert_clean_error(cli(["store", "log", "--store", tmp_path / "nope"]), EXIT_STORE, "no such folder")


def test_describe_prints_the_layout_document(cli, tmp_path):
    make_store(tmp_path, 2)
    result = cli(["store", "describe", "--store", tmp_path])
    assert result.exit_code == 0, result.stderr
    document = result.json()
    validate(document)
    assert {f["schema"] for f in document["files"]} == {"gmctl.generation/1", "gmctl.experiences/1"}
    # a script that passes --json to every command gets the same document here
    assert cli(["store", "describe", "--json", "--store", tmp_path]).json() == document


# ---------------------------------------------------------------- store clean and the lock
def _hold_lock(root, ready, release):
    with Store(root).lock():
        ready.set()
        release.wait(30)


def test_clean_on_a_locked_store_exits_5_naming_the_holder(cli, tmp_path):
    make_store(tmp_path, 1)
    leftover = tmp_path / "generations" / ".tmp-gen-000001.h5.999999999.abcdef01"
    leftover.write_bytes(b"x")
    ready, release = FORK.Event(), FORK.Event()
    holder = FORK.Process(target=_hold_lock, args=(tmp_path, ready, release))
    holder.start()
    try:
        assert ready.wait(30)
        result = cli(["store", "clean", "--store", tmp_path, "--wait", "0.1"])
        assert_clean_error(result, EXIT_LOCKED, f"pid {holder.pid}", "LOCK", "--wait")
        assert leftover.exists()
        # readers take no lock
        assert cli(["store", "log", "--store", tmp_path, "--json"]).exit_code == 0
        assert cli(["store", "verify", "--store", tmp_path]).exit_code == 0
    finally:
        release.set()
        holder.join(30)
    result = cli(["store", "clean", "--store", tmp_path])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["removed"] == [str(leftover)] and not leftover.exists()


def test_clean_refuses_a_negative_wait(cli, tmp_path):
    result = cli(["store", "clean", "--store", tmp_path, "--wait", "-1"])
    assert_clean_error(result, 2, "--wait")


# ---------------------------------------------------------------- experience add
def write_ndjson(path, records):
    path.write_text("".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in records))
    return path


def test_experience_add_imports_and_computes(cli, tmp_path):
    store_dir = tmp_path / "store"
    box = load_object("box")
    records = [
        {"joints": JOINTS, "object": "box", "quality": 0.05, "generation": 2, "seed": 11,
         "pose": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.12], [0, 0, 0, 1]]},
        {"joints": JOINTS, "object": "box", "mesh_hash": box.mesh_hash,
         "positions": [[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.03]]},
        {"schema": "gmctl.experience/1", "joints": JOINTS, "object": "pen", "r": 0.004},
        {"joints": JOINTS, "object": "pen"},
    ]
    source = write_ndjson(tmp_path / "in.ndjson", records)
    result = cli(["experience", "add", source, "--store", store_dir])
    assert result.exit_code == 0, result.stderr
    summary = result.json()
    validate(summary)
    assert summary["count"] == 4 and summary["objects"] == {"box": 2, "pen": 2} and summary["r_known"] == 3
    store = Store(store_dir)
    assert store.pending_batches() == [summary["batch"]]
    rows = store.load_experiences()
    assert rows.source.tolist() == ["import"] * 4
    assert rows.generation.tolist() == [2, -1, -1, -1] and rows.seed.tolist() == [11, -1, -1, -1]
    assert rows.mesh_hash[0] == box.mesh_hash
    assert rows.quality[0] == 0.05 and np.isnan(rows.quality[1])
    from gmctl.grasp.code import contact_radius, grasp_code
    from gmctl.hand.kinematics import forward_kinematics

    tips, pads = forward_kinematics(np.array(JOINTS))
    np.testing.assert_allclose(rows.code, np.tile(grasp_code(tips, pads), (4, 1)))
    moved = tips + np.array([0, 0, -0.12])
    np.testing.assert_allclose(rows.r[0], contact_radius(moved, box.center_mass))
    np.testing.assert_allclose(rows.r[1], np.linalg.norm(np.array([0.01, 0.02, 0.03]) / 3))
    assert rows.r[2] == 0.004 and np.isnan(rows.r[3])


def test_experience_add_from_stdin_and_empty_input(cli, tmp_path):
    line = json.dumps({"joints": JOINTS, "object": "ball"})
    result = cli(["experience", "add", "-", "--store", tmp_path], input=line + "\n")
    assert result.exit_code == 0 and result.json()["count"] == 1
    empty = cli(["experience", "add", "--store", tmp_path], input="\n")
    assert_clean_error(empty, EXIT_FAILURE, "no records in stdin", "gmctl execute")  # a broken upstream
    assert empty.stdout == "" and len(Store(tmp_path).experience_batches()) == 1
    failed = json.dumps({"schema": "gmctl.outcome/1", "success": False, "joints": JOINTS, "object": "ball"})
    none = cli(["experience", "add", "--store", tmp_path], input=failed + "\n")
    assert none.exit_code == 0 and none.json()["count"] == 0 and none.json()["batch"] is None
    assert "no experience among the 1 record(s)" in none.stderr
    assert len(Store(tmp_path).experience_batches()) == 1


def test_experience_add_dry_run_writes_nothing(cli, tmp_path):
    line = json.dumps({"joints": JOINTS, "object": "ball"})
    result = cli(["experience", "add", "--dry-run", "--store", tmp_path], input=line)
    assert result.exit_code == 0 and result.json()["count"] == 1 and result.json()["batch"] is None
    assert Store(tmp_path).experience_batches() == []


@pytest.mark.parametrize("bad, words", [
    ({"joints": [0.5, 0, 0.3, 0, 9, 0, 0.3], "object": "box"}, ["line 2", "thumb_distal", "limits"]),
    ({"joints": JOINTS, "object": "bocks"}, ["line 2", "unknown object", "bocks"]),
    ({"joints": JOINTS}, ["line 2", "object", "required"]),
    ({"joints": JOINTS[:3], "object": "box"}, ["line 2", "joints"]),
    ({"joints": JOINTS, "object": "box", "qualty": 1}, ["line 2", "qualty"]),
    ({"joints": JOINTS, "object": "box", "mesh_hash": "0" * 64}, ["line 2", "mesh_hash", "another mesh"]),
    ({"joints": JOINTS, "object": "box", "pose": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
     ["line 2", "rotation"]),
    ("{not json", ["line 2", "malformed JSON"]),
])
def test_a_bad_record_rejects_the_whole_batch(cli, tmp_path, bad, words):
    source = write_ndjson(tmp_path / "in.ndjson", [{"joints": JOINTS, "object": "box"}, bad])
    result = cli(["experience", "add", source, "--store", tmp_path / "store"])
    assert_clean_error(result, EXIT_INPUT, *words)
    assert result.stdout == ""
    assert Store(tmp_path / "store").experience_batches() == []


def test_experience_add_missing_file(cli, tmp_path):
    result = cli(["experience", "add", tmp_path / "missing.ndjson", "--store", tmp_path])
    assert_clean_error(result, EXIT_INPUT, "not found", "missing.ndjson")


@pytest.mark.parametrize("args", [["store"], ["store", "verify"], ["store", "log"], ["store", "describe"],
                                  ["store", "clean"], ["experience"], ["experience", "add"]])
def test_help_has_an_example(cli, args):
    result = cli(args + ["--help"])
    assert result.exit_code == 0 and "Example:" in result.stdout


def test_the_import_schema_accepts_minimal_records():
    validate({"joints": JOINTS, "object": "box"}, "gmctl.experience/1")
    assert os.path.exists(os.path.join(os.path.dirname(__file__), "..", "schemas", "gmctl.import.v1.json"))
