"""Convex decomposition of an object for dynamics: a concave mesh as a set of convex parts.

pybullet's dynamic bodies collide only as convex shapes (a concave triangle mesh is static
only), so the physics check needs the object as convex parts. A mug or the jug as their convex
hull is a solid lump: a grasp on the handle or inside the rim would be judged on the wrong shape.

Method: CoACD (Wei et al., SIGGRAPH 2022, the ``coacd`` package), which on the jug gives 6 parts
whose hulls' volume is 1.006 x the mesh's and leaves the handle hole empty, in about 5 s.
pybullet's own V-HACD (``pybullet.vhacd``, ``method="vhacd"``) gives 5 parts but 1.07 x the volume
at resolution 4 x 10^5 (1 part, 1.26 x, at its default 10^5) and prints on stdout from C. Objects
at least ``min_convexity`` convex (volume / hull volume) are their own hull: one part.

A decomposition is computed once per (mesh hash, settings): kept in the process, and in the
store's cache (``STORE/cache/decomp-<key>.h5``: the parts' vertices as arrays) when a cache is
given. An unwritable cache only costs a warning (``gmctl.sim`` logger).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import sys
import tempfile
from dataclasses import asdict, dataclass
from typing import Any, Iterator

import coacd
import numpy as np
import trimesh
from numpy.typing import ArrayLike

from gmctl.errors import InputError, StoreError
from gmctl.hand.kinematics import import_pybullet
from gmctl.objects import ObjectOrMesh, mesh_hash, object_mesh

logger = logging.getLogger("gmctl.sim")

#: Layout version of a cached decomposition; part of the cache key.
DECOMPOSITION_FORMAT = 1
METHODS = ("coacd", "vhacd")
#: Shapes a physics world may use for the object (the ``shape`` of a physics record).
SHAPE_HULL = "convex_hull"
SHAPE_PARTS = "decomposition"


@dataclass(frozen=True)
class DecompositionSettings:
    """How an object is decomposed (every field is part of the cache key).

    Attributes
    ----------
    method : {"coacd", "vhacd"}
    threshold : float
        CoACD's concavity threshold (smaller: more, tighter parts).
    resolution : int
        V-HACD's voxel count.
    max_parts : int
        Most parts (-1: no limit; CoACD merges down to it).
    min_convexity : float
        An object with volume / hull volume at least this is its own hull (one part).
    seed : int
        CoACD's random seed (the decomposition is then reproducible).
    """

    method: str = "coacd"
    threshold: float = 0.05
    resolution: int = 400_000
    max_parts: int = -1
    min_convexity: float = 0.97
    seed: int = 0

    def __post_init__(self):
        if self.method not in METHODS:
            raise InputError(f"decomposition method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if not 0.0 < float(self.threshold) <= 1.0:
            raise InputError(f"decomposition threshold must be in (0, 1], got {self.threshold}")
        if not 0.0 < float(self.min_convexity) <= 1.0:
            raise InputError(f"min_convexity must be in (0, 1], got {self.min_convexity}")


@dataclass
class ConvexParts:
    """An object as convex parts (object frame, metres).

    Attributes
    ----------
    parts : list of ndarray (k_i, 3)
        Vertices of each convex part.
    shape : str
        ``SHAPE_HULL`` (one part: the object's convex hull) or ``SHAPE_PARTS``.
    method : str
        ``"hull"``, ``"coacd"`` or ``"vhacd"``.
    convexity : float
        Mesh volume / hull volume (NaN for an open mesh).
    volume_ratio : float
        Sum of the parts' hull volumes / mesh volume (NaN for an open mesh).
    from_cache : bool
        Read from the store's cache (or this process's memory) rather than computed.
    """

    parts: list
    shape: str
    method: str
    convexity: float
    volume_ratio: float
    from_cache: bool = False

    def hulls(self) -> list:
        """The parts as ``trimesh.Trimesh`` convex hulls."""
        return [trimesh.convex.convex_hull(np.asarray(vertices, float)) for vertices in self.parts]

    def contains(self, points: ArrayLike) -> np.ndarray:
        """Whether each point (n, 3) lies inside some part: bool (n,)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        inside = np.zeros(len(points), dtype=bool)
        for hull in self.hulls():
            inside |= hull.contains(points)
        return inside

    def to_obj_text(self) -> str:
        """Wavefront OBJ, one ``o part<i>`` group per convex hull (pybullet loads it as a compound)."""
        lines, base = [], 1
        for i, hull in enumerate(self.hulls()):
            lines.append(f"o part{i}")
            lines += ["v %.9g %.9g %.9g" % tuple(vertex) for vertex in hull.vertices]
            lines += ["f %d %d %d" % tuple(face + base) for face in hull.faces]
            base += len(hull.vertices)
        return "\n".join(lines) + "\n"

    def to_arrays(self) -> dict:
        """``vertices`` (V, 3) of all parts and ``offsets`` (P + 1,): part i is vertices[o_i:o_i+1]."""
        offsets = np.cumsum([0] + [len(part) for part in self.parts]).astype(np.int64)
        vertices = np.concatenate([np.asarray(part, float) for part in self.parts]) if self.parts \
            else np.zeros((0, 3))
        return {"vertices": vertices, "offsets": offsets,
                "ratios": np.array([self.convexity, self.volume_ratio], dtype=float)}

    @classmethod
    def from_arrays(cls, arrays: dict, meta: dict) -> "ConvexParts":
        vertices = np.asarray(arrays["vertices"], float)
        offsets = np.asarray(arrays["offsets"], np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or offsets.ndim != 1 or len(offsets) < 2 \
                or offsets[0] != 0 or offsets[-1] != len(vertices) or np.any(np.diff(offsets) < 4):
            raise InputError("a cached decomposition has malformed arrays")
        ratios = np.asarray(arrays["ratios"], float)
        return cls(parts=[vertices[a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)], shape=str(meta["shape"]),
                   method=str(meta["method"]), convexity=float(ratios[0]), volume_ratio=float(ratios[1]),
                   from_cache=True)


def convexity(mesh: trimesh.Trimesh) -> float:
    """Volume / convex hull volume of a watertight mesh (NaN for an open one)."""
    hull_volume = float(mesh.convex_hull.volume)
    if not (mesh.is_watertight and hull_volume > 0):
        return float("nan")
    return float(abs(mesh.volume)) / hull_volume


def _volume_ratio(mesh: trimesh.Trimesh, parts: list[np.ndarray]) -> float:
    if not mesh.is_watertight:
        return float("nan")
    total = sum(float(trimesh.convex.convex_hull(np.asarray(part, float)).volume) for part in parts)
    return total / float(abs(mesh.volume))


def _coacd(mesh: trimesh.Trimesh, settings: DecompositionSettings) -> list:
    coacd.set_log_level("off")   # it logs on stdout, which carries gmctl's records
    result = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)),
                             threshold=float(settings.threshold), max_convex_hull=int(settings.max_parts),
                             seed=int(settings.seed))
    return [np.asarray(vertices, float) for vertices, _ in result]


def _vhacd(mesh: trimesh.Trimesh, settings: DecompositionSettings) -> list:
    p = import_pybullet()
    with tempfile.TemporaryDirectory(prefix="gmctl-vhacd-") as folder:
        source, target = os.path.join(folder, "in.obj"), os.path.join(folder, "out.obj")
        mesh.export(source)
        with stdout_to_stderr():   # V-HACD prints its parameters from C
            p.vhacd(source, target, os.path.join(folder, "log.txt"), resolution=int(settings.resolution))
        return _obj_parts(target)


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send what C code writes on file descriptor 1 to descriptor 2 meanwhile (stdout carries records)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _obj_parts(path: str | os.PathLike) -> list:
    """The vertices used by each ``o`` group of an OBJ file."""
    vertices: list[list[float]] = []
    groups: list[set[int]] = []
    with open(path) as handle:
        for line in handle:
            if line.startswith("o "):
                groups.append(set())
            elif line.startswith("v "):
                vertices.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                if not groups:
                    groups.append(set())
                groups[-1].update(int(token.split("/")[0]) - 1 for token in line.split()[1:])
    points = np.asarray(vertices, float)
    return [points[sorted(group)] for group in groups if len(group) >= 4]


def decompose(mesh: trimesh.Trimesh, settings: DecompositionSettings = DecompositionSettings()) -> ConvexParts:
    """The convex parts of a mesh (no caching).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Object frame, metres.
    settings : DecompositionSettings

    Returns
    -------
    ConvexParts
        One part (the hull) when the mesh is at least ``settings.min_convexity`` convex.
    """
    ratio = convexity(mesh)
    if ratio >= settings.min_convexity:
        hull = np.asarray(mesh.convex_hull.vertices, float)
        return ConvexParts([hull], SHAPE_HULL, "hull", ratio, 1.0 / ratio)
    parts = _coacd(mesh, settings) if settings.method == "coacd" else _vhacd(mesh, settings)
    parts = [part for part in parts if len(part) >= 4]
    if not parts:
        raise InputError(f"the {settings.method} decomposition of the mesh gave no convex part; "
                         "check the mesh (gmctl objects show)")
    return ConvexParts(parts, SHAPE_PARTS, settings.method, ratio, _volume_ratio(mesh, parts))


def decomposition_key(mesh_hash: str, settings: DecompositionSettings = DecompositionSettings()) -> str:
    """Cache key of a decomposition: the mesh content hash and the settings."""
    text = json.dumps({"format": DECOMPOSITION_FORMAT, "mesh": mesh_hash, "settings": asdict(settings)},
                      sort_keys=True)
    return "decomp-" + hashlib.sha256(text.encode()).hexdigest()[:40]


#: Decompositions computed or read in this process, by cache key.
_MEMORY: dict = {}


def convex_parts(obj: ObjectOrMesh, settings: DecompositionSettings = DecompositionSettings(), cache: Any = None) -> ConvexParts:
    """The object's convex parts: from the cache, this process's memory, or computed (and cached).

    Parameters
    ----------
    obj : GraspObject or trimesh.Trimesh
    settings : DecompositionSettings
    cache : object with ``cache_get(key)`` and ``cache_put(key, arrays, meta)``, optional
        Usually a ``gmctl.store.Store``; an unwritable one is skipped with a warning.

    Returns
    -------
    ConvexParts
    """
    mesh = object_mesh(obj)
    digest = getattr(obj, "mesh_hash", None)
    if not digest:
        digest = mesh_hash(mesh)
    key = decomposition_key(digest, settings)
    if cache is not None:
        entry = cache.cache_get(key)
        if entry is not None:
            try:
                parts = ConvexParts.from_arrays(entry, getattr(entry, "meta", {}))
                _MEMORY[key] = parts
                return parts
            except (InputError, KeyError):
                pass   # damaged or foreign: recompute and overwrite
    known = _MEMORY.get(key)
    if known is not None and cache is None:
        return ConvexParts(known.parts, known.shape, known.method, known.convexity, known.volume_ratio, True)
    parts = known if known is not None else decompose(mesh, settings)
    _MEMORY[key] = parts
    if cache is not None:   # also when this process knew it already: the next process reads it
        try:
            cache.cache_put(key, parts.to_arrays(), {"shape": parts.shape, "method": parts.method,
                                                     "settings": asdict(settings)})
        except (OSError, StoreError) as exc:
            logger.warning("could not cache the decomposition of %s (%s); it will be recomputed next time",
                           getattr(obj, "name", "the object"), exc)
    return parts


def forget_decompositions() -> None:
    """Drop the decompositions kept in this process (the store's cache stays)."""
    _MEMORY.clear()


__all__ = ["ConvexParts", "DecompositionSettings", "METHODS", "SHAPE_HULL", "SHAPE_PARTS", "convex_parts",
           "convexity", "decompose", "decomposition_key", "forget_decompositions"]
