"""gmctl.objects: the built-in catalogue, loading and its checks, surface points."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from gmctl.errors import InputError
from gmctl.objects import GraspObject, builtin_mesh, builtin_names, catalogue, load_object, mesh_hash, surface_points
from gmctl.objects.catalogue import JUG_RADIUS, _triangulate_polygon
from gmctl.schemas import validate
from gmctl.tolerances import OBJECT_MAX_EXTENT, OBJECT_MIN_EXTENT

PAPER_OBJECTS = ["rivella", "box", "pen", "jug", "ball", "key", "rivella_big", "disk",
                 "glue", "crayola", "toblerone", "cheezit"]

#: name -> expected axis-aligned extents (m) of the built mesh
EXPECTED_EXTENTS = {
    "rivella": (0.065, 0.065, 0.20), "box": (0.05, 0.09, 0.14), "pen": (0.012, 0.012, 0.14),
    "ball": (0.07, 0.07, 0.07), "key": (0.05, 0.025, 0.003), "rivella_big": (0.26, 0.26, 0.80),
    "disk": (0.25, 0.25, 0.02), "glue": (0.03, 0.03, 0.10), "crayola": (0.09, 0.12, 0.02),
    "toblerone": (0.035, 0.035 * np.sqrt(3) / 2, 0.20), "cheezit": (0.06, 0.16, 0.22),
}


# ------------------------------------------------------------------ catalogue
def test_builtin_names_are_the_papers_objects():
    assert builtin_names() == PAPER_OBJECTS


@pytest.mark.parametrize("name", PAPER_OBJECTS)
def test_builtin_is_one_closed_outward_shell_centred_on_its_mass(name):
    obj = load_object(name)
    mesh = obj.mesh
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.body_count == 1
    assert obj.watertight and obj.source == "builtin" and obj.name == name
    assert obj.volume == pytest.approx(mesh.volume) and obj.volume > 0
    np.testing.assert_allclose(obj.center_mass, 0.0, atol=1e-9)
    assert obj.torque_scale == pytest.approx(np.linalg.norm(mesh.vertices, axis=1).max())
    assert OBJECT_MIN_EXTENT <= obj.extents.max() <= OBJECT_MAX_EXTENT


@pytest.mark.parametrize("name", sorted(EXPECTED_EXTENTS))
def test_builtin_extents_match_the_documented_dimensions(name):
    np.testing.assert_allclose(load_object(name).extents, EXPECTED_EXTENTS[name], atol=1e-6)


def test_rivella_has_a_neck_and_its_big_twin_is_four_times_larger():
    rivella = load_object("rivella").mesh
    top = rivella.vertices[rivella.vertices[:, 2] > rivella.bounds[1, 2] - 0.03]
    assert np.hypot(top[:, 0], top[:, 1]).max() < 0.016  # neck, not the 0.0325 body
    big = load_object("rivella_big").mesh
    np.testing.assert_allclose(big.vertices, 4.0 * rivella.vertices, atol=1e-12)
    assert big.volume == pytest.approx(64 * rivella.volume)


def test_jug_is_a_body_with_a_handle_in_one_genus_one_shell():
    jug = load_object("jug").mesh
    assert jug.euler_number == 0  # a closed surface with one hole: the handle's loop
    assert jug.extents[1] == pytest.approx(2 * JUG_RADIUS)
    axis_x = jug.bounds[1, 0] - JUG_RADIUS  # the body's +x side is plain cylinder
    radial = np.hypot(jug.vertices[:, 0] - axis_x, jug.vertices[:, 1])
    # inside the body's radius there are only the cap centres and the bevel rings:
    # the handle tube never enters the body
    inner = np.unique(np.round(radial[radial < JUG_RADIUS - 1e-9], 9))
    np.testing.assert_allclose(inner, [0.0, 0.046, 0.047], atol=1e-9)
    assert axis_x - jug.bounds[0, 0] > JUG_RADIUS + 0.03  # the handle sticks out on -x
    # volume: a 0.10 x 0.16 cylinder plus the handle, less the bevels
    assert 1.2e-3 < jug.volume < 1.32e-3
    handle_z = jug.bounds[0, 2] + 0.08  # halfway between the handle's roots
    handle, gap, beside = ([axis_x - JUG_RADIUS - 0.035, 0.0, handle_z],
                           [axis_x - JUG_RADIUS - 0.015, 0.0, handle_z],
                           [axis_x - JUG_RADIUS - 0.035, 0.02, handle_z])
    assert jug.contains([handle, gap, beside]).tolist() == [True, False, False]


def test_key_is_flat_with_a_bow_wider_than_its_blade():
    key = load_object("key").mesh
    bow_side = key.vertices[:, 0] < key.bounds[0, 0] + 0.012
    blade_side = key.vertices[:, 0] > key.bounds[0, 0] + 0.03
    assert np.ptp(key.vertices[bow_side, 1]) > 2.5 * np.ptp(key.vertices[blade_side, 1]) / 1.5
    assert key.extents[2] == pytest.approx(0.003)


def test_objects_fit_the_hand_and_the_big_ones_need_it_wide_open():
    # the SDH's fingertips span roughly 0.07-0.2 m: every ordinary object has a side under 0.1 m
    for name in PAPER_OBJECTS:
        extents = load_object(name).extents
        if name in ("rivella_big", "disk"):
            assert extents[:2].min() > 0.2, name  # wider than any ordinary object in both directions
        else:
            assert extents.min() <= 0.1, name


def test_meshes_are_deterministic_and_the_cache_cannot_be_changed_by_callers():
    first = load_object("jug")
    first.mesh.apply_translation([1.0, 0.0, 0.0])
    second = load_object("jug")
    np.testing.assert_allclose(second.center_mass, 0.0, atol=1e-9)
    assert second.mesh_hash == load_object("jug").mesh_hash
    assert mesh_hash(builtin_mesh("rivella")) == mesh_hash(builtin_mesh("rivella"))


def test_catalogue_records_validate_and_agree_with_the_meshes():
    entries = catalogue()
    assert [e["name"] for e in entries] == PAPER_OBJECTS
    for entry in entries:
        validate({"schema": "gmctl.object/1", **entry})
        np.testing.assert_allclose(entry["extents_m"], load_object(entry["name"]).extents)
        assert entry["description"] and entry["dimensions_m"]


def test_triangulate_polygon_covers_a_concave_polygon_exactly():
    # an L shape: area 3, and every triangle counter-clockwise
    polygon = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    triangles = _triangulate_polygon(polygon)
    a, b, c = (polygon[triangles[:, k]] for k in range(3))
    signed = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    assert len(triangles) == 4 and np.all(signed > 0) and signed.sum() == pytest.approx(3.0)


# ------------------------------------------------------------------ mesh hash
def test_mesh_hash_depends_on_content_not_dtype():
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    same = trimesh.Trimesh(box.vertices.astype(np.float64), box.faces.astype(np.int32), process=False)
    assert mesh_hash(box) == mesh_hash(same)
    moved = box.vertices.copy()
    moved[0, 0] += 1e-6
    assert mesh_hash(trimesh.Trimesh(moved, box.faces, process=False)) != mesh_hash(box)
    assert len(mesh_hash(box)) == 64


# ------------------------------------------------------------------ user files
@pytest.fixture
def box_mesh():
    return trimesh.creation.box((0.04, 0.06, 0.08))


@pytest.mark.parametrize("extension", ["obj", "stl", "ply", "glb", "off"])
def test_load_user_mesh_in_every_format(tmp_path, box_mesh, extension):
    path = tmp_path / f"part.{extension}"
    box_mesh.apply_translation([0.01, 0.02, 0.03])
    box_mesh.export(str(path))
    obj = load_object(path)
    assert isinstance(obj, GraspObject)
    assert obj.name == "part" and obj.source == str(path) and obj.watertight
    np.testing.assert_allclose(obj.extents, (0.04, 0.06, 0.08), atol=1e-6)
    # a user mesh keeps its own frame
    np.testing.assert_allclose(obj.center_mass, (0.01, 0.02, 0.03), atol=1e-6)
    assert obj.volume == pytest.approx(0.04 * 0.06 * 0.08, rel=1e-5)


def test_scene_with_several_geometries_is_concatenated(tmp_path):
    first = trimesh.creation.box((0.05, 0.05, 0.05))
    second = trimesh.creation.box((0.05, 0.05, 0.05))
    second.apply_translation([0.1, 0.0, 0.0])
    path = tmp_path / "two.glb"
    trimesh.Scene([first, second]).export(str(path))
    obj = load_object(path)
    assert len(obj.mesh.faces) == 24
    assert obj.extents[0] == pytest.approx(0.15)
    np.testing.assert_allclose(obj.center_mass, (0.05, 0.0, 0.0), atol=1e-6)


def test_scale_converts_units(tmp_path):
    millimetres = trimesh.creation.box((40.0, 60.0, 80.0))
    path = tmp_path / "mm.stl"
    millimetres.export(str(path))
    obj = load_object(path, scale=0.001)
    np.testing.assert_allclose(obj.extents, (0.04, 0.06, 0.08), atol=1e-7)
    assert obj.scale == 0.001


@settings(max_examples=15, deadline=None)
@given(st.floats(min_value=0.1, max_value=5.0))
def test_scale_scales_every_length(scale):
    base, scaled = load_object("box"), load_object("box", scale=scale)
    np.testing.assert_allclose(scaled.extents, scale * base.extents, rtol=1e-12)
    assert scaled.torque_scale == pytest.approx(scale * base.torque_scale)
    assert scaled.volume == pytest.approx(scale ** 3 * base.volume)
    assert scaled.area == pytest.approx(scale ** 2 * base.area)


def test_inverted_winding_is_fixed(tmp_path):
    inside_out = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    inside_out.invert()
    assert inside_out.volume < 0
    path = tmp_path / "inside_out.obj"
    inside_out.export(str(path))
    obj = load_object(path)
    assert obj.volume > 0
    positions, normals = surface_points(obj, 200, seed=1)
    assert np.all(np.einsum("ij,ij->i", normals, positions - obj.center_mass) > 0)


def test_a_mesh_of_separate_bodies_warns_that_they_are_grasped_as_one(tmp_path, caplog):
    cube = trimesh.creation.box((0.03, 0.03, 0.03))
    two = trimesh.util.concatenate([cube, cube.copy().apply_translation((0.1, 0.0, 0.0))])
    path = tmp_path / "two.stl"
    two.export(str(path))
    with caplog.at_level(logging.WARNING, logger="gmctl.objects"):
        load_object(path)
        load_object("box")
    (warning,) = [r.getMessage() for r in caplog.records if "separate bodies" in r.getMessage()]
    assert "two.stl has 2 separate bodies" in warning and "export the part" in warning


def test_open_mesh_warns_and_uses_the_surface_centroid(tmp_path, caplog):
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    open_box = trimesh.Trimesh(box.vertices, box.faces[2:], process=False)  # one side missing
    path = tmp_path / "open.ply"
    open_box.export(str(path))
    with caplog.at_level(logging.WARNING, logger="gmctl.objects"):
        obj = load_object(path)
    assert not obj.watertight and obj.volume is None
    assert any(r.name == "gmctl.objects" and "not watertight" in r.getMessage() for r in caplog.records)
    areas = open_box.area_faces
    expected = (open_box.triangles_center * areas[:, None]).sum(axis=0) / areas.sum()
    np.testing.assert_allclose(obj.center_mass, expected, atol=1e-7)
    assert abs(obj.center_mass).max() > 1e-3  # not the (wrong) centre of the closed box


def _write(path, content):
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


@pytest.mark.parametrize("file_name, content, words", [
    ("garbage.stl", np.random.default_rng(0).bytes(400), ["garbage.stl", "not a valid STL"]),
    ("garbage.obj", np.random.default_rng(1).bytes(400), ["garbage.obj", "OBJ"]),
    ("points.obj", "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\n", ["no faces"]),
    ("empty.stl", "solid x\nendsolid x\n", ["no faces"]),
    ("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 3 4\n", ["non-finite"]),
    ("line.obj", "v 0 0 0\nv 0.1 0 0\nv 0.2 0 0\nf 1 2 3\n", ["degenerate", "zero area"]),
    ("tiny.obj", "v 0 0 0\nv 0.001 0 0\nv 0 0.001 0\nv 0 0 0.001\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
     ["too small", "--scale 100"]),
    ("huge.obj", "v 0 0 0\nv 140 0 0\nv 0 140 0\nv 0 0 140\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
     ["too large", "--scale 0.001"]),
    ("mesh.xyz", "0 0 0\n", ["unsupported", ".stl"]),
])
def test_bad_files_raise_one_line_input_errors(tmp_path, file_name, content, words):
    path = _write(tmp_path / file_name, content)
    with pytest.raises(InputError) as info:
        load_object(path)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word.lower() in message.lower(), (word, message)


def test_missing_file_unknown_name_and_bad_scale(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_object(tmp_path / "missing.stl")
    with pytest.raises(InputError, match="unknown object 'bottle'.*rivella.*path"):
        load_object("bottle")
    with pytest.raises(InputError, match="did you mean 'rivella'"):
        load_object("rivela")
    with pytest.raises(InputError, match="unknown object 'BOX': did you mean 'box'"):
        load_object("BOX")  # names are case-sensitive, but the hint is not
    for scale in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InputError, match="scale"):
            load_object("box", scale=scale)


# ------------------------------------------------------------------ surface points
def test_surface_points_shapes_count_and_determinism():
    box = load_object("box")
    positions, normals = surface_points(box, 257, seed=3)
    assert positions.shape == normals.shape == (257, 3)
    again = surface_points(box, 257, seed=3)
    np.testing.assert_array_equal(positions, again[0])
    np.testing.assert_array_equal(normals, again[1])
    other, _ = surface_points(box, 257, seed=4)
    assert not np.allclose(positions, other)
    generator = surface_points(box.mesh, 257, np.random.default_rng(3))
    np.testing.assert_array_equal(positions, generator[0])
    empty_positions, empty_normals = surface_points(box, 0, seed=0)
    assert empty_positions.shape == empty_normals.shape == (0, 3)


@pytest.mark.parametrize("count", [-1, 2.5, True])
def test_surface_points_refuse_bad_counts(count):
    with pytest.raises(InputError, match="count"):
        surface_points(load_object("box"), count, seed=0)


@pytest.mark.parametrize("name", ["jug", "key", "rivella", "toblerone"])
def test_surface_points_lie_on_the_surface_with_unit_face_normals(name):
    obj = load_object(name)
    positions, normals = surface_points(obj, 300, seed=0)
    _, distance, triangle = trimesh.proximity.closest_point(obj.mesh, positions)
    assert distance.max() < 1e-9
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    # outward: a point a little outside along the normal is outside the solid, a little in is inside
    assert not obj.mesh.contains(positions + 2e-4 * normals).any()
    assert obj.mesh.contains(positions - 2e-4 * normals).mean() > 0.97  # thin spots (key edge) aside


def test_ball_normals_point_away_from_the_centre():
    ball = load_object("ball")
    positions, normals = surface_points(ball, 2000, seed=7)
    radial = positions - ball.center_mass
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", normals, radial) > 0.99)


def test_box_normals_are_its_face_normals_and_points_spread_by_area():
    box = load_object("box")  # 0.05 x 0.09 x 0.14
    positions, normals = surface_points(box, 20000, seed=11)
    half = np.array([0.025, 0.045, 0.07])
    axis = np.argmax(np.abs(normals), axis=1)
    assert np.all(np.abs(normals).max(axis=1) == pytest.approx(1.0))
    # the point lies on the face its normal names
    side = positions[np.arange(len(axis)), axis] * np.sign(normals[np.arange(len(axis)), axis])
    np.testing.assert_allclose(side, half[axis], atol=1e-12)
    # uniform by area: the share of points on each pair of faces is its share of the area
    face_area = np.array([0.09 * 0.14, 0.05 * 0.14, 0.05 * 0.09])
    share = np.bincount(axis, minlength=3) / len(axis)
    np.testing.assert_allclose(share, face_area / face_area.sum(), atol=0.015)


def test_surface_points_uniform_on_a_sphere():
    ball = load_object("ball")
    positions, _ = surface_points(ball, 20000, seed=2)
    # Archimedes: z is uniform on a sphere, so each of four z slabs holds a quarter
    counts = np.histogram(positions[:, 2], bins=4, range=(-0.035, 0.035))[0] / len(positions)
    np.testing.assert_allclose(counts, 0.25, atol=0.02)


def test_the_hand_span_bound_covers_every_fingertip_distance_the_hand_can_reach():
    from gmctl.hand.kinematics import forward_kinematics
    from gmctl.hand.model import LOWER, UPPER
    from gmctl.tolerances import HAND_SPAN_MAX

    joints = np.random.default_rng(1).uniform(LOWER, UPPER, (200_000, 7))
    tips, _ = forward_kinematics(joints)
    spans = np.linalg.norm(tips[:, [0, 1, 2]] - tips[:, [1, 2, 0]], axis=2)
    assert 0.9 * HAND_SPAN_MAX < spans.max() <= HAND_SPAN_MAX  # tight, and never below what FK reaches


def test_an_object_no_part_of_which_fits_the_hand_is_refused_at_once(tmp_path):
    path = tmp_path / "crate_cm.stl"
    trimesh.creation.box(extents=(1.65, 0.8, 0.6)).export(path)  # a 60 x 80 x 165 cm crate
    with pytest.raises(InputError, match=r"does not fit the hand.*smallest extent 0.6 m.*--scale 0.1"):
        load_object(path)
    assert load_object(path, scale=0.1).extents.max() == pytest.approx(0.165)
    pole = tmp_path / "pole.stl"
    trimesh.creation.box(extents=(1.65, 0.03, 0.03)).export(pole)  # long but thin: graspable
    assert load_object(pole).extents.min() == pytest.approx(0.03)
