"""Names and schema versions of the store: folders, file names, datasets, shapes, attributes.

One place that says what a store looks like on disk; ``schemas/gmctl.store.v1.json`` is
generated from it (:func:`gmctl.store.layout_schema.store_schema`, ``make schemas``)::

    STORE/generations/gen-000000.h5    one per generation, written once, never rewritten
    STORE/experiences/<batch>.h5       immutable experience batches, one per writing process
    STORE/rstar/rstar-000001.h5        R* models, versioned
    STORE/evaluations/<kind>-GGGGGG-<key>.h5   evaluations of generation G by planning, written once
    STORE/cache/<key>.h5               derived data (HFTS hierarchies); may be deleted at any time
    STORE/LOCK                         writer lock (dream, train); holder pid/command inside

Every file carries the attributes of :data:`COMMON_ATTRIBUTES`.
"""

from __future__ import annotations

import os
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
    "schema": "versioned kind of the file",  # e.g. gmctl.generation/1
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


def require_store_folder(root: str | os.PathLike) -> Path:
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


# ---------------------------------------------------------------- documentation of the layout
# What the JSON Schema of the layout (schemas/gmctl.store.v1.json, generated by
# gmctl.store.layout_schema) says about each file, dataset, attribute and size.

#: Meaning of each symbolic size in the dataset shapes.
SIZE_MEANINGS = {
    "N": "manifold samples", "m": "GMM components", "H": "held-out configurations",
    "B": "baseline configurations", "n": "experiences",
}

#: Per schema: what the file is (with its name), used as the description of its kind.
FILE_DESCRIPTIONS = {
    GENERATION_SCHEMA: "generations/gen-NNNNNN.h5: one per generation, written once, never rewritten",
    EXPERIENCES_SCHEMA: "experiences/<UTC time>-<pid>-<random>.h5: an immutable batch of experiences",
    RSTAR_SCHEMA: "rstar/rstar-NNNNNN.h5: an R* model (arrays under model/), versioned",
    CACHE_SCHEMA: "cache/<key>.h5: derived arrays (under arrays/), may be deleted at any time",
    EVALUATIONS_SCHEMA: "evaluations/<kind>-GGGGGG-<key>.h5: one evaluation of generation G by planning "
                        "(kind epsilon: R and the kd-tree per object, Fig. 7 and 8; kind rstar: R against R* "
                        "and the physics check of R*'s grasps, Fig. 9 and P.5), written once; key: 12 hex "
                        "digits of the settings' sha256",
}

#: Per schema: dataset path -> meaning (the shape is added from the layout).
DATASET_DESCRIPTIONS = {
    GENERATION_SCHEMA: {
        "manifold/samples": "manifold samples M_M (rad), N_i rows",
        "gmm/weights": "GMM weights; m = 0 for the uniform generation 0",
        "gmm/means": "GMM means",
        "gmm/covariances": "GMM covariances",
        "holdout/joints": "configurations held out of training (1000 by default)",
        "baseline/joints": "uniform C_free configurations of the kd-tree baseline, drawn independently of "
                           "the manifold (generation 0; no rows later)",
        "stats/n_r": "new samples drawn around each consumed experience",
        "stats/experience_joints": "the experiences consumed",
    },
    EXPERIENCES_SCHEMA: {
        "joints": "hand configuration (rad)",
        "object": "object name",
        "mesh_hash": "sha256 of the object's mesh",
        "r": "distance centre of mass to contacts' centroid (m), NaN if unknown",
        "code": "grasp code of the fingertips (Eq. 1)",
        "quality": "Ferrari-Canny Q1, NaN if unknown",
        "source": "'simulation' or 'import'",
        "generation": "generation whose heuristic planned it, -1 if none",
        "seed": "seed of the planning run, -1 if none",
    },
    RSTAR_SCHEMA: {},
    CACHE_SCHEMA: {},
    EVALUATIONS_SCHEMA: {"count": "the number of records"},
}

#: Per schema: what lies beside the listed datasets, if anything.
DATASETS_NOTES = {
    GENERATION_SCHEMA: "forest/* holds the forest's to_arrays() (any names); every other dataset is listed",
}

#: Per schema: attribute -> meaning (besides :data:`COMMON_ATTRIBUTES`).
ATTRIBUTE_DESCRIPTIONS = {
    GENERATION_SCHEMA: {
        "generation": "its index",
        "parent": "parent index, -1 for generation 0",
        "parent_sha256": "the parent's content_sha256, '' for generation 0",
        "seed": "seed it was made with",
        "params": "JSON object: beta, rho, sigma, n_samples, m_max, forest settings",
        "consumed_batches": "JSON list of experience batch names",
        "stats": "JSON object: new_samples |S_n|, components, holdout_error_m, kdtree_holdout_error_m, "
                 "timings_s",
    },
    EXPERIENCES_SCHEMA: {"count": "number of rows", "pid": "pid of the writer", "host": "host of the writer"},
    RSTAR_SCHEMA: {
        "version": "R* version (from 1)",
        "meta": "JSON object: settings and figures",
        "batches": "JSON list of the experience batches it saw",
    },
    CACHE_SCHEMA: {"key": "the cache key (file name without .h5)", "meta": "JSON object: settings and figures"},
    EVALUATIONS_SCHEMA: {
        "kind": "what was evaluated",
        "generation": "the generation evaluated",
        "settings": "JSON object: grasps, seed, objects, planner settings",
        "records": "JSON list of the records (gmctl.evaluation/1 for epsilon)",
    },
}

#: Per schema: further JSON Schema constraints on an attribute's value.
ATTRIBUTE_CONSTRAINTS = {
    EVALUATIONS_SCHEMA: {"kind": {"enum": list(EVALUATION_KINDS)}, "generation": {"minimum": 0}},
}

#: Patterns of the common attributes' values.
COMMON_ATTRIBUTE_PATTERNS = {
    "created": r"^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9:.]+Z$",
    "content_sha256": r"^[0-9a-f]{64}$",
}

#: Per schema: the file name within its folder (regular expressions above; experience batches and
#: cache entries are named by their batch name or key plus ``.h5``).
FILE_NAME_PATTERNS = {
    GENERATION_SCHEMA: GENERATION_NAME.pattern,
    EXPERIENCES_SCHEMA: BATCH_NAME.pattern.removesuffix("$") + r"\.h5$",
    RSTAR_SCHEMA: RSTAR_NAME.pattern,
    CACHE_SCHEMA: CACHE_KEY.pattern.removesuffix("$") + r"\.h5$",
    EVALUATIONS_SCHEMA: EVALUATION_NAME.pattern,
}
