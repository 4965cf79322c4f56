"""``gmctl store`` as library calls: verify a store, list its generations, describe it, clean it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gmctl.store import Store, describe_store, verify_store
from gmctl.store.generations import GenerationInfo
from gmctl.store.layout import require_store_folder
from gmctl.store.verify import VerifyReport

STORE_LOG_SCHEMA = "gmctl.store_log/1"
STORE_CLEAN_SCHEMA = "gmctl.store_clean/1"


def check_store(store_dir: str | Path) -> VerifyReport:
    """Every file of the store checked (schema versions, checksums, datasets, lineage); never raises
    for damage: the report lists it (``report.sound`` is False on any error; warnings allowed)."""
    return verify_store(store_dir)


def log_record(generation: GenerationInfo) -> dict:
    """The ``gmctl.store_log/1`` record of one generation (read from its attributes only)."""
    stats = generation.stats or {}

    def number(name: str, kind: type) -> Any:
        value = stats.get(name)
        return kind(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None

    return {"schema": STORE_LOG_SCHEMA, "generation": generation.index, "parent": generation.parent,
            "created": generation.created, "samples": generation.n_samples,
            "experiences": generation.n_experiences, "batches": len(generation.consumed),
            "new_samples": number("new_samples", int), "components": number("components", int),
            "holdout_error_m": number("holdout_error_m", float),
            "kdtree_holdout_error_m": number("kdtree_holdout_error_m", float),
            "seed": generation.seed, "sha256": generation.sha256, "path": str(generation.path)}


def store_log(store_dir: str | Path) -> list[dict]:
    """The ``gmctl.store_log/1`` records of the store's generations, oldest first.

    Raises
    ------
    StoreError
        ``store_dir`` is not an existing folder.
    """
    require_store_folder(store_dir)
    return [log_record(generation) for generation in Store(store_dir).generations()]


def describe(store_dir: str | Path) -> dict:
    """The store's files, groups, datasets and attributes (``schemas/gmctl.store.v1.json``)."""
    return describe_store(store_dir)


def clean_store(store_dir: str | Path, wait_s: float = 0.0, cache: bool = False) -> dict:
    """Delete leftovers of interrupted writes whose writer is gone (and the cache with ``cache``).

    Takes the writer lock for up to ``wait_s`` seconds (``LockedError`` while a dream or a
    training holds it). Returns the ``gmctl.store_clean/1`` record listing the removed files.
    """
    require_store_folder(store_dir)
    store = Store(store_dir)
    with store.lock(timeout=wait_s):
        removed = store.clean(cache=cache)
    return {"schema": STORE_CLEAN_SCHEMA, "store": str(store_dir), "removed": [str(path) for path in removed]}


__all__ = ["STORE_CLEAN_SCHEMA", "STORE_LOG_SCHEMA", "check_store", "clean_store", "describe", "log_record",
           "store_log"]
