"""The probabilistic regression forest (heuristic R / R*)."""

import h5py
import numpy as np
import pytest

from gmctl.errors import InputError, InsufficientDataError, NotFittedError, StoreError
from gmctl.heuristic.forest import ProbabilisticForest

NOISE = 0.01


def piecewise_linear(X):
    """y = A1 x + b1 if x0 < 0.5 else A2 x + b2, x (N, 2) -> y (N, 2)."""
    a1, b1 = np.array([[1.0, 2.0], [-1.0, 0.5]]), np.array([0.0, 1.0])
    a2, b2 = np.array([[-2.0, 1.0], [0.5, 3.0]]), np.array([1.0, -1.0])
    return np.where(X[:, :1] < 0.5, X @ a1.T + b1, X @ a2.T + b2)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(3000, 2))
    Y = piecewise_linear(X) + NOISE * rng.normal(size=(3000, 2))
    X_test = rng.uniform(size=(500, 2))
    return X, Y, X_test, piecewise_linear(X_test)


@pytest.fixture(scope="module")
def forest(data):
    X, Y, _, _ = data
    return ProbabilisticForest(random_state=0).fit(X, Y)


def test_recovers_piecewise_linear_map(data, forest):
    X, Y, X_test, Y_test = data
    theta, _ = forest.predict(X_test)
    error = np.sqrt(((theta - Y_test) ** 2).mean(axis=1))
    away_from_jump = np.abs(X_test[:, 0] - 0.5) > 0.05
    linear = np.linalg.lstsq(np.c_[X, np.ones(len(X))], Y, rcond=None)[0]
    linear_error = np.sqrt(((np.c_[X_test, np.ones(len(X_test))] @ linear - Y_test) ** 2).mean())
    assert np.sqrt((error[away_from_jump] ** 2).mean()) < 1.5 * NOISE
    assert np.sqrt((error ** 2).mean()) < 0.15 * linear_error


@pytest.mark.parametrize("x", [[0.2, 0.3], [0.8, 0.6], [1.3, -0.2]])
def test_density_integrates_to_one_over_the_output(forest, x):
    x = np.array([x])
    means, scales, leaves = forest.predict_components(x)
    assert np.all(np.tril(forest.leaf_precision_factor_, -1) == 0)  # Cholesky factor of Sigma^-1
    sigma = np.linalg.inv(np.swapaxes(forest.leaf_precision_factor_[leaves[0]], 1, 2)
                          @ forest.leaf_precision_factor_[leaves[0]])
    spread = np.sqrt(np.max(sigma[:, [0, 1], [0, 1]] * scales[0][:, None]))
    low, high = means[0].min(axis=0) - 8 * spread, means[0].max(axis=0) + 8 * spread
    # 200 points an axis: steps of about a tenth of the spread, where the Riemann sum of these
    # Gaussians is 1 to 1e-13 (as with 500)
    axes = [np.linspace(low[i], high[i], 200) for i in range(2)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    density = np.exp(forest.log_density(np.repeat(x, len(grid), axis=0), grid))
    cell = (axes[0][1] - axes[0][0]) * (axes[1][1] - axes[1][0])
    assert density.sum() * cell == pytest.approx(1.0, abs=0.03)


def test_density_is_calibrated_to_the_noise(data, forest):
    # Held-out noisy outputs: the mean log density should be that of the true noise,
    # E[log N(e; 0, s^2 I)] = -log(2 pi s^2) - d / 2 for d = 2.
    _, _, X_test, Y_test = data
    noisy = Y_test + NOISE * np.random.default_rng(5).normal(size=Y_test.shape)
    away_from_jump = np.abs(X_test[:, 0] - 0.5) > 0.05
    expected = -np.log(2 * np.pi * NOISE**2) - 1.0
    observed = forest.log_density(X_test, noisy)[away_from_jump].mean()
    assert observed == pytest.approx(expected, abs=0.4)


def test_small_batches_in_the_kernel_and_large_ones_in_numpy_predict_alike(data, forest):
    from gmctl.heuristic.forest import KERNEL_MAX_ROWS

    _, _, X_test, _ = data
    rows = X_test[:KERNEL_MAX_ROWS]                       # numpy: a batch of KERNEL_MAX_ROWS
    theta, reach = forest.predict(rows)
    for start in range(0, KERNEL_MAX_ROWS, 64):           # the kernel: batches of 64
        small_theta, small_reach = forest.predict(rows[start:start + 64])
        np.testing.assert_allclose(small_theta, theta[start:start + 64], rtol=0, atol=1e-12)
        np.testing.assert_allclose(small_reach, reach[start:start + 64], rtol=1e-12)


def test_reach_is_its_own_log_density_at_the_mean(data, forest):
    _, _, X_test, _ = data
    theta, reach = forest.predict(X_test[:50])
    # predict is compiled (gmctl.heuristic.forest_kernel); the numpy path of the components and
    # log_density computes the same mean and density
    means, _, _ = forest.predict_components(X_test[:50])
    np.testing.assert_allclose(theta, means.mean(axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(reach, forest.log_density(X_test[:50], theta), rtol=1e-12)
    # The mean maximises no single tree, but it should beat a point well off it.
    assert np.all(forest.log_density(X_test[:50], theta + 0.5) < reach)


def test_reach_higher_inside_the_training_range(data, forest):
    _, _, X_test, _ = data
    _, inside = forest.predict(X_test)
    _, outside = forest.predict(X_test * 3.0 + 4.0)
    assert np.median(inside) > np.median(outside) + 3.0
    assert np.mean(inside > np.max(outside)) > 0.9


def test_predictive_variance_grows_away_from_the_data(forest):
    # The leaf of the corner [1, 1] in every tree: the scale must grow as we walk away.
    path = np.array([[1.0, 1.0], [1.5, 1.5], [3.0, 3.0], [10.0, 10.0]])
    _, scales, leaves = forest.predict_components(path)
    assert np.all(leaves == leaves[0])  # the same leaves all along: only phi changes
    assert np.all(np.diff(scales, axis=0) > 0)


def test_root_split_finds_the_jump():
    rng = np.random.default_rng(3)
    X = rng.uniform(size=(2000, 3))
    Y = np.where(X[:, :1] < 0.3, 0.0, 1.0) + 0.05 * rng.normal(size=(2000, 2))
    forest = ProbabilisticForest(n_trees=3, random_state=1).fit(X, Y)
    roots = forest.tree_root_
    assert np.all(forest.node_feature_[roots] == 0)
    np.testing.assert_allclose(forest.node_threshold_[roots], 0.3, atol=0.04)


def test_splits_invariant_under_linear_rescaling_of_outputs(data):
    X, Y, X_test, _ = data
    M = np.array([[300.0, -2.0], [0.5, 0.01]])
    offset = np.array([7.0, -40.0])
    base = ProbabilisticForest(n_trees=3, random_state=5).fit(X, Y)
    mapped = ProbabilisticForest(n_trees=3, random_state=5).fit(X, Y @ M.T + offset)
    np.testing.assert_array_equal(base.node_feature_, mapped.node_feature_)
    np.testing.assert_array_equal(base.node_threshold_, mapped.node_threshold_)
    # The leaf models move with the outputs: theta maps along, the density by the Jacobian.
    theta, reach = base.predict(X_test)
    theta_m, reach_m = mapped.predict(X_test)
    np.testing.assert_allclose(theta_m, theta @ M.T + offset, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(reach_m, reach - np.log(abs(np.linalg.det(M))), atol=1e-5)


def test_round_trip_through_arrays_and_hdf5(tmp_path, data, forest):
    _, _, X_test, _ = data
    arrays = forest.to_arrays()
    assert all(isinstance(v, np.ndarray) and v.dtype != object for v in arrays.values())
    path = tmp_path / "forest.h5"
    with h5py.File(path, "w") as fh:
        for key, value in arrays.items():
            fh[key] = value
    with h5py.File(path, "r") as fh:
        loaded = ProbabilisticForest.from_arrays({key: fh[key][()] for key in fh})
    theta, reach = forest.predict(X_test)
    theta_l, reach_l = loaded.predict(X_test)
    np.testing.assert_array_equal(theta, theta_l)
    np.testing.assert_array_equal(reach, reach_l)
    assert loaded.random_state == 0 and loaded.min_samples_leaf == forest.min_samples_leaf_


def test_from_arrays_refuses_damaged_or_foreign_arrays(forest):
    arrays = forest.to_arrays()
    del arrays["leaf_weights"]
    with pytest.raises(StoreError, match="leaf_weights"):
        ProbabilisticForest.from_arrays(arrays)
    arrays = forest.to_arrays()
    arrays["format_version"] = np.array(99)
    with pytest.raises(StoreError, match="version"):
        ProbabilisticForest.from_arrays(arrays)


def test_unfitted_forest_refuses_to_predict():
    forest = ProbabilisticForest()
    with pytest.raises(NotFittedError, match="fit"):
        forest.predict(np.zeros((1, 6)))
    with pytest.raises(NotFittedError):
        forest.log_density(np.zeros((1, 6)), np.zeros((1, 7)))
    with pytest.raises(NotFittedError):
        forest.to_arrays()


def test_same_random_state_same_forest(data):
    X, Y, _, _ = data
    first = ProbabilisticForest(n_trees=3, random_state=11).fit(X, Y).to_arrays()
    second = ProbabilisticForest(n_trees=3, random_state=11).fit(X, Y).to_arrays()
    other = ProbabilisticForest(n_trees=3, random_state=12).fit(X, Y).to_arrays()
    assert first.keys() == second.keys()
    for key in first:
        np.testing.assert_array_equal(first[key], second[key], err_msg=key)
    assert not np.array_equal(first["node_threshold"], other["node_threshold"])


def test_parallel_fit_equals_serial_fit(data):
    X, Y, _, _ = data
    serial = ProbabilisticForest(n_trees=2, random_state=4).fit(X[:800], Y[:800]).to_arrays()
    parallel = ProbabilisticForest(n_trees=2, random_state=4, n_jobs=2).fit(X[:800], Y[:800])
    for key, value in parallel.to_arrays().items():
        np.testing.assert_array_equal(value, serial[key], err_msg=key)


def test_routing_matches_the_split_statistics_with_tied_inputs():
    # Discrete inputs (many ties): training samples must reach the leaves they were counted in.
    rng = np.random.default_rng(8)
    X = rng.integers(0, 5, size=(1500, 3)).astype(float)
    Y = np.c_[X[:, 0] * 2 - X[:, 1], X[:, 2] ** 2] + 0.1 * rng.normal(size=(1500, 2))
    forest = ProbabilisticForest(n_trees=1, bootstrap=False, min_samples_split=10).fit(X, Y)
    leaves = forest.apply(X)[:, 0]
    counts = np.bincount(leaves, minlength=forest.leaf_n_samples_.shape[0])
    np.testing.assert_array_equal(counts, forest.leaf_n_samples_)
    assert forest.leaf_n_samples_.min() >= forest.min_samples_leaf_
    assert forest.leaf_n_samples_.shape[0] > 5


def test_grasp_shaped_data_and_other_widths():
    rng = np.random.default_rng(2)
    joints = rng.uniform(-1.5, 1.5, size=(1500, 7))
    codes = np.c_[np.abs(np.sin(joints[:, :6])), rng.uniform(size=1500)]  # p = 7, as for R*
    forest = ProbabilisticForest(n_trees=2, max_depth=4, random_state=0).fit(codes, joints)
    theta, reach = forest.predict(codes[:5])
    assert theta.shape == (5, 7) and reach.shape == (5,)
    np.testing.assert_allclose(theta, forest.predict_components(codes[:5])[0].mean(axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(reach, forest.log_density(codes[:5], theta), rtol=1e-12)
    assert forest.min_samples_leaf_ == 16  # 2 (p + 1)
    assert forest.depth_ <= 4
    single_theta, single_reach = forest.predict(codes[0])  # one vector is a batch of one
    np.testing.assert_array_equal(single_theta[0], theta[0])
    scalar = ProbabilisticForest(n_trees=2, random_state=0).fit(codes[:, :1], joints[:, 0])
    theta1, _ = scalar.predict(codes[:3, :1])
    assert theta1.shape == (3, 1)
    assert scalar.predict(np.zeros((0, 1)))[0].shape == (0, 1)


def test_bad_input_is_refused_with_a_clear_error(forest):
    with pytest.raises(InputError, match="fitted with 2"):
        forest.predict(np.zeros((3, 6)))
    with pytest.raises(InputError, match="non-finite"):
        forest.predict(np.array([[0.1, np.nan]]))
    with pytest.raises(InputError, match="rows"):
        ProbabilisticForest().fit(np.zeros((30, 2)), np.zeros((29, 2)))
    with pytest.raises(InputError, match="n_trees"):
        ProbabilisticForest(n_trees=0).fit(np.zeros((30, 2)), np.zeros((30, 2)))
    with pytest.raises(InputError, match="ridge"):
        ProbabilisticForest(ridge=-1.0).fit(np.zeros((30, 2)), np.zeros((30, 2)))
    with pytest.raises(InsufficientDataError, match="too few"):
        ProbabilisticForest().fit(np.zeros((3, 6)), np.zeros((3, 7)))


def test_constant_outputs_and_inputs_do_not_break_the_fit():
    X = np.c_[np.linspace(0, 1, 200), np.ones(200)]
    Y = np.c_[np.full(200, 2.0), np.linspace(-1, 1, 200)]
    forest = ProbabilisticForest(n_trees=2, random_state=0).fit(X, Y)
    theta, reach = forest.predict(X[::20])
    np.testing.assert_allclose(theta[:, 0], 2.0, atol=1e-6)
    np.testing.assert_allclose(theta[:, 1], Y[::20, 1], atol=1e-3)
    assert np.all(np.isfinite(reach))
