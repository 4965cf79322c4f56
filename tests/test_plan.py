"""Planning grasps end to end on built-in objects: records, realisation, re-planning, seeds."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from gmctl.errors import InputError
from gmctl.grasp.code import contact_radius, grasp_code
from gmctl.grasp.quality import ferrari_canny
from gmctl.hand.model import LOWER, UPPER
from gmctl.objects import load_object
from gmctl.planner.plan import GraspPlanner, PlannerSettings, plan_grasps
from gmctl.planner.realise import PLANNER_REALISATION
from gmctl.rotations import quaternion_xyzw
from gmctl.schemas import validate
from gmctl.tolerances import REALISED_TOL, SURFACE_TOL

#: Fields that depend on the clock, not on the seed.
TIMED = ("time_s", "timings")


@pytest.fixture(scope="module")
def kdtree(samples):
    from gmctl.hand.collision import sample_free
    from gmctl.heuristic.scaling import standardised
    from gmctl.heuristic.training import train_kdtree

    # standardised on configurations it does not store, as generation 0's uniform hold-out
    return standardised(train_kdtree(samples), sample_free(1000, seed=6))


@pytest.fixture(scope="module")
def objects():
    return {name: load_object(name) for name in ("rivella", "box")}


@pytest.fixture(scope="module")
def planned(objects, forest, hierarchy_store):
    """Three grasps per object with the forest (shared by the checks below), their hierarchies
    through the session's cache."""
    return {name: list(plan_grasps(obj, forest, "forest", 3, seed=4, generation=0, cache=hierarchy_store))
            for name, obj in objects.items()}


def untimed(record):
    return {k: v for k, v in record.items() if k not in TIMED}


def check_grasp(record, obj):
    """What must hold for every valid planned grasp."""
    validate(record)
    positions, normals = np.array(record["positions"]), np.array(record["normals"])
    # contacts on the surface, outward unit normals
    assert np.abs(obj.mesh.nearest.signed_distance(positions)).max() <= SURFACE_TOL
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    outward = np.sum((positions - obj.center_mass) * normals, axis=1)
    assert np.all(outward > 0) or not obj.mesh.is_convex
    # joints within limits, H a proper rotation, position and quaternion agree with H
    joints = np.array(record["joints"])
    assert joints.shape == (7,) and np.all(joints >= LOWER - 1e-12) and np.all(joints <= UPPER + 1e-12)
    pose = np.array(record["pose"])
    rotation = pose[:3, :3]
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_array_equal(pose[3], [0, 0, 0, 1])
    np.testing.assert_allclose(record["position"], pose[:3, 3])
    np.testing.assert_allclose(record["quaternion"], quaternion_xyzw(rotation), atol=1e-12)
    # fingertips on the contacts after post-optimisation
    from gmctl.hand.kinematics import forward_kinematics

    tips, _ = forward_kinematics(joints[None])
    placed = tips[0] @ rotation.T + pose[:3, 3]
    error = np.mean(np.linalg.norm(placed - positions, axis=1))
    assert error == pytest.approx(record["error_after_m"], abs=1e-9)
    assert record["error_after_m"] <= REALISED_TOL
    # Q1 exact, code and r of these contacts
    q = ferrari_canny(positions, normals, obj.center_mass, obj.torque_scale)
    assert record["quality"] == pytest.approx(q, abs=1e-12)
    np.testing.assert_allclose(record["code"], grasp_code(positions, normals), atol=1e-12)
    assert record["r"] == pytest.approx(float(contact_radius(positions, obj.center_mass)))
    assert record["reason"] is None


@pytest.mark.parametrize("name", ["rivella", "box"])
def test_planned_grasps_are_sound(planned, objects, name):
    records = planned[name]
    assert [r["index"] for r in records] == [0, 1, 2]
    valid = [r for r in records if r["valid"]]
    assert valid, [r["reason"] for r in records]
    for record in valid:
        check_grasp(record, objects[name])
        assert record["quality"] > 0
    for record in records:
        validate(record)
        assert 1 <= record["attempts"] <= 10
        assert record["object"] == {"name": name, "mesh_hash": objects[name].mesh_hash, "source": "builtin",
                                    "scale": 1.0}
        assert record["heuristic"] == "forest" and record["generation"] == 0 and record["seed"] == 4


def test_same_seed_same_grasps_and_grasp_k_whatever_n(planned, objects, forest):
    again = list(plan_grasps(objects["box"], forest, "forest", 2, seed=4, generation=0))
    assert len(again) == 2
    for first, second in zip(planned["box"][:2], again, strict=True):   # grasp k whatever n
        assert untimed(first) == untimed(second)
    other = list(plan_grasps(objects["box"], forest, "forest", 3, seed=5, generation=0))
    assert [r["positions"] for r in other] != [r["positions"] for r in planned["box"]]


def test_kdtree_grasps_are_sound(objects, kdtree):
    records = list(plan_grasps(objects["box"], kdtree, "kdtree", 2, seed=1))
    assert any(r["valid"] for r in records)
    for record in records:
        if record["valid"]:
            check_grasp(record, objects["box"])
        # reachability is the standardised reach; the kd-tree's own (minus a distance) is <= 0
        raw = record["reachability"] * kdtree.scale.spread + kdtree.scale.center
        assert record["heuristic"] == "kdtree" and raw <= 1e-12


def test_invalid_realisations_are_replanned(objects, forest):
    calls = []

    def never_valid(positions, normals, theta0, obj, rng=None):
        calls.append(np.array(positions))
        return SimpleNamespace(joints=np.clip(theta0, LOWER, UPPER), pose=np.eye(4), error_before_m=0.01,
                               error_after_m=0.01 + 0.001 * len(calls), valid=False, reason="self_collision")

    record = next(plan_grasps(objects["box"], forest, "forest", 1, seed=0, attempts=3, realise=never_valid))
    validate(record)
    assert len(calls) == 3 and record["attempts"] == 3
    assert record["valid"] is False and record["reason"] == "self_collision"
    assert record["error_after_m"] == pytest.approx(0.011)  # the closest attempt is reported
    assert record["positions"] == calls[0].tolist()
    # each attempt searched from a new random start
    assert len({c.tobytes() for c in calls}) > 1


def test_valid_first_attempt_stops_replanning(objects, forest):
    calls = []

    def always_valid(positions, normals, theta0, obj, rng=None):
        calls.append(1)
        return SimpleNamespace(joints=np.clip(theta0, LOWER, UPPER), pose=np.eye(4), error_before_m=0.0,
                               error_after_m=0.0, valid=True, reason=None)

    records = list(plan_grasps(objects["box"], forest, "forest", 2, seed=0, attempts=5, realise=always_valid))
    assert len(calls) == 2 and all(r["attempts"] == 1 for r in records)


def test_hierarchy_is_cached_in_the_store(tmp_path, objects, forest):
    from gmctl.planner.hfts import HftsParams, load_or_build_hierarchy
    from gmctl.store import Store

    store = Store(tmp_path / "store")
    first = next(plan_grasps(objects["box"], forest, "forest", 1, seed=2, cache=store))
    _, hit = load_or_build_hierarchy(objects["box"], HftsParams(), store)
    assert hit
    second = next(plan_grasps(objects["box"], forest, "forest", 1, seed=2, cache=store))
    assert untimed(first) == untimed(second)
    # the top level's quality table is kept beside it, read back bit for bit (the same grasp above)
    kept = [path.name for path in (tmp_path / "store" / "cache").iterdir() if path.name.startswith("q1table-")]
    assert len(kept) == 1
    without = next(plan_grasps(objects["box"], forest, "forest", 1, seed=2))
    assert untimed(without) == untimed(second)


def test_quality_matches_gmctl_quality(cli, planned, tmp_path):
    record = planned["box"][0]
    contacts = {"positions": record["positions"], "normals": record["normals"], "object": "box"}
    path = tmp_path / "contacts.json"
    path.write_text(json.dumps(contacts))
    result = cli(["quality", str(path)])
    assert result.exit_code == 0, result.stderr
    assert result.json()["q1"] == pytest.approx(record["quality"], abs=1e-12)


def test_bad_arguments(objects, forest):
    with pytest.raises(InputError, match="attempts"):
        next(plan_grasps(objects["box"], forest, "forest", 1, seed=0, attempts=0))
    with pytest.raises(InputError, match="seed"):
        next(plan_grasps(objects["box"], forest, "forest", 1, seed=-1))
    with pytest.raises(InputError, match="heuristic"):
        plan_grasps(objects["box"], forest, "svm", 1, seed=0)
    with pytest.raises(InputError, match="alpha"):
        plan_grasps(objects["box"], forest, "forest", 1, seed=0, alpha=float("inf"))
    assert list(plan_grasps(objects["box"], forest, "forest", 0, seed=0)) == []


def test_a_planner_object_plans_what_plan_grasps_plans_in_its_own_scene(planned, objects, forest):
    settings = PlannerSettings()
    assert settings.realisation == PLANNER_REALISATION and settings.attempts == 10 and settings.iterations == 40
    with GraspPlanner(objects["box"], forest, "forest", settings, generation=0) as planner:
        records = list(planner.plan(3, seed=4))
        # the planner judged the grasps in a pybullet scene and checker of its own, not the process's
        scene, checker = planner.scene, planner.checker
        assert scene.client is not None and scene in planner._owned and checker in planner._owned
        assert list(planner.plan(1, seed=4))[0]["positions"] == records[0]["positions"]   # its caches kept
    assert [untimed(r) for r in records] == [untimed(r) for r in planned["box"]]
    assert planner._owned == []   # closed on leaving the with block


def test_planner_settings_refuse_bad_values(objects, forest):
    for bad in ({"attempts": 0}, {"iterations": -1}, {"attempts": 2.5}, {"alpha": float("nan")}):
        with pytest.raises(InputError, match=next(iter(bad))):
            PlannerSettings(**bad)
    planner = GraspPlanner(objects["box"], forest, "forest")
    with pytest.raises(InputError, match="n must be"):
        planner.plan(-1, seed=0)
    with pytest.raises(InputError, match="heuristic"):
        GraspPlanner(objects["box"], forest, "svm")


@pytest.mark.parametrize("name", ["rivella", "box"])
def test_remembered_realisations_give_the_same_grasps(objects, forest, name):
    """Repeated contacts are answered from the planner's memory: the records stay the same."""
    records = {}
    hits = {}
    for remember in (True, False):
        with GraspPlanner(objects[name], forest, "forest", generation=0) as planner:
            planner.remember_realisations = remember
            records[remember] = [untimed(r) for r in planner.plan(10, seed=0)]
            hits[remember] = planner.realisation_hits
    assert hits[True] > 0 and hits[False] == 0   # repeats happened, and were answered from memory
    assert records[True] == records[False]


def test_contacts_without_force_closure_are_replanned_unrealised(objects, synthetic_rstar):
    """R*'s search has no Q1: the planner computes it before the realisation and re-plans at once
    where it is 0; every record's Q1 is exact."""
    from gmctl.planner.realise import realise_grasp

    box = objects["box"]
    realised = []

    def realise(positions, normals, theta0, obj, rng=None):
        realised.append(ferrari_canny(positions, normals, box.center_mass, box.torque_scale))
        return realise_grasp(positions, normals, theta0, obj, rng=rng, settings=PLANNER_REALISATION)

    with GraspPlanner(box, synthetic_rstar, "rstar", PlannerSettings(attempts=4), generation=0,
                      realise=realise) as planner:
        records = list(planner.plan(6, seed=1))
        unclosed = [q for q in planner._qualities.values() if q == 0.0]
    attempts = sum(r["attempts"] for r in records)
    assert unclosed and len(realised) < attempts   # some attempts could not close force ...
    # ... and were not realised, but for the record of a grasp none of whose attempts could
    assert sum(q == 0.0 for q in realised) == sum(r["quality"] == 0.0 for r in records)
    assert sum(q > 0.0 for q in realised) >= len(records) - sum(r["quality"] == 0.0 for r in records)
    for record in records:
        q = ferrari_canny(np.array(record["positions"]), np.array(record["normals"]), box.center_mass,
                          box.torque_scale)
        assert record["quality"] == pytest.approx(q, abs=1e-12)
        assert record["valid"] == (record["reason"] is None)
        if record["valid"]:
            assert record["quality"] > 0


def test_when_no_attempt_closes_force_the_first_is_realised_for_the_record(objects, synthetic_rstar):
    box = objects["box"]
    realised = []

    def realise(positions, normals, theta0, obj, rng=None):
        realised.append(np.array(positions))
        return SimpleNamespace(joints=np.clip(theta0, LOWER, UPPER), pose=np.eye(4), error_before_m=0.01,
                               error_after_m=0.001, valid=True, reason=None)

    with GraspPlanner(box, synthetic_rstar, "rstar", PlannerSettings(attempts=3), generation=0,
                      realise=realise) as planner:
        searched = []

        def no_closure(found):
            searched.append(found.positions.copy())
            return 0.0

        planner._quality = no_closure
        record = planner.plan_one(seed=0, index=0)
    assert record is not None and record["attempts"] == 3 and len(searched) == 3
    assert len(realised) == 1 and np.array_equal(realised[0], searched[0])   # the first attempt, once
    assert record["valid"] is False and record["reason"] == "no_force_closure" and record["quality"] == 0.0
    assert record["positions"] == searched[0].tolist()
