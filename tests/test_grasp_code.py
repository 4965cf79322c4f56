"""Grasp code C (Eq. 1) and contact radius r (Sec. III-D)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gmctl.errors import InputError
from gmctl.grasp.code import CODE_SIZE, contact_radius, grasp_code

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_code_order_and_values():
    positions = np.array([[0.0, 0, 0], [3.0, 0, 0], [3.0, 4.0, 0]])
    normals = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0]])
    code = grasp_code(positions, normals)
    assert code.shape == (CODE_SIZE,)
    np.testing.assert_allclose(code, [3.0, 4.0, 5.0, np.sqrt(2), np.sqrt(2), 2.0])


def test_code_is_vectorised_over_leading_axes():
    rng = np.random.default_rng(0)
    positions = rng.normal(size=(4, 5, 3, 3))
    normals = _unit(rng.normal(size=(4, 5, 3, 3)))
    batch = grasp_code(positions, normals)
    assert batch.shape == (4, 5, 6)
    np.testing.assert_allclose(batch[2, 3], grasp_code(positions[2, 3], normals[2, 3]))


def test_code_same_for_negated_normals():
    rng = np.random.default_rng(1)
    positions, normals = rng.normal(size=(10, 3, 3)), _unit(rng.normal(size=(10, 3, 3)))
    np.testing.assert_allclose(grasp_code(positions, normals), grasp_code(positions, -normals))


def test_code_changes_when_contacts_move():
    positions = np.eye(3)
    normals = np.eye(3)
    moved = positions.copy()
    moved[0, 0] += 0.1
    assert not np.allclose(grasp_code(positions, normals), grasp_code(moved, normals))


def test_code_rejects_bad_shapes():
    with pytest.raises(InputError, match="shape"):
        grasp_code(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(InputError, match="same shape"):
        grasp_code(np.zeros((2, 3, 3)), np.zeros((3, 3)))


@settings(max_examples=60, deadline=None)
@given(points=st.lists(finite, min_size=9, max_size=9), directions=st.lists(finite, min_size=9, max_size=9),
       rotvec=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       shift=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_code_invariant_under_rigid_motion(points, directions, rotvec, shift):
    positions = np.reshape(points, (3, 3))
    normals = np.reshape(directions, (3, 3)) + np.eye(3)  # keep them away from zero
    normals = _unit(normals) if np.all(np.linalg.norm(normals, axis=1) > 1e-3) else np.eye(3)
    rotation = Rotation.from_rotvec(rotvec).as_matrix()
    moved_positions = positions @ rotation.T + np.asarray(shift)
    moved_normals = normals @ rotation.T
    np.testing.assert_allclose(grasp_code(moved_positions, moved_normals),
                               grasp_code(positions, normals), atol=1e-9)


def test_contact_radius():
    positions = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    assert contact_radius(positions, np.zeros(3)) == pytest.approx(np.sqrt(3) / 3)
    assert contact_radius(positions, np.full(3, 1 / 3)) == pytest.approx(0.0)
    batch = np.stack([positions, positions + [0, 0, 2.0]])
    np.testing.assert_allclose(contact_radius(batch, np.zeros(3)),
                               [np.sqrt(3) / 3, np.linalg.norm([1 / 3, 1 / 3, 7 / 3])])
    with pytest.raises(InputError, match="center"):
        contact_radius(positions, np.zeros(2))
