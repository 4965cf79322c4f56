"""The grasp record's one writer (gmctl.records.grasp.grasp_record) and its reader agree."""

import numpy as np
from scipy.spatial.transform import Rotation

from gmctl.objects import load_object
from gmctl.records.grasp import GRASP_SCHEMA, grasp_record, joints_and_pose


def test_grasp_record_derives_the_palm_position_and_quaternion_and_reads_back():
    box = load_object("box")
    rotation = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_matrix()
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, [0.01, -0.02, 0.15]
    joints = np.array([0.1, -0.4, 0.6, -0.3, 0.5, -0.2, 0.7])
    record = grasp_record(box, 3, positions=np.zeros((3, 3)), normals=np.eye(3), code=np.arange(6.0), r=0.04,
                          joints=joints, pose=pose, quality=0.2, valid=True)
    assert record["schema"] == GRASP_SCHEMA and record["index"] == 3 and record["object"]["name"] == "box"
    assert list(record)[-2:] == ["quality", "valid"]   # the caller's fields come after the hand's, in order
    assert np.allclose(record["position"], [0.01, -0.02, 0.15])
    quaternion = np.array(record["quaternion"])
    assert quaternion[3] >= 0 and np.allclose(Rotation.from_quat(quaternion).as_matrix(), rotation)
    schema, read_joints, read_pose = joints_and_pose(record)
    assert schema == GRASP_SCHEMA and np.allclose(read_joints, joints) and np.allclose(read_pose, pose)
