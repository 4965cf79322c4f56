"""The kd-tree baseline heuristic of ref. [14]."""

import numpy as np
import pytest

from gmctl.errors import InputError, NotFittedError, StoreError
from gmctl.heuristic.kdtree import KdTreeHeuristic


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(0)
    joints = rng.uniform(-1.5, 1.5, size=(2000, 7))
    codes = np.c_[0.02 + 0.1 * rng.uniform(size=(2000, 3)), 2.0 * rng.uniform(size=(2000, 3))]
    return codes, joints


def test_returns_the_exact_joints_of_a_stored_code(samples):
    codes, joints = samples
    model = KdTreeHeuristic().fit(codes, joints)
    theta, reach = model.predict(codes[[5, 17, 1999]])
    np.testing.assert_array_equal(theta, joints[[5, 17, 1999]])
    np.testing.assert_array_equal(reach, 0.0)


def test_reach_is_minus_the_weighted_normalised_distance(samples):
    codes, joints = samples
    model = KdTreeHeuristic(distance_weight=5.0).fit(codes, joints)
    query = codes[:50] + 0.01
    theta, reach = model.predict(query)
    low, span = codes.min(axis=0), codes.max(axis=0) - codes.min(axis=0)
    weights = np.array([5.0, 5.0, 5.0, 1.0, 1.0, 1.0])
    stored = (codes - low) / span * weights
    queried = (query - low) / span * weights
    distances = np.linalg.norm(queried[:, None, :] - stored[None, :, :], axis=2)
    np.testing.assert_allclose(reach, -distances.min(axis=1), rtol=1e-12)
    np.testing.assert_array_equal(theta, joints[distances.argmin(axis=1)])
    assert np.all(reach < 0)


def test_distance_dimensions_weigh_more():
    codes = np.array([[0.0] * 6, [1.0] * 6])
    joints = np.array([[0.0] * 7, [1.0] * 7])
    query = np.array([[0.3, 0.3, 0.3, 0.9, 0.9, 0.9]])
    # Unweighted, the normal differences win (nearer the second code); x5 on the distances,
    # the first code is nearer.
    assert KdTreeHeuristic(distance_weight=1.0).fit(codes, joints).predict(query)[0][0, 0] == 1.0
    assert KdTreeHeuristic(distance_weight=5.0).fit(codes, joints).predict(query)[0][0, 0] == 0.0


def test_normalisation_makes_units_irrelevant(samples):
    codes, joints = samples
    query = codes[:100] * 1.01
    theta, reach = KdTreeHeuristic().fit(codes, joints).predict(query)
    in_mm = np.array([1000.0, 1000.0, 1000.0, 1.0, 1.0, 1.0])
    theta_mm, reach_mm = KdTreeHeuristic().fit(codes * in_mm, joints).predict(query * in_mm)
    np.testing.assert_array_equal(theta, theta_mm)
    np.testing.assert_allclose(reach, reach_mm, rtol=1e-9)


def test_round_trip_rebuilds_the_tree(samples):
    codes, joints = samples
    model = KdTreeHeuristic(distance_weight=3.0).fit(codes, joints)
    arrays = model.to_arrays()
    assert "tree" not in " ".join(arrays)
    loaded = KdTreeHeuristic.from_arrays(arrays)
    query = codes[:30] + 0.003
    for mine, theirs in zip(model.predict(query), loaded.predict(query), strict=True):
        np.testing.assert_array_equal(mine, theirs)
    assert loaded.distance_weight == 3.0
    del arrays["codes"]
    with pytest.raises(StoreError, match="codes"):
        KdTreeHeuristic.from_arrays(arrays)


def test_constant_dimension_and_errors(samples):
    codes, joints = samples
    flat = codes.copy()
    flat[:, 4] = 0.5
    theta, reach = KdTreeHeuristic().fit(flat, joints).predict(flat[:3])
    np.testing.assert_array_equal(theta, joints[:3])
    with pytest.raises(NotFittedError):
        KdTreeHeuristic().predict(codes[:1])
    with pytest.raises(InputError, match="fitted with 6"):
        KdTreeHeuristic().fit(codes, joints).predict(np.zeros((2, 7)))
    with pytest.raises(InputError, match="distance_weight"):
        KdTreeHeuristic(distance_weight=0.0).fit(codes, joints)
