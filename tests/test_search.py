"""The stochastic HFTS search: objective, exact pruning, determinism, R* mode."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import default_hierarchy

from gmctl.errors import InputError, PlanningError
from gmctl.grasp.code import contact_radius, grasp_code
from gmctl.grasp.quality import contact_wrenches, ferrari_canny, ferrari_canny_batch, q1_upper_bound
from gmctl.objects import load_object
from gmctl.planner.hfts import HftsParams, build_hierarchy_from_points
from gmctl.planner.search import DEFAULT_ALPHA, SearchSpace, search_grasp


def test_q1_upper_bound_is_an_upper_bound(box_tree, box):
    rng = np.random.default_rng(0)
    leaves = np.flatnonzero(box_tree.first_child < 0)
    triples = np.stack([rng.choice(leaves, 3, replace=False) for _ in range(300)])
    positions, normals = box_tree.position[triples], box_tree.normal[triples]
    exact = ferrari_canny_batch(positions, normals, box.center_mass, box.torque_scale)
    wrenches, _ = contact_wrenches(positions, normals, box.center_mass, box.torque_scale)
    bound, direction = q1_upper_bound(wrenches, 30)
    closure = exact > 0
    assert closure.sum() > 30
    assert np.all(bound[closure] >= exact[closure] - 1e-12)
    np.testing.assert_allclose(np.linalg.norm(direction, axis=1), 1.0)
    # and it is not vacuous: within a factor 2 for most grasps
    assert np.median(bound[closure] / exact[closure]) < 2.0


@pytest.mark.parametrize("name", ["rivella", "box"])
def test_a_lower_tables_quality_part_is_ferrari_canny_of_every_row(name, box, box_tree, rivella_and_tree, forest):
    """The table runs the necessary condition only where the polygon method leaves a row open:
    every row is still what ferrari_canny_batch (condition first, then Q1) says."""
    obj, tree = (box, box_tree) if name == "box" else rivella_and_tree
    space = SearchSpace.for_object(tree, obj, forest, "forest")
    space.reuse_rotations = False
    rng = np.random.default_rng(4)
    inner = np.flatnonzero((tree.first_child >= 0) & (np.arange(len(tree.first_child)) > 0))
    checked = opened = closing = 0
    for _ in range(12):
        table = space.table([space.candidates(int(node)) for node in rng.choice(inner, 3, replace=False)])
        rows = np.flatnonzero(table.valid)
        nodes = table.nodes[rows]
        exact = ferrari_canny_batch(tree.position[nodes], tree.normal[nodes], obj.center_mass, obj.torque_scale)
        known = table.known[rows]
        np.testing.assert_allclose(table.q_upper[rows][known], exact[known], rtol=1e-9, atol=1e-12)
        assert np.all(exact[~table.possible[rows]] == 0.0)              # not possible: Q exactly 0
        assert np.all(table.possible[rows] >= (exact > 0))              # force closure is never ruled out
        undecided = table.possible[rows] & ~known
        assert np.all(table.q_upper[rows][undecided] >= exact[undecided] - 1e-12)   # open rows keep a bound
        wrenches = contact_wrenches(tree.position[nodes], tree.normal[nodes], obj.center_mass, obj.torque_scale)[0]
        np.testing.assert_array_equal(table.wrenches[rows][table.possible[rows]], wrenches[table.possible[rows]])
        checked += rows.size
        opened += int(undecided.sum())
        closing += int((exact > 0).sum())
    assert checked > 300 and closing > 30
    assert opened > 0   # the branch of rows the polygon method leaves open was taken


def test_search_returns_distinct_exact_contacts(box_tree, box, forest):
    space = SearchSpace.for_object(box_tree, box, forest, "forest")
    result = search_grasp(space, np.random.default_rng(3))
    assert len(set(result.nodes.tolist())) == 3
    np.testing.assert_array_equal(result.positions, box_tree.position[result.nodes])
    np.testing.assert_array_equal(result.normals, box_tree.normal[result.nodes])
    assert result.levels == box_tree.depth
    # Q exact, R the heuristic's, Gamma = Q + alpha R
    q = ferrari_canny(result.positions, result.normals, box.center_mass, box.torque_scale)
    assert result.quality == pytest.approx(q, abs=1e-12)
    theta, reach = forest.predict(grasp_code(result.positions, result.normals)[None])
    assert result.reach == pytest.approx(reach[0], rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(result.theta, theta[0], atol=1e-9)
    assert result.objective == pytest.approx(q + DEFAULT_ALPHA["forest"] * reach[0], rel=1e-9)
    assert result.exact_evaluations < result.proposals  # the bound pruned some proposals


def test_pruning_does_not_change_the_grasp(box_tree, box, forest):
    pruned = SearchSpace.for_object(box_tree, box, forest, "forest")
    plain = SearchSpace.for_object(box_tree, box, forest, "forest", prune=False)
    for seed in (0, 1):
        a = search_grasp(pruned, np.random.default_rng(seed))
        b = search_grasp(plain, np.random.default_rng(seed))
        np.testing.assert_array_equal(a.nodes, b.nodes)
        assert a.objective == b.objective
    assert pruned.stats.qhull_calls < plain.stats.qhull_calls


def test_same_seed_same_grasp_whatever_the_caches_hold(box_tree, box, forest):
    warm = SearchSpace.for_object(box_tree, box, forest, "forest")
    for seed in range(4):
        search_grasp(warm, np.random.default_rng(100 + seed))
    cold = SearchSpace.for_object(box_tree, box, forest, "forest")
    a = search_grasp(warm, np.random.default_rng(7))
    b = search_grasp(cold, np.random.default_rng(7))
    np.testing.assert_array_equal(a.nodes, b.nodes)
    others = {tuple(search_grasp(cold, np.random.default_rng(s)).nodes) for s in range(4)}
    assert len(others) > 1  # different starts, different grasps


def test_search_beats_random_contacts(box_tree, box, forest):
    space = SearchSpace.for_object(box_tree, box, forest, "forest")
    found = [search_grasp(space, np.random.default_rng(s)).objective for s in range(4)]
    rng = np.random.default_rng(1)
    leaves = np.flatnonzero(box_tree.first_child < 0)
    triples = np.stack([rng.choice(leaves, 3, replace=False) for _ in range(200)])
    positions, normals = box_tree.position[triples], box_tree.normal[triples]
    q = ferrari_canny_batch(positions, normals, box.center_mass, box.torque_scale)
    _, reach = forest.predict(grasp_code(positions, normals))
    random_gamma = q + DEFAULT_ALPHA["forest"] * reach
    assert np.min(found) > np.percentile(random_gamma, 90)


def test_alpha_weighs_reachability(box_tree, box, forest):
    heavy = SearchSpace.for_object(box_tree, box, forest, "forest", alpha=1.0)
    none = SearchSpace.for_object(box_tree, box, forest, "forest", alpha=0.0)
    seeds = range(3)
    reach_heavy = np.mean([search_grasp(heavy, np.random.default_rng(s)).reach for s in seeds])
    reach_none = np.mean([search_grasp(none, np.random.default_rng(s)).reach for s in seeds])
    q_heavy = np.mean([search_grasp(heavy, np.random.default_rng(s)).quality for s in seeds])
    q_none = np.mean([search_grasp(none, np.random.default_rng(s)).quality for s in seeds])
    assert reach_heavy > reach_none
    assert q_none > q_heavy


def test_rstar_objective_is_its_posterior_alone(box_tree, box, synthetic_rstar):
    space = SearchSpace.for_object(box_tree, box, synthetic_rstar, "rstar", alpha=123.0)
    assert space.alpha is None
    result = search_grasp(space, np.random.default_rng(0))
    assert result.quality is None
    assert space.stats.qhull_calls == 0
    X = np.hstack([grasp_code(result.positions, result.normals), [result.r]])[None]
    _, reach = synthetic_rstar.predict(X)
    assert result.objective == pytest.approx(reach[0], rel=1e-9, abs=1e-9)
    assert result.r == pytest.approx(float(contact_radius(result.positions, box.center_mass)))


def test_kdtree_kind(box_tree, box, samples):
    from gmctl.heuristic.training import train_kdtree

    kd = train_kdtree(samples)
    space = SearchSpace.for_object(box_tree, box, kd, "kdtree")
    result = search_grasp(space, np.random.default_rng(0))
    assert result.reach <= 0  # minus a distance
    assert result.quality >= 0


def test_bad_arguments(box_tree, box, forest):
    with pytest.raises(InputError, match="heuristic"):
        SearchSpace.for_object(box_tree, box, forest, "gp")
    with pytest.raises(InputError):
        SearchSpace.for_object(box_tree, box, forest, "forest", alpha=float("nan"))
    space = SearchSpace.for_object(box_tree, box, forest, "forest")
    with pytest.raises(InputError):
        search_grasp(space, np.random.default_rng(0), iterations=-1)


def test_too_few_clusters_is_a_planning_error(box, forest):
    tree = build_hierarchy_from_points(np.array([[0.0, 0, 0], [0.01, 0, 0]]),
                                       np.array([[0, 0, 1.0], [0, 0, 1.0]]), HftsParams())
    with pytest.raises(PlanningError, match="fewer than 3"):
        SearchSpace.for_object(tree, box, forest, "forest")


def test_tiny_object_can_be_searched(box, forest):
    rng = np.random.default_rng(0)
    positions = rng.normal(size=(5, 3))
    positions /= np.linalg.norm(positions, axis=1, keepdims=True)
    tree = build_hierarchy_from_points(0.02 * positions, positions, HftsParams())
    space = SearchSpace(tree, np.zeros(3), 0.02, forest, "forest")
    result = search_grasp(space, np.random.default_rng(0))
    assert len(set(result.nodes.tolist())) == 3
    assert np.all(np.isfinite(result.positions))


class _DictCache:
    """A quality cache in memory that counts its hits."""

    def __init__(self) -> None:
        self.entries: dict = {}
        self.hits = 0

    def cache_get(self, key: str) -> tuple | None:
        found = self.entries.get(key)
        self.hits += found is not None
        return found

    def cache_put(self, key: str, arrays: dict, meta: dict | None = None) -> None:
        self.entries[key] = ({name: np.array(value) for name, value in arrays.items()}, meta or {})


@pytest.fixture(scope="module")
def rivella_and_tree(hierarchy_store):
    """Rivella and its hierarchy with the default parameters (built once in the session)."""
    rivella = load_object("rivella")
    return rivella, default_hierarchy(rivella, hierarchy_store)


@pytest.mark.parametrize("name", ["rivella", "box"])
def test_a_kept_top_table_is_the_computed_one_and_gives_the_same_grasps(name, box, box_tree, rivella_and_tree, forest):
    obj, tree = (box, box_tree) if name == "box" else rivella_and_tree
    cache = _DictCache()
    plain = SearchSpace.for_object(tree, obj, forest, "forest")
    first = SearchSpace.for_object(tree, obj, forest, "forest", quality_cache=cache)
    second = SearchSpace.for_object(tree, obj, forest, "forest", quality_cache=cache)
    tables = [space.top_table() for space in (plain, first, second)]
    assert len(cache.entries) == 1 and cache.hits == 1   # the first space put it there, the second took it
    for field in ("valid", "possible", "reach", "theta"):
        for table in tables[1:]:
            np.testing.assert_array_equal(getattr(table, field), getattr(tables[0], field))
    assert tables[0].possible.sum() > 500   # force closure possible (Q1 > 0 where decided) in a third or more
    # where the polygon method decided, the same Q1; the rows it left open are settled by qhull
    # in the kept table: the exact Q1 the search computes for them, under their bound
    decided = tables[0].known
    opened = tables[0].possible & ~decided
    for table in tables[1:]:
        np.testing.assert_array_equal(table.q_upper[decided], tables[0].q_upper[decided])
        assert table.known[tables[0].possible].all() and not table.known[~tables[0].possible].any()
        exact = np.array([plain.exact_quality(tables[0], row) for row in np.flatnonzero(opened)])
        np.testing.assert_allclose(table.q_upper[opened], exact, rtol=0, atol=1e-12)
        assert np.all(table.q_upper[opened] <= tables[0].q_upper[opened] + 1e-12)
    assert opened.any() == (name == "box")   # box's faces leave a third of its top triples to qhull
    second_qhull = second.stats.qhull_calls
    fresh = SearchSpace.for_object(tree, obj, forest, "forest")   # computes as a space without a cache does
    for seed in range(8):
        found = [search_grasp(space, np.random.default_rng(seed)) for space in (fresh, second)]
        np.testing.assert_array_equal(found[0].nodes, found[1].nodes)
        assert found[0].objective == pytest.approx(found[1].objective, abs=1e-12)
        assert found[0].quality == pytest.approx(found[1].quality, abs=1e-12)
    # the kept table spared the searches their top-level qhull calls
    assert second.stats.qhull_calls - second_qhull <= fresh.stats.qhull_calls
    if name == "box":
        assert second.stats.qhull_calls - second_qhull < fresh.stats.qhull_calls
    # what the quality depends on is in the key: another mu or edges is another table
    top = (plain.start_nodes,) * 3
    keys = {SearchSpace.for_object(tree, obj, forest, "forest", **change).quality_key(top, 40)
            for change in ({}, {"mu": 0.3}, {"edges": 6})}
    assert len(keys) == 3


@pytest.mark.parametrize("name", ["rivella", "box"])
def test_a_rotated_table_is_the_computed_one_and_gives_the_same_grasps(name, box, box_tree, rivella_and_tree, forest):
    obj, tree = (box, box_tree) if name == "box" else rivella_and_tree
    reused = SearchSpace.for_object(tree, obj, forest, "forest")
    computed = SearchSpace.for_object(tree, obj, forest, "forest")
    computed.reuse_rotations = False
    for seed in range(30):
        found = [search_grasp(space, np.random.default_rng(seed)) for space in (reused, computed)]
        np.testing.assert_array_equal(found[0].nodes, found[1].nodes)
        assert found[0].objective == pytest.approx(found[1].objective, abs=1e-12)
    assert reused.stats.table_rotations > 0 and computed.stats.table_rotations == 0
    for key, table in reused._tables.items():
        other = computed._tables[key]
        np.testing.assert_array_equal(table.possible, other.possible)
        np.testing.assert_array_equal(table.known, other.known)
        np.testing.assert_allclose(table.q_upper, other.q_upper, rtol=0, atol=1e-12)
