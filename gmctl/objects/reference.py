"""Object references: what a record says about its object, so the next command can load it again.

Every gmctl record names its object the same way::

    "object": {"name": "part", "mesh_hash": "9f2c...", "source": "/data/part.stl", "scale": 0.001}

``source`` is ``"builtin"`` for a built-in object, else the mesh file's path; ``scale`` the
factor it was loaded with. A reader loads the object from ``source`` and ``scale`` and checks
the ``mesh_hash``: a record planned on one mesh is never executed on another. Older or minimal
records may give only ``name`` (a built-in name or a mesh path), or the object as a plain
string; both are still read.
"""

from __future__ import annotations

import math
import os
from typing import Any

from gmctl.errors import InputError
from gmctl.objects.catalogue import builtin_names
from gmctl.objects.load import GraspObject, load_object

BUILTIN_SOURCE = "builtin"


def object_reference(obj: GraspObject) -> dict:
    """The ``object`` field of a record: name, mesh hash, source and scale.

    Parameters
    ----------
    obj : GraspObject

    Returns
    -------
    dict
        ``name``, ``mesh_hash``, ``source`` (``"builtin"`` or the mesh path), ``scale``.
    """
    # an absolute path: the next command of a pipeline may run in another folder
    source = obj.source if obj.source == BUILTIN_SOURCE else os.path.abspath(obj.source)
    return {"name": obj.name, "mesh_hash": obj.mesh_hash, "source": source, "scale": float(obj.scale)}


def parse_reference(value: Any) -> dict:
    """Check a record's ``object`` field and normalise it to a reference dict.

    Parameters
    ----------
    value : str or dict
        A built-in name or mesh path, or ``{name, mesh_hash, source, scale}`` (each optional,
        but at least ``name`` or ``source``).

    Returns
    -------
    dict
        ``name``, ``mesh_hash``, ``source``, ``scale`` (None where the record gave nothing).

    Raises
    ------
    InputError
        A field of the wrong type, a non-positive scale, no name and no source.
    """
    if isinstance(value, str):
        if not value:
            raise InputError("object must be a built-in name or a mesh path, got an empty string")
        return {"name": value, "mesh_hash": None, "source": None, "scale": None}
    if not isinstance(value, dict):
        raise InputError("object must be a name or {\"name\": ..., \"mesh_hash\": ..., \"source\": ..., "
                         f"\"scale\": ...}}, got {type(value).__name__}")
    reference: dict[str, str | float | None] = {}
    for field in ("name", "mesh_hash", "source"):
        item = value.get(field)
        if item is not None and (not isinstance(item, str) or not item):
            raise InputError(f"object.{field} must be a non-empty string, got {item!r}")
        reference[field] = item
    scale = value.get("scale")
    if scale is not None:
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale <= 0:
            raise InputError(f"object.scale must be a finite number > 0, got {scale!r}")
        scale = float(scale)
    reference["scale"] = scale
    if reference["name"] is None and reference["source"] is None:
        raise InputError("object names neither a name nor a source; give object {name, mesh_hash, source, scale}")
    return reference


class ObjectLoader:
    """Loads the object of each record once, from its reference, and checks its mesh hash.

    Parameters
    ----------
    override : GraspObject, optional
        A mesh the user gave on the command line (``--mesh``): records whose mesh hash (or
        name) matches it use it instead of their own source.
    """

    def __init__(self, override: GraspObject | None = None):
        self.override = override
        self._loaded: dict[tuple, GraspObject] = {}

    def _load(self, where: str, scale: float) -> GraspObject:
        key = (where, scale)
        if key not in self._loaded:
            self._loaded[key] = load_object(where, scale=scale)
        return self._loaded[key]

    def load(self, value: Any) -> GraspObject:
        """The object a record's ``object`` field names.

        Raises
        ------
        InputError
            The object cannot be found or loaded, or its mesh hash differs from the record's.
        """
        ref = parse_reference(value)
        name, mesh_hash = ref["name"], ref["mesh_hash"]
        user = self.override
        if user is not None and (mesh_hash == user.mesh_hash or (mesh_hash is None and name == user.name)):
            return user
        source = ref["source"]
        if user is not None and source is None and mesh_hash is not None and name not in builtin_names():
            raise InputError(f"mesh_hash {mesh_hash[:12]}... of object {name!r} does not match --mesh "
                             f"{user.source} (mesh_hash {user.mesh_hash[:12]}...); the record was made on "
                             "another mesh: pass that mesh with --mesh PATH --scale S")
        if source == BUILTIN_SOURCE and name not in builtin_names():
            raise InputError(f"object {name!r} is marked built-in but gmctl has no such object; "
                             f"built-in objects: {', '.join(builtin_names())}")
        where = name if source in (None, BUILTIN_SOURCE) else source
        scale = ref["scale"] if ref["scale"] is not None else 1.0
        try:
            obj = self._load(where, scale)
        except InputError as exc:
            raise InputError(f"object {name or where!r}: {exc}; or pass its mesh with --mesh PATH --scale S") \
                from None
        if mesh_hash is not None and mesh_hash != obj.mesh_hash:
            against = f"--mesh {user.source}" if user is not None else f"{where} (scale {scale:g})"
            raise InputError(f"mesh_hash {mesh_hash[:12]}... of object {name!r} does not match {against} "
                             f"(mesh_hash {obj.mesh_hash[:12]}...); the record was made on another mesh: "
                             "pass that mesh with --mesh PATH --scale S")
        return obj
