"""The dynamic check of executed grasps (gmctl.sim.physics, gmctl execute --physics)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from helpers import assert_clean_error
from test_execute import ball_grasp_record

from gmctl.errors import InputError
from gmctl.objects import load_object
from gmctl.schemas import validate
from gmctl.sim.decompose import SHAPE_HULL, ConvexParts
from gmctl.sim.execute import REASONS, execute_grasp, experience_arrays
from gmctl.sim.physics import (
    CONVEXITY_MIN,
    DEFAULT_MAX_DISPLACEMENT,
    DEFAULT_MIN_MASS,
    DIRECTION_NAMES,
    PhysicsResult,
    mass_properties,
    physics_check,
)
from gmctl.sim.settings import PhysicsSettings
from gmctl.store import Store

#: A grasp that holds moves the ball far less than the threshold (it barely moves at all).
FIRM = 2e-3


@pytest.fixture(scope="module")
def ball():
    return load_object("ball")


@pytest.fixture(scope="module")
def good(ball):
    return ball_grasp_record(ball)


@pytest.fixture(scope="module")
def reached(ball, good):
    """The analytically successful execution of the symmetric three-finger ball grasp."""
    outcome = execute_grasp(good, ball)
    assert outcome.success
    return outcome


@pytest.fixture(scope="module")
def firm(ball, reached):
    return physics_check(ball, reached.joints, reached.pose)


def opened(joints, columns, by):
    out = np.array(joints, dtype=float)
    out[columns] -= by
    return out


def test_a_firm_three_finger_grasp_of_the_ball_is_stable(ball, firm):
    assert isinstance(firm, PhysicsResult)
    assert firm.stable and firm.reason is None
    assert firm.directions == DIRECTION_NAMES
    assert firm.displacements_m.shape == (6,) and firm.rotations_rad.shape == (6,)
    assert firm.max_displacement_m < FIRM and firm.max_rotation_rad < 0.05
    assert firm.max_displacement_m == firm.displacements_m.max()
    assert firm.contact.all()
    # the squeeze seats the ball by a fraction of a millimetre, no more
    assert firm.settle_displacement_m < FIRM
    # 500 kg/m^3 x the ball's volume (89 g, above the 50 g floor); its weight pulls it
    assert firm.mass_kg == pytest.approx(500.0 * ball.mesh.volume)
    assert firm.load_n == pytest.approx(firm.mass_kg * 9.81)
    assert firm.convexity == pytest.approx(1.0) and not firm.hull_approximation
    # 0.25 s squeeze, then each direction ends once the ball has been held at rest (after 0.2 s)
    assert 60 + 6 * 48 <= firm.steps < 60 + 6 * 120


def test_fingertips_opened_away_drop_the_object(ball, reached):
    result = physics_check(ball, opened(reached.joints, [1, 2, 3, 4, 5, 6], 0.4), reached.pose)
    assert not result.stable and result.reason == "dropped"
    minus_z = result.directions.index("-z")
    assert result.displacements_m[minus_z] > DEFAULT_MAX_DISPLACEMENT
    assert not result.contact.any()
    # nothing touched it during the squeeze
    assert result.settle_displacement_m < 1e-9


def test_a_single_finger_does_not_hold(ball, reached):
    single = opened(reached.joints, [3, 4, 5, 6], 0.6)    # thumb and finger2 opened away
    pushed = physics_check(ball, single, reached.pose)
    assert not pushed.stable and pushed.reason == "unstable_start"  # the squeeze pushes it away
    assert pushed.settle_displacement_m > DEFAULT_MAX_DISPLACEMENT and pushed.directions == ()
    resting = physics_check(ball, single, reached.pose, squeeze=0.0)  # touching, not pushing
    assert not resting.stable and resting.reason == "dropped"


def test_weak_fingers_or_a_heavy_pull_drop_the_ball(ball, reached):
    weak = physics_check(ball, reached.joints, reached.pose, finger_torque=0.05)
    assert weak.reason == "dropped"
    pulled = physics_check(ball, reached.joints, reached.pose, load_factor=200.0)
    assert pulled.reason == "dropped" and pulled.load_n == pytest.approx(200 * pulled.mass_kg * 9.81)


def test_settings_object_and_keyword_changes_are_the_same_check(ball, good, reached):
    by_settings = physics_check(ball, reached.joints, reached.pose, PhysicsSettings(load_factor=200.0, directions=2))
    by_keywords = physics_check(ball, reached.joints, reached.pose, load_factor=200.0, directions=2)
    assert by_settings.to_record() == by_keywords.to_record() and by_settings.reason == "dropped"
    executed = execute_grasp(good, ball, physics=True,
                             physics_settings=PhysicsSettings(load_factor=200.0, directions=2))
    assert executed.reason == "physics_drop" and executed.physics.to_record() == by_settings.to_record()


def test_physics_settings_name_what_is_wrong():
    with pytest.raises(InputError, match="unknown physics option.*lod_factor.*load_factor"):
        PhysicsSettings().with_(lod_factor=2.0)
    with pytest.raises(InputError, match="max_rotation"):
        PhysicsSettings(max_rotation=0.0).validated()
    assert PhysicsSettings(duration_s=1).validated().duration_s == 1.0


def test_same_input_same_displacements(ball, reached, firm):
    again = physics_check(ball, reached.joints, reached.pose)
    np.testing.assert_array_equal(again.displacements_m, firm.displacements_m)
    np.testing.assert_array_equal(again.rotations_rad, firm.rotations_rad)
    assert again.to_record() == firm.to_record()


def test_directions_can_be_given(ball, reached):
    result = physics_check(ball, reached.joints, reached.pose, directions=[[0.0, 0.0, -2.0]], duration_s=0.2)
    assert result.stable and len(result.directions) == 1 and result.steps == 60 + 48
    first_two = physics_check(ball, reached.joints, reached.pose, directions=2, duration_s=0.1)
    assert first_two.directions == ("+x", "-x")


def test_mass_properties_of_an_offset_rotated_box():
    from scipy.spatial.transform import Rotation

    box = trimesh.creation.box(extents=[0.04, 0.08, 0.12])
    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_euler("xyz", [0.3, 0.5, -0.2]).as_matrix()
    transform[:3, 3] = [0.1, 0.05, -0.03]
    box.apply_transform(transform)
    mass, center, moments, axes = mass_properties(box, density=500.0)
    assert mass == pytest.approx(500.0 * 0.04 * 0.08 * 0.12)
    np.testing.assert_allclose(center, [0.1, 0.05, -0.03], atol=1e-12)
    expected = mass / 12 * np.array([0.08**2 + 0.12**2, 0.04**2 + 0.12**2, 0.04**2 + 0.08**2])
    np.testing.assert_allclose(np.sort(moments), np.sort(expected), rtol=1e-9)
    assert np.linalg.det(axes) == pytest.approx(1.0)
    # light objects are raised to the floor mass, inertia scaled alike
    tiny = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    light, _, light_moments, _ = mass_properties(tiny, density=500.0)
    assert light == DEFAULT_MIN_MASS
    np.testing.assert_allclose(light_moments, DEFAULT_MIN_MASS / 12 * 2 * 0.02**2, rtol=1e-9)


def test_a_clearly_non_convex_object_says_when_the_hull_stood_in(reached):
    # 12 sections (96 faces): CoACD decomposes it in 1.6 s instead of 2.9 s for the default 32
    ring = trimesh.creation.annulus(r_min=0.03, r_max=0.04, height=0.02, sections=12)
    assert ring.volume / ring.convex_hull.volume < CONVEXITY_MIN
    far = reached.pose.copy()
    far[:3, 3] += [0.0, 0.0, -1.0]
    convexity = ring.volume / ring.convex_hull.volume
    hull = ConvexParts([np.asarray(ring.convex_hull.vertices)], SHAPE_HULL, "hull", convexity, 1.0)
    result = physics_check(ring, reached.joints, far, directions=1, duration_s=0.1, parts=hull)
    assert result.hull_approximation and result.convexity == pytest.approx(ring.volume / ring.convex_hull.volume)
    assert result.shape == "convex_hull" and result.parts == 1
    assert result.reason == "dropped"      # no hand anywhere near
    # by default the ring is simulated as its convex parts, and says so
    result = physics_check(ring, reached.joints, far, directions=1, duration_s=0.1)
    assert not result.hull_approximation and result.shape == "decomposition" and result.parts > 1


@pytest.mark.parametrize("kwargs, words", [
    ({"directions": 0}, "directions"),
    ({"directions": [[0.0, 0.0, 0.0]]}, "zero"),
    ({"duration_s": 0.0}, "duration_s"),
    ({"load_factor": -1.0}, "load_factor"),
    ({"finger_torque": float("nan")}, "finger_torque"),
])
def test_bad_parameters_are_refused(ball, reached, kwargs, words):
    with pytest.raises(InputError, match=words):
        physics_check(ball, reached.joints, reached.pose, **kwargs)


def test_bad_joints_are_refused(ball, reached):
    with pytest.raises(InputError, match="finger1_proximal"):
        physics_check(ball, [0.0, 3.0, 0, 0, 0, 0, 0], reached.pose)


# ------------------------------------------------------------------ execute_grasp
def test_physics_drop_is_the_last_reason():
    assert REASONS[-1] == "physics_drop"
    assert REASONS[:-1] == ("invalid_plan", "cannot_open", "table_collision", "link_collision", "no_contact",
                            "self_collision", "no_force_closure", "low_quality")


def test_execute_with_physics_keeps_a_firm_grasp(ball, good, firm):
    outcome = execute_grasp(good, ball, physics=True)
    assert outcome.success and outcome.physics is not None and outcome.physics.stable
    record = outcome.to_record(line=1)
    validate(record)
    assert record["physics"] == firm.to_record()
    assert set(record["physics"]["directions"]) == set(DIRECTION_NAMES)


def test_execute_without_physics_carries_null(ball, good):
    record = execute_grasp(good, ball).to_record(line=1)
    assert record["physics"] is None
    validate(record)


def test_a_grasp_physics_drops_fails_and_is_no_experience(ball, good):
    dropped = execute_grasp(good, ball, physics=True, physics_options={"load_factor": 200.0})
    assert not dropped.success and dropped.reason == "physics_drop"
    assert dropped.force_closure and dropped.physics.reason == "dropped"
    validate(dropped.to_record(line=1))
    assert experience_arrays([dropped])["joints"].shape == (0, 7)


def test_physics_is_not_run_after_an_analytic_failure(ball, good):
    pose = np.array(good["pose"])
    pose[:3, 3] += [0.0, 0.0, 0.5]
    outcome = execute_grasp({**good, "pose": pose.tolist()}, ball, physics=True)
    assert outcome.reason == "no_contact" and outcome.physics is None


def test_unknown_physics_option_is_refused(ball, good):
    with pytest.raises(InputError, match="load"):
        execute_grasp(good, ball, physics=True, physics_options={"lod_factor": 2.0})


# ------------------------------------------------------------------ the CLI
def test_cli_physics_records_only_what_physics_keeps(cli, tmp_path, good):
    lines = json.dumps(good) + "\n"
    store = tmp_path / "store"
    kept = cli(["execute", "--store", store, "--physics"], input=lines)
    assert kept.exit_code == 0, kept.stderr
    outcome = kept.ndjson()[0]
    validate(outcome)
    assert outcome["success"] and outcome["physics"]["stable"]
    assert "1/1 grasps succeeded (0 dropped in physics); recorded batch" in kept.stderr
    assert len(Store(store).load_experiences()) == 1

    other = tmp_path / "other"
    dropped = cli(["execute", "--store", other, "--physics", "--physics-load", "200"], input=lines)
    assert dropped.exit_code == 0, dropped.stderr
    outcome = dropped.ndjson()[0]
    validate(outcome)
    assert outcome["reason"] == "physics_drop" and outcome["physics"]["reason"] == "dropped"
    assert "0/1 grasps succeeded (1 dropped in physics); nothing recorded" in dropped.stderr
    assert Store(other).experience_batches() == []


def test_cli_without_physics_prints_null(cli, good):
    result = cli(["execute", "--no-record"], input=json.dumps(good) + "\n")
    assert result.exit_code == 0 and result.ndjson()[0]["physics"] is None


def test_cli_bad_physics_load(cli, good):
    result = cli(["execute", "--no-record", "--physics", "--physics-load", "-1"], input=json.dumps(good) + "\n")
    assert_clean_error(result, 2, "--physics-load")


def test_cli_help_shows_physics_example(cli):
    result = cli(["execute", "--help"])
    assert "--physics" in result.stdout and "physics_drop" in result.stdout
