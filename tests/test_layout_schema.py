"""schemas/gmctl.store.v1.json is generated from gmctl.store.layout: the file on disk must be current."""

from __future__ import annotations

import copy
import json

import jsonschema
import pytest

from gmctl.schemas import load_schema
from gmctl.store import layout
from gmctl.store.layout_schema import definition_name, main, schema_file, schema_text, store_schema


def test_the_schema_file_is_the_generated_one():
    on_disk = schema_file().read_text(encoding="utf-8")
    assert on_disk == schema_text(), (
        f"{schema_file()} is stale: the store layout in gmctl/store/layout.py changed; "
        "regenerate the file with `make schemas` (python -m gmctl.store.layout_schema --write) and commit it")
    assert json.loads(on_disk) == load_schema("gmctl.store/1")


def test_every_kind_of_file_follows_the_layout_in_code():
    schema = store_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$defs"]["file"]["properties"]["schema"]["enum"] == list(layout.EXPECTED)
    for kind, (datasets, groups, attributes) in layout.EXPECTED.items():
        spec = schema["$defs"][definition_name(kind)]["properties"]
        assert spec["datasets"]["required"] == list(datasets)
        for name, (_, shape) in datasets.items():
            shape_spec = spec["datasets"]["properties"][name]["properties"]["shape"]
            assert shape_spec["minItems"] == shape_spec["maxItems"] == len(shape)
            fixed = [item.get("const") for item in shape_spec.get("prefixItems", [])]
            assert fixed == [size if isinstance(size, int) else None for size in shape]
        assert spec["attributes"]["required"] == [*layout.COMMON_ATTRIBUTES, *attributes]
        assert spec["groups"].get("allOf", []) == [{"contains": {"const": g}} for g in groups]
        assert f"/{layout.FOLDER_OF[kind]}/" in spec["path"]["pattern"]


def _document(**file_fields) -> dict:
    base = {"path": "/s/generations/gen-000003.h5", "schema": "gmctl.generation/1",
            "attributes": {"schema": "gmctl.generation/1", "gmctl_version": "0.1", "created": "2026-01-01T00:00:00Z",
                           "content_sha256": "0" * 64, "generation": 3, "parent": 2, "parent_sha256": "a",
                           "seed": 0, "params": "{}", "consumed_batches": "[]", "stats": "{}"},
            "groups": ["forest", "gmm"],
            "datasets": {name: {"dtype": "string" if kinds == "O" else "float64" if kinds == "f" else "int64",
                                "shape": [5 if isinstance(size, str) else size for size in shape]}
                         for name, (kinds, shape) in layout.GENERATION_DATASETS.items()}}
    base.update(file_fields)
    return {"schema": "gmctl.store/1", "store": "/s", "files": [base]}


def test_the_generated_schema_accepts_a_sound_file_and_refuses_broken_ones():
    validator = jsonschema.Draft202012Validator(store_schema())
    sound = _document()
    assert not list(validator.iter_errors(sound))
    broken = {
        "a missing dataset": lambda d: d["datasets"].pop("gmm/means"),
        "a wrong fixed size": lambda d: d["datasets"]["gmm/means"].update(shape=[5, 6]),
        "an integer sample array": lambda d: d["datasets"]["manifold/samples"].update(dtype="int64"),
        "a missing group": lambda d: d.update(groups=["gmm"]),
        "a missing attribute": lambda d: d["attributes"].pop("parent_sha256"),
        "a misnamed file": lambda d: d.update(path="/s/generations/gen-3.h5"),
        "a bad checksum text": lambda d: d["attributes"].update(content_sha256="xyz"),
    }
    for what, damage in broken.items():
        document = copy.deepcopy(sound)
        damage(document["files"][0])
        assert list(validator.iter_errors(document)), f"{what} was accepted"


def test_a_layout_entry_without_a_description_is_refused(monkeypatch):
    datasets = dict(layout.GENERATION_DATASETS, **{"extra/x": ("f", ("N",))})
    expected = dict(layout.EXPECTED)
    expected[layout.GENERATION_SCHEMA] = (datasets, layout.GENERATION_GROUPS, layout.GENERATION_ATTRIBUTES)
    monkeypatch.setattr("gmctl.store.layout_schema.EXPECTED", expected)
    with pytest.raises(KeyError, match="extra/x of gmctl.generation/1 has no entry in layout.DATASET_DESCRIPTIONS"):
        store_schema()


def test_check_reports_a_stale_file(monkeypatch, tmp_path, capsys):
    stale = tmp_path / "gmctl.store.v1.json"
    stale.write_text(schema_text().replace("GMM weights", "weights"), encoding="utf-8")
    monkeypatch.setattr("gmctl.store.layout_schema.schema_file", lambda: stale)
    assert main(["--check"]) == 1
    assert "is stale; regenerate it with make schemas" in capsys.readouterr().err
    assert main(["--write"]) == 0
    assert stale.read_text(encoding="utf-8") == schema_text()
    assert main(["--check"]) == 0
