"""Executing planned grasps in pybullet: opening, closing until contact, judging (gmctl.sim.execute)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gmctl.errors import InputError
from gmctl.grasp.code import grasp_code
from gmctl.hand.kinematics import PALM_BOX, forward_kinematics, link_segments
from gmctl.objects import load_object
from gmctl.planner.realise import realise_grasp
from gmctl.sim.execute import (
    DEFAULT_MIN_QUALITY,
    DEFAULT_OPEN_BY,
    REASONS,
    TOUCH_TOL,
    Outcome,
    check_pose,
    execute_grasp,
    experience_arrays,
    planned_grasp,
    surface_normals,
)
from gmctl.sim.scene import HandObjectScene
from gmctl.sim.settings import ExecutionSettings

BALL_RADIUS = 0.035


def ball_grasp_record(ball, angles_deg=(240.0, 0.0, 120.0), height=0.0):
    """A grasp record with the three fingertips on the ball's circle at ``height`` (by construction).

    The contacts are placed at the given azimuths (finger1, thumb, finger2) and realised by the
    planner's post-optimisation, so the fingertips touch the ball there.
    """
    angles = np.radians(angles_deg)
    ring = np.sqrt(BALL_RADIUS**2 - height**2)
    positions = np.stack([ring * np.cos(angles), ring * np.sin(angles), np.full(3, height)], axis=1)
    normals = positions / BALL_RADIUS
    realised = realise_grasp(positions, normals, np.array([np.pi / 3] + [0.3] * 6), ball)
    assert realised.valid, realised.reason
    return {"schema": "gmctl.grasp/1", "object": {"name": ball.name, "mesh_hash": ball.mesh_hash},
            "positions": positions.tolist(), "normals": normals.tolist(),
            "code": grasp_code(positions, normals).tolist(), "joints": realised.joints.tolist(),
            "pose": realised.pose.tolist(), "quality": 0.4, "valid": True, "generation": 0, "seed": 7}


@pytest.fixture(scope="module")
def ball():
    return load_object("ball")


@pytest.fixture(scope="module")
def scene(ball):
    with HandObjectScene(ball) as scene:
        yield scene


@pytest.fixture(scope="module")
def good(ball):
    return ball_grasp_record(ball)


def moved(record, offset):
    out = dict(record)
    pose = np.array(record["pose"])
    pose[:3, 3] += offset
    out["pose"] = pose.tolist()
    return out


def test_symmetric_ball_grasp_succeeds(ball, scene, good):
    outcome = execute_grasp(good, ball, scene)
    assert outcome.success and outcome.reason is None
    assert outcome.force_closure and outcome.quality > DEFAULT_MIN_QUALITY
    assert outcome.touched == {"finger1": "finger1_distal", "thumb": "thumb_distal", "finger2": "finger2_distal"}
    assert outcome.colliding_links == ()
    # the reached contacts lie on the ball (an icosphere: within its facet sag), near the planned ones,
    # and the normals point outwards
    radii = np.linalg.norm(outcome.positions - ball.center_mass, axis=1)
    np.testing.assert_allclose(radii, BALL_RADIUS, atol=1e-3)
    np.testing.assert_allclose(outcome.positions, good["positions"], atol=3e-3)
    assert np.all(np.sum(outcome.normals * outcome.positions, axis=1) / radii > 0.95)
    # the fingers closed back to (about) the planned configuration
    np.testing.assert_allclose(outcome.joints, good["joints"], atol=0.01)
    # the record's provenance and the fingertip code travel with it
    assert (outcome.generation, outcome.seed, outcome.planned_quality) == (0, 7, 0.4)
    tips, pads = forward_kinematics(outcome.joints)
    np.testing.assert_allclose(outcome.code, grasp_code(tips, pads))
    assert outcome.r < 0.01
    assert outcome.object_name == "ball" and outcome.mesh_hash == ball.mesh_hash


def test_fingertips_stop_at_the_surface_without_passing_through(ball, scene, good):
    outcome = execute_grasp(good, ball, scene, open_by=0.4, step=0.05)
    assert outcome.success
    scene.set_hand(outcome.joints, outcome.pose)
    contacts = scene.link_contacts(distance=2 * TOUCH_TOL)
    for link in ("finger1_distal", "thumb_distal", "finger2_distal"):
        assert -1e-4 <= contacts[link] <= TOUCH_TOL


def test_same_input_same_outcome(ball, scene, good):
    first = execute_grasp(good, ball, scene).to_record(1)
    second = execute_grasp(good, ball, scene).to_record(1)
    assert first == second


def test_grasp_in_thin_air_has_no_contact(ball, scene, good):
    outcome = execute_grasp(moved(good, [0.0, 0.0, 0.5]), ball, scene)
    assert not outcome.success and outcome.reason == "no_contact"
    assert outcome.touched == {} and outcome.positions is None and outcome.quality is None
    # every finger closed to its limits looking for the object
    assert outcome.joints[[1, 2, 3, 4, 5, 6]] == pytest.approx(np.pi / 2)


def test_palm_inside_the_object_cannot_open(ball, scene, good):
    record = dict(good)
    pose = np.array(good["pose"])
    pose[:3, 3] = ball.center_mass  # the palm origin at the ball's centre
    record["pose"] = pose.tolist()
    outcome = execute_grasp(record, ball, scene)
    assert outcome.reason in ("cannot_open", "link_collision")
    assert "palm" in outcome.colliding_links


def test_palm_pushed_into_the_ball_is_refused(ball, scene, good):
    # the palm moved along its normal until it sits 2 cm deep in the ball: opening cannot help
    pose = np.array(good["pose"])
    palm_top = pose[:3, :3] @ [0.0, 0.0, PALM_BOX[1, 2]] + pose[:3, 3]
    gap = np.linalg.norm(ball.center_mass - palm_top) - BALL_RADIUS
    outcome = execute_grasp(moved(good, pose[:3, 2] * (gap + 0.02)), ball, scene)
    assert outcome.reason == "cannot_open" and not outcome.success
    assert "palm" in outcome.colliding_links


def test_invalid_plan_is_not_executed(ball, scene, good):
    outcome = execute_grasp({**good, "valid": False}, ball, scene)
    assert outcome.reason == "invalid_plan" and not outcome.success and outcome.steps == 0


def test_quality_threshold(ball, scene, good):
    reached = execute_grasp(good, ball, scene).quality
    outcome = execute_grasp(good, ball, scene, min_quality=reached * 1.01)
    assert outcome.reason == "low_quality" and outcome.force_closure
    assert execute_grasp(good, ball, scene, min_quality=reached * 0.99).success


def test_fingertips_on_one_face_have_no_force_closure(tmp_path):
    # the hand above a wide slab, palm down, fingers splayed: closing brings the three fingertips
    # down onto the top face, whose normals are all +z: no force closure
    slab = _object_from(trimesh.creation.box(extents=[0.4, 0.4, 0.05]), tmp_path, "slab")
    planned = np.array([np.pi / 3, -0.5, 0.0, -0.5, 0.0, -0.5, 0.0])
    # opened by DEFAULT_OPEN_BY, then closed (proximal and distal together) by 0.2 rad
    touching = planned + (0.2 - DEFAULT_OPEN_BY) * np.array([0, 1, 1, 1, 1, 1, 1])
    lowest = (link_segments(touching)[[1, 3, 5], :, 2].max() + 0.014)  # palm z of the lowest tip point
    pose = np.diag([1.0, -1.0, -1.0, 1.0])     # palm normal pointing down (-z)
    pose[2, 3] = 0.025 + lowest
    with HandObjectScene(slab) as scene:
        outcome = execute_grasp((planned, pose), slab, scene)
    assert outcome.touched == {"finger1": "finger1_distal", "thumb": "thumb_distal", "finger2": "finger2_distal"}
    assert outcome.reason == "no_force_closure" and outcome.quality == 0.0 and not outcome.force_closure
    np.testing.assert_allclose(outcome.normals, np.tile([0.0, 0.0, 1.0], (3, 1)), atol=1e-9)
    np.testing.assert_allclose(outcome.positions[:, 2], 0.025, atol=1e-6)
    np.testing.assert_allclose(outcome.joints, touching, atol=0.01)


def _object_from(mesh, tmp_path, name):
    path = tmp_path / f"{name}.stl"
    mesh.export(path)
    return load_object(path)


def test_proximal_link_touching_first_is_a_link_collision(tmp_path):
    # a small cube right in front of finger1's proximal link, where it sweeps when closing
    joints = np.array([np.pi / 3, 0.0, 0.0, -0.6, 0.0, -0.6, 0.0])
    segments = link_segments(joints)
    middle = segments[0].mean(axis=0)          # finger1 proximal capsule, axis middle
    ahead = link_segments(joints + np.array([0, 0.2, 0.2, 0, 0, 0, 0]))[0].mean(axis=0)
    direction = (ahead - middle) / np.linalg.norm(ahead - middle)
    cube = trimesh.creation.box(extents=[0.01, 0.01, 0.01])
    cube.apply_translation(middle + direction * (0.014 + 0.008))
    obj = _object_from(cube, tmp_path, "cube")
    with HandObjectScene(obj) as scene:
        outcome = execute_grasp((joints, np.eye(4)), obj, scene)
    assert outcome.reason == "link_collision"
    assert outcome.touched.get("finger1") == "finger1_proximal"
    assert "finger1_proximal" in outcome.colliding_links


def test_experience_arrays_keep_only_successes(ball, scene, good):
    outcomes = [execute_grasp(good, ball, scene), execute_grasp(moved(good, [0, 0, 0.5]), ball, scene)]
    arrays = experience_arrays(outcomes)
    assert arrays["joints"].shape == (1, 7) and arrays["code"].shape == (1, 6)
    np.testing.assert_allclose(arrays["joints"][0], outcomes[0].joints)
    assert arrays["object"].tolist() == ["ball"] and arrays["source"].tolist() == ["simulation"]
    assert arrays["quality"][0] == pytest.approx(outcomes[0].quality)
    assert arrays["generation"].tolist() == [0] and arrays["seed"].tolist() == [7]
    empty = experience_arrays(outcomes[1:])
    assert empty["joints"].shape == (0, 7)


def test_arrays_input_and_defaults(ball, scene, good):
    outcome = execute_grasp((good["joints"], good["pose"]), ball, scene)
    assert isinstance(outcome, Outcome) and outcome.success
    assert outcome.generation == -1 and outcome.seed == -1 and outcome.planned_quality is None


def test_reasons_are_the_documented_set():
    assert REASONS == ("invalid_plan", "cannot_open", "table_collision", "link_collision", "no_contact",
                       "self_collision", "no_force_closure", "low_quality", "physics_drop")


@pytest.mark.parametrize("change, words", [
    ({"joints": [0.0] * 6}, "7 values"),
    ({"joints": [0.0, 3.0, 0, 0, 0, 0, 0]}, "finger1_proximal"),
    ({"pose": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "4x4"),
    ({"pose": np.diag([1.0, 1.0, -1.0, 1.0]).tolist()}, "proper rotation"),
    ({"pose": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]}, "last row"),
    ({"valid": "yes"}, "valid"),
    ({"schema": "gmctl.report/1"}, "gmctl.grasp/1 or gmctl.outcome/1"),
    ({"object": 5}, "object must be a name"),
    ({"object": {"name": "ball", "scale": -1}}, "object.scale"),
    ({"index": -2}, "index"),
    ({"generation": 1.5}, "generation"),
])
def test_malformed_records_are_refused(good, change, words):
    with pytest.raises(InputError, match=words):
        planned_grasp({**good, **change})


def test_missing_pose_is_refused(good):
    record = {k: v for k, v in good.items() if k != "pose"}
    with pytest.raises(InputError, match="pose"):
        planned_grasp(record)


def test_check_pose_accepts_a_rotation():
    from scipy.spatial.transform import Rotation

    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("xyz", [0.3, -1.0, 2.0]).as_matrix()
    np.testing.assert_allclose(check_pose(pose), pose)


def test_bad_parameters_are_refused(ball, scene, good):
    with pytest.raises(InputError, match="step"):
        execute_grasp(good, ball, scene, step=0.0)
    with pytest.raises(InputError, match="min_quality"):
        execute_grasp(good, ball, scene, min_quality=-1.0)
    with pytest.raises(InputError, match="open_by"):
        execute_grasp(good, ball, scene, ExecutionSettings(open_by=float("nan")))
    with pytest.raises(InputError, match="unknown execution option.*opne_by.*known: edges"):
        execute_grasp(good, ball, scene, opne_by=0.4)


def test_settings_object_and_keywords_execute_alike(ball, scene, good):
    by_settings = execute_grasp(good, ball, scene, ExecutionSettings(open_by=0.4, step=0.05)).to_record(1)
    by_keywords = execute_grasp(good, ball, scene, open_by=0.4, step=0.05).to_record(1)
    assert by_settings == by_keywords
    assert by_settings["steps"] != execute_grasp(good, ball, scene).to_record(1)["steps"]   # the settings count
    reached = execute_grasp(good, ball, scene).quality
    strict = ExecutionSettings(min_quality=reached * 1.01)
    assert execute_grasp(good, ball, scene, strict).reason == "low_quality"
    assert execute_grasp(good, ball, scene, strict, min_quality=reached * 0.99).success   # a keyword overrides


def test_normals_at_an_edge_follow_the_contact_normal():
    cube = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    edge = np.array([[0.05, 0.05, 0.0]])          # on the edge of the +x and +y faces
    diagonal = np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2.0)
    np.testing.assert_allclose(surface_normals(cube, edge, hints=diagonal), diagonal)
    # inside a face, the face normal wins over a slightly tilted hint
    face = np.array([[0.05, 0.0, 0.01]])
    tilted = np.array([[1.0, 0.05, 0.0]])
    np.testing.assert_allclose(surface_normals(cube, face, hints=tilted), [[1.0, 0.0, 0.0]])


def test_a_near_miss_closes_step_by_step_to_the_limit(ball, scene, good):
    # the ball 10 cm to the side: the fingers could reach that far (no shortcut), but curl away
    outcome = execute_grasp(moved(good, [0.1, 0.0, 0.0]), ball, scene)
    assert outcome.reason == "no_contact" and outcome.steps > 100 and outcome.touched == {}
    assert outcome.joints[[1, 2, 3, 4, 5, 6]] == pytest.approx(np.pi / 2)
