"""The support surface (gmctl.sim.support), planning and execution on a table, the lift test."""

from __future__ import annotations

import numpy as np
import pytest

from gmctl.errors import InputError
from gmctl.grasp.reasons import PLANNING_REASONS, FailureReason
from gmctl.objects import load_object
from gmctl.planner.plan import MIN_CONTACT_HEIGHT, plan_grasps
from gmctl.schemas import validate
from gmctl.sim.execute import execute_grasp
from gmctl.sim.lift import LiftSettings, lift_check
from gmctl.sim.scene import get_scene
from gmctl.sim.support import DEFAULT_CLEARANCE, SupportSettings, stable_poses, support_for, table_contacts

N_GRASPS = 8


@pytest.fixture(scope="module")
def box():
    return load_object("box")


@pytest.fixture(scope="module")
def flat(box):
    """The box lying on its largest face (its most probable stable pose)."""
    return support_for(box)


@pytest.fixture(scope="module")
def table_records(box, forest, flat):
    return list(plan_grasps(box, forest, "forest", N_GRASPS, 0, support=flat, distinct=True))


@pytest.fixture(scope="module")
def free_records(box, forest):
    return list(plan_grasps(box, forest, "forest", N_GRASPS, 0))


def hand_table_distance(obj, record, support) -> float:
    scene = get_scene(obj)
    scene.set_hand(np.array(record["joints"]), np.array(record["pose"]))
    found = table_contacts(scene, support, clearance=1.0)
    return min(found.values())


def test_the_box_rests_on_its_largest_face(box, flat):
    transforms, probabilities = stable_poses(box)
    assert len(transforms) == 6 and np.all(np.diff(probabilities) <= 0)
    heights = flat.height(box.mesh.vertices)
    assert heights.min() == pytest.approx(0.0, abs=1e-9)
    assert heights.max() == pytest.approx(0.05, abs=1e-6)   # the box's smallest extent stands up
    rotation = flat.transform[:3, :3]
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-9)
    # the record: the table in the object frame and the pose taking the object onto it
    record = flat.to_record()
    assert record["pose_index"] == 0 and record["poses"] == 6
    lifted = box.mesh.vertices @ np.array(record["transform"])[:3, :3].T + np.array(record["transform"])[:3, 3]
    assert lifted[:, 2].min() == pytest.approx(0.0, abs=1e-9)


def test_another_pose_index_stands_the_box_up(box):
    upright = support_for(box, SupportSettings(pose_index=4))
    assert upright.height(box.mesh.vertices).max() > 0.085


def test_an_impossible_pose_index_is_refused(box):
    with pytest.raises(InputError, match="6 stable poses"):
        support_for(box, SupportSettings(pose_index=6))
    with pytest.raises(InputError, match="pose index"):
        SupportSettings(pose_index=-1)


def test_grasps_planned_on_the_table_keep_the_hand_off_it(box, flat, table_records, free_records):
    valid = [r for r in table_records if r["valid"]]
    assert len(valid) >= N_GRASPS // 2
    for record in table_records:
        validate(record)
        assert record["support"]["pose_index"] == 0
        assert np.all(flat.height(np.array(record["positions"])) >= MIN_CONTACT_HEIGHT - 1e-9)
    for record in valid:
        assert hand_table_distance(box, record, flat) >= DEFAULT_CLEARANCE
    for record in table_records:
        if not record["valid"]:
            assert record["reason"] in PLANNING_REASONS
    # in free space (the paper's setting) some grasps reach through where the table would be
    assert all(r["support"] is None for r in free_records)
    assert any(hand_table_distance(box, r, flat) < 0 for r in free_records if r["valid"])


def test_execution_on_the_table_refuses_a_hand_under_it(box, flat, free_records):
    through = [r for r in free_records if r["valid"] and hand_table_distance(box, r, flat) < 0]
    outcome = execute_grasp(through[0], box, support=flat)
    assert not outcome.success and outcome.reason == FailureReason.TABLE_COLLISION and outcome.table_links
    record = outcome.to_record()
    validate(record)
    assert record["support"]["pose_index"] == 0
    # without the table the same grasp is judged as before
    free = execute_grasp(through[0], box)
    assert free.reason != FailureReason.TABLE_COLLISION and free.support is None


@pytest.fixture(scope="module")
def executed(box, flat, table_records):
    """The first table grasp that executes analytically."""
    for record in table_records:
        if record["valid"]:
            outcome = execute_grasp(record, box, support=flat)
            if outcome.success:
                return outcome
    pytest.fail("no table grasp executed analytically")


def test_a_firm_grasp_lifts_the_box_off_the_table(box, flat, executed):
    result = lift_check(box, executed.joints, executed.pose, flat)
    assert result.test == "lift" and result.directions == ("lift", "hold")
    assert result.stable and result.reason is None, result.to_record()
    assert result.settle_displacement_m < 5e-3     # it rested on the table, it did not fall onto it
    assert result.max_displacement_m < 0.01
    assert result.load_n == pytest.approx(result.mass_kg * 9.81)


def test_weak_fingers_drop_the_box(box, flat, executed):
    weak = LiftSettings(finger_torque=0.002)
    result = lift_check(box, executed.joints, executed.pose, flat, weak)
    assert not result.stable and result.reason in ("dropped", "unstable_start")


def test_a_hand_far_away_lifts_nothing(box, flat, executed):
    far = executed.pose.copy()
    far[:3, 3] += flat.normal * 0.3
    result = lift_check(box, executed.joints, far, flat)
    assert not result.stable and result.reason == "dropped"


def test_the_shake_is_a_further_phase(box, flat, executed):
    result = lift_check(box, executed.joints, executed.pose, flat, LiftSettings(shake=True, shake_s=0.5))
    assert result.directions == ("lift", "hold", "shake x", "shake y")
    assert result.steps > lift_check(box, executed.joints, executed.pose, flat).steps


def test_execute_with_physics_on_the_table_runs_the_lift_test(box, flat, executed, table_records):
    record = next(r for r in table_records if r["valid"] and np.allclose(r["pose"], executed.pose))
    outcome = execute_grasp(record, box, support=flat, physics=True)
    assert outcome.physics is not None and outcome.physics.test == "lift"
    validate(outcome.to_record())
    pulled = execute_grasp(record, box, physics=True)
    assert pulled.physics.test == "pull" and len(pulled.physics.directions) == 6


def test_lift_settings_are_checked():
    with pytest.raises(InputError, match="lift_m"):
        LiftSettings(lift_m=0.0)
    with pytest.raises(InputError, match="hold_s"):
        LiftSettings(hold_s=-1.0)
