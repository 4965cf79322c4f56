"""Planning on a part of an object: ``gmctl plan --region`` / ``--near --radius`` (gmctl.planner.region)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import assert_clean_error, copy_small_store, run_cli

from gmctl.errors import EXIT_FAILURE, EXIT_USAGE, InputError, UsageError
from gmctl.objects import load_object
from gmctl.planner.hfts import (
    HftsParams,
    build_hierarchy,
    hierarchy_key,
    load_or_build_hierarchy,
    object_surface_points,
    smooth_mask,
)
from gmctl.planner.plan import plan_grasps
from gmctl.planner.region import (
    ContactRegion,
    RegionSearchSpace,
    region_points,
    region_search_space,
    restrict_hierarchy,
)
from gmctl.schemas import validate

#: The jug's handle: the tube on the -x side, out of the body (radius 5 cm), between its roots.
HANDLE = "-0.095,-0.015,-0.06,-0.053,0.015,0.06"
HANDLE_REGION = ContactRegion.from_text(box=HANDLE)
#: The upper third of the box (0.05 x 0.09 x 0.14, centred).
BOX_TOP = ContactRegion(low=(-1.0, -1.0, 0.025), high=(1.0, 1.0, 1.0))


@pytest.fixture(scope="module")
def jug():
    return load_object("jug")


@pytest.fixture(scope="module")
def store(small_store_template, tmp_path_factory):
    return copy_small_store(small_store_template, tmp_path_factory.mktemp("region") / "store")


# ------------------------------------------------------------------ the region itself
def test_a_box_and_a_ball_contain_what_lies_in_them():
    points = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.0, 0.101]])
    box = ContactRegion(low=(-0.1, -0.1, -0.1), high=(0.1, 0.1, 0.1))
    ball = ContactRegion(center=(0.05, 0.0, 0.0), radius=0.06)
    both = ContactRegion(low=(-0.1, -0.1, -0.1), high=(0.1, 0.1, 0.1), center=(0.05, 0.0, 0.0), radius=0.06)
    assert box.contains(points).tolist() == [True, True, False, False]
    assert ball.contains(points).tolist() == [True, True, False, False]
    assert ContactRegion(center=(0.2, 0.0, 0.0), radius=0.01).contains(points).tolist() == [False, False, True, False]
    assert both.contains(np.array([[0.105, 0.0, 0.0], [0.0, 0.0, 0.0]])).tolist() == [False, True]


@pytest.mark.parametrize("kwargs, words", [
    ({"box": "1,2,3"}, ["6 comma-separated numbers", "x0,y0,z0,x1,y1,z1"]),
    ({"box": "0,0,0,1,a,1"}, ["'a' is not a number"]),
    ({"box": "0,0,0,1,nan,1"}, ["not a finite number"]),
    ({"box": "0,0,0,-1,1,1"}, ["x0 = 0 must be below x1 = -1"]),
    ({"near": "0,0"}, ["3 comma-separated numbers"]),
    ({"near": "0,0,0"}, ["radius"]),
    ({"near": "0,0,0", "radius": -0.1}, ["radius must be > 0"]),
    ({}, ["a box or a ball"]),
    ({"box": "0,0,0,1,1,1", "fingers": "pinky"}, ["fingers must be one of", "any"]),
])
def test_malformed_regions_are_refused(kwargs, words):
    with pytest.raises(InputError) as caught:
        ContactRegion.from_text(**kwargs)
    for word in words:
        assert word in str(caught.value)


def test_the_record_carries_the_region():
    region = ContactRegion.from_text(box="0,0,0,1,1,1", near="0.5,0.5,0.5", radius=0.2)
    assert region.to_record() == {"box": [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], "center": [0.5, 0.5, 0.5], "radius": 0.2,
                                  "fingers": "all"}
    assert ContactRegion.from_text(near="0,0,0", radius=1.0).to_record()["box"] is None


# ------------------------------------------------------------------ the hierarchy of a region
def test_a_region_off_the_object_is_a_usage_error(jug):
    with pytest.raises(UsageError, match="holds 0 of the") as caught:
        region_points(jug, ContactRegion(low=(1.0, 1.0, 1.0), high=(2.0, 2.0, 2.0)))
    assert caught.value.exit_code == EXIT_USAGE


def test_the_handle_survives_the_smoothness_filter_only_at_the_regions_scale(jug):
    """The cause of there being no handle grasps: at 12 mm the whole 12 mm thick handle is 'unsmooth'."""
    params = HftsParams()
    positions, normals, _ = object_surface_points(jug, params)
    on_handle = HANDLE_REGION.contains(positions)
    assert on_handle.sum() > 400
    whole = smooth_mask(positions, normals, params.smooth_radius, params.smooth_max_variance, params.min_points)
    assert (whole & on_handle).sum() < 0.05 * on_handle.sum()
    restricted, keep, key = restrict_hierarchy(jug, HANDLE_REGION, params)
    assert 0.004 < restricted.smooth_radius < 0.006   # 1/4 of the handle's 19.5 mm width, 5 mm floor
    smooth = smooth_mask(positions, normals, restricted.smooth_radius, params.smooth_max_variance, params.min_points)
    assert (smooth & on_handle).sum() > 0.8 * on_handle.sum()
    # the region and the adapted radius are in the cache key
    assert hierarchy_key(jug.mesh_hash + key, restricted) != hierarchy_key(jug.mesh_hash, params)
    other, _, other_key = restrict_hierarchy(jug, ContactRegion.from_text(box="-0.095,-0.015,0,-0.053,0.015,0.06"))
    assert other_key != key
    anywhere = ContactRegion(low=HANDLE_REGION.low, high=HANDLE_REGION.high, fingers="any")
    assert restrict_hierarchy(jug, anywhere, params)[2] != key
    tree = build_hierarchy(jug, restricted, keep)
    assert tree.meta["points_used"] > 300
    assert HANDLE_REGION.contains(tree.position).all()


def test_every_contact_of_a_region_plan_lies_in_the_region(forest):
    box = load_object("box")
    records = list(plan_grasps(box, forest, "forest", 3, seed=1, iterations=10, attempts=1, distinct=True,
                               region=BOX_TOP))
    assert records
    for record in records:
        validate(record)
        assert BOX_TOP.contains(np.array(record["positions"])).all(), record["positions"]
        assert record["region"] == BOX_TOP.to_record()
    # without the region the same seed puts contacts below it
    free = list(plan_grasps(box, forest, "forest", 3, seed=1, iterations=10, attempts=1, distinct=True))
    assert not all(BOX_TOP.contains(np.array(r["positions"])).all() for r in free)
    assert all(r["region"] is None for r in free)


@pytest.mark.parametrize("fingers", ["any", "thumb"])
def test_any_or_one_fingers_contact_lies_in_the_region(forest, fingers):
    box = load_object("box")
    region = ContactRegion(low=BOX_TOP.low, high=BOX_TOP.high, fingers=fingers)
    records = list(plan_grasps(box, forest, "forest", 3, seed=1, iterations=10, attempts=1, distinct=True,
                               region=region))
    assert records
    inside = np.array([region.contains(np.array(r["positions"])) for r in records])
    assert (inside[:, 1] if fingers == "thumb" else inside.any(axis=1)).all(), inside
    # the other contacts are not held to the region: on the box's top third alone, three contacts
    # could not come this far apart (14 cm tall box)
    assert not inside.all(), inside
    for record in records:
        validate(record)
        assert record["region"]["fingers"] == fingers
        assert record["reason"] != "outside_region"


def test_the_search_of_a_region_never_leaves_it_for_a_better_gamma(forest):
    """The tables of a RegionSearchSpace mark the triples without a region node invalid."""
    box = load_object("box")
    region = ContactRegion(low=BOX_TOP.low, high=BOX_TOP.high, fingers="any")
    params, keep, key = restrict_hierarchy(box, region)
    # the planner's tree of this region (test_any_or_one_fingers_contact_lies_in_the_region[any]
    # built it in this process)
    tree, _ = load_or_build_hierarchy(box, params, keep=keep, keep_key=key)
    space = region_search_space(tree, box, forest, "forest", region)
    assert isinstance(space, RegionSearchSpace)
    top = space.start_nodes
    table = space.table((top, top, top))
    reaching = space.reaches[table.nodes]
    assert not (table.valid & ~reaching.any(axis=1)).any()
    assert (table.valid & reaching.any(axis=1)).sum() > 0
    outside = int(np.flatnonzero(~reaching.any(axis=1) & (table.nodes[:, 0] != table.nodes[:, 1])
                                 & (table.nodes[:, 1] != table.nodes[:, 2])
                                 & (table.nodes[:, 0] != table.nodes[:, 2]))[0])
    assert space.exact_gamma(table, outside)[0] == -np.inf
    # the whole surface is in the tree (the region only decides which triples count)
    assert tree.meta["points_used"] > 2 * build_hierarchy(box, params, lambda p: region.contains(p)).meta["points_used"]


# ------------------------------------------------------------------ the command line
@pytest.mark.parametrize("args, words", [
    (["--region", "1,2,3"], ["--region", "6 comma-separated numbers"]),
    (["--region", "0,0,0,-1,1,1"], ["--region", "must be below"]),
    (["--near", "0,0,0"], ["--near", "--radius"]),
    (["--radius", "0.01"], ["--near", "--radius"]),
    (["--near", "0,x,0", "--radius", "0.01"], ["--near", "'x' is not a number"]),
    (["--near", "0,0,0", "--radius", "0"], ["--radius", "must be > 0"]),
    (["--region", "1,1,1,2,2,2"], ["region", "holds 0 of the", "box"]),
    (["--near", "0,0,0", "--radius", "0.01"], ["region", "holds 0 of the", "box"]),   # inside the solid box
    (["--region-fingers", "any"], ["--region-fingers needs --region"]),
    (["--region", "-1,-1,0,1,1,1", "--region-fingers", "pinky"], ["--region-fingers", "pinky"]),
])
def test_bad_regions_are_refused_cleanly(store, args, words):
    result = run_cli(["plan", "--object", "box", "--store", store, *args])
    assert_clean_error(result, EXIT_USAGE, *words)
    assert result.stdout == ""


def test_a_region_that_misses_one_of_several_objects_fails_before_planning(store):
    result = run_cli(["plan", "--object", "box", "--object", "pen", "--store", store, "--region",
                      "0.01,-1,-1,1,1,1"])   # the box reaches x = 0.025, the pen only 0.006
    assert_clean_error(result, EXIT_USAGE, "pen")
    assert result.stdout == ""


def test_region_records_round_trip_through_execute_and_render(store, tmp_path):
    args = ["plan", "--object", "box", "-n", "3", "--store", store, "--iterations", "10",
            "--region", "-1,-1,0.025,1,1,1"]
    one = run_cli([*args, "--jobs", "1"])
    assert one.exit_code in (0, EXIT_FAILURE), one.stderr
    records = one.ndjson()
    assert len(records) == 3
    for record in records:
        validate(record)
        assert record["region"]["box"] == [[-1.0, -1.0, 0.025], [1.0, 1.0, 1.0]]
        assert record["region"]["center"] is None and record["region"]["radius"] is None
        assert BOX_TOP.contains(np.array(record["positions"])).all()
    # --jobs 2 over two objects: the same box records (timings aside)
    two = run_cli([*args, "--object", "glue", "--jobs", "2"])
    assert two.exit_code in (0, EXIT_FAILURE), two.stderr
    box_records = [r for r in two.ndjson() if r["object"]["name"] == "box"]
    assert [r["positions"] for r in box_records] == [r["positions"] for r in records]
    glue = [r for r in two.ndjson() if r["object"]["name"] == "glue"]
    assert glue and all(np.array(r["positions"])[:, 2].min() >= 0.025 for r in glue)
    executed = run_cli(["execute", "--no-record", "--store", store], input=one.stdout)
    assert executed.exit_code in (0, EXIT_FAILURE), executed.stderr
    outcomes = executed.ndjson()
    assert len(outcomes) == 3
    for outcome in outcomes:
        validate(outcome)
    picture = tmp_path / "region.png"
    rendered = run_cli(["render", "-o", picture, "--views", "1", "--size", "160x120"], input=one.stdout)
    assert rendered.exit_code == 0, rendered.stderr
    assert json.loads(rendered.stdout)["grasps"] == 3 and picture.stat().st_size > 1000


@pytest.mark.slow
def test_planning_on_the_jugs_handle_gives_valid_grasps_that_hold(store):
    """At least one contact on the handle (--region-fingers any): valid plans that execute."""
    result = run_cli(["plan", "--object", "jug", "-n", "4", "--heuristic", "kdtree", "--region", HANDLE,
                      "--region-fingers", "any", "--store", store])
    assert result.exit_code in (0, EXIT_FAILURE), result.stderr
    records = result.ndjson()
    assert len(records) == 4
    for record in records:
        validate(record)
        assert record["region"]["fingers"] == "any"
        positions = np.array(record["positions"])
        assert HANDLE_REGION.contains(positions).any()
    valid = [r for r in records if r["valid"]]
    assert valid, [r["reason"] for r in records]
    for record in valid:
        positions = np.array(record["positions"])
        # on the handle: out of the body, whose radius is 5 cm
        assert (np.hypot(positions[:, 0], positions[:, 1]) > 0.052).any()
    executed = run_cli(["execute", "--no-record", "--store", store], input="".join(json.dumps(r) + "\n" for r in valid))
    assert any(outcome["success"] for outcome in executed.ndjson()), executed.stderr
