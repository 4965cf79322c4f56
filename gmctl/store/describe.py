"""The store's on-disk layout as a JSON document (``gmctl.store/1``): files, groups, datasets, attributes.

``schemas/gmctl.store.v1.json`` is the schema of this document and so the written form of the
layout; ``gmctl store describe`` prints it for a real store.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from gmctl.store.h5io import open_checked
from gmctl.store.layout import FOLDERS, SCHEMA_OF_FOLDER, is_temporary, require_store_folder


def _attribute(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return [_attribute(v) for v in value.tolist()] if value.ndim else _attribute(value.item())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _dtype_name(ds: h5py.Dataset) -> str:
    return "string" if h5py.check_string_dtype(ds.dtype) is not None else ds.dtype.name


def describe_file(path: str | Path, expected: str | None = None) -> dict:
    """One file: its path, schema, attributes, groups and datasets (dtype and shape).

    Raises
    ------
    StoreError
        The file is not a gmctl file of a known schema.
    """
    path = Path(path)
    with open_checked(path, expected) as h5:
        groups, datasets = [], {}

        def visit(name: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset):
                datasets[name] = {"dtype": _dtype_name(obj), "shape": list(obj.shape)}
            else:
                groups.append(name)

        h5.visititems(visit)
        return {"path": str(path), "schema": str(h5.attrs["schema"]),
                "attributes": {name: _attribute(h5.attrs[name]) for name in sorted(h5.attrs)},
                "groups": sorted(groups), "datasets": dict(sorted(datasets.items()))}


def describe_store(root: str | Path) -> dict:
    """Every gmctl file of the store at ``root`` (leftover ``.tmp-*`` files are skipped).

    Returns
    -------
    dict
        ``{"schema": "gmctl.store/1", "store": ..., "files": [describe_file(...), ...]}``.
    """
    root = require_store_folder(root)
    files = []
    for folder in FOLDERS:
        directory = root / folder
        if not directory.is_dir():
            continue
        for path in sorted(directory.iterdir()):
            if path.is_file() and path.suffix == ".h5" and not is_temporary(path.name):
                files.append(describe_file(path, SCHEMA_OF_FOLDER[folder]))
    return {"schema": "gmctl.store/1", "store": str(root), "files": files}
