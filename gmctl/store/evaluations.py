"""Evaluation files: the figures of a heuristic measured by planning, written once per generation.

``evaluations/<kind>-GGGGGG-<key>.h5`` (schema ``gmctl.evaluations/1``) holds the records of one
evaluation of generation G: ``kind`` ``epsilon`` (R and the kd-tree per object, Fig. 7 and 8) or
``rstar`` (R against R* and the physics check of R*'s grasps, Fig. 9 and P.5). ``key`` is a digest
of the settings (grasps, seed, objects, planner settings), so another evaluation of the same
generation with other settings gets a file of its own and none is ever rewritten. The records
are JSON (``records`` attribute); ``settings`` says how they were made.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import h5py
import numpy as np

from gmctl.errors import InputError
from gmctl.store.h5io import attr_int, attr_json, attr_str, dumps_attr, open_checked, stamp
from gmctl.store.layout import EVALUATION_KINDS, EVALUATIONS_SCHEMA


@dataclass
class EvaluationFile:
    """A stored evaluation.

    Attributes
    ----------
    kind : str
        One of :data:`gmctl.store.layout.EVALUATION_KINDS`.
    generation : int
        The generation evaluated.
    settings : dict
        How the records were made (grasps, seed, objects, ...).
    records : list of dict
        The records (``gmctl.evaluation/1`` for ``epsilon``; see the writer for ``rstar``).
    path : Path
    created : str
    """

    kind: str
    generation: int
    settings: dict
    records: list
    path: Path
    created: str


def settings_key(settings: dict) -> str:
    """The 12 hex digits naming the settings of an evaluation (part of its file name)."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]


def evaluation_file_name(kind: str, generation: int, settings: dict) -> str:
    """``epsilon-000010-0123456789ab.h5`` for kind, generation and settings."""
    if kind not in EVALUATION_KINDS:
        raise InputError(f"unknown evaluation kind {kind!r}; choose one of {', '.join(EVALUATION_KINDS)}")
    if isinstance(generation, bool) or int(generation) != generation or generation < 0:
        raise InputError(f"the generation of an evaluation must be an integer >= 0, got {generation!r}")
    return f"{kind}-{int(generation):06d}-{settings_key(settings)}.h5"


def fill_evaluation(kind: str, generation: int, settings: dict, records: list) -> Callable[[h5py.Group], None]:
    """The ``fill(h5)`` function of an evaluation file."""

    def fill(h5: h5py.Group) -> None:
        # the number of records as a dataset, so that the layout check has something to count
        h5.create_dataset("count", data=np.int64(len(records)))
        stamp(h5, EVALUATIONS_SCHEMA, {"kind": str(kind), "generation": np.int64(generation),
                                       "settings": dumps_attr(settings), "records": dumps_attr(records)})

    return fill


def read_evaluation(path: Path) -> EvaluationFile:
    """Read an evaluation file (refuses foreign or unknown files, and damaged ones: its checksum
    is checked first, as a generation's, for its records feed the paper's figures)."""
    with open_checked(path, EVALUATIONS_SCHEMA, verify=True) as h5:
        return EvaluationFile(kind=attr_str(h5, "kind", path), generation=attr_int(h5, "generation", path),
                              settings=attr_json(h5, "settings", path), records=list(attr_json(h5, "records", path)),
                              path=Path(path), created=attr_str(h5, "created", path))
