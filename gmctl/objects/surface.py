"""Points on an object's surface, uniform by area, with outward unit normals."""

from __future__ import annotations

import numpy as np
import trimesh

from gmctl.errors import InputError
from gmctl.objects.load import ObjectOrMesh, object_mesh


def surface_points(obj_or_mesh: ObjectOrMesh, count: int, seed: int | np.random.Generator = 0) -> tuple[np.ndarray, np.ndarray]:
    """Sample points uniformly by area on a mesh, with their outward face normals.

    Parameters
    ----------
    obj_or_mesh : GraspObject or trimesh.Trimesh
        The surface (object frame, metres).
    count : int
        Number of points, >= 0; exactly this many are returned.
    seed : int or numpy.random.Generator
        The same seed gives the same points.

    Returns
    -------
    positions : (count, 3) float
        Points on the surface.
    normals : (count, 3) float
        Unit normals of the faces the points lie on (outward for a watertight object
        loaded through ``load_object``, which fixes inverted winding).

    Raises
    ------
    InputError
        If ``count`` is negative or not an integer, or the mesh has no area.
    """
    mesh = object_mesh(obj_or_mesh)
    if not isinstance(mesh, trimesh.Trimesh):
        raise InputError(f"surface_points needs a GraspObject or a trimesh.Trimesh, got {type(obj_or_mesh).__name__}")
    if isinstance(count, bool) or int(count) != count or count < 0:
        raise InputError(f"count must be an integer >= 0, got {count!r}")
    count = int(count)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    total = areas.sum()
    if not np.isfinite(total) or total <= 0:
        raise InputError("the mesh has no surface area to sample; load it with load_object to check it")
    # faces with probability proportional to area (inverse CDF), then uniform barycentric points
    cumulative = np.cumsum(areas)
    face = np.searchsorted(cumulative, rng.random(count) * cumulative[-1], side="right")
    face = np.minimum(face, len(areas) - 1)
    r1, r2 = rng.random(count), rng.random(count)
    root = np.sqrt(r1)
    triangles = np.asarray(mesh.triangles, dtype=np.float64)[face]  # (count, 3, 3)
    positions = ((1 - root)[:, None] * triangles[:, 0] + (root * (1 - r2))[:, None] * triangles[:, 1]
                 + (root * r2)[:, None] * triangles[:, 2])
    normals = np.asarray(mesh.face_normals, dtype=np.float64)[face]
    return positions, normals
