"""Versioned JSON Schemas of every record gmctl reads or writes.

The schema files live in the top-level ``schemas/`` folder of the checkout; each
record printed on stdout carries a ``schema`` field such as ``gmctl.grasp/1``,
which names the file ``schemas/gmctl.grasp.v1.json``.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas"


def schema_path(name: str) -> Path:
    """Path of the schema file for a versioned name like ``gmctl.grasp/1``."""
    base, _, version = name.partition("/")
    return SCHEMA_DIR / f"{base}.v{version}.json"


@functools.lru_cache(maxsize=None)
def load_schema(name: str) -> dict:
    """Load the JSON Schema for a versioned record name (cached)."""
    with open(schema_path(name), encoding="utf-8") as fh:
        return json.load(fh)


def validate(record, name: str | None = None) -> None:
    """Validate a record against its schema; raise ``jsonschema.ValidationError``.

    Parameters
    ----------
    record : dict or list
        The record. When ``name`` is None it is read from ``record["schema"]``.
    name : str, optional
        Versioned schema name, for records (such as lists) that carry none.
    """
    import jsonschema

    if name is None:
        name = record["schema"]
    jsonschema.validate(record, load_schema(name))
