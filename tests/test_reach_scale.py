"""R standardised per generation (gmctl.heuristic.scaling): alpha R keeps spreading like Q."""

from __future__ import annotations

import numpy as np
import pytest

from gmctl.errors import InputError
from gmctl.hand.collision import SelfCollisionChecker
from gmctl.heuristic.loading import baseline_kdtree, generation_forest
from gmctl.heuristic.scaling import ReachScale, StandardisedReach, measure_reach_scale
from gmctl.heuristic.training import fingertip_codes
from gmctl.manifold.dream import dream
from gmctl.manifold.evolve import EvolutionParams
from gmctl.manifold.heuristics import load_heuristic
from gmctl.planner.search import DEFAULT_ALPHA, SearchSpace
from gmctl.store import Store

#: Grasp-like clusters (as in test_dream): experiences concentrated 0.05 rad around them.
CENTRES = np.array([[0.2, -0.3, 0.8, -0.3, 0.8, -0.3, 0.8],
                    [1.0, -0.4, 0.7, -0.4, 0.7, -0.4, 0.7]])
FOREST = {"n_trees": 3, "max_depth": 8}


def concentrated_experiences(seed, n=40):
    rng = np.random.default_rng(seed)
    joints = np.clip(CENTRES[np.arange(n) % 2] + rng.normal(0, 0.05, (n, 7)), [0] + [-1.5] * 6, [1.5] * 7)
    with SelfCollisionChecker() as checker:
        joints = joints[~checker.in_collision(joints)]
    n = len(joints)
    return {"joints": joints, "object": np.array(["box"] * n), "code": fingertip_codes(joints),
            "r": rng.uniform(0.0, 0.02, n), "quality": np.full(n, 0.1)}


@pytest.fixture(scope="module")
def evolved_store(tmp_path_factory):
    """Generation 0 and 3 dreams on concentrated experiences (beta = rho: the manifold moves fast;
    BIC up to 4 components, half the time of the default 8)."""
    store = Store(tmp_path_factory.mktemp("scale") / "store")
    params = EvolutionParams(n_samples=4000, beta=0.005, rho=0.005, m_max=4)
    with store.lock():
        dream(store, params, 0, FOREST)
    for k in range(3):
        store.add_experiences(concentrated_experiences(k), source="import")
        with store.lock():
            dream(store, params, 0, FOREST)
    return store


def spans(heuristic, kind, obj, tree):
    """p10-p90 spans of Q1's upper bound and of R over the top-level table."""
    space = SearchSpace.for_object(tree, obj, heuristic, kind, alpha=1.0)
    top = space.table((space.start_nodes,) * 3, bound_iterations=40)
    q, r = top.q_upper[top.valid], top.reach[top.valid]
    return np.subtract(*np.percentile(q, [90, 10])), np.subtract(*np.percentile(r, [90, 10]))


def test_alpha_r_spreads_like_q_at_generation_0_and_after_evolution(evolved_store, box, box_tree):
    obj, tree = box, box_tree   # the box and its hierarchy with the default parameters (the session's)
    ratios, raw_spans = {}, {}
    for index in (0, 3):
        forest = generation_forest(evolved_store.load_generation(index))
        q_span, r_span = spans(forest, "forest", obj, tree)
        ratios[index] = DEFAULT_ALPHA["forest"] * r_span / q_span
        raw_spans[index] = spans(forest.raw, "forest", obj, tree)[1]
    # the evolution moved the raw log density's spread (about 4x here) ...
    assert raw_spans[3] > 1.5 * raw_spans[0]
    # ... but alpha R's spread relative to Q's stays within a factor 2 between the generations
    # (1.4x with these small test forests, 1.9x with BIC up to 8 components; 1.1-1.3x with the
    # default ones, docs/manifold-defaults.md)
    assert 0.5 < ratios[3] / ratios[0] < 2.0
    assert all(0.33 < ratio < 3.0 for ratio in ratios.values())
    assert abs(np.log(ratios[3] / ratios[0])) < abs(np.log(raw_spans[3] / raw_spans[0]))
    kd_q, kd_r = spans(baseline_kdtree(evolved_store.load_generation(0)), "kdtree", obj, tree)
    assert 0.5 < DEFAULT_ALPHA["kdtree"] * kd_r / kd_q < 2.0


def test_scale_is_stored_per_generation_and_used_by_the_planner(evolved_store):
    stored = [evolved_store.load_generation(i).stats["reach_scale"] for i in range(4)]
    forest_scales = [ReachScale.from_dict(s["forest"]) for s in stored]
    assert len({s.center for s in forest_scales}) == 4  # measured anew on every generation's samples
    assert all(s["kdtree"] == stored[0]["kdtree"] for s in stored)  # the baseline does not evolve
    loaded = load_heuristic(evolved_store, "forest")
    heuristic, index = loaded.model, loaded.generation
    assert loaded.kind == "forest" and loaded.source_sha256 == evolved_store.load_generation(3).sha256
    assert index == 3 and isinstance(heuristic, StandardisedReach)
    latest = evolved_store.load_generation(3)
    codes = np.random.default_rng(0).uniform(0.0, 0.1, (5, 6))
    _, raw = heuristic.raw.predict(codes)
    _, standardised = heuristic.predict(codes)
    np.testing.assert_allclose(standardised, (raw - forest_scales[3].center) / forest_scales[3].spread)
    # on its own training samples the standardised R spans 1 between p10 and p90
    # (a random subset: the rows are ordered, old samples first, new ones last)
    train = latest.samples[np.random.default_rng(1).choice(len(latest.samples), 1500, replace=False)]
    _, own = heuristic.predict(fingertip_codes(train))
    assert np.subtract(*np.percentile(own, [90, 10])) == pytest.approx(1.0, rel=0.15)
    assert heuristic.n_features_in_ == heuristic.raw.n_features_in_


def test_scale_refuses_degenerate_input():
    class Constant:
        def predict(self, X):
            return np.zeros((len(X), 7)), np.zeros(len(X))

    with pytest.raises(InputError, match="no spread"):
        measure_reach_scale(Constant(), np.zeros((50, 7)))
    with pytest.raises(InputError, match="shape"):
        measure_reach_scale(Constant(), np.zeros((50, 6)))
    with pytest.raises(InputError, match="spread"):
        ReachScale.from_dict({"center": 0.0, "spread": 0.0, "n": 5})
