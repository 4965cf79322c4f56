"""Realising a grasp: pose fit, post-optimisation, validity checks."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from helpers import random_placements
from scipy.spatial.transform import Rotation

from gmctl import tolerances
from gmctl.errors import InputError
from gmctl.hand.collision import SelfCollisionChecker, sample_free
from gmctl.hand.kinematics import forward_kinematics
from gmctl.hand.model import LOWER, UPPER
from gmctl.objects import load_object
from gmctl.planner import realise
from gmctl.planner.realise import Realisation, RealiseSettings, realise_grasp
from gmctl.sim.scene import HandObjectScene

#: A collision-free grasping configuration: the coupled fingers opposing the thumb, curled.
GRASP_THETA = np.array([0.0, 0.3, 0.5, 0.3, 0.5, 0.3, 0.5])


@pytest.fixture(scope="module")
def checker():
    with SelfCollisionChecker() as c:
        yield c


def _random_pose(rng):
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    pose[:3, 3] = rng.normal(0.0, 0.2, 3)
    return pose


def _reachable(theta, pose):
    """Contacts (object frame) exactly at the fingertips of ``theta`` placed by ``pose``;
    outward contact normals opposite the pad normals."""
    tips, pads = forward_kinematics(theta)
    return tips @ pose[:3, :3].T + pose[:3, 3], -(pads @ pose[:3, :3].T)


def _assert_proper_pose(pose):
    rotation = pose[:3, :3]
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_array_equal(pose[3], [0, 0, 0, 1])


def test_reachable_contacts_are_recovered(checker):
    rng = np.random.default_rng(7)
    thetas = sample_free(12, seed=11, checker=checker)
    for theta in thetas:
        pose = _random_pose(rng)
        positions, normals = _reachable(theta, pose)
        theta0 = np.clip(theta + rng.normal(0.0, 0.1, 7), LOWER, UPPER)
        result = realise_grasp(positions, normals, theta0, checker=checker)
        assert isinstance(result, Realisation)
        assert result.error_after_m < 1e-4, result
        assert result.error_after_m < result.error_before_m
        assert result.normal_error < 1e-3
        assert np.all(result.joints >= LOWER) and np.all(result.joints <= UPPER)
        _assert_proper_pose(result.pose)
        if not result.self_collision:
            assert result.valid and result.reason is None
        assert result.object_checked is False


def test_error_before_is_the_rigid_fit_error(checker):
    rng = np.random.default_rng(1)
    theta = sample_free(1, seed=2, checker=checker)[0]
    positions, normals = _reachable(theta, _random_pose(rng))
    theta0 = np.clip(theta + 0.2, LOWER, UPPER)
    from gmctl.grasp.pose import positioning_error

    result = realise_grasp(positions, normals, theta0, checker=checker)
    tips0, _ = forward_kinematics(theta0)
    expected = positioning_error(tips0[None], positions[None])[0]
    assert result.error_before_m == pytest.approx(expected, rel=1e-9)
    np.testing.assert_allclose(result.theta0, theta0)
    assert result.error_before_m > 1e-3


def test_joint_limits_hold_when_the_target_lies_beyond_them(checker):
    # fingertips of a configuration beyond the limits: the optimiser must stop at the bound
    theta = np.array([0.3, 0.4, 0.5, 0.4, 0.5, 0.4, 0.5])
    beyond = theta.copy()
    beyond[0] = -0.4  # knuckle below its lower limit 0
    positions, normals = _reachable(beyond, np.eye(4))
    result = realise_grasp(positions, normals, theta, checker=checker)
    assert np.all(result.joints >= LOWER) and np.all(result.joints <= UPPER)
    _assert_proper_pose(result.pose)


def test_unreachable_contacts_are_reported_not_raised(checker):
    positions = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.3, 0.0]])  # 0.6 m wide
    normals = positions / np.linalg.norm(positions, axis=1)[:, None]
    result = realise_grasp(positions, normals, np.zeros(7), checker=checker)
    assert result.valid is False
    assert result.reason == "error_above_tolerance"
    assert result.error_after_m > tolerances.REALISED_TOL
    _assert_proper_pose(result.pose)


def test_same_seed_same_result(checker):
    positions = np.array([[0.2, 0.0, 0.0], [-0.2, 0.0, 0.0], [0.0, 0.2, 0.0]])
    normals = positions / np.linalg.norm(positions, axis=1)[:, None]
    runs = [realise_grasp(positions, normals, np.full(7, 0.3), checker=checker,
                          rng=np.random.default_rng(5)) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].joints, runs[1].joints)
    np.testing.assert_array_equal(runs[0].pose, runs[1].pose)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    theta = rng.uniform(LOWER, UPPER)
    pose0 = _random_pose(rng)
    positions, normals = _reachable(rng.uniform(LOWER, UPPER), _random_pose(rng))
    residuals = realise._GraspResiduals(positions, normals, pose0[:3, :3], 0.05)
    x = np.concatenate([theta, rng.normal(0, 0.5, 3), rng.normal(0, 0.1, 3)])
    analytic = residuals.jacobian(x)
    numeric = np.empty_like(analytic)
    step = 1e-6
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = step
        numeric[:, k] = (residuals(x + dx) - residuals(x - dx)) / (2 * step)
    np.testing.assert_allclose(analytic, numeric, atol=1e-6)


def test_grasp_theta_is_collision_free(checker):
    assert not checker.in_collision(GRASP_THETA[None])[0]


def test_palm_inside_the_object_is_an_object_collision(checker):
    ball = load_object("ball")  # 7 cm diameter at the origin
    theta = GRASP_THETA
    positions, normals = _reachable(theta, np.eye(4))  # palm frame = object frame: palm in the ball
    result = realise_grasp(positions, normals, theta, ball, checker=checker,
                           settings=RealiseSettings(restarts=0, repairs=0))
    assert result.error_after_m < 1e-4
    assert result.valid is False
    assert result.reason == "object_collision"
    assert "palm" in result.object_collision
    assert result.object_checked is True
    # restarts look for another configuration; whatever they return is judged the same way
    retried = realise_grasp(positions, normals, theta, ball, checker=checker,
                            settings=RealiseSettings(restarts=4, repairs=0))
    assert retried.nfev > result.nfev
    if retried.valid:
        assert retried.object_collision == () and retried.error_after_m <= tolerances.REALISED_TOL
    else:
        assert retried.reason in realise.REASONS


#: A box grasp the forest proposed (seed 0 of the planner's benchmark): the heuristic's hand,
#: post-optimised, puts its thumb's and finger2's proximal links 1-8 mm into the box.
BOX_CONTACTS = np.array([[0.00144, 0.045, 0.02785], [0.025, -0.02545, 0.02492], [-0.025, -0.02184, 0.02609]])
BOX_NORMALS = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
BOX_THETA = np.array([0.1172, 0.0385, -0.1579, 0.0547, -0.1887, 0.1502, -0.006])


def test_a_hand_in_the_object_is_repaired_with_clearance_constraints(checker):
    box = load_object("box")
    plain = realise_grasp(BOX_CONTACTS, BOX_NORMALS, BOX_THETA, box, checker=checker,
                          settings=RealiseSettings(restarts=0, repairs=0))
    assert plain.reason == "object_collision" and "thumb_proximal" in plain.object_collision
    repaired = realise_grasp(BOX_CONTACTS, BOX_NORMALS, BOX_THETA, box, checker=checker,
                             settings=RealiseSettings(restarts=0, repairs=2))
    assert repaired.valid, repaired
    assert repaired.nfev > plain.nfev
    assert repaired.error_after_m <= tolerances.REALISED_TOL
    # judged again from scratch: no link but the fingertips' within the margin of the box
    with HandObjectScene(box) as scene:
        scene.set_hand(repaired.joints, repaired.pose)
        near = scene.link_contacts(distance=0.5 * realise.REPAIR_MARGIN)
    assert set(near) <= set(scene.fingertip_links)
    # deterministic: the repair draws nothing from the generator
    rng = np.random.default_rng(5)
    again = realise_grasp(BOX_CONTACTS, BOX_NORMALS, BOX_THETA, box, checker=checker, rng=rng,
                          settings=RealiseSettings(restarts=0, repairs=2))
    np.testing.assert_array_equal(again.joints, repaired.joints)
    assert rng.bit_generator.state == np.random.default_rng(5).bit_generator.state


def test_the_clearance_constraints_are_the_tangent_planes_where_the_links_touch(checker):
    box = load_object("box")
    plain = realise_grasp(BOX_CONTACTS, BOX_NORMALS, BOX_THETA, box, checker=checker,
                          settings=RealiseSettings(restarts=0, repairs=0))
    with HandObjectScene(box) as scene:
        found = realise.clearance_constraints(scene, plain.joints, plain.pose, plain.object_collision)
        points = scene.link_closest_points(scene.link_names, realise.REPAIR_MARGIN)
    assert found is not None and len(found) >= len(plain.object_collision)
    # planes through points of the box's surface, unit normals pointing out of it (trimesh: > 0 inside)
    np.testing.assert_allclose(np.linalg.norm(found.normals, axis=1), 1.0, atol=1e-9)
    assert np.all(np.abs(box.mesh.nearest.signed_distance(found.object_points)) < 1e-6)
    assert np.all(box.mesh.nearest.signed_distance(found.object_points + 1e-3 * found.normals) < -5e-4)
    # the links named (and no fingertip link: they may touch) are constrained, with the radius
    assert set(found.links[found.links >= 0]) >= {realise.LINK_NAMES.index(n) for n in plain.object_collision}
    assert not set(found.links) & {1, 3, 5}
    np.testing.assert_allclose(found.offsets[found.links >= 0], realise.LINK_RADIUS + realise.REPAIR_MARGIN)
    assert len(points) >= len(found)


def _clearance_rows_one_by_one(scene, joints, pose, touching, margin=realise.REPAIR_MARGIN):
    """The clearance constraints computed point by point (the rule of ``clearance_constraints``'s
    docstring, as it was written before it was vectorised): (links, fractions, palm points,
    object points, normals, offsets)."""
    rotation, translation = pose[:3, :3], pose[:3, 3]
    axes = realise.link_segments(joints) @ rotation.T + translation
    names = tuple(n for n in scene.link_names if n not in scene.fingertip_links or n in touching)
    rows = []
    for name, on_hand, on_object, normal, _ in scene.link_closest_points(names, margin):
        required = margin - tolerances.FINGERTIP_PENETRATION_TOL if name in scene.fingertip_links else margin
        if name in realise.LINK_NAMES:
            link = realise.LINK_NAMES.index(name)
            start, end = axes[link]
            fraction = float(np.clip((on_hand - start) @ (end - start) / ((end - start) @ (end - start)), 0, 1))
            rows.append((link, fraction, np.zeros(3), on_object, normal, realise.LINK_RADIUS + required))
        else:
            rows.append((-1, 0.0, rotation.T @ (on_hand - translation), on_object, normal, required))
    return [np.array(column) for column in zip(*rows, strict=True)]


def test_the_clearance_constraints_of_a_hand_deep_in_a_fine_mesh_are_those_of_every_point():
    """clearance_constraints takes pybullet's points as arrays (hundreds of them when the hand is
    deep in rivella's 1536 triangles): the planes of the point-by-point rule, with finger, palm
    and fingertip rows."""
    bottle = load_object("rivella")
    rng = np.random.default_rng(3)
    kinds = set()
    with HandObjectScene(bottle) as scene:
        compared = 0
        for joints, pose in random_placements(60, 0.05, rng):
            touching = realise.object_collisions(scene, joints, pose)
            if not touching:
                continue
            # fingertip links near the object as if too deep in it: their rows too
            near = scene.link_contacts(distance=realise.REPAIR_MARGIN)
            touching = tuple(sorted(set(touching) | (set(near) & set(scene.fingertip_links))))
            found = realise.clearance_constraints(scene, joints, pose, touching)
            if found is None:
                continue
            expected = _clearance_rows_one_by_one(scene, joints, pose, touching)
            for got, want in zip((found.links, found.fractions, found.palm_points, found.object_points,
                                  found.normals, found.offsets), expected, strict=True):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
            kinds |= {"finger" if link >= 0 else "palm" for link in found.links}
            kinds |= {"fingertip" for link in found.links if link in (1, 3, 5)}
            compared += len(found)
    assert compared > 500 and kinds == {"finger", "palm", "fingertip"}


def _pad_blocks(theta, pose, inset=0.0):
    """Three 1 cm cubes, one on each fingertip pad (face on the contact, ``inset`` into the pad)."""
    tips, pads = forward_kinematics(theta)
    tips = tips @ pose[:3, :3].T + pose[:3, 3]
    pads = pads @ pose[:3, :3].T
    blocks = []
    for tip, pad in zip(tips, pads, strict=True):
        frame = np.eye(4)
        # the block's x axis along the pad normal
        frame[:3, :3] = Rotation.align_vectors([pad], [[1.0, 0.0, 0.0]])[0].as_matrix()
        frame[:3, 3] = tip + pad * (0.005 - inset)
        blocks.append(trimesh.creation.box(extents=[0.01, 0.01, 0.01], transform=frame))
    return trimesh.util.concatenate(blocks)


def test_fingertips_touching_is_valid_and_deep_penetration_is_not(checker):
    theta = GRASP_THETA
    pose = _random_pose(np.random.default_rng(4))
    positions, normals = _reachable(theta, pose)
    with HandObjectScene(_pad_blocks(theta, pose)) as scene:
        result = realise_grasp(positions, normals, theta, scene=scene, checker=checker)
    assert result.valid, result
    assert result.object_collision == () and result.object_checked
    deep = 2 * tolerances.FINGERTIP_PENETRATION_TOL
    with HandObjectScene(_pad_blocks(theta, pose, inset=deep)) as scene:
        result = realise_grasp(positions, normals, theta, scene=scene, checker=checker,
                               settings=RealiseSettings(restarts=0))
    assert result.reason == "object_collision"
    assert set(result.object_collision) >= {"finger1_distal", "thumb_distal", "finger2_distal"}


def test_self_collision_is_reported(checker):
    # knuckle at pi/2 with fingers curled: finger 1 and finger 2 meet
    theta = np.array([np.pi / 2, 1.2, 1.2, 0.0, 0.0, 1.2, 1.2])
    assert checker.in_collision(theta[None])[0]
    positions, normals = _reachable(theta, np.eye(4))
    result = realise_grasp(positions, normals, theta, checker=checker, settings=RealiseSettings(restarts=0))
    assert result.error_after_m <= tolerances.REALISED_TOL
    assert result.self_collision and result.reason == "self_collision" and not result.valid



def test_a_hand_in_self_collision_is_judged_against_the_object_once_when_returned(checker, monkeypatch):
    """A self-colliding run skips the object's judge while the runs are ranked; the run returned
    is judged in full: its record names both the self-collision and the links in the object."""
    import gmctl.planner.realise as realise_module

    theta = np.array([np.pi / 2, 1.2, 1.2, 0.0, 0.0, 1.2, 1.2])   # fingers 1 and 2 meet
    assert checker.in_collision(theta[None])[0]
    pose = _random_pose(np.random.default_rng(5))
    positions, normals = _reachable(theta, pose)
    calls = []
    judge = realise_module.object_collisions
    monkeypatch.setattr(realise_module, "object_collisions",
                        lambda *args, **kwargs: calls.append(1) or judge(*args, **kwargs))
    deep = 2 * tolerances.FINGERTIP_PENETRATION_TOL
    with HandObjectScene(_pad_blocks(theta, pose, inset=deep)) as scene:
        result = realise_grasp(positions, normals, theta, scene=scene, checker=checker,
                               settings=RealiseSettings(restarts=0))
        expected = judge(scene, result.joints, result.pose)
    assert result.reason == "self_collision" and result.self_collision and not result.valid
    assert result.object_collision == expected
    assert set(expected) >= {"finger1_distal", "thumb_distal", "finger2_distal"}
    assert len(calls) == 1

def test_normals_are_a_soft_preference(checker):
    # positions reachable, each contact normal turned 20 degrees about the palm normal (out of
    # the fingers' planes, the same way for all three): no configuration matches the normals
    theta = GRASP_THETA
    positions, normals = _reachable(theta, np.eye(4))
    tilt = Rotation.from_rotvec([0.0, 0.0, np.radians(20)]).as_matrix()
    result = realise_grasp(positions, normals @ tilt.T, theta, checker=checker)
    assert result.error_after_m < tolerances.REALISED_TOL
    assert result.normal_error > np.radians(2)
    # without the normal term the position fit is exact
    loose = realise_grasp(positions, normals @ tilt.T, theta, checker=checker,
                          settings=RealiseSettings(normal_weight=0.0))
    assert loose.error_after_m < 1e-6


def test_heuristic_start_is_improved(checker):
    from gmctl.grasp.code import grasp_code
    from gmctl.heuristic.forest import ProbabilisticForest

    samples = sample_free(3000, seed=3, checker=checker)
    tips, pads = forward_kinematics(samples)
    forest = ProbabilisticForest(n_trees=3, max_depth=8, random_state=0).fit(grasp_code(tips, pads), samples)
    rng = np.random.default_rng(9)
    targets = sample_free(8, seed=99, checker=checker)
    before, after = [], []
    for theta in targets:
        positions, normals = _reachable(theta, _random_pose(rng))
        theta0, _ = forest.predict(grasp_code(positions, normals)[None])
        result = realise_grasp(positions, normals, theta0[0], checker=checker)
        before.append(result.error_before_m)
        after.append(result.error_after_m)
    assert np.median(after) < 1e-4 < np.median(before)


def test_malformed_input_is_an_input_error():
    good = np.eye(3)
    with pytest.raises(InputError, match="shape"):
        realise_grasp(np.zeros((2, 3)), good, np.zeros(7))
    with pytest.raises(InputError, match="zero length"):
        realise_grasp(np.eye(3), np.zeros((3, 3)), np.zeros(7))
    with pytest.raises(InputError, match="theta0"):
        realise_grasp(np.eye(3), good, np.zeros(5))
    with pytest.raises(InputError, match="finite"):
        realise_grasp(np.full((3, 3), np.nan), good, np.zeros(7))


def test_to_dict_is_plain_json():
    import json

    positions = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.3, 0.0]])
    record = realise_grasp(positions, np.eye(3), np.zeros(7)).to_dict()
    text = json.dumps(record, allow_nan=False)
    assert json.loads(text)["reason"] == "error_above_tolerance"
    quaternion = np.array(record["quaternion"])
    assert np.linalg.norm(quaternion) == pytest.approx(1.0)
