"""The batched Levenberg-Marquardt post-optimisation: convergence, joint limits, batching."""

import numpy as np
import pytest

from gmctl.hand.kinematics import forward_kinematics
from gmctl.hand.model import LOWER, UPPER
from gmctl.planner.lm import LmSettings, rotations_from_vectors, solve_batch
from gmctl.planner.realise import initial_pose, initial_poses, rotation_from_vector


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


def test_jacobian_matches_finite_differences():
    from gmctl.planner.lm import _Problem

    theta, contacts, normals = _problem(7, noise=0.01)
    rotation = rotation_from_vector(np.array([0.3, -0.2, 0.5]))[None]
    translation = np.array([[0.01, -0.02, 0.03]])
    problem = _Problem(contacts, normals, 0.05, 1e-6)
    residual, _, jac = problem.evaluate(theta[None], rotation, translation)
    step = 1e-6
    numeric = np.empty((18, 13))
    for column in range(13):
        delta = np.zeros(13)
        delta[column] = step
        out = []
        for sign in (1.0, -1.0):
            d = sign * delta
            r, _, _ = problem.evaluate(theta[None] + d[:7], rotations_from_vectors(d[None, 7:10]) @ rotation,
                                       translation + d[10:13])
            out.append(r[0])
        numeric[:, column] = (out[0] - out[1]) / (2 * step)
    np.testing.assert_allclose(jac[0], numeric, atol=1e-6)


def test_the_rotation_columns_are_minus_weight_times_skew_bit_for_bit():
    from gmctl.planner.lm import _minus_skew_into
    from gmctl.rotations import skew

    vectors = np.random.default_rng(3).standard_normal((5, 3, 3))
    for weight in (1.0, 0.01):
        out = np.full((5, 3, 3, 3), np.nan)
        _minus_skew_into(out, vectors, weight)
        expected = -skew(vectors) if weight == 1.0 else -weight * skew(vectors)
        np.testing.assert_array_equal(out, expected)
        np.testing.assert_array_equal(np.signbit(out), np.signbit(expected))   # the zeros too
