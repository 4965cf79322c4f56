"""The Hierarchical Fingertip Space (HFTS): a k-means tree over an object's oriented surface.

The planner of Hang et al. searches fingertip contacts down this tree (``search.py``). It is built
from the object's oriented surface points:

1. Sample the surface uniformly by area at ``points_per_metre`` (300 /m, i.e. about 3.3 mm apart:
   ``area * 300**2`` points, at least ``min_sampled`` so a small object is not left with a handful,
   at most ``max_sampled``), each with its face's outward normal.
2. Drop "unsmooth" points (edges, corners): those whose neighbours within the smoothness radius
   have a largest per-component normal variance above ``smooth_max_variance`` (0.2). The radius is
   ``smooth_radius`` (12 mm), but at most ``smooth_radius_fraction`` (1/4) of the object's smallest
   extent: on a pen 1 cm thick a 12 mm neighbourhood spans the whole barrel and would call every
   point unsmooth (a cylinder's points stay smooth up to a radius of about 0.7 of its radius). If
   fewer than ``min_points`` pass, the smoothest ``min_points`` are kept, so the filter never empties
   the cloud.
3. Down-sample at random (seeded) to at most ``max_points`` (10^4).
4. Recursive k-means on the features ``(w x/L, w y/L, w z/L, nx, ny, nz)`` with ``L`` the object's
   radius about its centre of mass (``torque_scale``): positions are made size-free so one weight
   ``w`` (``position_weight``, 1) means the same on a bottle and on a box. The reference
   implementation used raw metres with w of 1-2, which on a 10 cm object makes the positions almost
   irrelevant; ours keeps normals and positions comparable. Branching per level is
   ``branching`` (12 at the top, then 4: ``(12, 4, 4, 4)``; the first level's value is honoured).

Small or empty clusters are handled per node: a node with fewer points than its level's branching
gets one child per (distinct) point, a node with one point is a leaf, and empty k-means clusters are
dropped.
The depth of the rest of the tree is never cut, and no node is ever NaN.

The tree is stored as flat arrays (breadth first; node 0 is the root, whose children are the top
level; a node's children are contiguous):

``level (M,) int``, ``parent (M,) int`` (-1 for the root), ``first_child (M,) int`` (-1 for a
leaf), ``child_count (M,) int``, ``position (M, 3)`` (mean of the node's points),
``normal (M, 3)`` (normalised mean normal), ``point_count (M,) int``.
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from gmctl.errors import InputError
from gmctl.lazy import LazyModule
from gmctl.objects import GraspObject, surface_points
from gmctl.tolerances import NORMAL_MIN_NORM

#: scikit-learn's k-means, imported when a hierarchy is first built (a cached one needs none)
_cluster = LazyModule("sklearn.cluster")
_sklearn = LazyModule("sklearn")

#: Version of the hierarchy layout; part of the cache key so an old cache is never misread.
HFTS_FORMAT = 1


@dataclass(frozen=True)
class HftsParams:
    """Parameters of the hierarchy (all part of its cache key).

    Attributes
    ----------
    branching : tuple of int
        Children per node at each level below the root; its length is the depth.
    points_per_metre : float
        Surface sampling density along a line (area density is its square).
    point_count : int or None
        A fixed number of surface points instead of the density (None: use the density).
    min_sampled : int
        Floor on the points sampled (small objects).
    max_sampled : int
        Cap on the points sampled before filtering (large objects).
    smooth_radius : float
        Neighbourhood radius (m) of the smoothness filter.
    smooth_radius_fraction : float
        The radius is at most this fraction of the object's smallest bounding-box extent.
    smooth_max_variance : float
        Largest per-component normal variance of a smooth neighbourhood.
    min_points : int
        The filter keeps at least this many (the smoothest) points.
    max_points : int
        Down-sampling cap after filtering.
    position_weight : float
        Weight w of the size-normalised positions against the normals in the k-means features.
    kmeans_n_init : int
        k-means restarts per node.
    seed : int
        Seed of the sampling, down-sampling and k-means (fixed, so the tree of an object is one
        thing whatever seed a plan uses, and can be cached).
    """

    branching: tuple = (12, 4, 4, 4)
    points_per_metre: float = 300.0
    point_count: int | None = None
    min_sampled: int = 2_000
    max_sampled: int = 40_000
    smooth_radius: float = 0.012
    smooth_radius_fraction: float = 0.25
    smooth_max_variance: float = 0.2
    min_points: int = 48
    max_points: int = 10_000
    position_weight: float = 1.0
    kmeans_n_init: int = 2
    seed: int = 0

    def __post_init__(self):
        branching = tuple(int(b) for b in self.branching)
        if not branching or any(b < 2 for b in branching):
            raise InputError(f"HFTS branching must be one or more integers >= 2, got {self.branching}")
        object.__setattr__(self, "branching", branching)
        if self.point_count is not None and int(self.point_count) < 3:
            raise InputError(f"HFTS point_count must be at least 3, got {self.point_count}")

    def to_json(self) -> str:
        """Canonical JSON of the parameters (sorted keys), used in the cache key."""
        d = asdict(self)
        d["branching"] = list(self.branching)
        return json.dumps(d, sort_keys=True)


@dataclass
class Hierarchy:
    """An HFTS as flat per-node arrays (see the module docstring).

    Attributes
    ----------
    level, parent, first_child, child_count, point_count : np.ndarray, shape (M,), int
    position, normal : np.ndarray, shape (M, 3)
    meta : dict
        Build facts: points sampled / kept by the filter / used, parameters, mesh hash.
    """

    level: np.ndarray
    parent: np.ndarray
    first_child: np.ndarray
    child_count: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    point_count: np.ndarray
    meta: dict = field(default_factory=dict)

    ARRAY_NAMES = ("level", "parent", "first_child", "child_count", "position", "normal", "point_count")

    @property
    def n_nodes(self) -> int:
        return int(self.level.shape[0])

    @property
    def depth(self) -> int:
        """Deepest level present (the root is level 0)."""
        return int(self.level.max())

    def children(self, node: int) -> np.ndarray:
        """Indices of a node's children, shape (k,) (empty for a leaf)."""
        first = int(self.first_child[node])
        if first < 0:
            return np.empty(0, dtype=np.int64)
        return np.arange(first, first + int(self.child_count[node]))

    def nodes_at(self, level: int) -> np.ndarray:
        """Indices of the nodes at one level, shape (k,)."""
        return np.flatnonzero(self.level == level)

    def is_leaf(self, node: int | np.ndarray) -> np.ndarray:
        return self.first_child[node] < 0

    def to_arrays(self) -> dict:
        """The tree as a dict of arrays (for HDF5)."""
        return {name: getattr(self, name) for name in self.ARRAY_NAMES}

    @classmethod
    def from_arrays(cls, arrays: dict, meta: dict | None = None) -> "Hierarchy":
        """Rebuild from ``to_arrays()``; checks the shapes so a damaged cache is refused."""
        try:
            values = {name: np.asarray(arrays[name]) for name in cls.ARRAY_NAMES}
        except KeyError as exc:
            raise InputError(f"HFTS arrays lack {exc.args[0]!r}; rebuild the hierarchy") from None
        m = values["level"].shape[0]
        for name in ("parent", "first_child", "child_count", "point_count"):
            values[name] = values[name].astype(np.int64)
            if values[name].shape != (m,):
                raise InputError(f"HFTS array {name} has shape {values[name].shape}, expected ({m},)")
        values["level"] = values["level"].astype(np.int64)
        for name in ("position", "normal"):
            values[name] = values[name].astype(float)
            if values[name].shape != (m, 3):
                raise InputError(f"HFTS array {name} has shape {values[name].shape}, expected ({m}, 3)")
        return cls(**values, meta=dict(meta or {}))


# ------------------------------------------------------------------ surface points
def smooth_mask(positions: np.ndarray, normals: np.ndarray, radius: float, max_variance: float,
                min_points: int = 0) -> np.ndarray:
    """Which points lie on smooth surface (low normal variance in their neighbourhood).

    Parameters
    ----------
    positions, normals : np.ndarray, shape (n, 3)
    radius : float
        Neighbourhood radius (m).
    max_variance : float
        A point is smooth when the largest per-component variance of its neighbours' normals
        (itself included) is at most this.
    min_points : int
        When fewer points pass, the ``min_points`` smoothest are kept instead (small objects,
        whose neighbourhoods span edges everywhere).

    Returns
    -------
    np.ndarray, shape (n,), bool
    """
    n = positions.shape[0]
    if n == 0:
        return np.zeros(0, dtype=bool)
    tree = cKDTree(positions)
    pairs = tree.query_pairs(radius, output_type="ndarray")  # (P, 2), i < j
    # neighbourhood sums of n and n^2 per point, each point counted in its own neighbourhood
    i = np.concatenate([np.arange(n), pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([np.arange(n), pairs[:, 1], pairs[:, 0]])
    counts = np.bincount(i, minlength=n).astype(float)
    sums = np.stack([np.bincount(i, weights=normals[j, c], minlength=n) for c in range(3)], axis=1)
    squares = np.stack([np.bincount(i, weights=normals[j, c] ** 2, minlength=n) for c in range(3)], axis=1)
    mean = sums / counts[:, None]
    variance = np.maximum(squares / counts[:, None] - mean ** 2, 0.0).max(axis=1)
    mask = variance <= max_variance
    keep = min(int(min_points), n)
    if mask.sum() < keep:
        mask = np.zeros(n, dtype=bool)
        mask[np.argsort(variance, kind="stable")[:keep]] = True
    return mask


def object_surface_points(obj: GraspObject, params: HftsParams) -> tuple[np.ndarray, np.ndarray, int]:
    """Sample an object's surface for the hierarchy.

    Returns
    -------
    positions, normals : np.ndarray, shape (n, 3)
    sampled : int
        How many were sampled (before any filtering).
    """
    if params.point_count is not None:
        count = int(params.point_count)
    else:
        area = float(obj.mesh.area)
        count = int(np.clip(np.ceil(area * params.points_per_metre ** 2), params.min_sampled, params.max_sampled))
    positions, normals = surface_points(obj, count, params.seed)
    return np.asarray(positions, float), np.asarray(normals, float), int(positions.shape[0])


# ------------------------------------------------------------------ the tree
def _unit_rows(vectors: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Normalise rows; a row too short to normalise takes the fallback row (never NaN)."""
    norms = np.linalg.norm(vectors, axis=1)
    out = np.where(norms[:, None] > NORMAL_MIN_NORM, vectors / np.maximum(norms, NORMAL_MIN_NORM)[:, None],
                   fallback)
    return out


def _split(features: np.ndarray, k: int, n_init: int, seed: int) -> np.ndarray:
    """Cluster labels (n,) of one node's points into at most k non-empty groups (0..k'-1)."""
    # more than k values in one column mean more than k distinct points: the rows' own (slower)
    # np.unique is needed only when the first column has few values
    if np.unique(features[:, 0]).shape[0] <= k:
        distinct, inverse = np.unique(features, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        if distinct.shape[0] <= k:
            # one child per (distinct) point: k-means could only return empty clusters
            _, first = np.unique(inverse, return_index=True)
            order = np.argsort(np.argsort(first))  # number the children in order of appearance
            return order[inverse]
    labels = _cluster.KMeans(n_clusters=k, n_init=n_init, random_state=seed).fit(features).labels_
    # drop clusters k-means left empty and renumber densely
    _, dense = np.unique(labels, return_inverse=True)
    return dense.reshape(-1)


def build_hierarchy_from_points(positions: np.ndarray, normals: np.ndarray, params: HftsParams = HftsParams(),
                                center: np.ndarray | None = None, scale: float | None = None) -> Hierarchy:
    """Build the HFTS from oriented points (no filtering or down-sampling: see ``build_hierarchy``).

    Parameters
    ----------
    positions, normals : np.ndarray, shape (n, 3)
        Surface points and their outward unit normals, object frame.
    params : HftsParams
    center : np.ndarray, shape (3,), optional
        Origin of the position features (default: the points' mean).
    scale : float, optional
        Length the positions are divided by (default: the largest distance from ``center``).

    Returns
    -------
    Hierarchy
    """
    positions = np.asarray(positions, float)
    normals = np.asarray(normals, float)
    n = positions.shape[0]
    if n < 1 or positions.shape != (n, 3) or normals.shape != (n, 3):
        raise InputError(f"HFTS needs oriented points of shape (n, 3), got {positions.shape} and {normals.shape}")
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(normals))):
        raise InputError("HFTS points contain NaN or infinity; check the mesh")
    center = positions.mean(axis=0) if center is None else np.asarray(center, float)
    if scale is None:
        scale = float(np.linalg.norm(positions - center, axis=1).max())
    scale = max(float(scale), 1e-9)
    features = np.hstack([params.position_weight * (positions - center) / scale, normals])

    # node lists grown breadth first; each node keeps the indices of its points
    level = [0]
    parent = [-1]
    members = [np.arange(n)]
    first_child = [-1]
    child_count = [0]
    rng_seed = np.random.SeedSequence(params.seed)
    frontier = [0]
    # k-means on small blocks is dominated by thread start-up: one thread is 30x faster here.
    # threadpoolctl limits only the libraries loaded when it is entered: scikit-learn (its OpenMP
    # runtime) is imported first, or the first hierarchy of a process runs k-means on every core
    # (box beside two busy processes: 3.1 s of CPU instead of 1.3 s, the import included)
    # scikit-learn's checks of its parameters and of finite input take a fifth of a small
    # block's k-means; the features were checked above (finite) and the parameters are ours
    _cluster.load()
    with threadpool_limits(1), _sklearn.config_context(assume_finite=True, skip_parameter_validation=True):
        for depth, k in enumerate(params.branching, start=1):
            next_frontier = []
            node_seeds = rng_seed.spawn(len(frontier))
            for node, node_seed in zip(frontier, node_seeds, strict=True):
                idx = members[node]
                if idx.shape[0] <= 1:
                    continue  # a single point is a leaf
                labels = _split(features[idx], k, params.kmeans_n_init,
                                int(node_seed.generate_state(1)[0] % (2 ** 31)))
                n_children = int(labels.max()) + 1
                if n_children == 1:
                    continue  # copies of one point: a leaf, not a chain of single children
                first_child[node] = len(level)
                child_count[node] = n_children
                for c in range(n_children):
                    level.append(depth)
                    parent.append(node)
                    members.append(idx[labels == c])
                    first_child.append(-1)
                    child_count.append(0)
                    next_frontier.append(len(level) - 1)
            frontier = next_frontier
            if not frontier:
                break

    m = len(level)
    point_count = np.array([len(idx) for idx in members], dtype=np.int64)
    position = np.stack([positions[idx].mean(axis=0) for idx in members])
    mean_normal = np.stack([normals[idx].mean(axis=0) for idx in members])
    # a cluster whose normals cancel (a thin shell) takes its first point's normal
    fallback = np.stack([normals[idx[0]] for idx in members])
    normal = _unit_rows(mean_normal, _unit_rows(fallback, np.array([0.0, 0.0, 1.0])))
    return Hierarchy(level=np.array(level, dtype=np.int64), parent=np.array(parent, dtype=np.int64),
                     first_child=np.array(first_child, dtype=np.int64),
                     child_count=np.array(child_count, dtype=np.int64), position=position, normal=normal,
                     point_count=point_count, meta={"points_used": int(n), "nodes": m})


def hierarchy_key(mesh_hash: str, params: HftsParams = HftsParams()) -> str:
    """Cache key of an object's hierarchy: the mesh content hash and the parameters."""
    text = json.dumps({"format": HFTS_FORMAT, "mesh": mesh_hash, "params": params.to_json()}, sort_keys=True)
    return "hfts-" + hashlib.sha256(text.encode()).hexdigest()[:24]


def build_hierarchy(obj: GraspObject, params: HftsParams = HftsParams(),
                    keep: Callable[[np.ndarray], np.ndarray] | None = None) -> Hierarchy:
    """Build the HFTS of an object: sample, filter unsmooth points, down-sample, cluster.

    Parameters
    ----------
    obj : gmctl.objects.GraspObject
    params : HftsParams
    keep : callable, optional
        ``keep(positions (n, 3)) -> bool (n,)``: only these sampled points may be contacts
        (e.g. those above a table); applied after the smoothness filter.

    Returns
    -------
    Hierarchy
        ``meta`` has ``points_sampled``, ``points_smooth``, ``points_used``, ``mesh_hash``.
    """
    positions, normals, sampled = object_surface_points(obj, params)
    radius = min(params.smooth_radius, params.smooth_radius_fraction * float(np.min(obj.mesh.extents)))
    mask = smooth_mask(positions, normals, radius, params.smooth_max_variance, min_points=params.min_points)
    positions, normals = positions[mask], normals[mask]
    if keep is not None:
        kept = np.asarray(keep(positions), dtype=bool)
        positions, normals = positions[kept], normals[kept]
    smooth = int(positions.shape[0])
    if smooth > params.max_points:
        rng = np.random.default_rng(np.random.SeedSequence([params.seed, 1]))
        pick = np.sort(rng.choice(smooth, size=params.max_points, replace=False))
        positions, normals = positions[pick], normals[pick]
    tree = build_hierarchy_from_points(positions, normals, params, center=np.asarray(obj.center_mass, float),
                                       scale=float(obj.torque_scale))
    tree.meta.update({"points_sampled": sampled, "points_smooth": smooth, "smooth_radius": radius,
                      "mesh_hash": obj.mesh_hash,
                      "params": params.to_json(), "format": HFTS_FORMAT})
    return tree


def load_or_build_hierarchy(obj: GraspObject, params: HftsParams = HftsParams(), cache: Any = None,
                            keep: Callable[[np.ndarray], np.ndarray] | None = None,
                            keep_key: str = "") -> tuple[Hierarchy, bool]:
    """The object's hierarchy from the cache, or built (and put in the cache).

    Parameters
    ----------
    obj : gmctl.objects.GraspObject
    params : HftsParams
    cache : object with ``cache_get(key)`` and ``cache_put(key, arrays, meta)``, optional
        Usually a ``gmctl.store.Store``. ``cache_get`` returns None on a miss, else the arrays
        (a dict, optionally with a ``meta`` attribute) or a pair ``(arrays, meta)``. On a miss
        the hierarchy is built, or taken from the few this process built or read last
        (``_BUILT``); what a hit reads is remembered there too.
    keep, keep_key : callable, str, optional
        The point filter of :func:`build_hierarchy` and a text naming it in the cache key.

    Returns
    -------
    hierarchy : Hierarchy
    hit : bool
        True when it came from the cache.
    """
    key = hierarchy_key(obj.mesh_hash + keep_key, params)
    found = cache.cache_get(key) if cache is not None else None
    if found is not None:
        arrays, meta = found if isinstance(found, tuple) else (found, getattr(found, "meta", {}))
        try:
            tree = Hierarchy.from_arrays(arrays, meta)
        except InputError:
            pass  # a damaged or foreign entry: rebuild and overwrite it
        else:
            _remember(key, tree)
            return tree, True
    tree = _recently_built(key, obj, params, keep)
    if cache is not None:
        cache.cache_put(key, tree.to_arrays(), dict(tree.meta))
    return tree, False


#: Hierarchies this process built or read from a cache, by key, newest last: a process that plans
#: on the same object with several stores or without one (``gmctl report``'s evaluation, a test
#: session, a notebook) builds each once. A hierarchy is a fixed function of its key, and a cache
#: entry is checked (checksum, key) before it is read. At about 90 KB each (rivella: 992 nodes),
#: 32 are kept: with 8 a session of regions and supports rebuilt box's.
_BUILT: "OrderedDict[str, Hierarchy]" = OrderedDict()
_BUILT_MAX = 32


def _remember(key: str, tree: Hierarchy) -> None:
    _BUILT[key] = tree
    _BUILT.move_to_end(key)
    while len(_BUILT) > _BUILT_MAX:
        _BUILT.popitem(last=False)


def _recently_built(key: str, obj: GraspObject, params: HftsParams,
                    keep: Callable[[np.ndarray], np.ndarray] | None = None) -> Hierarchy:
    tree = _BUILT.get(key)  # the key names the point filter too
    if tree is None:
        tree = build_hierarchy(obj, params, keep)
    _remember(key, tree)
    return tree
