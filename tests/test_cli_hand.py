"""``gmctl hand``: joints, fk, sample (output records, files, errors)."""

from __future__ import annotations

import csv
import io

import h5py
import numpy as np
import pytest
from helpers import assert_clean_error

from gmctl.errors import EXIT_INPUT, EXIT_USAGE
from gmctl.hand.collision import SelfCollisionChecker
from gmctl.hand.kinematics import forward_kinematics
from gmctl.hand.model import JOINT_NAMES, LOWER, UPPER
from gmctl.schemas import validate


def test_hand_json_lists_joints_and_fingertips(cli):
    result = cli(["hand", "--json"])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["schema"] == "gmctl.hand/1"
    assert [j["name"] for j in record["joints"]] == list(JOINT_NAMES) == record["joint_order"]
    assert [j["lower"] for j in record["joints"]] == LOWER.tolist()
    assert [j["upper"] for j in record["joints"]] == UPPER.tolist()
    assert record["fingertips"] == ["finger1", "thumb", "finger2"]


def test_hand_table_is_the_output(cli):
    result = cli(["hand"])
    assert result.exit_code == 0
    assert result.stderr == ""
    assert "finger1_distal" in result.stdout and "1.5708" in result.stdout
    rows = list(csv.reader(io.StringIO(cli(["hand", "--csv"]).stdout)))
    assert rows[0] == ["#", "joint", "lower (rad)", "upper (rad)"] and len(rows) == 8  # units: CSV has no title
    assert rows[2][1] == "finger1_proximal" and float(rows[2][2]) == pytest.approx(-1.5708)


def test_fk_json_matches_the_kinematics(cli):
    joints = [0.2, 0.1, 0.1, 0.1, 0.2, 0.1, 0.1]
    result = cli(["hand", "fk", "--joints", ",".join(map(str, joints)), "--json"])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    positions, normals = forward_kinematics(np.array(joints))
    np.testing.assert_allclose(record["positions"], positions)
    np.testing.assert_allclose(record["normals"], normals)
    assert record["joints"] == joints
    with SelfCollisionChecker() as checker:
        assert record["self_collision"] is checker.in_collision(np.array(joints))
    assert record["self_collision"] is False


def test_fk_reports_self_collision(cli):
    result = cli(["hand", "fk", "--joints=1.5707963,0.9,0,0,0,0.9,0", "--json"])
    assert result.exit_code == 0, result.stderr
    assert result.json()["self_collision"] is True


def test_fk_table_is_the_output(cli):
    result = cli(["hand", "fk", "--joints", "0,0,0,0,0,0,0"])
    assert result.exit_code == 0
    assert result.stderr == ""
    assert "thumb" in result.stdout and "self-collision: no" in result.stdout
    as_csv = cli(["hand", "fk", "--joints", "0,0,0,0,0,0,0", "--csv"])
    rows = list(csv.reader(io.StringIO(as_csv.stdout)))
    assert [r[0] for r in rows] == ["fingertip", "finger1", "thumb", "finger2"]
    assert "self-collision: no" in as_csv.stderr  # the note stays out of the CSV


@pytest.mark.parametrize("joints, words", [
    ("0,0,0,0,0,0", ["7 values", "got 6"]),
    ("0,0,0,0,0,0,0,0", ["7 values"]),
    ("0,0,x,0,0,0,0", ["finger1_distal", "not a finite number"]),
    ("0,0,0,,0,0,0", ["thumb_proximal", "not a finite number"]),
    ("0,0,2.0,0,0,0,0", ["finger1_distal", "outside its limits", "-1.5708", "1.5708"]),
    ("-0.5,0,0,0,0,0,0", ["knuckle", "0.0000", "1.5708"]),
    ("0,0,0,0,0,0,nan", ["finger2_distal", "not a finite number"]),
    ("1.5708,0,0,0,0,0,0", ["knuckle", "the limit is 1.5707963267948966"]),
])
def test_fk_input_errors(cli, joints, words):
    result = cli(["hand", "fk", f"--joints={joints}", "--json"])
    assert_clean_error(result, EXIT_INPUT, *words)
    assert result.stdout == ""


def test_fk_without_joints_is_a_usage_error(cli):
    assert_clean_error(cli(["hand", "fk"]), EXIT_USAGE, "--joints")


def test_sample_writes_a_seeded_h5_file(cli, tmp_path):
    first, second = tmp_path / "a.h5", tmp_path / "b.h5"
    result = cli(["hand", "sample", "-n", "300", "--seed", "5", "-o", first, "--json"])
    assert result.exit_code == 0, result.stderr
    summary = result.json()
    validate(summary)
    assert summary["n"] == 300 and summary["seed"] == 5 and summary["path"] == str(first)
    assert summary["datasets"]["joints"]["shape"] == [300, 7]
    with h5py.File(first, "r") as h5:
        joints = h5["joints"][...]
        assert h5["joints"].dtype == np.float64
        assert h5.attrs["schema"] == "gmctl.samples/1"
        assert int(h5.attrs["seed"]) == 5
        assert [str(n) for n in h5.attrs["joint_names"]] == list(JOINT_NAMES)
        assert h5.attrs["gmctl_version"] == summary["gmctl_version"]
    assert joints.shape == (300, 7)
    assert (joints >= LOWER).all() and (joints <= UPPER).all()
    with SelfCollisionChecker(prefilter=False) as checker:
        assert not checker.pybullet_in_collision(joints).any()
    # same seed, same samples; the summary without --json goes to stderr
    result = cli(["hand", "sample", "-n", "300", "--seed", "5", "-o", second])
    assert result.exit_code == 0 and result.stdout == ""
    assert "300" in result.stderr
    with h5py.File(second, "r") as h5:
        np.testing.assert_array_equal(h5["joints"][...], joints)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".tmp-")] == []


def test_sample_refuses_to_overwrite_without_force(cli, tmp_path):
    target = tmp_path / "c.h5"
    target.write_bytes(b"keep me")
    result = cli(["hand", "sample", "-n", "10", "-o", target])
    assert_clean_error(result, EXIT_INPUT, "exists", "--force")
    assert target.read_bytes() == b"keep me"
    result = cli(["hand", "sample", "-n", "10", "-o", target, "--force", "--json"])
    assert result.exit_code == 0, result.stderr
    with h5py.File(target, "r") as h5:
        assert h5["joints"].shape == (10, 7)


@pytest.mark.parametrize("count", ["0", "-3", "many"])
def test_sample_count_below_one_is_a_usage_error(cli, tmp_path, count):
    result = cli(["hand", "sample", "-n", count, "-o", tmp_path / "d.h5"])
    assert_clean_error(result, EXIT_USAGE, "-n")
    assert not (tmp_path / "d.h5").exists()


@pytest.mark.parametrize("args", [["hand", "--help"], ["hand", "fk", "--help"], ["hand", "sample", "--help"]])
def test_help_has_an_example(cli, args):
    result = cli(args)
    assert result.exit_code == 0
    assert "Example" in result.stdout and "gmctl hand" in result.stdout
