"""Versioned JSON Schemas of every record gmctl reads or writes.

The schema files live in the top-level ``schemas/`` folder of the checkout; the package
reaches them through ``gmctl/schema_files`` (a link to that folder, shipped in the wheel as
package data) with ``importlib.resources``, so an installed gmctl reads the same files. Each
record printed on stdout carries a ``schema`` field such as ``gmctl.grasp/1``, which names
the file ``schemas/gmctl.grasp.v1.json``.
"""

from __future__ import annotations

import functools
import json
from importlib import resources
from typing import TYPE_CHECKING, Any

import jsonschema

from gmctl.errors import InputError

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

SCHEMA_DIR = resources.files("gmctl") / "schema_files"


def schema_path(name: str) -> Traversable:
    """The schema file (a ``Traversable``) for a versioned name like ``gmctl.grasp/1``."""
    base, _, version = name.partition("/")
    return SCHEMA_DIR / f"{base}.v{version}.json"


@functools.lru_cache(maxsize=None)
def load_schema(name: str) -> dict:
    """Load the JSON Schema for a versioned record name (cached)."""
    return json.loads(schema_path(name).read_text(encoding="utf-8"))


def validate(record: dict, name: str | None = None) -> None:
    """Validate a record against its schema; raise ``jsonschema.ValidationError``.

    Parameters
    ----------
    record : dict or list
        The record. When ``name`` is None it is read from ``record["schema"]``.
    name : str, optional
        Versioned schema name, for records (such as lists) that carry none.
    """
    if name is None:
        name = record["schema"]
    # jsonschema.validate's check and error (the best match), with the schema itself checked once
    # per process rather than once a record (40 ms a record)
    error = jsonschema.exceptions.best_match(_checked_validator(name).iter_errors(record))
    if error is not None:
        raise error


@functools.lru_cache(maxsize=None)
def _checked_validator(name: str) -> Any:
    """The validator of a schema as ``jsonschema.validate`` picks it, the schema checked (cached)."""
    schema = load_schema(name)
    kind = jsonschema.validators.validator_for(schema)
    kind.check_schema(schema)
    return kind(schema)


@functools.lru_cache(maxsize=None)
def _validator(name: str, partial: bool) -> jsonschema.Draft202012Validator:
    schema = load_schema(name)
    if partial:  # the fields given must be right; the ones left out are the reader's business
        schema = _without_required(schema)
    return jsonschema.Draft202012Validator(schema)


def _without_required(node: Any) -> Any:
    """A copy of a schema with every ``required`` list removed (types and ranges kept)."""
    if isinstance(node, dict):
        return {k: _without_required(v) for k, v in node.items() if k != "required"}
    if isinstance(node, list):
        return [_without_required(v) for v in node]
    return node


def check_record(record: dict, name: str, partial: bool = True) -> None:
    """Validate a record that says it is ``name``; a mismatch is bad input, in one line.

    With ``partial`` (default) the record's fields need not all be there (a minimal,
    hand-made record), but each one given must be what the schema says.

    Raises
    ------
    InputError
        The first problem, with the path of the field (e.g. ``positions: 'abc' is not of
        type 'array'``).
    """
    errors = sorted(_validator(name, partial).iter_errors(record), key=lambda e: list(e.absolute_path))
    if errors:
        error = errors[0]
        where = "/".join(str(p) for p in error.absolute_path)
        text = " ".join(str(error.message).split())
        text = text if len(text) <= 160 else text[:157] + "..."
        raise InputError(f"{where + ': ' if where else ''}{text} (the record says it is {name}, "
                         f"see schemas/{name.replace('/', '.v')}.json)")
