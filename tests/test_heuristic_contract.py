"""The contract every reachability heuristic keeps, in the manner of scikit-learn's estimator checks.

Run on the estimator behind each heuristic kind of :data:`gmctl.heuristic.base.KINDS`: the forest R
(input: the grasp code, p = 6), the kd-tree baseline (p = 6) and R*'s forest (input (code, r),
p = 7, as :func:`gmctl.heuristic.rstar.train_rstar` fits it and :class:`RStar` predicts with it).
"""

from __future__ import annotations

import copy
import inspect
from types import SimpleNamespace

import numpy as np
import pytest

from gmctl.errors import InputError, NotFittedError, StoreError
from gmctl.hand.model import LOWER, UPPER
from gmctl.heuristic.base import KINDS
from gmctl.heuristic.forest import ProbabilisticForest
from gmctl.heuristic.kdtree import KdTreeHeuristic
from gmctl.heuristic.rstar import RStar
from gmctl.heuristic.training import fingertip_codes
from gmctl.planner import search
from gmctl.report import evaluate

N_TRAIN = 400
# small forests: the contract does not depend on the size, and the suite runs on 2 shared cores
SMALL_FOREST = {"n_trees": 3, "max_depth": 6, "min_samples_split": 20}


def _joints(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(LOWER, UPPER, size=(n, 7))


def _inputs(kind: str, joints: np.ndarray, seed: int) -> np.ndarray:
    codes = fingertip_codes(joints)
    if kind != "rstar":
        return codes
    r = np.random.default_rng(seed + 1).uniform(0.0, 0.08, size=len(joints))  # contact radius (m)
    return np.column_stack([codes, r])


#: kind -> (estimator factory taking a seed, the parameters it was built with)
FACTORIES = {
    "forest": lambda seed: ProbabilisticForest(random_state=seed, **SMALL_FOREST),
    "kdtree": lambda seed: KdTreeHeuristic(distance_weight=5.0),
    "rstar": lambda seed: ProbabilisticForest(random_state=seed, **SMALL_FOREST),
}
WIDTH = {"forest": 6, "kdtree": 6, "rstar": 7}


@pytest.fixture(scope="module")
def training():
    """Per kind: X (N, p), Y (N, 7) and a query batch (100, p) from other configurations."""
    data = {}
    for kind in KINDS:
        joints = _joints(N_TRAIN, seed=1)
        data[kind] = (_inputs(kind, joints, 1), joints, _inputs(kind, _joints(100, seed=2), 2))
    return data


@pytest.fixture(scope="module")
def fitted(training):
    return {kind: FACTORIES[kind](0).fit(*training[kind][:2]) for kind in KINDS}


def test_every_kind_has_a_contract_case_and_one_list_of_kinds():
    assert set(FACTORIES) == set(KINDS) == {"forest", "kdtree", "rstar"}
    assert search.KINDS is KINDS and evaluate.KINDS is KINDS


@pytest.mark.parametrize("kind", KINDS)
def test_init_only_stores_its_parameters(kind):
    model = FACTORIES[kind](7)
    for name in inspect.signature(type(model).__init__).parameters:
        if name != "self":
            assert hasattr(model, name), f"{type(model).__name__}.__init__ does not store {name}"
    assert model.random_state == 7 if hasattr(model, "random_state") else True
    assert not [name for name in vars(model) if name.endswith("_")], "fitted attributes set before fit"
    assert not model.is_fitted


@pytest.mark.parametrize("kind", KINDS)
def test_unfitted_models_refuse_to_predict_or_be_stored(kind, training):
    model = FACTORIES[kind](0)
    with pytest.raises(NotFittedError, match="not fitted; call fit"):
        model.predict(training[kind][2])
    with pytest.raises(NotFittedError):
        model.to_arrays()


@pytest.mark.parametrize("kind", KINDS)
def test_fit_returns_self_keeps_its_parameters_and_inputs(kind, training):
    X, Y, _ = training[kind]
    model = FACTORIES[kind](0)
    parameters = copy.deepcopy(vars(model))
    X_before, Y_before = X.copy(), Y.copy()
    assert model.fit(X, Y) is model
    assert model.is_fitted and model.n_features_in_ == WIDTH[kind]
    assert {name: vars(model)[name] for name in parameters} == parameters  # fit changes no parameter
    np.testing.assert_array_equal(X, X_before)
    np.testing.assert_array_equal(Y, Y_before)


@pytest.mark.parametrize("batch", [1, 100])
@pytest.mark.parametrize("kind", KINDS)
def test_predict_shapes_and_finiteness(kind, batch, training, fitted):
    query = training[kind][2][:batch]
    theta, reach = fitted[kind].predict(query)
    assert theta.shape == (batch, 7) and reach.shape == (batch,)
    assert theta.dtype.kind == "f" and reach.dtype.kind == "f"
    assert np.isfinite(theta).all() and np.isfinite(reach).all()
    # a single vector is a batch of one
    one_theta, one_reach = fitted[kind].predict(query[0])
    assert one_theta.shape == (1, 7) and one_reach.shape == (1,)


@pytest.mark.parametrize("kind", KINDS)
def test_predictions_do_not_depend_on_the_rest_of_the_batch(kind, training, fitted):
    query = training[kind][2]
    theta, reach = fitted[kind].predict(query)
    for i in (0, 37, 99):
        row_theta, row_reach = fitted[kind].predict(query[i:i + 1])
        np.testing.assert_allclose(row_theta[0], theta[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(row_reach[0], reach[i], rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_the_same_seed_gives_the_same_model(kind, training):
    X, Y, query = training[kind]
    first, second = FACTORIES[kind](3).fit(X, Y), FACTORIES[kind](3).fit(X, Y)
    a, b = first.to_arrays(), second.to_arrays()
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    for left, right in zip(first.predict(query), second.predict(query), strict=True):
        np.testing.assert_array_equal(left, right)
    refit = first.fit(X, Y)  # fitting again is idempotent
    for left, right in zip(refit.predict(query), second.predict(query), strict=True):
        np.testing.assert_array_equal(left, right)


def test_the_forest_seed_matters(training):
    X, Y, query = training["forest"]
    other = FACTORIES["forest"](4).fit(X, Y).predict(query)[0]
    assert not np.array_equal(FACTORIES["forest"](3).fit(X, Y).predict(query)[0], other)


@pytest.mark.parametrize("kind", KINDS)
def test_arrays_are_numeric_and_round_trip_to_identical_predictions(kind, training, fitted):
    model, query = fitted[kind], training[kind][2]
    arrays = model.to_arrays()
    for name, value in arrays.items():
        assert isinstance(value, np.ndarray), f"{name} is a {type(value).__name__}, not an array"
        assert value.dtype.kind in "biuf", f"{name} has dtype {value.dtype}: not a plain number array"
    # as stored: copies of the arrays, nothing shared with the model
    restored = type(model).from_arrays({name: np.array(value) for name, value in arrays.items()})
    assert restored.is_fitted and restored.n_features_in_ == model.n_features_in_
    for left, right in zip(model.predict(query), restored.predict(query), strict=True):
        np.testing.assert_array_equal(left, right)
    again = restored.to_arrays()
    assert again.keys() == arrays.keys()
    for name in arrays:
        np.testing.assert_array_equal(again[name], arrays[name], err_msg=name)


@pytest.mark.parametrize("kind", KINDS)
def test_damaged_arrays_are_refused(kind, fitted):
    arrays = fitted[kind].to_arrays()
    missing = dict(arrays)
    missing.pop(next(name for name in arrays if name != "format_version"))
    with pytest.raises(StoreError, match="lacks the array"):
        type(fitted[kind]).from_arrays(missing)
    with pytest.raises(StoreError, match="format version"):
        type(fitted[kind]).from_arrays(dict(arrays, format_version=np.array(99)))


@pytest.mark.parametrize("kind", KINDS)
def test_bad_input_is_a_clear_error(kind, training, fitted):
    model, query = fitted[kind], training[kind][2]
    width = WIDTH[kind]
    for wrong in (query[:, :width - 1], np.column_stack([query, query[:, :1]])):
        with pytest.raises(InputError, match=f"model was fitted with {width}; pass rows of {width} values"):
            model.predict(wrong)
    with pytest.raises(InputError, match="non-finite value in row 3"):
        model.predict(np.where(np.arange(len(query))[:, None] == 3, np.nan, query))
    with pytest.raises(InputError, match="numeric array"):
        model.predict([["a"] * width])
    X, Y, _ = training[kind]
    with pytest.raises(InputError, match="X has 400 rows but Y has 399"):
        FACTORIES[kind](0).fit(X, Y[:-1])


def test_rstar_predicts_with_its_forest_and_survives_the_store(training, fitted):
    forest, query = fitted["rstar"], training["rstar"][2]
    rstar = RStar(forest, ["a" * 64], generation=2, meta={"mesh_hashes": ["a" * 64], "generation": 2})
    stored = SimpleNamespace(arrays=forest.to_arrays(), meta=rstar.meta)  # what gmctl.store.rstar reads back
    restored = RStar.from_stored(stored)
    assert restored.generation == 2 and restored.knows("a" * 64)
    for left, middle, right in zip(rstar.predict(query), forest.predict(query), restored.predict(query), strict=True):
        np.testing.assert_array_equal(left, middle)
        np.testing.assert_array_equal(left, right)
