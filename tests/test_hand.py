"""The SDH model: URDF, forward kinematics (against pybullet), self-collision, C_free sampling."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gmctl.errors import InputError
from gmctl.hand import kinematics as kin
from gmctl.hand import urdf_path
from gmctl.hand.collision import SelfCollisionChecker, _segment_distance, clearance, sample_free
from gmctl.hand.model import JOINT_NAMES, LOWER, UPPER, validate_joints

HALF_PI = np.pi / 2


@pytest.fixture(scope="module")
def pybullet_hand():
    """sdh.urdf loaded in its own pybullet DIRECT client: (pybullet, client, body)."""
    pybullet = kin.import_pybullet()
    client = kin.connect_pybullet()
    body = pybullet.loadURDF(str(urdf_path()), useFixedBase=True, flags=kin.pybullet_load_flags(),
                             physicsClientId=client)
    yield pybullet, client, body
    pybullet.disconnect(physicsClientId=client)


@pytest.fixture(scope="module")
def checker():
    with SelfCollisionChecker() as instance:
        yield instance


def random_joints(count, seed):
    return np.random.default_rng(seed).uniform(LOWER, UPPER, size=(count, 7))


def link_frame(pybullet, client, body, link):
    state = pybullet.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    rotation = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    return np.array(state[4]), rotation


# ------------------------------------------------------------------- URDF
def test_urdf_joints_limits_axes_and_masses():
    root = ET.parse(urdf_path()).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    for index, name in enumerate(JOINT_NAMES):
        limit = joints[name].find("limit")
        assert float(limit.get("lower")) == pytest.approx(LOWER[index], abs=1e-9)
        assert float(limit.get("upper")) == pytest.approx(UPPER[index], abs=1e-9)
    assert joints["knuckle"].find("axis").get("xyz").split() == ["0", "0", "1"]
    assert joints["knuckle_mirror"].find("axis").get("xyz").split() == ["0", "0", "-1"]
    mirror_limit = joints["knuckle_mirror"].find("limit")
    assert (float(mirror_limit.get("lower")), float(mirror_limit.get("upper"))) == pytest.approx((0, HALF_PI))
    total = sum(float(link.find("inertial/mass").get("value")) for link in root.findall("link"))
    assert total == pytest.approx(1.95, abs=0.01)
    # every collision shape is a primitive
    for geometry in root.findall("link/collision/geometry"):
        assert geometry[0].tag in ("box", "capsule", "cylinder", "sphere")
    for finger in ("finger1", "thumb", "finger2"):
        assert joints[f"{finger}_tip_joint"].get("type") == "fixed"


def test_pybullet_indices_match_the_loaded_urdf(pybullet_hand):
    pybullet, client, body = pybullet_hand
    names = {pybullet.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
             for j in range(pybullet.getNumJoints(body, physicsClientId=client))}
    for name, index in kin.PYBULLET_JOINT_INDEX.items():
        assert names[name] == index
    link_names = [pybullet.getJointInfo(body, j, physicsClientId=client)[12].decode()
                  for j in kin.PYBULLET_TIP_LINKS]
    assert link_names == ["finger1_tip", "thumb_tip", "finger2_tip"]
    targets = kin.pybullet_joint_targets([0.7, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert targets[kin.PYBULLET_JOINT_INDEX["knuckle"]] == targets[kin.PYBULLET_JOINT_INDEX["knuckle_mirror"]] == 0.7
    assert targets[kin.PYBULLET_JOINT_INDEX["finger2_distal"]] == 0.6
    assert len(targets) == 8


# ------------------------------------------------------- forward kinematics
def test_forward_kinematics_matches_pybullet_on_1000_configurations(pybullet_hand):
    pybullet, client, body = pybullet_hand
    joints = random_joints(1000, seed=11)
    positions, normals = kin.forward_kinematics(joints)
    segments = kin.link_segments(joints)
    assert positions.shape == normals.shape == (1000, 3, 3)
    assert segments.shape == (1000, 6, 2, 3)
    finger_links = {"finger1": (1, 2), "thumb": (5, 6), "finger2": (9, 10)}
    worst_position = worst_normal = worst_segment = 0.0
    for row, config in enumerate(joints):
        for index, angle in kin.pybullet_joint_targets(config).items():
            pybullet.resetJointState(body, index, angle, physicsClientId=client)
        for finger, link in enumerate(kin.PYBULLET_TIP_LINKS):
            position, rotation = link_frame(pybullet, client, body, link)
            worst_position = max(worst_position, np.abs(position - positions[row, finger]).max())
            worst_normal = max(worst_normal, np.abs(rotation[:, 0] - normals[row, finger]).max())
        for finger, name in enumerate(("finger1", "thumb", "finger2")):
            proximal, _ = link_frame(pybullet, client, body, finger_links[name][0])
            distal, distal_rotation = link_frame(pybullet, client, body, finger_links[name][1])
            expected = np.array([[proximal, distal], [distal, distal + distal_rotation[:, 2] * kin.DISTAL_LENGTH]])
            worst_segment = max(worst_segment, np.abs(segments[row, 2 * finger:2 * finger + 2] - expected).max())
    assert worst_position < 1e-6
    assert worst_normal < 1e-6
    assert worst_segment < 1e-6


def test_single_vector_and_batch_agree():
    joints = random_joints(5, seed=3)
    positions, normals = kin.forward_kinematics(joints)
    one_position, one_normal = kin.forward_kinematics(joints[2])
    assert one_position.shape == one_normal.shape == (3, 3)
    np.testing.assert_allclose(one_position, positions[2])
    np.testing.assert_allclose(one_normal, normals[2])
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-12)
    assert kin.link_segments(joints[2]).shape == (6, 2, 3)
    with pytest.raises(InputError, match="shape"):
        kin.forward_kinematics(np.zeros((4, 6)))


def test_home_pose_matches_the_reference_numbers():
    positions, normals = kin.forward_kinematics(np.zeros(7))
    height = 0.0745 + 0.0165 + 0.0865 + 0.045
    np.testing.assert_allclose(positions, [[0.01905 - 0.014, 0.033, height],
                                           [-0.03811 + 0.014, 0.0, height],
                                           [0.01905 - 0.014, -0.033, height]], atol=1e-12)
    # coupled fingers face the thumb (-x), the thumb faces them (+x)
    np.testing.assert_allclose(normals, [[-1, 0, 0], [1, 0, 0], [-1, 0, 0]], atol=1e-12)
    segments = kin.link_segments(np.zeros(7))
    lengths = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=-1)
    np.testing.assert_allclose(lengths, [0.0865, 0.0545] * 3)
    assert len(kin.LINK_NAMES) == len(kin.LINK_RADII) == 6
    assert kin.PALM_BOX.shape == (2, 3) and (kin.PALM_BOX[0] < kin.PALM_BOX[1]).all()


def test_knuckle_mirror_symmetry():
    joints = random_joints(200, seed=5)
    joints[:, 5:7] = joints[:, 1:3]          # same finger angles on both coupled fingers
    positions, normals = kin.forward_kinematics(joints)
    flip = np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(positions[:, 2], positions[:, 0] * flip, atol=1e-12)
    np.testing.assert_allclose(normals[:, 2], normals[:, 0] * flip, atol=1e-12)
    # the thumb lies in the xz plane
    np.testing.assert_allclose(positions[:, 1, 1], 0.0, atol=1e-12)


def test_knuckle_at_pi_over_3_points_all_fingers_at_the_palm_centre():
    positions, normals = kin.forward_kinematics(np.array([np.pi / 3, 0, 0, 0, 0, 0, 0]))
    for finger in range(3):
        towards_centre = -positions[finger, :2] / np.linalg.norm(positions[finger, :2])
        # the bases sit at 60.001 degrees, not exactly 60
        np.testing.assert_allclose(normals[finger, :2], towards_centre, atol=1e-3)


def test_positive_proximal_angle_moves_fingertips_towards_the_palm_axis():
    base = np.array([np.pi / 3, 0, 0, 0, 0, 0, 0])
    radius_before = np.linalg.norm(kin.forward_kinematics(base)[0][:, :2], axis=1)
    for column, finger in ((1, 0), (3, 1), (5, 2)):
        bent = base.copy()
        bent[column] = 0.2
        positions, _ = kin.forward_kinematics(bent)
        assert np.linalg.norm(positions[finger, :2]) < radius_before[finger] - 0.01
        assert positions[finger, 2] < kin.forward_kinematics(base)[0][finger, 2]
    # in general: a small proximal step moves the tip along its pad normal
    joints = random_joints(300, seed=8)
    positions, normals = kin.forward_kinematics(joints)
    for column, finger in ((1, 0), (3, 1), (5, 2)):
        stepped = joints.copy()
        stepped[:, column] += 1e-4
        moved = kin.forward_kinematics(stepped)[0][:, finger] - positions[:, finger]
        assert (np.einsum("ij,ij->i", moved, normals[:, finger]) > 0).all()


# ---------------------------------------------------------- self-collision
def test_known_configurations(checker):
    assert not checker.in_collision(np.zeros(7))
    assert not checker.in_collision(np.array([0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]))
    # knuckle at pi/2 and the coupled fingers curled: they hit each other
    facing = np.array([HALF_PI, 0.9, 0.0, 0.0, 0.0, 0.9, 0.0])
    assert checker.in_collision(facing)
    assert ("finger1_proximal", "finger2_proximal") in [pair[:2] for pair in checker.colliding_links(facing)]
    # a finger curled far hits the palm
    curled = np.array([0, HALF_PI, HALF_PI, 0, 0, 0, 0])
    assert checker.in_collision(curled)
    assert ("finger1_distal", "palm") in [pair[:2] for pair in checker.colliding_links(curled)]
    # adjacent links touch at every joint but do not count
    assert checker.colliding_links(np.zeros(7)) == []


def test_prefilter_agrees_with_pybullet(checker):
    joints = random_joints(4000, seed=21)
    # add configurations close to contact, where the prefilter hands over to pybullet
    near = random_joints(40000, seed=22)
    near = near[np.abs(clearance(near)) < 3e-3][:2000]
    joints = np.concatenate([joints, near])
    exact = SelfCollisionChecker(prefilter=False)
    try:
        truth = exact.pybullet_in_collision(joints)
    finally:
        exact.close()
    assert 0.3 < truth.mean() < 0.9      # both outcomes are well represented
    np.testing.assert_array_equal(checker.in_collision(joints), truth)


def test_small_batches_skip_the_prefilter_and_large_ones_use_it(checker):
    from gmctl.hand.collision import PREFILTER_MIN_BATCH

    joints = random_joints(2 * PREFILTER_MIN_BATCH, seed=23)
    before = checker.pybullet_checks
    small = checker.in_collision(joints[:PREFILTER_MIN_BATCH - 1])
    assert checker.pybullet_checks - before == PREFILTER_MIN_BATCH - 1     # pybullet decided each
    before = checker.pybullet_checks
    large = checker.in_collision(joints)
    assert checker.pybullet_checks - before < len(joints) // 2            # most decided by numpy
    np.testing.assert_array_equal(small, large[:PREFILTER_MIN_BATCH - 1])


def test_clearance_sign_matches_pybullet_away_from_contact(checker):
    joints = random_joints(3000, seed=31)
    gap = clearance(joints)
    decided = np.abs(gap) > 1e-3
    truth = checker.pybullet_in_collision(joints[decided])
    np.testing.assert_array_equal(gap[decided] < 0, truth)
    capped = clearance(joints, cap=2e-3)
    below = gap < 2e-3
    np.testing.assert_allclose(capped[below], gap[below])
    assert (capped[~below] >= 2e-3).all()


def test_segment_distance_against_dense_sampling():
    rng = np.random.default_rng(4)
    p1, q1, p2, q2 = rng.normal(size=(4, 60, 3))
    q2[:20] = p2[:20] + (q1[:20] - p1[:20]) * 0.7     # parallel pairs
    exact = _segment_distance(p1, q1, p2, q2)
    t = np.linspace(0, 1, 151)
    a = p1[:, None] + (q1 - p1)[:, None] * t[None, :, None]
    b = p2[:, None] + (q2 - p2)[:, None] * t[None, :, None]
    dense = np.linalg.norm(a[:, :, None] - b[:, None, :], axis=-1).min(axis=(1, 2))
    assert (exact <= dense + 1e-12).all()
    np.testing.assert_allclose(exact, dense, atol=0.03)


def test_in_collision_shapes_and_errors(checker):
    result = checker.in_collision(random_joints(7, seed=1))
    assert result.shape == (7,) and result.dtype == bool
    assert isinstance(checker.in_collision(np.zeros(7)), bool)
    with pytest.raises(InputError):
        checker.in_collision(np.zeros((3, 5)))


# ---------------------------------------------------------------- sampling
def test_sample_free_is_free_within_limits_and_seeded(checker):
    samples = sample_free(500, seed=7, checker=checker)
    assert samples.shape == (500, 7)
    assert (samples >= LOWER).all() and (samples <= UPPER).all()
    exact = SelfCollisionChecker(prefilter=False)
    try:
        assert not exact.pybullet_in_collision(samples).any()
    finally:
        exact.close()
    np.testing.assert_array_equal(samples, sample_free(500, seed=7))
    assert not np.array_equal(samples, sample_free(500, seed=8, checker=checker))
    np.testing.assert_array_equal(samples, sample_free(500, rng=np.random.default_rng(7), checker=checker))
    assert sample_free(0, seed=1).shape == (0, 7)
    with pytest.raises(InputError):
        sample_free(-1, seed=1)


def test_sample_free_is_uniform_over_c_free(checker):
    # the knuckle is rarely the cause of collisions, so C_free covers its whole range
    samples = sample_free(3000, seed=9, checker=checker)
    counts, _ = np.histogram(samples[:, 0], bins=4, range=(LOWER[0], UPPER[0]))
    assert counts.min() > 300
    assert np.unique(samples, axis=0).shape[0] == 3000
    # the colliding draws were redrawn: uniform draws collide more than half of the time
    assert checker.in_collision(random_joints(1000, seed=9)).mean() > 0.5


# ----------------------------------------------------------- validate_joints
def test_validate_joints_accepts_sequences_and_arrays():
    out = validate_joints([0, 0.1, -0.2, 0.3, 0.4, 0.5, 1.5])
    assert out.dtype == float and out.shape == (7,)
    np.testing.assert_array_equal(validate_joints(np.zeros(7)), np.zeros(7))
    np.testing.assert_array_equal(validate_joints(["0.5"] * 7), np.full(7, 0.5))
    # a hair outside a limit (printed pi/2) passes and is clipped onto the limit
    assert validate_joints([0, 1.5707963268, 0, 0, 0, 0, 0])[1] == UPPER[1]


@pytest.mark.parametrize("values, words", [
    ([0] * 6, ["7 values", "got 6"]),
    ([0] * 8, ["7 values", "got 8"]),
    ([0, 0, 2.0, 0, 0, 0, 0], ["finger1_distal = 2.0", "[-1.5708, 1.5708]"]),
    ([-0.1, 0, 0, 0, 0, 0, 0], ["knuckle", "[0.0000, 1.5708]"]),
    ([0, 0, 0, 0, 0, 0, "abc"], ["finger2_distal", "not a finite number"]),
    ([0, 0, 0, float("nan"), 0, 0, 0], ["thumb_proximal", "not a finite number"]),
    ([0, 0, 0, 0, float("inf"), 0, 0], ["thumb_distal", "not a finite number"]),
    ([0, True, 0, 0, 0, 0, 0], ["finger1_proximal"]),
    ("0000000", ["string"]),
])
def test_validate_joints_errors_name_the_joint(values, words):
    with pytest.raises(InputError) as info:
        validate_joints(values)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message


def test_pybullet_banner_does_not_reach_stdout():
    code = ("import numpy as np; from gmctl.hand.collision import SelfCollisionChecker; "
            "SelfCollisionChecker(prefilter=False).in_collision(np.zeros(7)); print('done')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout == "done\n"
    assert "pybullet" not in out.stderr


def test_closed_form_equals_the_matrix_chain():
    joints = random_joints(500, seed=41)
    frames = kin.finger_frames(joints)
    positions, normals = kin.forward_kinematics(joints)
    np.testing.assert_allclose(positions, frames[:, :, 3, :3, 3], atol=1e-12)
    np.testing.assert_allclose(normals, frames[:, :, 3, :3, 0], atol=1e-12)
    segments = kin.link_segments(joints).reshape(500, 3, 2, 2, 3)
    np.testing.assert_allclose(segments[:, :, 0, 0], frames[:, :, 1, :3, 3], atol=1e-12)
    np.testing.assert_allclose(segments[:, :, 0, 1], frames[:, :, 2, :3, 3], atol=1e-12)
    np.testing.assert_allclose(segments[:, :, 1, 1],
                               frames[:, :, 2, :3, 3] + frames[:, :, 2, :3, 2] * kin.DISTAL_LENGTH, atol=1e-12)
    assert kin.finger_frames(joints[0]).shape == (3, 4, 4, 4)
