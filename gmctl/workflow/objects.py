"""``gmctl objects`` as library calls: the catalogue, an object's properties, a mesh written to a file."""

from __future__ import annotations

import io
import os
from pathlib import Path

from gmctl.errors import InputError
from gmctl.files import check_writable, write_atomic
from gmctl.objects import GraspObject, catalogue, load_object

OBJECT_SCHEMA = "gmctl.object/1"
OBJECT_INFO_SCHEMA = "gmctl.object_info/1"
#: Formats :func:`export_object` writes (trimesh's exporters by file extension).
EXPORT_EXTENSIONS = ("stl", "obj", "ply")


def object_records() -> list[dict]:
    """The built-in objects as ``gmctl.object/1`` records (name, extents, dimensions, description)."""
    return [{"schema": OBJECT_SCHEMA, **entry} for entry in catalogue()]


def object_info(obj: GraspObject) -> dict:
    """The ``gmctl.object_info/1`` record of a loaded object (extents, bounds and lengths in m)."""
    return {
        "schema": OBJECT_INFO_SCHEMA,
        "name": obj.name,
        "source": obj.source,
        "scale": obj.scale,
        "extents_m": [float(e) for e in obj.extents],
        "bounds_m": [[float(c) for c in row] for row in obj.mesh.bounds],
        "center_mass": [float(c) for c in obj.center_mass],
        "volume_m3": obj.volume,
        "area_m2": obj.area,
        "watertight": obj.watertight,
        "mesh_hash": obj.mesh_hash,
        "torque_scale": obj.torque_scale,
        "vertex_count": int(len(obj.mesh.vertices)),
        "face_count": int(len(obj.mesh.faces)),
    }


def show_object(name_or_path: str | os.PathLike, scale: float = 1.0) -> dict:
    """The ``gmctl.object_info/1`` record of a built-in object or a mesh file, after gmctl's checks."""
    return object_info(load_object(name_or_path, scale=scale))


def export_object(name_or_path: str | os.PathLike, output: str | os.PathLike, scale: float = 1.0,
                  force: bool = False) -> dict:
    """Write an object's mesh, as gmctl uses it (metres, checked), to ``output`` atomically.

    Parameters
    ----------
    name_or_path : str or path
        A built-in object or a mesh file.
    output : path
        A ``.stl``, ``.obj`` or ``.ply`` file in an existing folder; an existing file is only
        replaced with ``force`` (never clobbered by a race: the file is linked into place).
    scale : float
        Factor applied to a mesh file (0.001 for millimetres).

    Returns
    -------
    dict
        The object's ``gmctl.object_info/1`` record with ``path``.

    Raises
    ------
    InputError
        Another extension, a missing folder, an existing file, or an unwritable one.
    """
    output = Path(output)
    extension = output.suffix.lower().lstrip(".")
    if extension not in EXPORT_EXTENSIONS:
        raise InputError(f"cannot export to '{output.suffix or output.name}': use a file name ending in "
                         f"{', '.join('.' + e for e in EXPORT_EXTENSIONS)}")
    check_writable(output, force)  # before the mesh is loaded
    obj = load_object(name_or_path, scale=scale)
    data = io.BytesIO()
    obj.mesh.export(data, file_type=extension)
    write_atomic(output, data.getvalue(), overwrite=force)
    return {**object_info(obj), "path": str(output)}


__all__ = ["EXPORT_EXTENSIONS", "OBJECT_INFO_SCHEMA", "OBJECT_SCHEMA", "export_object", "object_info",
           "object_records", "show_object"]
