"""The hierarchical fingertip space: structure, small and degenerate clouds, caching."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gmctl.errors import InputError
from gmctl.planner.hfts import (
    HftsParams,
    Hierarchy,
    build_hierarchy,
    build_hierarchy_from_points,
    hierarchy_key,
    load_or_build_hierarchy,
    smooth_mask,
)


class DictCache:
    """The cache protocol of ``gmctl.store.Store`` over a dict (counts the calls)."""

    def __init__(self):
        self.entries = {}
        self.gets = self.puts = 0

    def cache_get(self, key):
        self.gets += 1
        return self.entries.get(key)

    def cache_put(self, key, arrays, meta=None):
        self.puts += 1
        self.entries[key] = ({k: np.array(v) for k, v in arrays.items()}, dict(meta or {}))


def check_structure(tree: Hierarchy):
    """Invariants every hierarchy must satisfy."""
    m = tree.n_nodes
    assert tree.level[0] == 0 and tree.parent[0] == -1
    for name in Hierarchy.ARRAY_NAMES:
        assert np.all(np.isfinite(getattr(tree, name))), name
    np.testing.assert_allclose(np.linalg.norm(tree.normal, axis=1), 1.0, atol=1e-9)
    assert np.all(tree.point_count >= 1)
    for node in range(m):
        children = tree.children(node)
        if children.size:
            assert np.all(tree.parent[children] == node)
            assert np.all(tree.level[children] == tree.level[node] + 1)
            # children partition their parent's points, and its position is their weighted mean
            assert tree.point_count[children].sum() == tree.point_count[node]
            weights = tree.point_count[children][:, None]
            np.testing.assert_allclose((tree.position[children] * weights).sum(0) / weights.sum(),
                                       tree.position[node], atol=1e-12)
        else:
            assert tree.child_count[node] == 0
    # breadth first: levels never decrease along the arrays
    assert np.all(np.diff(tree.level) >= 0)


def test_box_hierarchy_has_the_reference_shape(box_tree):
    check_structure(box_tree)
    counts = [int((box_tree.level == level).sum()) for level in range(5)]
    assert counts[:4] == [1, 12, 48, 192]
    assert box_tree.depth == 4
    assert box_tree.meta["points_used"] <= 10_000
    assert box_tree.meta["points_smooth"] < box_tree.meta["points_sampled"]  # the edges went


def test_first_level_branching_is_honoured(box):
    tree = build_hierarchy(box, HftsParams(branching=(7, 3), point_count=800))
    check_structure(tree)
    assert tree.nodes_at(1).size == 7
    assert tree.depth == 2
    assert all(tree.child_count[n] == 3 for n in tree.nodes_at(1))


def test_contacts_lie_on_the_surface(box, box_tree):
    leaves = np.flatnonzero(box_tree.first_child < 0)
    distance = np.abs(box.mesh.nearest.signed_distance(box_tree.position[leaves]))
    assert distance.max() < 1e-3
    # the leaf normal is the face normal of the nearest face
    _, _, faces = trimesh.proximity.closest_point(box.mesh, box_tree.position[leaves])
    cosine = np.sum(box.mesh.face_normals[faces] * box_tree.normal[leaves], axis=1)
    assert np.median(cosine) > 0.99


def test_tiny_sparse_tetrahedron_survives():
    mesh = trimesh.Trimesh(vertices=0.01 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]),
                           faces=[[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    positions, face = trimesh.sample.sample_surface(mesh, 9, seed=3)
    normals = mesh.face_normals[face]
    tree = build_hierarchy_from_points(positions, normals, HftsParams())
    check_structure(tree)
    # 9 points, branching 12: one child per point, each a leaf
    assert tree.nodes_at(1).size == 9
    assert tree.depth == 1
    assert smooth_mask(positions, normals, 0.012, 0.2, min_points=5).sum() >= 5


def test_a_small_cluster_does_not_cut_the_depth_elsewhere():
    rng = np.random.default_rng(0)
    plane = np.column_stack([rng.uniform(-0.1, 0.1, (3000, 2)), np.zeros(3000)])
    stray = np.array([[0.5, 0.5, 0.3], [0.5, 0.51, 0.3]])
    positions = np.vstack([plane, stray])
    normals = np.tile([0.0, 0.0, 1.0], (positions.shape[0], 1))
    normals[-2:] = [1.0, 0.0, 0.0]
    tree = build_hierarchy_from_points(positions, normals, HftsParams(branching=(4, 4, 4)))
    check_structure(tree)
    small = [n for n in tree.nodes_at(1) if tree.point_count[n] <= 2]
    assert small, "the two stray points should form their own top-level cluster"
    assert tree.depth == 3
    assert (tree.level == 3).sum() >= 3 * 16  # the big clusters still reach full depth


def test_duplicate_points_and_cancelling_normals_give_no_nan():
    positions = np.repeat(np.array([[0.0, 0, 0], [0.01, 0, 0], [0, 0.01, 0]]), 20, axis=0)
    normals = np.tile([0.0, 0.0, 1.0], (60, 1))
    tree = build_hierarchy_from_points(positions, normals, HftsParams(branching=(12, 4)))
    check_structure(tree)
    assert tree.nodes_at(1).size == 3  # empty k-means clusters were dropped
    # a thin shell: the same point seen with opposite normals
    shell = build_hierarchy_from_points(np.zeros((2, 3)), np.array([[0, 0, 1.0], [0, 0, -1.0]]),
                                        HftsParams(branching=(2,)))
    check_structure(shell)


def test_smooth_mask_drops_edges_and_keeps_faces(box):
    positions, face = trimesh.sample.sample_surface(box.mesh, 4000, seed=1)
    normals = box.mesh.face_normals[face]
    mask = smooth_mask(positions, normals, 0.012, 0.2)
    # distance to the nearest box edge, in the box's own frame
    half = box.mesh.extents / 2
    local = positions - box.mesh.bounds.mean(axis=0)
    gaps = np.sort(half - np.abs(local), axis=1)[:, 1]  # second smallest: distance to an edge
    assert mask[gaps > 0.015].mean() > 0.99
    assert mask[gaps < 0.002].mean() < 0.2


def test_same_parameters_same_tree(box):
    params = HftsParams(point_count=600, branching=(6, 3))
    first, second = build_hierarchy(box, params), build_hierarchy(box, params)
    for name in Hierarchy.ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    other = build_hierarchy(box, HftsParams(point_count=600, branching=(6, 3), seed=1))
    assert not np.array_equal(first.position, other.position)


def test_second_build_is_a_cache_hit(box):
    cache = DictCache()
    params = HftsParams(point_count=500, branching=(6, 3))
    first, hit = load_or_build_hierarchy(box, params, cache)
    assert not hit and cache.puts == 1
    second, hit = load_or_build_hierarchy(box, params, cache)
    assert hit and cache.puts == 1
    np.testing.assert_array_equal(first.position, second.position)
    # other parameters, other key
    assert hierarchy_key(box.mesh_hash, params) != hierarchy_key(box.mesh_hash, HftsParams())
    _, hit = load_or_build_hierarchy(box, HftsParams(point_count=500, branching=(6, 4)), cache)
    assert not hit


def test_cache_in_the_store(tmp_path, box, monkeypatch):
    from gmctl.store import Store

    monkeypatch.delenv("GMCTL_CACHE")  # the store's own cache
    store = Store(tmp_path / "store")
    params = HftsParams(point_count=500, branching=(6, 3))
    first, hit = load_or_build_hierarchy(box, params, store)
    assert not hit
    assert list((tmp_path / "store").rglob("*hfts*"))
    second, hit = load_or_build_hierarchy(box, params, Store(tmp_path / "store"))
    assert hit
    for name in Hierarchy.ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))


def test_a_second_store_takes_the_hierarchy_from_the_shared_cache(tmp_path, box, monkeypatch):
    from collections import OrderedDict

    from gmctl.planner import hfts
    from gmctl.store import Store

    monkeypatch.setenv("GMCTL_CACHE", str(tmp_path / "shared"))
    params = HftsParams(point_count=500, branching=(6, 2))
    first, hit = load_or_build_hierarchy(box, params, Store(tmp_path / "a"))
    assert not hit

    def no_rebuild(*args, **kwargs):
        raise AssertionError("built again instead of reading the shared cache")

    monkeypatch.setattr(hfts, "build_hierarchy", no_rebuild)
    monkeypatch.setattr(hfts, "_BUILT", OrderedDict())  # not from this process's memory either
    second, hit = load_or_build_hierarchy(box, params, Store(tmp_path / "b"))
    assert hit
    for name in Hierarchy.ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    key = hierarchy_key(box.mesh_hash, params)
    assert (tmp_path / "b" / "cache" / f"{key}.h5").is_file()  # the store keeps its own copy
    # a process that read it remembers it: no build with no store, or for a store without it
    # (which gets its copy)
    assert load_or_build_hierarchy(box, params, None)[0] is second
    monkeypatch.delenv("GMCTL_CACHE")
    third, hit = load_or_build_hierarchy(box, params, Store(tmp_path / "d"))
    assert third is second and not hit and (tmp_path / "d" / "cache" / f"{key}.h5").is_file()
    monkeypatch.setattr(hfts, "_BUILT", OrderedDict())
    with pytest.raises(AssertionError, match="built again"):
        load_or_build_hierarchy(box, params, Store(tmp_path / "c"))  # nothing shared without it


def test_bad_input_is_refused():
    with pytest.raises(InputError):
        HftsParams(branching=(12, 1))
    with pytest.raises(InputError):
        build_hierarchy_from_points(np.full((4, 3), np.nan), np.ones((4, 3)))
    with pytest.raises(InputError):
        Hierarchy.from_arrays({"level": np.zeros(2)})


def test_copies_of_one_point_make_a_leaf():
    tree = build_hierarchy_from_points(np.zeros((5, 3)), np.tile([0.0, 0.0, 1.0], (5, 1)))
    check_structure(tree)
    assert tree.n_nodes == 1 and tree.first_child[0] == -1


@pytest.mark.parametrize("case", ["first column shared", "copies of three points", "all distinct"])
def test_a_split_is_that_of_the_distinct_points_rule(case):
    """_split looks at the rows' distinct points only when the first column has at most k values;
    its labels are those of the rule that always does (one child per distinct point when there
    are at most k of them, else scikit-learn's k-means, renumbered densely)."""
    from sklearn.cluster import KMeans

    from gmctl.planner.hfts import _split

    rng = np.random.default_rng(7)
    features = rng.normal(size=(200, 6))
    if case == "first column shared":
        features[:, 0] = 0.25
    elif case == "copies of three points":
        features = np.repeat(features[:3], [30, 5, 25], axis=0)[rng.permutation(60)]
    k = 4
    distinct, inverse = np.unique(features, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    if distinct.shape[0] <= k:
        _, first = np.unique(inverse, return_index=True)
        expected = np.argsort(np.argsort(first))[inverse]
    else:
        expected = np.unique(KMeans(n_clusters=k, n_init=2, random_state=11).fit(features).labels_,
                             return_inverse=True)[1].reshape(-1)
    labels = _split(features, k, 2, 11)
    np.testing.assert_array_equal(labels, expected)
    assert labels.max() + 1 == (3 if case == "copies of three points" else k)
