"""R* decides by its data whether it can plan an object (RStar.covers), not by the mesh."""

from __future__ import annotations

import numpy as np

from gmctl.heuristic.rstar import CoverageTest, RStar, coverage, object_queries, trained_bounds
from gmctl.objects import load_object

#: Bounds as R* trained on rivella and box has them: fingertips 4-19 cm apart, r 0-6.4 cm.
LOW = np.array([0.05, 0.056, 0.041, 1.4, 1.4, 0.33, 0.003])
HIGH = np.array([0.195, 0.187, 0.142, 1.99, 1.99, 2.0, 0.064])


def test_coverage_counts_the_spannable_queries_with_r_inside():
    test = CoverageTest(margin=0.0, min_share=0.8, min_spannable=2)
    inside = np.array([0.1, 0.1, 0.1, 1.5, 1.5, 1.0, 0.02])
    far = inside.copy()
    far[6] = 0.2  # r outside the trained range
    unspannable = inside.copy()
    unspannable[0] = 0.5  # fingertips further apart than any experience
    result = coverage(np.array([inside, inside, inside, far, unspannable]), LOW, HIGH, test)
    assert result["spannable"] == 4 and result["share"] == 0.75 and not result["covers"]
    assert coverage(np.array([inside] * 4 + [far]), LOW, HIGH, CoverageTest(margin=0.0, min_share=0.8,
                                                                            min_spannable=2))["covers"]
    # the margin widens the range by a share of its width: r = 0.07 is in with 10 %, out without
    near = inside.copy()
    near[6] = 0.07
    assert coverage(np.array([near] * 3), LOW, HIGH, CoverageTest(margin=0.1, min_spannable=1))["covers"]
    assert not coverage(np.array([near] * 3), LOW, HIGH, CoverageTest(margin=0.0, min_spannable=1))["covers"]
    assert coverage(np.zeros((0, 7)), LOW, HIGH)["share"] is None


def test_objects_of_the_training_size_are_covered_and_big_ones_are_not():
    rstar = RStar(forest=None, mesh_hashes=[], generation=3,
                  meta={"input_low": LOW.tolist(), "input_high": HIGH.tolist()})
    # never trained on ball's mesh, yet its grasps lie in the data: covered
    assert rstar.covers(load_object("ball")) and rstar.covers(load_object("box"))
    big = rstar.coverage(load_object("rivella_big"))
    assert not big["covers"] and big["by"] == "data"


def test_a_model_without_bounds_falls_back_to_the_meshes_it_saw():
    box = load_object("box")
    old = RStar(forest=None, mesh_hashes=[box.mesh_hash], generation=1, meta={})
    assert old.covers(box) and not old.covers(load_object("ball"))
    assert old.coverage(box)["by"] == "mesh"


def test_queries_and_bounds_are_what_they_say():
    box = load_object("box")
    queries = object_queries(box, CoverageTest(triples=50, seed=3))
    assert queries.shape == (50, 7)
    assert np.array_equal(queries, object_queries(box, CoverageTest(triples=50, seed=3)))
    # r is at most the largest centre-of-mass-to-vertex distance; distances at most the diagonal
    assert np.all(queries[:, 6] <= box.torque_scale + 1e-9)
    assert np.all(queries[:, :3] <= np.linalg.norm([0.05, 0.09, 0.14]) + 1e-9)
    X = np.column_stack([np.linspace(0, 1, 101)] * 7)
    low, high = trained_bounds(X)
    assert np.allclose(low, 0.01) and np.allclose(high, 0.99)
