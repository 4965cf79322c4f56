"""Rigid fit of fingertips onto contacts, positioning error, poses and quaternions."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gmctl.errors import InputError
from gmctl.grasp.pose import fit_rigid, matrix_to_quaternion, pose_matrix, positioning_error, transform_points


def _random_motion(n, seed):
    rng = np.random.default_rng(seed)
    rotation = Rotation.random(n, random_state=seed).as_matrix()
    translation = rng.normal(size=(n, 3))
    return rotation, translation


def test_recovers_known_motion():
    rng = np.random.default_rng(0)
    source = rng.normal(size=(50, 3, 3))
    rotation, translation = _random_motion(50, seed=1)
    target = transform_points(rotation, translation, source)
    fitted_rotation, fitted_translation = fit_rigid(source, target)
    np.testing.assert_allclose(fitted_rotation, rotation, atol=1e-9)
    np.testing.assert_allclose(fitted_translation, translation, atol=1e-9)
    np.testing.assert_allclose(positioning_error(source, target), 0.0, atol=1e-9)


def test_rotations_are_proper_even_for_mirrored_targets():
    rng = np.random.default_rng(2)
    source = rng.normal(size=(40, 4, 3))
    mirrored = source * np.array([1.0, 1.0, -1.0])   # best orthogonal fit is a reflection
    rotation, _ = fit_rigid(source, mirrored)
    np.testing.assert_allclose(np.linalg.det(rotation), 1.0, atol=1e-9)
    np.testing.assert_allclose(rotation @ np.swapaxes(rotation, 1, 2), np.broadcast_to(np.eye(3), (40, 3, 3)),
                               atol=1e-9)
    assert np.all(positioning_error(source[:, :3], mirrored[:, :3]) >= 0)


def test_error_is_mean_distance_after_fit():
    # Fingertips on a triangle, contacts on a larger similar triangle: the fit cannot scale.
    fingertips = np.array([[[1.0, 0, 0], [-0.5, np.sqrt(3) / 2, 0], [-0.5, -np.sqrt(3) / 2, 0]]])
    contacts = 2.0 * fingertips
    error = positioning_error(fingertips, contacts)
    np.testing.assert_allclose(error, [1.0], atol=1e-9)   # each tip 1 m short of its contact


def test_single_set_and_shape_errors():
    source = np.eye(3)
    rotation, translation = fit_rigid(source, source + 1.0)
    assert rotation.shape == (1, 3, 3) and translation.shape == (1, 3)
    np.testing.assert_allclose(translation[0], [1.0, 1.0, 1.0], atol=1e-12)
    with pytest.raises(InputError, match="same shape"):
        fit_rigid(np.zeros((2, 3, 3)), np.zeros((2, 4, 3)))


def test_pose_matrix_and_quaternion():
    rotation, translation = _random_motion(5, seed=3)
    matrix = pose_matrix(rotation, translation)
    assert matrix.shape == (5, 4, 4)
    point = np.array([0.3, -0.2, 0.5, 1.0])
    np.testing.assert_allclose((matrix @ point)[:, :3], rotation @ point[:3] + translation)
    np.testing.assert_allclose(matrix[:, 3], np.broadcast_to([0, 0, 0, 1.0], (5, 4)))
    quaternion = matrix_to_quaternion(rotation)
    assert quaternion.shape == (5, 4)
    assert np.all(quaternion[:, 3] >= 0)
    np.testing.assert_allclose(Rotation.from_quat(quaternion).as_matrix(), rotation, atol=1e-12)
    # Order (x, y, z, w): a quarter turn about z.
    quarter = Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix()
    np.testing.assert_allclose(matrix_to_quaternion(quarter)[0], [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
