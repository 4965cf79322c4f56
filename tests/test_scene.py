"""The pybullet hand-object scene: placement, contact distances, closing, caching."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from helpers import random_placements
from scipy.spatial.transform import Rotation

from gmctl.errors import InputError
from gmctl.hand.kinematics import PALM_BOX, forward_kinematics
from gmctl.hand.model import LOWER, UPPER
from gmctl.objects import load_object
from gmctl.sim.scene import FINGERTIP_LINKS, PREFETCH_RADIUS, HandObjectScene, clear_scene_cache, get_scene

PALM_BOTTOM = PALM_BOX[0, 2]  # palm collision box bottom (z) in the palm frame


def _translation(x, y, z):
    pose = np.eye(4)
    pose[:3, 3] = (x, y, z)
    return pose


@pytest.fixture(scope="module")
def box_scene():
    scene = HandObjectScene(trimesh.creation.box(extents=[0.1, 0.1, 0.1]))
    yield scene
    scene.close()


def test_fingertips_agree_with_forward_kinematics(box_scene):
    rng = np.random.default_rng(3)
    for k in range(15):
        joints = rng.uniform(LOWER, UPPER)
        pose = np.eye(4)
        pose[:3, :3] = Rotation.random(random_state=k).as_matrix()
        pose[:3, 3] = rng.normal(0.0, 0.3, 3)
        box_scene.set_hand(joints, pose)
        tips, pads = forward_kinematics(joints)
        expected = tips @ pose[:3, :3].T + pose[:3, 3]
        np.testing.assert_allclose(box_scene.fingertip_positions(), expected, atol=1e-6)
        np.testing.assert_allclose(box_scene.fingertip_normals(), pads @ pose[:3, :3].T, atol=1e-6)


def test_far_hand_touches_nothing(box_scene):
    box_scene.set_hand(np.zeros(7), _translation(0, 0, 0.6))
    assert box_scene.link_contacts() == {}


def test_distances_are_exact(box_scene):
    # palm 2 mm above the top face (z = 0.05): the mesh margin must not shift it
    box_scene.set_hand(np.zeros(7), _translation(0, 0, 0.05 - PALM_BOTTOM + 0.002))
    contacts = box_scene.link_contacts(distance=0.005)
    assert set(contacts) == {"palm"}
    assert contacts["palm"] == pytest.approx(0.002, abs=1e-5)
    assert box_scene.link_contacts(distance=0.0) == {}


def test_penetrating_palm_is_reported(box_scene):
    box_scene.set_hand(np.zeros(7), _translation(0, 0, 0.05 - PALM_BOTTOM - 0.01))
    contacts = box_scene.link_contacts()
    assert contacts["palm"] == pytest.approx(-0.01, abs=1e-5)


def test_link_wholly_inside_a_closed_object_is_reported():
    with HandObjectScene(trimesh.creation.box(extents=[1.0, 1.0, 1.0])) as scene:
        scene.set_hand(np.zeros(7), np.eye(4))
        contacts = scene.link_contacts()
        # no triangle is touched, yet every link is inside
        assert "palm" in contacts and contacts["palm"] < -0.4
        assert all(name in contacts for name in FINGERTIP_LINKS)
        assert all(value < 0 for value in contacts.values())


def test_one_query_for_the_hand_finds_what_a_query_per_link_finds():
    """link_contacts and link_closest_points ask pybullet once for all links: the same points."""
    scene = get_scene(load_object("rivella"))
    p, rng = scene._p, np.random.default_rng(8)
    compared = 0
    for joints, pose in random_placements(40, 0.04, rng):
        scene.set_hand(joints, pose)
        for distance in (0.0, 0.003):
            per_link = {}
            for name, index in scene.link_index.items():
                points = p.getClosestPoints(scene.hand_id, scene.object_id, distance, linkIndexA=index,
                                            physicsClientId=scene.client)
                if points:
                    per_link[name] = sorted((q[8], q[5]) for q in points)
            together: dict = {}
            for name, on_hand, _, _, gap in scene.link_closest_points(scene.link_names, distance):
                together.setdefault(name, []).append((gap, tuple(on_hand)))
            assert {name: sorted(v) for name, v in together.items()} == per_link
            found = scene.link_contacts(distance)
            assert {n: d for n, d in found.items() if n in per_link} == {n: min(v)[0] for n, v in per_link.items()}
            compared += len(per_link)
    assert compared > 50   # the poses put the hand into and around the bottle


def test_a_placement_asks_pybullet_once_for_the_check_and_the_repair(monkeypatch):
    """The planner's contact check (radius 1e-9) and its repair (1 mm) of one placement share one
    pybullet query (PREFETCH_RADIUS), and what each gets is what pybullet gives at its radius."""
    scene = get_scene(load_object("rivella"))
    p, rng = scene._p, np.random.default_rng(3)
    direct = p.getClosestPoints
    calls = []
    monkeypatch.setattr(p, "getClosestPoints", lambda *a, **k: calls.append(a[2]) or direct(*a, **k))

    def pybullet_at(distance):
        points = direct(scene.hand_id, scene.object_id, distance, physicsClientId=scene.client)
        return sorted((q[3], q[8], q[5], q[6], q[7]) for q in points)

    def served(distance):
        points = scene.closest_point_arrays(distance)
        return sorted(zip(points.links.tolist(), points.distances.tolist(), map(tuple, points.on_hand.tolist()),
                          map(tuple, points.on_object.tolist()), map(tuple, points.normals.tolist()), strict=True))

    touching = 0
    for joints, pose in random_placements(30, 0.04, rng):
        scene.set_hand(joints, pose)
        before = len(calls)
        check, repair = served(1e-9), served(1e-3)
        scene.set_hand(joints.copy(), pose.copy())   # placed there again (the repair does): kept
        again = served(1e-3)
        assert len(calls) - before == 1 and calls[-1] == PREFETCH_RADIUS
        assert check == pybullet_at(1e-9) and repair == again == pybullet_at(1e-3)
        touching += bool(check)
    assert touching >= 5   # the poses put the hand into the bottle, and around it
    scene.set_hand(np.zeros(7), _translation(0, 0, 0.6))   # moved: asked again
    count = len(calls)
    assert served(1e-3) == pybullet_at(1e-3) and len(calls) == count + 1


def test_scenes_are_independent(box_scene):
    with HandObjectScene(trimesh.creation.box(extents=[0.1, 0.1, 0.1])) as other:
        assert other.client != box_scene.client
        box_scene.set_hand(np.zeros(7), _translation(0, 0, 0.6))
        other.set_hand(np.zeros(7), np.eye(4))
        assert other.link_contacts() and not box_scene.link_contacts()


def test_bad_pose_and_joints_are_refused(box_scene):
    with pytest.raises(InputError, match="rotation"):
        box_scene.set_hand(np.zeros(7), np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(InputError, match="7"):
        box_scene.set_hand(np.zeros(6), np.eye(4))


def test_close_until_contact_stops_at_the_object():
    obj = load_object("box")  # 0.05 x 0.09 x 0.14, centred
    with HandObjectScene(obj) as scene:
        # box (z from -0.07) standing 3 cm above the finger bases, between the opened fingers
        open_joints = np.array([0.0, -0.9, 0.0, -0.9, 0.0, -0.9, 0.0])
        scene.set_hand(open_joints, _translation(0, 0, -0.2))
        assert scene.link_contacts() == {}
        joints, touched = scene.close_until_contact(step=0.01)
        assert touched.all()
        assert np.all(joints[1:] > open_joints[1:])
        contacts = scene.link_contacts()
        # stopped within one step of touching: no deep penetration
        assert min(contacts.values()) > -0.005
        joints_open, free = scene.open_until_free(step=0.01)
        assert free.all() and scene.link_contacts() == {}
        assert np.all(joints_open[1:] < joints[1:])


def test_get_scene_caches_per_mesh():
    clear_scene_cache()
    obj = load_object("ball")
    first = get_scene(obj)
    assert get_scene(obj) is first
    assert get_scene(load_object("box")) is not first
    clear_scene_cache()
    assert first.client is None
