"""The JSON Schema of the store layout (``gmctl.store/1``), generated from :mod:`gmctl.store.layout`.

``schemas/gmctl.store.v1.json`` is the output of :func:`store_schema`; the layout in code is
the one source, and ``tests/test_layout_schema.py`` fails when the file on disk is stale.
Regenerate it with::

    make schemas                                  # or
    python -m gmctl.store.layout_schema --write
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any, cast

from gmctl.schemas import schema_path
from gmctl.store.atomic import TEMP_PREFIX
from gmctl.store.layout import (
    ATTRIBUTE_CONSTRAINTS,
    ATTRIBUTE_DESCRIPTIONS,
    COMMON_ATTRIBUTE_PATTERNS,
    COMMON_ATTRIBUTES,
    DATASET_DESCRIPTIONS,
    DATASETS_NOTES,
    EXPECTED,
    FILE_DESCRIPTIONS,
    FILE_NAME_PATTERNS,
    FOLDER_OF,
    FOLDERS,
    LOCK_NAME,
    SIZE_MEANINGS,
)

#: The versioned name of the layout document (what ``gmctl store describe`` prints).
STORE_SCHEMA = "gmctl.store/1"

# JSON Schema of an HDF5 dtype kind of the layout ("f", "iu", "O")
_DTYPE_SCHEMAS = {"f": {"type": "string", "pattern": "^float"},
                  "iu": {"type": "string", "pattern": "^u?int"},
                  "O": {"const": "string"}}
_ATTRIBUTE_TYPES = {"int": "integer", "str": "string", "json": "string"}  # JSON attributes are text


def definition_name(schema: str) -> str:
    """The ``$defs`` entry of a kind of file: ``gmctl.generation/1`` -> ``generationFile``."""
    return schema.partition("/")[0].removeprefix("gmctl.") + "File"


def _portable(pattern: str) -> str:
    # \d is Unicode-aware in Python and ASCII in ECMA regexes: the layout means ASCII digits;
    # capture groups (which the code reads) are no part of the pattern's meaning
    return re.sub(r"\(([^()|]*)\)", r"\1", pattern.replace(r"\d", "[0-9]"))


def _shape_text(shape: tuple) -> str:
    inner = ", ".join(str(size) for size in shape)
    return f"shape ({inner},)" if len(shape) == 1 else f"shape ({inner})"


def _dataset_schema(schema: str, name: str, kinds: str, shape: tuple) -> dict:
    try:
        meaning = DATASET_DESCRIPTIONS[schema][name]
    except KeyError:
        raise KeyError(f"dataset {name} of {schema} has no entry in layout.DATASET_DESCRIPTIONS") from None
    shape_schema: dict = {"type": "array"}
    if shape:
        shape_schema["prefixItems"] = [{"const": size} if isinstance(size, int)
                                       else {"type": "integer", "minimum": 0} for size in shape]
    shape_schema.update(minItems=len(shape), maxItems=len(shape))
    described = f"{meaning}; {_shape_text(shape)}" if shape else f"{meaning} (a scalar)"
    return {"description": described, "type": "object",
            "required": ["dtype", "shape"],
            "properties": {"dtype": dict(_DTYPE_SCHEMAS[kinds]), "shape": shape_schema}}


def _attributes_schema(schema: str, attributes: dict) -> dict:
    properties: dict = {"schema": {"const": schema, "description": COMMON_ATTRIBUTES["schema"]}}
    for name, meaning in COMMON_ATTRIBUTES.items():
        if name != "schema":
            properties[name] = {"type": "string", **({"pattern": COMMON_ATTRIBUTE_PATTERNS[name]}
                                                     if name in COMMON_ATTRIBUTE_PATTERNS else {}),
                                "description": meaning}
    for name, kind in attributes.items():
        try:
            meaning = ATTRIBUTE_DESCRIPTIONS[schema][name]
        except KeyError:
            raise KeyError(f"attribute {name} of {schema} has no entry in layout.ATTRIBUTE_DESCRIPTIONS") from None
        properties[name] = {"type": _ATTRIBUTE_TYPES[kind], **_constraints(schema, name),
                            "description": meaning}
    return {"type": "object", "required": [*COMMON_ATTRIBUTES, *attributes], "properties": properties}


def _expected() -> dict[str, Any]:
    """``layout.EXPECTED`` as the nested dicts and tuples it is (typed for mypy)."""
    return cast("dict[str, Any]", EXPECTED)


def _constraints(schema: str, name: str) -> dict:
    """JSON Schema keywords that narrow attribute ``name`` of ``schema`` (may be none)."""
    return dict(cast("dict[str, dict[str, dict]]", ATTRIBUTE_CONSTRAINTS).get(schema, {}).get(name, {}))


def _file_schema(schema: str) -> dict:
    datasets, groups, attributes = _expected()[schema]
    groups_schema: dict = {"type": "array", "items": {"type": "string"}}
    if groups:
        groups_schema["allOf"] = [{"contains": {"const": group}} for group in groups]
    datasets_schema: dict = {
        "type": "object", "required": list(datasets),
        "properties": {name: _dataset_schema(schema, name, kinds, shape)
                       for name, (kinds, shape) in datasets.items()},
        "additionalProperties": {"$ref": "#/$defs/dataset"},
    }
    if schema in DATASETS_NOTES:
        datasets_schema["description"] = DATASETS_NOTES[schema]
    path_pattern = f"/{FOLDER_OF[schema]}/" + _portable(FILE_NAME_PATTERNS[schema]).removeprefix("^")
    return {"description": FILE_DESCRIPTIONS[schema], "type": "object",
            "properties": {"path": {"type": "string", "pattern": path_pattern},
                           "attributes": _attributes_schema(schema, attributes),
                           "groups": groups_schema, "datasets": datasets_schema}}


def _sizes_used() -> list[str]:
    sizes: list[str] = []
    for datasets, _, _ in _expected().values():
        for _, shape in datasets.values():
            sizes += [size for size in shape if isinstance(size, str) and size not in sizes]
    return sizes


def store_schema() -> dict:
    """The JSON Schema (draft 2020-12) of the layout document, built from :mod:`gmctl.store.layout`.

    Returns
    -------
    dict
        The document written to ``schemas/gmctl.store.v1.json``: per kind of file its path
        pattern, attributes (common and own), groups and datasets (dtype kind, shape with
        symbolic sizes).

    Raises
    ------
    KeyError
        A dataset, attribute or size of the layout has no description.
    """
    missing = [size for size in _sizes_used() if size not in SIZE_MEANINGS]
    if missing:
        raise KeyError(f"sizes {missing} have no entry in layout.SIZE_MEANINGS")
    sizes = ", ".join(f"{size} {SIZE_MEANINGS[size]}" for size in _sizes_used())
    folders = ", ".join(f"{folder}/" for folder in FOLDERS)
    *first, last = COMMON_ATTRIBUTES
    common = f"{', '.join(first)} and {last}"
    description = (
        f"The on-disk layout of a gmctl store as a JSON document (what `gmctl store describe` prints): a "
        f"folder STORE with {folders} and the writer lock file {LOCK_NAME} (JSON of the holder: pid, host, "
        f"command, since). Every file is HDF5, written to a {TEMP_PREFIX}* name and renamed; its attributes "
        f"{common} (sha256 over every group and dataset sorted by path: path, dtype, shape, "
        f"bytes; and every attribute but {last}) are always present. Sizes: {sizes}.")
    kinds = list(EXPECTED)
    definitions: dict = {"dataset": {
        "type": "object", "required": ["dtype", "shape"],
        "properties": {"dtype": {"type": "string"},
                       "shape": {"type": "array", "items": {"type": "integer", "minimum": 0}}}}}
    definitions.update({definition_name(kind): _file_schema(kind) for kind in kinds})
    definitions["file"] = {
        "type": "object", "required": ["path", "schema", "attributes", "groups", "datasets"],
        "properties": {"path": {"type": "string"}, "schema": {"enum": kinds}, "attributes": {"type": "object"},
                       "groups": {"type": "array"}, "datasets": {"type": "object"}},
        "allOf": [{"if": {"properties": {"schema": {"const": kind}}},
                   "then": {"$ref": f"#/$defs/{definition_name(kind)}"}} for kind in kinds],
    }
    base, _, version = STORE_SCHEMA.partition("/")
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"https://gmctl.invalid/schemas/{base}.v{version}.json",
        "title": f"gmctl store layout ({STORE_SCHEMA})",
        "description": description,
        "type": "object", "required": ["schema", "store", "files"], "additionalProperties": False,
        "properties": {"schema": {"const": STORE_SCHEMA},
                       "store": {"type": "string", "description": "the store folder"},
                       "files": {"type": "array", "items": {"$ref": "#/$defs/file"}}},
        "$defs": definitions,
    }


def schema_text() -> str:
    """:func:`store_schema` as the text of the file (2-space indents, a final newline)."""
    return json.dumps(store_schema(), indent=2, ensure_ascii=False) + "\n"


def schema_file() -> Path:
    """``schemas/gmctl.store.v1.json`` of this checkout (through ``gmctl/schema_files``)."""
    return Path(str(schema_path(STORE_SCHEMA)))


def main(argv: list[str] | None = None) -> int:
    """``python -m gmctl.store.layout_schema [--write | --check]``; prints the schema by default."""
    parser = argparse.ArgumentParser(prog="python -m gmctl.store.layout_schema",
                                     description="The JSON Schema of the store layout, from gmctl.store.layout.")
    action = parser.add_mutually_exclusive_group()
    action.add_argument("--write", action="store_true", help=f"write it to {schema_file()}")
    action.add_argument("--check", action="store_true", help="exit 1 if the file on disk differs")
    args = parser.parse_args(argv)
    text = schema_text()
    if args.write:
        schema_file().write_text(text, encoding="utf-8")
        print(f"wrote {schema_file()}", file=sys.stderr)
    elif args.check:
        if schema_file().read_text(encoding="utf-8") != text:
            print(f"{schema_file()} is stale; regenerate it with make schemas", file=sys.stderr)
            return 1
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
