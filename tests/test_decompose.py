"""Convex decomposition of concave objects for the physics check (gmctl.sim.decompose)."""

from __future__ import annotations

import logging
import os

import numpy as np
import pybullet_data
import pytest

from gmctl.hand.kinematics import connect_pybullet, import_pybullet
from gmctl.objects import load_object
from gmctl.objects.catalogue import JUG_HANDLE_REACH, JUG_HANDLE_ROOTS, JUG_HANDLE_THICKNESS, JUG_RADIUS
from gmctl.planner.realise import realise_grasp
from gmctl.sim import decompose as decompose_module
from gmctl.sim.decompose import (
    SHAPE_HULL,
    SHAPE_PARTS,
    ConvexParts,
    DecompositionSettings,
    convex_parts,
    decomposition_key,
    forget_decompositions,
)
from gmctl.sim.execute import execute_grasp
from gmctl.sim.physics import HULL_MARGIN, object_shape, physics_check
from gmctl.store import Store

#: The parts' volumes add up to within this of the jug's own volume (its hull is 12% too big).
VOLUME_TOLERANCE = 0.03


@pytest.fixture(scope="module")
def jug():
    return load_object("jug")


def handle_hole_points(jug) -> np.ndarray:
    """Points (n, 3) in the jug's handle hole: between the body and the handle, off the handle tube."""
    low, high = JUG_HANDLE_ROOTS
    bottom = jug.mesh.bounds[0, 2]
    axis_x = jug.mesh.bounds[1, 0] - JUG_RADIUS   # the body's axis (the handle is on -x)
    inner = JUG_HANDLE_REACH - JUG_HANDLE_THICKNESS   # the handle tube's inner side, from the body
    xs = axis_x - JUG_RADIUS - np.linspace(0.006, inner - 0.006, 3)
    zs = bottom + np.linspace(low + JUG_HANDLE_THICKNESS + 0.006, high - JUG_HANDLE_THICKNESS - 0.006, 5)
    return np.array([[x, y, z] for x in xs for y in (-0.004, 0.0, 0.004) for z in zs])


def test_the_jug_is_decomposed_into_parts_that_fit_it(jug, jug_parts):
    assert jug_parts.shape == SHAPE_PARTS and jug_parts.method == "coacd"
    assert len(jug_parts.parts) >= 3
    volume = sum(hull.volume for hull in jug_parts.hulls())
    assert volume == pytest.approx(jug.volume, rel=VOLUME_TOLERANCE)
    assert jug.mesh.convex_hull.volume > (1 + 3 * VOLUME_TOLERANCE) * jug.volume   # the hull would not
    # the union covers the jug: points inside the mesh are inside some part (inside: a positive
    # signed distance, as trimesh's ray test says of these 4000 points, in 0.8 s instead of 9 s)
    rng = np.random.default_rng(0)
    lo, hi = jug.mesh.bounds
    points = rng.uniform(lo, hi, size=(4000, 3))
    inside = jug.mesh.nearest.signed_distance(points) > 0
    assert jug_parts.contains(points[inside]).mean() > 0.99


def test_the_handle_hole_is_outside_every_part(jug, jug_parts):
    hole = handle_hole_points(jug)
    assert not np.any(jug.mesh.contains(hole))
    assert np.all(jug.mesh.convex_hull.contains(hole))   # the hull fills the hole
    assert not np.any(jug_parts.contains(hole))
    for hull in jug_parts.hulls():
        assert not np.any(hull.contains(hole))


def test_a_convex_object_is_its_own_hull():
    box = load_object("box")
    parts = convex_parts(box)
    assert parts.shape == SHAPE_HULL and parts.method == "hull" and len(parts.parts) == 1
    assert parts.convexity == pytest.approx(1.0)


def test_the_decomposition_is_cached_in_the_store(jug, jug_parts, tmp_path, monkeypatch):
    monkeypatch.delenv("GMCTL_CACHE")  # the store's own cache
    store = Store(tmp_path / "store")
    forget_decompositions()
    computed = []

    def decompose_once(mesh, settings):
        # stands in for CoACD (decomposed once per test process in the jug_parts fixture)
        computed.append(settings)
        return jug_parts

    monkeypatch.setattr(decompose_module, "decompose", decompose_once)
    first = convex_parts(jug, cache=store)
    assert not first.from_cache and computed == [DecompositionSettings()]
    key = decomposition_key(jug.mesh_hash, DecompositionSettings())
    assert store.cache_path(key).is_file()

    def no_recompute(*args, **kwargs):
        raise AssertionError("decomposed again instead of reading the cache")

    monkeypatch.setattr(decompose_module, "decompose", no_recompute)
    forget_decompositions()   # not from this process's memory: from the file
    second = convex_parts(jug, cache=store)
    assert second.from_cache and len(second.parts) == len(first.parts)
    for a, b in zip(first.parts, second.parts, strict=True):
        np.testing.assert_array_equal(a, b)
    # other settings are another entry
    assert decomposition_key(jug.mesh_hash, DecompositionSettings(threshold=0.1)) != key


def test_an_unwritable_cache_costs_a_warning_only(jug, jug_parts, caplog, monkeypatch):
    class ReadOnly:
        def cache_get(self, key):
            return None

        def cache_put(self, key, arrays, meta=None):
            raise OSError(13, "Permission denied", "/store/cache")

    monkeypatch.setattr(decompose_module, "decompose", lambda mesh, settings: jug_parts)
    forget_decompositions()
    with caplog.at_level(logging.WARNING, logger="gmctl.sim"):
        parts = convex_parts(jug, cache=ReadOnly())
    assert parts is jug_parts
    assert "could not cache the decomposition of jug" in caplog.text
    forget_decompositions()


def test_the_physics_shape_leaves_the_handle_hole_free(jug, jug_parts):
    """A 2 mm sphere in the middle of the handle hole touches the convex hull shape, not the parts."""
    p = import_pybullet()
    client = connect_pybullet()
    try:
        hull = ConvexParts([np.asarray(jug.mesh.convex_hull.vertices)], SHAPE_HULL, "hull", 0.89, 1.12)
        bodies = {}
        for name, parts in (("hull", hull), ("parts", jug_parts)):
            shape = object_shape(p, client, parts)
            assert shape >= 0
            bodies[name] = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape, physicsClientId=client)
            p.changeDynamics(bodies[name], -1, collisionMargin=HULL_MARGIN, physicsClientId=client)   # as simulated
        assert len(p.getCollisionShapeData(bodies["parts"], -1, physicsClientId=client)) == len(jug_parts.parts)
        probe_shape = p.createCollisionShape(p.GEOM_SPHERE, radius=0.002, physicsClientId=client)
        hole = handle_hole_points(jug)
        middle = hole[np.isclose(hole[:, 0], np.median(hole[:, 0]))]   # half way from the body to the handle
        for point in middle:
            probe = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=probe_shape,
                                      basePosition=point.tolist(), physicsClientId=client)
            near_hull = p.getClosestPoints(bodies["hull"], probe, 0.0, physicsClientId=client)
            near_parts = p.getClosestPoints(bodies["parts"], probe, 0.0, physicsClientId=client)
            assert near_hull and not near_parts
            p.removeBody(probe, physicsClientId=client)
    finally:
        p.disconnect(physicsClientId=client)


def test_the_physics_check_simulates_the_parts(jug, jug_parts):
    far = np.eye(4)
    far[2, 3] = 1.0   # the hand far away: the object is dropped, the shape is what matters here
    result = physics_check(jug, np.zeros(7), far, directions=1, duration_s=0.05, parts=jug_parts)
    assert result.shape == SHAPE_PARTS and result.parts == len(jug_parts.parts)
    assert not result.hull_approximation
    assert result.to_record()["shape"] == "decomposition"


def mug_rim_contacts(mug, height=0.085, spread=0.3):
    """A pinch of the mug's wall away from the handle: finger1 and finger2 outside, the thumb inside.

    Contacts (3, 3) and outward normals (3, 3) found by casting rays at the wall at ``height``.
    """
    mesh = mug.mesh
    centre = np.array([0.0, 0.0, height])

    def first_hit(origin, direction):
        locations, _, _ = mesh.ray.intersects_location([origin], [direction])
        return locations[np.argmin(np.linalg.norm(locations - origin, axis=1))]

    points, normals = [], []
    for angle, inside in ((-np.pi / 2 - spread, False), (-np.pi / 2, True), (-np.pi / 2 + spread, False)):
        radial = np.array([np.cos(angle), np.sin(angle), 0.0])
        if inside:   # the inner wall, seen from the axis; its outward normal points at the axis
            points.append(first_hit(centre, radial))
            normals.append(-radial)
        else:
            points.append(first_hit(centre + 0.2 * radial, -radial))
            normals.append(radial)
    return np.array(points), np.array(normals)


def test_a_grasp_inside_the_mug_holds_with_the_parts_and_not_with_the_hull():
    """pybullet's mug: with its hull the thumb inside the mug is inside a solid and pushes it away."""
    mug = load_object(os.path.join(pybullet_data.getDataPath(), "objects", "mug.obj"))
    positions, normals = mug_rim_contacts(mug)
    realised = realise_grasp(positions, normals, np.array([np.pi / 3] + [0.3] * 6), mug, rng=np.random.default_rng(0))
    assert realised.valid, realised.reason
    executed = execute_grasp((realised.joints, realised.pose), mug)
    assert executed.success, executed.reason
    # V-HACD's parts at 2 x 10^5 voxels here (3 s; 16 parts; its default 4 x 10^5 takes 5-9 s and
    # gives the same verdict, 1.5 x 10^5 gives 12 parts that slip): CoACD, the default, takes
    # 80-150 s on this open mesh and gives the same verdict (measured once: 16-23 parts, stable, 4 mm)
    parts = convex_parts(mug, DecompositionSettings(method="vhacd", resolution=200_000))
    assert parts.shape == SHAPE_PARTS and len(parts.parts) > 4
    hull = ConvexParts([np.asarray(mug.mesh.convex_hull.vertices)], SHAPE_HULL, "hull", float("nan"), float("nan"))
    with_hull = physics_check(mug, executed.joints, executed.pose, parts=hull)
    with_parts = physics_check(mug, executed.joints, executed.pose, parts=parts)
    assert not with_hull.stable and with_hull.reason == "unstable_start"
    assert with_hull.settle_displacement_m > 0.05          # pushed out of the hand at once
    assert with_parts.stable, with_parts.to_record()
    assert with_parts.settle_displacement_m < 0.01
