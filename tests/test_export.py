"""Robot export (gmctl.hand.ros, gmctl.sim.export, gmctl export, gmctl hand urdf).

The ROS names and order are those of ipa320/schunk_modular_robotics: the URDF
schunk_description/urdf/sdh/sdh.urdf.xacro (joint names, origins, axes, limits, the mimic
joint) and the driver schunk_sdh/ros/src/sdh.cpp (the order of its joint states and goals).
"""

from __future__ import annotations

import csv
import io
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from helpers import assert_clean_error, run_cli
from scipy.spatial.transform import Rotation
from test_render import box_grasp_record

from gmctl.errors import EXIT_FAILURE, EXIT_INPUT, EXIT_USAGE, InputError
from gmctl.hand import urdf_path
from gmctl.hand.kinematics import connect_pybullet, forward_kinematics, import_pybullet, pybullet_load_flags
from gmctl.hand.model import JOINT_NAMES, LOWER
from gmctl.hand.ros import (
    DRIVER_ORDER,
    MIMIC_JOINT,
    PALM_LINK,
    ROS_JOINT_NAMES,
    ROS_NAME,
    mimic_position,
    to_driver_order,
)
from gmctl.schemas import validate
from gmctl.sim.execute import DEFAULT_OPEN_BY, DEFAULT_STEP, _open
from gmctl.sim.export import (
    CSV_COLUMNS,
    ExportSettings,
    csv_row,
    joint_state_record,
    moveit_grasp,
    moveit_record,
    pregrasp_joints,
    robot_grasp,
    write_csv,
)
from gmctl.sim.scene import HandObjectScene

#: The ROS URDF's revolute joints: origin xyz, rpy, axis, limits (sdh.urdf.xacro), by ROS name.
ROS_URDF = {
    "sdh_knuckle_joint": ((0.01905, 0.033, 0.0745), (0, 0, 3.14159265), (0, 0, 1), (0, 1.570796327)),
    "sdh_finger_12_joint": ((0, 0, 0.0165), (0, 0, 0), (0, 1, 0), (-1.570796327, 1.570796327)),
    "sdh_finger_13_joint": ((0, 0, 0.0865), (0, 0, 0), (0, 1, 0), (-1.570796327, 1.570796327)),
    "sdh_finger_21_joint": ((0.01905, -0.033, 0.0745), (0, 0, 3.14159265), (0, 0, -1), (0, 1.570796327)),
    "sdh_finger_22_joint": ((0, 0, 0.0165), (0, 0, 0), (0, 1, 0), (-1.570796327, 1.570796327)),
    "sdh_finger_23_joint": ((0, 0, 0.0865), (0, 0, 0), (0, 1, 0), (-1.570796327, 1.570796327)),
    "sdh_thumb_2_joint": ((0, 0, 0.0165), (0, 0, 0), (0, 1, 0), (-1.570796327, 1.570796327)),
    "sdh_thumb_3_joint": ((0, 0, 0.0865), (0, 0, 0), (0, 1, 0), (-1.570796327, 1.570796327)),
}
#: gmctl's URDF joint for each ROS joint (the mimic knuckle is gmctl's knuckle_mirror).
GMCTL_URDF_JOINT = {**{ros: gm for gm, ros in zip(JOINT_NAMES, ROS_JOINT_NAMES, strict=True)}, MIMIC_JOINT: "knuckle_mirror"}


@pytest.fixture(scope="module")
def record(box):
    return box_grasp_record(box)


def numbers(text):
    return np.array([float(v) for v in text.split()])


def test_ros_names_and_driver_order():
    assert ROS_NAME == {
        "knuckle": "sdh_knuckle_joint",
        "finger1_proximal": "sdh_finger_12_joint", "finger1_distal": "sdh_finger_13_joint",
        "thumb_proximal": "sdh_thumb_2_joint", "thumb_distal": "sdh_thumb_3_joint",
        "finger2_proximal": "sdh_finger_22_joint", "finger2_distal": "sdh_finger_23_joint",
    }
    assert DRIVER_ORDER == ("sdh_knuckle_joint", "sdh_thumb_2_joint", "sdh_thumb_3_joint", "sdh_finger_12_joint",
                            "sdh_finger_13_joint", "sdh_finger_22_joint", "sdh_finger_23_joint")
    joints = np.arange(7.0)   # each value names its gmctl column
    reordered = to_driver_order(joints)
    for name, value in zip(DRIVER_ORDER, reordered, strict=True):
        assert ROS_JOINT_NAMES[int(value)] == name
    assert np.array_equal(to_driver_order(np.stack([joints, joints + 10])), np.stack([reordered, reordered + 10]))


def test_gmctl_urdf_has_the_ros_geometry_so_angles_carry_over():
    """Same origins, axes and limits joint by joint: the angles need no offset or sign."""
    joints = {j.get("name"): j for j in ET.parse(urdf_path()).getroot().iter("joint")}
    for ros_name, (xyz, rpy, axis, limits) in ROS_URDF.items():
        joint = joints[GMCTL_URDF_JOINT[ros_name]]
        assert joint.get("type") == "revolute"
        origin = joint.find("origin")
        assert np.allclose(numbers(origin.get("xyz")), xyz, atol=1e-9), ros_name
        assert np.allclose(numbers(origin.get("rpy")), rpy, atol=1e-7), ros_name
        assert np.allclose(numbers(joint.find("axis").get("xyz")), axis), ros_name
        limit = joint.find("limit")
        assert np.allclose([float(limit.get("lower")), float(limit.get("upper"))], limits, atol=1e-8), ros_name
    # the ROS thumb base is fixed at the same place
    assert np.allclose(numbers(joints["thumb_base_joint"].find("origin").get("xyz")), (-0.03811, 0, 0.0745))


def test_mimic_joint_follows_the_knuckle():
    mirror = {j.get("name"): j for j in ET.parse(urdf_path()).getroot().iter("joint")}["knuckle_mirror"]
    mimic = mirror.find("mimic")
    assert mimic.get("joint") == "knuckle" and float(mimic.get("multiplier")) == 1 and float(mimic.get("offset")) == 0
    joints = np.array([[0.7, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6], [0.0] * 7])
    assert np.allclose(mimic_position(joints), [0.7, 0.0])


def test_pregrasp_opens_every_finger_joint_and_keeps_the_knuckle():
    joints = np.array([0.8, 0.3, -1.5, 0.2, 0.1, -1.5707963267948966, 1.0])
    opened = pregrasp_joints(joints)
    assert opened[0] == 0.8
    assert np.allclose(opened[1:], [0.15, LOWER[2], 0.05, -0.05, LOWER[5], 0.85])
    assert np.allclose(pregrasp_joints(joints, open_by=0.0), joints)
    assert DEFAULT_OPEN_BY == 0.15


def test_pregrasp_is_where_execute_starts(record, box):
    """gmctl execute's opening of a hand that opening frees is exactly the pre-grasp posture."""
    joints, pose = np.array(record["joints"]), np.array(record["pose"])
    with HandObjectScene(box) as scene:
        opened, contacts, steps = _open(scene, joints, pose, DEFAULT_OPEN_BY, DEFAULT_STEP)
    assert not contacts and steps == 1
    assert np.allclose(opened, pregrasp_joints(joints))


def test_approach_is_the_palm_normal_and_retreat_its_opposite(record):
    grasp = robot_grasp(record)
    pose = np.array(record["pose"])
    assert np.allclose(grasp.approach, pose[:3, 2]) and np.allclose(grasp.retreat, -pose[:3, 2])
    # the palm normal points from the palm towards the fingertips, i.e. to the object
    tips = (pose[:3, :3] @ forward_kinematics(grasp.joints)[0].T).T + pose[:3, 3]
    assert np.dot(tips.mean(0) - pose[:3, 3], grasp.approach) > 0.05
    message = moveit_grasp(grasp)
    vector = message["pre_grasp_approach"]["direction"]["vector"]
    assert np.allclose([vector["x"], vector["y"], vector["z"]], pose[:3, 2])
    vector = message["post_grasp_retreat"]["direction"]["vector"]
    assert np.allclose([vector["x"], vector["y"], vector["z"]], -pose[:3, 2])


def test_moveit_grasp_carries_pose_postures_and_frame(record):
    settings = ExportSettings(frame_id="world", approach_distance=0.12)
    grasp = robot_grasp(record, settings)
    out = moveit_record(grasp, settings)
    validate(out)
    message = out["grasp"]
    assert message["grasp_pose"]["header"]["frame_id"] == "world" and out["palm_link"] == PALM_LINK
    pose = message["grasp_pose"]["pose"]
    position = [pose["position"][k] for k in "xyz"]
    quaternion = [pose["orientation"][k] for k in "xyzw"]
    matrix = np.array(record["pose"])
    assert np.allclose(position, matrix[:3, 3])
    assert np.allclose(Rotation.from_quat(quaternion).as_matrix(), matrix[:3, :3], atol=1e-9)
    posture = message["grasp_posture"]
    assert posture["joint_names"] == list(DRIVER_ORDER)
    by_name = dict(zip(posture["joint_names"], posture["points"][0]["positions"], strict=True))
    assert all(by_name[ROS_NAME[n]] == pytest.approx(v) for n, v in zip(JOINT_NAMES, record["joints"], strict=True))
    pre = dict(zip(DRIVER_ORDER, message["pre_grasp_posture"]["points"][0]["positions"], strict=True))
    assert pre["sdh_knuckle_joint"] == by_name["sdh_knuckle_joint"]
    assert pre["sdh_thumb_2_joint"] == pytest.approx(max(by_name["sdh_thumb_2_joint"] - 0.15, -np.pi / 2))
    assert message["pre_grasp_approach"]["desired_distance"] == 0.12
    assert message["grasp_quality"] == record["quality"]


def test_joint_state_record(record):
    out = joint_state_record(robot_grasp(record))
    validate(out)
    assert out["joint_state"]["name"] == list(DRIVER_ORDER)
    assert out["mimic_joint_state"]["name"] == [MIMIC_JOINT]
    assert out["mimic_joint_state"]["position"] == [record["joints"][0]]
    assert out["palm_pose"]["header"]["frame_id"] == "box" and out["palm_pose"]["child_frame_id"] == PALM_LINK
    pre = dict(zip(out["pregrasp_joint_state"]["name"], out["pregrasp_joint_state"]["position"], strict=True))
    assert pre["sdh_finger_13_joint"] == pytest.approx(max(record["joints"][2] - 0.15, -np.pi / 2))


def test_csv_parses_back(record):
    grasps = [robot_grasp(record), robot_grasp({**record, "index": 5, "valid": False})]
    buffer = io.StringIO()
    assert write_csv(grasps, buffer) == 2
    rows = list(csv.DictReader(io.StringIO(buffer.getvalue())))
    assert list(rows[0]) == CSV_COLUMNS and len(rows) == 2
    row = rows[0]
    for name, value in zip(JOINT_NAMES, record["joints"], strict=True):
        assert float(row[ROS_NAME[name]]) == value    # repr round-trips exactly
    assert float(row[MIMIC_JOINT]) == record["joints"][0]
    assert float(row["pre_sdh_finger_22_joint"]) == pytest.approx(max(record["joints"][5] - 0.15, -np.pi / 2))
    pose = np.array(record["pose"])
    quaternion = [float(row[k]) for k in ("qx", "qy", "qz", "qw")]
    assert np.allclose(Rotation.from_quat(quaternion).as_matrix(), pose[:3, :3], atol=1e-12)
    assert np.allclose([float(row[k]) for k in "xyz"], pose[:3, 3], atol=0)
    assert np.allclose([float(row[f"approach_{k}"]) for k in "xyz"], pose[:3, 2])
    assert rows[1]["valid"] == "false" and rows[1]["index"] == "5" and rows[1]["id"] == "box-5"
    assert len(csv_row(grasps[0])) == len(CSV_COLUMNS)


@pytest.mark.parametrize("change, words", [
    ({"joints": [0.0] * 8}, "7 values"),
    ({"joints": [3.0] + [0.0] * 6}, "knuckle"),
    ({"pose": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "rotation"),
    ({"schema": "gmctl.fk/1"}, "gmctl.grasp/1"),
])
def test_bad_records_are_refused(record, change, words):
    with pytest.raises(InputError, match=words):
        robot_grasp({**record, **change})


def test_settings_are_checked():
    with pytest.raises(InputError, match="minimum"):
        ExportSettings(approach_distance=0.01, approach_min_distance=0.05)
    with pytest.raises(InputError, match="open_by"):
        ExportSettings(open_by=float("nan"))


# ---------------------------------------------------------------------- CLI
def ndjson(*records):
    return "".join(json.dumps(r) + "\n" for r in records)


@pytest.mark.parametrize("fmt", ["moveit", "jointstate"])
def test_cli_export_json_formats(record, fmt):
    result = run_cli(["export", "--format", fmt], input=ndjson(record, {**record, "index": 1, "valid": False}))
    assert result.exit_code == 0, result.stderr
    records = result.ndjson()
    assert len(records) == 2 and [r["index"] for r in records] == [0, 1]
    for out in records:
        validate(out)
    result = run_cli(["export", "--format", fmt, "--valid-only"], input=ndjson(record, {**record, "valid": False}))
    assert len(result.ndjson()) == 1 and "left out 1 invalid" in result.stderr


def test_cli_export_yaml_is_loadable(record):
    result = run_cli(["export", "--format", "moveit", "--yaml"], input=ndjson(record))
    assert result.exit_code == 0, result.stderr
    try:
        import yaml
        loaded = yaml.safe_load(result.stdout)
    except ImportError:
        loaded = json.loads(result.stdout)   # JSON is what is written without PyYAML (and is YAML)
        assert "PyYAML is not installed" in result.stderr
    assert loaded[0]["grasp"]["grasp_posture"]["joint_names"] == list(DRIVER_ORDER)


def test_cli_export_csv_to_a_file(tmp_path, record):
    out = tmp_path / "grasps.csv"
    result = run_cli(["export", "-", "--format", "csv", "-o", out], input=ndjson(record))
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 1 and float(rows[0]["sdh_knuckle_joint"]) == record["joints"][0]
    again = run_cli(["export", "--format", "csv", "-o", out], input=ndjson(record, record))
    assert_clean_error(again, EXIT_INPUT, "exists", "--force")
    assert len(list(csv.DictReader(out.open()))) == 1
    forced = run_cli(["export", "--format", "csv", "-o", out, "--force"], input=ndjson(record, record))
    assert forced.exit_code == 0 and len(list(csv.DictReader(out.open()))) == 2


@pytest.mark.parametrize("text, code, words", [
    ("", EXIT_FAILURE, "no grasp records"),   # as execute: a broken upstream stage is noticed
    ("GOOD\n[1, 2]\n", EXIT_INPUT, "line 2"),
    ("{\"joints\": [0, 0, 0, 0, 0, 0, 0]}\n", EXIT_INPUT, "pose"),
])
def test_cli_export_bad_input(tmp_path, record, text, code, words):
    out = tmp_path / "x.csv"
    result = run_cli(["export", "--format", "csv", "-o", out], input=text.replace("GOOD", json.dumps(record)))
    assert_clean_error(result, code, words)
    assert not out.exists()


def test_cli_export_usage_errors(record):
    assert_clean_error(run_cli(["export", "--format", "csv", "--yaml"], input=ndjson(record)), EXIT_USAGE, "--yaml")
    assert_clean_error(run_cli(["export", "--format", "ros"], input=ndjson(record)), EXIT_USAGE, "ros")


def test_cli_hand_urdf_loads_in_pybullet(tmp_path):
    out = tmp_path / "sdh.urdf"
    result = run_cli(["hand", "urdf", "-o", out])
    assert result.exit_code == 0, result.stderr
    assert out.read_text() == urdf_path().read_text()
    p = import_pybullet()
    client = connect_pybullet()
    try:
        body = p.loadURDF(str(out), useFixedBase=True, flags=pybullet_load_flags(), physicsClientId=client)
        names = [p.getJointInfo(body, i, physicsClientId=client)[1].decode()
                 for i in range(p.getNumJoints(body, physicsClientId=client))]
    finally:
        p.disconnect(physicsClientId=client)
    assert set(JOINT_NAMES) | {"knuckle_mirror"} <= set(names)
    again = run_cli(["hand", "urdf", "-o", out])
    assert_clean_error(again, EXIT_INPUT, "exists", "--force")
    assert run_cli(["hand", "urdf", "-o", out, "--force"]).exit_code == 0
    printed = run_cli(["hand", "urdf", "-o", "-"])
    assert printed.exit_code == 0 and printed.stdout == urdf_path().read_text()
