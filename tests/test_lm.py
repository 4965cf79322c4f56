"""The compiled Levenberg-Marquardt post-optimisation: convergence, joint limits, batching, clearances."""

import numpy as np
import pytest

from gmctl.hand.kinematics import forward_kinematics, link_segments
from gmctl.hand.model import LOWER, UPPER
from gmctl.planner.lm import Clearances, LmSettings, residuals, solve_batch
from gmctl.planner.realise import initial_pose, initial_poses, rotation_from_vector
from gmctl.rotations import rotations_from_vectors


def _problem(seed, noise=0.0):
    rng = np.random.default_rng(seed)
    theta = np.clip(rng.uniform(LOWER, UPPER) * 0.6, LOWER, UPPER)
    tips, pads = forward_kinematics(theta[None])
    rotation = rotation_from_vector(rng.normal(size=3))
    translation = rng.normal(0, 0.05, 3)
    contacts = tips[0] @ rotation.T + translation + rng.normal(0, noise, (3, 3))
    return theta, contacts, -(pads[0] @ rotation.T)


def _error(theta, rotation, translation, contacts):
    tips, _ = forward_kinematics(theta)
    placed = tips @ rotation.swapaxes(1, 2) + translation[:, None, :]
    return np.mean(np.linalg.norm(placed - contacts, axis=-1), axis=1)


def test_reachable_contacts_are_reached_from_a_perturbed_start():
    errors = []
    for seed in range(8):
        theta, contacts, normals = _problem(seed)
        start = np.clip(theta + np.random.default_rng(seed + 100).normal(0, 0.15, 7), LOWER, UPPER)
        pose, before = initial_pose(start, contacts)
        out = solve_batch(contacts, normals, start[None], pose[None, :3, :3], pose[None, :3, 3],
                          normal_weight=0.01, settings=LmSettings(max_iterations=100))
        errors.append((before, _error(*out[:3], contacts)[0]))
    errors = np.array(errors)
    assert np.all(errors[:, 1] < errors[:, 0])
    assert np.median(errors[:, 1]) < 1e-4  # exactly reachable: the fingertips land on them


def test_joints_stay_within_the_limits():
    theta, contacts, normals = _problem(3, noise=0.02)  # partly unreachable: pushes on the limits
    starts = np.stack([LOWER, UPPER, 0.5 * (LOWER + UPPER)])
    poses = initial_poses(starts, contacts)
    joints, rotations, _, _ = solve_batch(contacts, normals, starts, poses[:, :3, :3], poses[:, :3, 3],
                                          normal_weight=0.01)
    assert np.all(joints >= LOWER) and np.all(joints <= UPPER)
    np.testing.assert_allclose(rotations @ rotations.swapaxes(1, 2), np.broadcast_to(np.eye(3), (3, 3, 3)),
                               atol=1e-9)


def test_a_batch_solves_each_start_as_alone():
    theta, contacts, normals = _problem(5, noise=0.002)
    rng = np.random.default_rng(1)
    starts = np.clip(theta + rng.normal(0, 0.3, (4, 7)), LOWER, UPPER)
    poses = initial_poses(starts, contacts)
    together = solve_batch(contacts, normals, starts, poses[:, :3, :3], poses[:, :3, 3], normal_weight=0.01)
    for k in range(4):
        alone = solve_batch(contacts, normals, starts[k:k + 1], poses[k:k + 1, :3, :3], poses[k:k + 1, :3, 3],
                            normal_weight=0.01)
        np.testing.assert_allclose(alone[0][0], together[0][k], atol=1e-12)
        np.testing.assert_allclose(alone[2][0], together[2][k], atol=1e-12)


def test_rotations_from_vectors_match_rodrigues():
    vectors = np.random.default_rng(0).normal(size=(20, 3))
    vectors[0] = 0.0
    vectors[1] = 1e-10
    expected = np.array([rotation_from_vector(v) for v in vectors])
    np.testing.assert_allclose(rotations_from_vectors(vectors), expected, atol=1e-12)


def test_no_iterations_returns_the_start():
    theta, contacts, normals = _problem(2)
    pose, _ = initial_pose(theta, contacts)
    joints, rotation, translation, evaluations = solve_batch(
        contacts, normals, theta[None], pose[None, :3, :3], pose[None, :3, 3], normal_weight=0.01,
        settings=LmSettings(max_iterations=0))
    assert evaluations == 1
    np.testing.assert_array_equal(joints[0], theta)
    assert rotation[0] == pytest.approx(pose[:3, :3])


def _clearances(theta, rotation, translation, weight=1.0):
    """Four planes: two through link axis points (one violated, one clear), two at palm points."""
    axes = link_segments(theta) @ rotation.T + translation                 # (6, 2, 3), object frame
    on_thumb = axes[2, 0] + 0.4 * (axes[2, 1] - axes[2, 0])               # thumb proximal, 40 % along
    on_finger = axes[5, 0] + 0.7 * (axes[5, 1] - axes[5, 0])              # finger2 distal, 70 % along
    palm = np.array([[0.01, 0.02, 0.0], [-0.03, 0.0, 0.05]])
    normals = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [0.0, 1.0, 0.0]])
    # planes 0 and 2 lie 5 mm beyond their points (violated), 1 and 3 5 mm short of them (clear)
    hand = np.array([on_thumb, on_finger, palm[0] @ rotation.T + translation, palm[1] @ rotation.T + translation])
    object_points = hand + np.array([0.005, -0.005, 0.005, -0.005])[:, None] * normals
    return Clearances(np.array([2, 5, -1, -1]), np.array([0.4, 0.7, 0.0, 0.0]),
                      np.array([np.zeros(3), np.zeros(3), palm[0], palm[1]]), object_points, normals,
                      np.zeros(4), weight=weight)


@pytest.mark.parametrize("with_clearances", [False, True])
def test_jacobian_matches_finite_differences(with_clearances):
    theta, contacts, normals = _problem(7, noise=0.01)
    rotation = rotation_from_vector(np.array([0.3, -0.2, 0.5]))
    translation = np.array([0.01, -0.02, 0.03])
    clearances = _clearances(theta, rotation, translation, weight=2.0) if with_clearances else None
    residual, cost, jac = residuals(contacts, normals, theta, rotation, translation, normal_weight=0.05,
                                    clearances=clearances)
    assert residual.shape == (18 + 4 * with_clearances,) and cost == pytest.approx(0.5 * residual @ residual)
    step = 1e-7
    numeric = np.empty_like(jac)
    for column in range(13):
        delta = np.zeros(13)
        delta[column] = step
        out = []
        for sign in (1.0, -1.0):
            d = sign * delta
            r, _, _ = residuals(contacts, normals, theta + d[:7], rotations_from_vectors(d[None, 7:10])[0] @ rotation,
                                translation + d[10:13], normal_weight=0.05, clearances=clearances)
            out.append(r)
        numeric[:, column] = (out[0] - out[1]) / (2 * step)
    np.testing.assert_allclose(jac, numeric, atol=1e-6)


def test_a_clearance_residual_is_its_weighted_shortfall_and_zero_when_clear():
    theta, contacts, normals = _problem(4)
    rotation, translation = rotation_from_vector(np.array([0.1, 0.4, -0.3])), np.array([0.02, 0.0, -0.01])
    residual, _, jac = residuals(contacts, normals, theta, rotation, translation, normal_weight=0.01,
                                 clearances=_clearances(theta, rotation, translation, weight=3.0))
    # the points lie 5 mm short of planes 0 and 2, 5 mm clear of planes 1 and 3
    np.testing.assert_allclose(residual[18:], [-0.015, 0.0, -0.015, 0.0], atol=1e-12)
    assert not jac[[19, 21]].any() and jac[[18, 20]].any()


def test_clearances_push_the_hand_off_the_planes_and_keep_the_fingertips():
    theta, contacts, normals = _problem(1)
    pose, _ = initial_pose(theta, contacts)
    rotation, translation = pose[:3, :3], pose[:3, 3]
    clearances = _clearances(theta, rotation, translation)
    joints, rotations, translations, _ = solve_batch(contacts, normals, theta[None], rotation[None],
                                                     translation[None], normal_weight=0.01, clearances=clearances)
    before, _, _ = residuals(contacts, normals, theta, rotation, translation, normal_weight=0.01,
                             clearances=clearances)
    after, _, _ = residuals(contacts, normals, joints[0], rotations[0], translations[0], normal_weight=0.01,
                            clearances=clearances)
    assert before[18:].min() == pytest.approx(-0.005)
    assert after[18:].min() > -2e-4                              # all four planes (nearly) kept
    assert _error(joints, rotations, translations, contacts)[0] < 2e-3   # within the planner's tolerance
