"""Names and schema versions of the store: folders, file names, datasets, shapes, attributes.

One place that says what a store looks like on disk (``schemas/gmctl.store.v1.json`` is the
same layout as a JSON document)::

    STORE/generations/gen-000000.h5    one per generation, written once, never rewritten
    STORE/experiences/<batch>.h5       immutable experience batches, one per writing process
    STORE/rstar/rstar-000001.h5        R* models, versioned
    STORE/evaluations/<kind>-GGGGGG-<key>.h5   evaluations of generation G by planning, written once
    STORE/cache/<key>.h5               derived data (HFTS hierarchies); may be deleted at any time
    STORE/LOCK                         writer lock (dream, train); holder pid/command inside

Every file carries the attributes of :data:`COMMON_ATTRIBUTES`.
"""

from __future__ import annotations

import re
from pathlib import Path

from gmctl.errors import StoreError
from gmctl.store.atomic import TEMP_PREFIX

GENERATIONS_DIR = "generations"
EXPERIENCES_DIR = "experiences"
RSTAR_DIR = "rstar"
CACHE_DIR = "cache"
EVALUATIONS_DIR = "evaluations"
LOCK_NAME = "LOCK"
FOLDERS = (GENERATIONS_DIR, EXPERIENCES_DIR, RSTAR_DIR, EVALUATIONS_DIR, CACHE_DIR)

#: Schema families and the one version of each this gmctl reads and writes.
GENERATION_SCHEMA = "gmctl.generation/1"
EXPERIENCES_SCHEMA = "gmctl.experiences/1"
RSTAR_SCHEMA = "gmctl.rstar/1"
CACHE_SCHEMA = "gmctl.cache/1"
EVALUATIONS_SCHEMA = "gmctl.evaluations/1"
KNOWN_SCHEMAS = {s.partition("/")[0]: s for s in
                 (GENERATION_SCHEMA, EXPERIENCES_SCHEMA, RSTAR_SCHEMA, CACHE_SCHEMA, EVALUATIONS_SCHEMA)}

#: The folder each kind of file lives in.
FOLDER_OF = {GENERATION_SCHEMA: GENERATIONS_DIR, EXPERIENCES_SCHEMA: EXPERIENCES_DIR,
             RSTAR_SCHEMA: RSTAR_DIR, CACHE_SCHEMA: CACHE_DIR, EVALUATIONS_SCHEMA: EVALUATIONS_DIR}
SCHEMA_OF_FOLDER = {folder: schema for schema, folder in FOLDER_OF.items()}

#: Attributes of every file: name -> meaning.
COMMON_ATTRIBUTES = {
    "schema": "versioned kind of the file, e.g. gmctl.generation/1",
    "gmctl_version": "version of gmctl that wrote it",
    "created": "ISO 8601 UTC time of writing",
    "content_sha256": "sha256 over every dataset (path, dtype, shape, bytes) and every attribute but this one",
}
CHECKSUM_ATTRIBUTE = "content_sha256"

GENERATION_NAME = re.compile(r"^gen-(\d{6,})\.h5$")
RSTAR_NAME = re.compile(r"^rstar-(\d{6,})\.h5$")
#: Kinds of evaluation files: epsilon of R and the kd-tree (Fig. 7, 8), R against R* (Fig. 9, P.5).
EVALUATION_KINDS = ("epsilon", "rstar")
EVALUATION_NAME = re.compile(r"^(epsilon|rstar)-(\d{6,})-([0-9a-f]{12})\.h5$")
#: Experience batch names: UTC time, pid, random suffix (sorting by name sorts by time).
BATCH_NAME = re.compile(r"^\d{8}T\d{6}\.\d{6}Z-\d+-[0-9a-f]{8}$")
#: Cache keys become file names: a safe alphabet only.
CACHE_KEY = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,200}$")


def generation_file_name(index: int) -> str:
    """``gen-000007.h5`` for index 7."""
    return f"gen-{index:06d}.h5"


def rstar_file_name(version: int) -> str:
    """``rstar-000001.h5`` for version 1."""
    return f"rstar-{version:06d}.h5"


def require_store_folder(root) -> Path:
    """``root`` as a Path; a ``StoreError`` when it is not an existing folder (for readers)."""
    root = Path(root)
    if not root.is_dir():
        raise StoreError(f"{root} is not a store (no such folder); pass --store DIR or set GMCTL_STORE")
    return root


def is_temporary(name: str) -> bool:
    """A leftover of an atomic write (``.tmp-*``), which readers ignore."""
    return name.startswith(TEMP_PREFIX)


# Expected datasets per kind: path -> (dtype kind(s), shape with symbolic sizes).
# A symbol must take one value throughout a file; an int is a fixed size.
GENERATION_DATASETS = {
    "manifold/samples": ("f", ("N", 7)),
    "gmm/weights": ("f", ("m",)),
    "gmm/means": ("f", ("m", 7)),
    "gmm/covariances": ("f", ("m", 7, 7)),
    "holdout/joints": ("f", ("H", 7)),
    "baseline/joints": ("f", ("B", 7)),
    "stats/n_r": ("iu", ("n",)),
    "stats/experience_joints": ("f", ("n", 7)),
}
GENERATION_GROUPS = ("forest",)
#: Generation attributes: name -> type ("int", "str", "json").
GENERATION_ATTRIBUTES = {
    "generation": "int", "parent": "int", "parent_sha256": "str", "seed": "int",
    "params": "json", "consumed_batches": "json", "stats": "json",
}

EXPERIENCE_DATASETS = {
    "joints": ("f", ("n", 7)),
    "object": ("O", ("n",)),
    "mesh_hash": ("O", ("n",)),
    "r": ("f", ("n",)),
    "code": ("f", ("n", 6)),
    "quality": ("f", ("n",)),
    "source": ("O", ("n",)),
    "generation": ("iu", ("n",)),
    "seed": ("iu", ("n",)),
}
EXPERIENCE_ATTRIBUTES = {"count": "int", "pid": "int", "host": "str"}
#: Allowed values of the per-record ``source``.
EXPERIENCE_SOURCES = ("simulation", "import")

RSTAR_GROUPS = ("model",)
RSTAR_ATTRIBUTES = {"version": "int", "meta": "json", "batches": "json"}

EVALUATIONS_DATASETS = {"count": ("iu", ())}
EVALUATIONS_ATTRIBUTES = {"kind": "str", "generation": "int", "settings": "json", "records": "json"}

CACHE_GROUPS = ("arrays",)
CACHE_ATTRIBUTES = {"key": "str", "meta": "json"}

#: Per schema: expected datasets, groups and attributes (besides the common ones).
EXPECTED = {
    GENERATION_SCHEMA: (GENERATION_DATASETS, GENERATION_GROUPS, GENERATION_ATTRIBUTES),
    EXPERIENCES_SCHEMA: (EXPERIENCE_DATASETS, (), EXPERIENCE_ATTRIBUTES),
    RSTAR_SCHEMA: ({}, RSTAR_GROUPS, RSTAR_ATTRIBUTES),
    CACHE_SCHEMA: ({}, CACHE_GROUPS, CACHE_ATTRIBUTES),
    EVALUATIONS_SCHEMA: (EVALUATIONS_DATASETS, (), EVALUATIONS_ATTRIBUTES),
}
