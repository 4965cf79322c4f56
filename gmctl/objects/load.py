"""Loading an object to grasp: a built-in name or a user mesh file, checked.

A user mesh keeps its own frame (it is not re-centred); its centre of mass is reported in
``GraspObject.center_mass``. Built-in objects have their centre of mass at the origin.
The library logs through the ``gmctl.objects`` logger and never configures logging.
"""

from __future__ import annotations

import difflib
import hashlib
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TypeAlias, cast

import numpy as np
import trimesh

from gmctl.errors import InputError
from gmctl.objects.catalogue import SPECS, builtin_mesh, builtin_names
from gmctl.tolerances import HAND_SPAN_MAX, OBJECT_MAX_EXTENT, OBJECT_MIN_EXTENT

logger = logging.getLogger("gmctl.objects")

#: File extensions of the mesh formats accepted (loaded through trimesh).
MESH_EXTENSIONS = ("obj", "stl", "ply", "glb", "off")
#: A triangle with less area than this (m^2) counts as degenerate.
DEGENERATE_AREA = 1e-14


@dataclass(eq=False)
class GraspObject:
    """An object to grasp, in metres, in its object frame.

    Attributes
    ----------
    name : str
        Built-in name, or the file's stem for a user mesh.
    mesh : trimesh.Trimesh
        The checked mesh (outward winding when watertight).
    mesh_hash : str
        sha256 hex of the vertex (float64) and face (int64) arrays: equal meshes, equal hash.
    center_mass : (3,) float
        Volume centre of mass (watertight) or area-weighted surface centroid (otherwise).
    torque_scale : float
        Largest distance from ``center_mass`` to a vertex (m); Q1 divides torques by it.
    watertight : bool
        Whether the mesh is closed (every edge shared by two faces).
    source : str
        ``"builtin"`` or the path of the file it was loaded from.
    volume : float or None
        Enclosed volume (m^3) when watertight, else None.
    area : float
        Surface area (m^2).
    scale : float
        The scale factor applied on loading.
    """

    name: str
    mesh: trimesh.Trimesh
    mesh_hash: str
    center_mass: np.ndarray
    torque_scale: float
    watertight: bool
    source: str
    volume: float | None
    area: float
    scale: float = 1.0

    @property
    def extents(self) -> np.ndarray:
        """(3,) axis-aligned extents of the mesh (m)."""
        return np.asarray(self.mesh.extents, dtype=np.float64)


#: What the simulator and the surface sampler take: a loaded object or a bare triangle mesh.
ObjectOrMesh: TypeAlias = GraspObject | trimesh.Trimesh


def object_mesh(obj: ObjectOrMesh) -> trimesh.Trimesh:
    """The triangle mesh of a loaded object (its ``mesh``), or the mesh itself."""
    return cast(trimesh.Trimesh, getattr(obj, "mesh", obj))   # duck-typed objects with a mesh count too


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """sha256 hex digest of a mesh's content, independent of its in-memory dtypes.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Vertices (n, 3) and faces (m, 3).

    Returns
    -------
    str
        64 hex characters over little-endian float64 vertices and int64 faces.
    """
    vertices = np.ascontiguousarray(mesh.vertices, dtype="<f8")
    faces = np.ascontiguousarray(mesh.faces, dtype="<i8")
    digest = hashlib.sha256(b"gmctl.mesh/1")
    digest.update(np.array(vertices.shape + faces.shape, dtype="<i8").tobytes())
    digest.update(vertices.tobytes())
    digest.update(faces.tobytes())
    return digest.hexdigest()


def load_object(name_or_path: str | os.PathLike, scale: float = 1.0) -> GraspObject:
    """Load a built-in object by name, or a mesh file (OBJ, STL, PLY, GLB, OFF).

    Parameters
    ----------
    name_or_path : str or path-like
        A built-in name (see ``builtin_names()``) or the path of a mesh file. A scene
        with several geometries is concatenated into one mesh.
    scale : float
        Factor applied to the vertices, e.g. 0.001 for a mesh in millimetres.

    Returns
    -------
    GraspObject

    Raises
    ------
    InputError
        Bad scale; unknown name; file missing, unreadable or of an unsupported type;
        a mesh without faces, with non-finite vertices, degenerate (zero area) or of an
        absurd size (largest extent outside ``OBJECT_MIN_EXTENT .. OBJECT_MAX_EXTENT``).
    """
    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise InputError(f"scale must be a number, got {scale!r}") from None
    if not math.isfinite(scale) or scale <= 0:
        raise InputError(f"scale must be a finite number > 0, got {scale}; e.g. 0.001 for a mesh in mm")
    text = os.fspath(name_or_path)
    if text in SPECS:
        mesh = builtin_mesh(text)
        name, source = text, "builtin"
    else:
        path = Path(text)
        try:
            if not path.suffix and not path.exists():
                # compared in lower case: BOX or Rivella is a built-in name typed in capitals
                close = difflib.get_close_matches(text.lower(), builtin_names(), n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise InputError(f"unknown object {text[:80]!r}: {hint}use a built-in name "
                                 f"({', '.join(builtin_names())}) or the path of a mesh file "
                                 f"({', '.join(MESH_EXTENSIONS)})")
            mesh = _read_mesh_file(path)
        except OSError as exc:  # e.g. a name longer than the file system allows
            shown = text if len(text) <= 80 else text[:77] + "..."
            raise InputError(f"cannot read the mesh file {shown}: {exc.strerror or _one_line(exc)}") from None
        name, source = path.stem, str(path)
    if scale != 1.0:
        mesh.apply_scale(scale)
    _check_size(mesh, source, scale)
    return _make_object(name, mesh, source, scale)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return (text[:160] + "...") if len(text) > 160 else (text or type(exc).__name__)


def _read_mesh_file(path: Path) -> trimesh.Trimesh:
    """Read and check a mesh file; return a processed Trimesh (merged vertices, clean faces)."""
    extension = path.suffix.lower().lstrip(".")
    if not path.exists():
        raise InputError(f"mesh file not found: {path}; give an existing file or a built-in name "
                         f"({', '.join(builtin_names())})")
    if extension not in MESH_EXTENSIONS:
        raise InputError(f"unsupported mesh type '.{extension}' of {path}; "
                         f"use one of {', '.join('.' + e for e in MESH_EXTENSIONS)}")
    if not path.is_file():
        raise InputError(f"not a file: {path}; give the path of a mesh file")
    try:
        loaded = trimesh.load(str(path), file_type=extension, force="mesh", process=False)
    except OSError as exc:
        raise InputError(f"cannot read {path}: {_one_line(exc)}") from None
    except Exception as exc:  # noqa: BLE001 - trimesh raises anything on malformed files
        # binary garbage sends trimesh down its text-decoding path, which may want an optional
        # module: the cause is the file, not the missing module
        detail = "" if isinstance(exc, ImportError) else f" ({_one_line(exc)})"
        raise InputError(f"cannot read {path}: not a valid {extension.upper()} file{detail}; "
                         "check the file or re-export the mesh") from None
    if isinstance(loaded, list):  # several meshes in one file
        loaded = trimesh.util.concatenate(loaded) if loaded else trimesh.Trimesh()
    if not isinstance(loaded, trimesh.Trimesh):
        raise InputError(f"{path} holds no triangle mesh ({type(loaded).__name__}); "
                         "export the object as a surface mesh with faces")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64)
    if len(faces) == 0:
        raise InputError(f"{path} has no faces (points only, or empty); "
                         "export the object as a surface mesh with faces")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(f"{path} has faces referring to missing vertices; repair or re-export the mesh")
    if not np.isfinite(vertices[np.unique(faces)]).all():
        raise InputError(f"{path} has non-finite (NaN or infinite) vertex coordinates; "
                         "repair or re-export the mesh")
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    # drop zero-area triangles; a mesh of only such triangles has no surface to grasp
    triangle_area = mesh.area_faces
    keep = triangle_area > DEGENERATE_AREA * max(1.0, float(np.max(np.abs(mesh.vertices))) ** 2)
    if not keep.any():
        raise InputError(f"{path} is degenerate: all {len(faces)} faces have zero area; "
                         "repair or re-export the mesh")
    if not keep.all():
        mesh.update_faces(keep)
        mesh.remove_unreferenced_vertices()
    return mesh


def _check_size(mesh: trimesh.Trimesh, source: str, scale: float) -> None:
    largest, smallest = float(np.max(mesh.extents)), float(np.min(mesh.extents))
    if OBJECT_MIN_EXTENT <= largest <= OBJECT_MAX_EXTENT and smallest <= HAND_SPAN_MAX:
        return
    if OBJECT_MIN_EXTENT <= largest <= OBJECT_MAX_EXTENT:
        # every part is wider than the fingertips can ever be apart: refused at once, not planned for
        suggested = scale * 10.0 ** math.floor(math.log10(HAND_SPAN_MAX / smallest))
        raise InputError(f"object {source} does not fit the hand: its smallest extent {smallest:.4g} m at scale "
                         f"{scale:g} exceeds the SDH's largest fingertip span {HAND_SPAN_MAX:g} m; if the mesh "
                         f"is in other units pass --scale, e.g. --scale {suggested:g}")
    if largest <= 0:
        raise InputError(f"{source} is degenerate: all its vertices coincide; repair or re-export the mesh")
    # the power of ten that brings the object to a hand-sized 10 cm
    suggested = scale * 10.0 ** round(math.log10(0.1 / largest))
    which = "small" if largest < OBJECT_MIN_EXTENT else "large"
    raise InputError(f"object {source} is too {which}: largest extent {largest:.4g} m at scale {scale:g} "
                     f"is outside {OBJECT_MIN_EXTENT:g} .. {OBJECT_MAX_EXTENT:g} m; if the mesh is in "
                     f"other units pass --scale, e.g. --scale {suggested:g}")


def _make_object(name: str, mesh: trimesh.Trimesh, source: str, scale: float) -> GraspObject:
    watertight = bool(mesh.is_watertight)
    if watertight:
        if not mesh.is_winding_consistent:
            trimesh.repair.fix_winding(mesh)
        if mesh.volume < 0:  # inside out
            mesh.invert()
    if watertight and mesh.is_winding_consistent and mesh.volume > 0:
        center = np.asarray(mesh.center_mass, dtype=np.float64)
        volume = float(mesh.volume)
    else:
        if watertight:  # closed but not orientable: treat like an open surface
            watertight = False
        logger.warning("mesh %s is not watertight: using the area-weighted surface centroid as the "
                       "centre of mass and no volume; surface normals may point inwards", source)
        areas = mesh.area_faces
        center = (mesh.triangles_center * areas[:, None]).sum(axis=0) / areas.sum()
        volume = None
    bodies = int(mesh.body_count)
    if bodies > 1:
        # planned as one rigid object, a grasp may put its fingertips on bodies that nothing joins
        logger.warning("mesh %s has %d separate bodies: gmctl grasps them as one rigid object, so the "
                       "fingertips may land on different bodies; if they are not joined, export the part "
                       "to grasp on its own", source, bodies)
    torque_scale = float(np.max(np.linalg.norm(mesh.vertices - center, axis=1)))
    return GraspObject(name=name, mesh=mesh, mesh_hash=mesh_hash(mesh), center_mass=center,
                       torque_scale=torque_scale, watertight=watertight, source=source,
                       volume=volume, area=float(mesh.area), scale=scale)
