"""gmctl.rotations: the one home of rotations, quaternions and pose checks."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gmctl.errors import InputError
from gmctl.rotations import (
    bullet_quaternion,
    check_pose,
    left_jacobian,
    matrix_to_quaternion,
    orthonormalise,
    pose_from_quaternion,
    pose_matrix,
    quaternion_angle,
    quaternion_xyzw,
    quaternion_z_to,
    rotation_angle,
    rotation_from_vector,
    rotations_from_vectors,
    skew,
)

VECTORS = np.array([[0.0, 0.0, 0.0], [1e-10, 0.0, 0.0], [0.3, -0.2, 0.1], [0.0, 3.0, 0.0]])


def test_rodrigues_agrees_with_scipy_single_and_batched():
    expected = Rotation.from_rotvec(VECTORS).as_matrix()
    np.testing.assert_allclose(rotations_from_vectors(VECTORS), expected, atol=1e-12)
    for omega, matrix in zip(VECTORS, expected, strict=True):
        np.testing.assert_allclose(rotation_from_vector(omega), matrix, atol=1e-12)


def test_skew_is_the_cross_product():
    v, u = np.array([0.2, -1.0, 0.5]), np.array([1.0, 0.3, -0.7])
    np.testing.assert_allclose(skew(v) @ u, np.cross(v, u))


def test_left_jacobian_maps_a_small_step_to_the_left_increment():
    omega, step = np.array([0.4, -0.3, 0.8]), 1e-6 * np.array([1.0, 2.0, -1.0])
    moved = rotation_from_vector(omega + step) @ rotation_from_vector(omega).T
    np.testing.assert_allclose(moved, rotation_from_vector(left_jacobian(omega) @ step), atol=1e-11)
    np.testing.assert_allclose(left_jacobian(np.zeros(3)), np.eye(3))


def test_quaternions_are_canonical_for_records_and_turn_the_same_for_pybullet():
    rotation = Rotation.from_quat([0.1, 0.2, 0.3, -0.9]).as_matrix()
    q = quaternion_xyzw(rotation)
    assert q[3] >= 0 and q.shape == (4,)
    np.testing.assert_allclose(matrix_to_quaternion(rotation[None])[0], q)
    raw = bullet_quaternion(rotation)
    assert isinstance(raw, list) and len(raw) == 4
    np.testing.assert_allclose(Rotation.from_quat(raw).as_matrix(), rotation, atol=1e-12)
    assert quaternion_angle(q, raw) == pytest.approx(0.0, abs=1e-7)
    turned = Rotation.from_rotvec([0.0, 0.0, 0.5]) * Rotation.from_matrix(rotation)
    assert quaternion_angle(q, turned.as_quat()) == pytest.approx(0.5)
    assert rotation_angle(turned.as_matrix() @ rotation.T) == pytest.approx(0.5)


def test_bullet_quaternions_and_poses_from_quaternions_match_scipy_on_every_branch():
    rotations = Rotation.random(200, random_state=1).as_matrix()
    # each branch of Shepperd's method: trace > 0, then x, y or z the largest component (half turns)
    turns = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for rotation in list(rotations) + turns:
        q = bullet_quaternion(rotation)
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), rotation, atol=1e-12)
        assert quaternion_angle(q, Rotation.from_matrix(rotation).as_quat()) == pytest.approx(0.0, abs=1e-7)
        np.testing.assert_allclose(pose_from_quaternion([0.0, 0.0, 0.0], q)[:3, :3], rotation, atol=1e-12)


@pytest.mark.parametrize("direction", [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.6, 0.0, 0.8], [1.0, 0.0, 0.0]])
def test_quaternion_z_to_turns_z_onto_the_direction(direction):
    turned = Rotation.from_quat(quaternion_z_to(direction)).apply([0.0, 0.0, 1.0])
    np.testing.assert_allclose(turned, direction, atol=1e-12)


def test_poses_from_quaternions_and_matrices_agree():
    rotation = Rotation.from_rotvec([0.2, 0.5, -0.4]).as_matrix()
    built = pose_from_quaternion([0.1, 0.2, 0.3], Rotation.from_matrix(rotation).as_quat())
    np.testing.assert_allclose(built, pose_matrix(rotation, [0.1, 0.2, 0.3])[0], atol=1e-12)
    np.testing.assert_allclose(check_pose(built), built)


def test_orthonormalise_gives_the_nearest_proper_rotation():
    rotation = Rotation.from_rotvec([0.2, 0.5, -0.4]).as_matrix()
    fixed = orthonormalise(rotation + 1e-7)
    np.testing.assert_allclose(fixed.T @ fixed, np.eye(3), atol=1e-12)
    assert np.linalg.det(fixed) == pytest.approx(1.0)
    np.testing.assert_allclose(fixed, rotation, atol=1e-6)


def test_check_pose_tolerance_is_the_callers():
    pose = np.eye(4)
    pose[:3, :3] += 1e-5                      # printed with few digits
    with pytest.raises(InputError, match="proper rotation"):
        check_pose(pose)
    np.testing.assert_allclose(check_pose(pose, tolerance=1e-4), pose)
    for bad, words in ((np.eye(3), "4x4"), (np.diag([1.0, 1.0, -1.0, 1.0]), "proper rotation"),
                       (np.full((4, 4), np.nan), "finite"), (np.eye(4) + np.eye(4)[[3]] * 0.5, "homogeneous")):
        with pytest.raises(InputError, match=words):
            check_pose(bad)
