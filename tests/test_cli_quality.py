"""``gmctl quality`` and the contact record parser it shares with ``gmctl ik``."""

import json

import numpy as np
import pytest
from helpers import assert_clean_error

from gmctl.errors import EXIT_INPUT, EXIT_USAGE, InputError
from gmctl.grasp.quality import DEFAULT_EDGES, DEFAULT_MU, ferrari_canny
from gmctl.records.contacts import parse_contact_record
from gmctl.schemas import validate

S3 = np.sqrt(3) / 2
NORMALS = [[1.0, 0, 0], [-0.5, S3, 0], [-0.5, -S3, 0]]


def _record(**changes):
    radius = 0.035
    record = {"schema": "gmctl.contacts/1",
              "positions": [[radius * v for v in row] for row in NORMALS],
              "normals": [list(row) for row in NORMALS],
              "center": [0.0, 0.0, 0.0]}
    record.update(changes)
    return {k: v for k, v in record.items() if v is not None}


def _run(cli, record, *args):
    text = record if isinstance(record, str) else json.dumps(record)
    return cli(["quality", *args], input=text)


# ------------------------------------------------------------------ parser
def test_parse_center_record_defaults():
    contacts = parse_contact_record(_record(normals=[[2.0, 0, 0], [-0.5, S3, 0], [-0.5, -S3, 0]]))
    assert contacts.positions.shape == (3, 3) and contacts.normals.shape == (3, 3)
    np.testing.assert_allclose(np.linalg.norm(contacts.normals, axis=1), 1.0)
    assert contacts.torque_scale == pytest.approx(0.035)      # largest centre-to-contact distance
    assert contacts.mu is None and contacts.object_name is None
    validate(_record(), "gmctl.contacts/1")


def test_parse_optional_fields():
    contacts = parse_contact_record(_record(mu=0.4, torque_scale=0.1, center=[0.0, 0.0, 0.01]))
    assert contacts.mu == 0.4 and contacts.torque_scale == 0.1
    np.testing.assert_allclose(contacts.center, [0, 0, 0.01])


def test_parse_object_record_takes_centre_and_scale_from_the_mesh():
    from gmctl.objects import load_object

    ball = load_object("ball")
    contacts = parse_contact_record(_record(center=None, object="ball"))
    assert contacts.object_name == "ball"
    np.testing.assert_allclose(contacts.center, ball.center_mass)
    assert contacts.torque_scale == pytest.approx(ball.torque_scale)


@pytest.mark.parametrize("changes, words", [
    ({"positions": None}, "no 'positions'"),
    ({"normals": None}, "no 'normals'"),
    ({"positions": [[0, 0, 0], [1, 0, 0]]}, "got 2 rows"),
    ({"positions": [[0, 0, 0], [1, 0, 0], [0, 1]]}, "row 2 has 2 numbers"),
    ({"positions": "abc"}, "3 rows of 3 numbers"),
    ({"normals": [[1, 0, 0], [0, "a", 0], [0, 0, 1]]}, "normals[1][1] must be a number"),
    ({"normals": [[1, 0, 0], [0, True, 0], [0, 0, 1]]}, "must be a number"),
    ({"positions": [[0, 0, float("nan")], [1, 0, 0], [0, 1, 0]]}, "finite"),
    ({"normals": [[1, 0, 0], [0, 0, 0], [0, 0, 1]]}, "row 1 has zero length"),
    ({"mu": 0}, "mu must be positive"),
    ({"mu": -1.0}, "mu must be positive"),
    ({"mu": "high"}, "mu must be a number"),
    ({"torque_scale": 0.0}, "torque_scale must be positive"),
    ({"center": None}, "neither of 'object' and 'center'"),
    ({"object": "ball"}, "both of 'object' and 'center'"),
    ({"center": [0, 0]}, "center must be 3 numbers"),
    ({"center": None, "object": 7}, "object must be"),
    ({"center": None, "object": "no_such_object"}, "unknown object"),
    ({"positions": [[0, 0, 0]] * 3}, "give torque_scale"),
])
def test_parse_errors(changes, words):
    with pytest.raises(InputError) as caught:
        parse_contact_record(_record(**changes))
    message = str(caught.value)
    assert words.lower() in message.lower()
    assert "\n" not in message


def test_parse_refuses_non_object():
    with pytest.raises(InputError, match="JSON object"):
        parse_contact_record([1, 2, 3])


# --------------------------------------------------------------------- CLI
def test_cli_quality_record(cli, tmp_path):
    path = tmp_path / "contacts.json"
    path.write_text(json.dumps(_record()))
    result = cli(["quality", str(path)])
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["schema"] == "gmctl.quality/1"
    assert record["force_closure"] is True and record["q1"] > 0
    assert record["mu"] == DEFAULT_MU and record["edges"] == DEFAULT_EDGES
    assert record["object"] is None
    contacts = parse_contact_record(_record())
    assert record["q1"] == pytest.approx(ferrari_canny(contacts.positions, contacts.normals,
                                                       contacts.center, contacts.torque_scale))
    assert record["code"][:3] == pytest.approx([0.035 * np.sqrt(3)] * 3)
    assert record["radius"] == pytest.approx(0.0, abs=1e-12)
    assert len(result.stdout.splitlines()) == 1


def test_cli_reads_stdin_and_options_override(cli):
    default = _run(cli, _record(mu=0.5)).json()
    assert default["mu"] == 0.5
    overridden = _run(cli, _record(mu=0.5), "--mu", "0.2", "--edges", "12").json()
    validate(overridden)
    assert overridden["mu"] == 0.2 and overridden["edges"] == 12
    assert overridden["q1"] < default["q1"]


def test_cli_object_record(cli):
    result = _run(cli, _record(center=None, object="ball"), "-")
    assert result.exit_code == 0, result.stderr
    record = result.json()
    validate(record)
    assert record["object"] == "ball" and record["force_closure"] is True


def test_cli_no_force_closure(cli):
    face = _record(positions=[[0.01, 0, 0.03], [-0.01, 0.01, 0.03], [0, -0.01, 0.03]],
                   normals=[[0, 0, 1]] * 3)
    record = _run(cli, face).json()
    validate(record)
    assert record["q1"] == 0.0 and record["force_closure"] is False


@pytest.mark.parametrize("text, words", [
    ('{"positions": [[0, 0, 0]', "malformed JSON"),
    ("[1, 2, 3]", "expected a JSON object"),
    (json.dumps(_record(positions=[[0, 0, 0], [1, 0, 0]])), "got 2 rows"),
    (json.dumps(_record(normals=[[1, 0, 0], [0, 0, 0], [0, 0, 1]])), "zero length"),
    (json.dumps(_record(mu=-1)), "mu must be positive"),
    (json.dumps(_record(object="ball")), "exactly one"),
    (json.dumps(_record(positions=None)), "positions"),
])
def test_cli_bad_input_exits_3(cli, text, words):
    assert_clean_error(_run(cli, text), EXIT_INPUT, words)


def test_cli_missing_file_exits_3(cli, tmp_path):
    assert_clean_error(cli(["quality", str(tmp_path / "nope.json")]), EXIT_INPUT, "not found")


def test_cli_bad_option_is_usage_error(cli):
    result = _run(cli, _record(), "--edges", "2")
    assert_clean_error(result, EXIT_USAGE, "edges")


def test_cli_help_has_example(cli):
    result = cli(["quality", "--help"])
    assert result.exit_code == 0
    assert "gmctl quality" in result.stdout and "Examples:" in result.stdout


def test_a_byte_order_mark_is_ignored_on_stdin_and_in_files(cli, tmp_path):
    """Notepad and PowerShell start a UTF-8 file with a byte order mark; RFC 8259 lets a reader
    ignore it: one record and NDJSON read as without it."""
    records = [_record(), _record(mu=0.3)]
    alone = [_run(cli, record).json() for record in records]
    for text, expected in ((json.dumps(records[0]), alone[:1]),
                           ("".join(json.dumps(r) + "\n" for r in records), alone)):
        result = _run(cli, "\ufeff" + text)
        assert result.exit_code == 0, result.stderr
        assert [json.loads(line) for line in result.stdout.splitlines()] == expected
        path = tmp_path / "contacts.json"
        path.write_text("\ufeff" + text, encoding="utf-8")
        result = cli(["quality", str(path)])
        assert result.exit_code == 0, result.stderr
        assert [json.loads(line) for line in result.stdout.splitlines()] == expected


def test_cli_reads_ndjson_one_result_a_record_in_order(cli):
    """NDJSON (as plan prints its grasps): one result for each line, each the one that record
    alone gives; a pretty-printed record over several lines is still one record."""
    records = [_record(note="a line separator \u2028 inside a string"), _record(mu=0.3),
               _record(normals=[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])]
    alone = [_run(cli, record).json() for record in records]
    # written raw (not escaped): NDJSON lines end at newlines only
    result = _run(cli, "\n".join(json.dumps(r, ensure_ascii=False) for r in records) + "\n\n")
    assert result.exit_code == 0, result.stderr
    assert [json.loads(line) for line in result.stdout.splitlines()] == alone
    assert _run(cli, json.dumps(records[1], indent=2)).json() == alone[1]


@pytest.mark.parametrize("command", [["quality", "-"], ["ik", "-", "--json"]])
def test_a_mesh_named_by_every_line_is_loaded_once(cli, tmp_path, monkeypatch, command, small_store_template):
    """NDJSON of grasps on one mesh file: the mesh is loaded (and hashed) once, not once a line
    (a fine CAD mesh costs a quarter of a second to load)."""
    from helpers import copy_small_store

    import gmctl.objects.reference as reference
    from gmctl.objects import load_object

    mesh = tmp_path / "part.stl"
    load_object("box").mesh.export(mesh)
    part = load_object(mesh)
    record = _record(center=None, object={"name": part.name, "mesh_hash": part.mesh_hash, "source": str(mesh),
                                          "scale": 1.0})
    loads = []
    monkeypatch.setattr(reference, "load_object", lambda *a, **k: loads.append(a) or load_object(*a, **k))
    store = ["--store", copy_small_store(small_store_template, tmp_path / "store")] if command[0] == "ik" else []
    result = cli([*command, *store], input="".join(json.dumps(record) + "\n" for _ in range(3)))
    assert result.exit_code in (0, 1), result.stderr
    assert len(result.stdout.splitlines()) == 3
    assert loads == [(str(mesh),)]


@pytest.mark.parametrize("bad, words", [("{not json", ["line 2", "malformed JSON"]),
                                        (json.dumps(_record(mu=-1)), ["line 2", "mu must be positive"]),
                                        ("[1, 2]", ["line 2", "expected a JSON object"])])
def test_cli_a_bad_line_of_ndjson_is_named_and_nothing_printed(cli, bad, words):
    result = _run(cli, "\n".join([json.dumps(_record()), bad, json.dumps(_record())]))
    assert_clean_error(result, EXIT_INPUT, *words)
    assert result.stdout == ""
