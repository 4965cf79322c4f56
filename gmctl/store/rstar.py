"""R* model files: the heuristic trained on all experiences (Sec. III-D), versioned.

``rstar/rstar-000001.h5`` (schema ``gmctl.rstar/1``) holds the model's ``to_arrays()`` under
``model/``, its metadata (JSON) and the experience batches it was trained on.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import h5py
import numpy as np

from gmctl.store.h5io import attr_int, attr_json, attr_str, dumps_attr, open_checked, read_arrays, stamp, write_arrays
from gmctl.store.layout import CHECKSUM_ATTRIBUTE, RSTAR_SCHEMA


@dataclass
class RStarModel:
    """A stored R* model.

    Attributes
    ----------
    version : int
    path : Path
    created : str
    arrays : dict of str -> ndarray
        What the model's ``to_arrays()`` gave.
    meta : dict
        Training settings and figures.
    batches : list of str
        The experience batches it saw.
    sha256 : str
        The file's ``content_sha256`` (verified on reading).
    """

    version: int
    path: Path
    created: str
    arrays: dict
    meta: dict
    batches: list
    sha256: str = ""


def fill_rstar(arrays: dict, meta: dict, batches: list, version: int) -> Callable[[h5py.Group], None]:
    """The ``fill(h5)`` function of an R* file."""

    def fill(h5: h5py.Group) -> None:
        write_arrays(h5.require_group("model"), arrays, "R* arrays")
        stamp(h5, RSTAR_SCHEMA, {"version": np.int64(version), "meta": dumps_attr(meta),
                                 "batches": dumps_attr([str(b) for b in batches])})

    return fill


def read_rstar(path: Path) -> RStarModel:
    """Read an R* file (refuses foreign or unknown files)."""
    with open_checked(path, RSTAR_SCHEMA, verify=True) as h5:
        return RStarModel(version=attr_int(h5, "version", path), path=Path(path),
                          created=attr_str(h5, "created", path), arrays=read_arrays(h5["model"]),
                          meta=attr_json(h5, "meta", path), batches=list(attr_json(h5, "batches", path)),
                          sha256=attr_str(h5, CHECKSUM_ATTRIBUTE, path))
