"""The schemas folder: every schema is valid JSON Schema, and every record name the code
prints on stdout has a schema file."""

from __future__ import annotations

import json
import re
from pathlib import Path

import jsonschema
import pytest

from gmctl.schemas import SCHEMA_DIR, schema_path, validate
from gmctl.workflow.hand import fk_record

ROOT = Path(__file__).resolve().parent.parent
#: Names that label HDF5 files (described together by gmctl.store/1), not JSON records.
FILE_SCHEMAS = {"gmctl.generation/1", "gmctl.experiences/1", "gmctl.rstar/1", "gmctl.cache/1",
                "gmctl.evaluations/1"}


@pytest.mark.parametrize("path", sorted(SCHEMA_DIR.glob("*.json")), ids=lambda p: p.name)
def test_schema_is_valid_json_schema(path):
    schema = json.loads(path.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    base, version = path.name.removesuffix(".json").rsplit(".v", 1)
    assert base.startswith("gmctl.") and version.isdigit()


def _record_names():
    names = set()
    for source in (ROOT / "gmctl").rglob("*.py"):
        for match in re.finditer(r'"schema":\s*"(gmctl\.[a-z_]+/\d+)"', source.read_text()):
            names.add(match.group(1))
        for match in re.finditer(r'_SCHEMA\s*=\s*"(gmctl\.[a-z_]+/\d+)"', source.read_text()):
            names.add(match.group(1))
    return sorted(names - FILE_SCHEMAS)


@pytest.mark.parametrize("name", _record_names())
def test_every_record_name_has_a_schema(name):
    assert schema_path(name).is_file(), f"{name} is printed but {schema_path(name).name} is missing"



@pytest.mark.parametrize("change", [{}, {"joints": [0.0] * 6}, {"self_collision": "no"}, {"positions": None}],
                         ids=["valid", "short", "type", "null"])
def test_validate_passes_and_fails_as_jsonschema_validate(change):
    """gmctl.schemas.validate (the schema checked once, its validator cached) passes and fails as
    jsonschema.validate does, with the same message, also when its validator comes from the cache."""
    record = {**fk_record([0.0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]), **change}
    schema = json.loads(schema_path(record["schema"]).read_text())
    messages = []
    for check in (lambda r: jsonschema.validate(r, schema), validate, validate):
        try:
            check(record)
            messages.append(None)
        except jsonschema.ValidationError as error:
            messages.append(error.message)
    assert messages == [messages[0]] * 3
    assert (messages[0] is None) == (not change), messages
