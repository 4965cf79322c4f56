"""``gmctl objects``: catalogue, show, export and their one-line errors."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
import trimesh
from helpers import assert_clean_error

from gmctl.errors import EXIT_INPUT
from gmctl.objects import builtin_names, load_object
from gmctl.schemas import validate


def test_catalogue_json_lists_every_object_with_its_dimensions(cli):
    result = cli(["objects", "--json"])
    assert result.exit_code == 0, result.stderr
    records = result.json()
    assert [r["name"] for r in records] == builtin_names()
    for record in records:
        validate(record)
        assert record["schema"] == "gmctl.object/1"
    pen = next(r for r in records if r["name"] == "pen")
    assert pen["dimensions_m"] == {"diameter": 0.012, "length": 0.14}


def test_catalogue_table_is_the_output(cli):
    result = cli(["objects"])
    assert result.exit_code == 0
    assert result.stderr == ""
    for name in builtin_names():
        assert name in result.stdout
    rows = list(csv.reader(io.StringIO(cli(["objects", "--csv"]).stdout)))
    assert rows[0] == ["name", "extents x y z (cm)", "dimensions (cm)", "description"]  # units: CSV has no title
    assert [r[0] for r in rows[1:]] == list(builtin_names())


def test_show_json_validates_and_reports_the_object(cli):
    result = cli(["objects", "show", "jug", "--json"])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    jug = load_object("jug")
    assert record["mesh_hash"] == jug.mesh_hash and record["watertight"] is True
    np.testing.assert_allclose(record["extents_m"], jug.extents)
    assert record["volume_m3"] == pytest.approx(jug.volume)
    assert record["torque_scale"] == pytest.approx(jug.torque_scale)


def test_show_a_user_mesh_with_scale(cli, tmp_path):
    path = tmp_path / "part_mm.stl"
    trimesh.creation.box((40.0, 60.0, 80.0)).export(str(path))
    result = cli(["objects", "show", path, "--scale", "0.001", "--json"])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["source"] == str(path) and record["scale"] == 0.001
    np.testing.assert_allclose(record["extents_m"], (0.04, 0.06, 0.08), atol=1e-7)


def test_show_an_open_mesh_reports_no_volume(cli, tmp_path):
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    path = tmp_path / "open.obj"
    trimesh.Trimesh(box.vertices, box.faces[2:], process=False).export(str(path))
    result = cli(["objects", "show", path, "--json"])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["watertight"] is False and record["volume_m3"] is None


def test_show_table_is_the_output(cli):
    result = cli(["objects", "show", "ball"])
    assert result.exit_code == 0
    assert result.stderr == ""
    assert "watertight" in result.stdout and "torque scale" in result.stdout
    rows = dict(csv.reader(io.StringIO(cli(["objects", "show", "ball", "--csv"]).stdout)))
    assert rows["watertight"] == "true" and len(rows["mesh hash"]) == 64


@pytest.mark.parametrize("extension", ["stl", "obj", "ply"])
def test_export_writes_a_mesh_that_loads_back(cli, tmp_path, extension):
    output = tmp_path / f"rivella.{extension}"
    result = cli(["objects", "export", "rivella", "-o", output])
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    back = load_object(output)
    original = load_object("rivella")
    assert back.watertight
    np.testing.assert_allclose(back.extents, original.extents, atol=1e-6)
    assert back.volume == pytest.approx(original.volume, rel=1e-5)
    assert sorted(p.name for p in tmp_path.iterdir()) == [output.name]  # no temporary left


def test_export_refuses_to_overwrite_without_force(cli, tmp_path):
    output = tmp_path / "mesh.stl"
    output.write_text("keep me")
    result = cli(["objects", "export", "box", "-o", output])
    assert_clean_error(result, EXIT_INPUT, "exists", "--force")
    assert output.read_text() == "keep me"
    result = cli(["objects", "export", "box", "-o", output, "--force", "--json"])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["path"] == str(output)
    np.testing.assert_allclose(load_object(output).extents, (0.05, 0.09, 0.14), atol=1e-6)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mesh.stl"]


def test_a_file_that_appears_while_the_mesh_is_written_is_not_clobbered(cli, tmp_path, monkeypatch):
    """Another program creates the output after gmctl checked for it: the file is linked into place,
    which fails on a taken name (a rename would have replaced the other program's file)."""
    import gmctl.files

    output = tmp_path / "mesh.stl"

    def after_a_writer_appears(step):
        def run(source, target):
            output.write_text("written meanwhile")  # just before the file takes its name
            return step(source, target)
        return run

    for step in ("link", "replace"):
        monkeypatch.setattr(gmctl.files.os, step, after_a_writer_appears(getattr(gmctl.files.os, step)))
    assert_clean_error(cli(["objects", "export", "box", "-o", output]), EXIT_INPUT, "exists", "--force")
    assert output.read_text() == "written meanwhile"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mesh.stl"]  # no temporary file left


def test_export_refuses_unknown_extension_and_missing_folder(cli, tmp_path):
    result = cli(["objects", "export", "box", "-o", tmp_path / "box.step"])
    assert_clean_error(result, EXIT_INPUT, ".step", ".stl")
    result = cli(["objects", "export", "box", "-o", tmp_path / "nowhere" / "box.stl"])
    assert_clean_error(result, EXIT_INPUT, "does not exist")
    assert list(tmp_path.iterdir()) == []


def _tetrahedron(size: float) -> str:
    return (f"v 0 0 0\nv {size} 0 0\nv 0 {size} 0\nv 0 0 {size}\n"
            "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")


@pytest.mark.parametrize("file_name, content, words", [
    ("garbage.stl", np.random.default_rng(0).bytes(400), ["garbage.stl", "stl"]),
    ("garbage.obj", np.random.default_rng(1).bytes(400), ["garbage.obj", "obj"]),
    ("points.obj", "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\n", ["no faces"]),
    ("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 3 4\n", ["non-finite"]),
    ("tiny.obj", _tetrahedron(0.001), ["too small", "--scale"]),
    ("huge.obj", _tetrahedron(150.0), ["too large", "--scale 0.001"]),
])
def test_show_bad_files_exit_3_with_one_line(cli, tmp_path, file_name, content, words):
    path = tmp_path / file_name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    result = cli(["objects", "show", path])
    assert_clean_error(result, EXIT_INPUT, *words)
    assert result.stdout == ""


def test_missing_file_unknown_name_and_bad_scale_exit_3(cli, tmp_path):
    assert_clean_error(cli(["objects", "show", tmp_path / "missing.stl"]), EXIT_INPUT, "not found")
    result = cli(["objects", "show", "teapot"])
    assert_clean_error(result, EXIT_INPUT, "unknown object", "rivella", "path")
    assert_clean_error(cli(["objects", "export", "teapot", "-o", tmp_path / "t.stl"]), EXIT_INPUT,
                       "unknown object")
    # a scale out of range is a wrong command line (README: exit 2)
    assert_clean_error(cli(["objects", "show", "box", "--scale", "0"]), 2, "scale")


def test_tiny_mesh_loads_with_the_suggested_scale(cli, tmp_path):
    path = tmp_path / "tiny.obj"
    path.write_text(_tetrahedron(0.001))
    first = cli(["objects", "show", path])
    suggested = first.stderr.split("--scale ")[-1].split()[0]
    result = cli(["objects", "show", path, "--scale", suggested, "--json"])
    assert result.exit_code == 0, result.stderr
    assert 0.005 <= max(result.json()["extents_m"]) <= 2.0


@pytest.mark.parametrize("args", [["objects"], ["objects", "show"], ["objects", "export"]])
def test_help_has_an_example(cli, args):
    result = cli([*args, "--help"])
    assert result.exit_code == 0
    assert "Example:" in result.stdout and "gmctl objects" in result.stdout
