"""Grasp pictures (gmctl.sim.render, gmctl render): pixels, not just files.

The hand, the object and the contact markers must be where they belong: the renderer's label
images say which body each pixel shows, and the contact points projected with the camera's
own view and projection matrices must land on their markers, in their colours.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from helpers import assert_clean_error, run_cli
from PIL import Image

from gmctl.errors import EXIT_FAILURE, EXIT_INPUT, EXIT_USAGE, InputError
from gmctl.grasp.code import grasp_code
from gmctl.hand.kinematics import forward_kinematics
from gmctl.hand.model import JOINT_NAMES
from gmctl.objects import load_object
from gmctl.planner.realise import realise_grasp
from gmctl.schemas import validate
from gmctl.sim.render import (
    HAND_COLOUR,
    LABEL_HAND,
    LABEL_MARKER,
    LABEL_NORMAL,
    LABEL_OBJECT,
    MARKER_COLOURS,
    OBJECT_COLOUR,
    GraspRenderer,
    RenderSettings,
    object_picture,
    picture_from_record,
    project_points,
    render_grid,
    write_png,
)

SIZE = (240, 180)


def box_grasp_record(box):
    """A valid grasp of the box (as gmctl plan found one): finger1 on the -x face, the thumb on
    the top, finger2 on the +x face, realised by the planner's post-optimisation."""
    positions = np.array([[-0.025, -0.007, -0.024], [0.004, -0.0055, 0.07], [0.025, -0.007, -0.013]])
    normals = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    realised = realise_grasp(positions, normals, np.array([1.4] + [0.0] * 6), box)
    assert realised.valid, realised.reason
    return {"schema": "gmctl.grasp/1", "object": {"name": box.name, "mesh_hash": box.mesh_hash}, "index": 0,
            "positions": positions.tolist(), "normals": normals.tolist(),
            "code": grasp_code(positions, normals).tolist(), "joints": realised.joints.tolist(),
            "pose": realised.pose.tolist(), "quality": 0.3, "error_after_m": float(realised.error_after_m),
            "valid": True, "reason": None, "generation": 0, "seed": 0}


@pytest.fixture(scope="module")
def record(box):
    return box_grasp_record(box)


@pytest.fixture(scope="module")
def renderer():
    with GraspRenderer(RenderSettings(width=SIZE[0], height=SIZE[1], views=3)) as renderer:
        yield renderer


@pytest.fixture(scope="module")
def rendering(renderer, record, box):
    return renderer.render(picture_from_record(record, box))


def colour_distance(pixels, colour):
    """Distance in RGB (0-255) between pixels (..., 3) and a colour (0-1): hue and shade tolerant."""
    pixels = np.asarray(pixels, dtype=float)
    reference = np.asarray(colour) * 255
    # compare directions (the shading scales the colour), and require some brightness
    unit = pixels / np.maximum(np.linalg.norm(pixels, axis=-1, keepdims=True), 1e-9)
    return np.linalg.norm(unit - reference / np.linalg.norm(reference), axis=-1)


def test_hand_and_object_fill_every_view(rendering):
    for view in rendering.views:
        total = view.labels.size
        hand, obj = np.mean(view.labels == LABEL_HAND), np.mean(view.labels == LABEL_OBJECT)
        assert hand > 0.03 and obj > 0.02, (hand, obj)
        # framing: the bounding box of what is drawn touches no border, and fills the view
        rows, columns = np.nonzero(view.labels > 0)
        assert rows.min() > 0 and columns.min() > 0
        assert rows.max() < view.labels.shape[0] - 1 and columns.max() < view.labels.shape[1] - 1
        assert (rows.max() - rows.min()) > 0.6 * view.labels.shape[0] or \
            (columns.max() - columns.min()) > 0.6 * view.labels.shape[1]
        # the pixels labelled hand and object are in their colours
        assert np.median(colour_distance(view.rgb[view.labels == LABEL_HAND], HAND_COLOUR)) < 0.1
        assert np.median(colour_distance(view.rgb[view.labels == LABEL_OBJECT], OBJECT_COLOUR)) < 0.1
        assert np.all(view.rgb[view.labels == 0] == 255)
        assert total == SIZE[0] * SIZE[1]


def test_contact_markers_project_where_the_contacts_are(rendering, record):
    positions = np.array(record["positions"])
    seen = np.zeros(3, dtype=bool)
    for view in rendering.views:
        pixels = view.project(positions)
        for i, (column, row) in enumerate(pixels):
            c, r = int(column), int(row)
            assert 0 <= c < SIZE[0] and 0 <= r < SIZE[1], "contact outside the picture"
            marker = view.labels == LABEL_MARKER[i]
            if not marker.any():
                continue   # the sphere is hidden deep behind the object in this view (drawn faded)
            # the projected contact lies on its marker, in the marker's colour
            window = marker[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2]
            assert window.any(), (i, column, row)
            rgb = view.rgb[r, c] if marker[r, c] else view.rgb[marker][0]
            assert colour_distance(rgb, MARKER_COLOURS[i]) < 0.25, (i, rgb)
            # and the sphere is small and round about it
            rows, columns = np.nonzero(marker)
            assert np.max(np.hypot(columns - column, rows - row)) < 0.06 * SIZE[0]
            # its normal line starts at the contact and points along the normal
            line = np.argwhere(view.labels == LABEL_NORMAL[i])
            if len(line):
                tip = view.project(positions[i:i + 1] + 0.02 * np.array(record["normals"])[i:i + 1])[0]
                direction = tip - np.array([column, row])
                if np.linalg.norm(direction) > 3:   # not seen end-on
                    offsets = line[:, ::-1] - np.array([column, row])
                    assert np.median(offsets @ direction) > 0
            seen[i] = True
    assert seen.all(), "every contact is drawn in full in some view"


def test_markers_move_with_the_contacts(renderer, record, box):
    """A marker drawn elsewhere than its contact would not follow it: shift one contact."""
    moved = dict(record)
    positions = np.array(record["positions"])
    positions[0, 2] += 0.03
    moved["positions"] = positions.tolist()
    picture = picture_from_record(moved, box)
    view = renderer.render(picture).views[0]
    column, row = view.project(positions[:1])[0]
    before = renderer.render(picture_from_record(record, box)).views[0]
    old_column, old_row = before.project(np.array(record["positions"])[:1])[0]
    assert np.hypot(column - old_column, row - old_row) > 5
    rows, columns = np.nonzero(view.labels == LABEL_MARKER[0])
    assert len(rows) and np.min(np.hypot(columns - column, rows - row)) < 2


def test_image_is_the_views_under_the_caption(rendering):
    band, width = rendering.band, SIZE[0]
    assert rendering.image.shape == (band + SIZE[1], 3 * width, 3)
    for v, view in enumerate(rendering.views):
        inner = rendering.image[band:, v * width + 1:(v + 1) * width]
        assert np.array_equal(inner, view.rgb[:, 1:])
    caption = rendering.image[:band]
    assert np.sum(caption.sum(axis=2) < 200) > 30, "the caption has text"
    # the legend shows the three marker colours
    for colour in MARKER_COLOURS:
        assert np.any(colour_distance(caption, colour) < 0.1)


def test_projection_matches_pybullet_conventions():
    import pybullet as p

    view = p.computeViewMatrix([1, 0, 0], [0, 0, 0], [0, 0, 1])
    projection = p.computeProjectionMatrixFOV(60, 4 / 3, 0.1, 10)
    pixels = project_points([[0, 0, 0], [0, 0, 0.2], [0, 0.2, 0]], view, projection, 400, 300)
    assert np.allclose(pixels[0], [200, 150])
    assert pixels[1][1] < 150                 # up is up
    assert pixels[2][0] > 200                 # +y is to the right seen from +x, z up


def test_object_alone_has_no_hand_and_no_markers(renderer, box):
    out = renderer.render(object_picture(box))
    for view in out.views:
        assert not np.any(view.labels == LABEL_HAND)
        assert not np.any(np.isin(view.labels, LABEL_MARKER + LABEL_NORMAL))
        assert np.mean(view.labels == LABEL_OBJECT) > 0.15   # framed on the object alone


def test_outcome_without_contacts_renders_hand_and_object(renderer, record, box):
    outcome = {"schema": "gmctl.outcome/1", "index": 3, "object": record["object"], "success": False,
               "reason": "no_contact", "quality": None, "positions": None, "normals": None,
               "joints": record["joints"], "pose": record["pose"]}
    picture = picture_from_record(outcome, box)
    assert "failed: no_contact" in picture.status and picture.ok is False
    out = renderer.render(picture)
    assert np.any(out.views[0].labels == LABEL_HAND)
    assert not np.any(np.isin(out.views[0].labels, LABEL_MARKER + LABEL_NORMAL))


@pytest.mark.parametrize("change, words", [
    ({"joints": [0.0] * 6}, "7 values"),
    ({"pose": [[1, 0, 0], [0, 1, 0]]}, "4x4"),
    ({"positions": [[0, 0, 0]]}, "positions"),
    ({"normals": None}, "together"),
    ({"schema": "gmctl.quality/1"}, "gmctl.outcome/1"),
])
def test_bad_records_are_refused(record, box, change, words):
    with pytest.raises(InputError, match=words):
        picture_from_record({**record, **change}, box)


def test_grid_is_the_pictures_in_rows(renderer, record, box):
    settings = RenderSettings(width=120, height=90, views=1)
    pictures = [picture_from_record({**record, "index": k}, box) for k in range(3)]
    with GraspRenderer(settings) as small:
        sheet = render_grid(pictures, columns=2, renderer=small)
        cell_h, cell_w = settings.band + 90, 120
        assert sheet.shape == (2 * cell_h + 4, 2 * cell_w + 4, 3)
        for k, picture in enumerate(pictures):
            r, c = divmod(k, 2)
            cell = sheet[r * (cell_h + 4):r * (cell_h + 4) + cell_h, c * (cell_w + 4):c * (cell_w + 4) + cell_w]
            assert np.array_equal(cell, small.render(picture).image)
        assert np.all(sheet[cell_h + 4:, cell_w + 4:] == 255)   # the empty fourth cell
    with pytest.raises(InputError, match="no grasps"):
        render_grid([], settings)


def test_write_png_refuses_an_existing_file(tmp_path):
    image = np.zeros((4, 5, 3), np.uint8)
    path = write_png(image, tmp_path / "a.png")
    assert np.array_equal(np.asarray(Image.open(path)), image)
    with pytest.raises(InputError, match="exists"):
        write_png(image + 1, path)
    write_png(image + 1, path, overwrite=True)
    assert np.asarray(Image.open(path))[0, 0, 0] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]   # no temporary file left
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask        # an ordinary file, not a 0600 temporary


# ---------------------------------------------------------------------- CLI
def ndjson(*records):
    return "".join(json.dumps(r) + "\n" for r in records)


def png(path):
    return np.asarray(Image.open(path).convert("RGB"))


def hand_and_object_fractions(image):
    hand = np.mean(colour_distance(image, HAND_COLOUR) < 0.04)
    obj = np.mean(colour_distance(image, OBJECT_COLOUR) < 0.04)
    return hand, obj


def test_cli_sheet_of_two_grasps(tmp_path, record):
    out = tmp_path / "grasps.png"
    result = run_cli(["render", "-o", out, "--size", "200x150", "--views", "1"],
                     input=ndjson(record, {**record, "index": 1}))
    assert result.exit_code == 0, result.stderr
    summary = result.json()
    validate(summary)
    assert summary["grid"] and summary["grasps"] == 2 and summary["files"][0]["path"] == str(out)
    image = png(out)
    assert image.shape[1] == summary["files"][0]["width"] and image.shape[0] == summary["files"][0]["height"]
    hand, obj = hand_and_object_fractions(image)
    assert hand > 0.02 and obj > 0.01, (hand, obj)


def test_cli_one_file_per_grasp_in_a_folder_and_by_pattern(tmp_path, record):
    records = ndjson(record, {**record, "index": 7})
    result = run_cli(["render", "-", "-o", f"{tmp_path}/shots/", "--size", "160x120", "--views", "2"],
                     input=records)
    assert result.exit_code == 0, result.stderr
    files = result.json()["files"]
    assert [f["path"] for f in files] == [str(tmp_path / "shots" / f"grasp-00{n}.png") for n in range(2)]
    assert png(files[0]["path"]).shape[1] == 320
    result = run_cli(["render", "-o", f"{tmp_path}/g{{index}}.png", "--size", "160x120"], input=records)
    assert result.exit_code == 0, result.stderr
    assert sorted(p.name for p in tmp_path.glob("g*.png")) == ["g0.png", "g7.png"]


def test_cli_object_alone(tmp_path):
    out = tmp_path / "jug.png"
    result = run_cli(["render", "--object", "jug", "-o", out, "--size", "200x150", "--views", "1"])
    assert result.exit_code == 0, result.stderr
    assert result.json()["object_only"] and result.json()["grasps"] == 0
    hand, obj = hand_and_object_fractions(png(out))
    assert hand < 0.001 and obj > 0.1, (hand, obj)


def test_cli_existing_output_is_refused_unless_force(tmp_path, record):
    out = tmp_path / "a.png"
    out.write_bytes(b"keep")
    result = run_cli(["render", "-o", out], input=ndjson(record))
    assert_clean_error(result, EXIT_INPUT, "exists", "--force")
    assert out.read_bytes() == b"keep"
    result = run_cli(["render", "-o", out, "--force", "--size", "100x80"], input=ndjson(record))
    assert result.exit_code == 0, result.stderr
    assert png(out).shape == (RenderSettings(height=80).band + 80, 200, 3)


@pytest.mark.parametrize("text, code, words", [
    ("", EXIT_FAILURE, "no grasp records"),   # as execute: a broken upstream stage is noticed
    ("GOOD\n{broken\n", EXIT_INPUT, "line 2"),
    ("{\"schema\": \"gmctl.grasp/1\", \"object\": {\"name\": \"teapot\"}, \"joints\": [0,0,0,0,0,0,0], "
     "\"pose\": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}\n", EXIT_INPUT, "teapot"),
])
def test_cli_bad_input_writes_nothing(tmp_path, record, text, code, words):
    out = tmp_path / "x.png"
    result = run_cli(["render", "-o", out], input=text.replace("GOOD", json.dumps(record)))
    assert_clean_error(result, code, words)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_cli_unwritable_output(tmp_path, record):
    result = run_cli(["render", "-o", tmp_path / "missing" / "x.png"], input=ndjson(record))
    assert_clean_error(result, EXIT_INPUT, "does not exist")


@pytest.mark.parametrize("args, words", [
    (["--size", "big"], "WIDTHxHEIGHT"),
    (["--size", "8x8"], "outside"),
    (["--views", "4"], "views"),
    (["-o", "x.jpg"], ".png"),
    (["--grid", "-o", "dir/"], "--grid"),
])
def test_cli_usage_errors(tmp_path, record, args, words):
    base = ["render"] + (["-o", str(tmp_path / "x.png")] if "-o" not in args else [])
    result = run_cli(base + args, input=ndjson(record))
    assert_clean_error(result, EXIT_USAGE, words)


@pytest.mark.slow
def test_cli_plan_then_render_and_export(tmp_path):
    """``gmctl plan --object box -n 2 | gmctl render -o grasps.png`` (and ``| gmctl export``) on a small store."""
    store = tmp_path / "store"
    made = run_cli(["dream", "--store", store, "--samples", "3000", "--trees", "3", "--depth", "6", "--json"])
    assert made.exit_code == 0, made.stderr
    planned = run_cli(["plan", "--object", "box", "-n", "2", "--store", store])
    assert planned.exit_code in (0, 1), planned.stderr
    out = tmp_path / "grasps.png"
    result = run_cli(["render", "-o", out, "--size", "200x150"], input=planned.stdout)
    assert result.exit_code == 0, result.stderr
    hand, obj = hand_and_object_fractions(png(out))
    assert hand > 0.02 and obj > 0.01
    for record in planned.ndjson():
        picture = picture_from_record(record, load_object("box"))
        fingertips = (np.array(record["pose"]) @ np.c_[forward_kinematics(record["joints"])[0], np.ones(3)].T).T
        # the record's contacts are where its fingertips are (2 mm when valid): the markers sit at the tips
        if record["valid"]:
            assert np.max(np.linalg.norm(fingertips[:, :3] - picture.positions, axis=1)) < 0.01
        validate(record)
        assert record["joint_names"] == list(JOINT_NAMES)
    exported = run_cli(["export", "--format", "moveit"], input=planned.stdout)
    assert exported.exit_code == 0, exported.stderr
    for record, out in zip(planned.ndjson(), exported.ndjson(), strict=True):
        positions = out["grasp"]["grasp_posture"]["points"][0]["positions"]
        assert positions[0] == record["joints"][0] and positions[1] == record["joints"][3]   # knuckle, thumb


def test_an_object_on_a_table_is_drawn_on_it_from_above(renderer):
    from gmctl.objects import load_object
    from gmctl.sim.render import LABEL_TABLE, TABLE_COLOUR, object_picture
    from gmctl.sim.support import SupportSettings, support_for

    jug = load_object("jug")
    support = support_for(jug, SupportSettings(pose_index=0))
    on_table = renderer.render(object_picture(jug, support))
    free = renderer.render(object_picture(jug))
    for view in free.views:
        assert not np.any(view.labels == LABEL_TABLE)  # free space: no table
    for view in on_table.views:
        table = view.labels == LABEL_TABLE
        assert 0.05 < table.mean() and np.mean(view.labels == LABEL_OBJECT) > 0.1  # the table does not hide it
        assert np.median(colour_distance(view.rgb[table], TABLE_COLOUR)) < 0.15
        # the camera is above the table: the table is seen under the object, not in front of it
        rows_object = np.nonzero(view.labels == LABEL_OBJECT)[0]
        rows_table = np.nonzero(table)[0]
        assert np.median(rows_table) > np.median(rows_object)


def test_a_record_planned_on_a_table_shows_its_table(renderer, record, box):
    from gmctl.sim.render import LABEL_TABLE
    from gmctl.sim.support import SupportSettings, support_for

    support = support_for(box, SupportSettings())
    with_table = picture_from_record({**record, "support": support.to_record()}, box)
    assert with_table.support is not None and "on a table" in with_table.caption
    assert any(np.any(v.labels == LABEL_TABLE) for v in renderer.render(with_table).views)
