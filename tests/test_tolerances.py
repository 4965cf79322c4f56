"""The shared tolerances of gmctl/tolerances.py are the thresholds the modules apply."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gmctl import tolerances
from gmctl.errors import InputError
from gmctl.hand.model import UPPER, validate_joints
from gmctl.planner.realise import rotation_from_vector
from gmctl.rotations import rotations_from_vectors
from gmctl.sim.execute import check_pose


def test_joint_input_within_the_limit_tolerance_is_clipped_beyond_it_refused():
    inside = UPPER + 0.5 * tolerances.JOINT_LIMIT_TOL
    np.testing.assert_array_equal(validate_joints(inside), UPPER)
    with pytest.raises(InputError, match="joint knuckle"):
        validate_joints(UPPER + 10 * tolerances.JOINT_LIMIT_TOL)


def test_a_pose_rotation_must_be_orthonormal_to_the_pose_tolerance():
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    shear = np.zeros((3, 3))
    shear[0, 1] = shear[1, 0] = 1.0

    def sheared(amount):  # R (I + a S): R^T R = I + 2 a S off the diagonal, to first order
        out = pose.copy()
        out[:3, :3] = pose[:3, :3] @ (np.eye(3) + amount * tolerances.POSE_ROTATION_TOL * shear)
        return out

    np.testing.assert_array_equal(check_pose(sheared(0.2)), sheared(0.2))
    with pytest.raises(InputError, match="not a proper rotation"):
        check_pose(sheared(5.0))


@pytest.mark.parametrize("factor", [0.0, 0.5, 2.0, 1e6])
def test_rodrigues_on_both_sides_of_the_small_angle(factor):
    omega = np.array([0.6, -0.48, 0.64]) * factor * tolerances.SMALL_ROTATION_ANGLE  # |omega| = factor * angle
    expected = Rotation.from_rotvec(omega).as_matrix()
    np.testing.assert_allclose(rotation_from_vector(omega), expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rotations_from_vectors(omega[None])[0], expected, rtol=0, atol=1e-15)
