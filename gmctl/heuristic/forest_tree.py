"""Growing one tree of the probabilistic regression forest (``gmctl.heuristic.forest``).

The estimator (settings, prediction, storage) is ``forest.py``; this module builds the
trees it averages:

- ``fit_tree``: one bootstrap (by weights: a sample drawn k times carries weight k), the
  tree grown level by level (``grow``) and its leaves' Bayesian linear regressions fitted
  at once (``fit_leaves``).
- ``best_splits``: the split search of all nodes of a level and all features in one pass.
  The gain is the Gaussian information gain of the whitened outputs,
  I = H(S) - sum_i |S_i| / |S| H(S_i), H(S) = 0.5 log((2 pi e)^d |Lambda_S|); the candidate
  thresholds of a feature are ``n_thresholds`` quantiles of it in the node.
- ``concatenate_trees``: the per-tree arrays stacked into the forest's flat arrays.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
import scipy.sparse

from gmctl.errors import InputError

#: Ridge added to the (whitened) output covariance of a node before its log-determinant.
SPLIT_COV_RIDGE = 1e-6
#: A split must raise the information by more than this (nats) to be made.
MIN_SPLIT_GAIN = 1e-9

def whitening(Y_centred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Matrices M, M^-1 with cov(Y M^T) = I (directions without spread kept as they are).

    Parameters
    ----------
    Y_centred : numpy.ndarray, shape (N, d)

    Returns
    -------
    to_white, from_white : numpy.ndarray, shape (d, d)
    """
    cov = np.atleast_2d(Y_centred.T @ Y_centred / Y_centred.shape[0])
    values, vectors = np.linalg.eigh(cov)
    floor = max(float(values.max()), 1e-300) * 1e-12
    values = np.where(values > floor, values, max(floor, 1e-300))
    if float(cov.max(initial=0.0)) <= 0.0:
        values = np.ones_like(values)  # constant outputs: nothing to whiten
    root = np.sqrt(values)
    return (vectors / root).T, vectors * root


def tree_seeds(random_state: Any, n_trees: int) -> list[np.random.SeedSequence]:
    """One independent seed per tree from ``random_state`` (int, Generator or None)."""
    if isinstance(random_state, np.random.Generator):
        entropy: int | None = int(random_state.integers(0, 2**63 - 1))
    elif random_state is None or isinstance(random_state, numbers.Integral):
        entropy = None if random_state is None else int(random_state)
        if entropy is not None and entropy < 0:
            raise InputError(f"random_state must be >= 0, got {random_state}")
    else:
        raise InputError(
            f"random_state must be an int, a numpy Generator or None, not {random_state!r}")
    return np.random.SeedSequence(entropy).spawn(n_trees)


def fit_tree(X: np.ndarray, X_std: np.ndarray, Y_white: np.ndarray, seed: np.random.SeedSequence,
             bootstrap: bool, settings: dict) -> tuple:
    """Grow one tree and fit its leaves (a module-level function so joblib can ship it).

    With ``bootstrap`` the tree sees ``round(settings["max_samples"] * n)`` draws with
    replacement (all n without ``max_samples``), as weights; without, every sample once.

    Returns
    -------
    tuple of arrays
        feature, threshold, left, right, leaf (per node, tree-local indices), depth, leaf
        weights (L, p+1, d), A^-1 (L, p+1, p+1), Sigma (L, d, d) in whitened units, leaf
        distinct-sample counts (L,).
    """
    n = X.shape[0]
    if bootstrap:
        rng = np.random.default_rng(seed)
        draws = max(int(round(float(settings.get("max_samples", 1.0)) * n)), 1)
        counts = np.bincount(rng.integers(0, n, size=draws), minlength=n)
        drawn = np.flatnonzero(counts)
        weight = counts[drawn].astype(np.float64)
    else:
        drawn = np.arange(n)
        weight = np.ones(n)
    X, X_std, Y_white = X[drawn], X_std[drawn], Y_white[drawn]
    nodes, sample_leaf = grow(X, Y_white, weight, settings)
    leaves = fit_leaves(X_std, Y_white, weight, sample_leaf, int(nodes[4].max()) + 1, settings)
    return nodes + leaves


def grow(X: np.ndarray, Yw: np.ndarray, weight: np.ndarray, settings: dict) -> tuple[tuple, np.ndarray]:
    """Grow one tree level by level on (distinct, weighted) samples.

    Parameters
    ----------
    X : numpy.ndarray, shape (n, p)
        Raw inputs.
    Yw : numpy.ndarray, shape (n, d)
        Whitened outputs.
    weight : numpy.ndarray, shape (n,)
        Bootstrap multiplicities (>= 1).

    Returns
    -------
    nodes : tuple
        (feature, threshold, left, right, leaf, depth) with tree-local node indices.
    sample_leaf : numpy.ndarray of int, shape (n,)
        Leaf of each sample.
    """
    n, p = X.shape
    d = Yw.shape[1]
    max_depth, min_split = settings["max_depth"], settings["min_split"]
    min_leaf = settings["min_leaf"]
    n_thr = settings["n_thresholds"]
    upper_i, upper_j = np.triu_indices(d)
    # Per-sample sufficient statistics: weight, weighted y, weighted y y^T (packed upper).
    stats = np.empty((n, 1 + d + upper_i.size))
    stats[:, 0] = weight
    stats[:, 1:1 + d] = weight[:, None] * Yw
    stats[:, 1 + d:] = stats[:, 1 + upper_i] * Yw[:, upper_j]
    X_by_feature = np.ascontiguousarray(X.T)  # (p, n): one feature's values are contiguous
    order_by_feature = [np.argsort(X_by_feature[j], kind="stable") for j in range(p)]
    has_ties = [bool(np.any(np.diff(X_by_feature[j, order]) == 0))
                for j, order in enumerate(order_by_feature)]

    feature, threshold, left, right, leaf = [], [], [], [], []
    node_of = np.zeros(n, dtype=np.intp)  # level-local node of each sample; -1 once in a leaf
    sample_leaf = np.full(n, -1, dtype=np.intp)
    level_start, n_level, n_leaves, depth = 0, 1, 0, 0
    while n_level:
        active = node_of >= 0
        count = np.bincount(node_of[active], minlength=n_level)
        can_split = (count >= min_split) & (count >= 2 * min_leaf) & (depth < max_depth)
        best_feature = np.zeros(n_level, dtype=np.intp)
        best_threshold = np.full(n_level, np.inf)
        splits = np.zeros(n_level, dtype=bool)
        if can_split.any():
            cand = np.flatnonzero(can_split)
            gain, feat, thr = best_splits(X_by_feature, stats, node_of, cand, count[cand],
                                           order_by_feature, has_ties,
                                           n_thr, min_leaf, d)
            ok = gain > MIN_SPLIT_GAIN
            splits[cand[ok]] = True
            best_feature[cand[ok]] = feat[ok]
            best_threshold[cand[ok]] = thr[ok]
        # Node ids: this level is [level_start, level_start + n_level); children follow in order.
        ids = level_start + np.arange(n_level)
        n_child = 2 * int(splits.sum())
        child_left = np.full(n_level, -1, dtype=np.intp)
        child_left[splits] = 2 * np.arange(n_child // 2)  # level-local index in the next level
        leaf_id = np.full(n_level, -1, dtype=np.intp)
        leaf_id[~splits] = n_leaves + np.arange(int((~splits).sum()))
        n_leaves += int((~splits).sum())
        next_start = level_start + n_level
        feature.append(best_feature)
        threshold.append(best_threshold)
        left.append(np.where(splits, next_start + child_left, ids))
        right.append(np.where(splits, next_start + child_left + 1, ids))
        leaf.append(leaf_id)
        # Route the samples.
        rows = np.flatnonzero(active)
        node = node_of[rows]
        settled = ~splits[node]
        sample_leaf[rows[settled]] = leaf_id[node[settled]]
        node_of[rows[settled]] = -1
        rows, node = rows[~settled], node[~settled]
        goes_right = X[rows, best_feature[node]] > best_threshold[node]
        node_of[rows] = child_left[node] + goes_right
        level_start, n_level = next_start, n_child
        depth += 1 if n_child else 0
    nodes = (np.concatenate(feature), np.concatenate(threshold), np.concatenate(left),
             np.concatenate(right), np.concatenate(leaf), depth)
    return nodes, sample_leaf


def best_splits(X_by_feature: np.ndarray, stats: np.ndarray, node_of: np.ndarray, cand: np.ndarray, cand_count: np.ndarray, order_by_feature: list, has_ties: list,
                 n_thr: int, min_leaf: int, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The best (feature, threshold) of each candidate node, all features in one pass.

    For every feature the node's samples are taken in feature order; the ``n_thr`` quantile
    positions (moved back to the start of a run of equal values) cut them into ``n_thr + 1``
    bins; one sparse product sums the statistics per (feature, node, bin) and cumulative sums
    over the bins give every candidate's left part.

    Parameters
    ----------
    X_by_feature : numpy.ndarray, shape (p, n)
        Inputs, one feature per row.
    stats : numpy.ndarray, shape (n, K)
        Per-sample weight, weighted whitened output and packed weighted outer product.
    node_of : numpy.ndarray of int, shape (n,)
        Level-local node of each sample (-1: already in a leaf).
    cand : numpy.ndarray of int, shape (m,)
        The level-local nodes to consider, ascending.
    cand_count : numpy.ndarray of int, shape (m,)
        Their numbers of distinct samples.
    order_by_feature : list of p arrays of int, shape (n,)
        Samples sorted by each feature (fixed for the tree).
    has_ties : list of p bool
        Whether a feature has repeated values (otherwise the tie handling is skipped).
    n_thr, min_leaf, d : int
        Candidates per feature, fewest distinct samples per side, output dimension.

    Returns
    -------
    gain, feature, threshold : numpy.ndarray, shape (len(cand),)
    """
    p, n = X_by_feature.shape
    m = cand.size
    compact = np.full(int(node_of.max()) + 2, -1, dtype=np.intp)  # node -> candidate index
    compact[cand] = np.arange(m)
    member = compact[node_of]  # node_of == -1 maps to compact[-1] == -1
    selected = np.flatnonzero(member >= 0)
    n_sel = selected.size
    starts = np.concatenate(([0], np.cumsum(cand_count)[:-1]))
    quantile = np.arange(1, n_thr + 1)
    positions = starts[:, None] + (cand_count[:, None] * quantile) // (n_thr + 1)  # (m, n_thr)
    sort_dtype = np.int16 if m < 2**15 else np.intp  # int16 sorts by radix
    columns = np.empty((n, p), dtype=np.intp)
    thresholds = np.empty((p, m, n_thr))
    left_count = np.empty((p, m, n_thr), dtype=np.intp)
    segment = np.repeat(np.arange(m), cand_count)  # candidate node of each sorted position
    index = np.arange(n_sel)
    for j in range(p):
        order = order_by_feature[j]
        order = order[member[order] >= 0]
        order = order[np.argsort(member[order].astype(sort_dtype), kind="stable")]
        values = X_by_feature[j, order]
        if has_ties[j]:  # move each cut back to the start of its run of equal values
            run_start = np.ones(n_sel, dtype=bool)
            run_start[1:] = values[1:] != values[:-1]
            run_start[starts] = True
            cut = np.maximum.accumulate(np.where(run_start, index, 0))[positions]
        else:
            cut = positions  # first sorted position right of the threshold
        left_count[j] = cut - starts[:, None]
        below = values[np.maximum(cut - 1, 0)]
        above = values[cut]
        middle = 0.5 * (below + above)
        thresholds[j] = np.where(middle < above, middle, below)
        # Bin of each sorted position: cuts at or before it, counted within its node.
        bin_in_level = np.cumsum(np.bincount(cut.ravel(), minlength=n_sel))[:n_sel] + segment
        columns[order, j] = bin_in_level + j * m * (n_thr + 1)
    n_bins = p * m * (n_thr + 1)
    indicator = scipy.sparse.csr_matrix(
        (np.ones(n_sel * p), columns[selected].ravel(), np.arange(0, n_sel * p + 1, p)),
        shape=(n_sel, n_bins),
    )
    binned = np.asarray(indicator.T @ stats[selected]).reshape(p, m, n_thr + 1, -1)
    cumulative = np.cumsum(binned, axis=2)
    total = cumulative[0, :, -1, :]  # (m, K)
    left_stats = cumulative[:, :, :-1, :]  # (p, m, n_thr, K)
    # Log-determinants only where both sides are large enough (deep nodes have few such cuts).
    valid = (left_count >= min_leaf) & (cand_count[None, :, None] - left_count >= min_leaf)
    w_total = total[:, 0]
    log_det_total = _log_det(total, d)
    node_of_valid = np.nonzero(valid)[1]
    left_valid = left_stats[valid]  # (V, K)
    right_valid = total[node_of_valid] - left_valid
    gain = np.full((p, m, n_thr), -np.inf)
    gain[valid] = 0.5 * (log_det_total[node_of_valid]
                         - (left_valid[:, 0] * _log_det(left_valid, d)
                            + right_valid[:, 0] * _log_det(right_valid, d))
                         / w_total[node_of_valid])
    gain[~np.isfinite(gain)] = -np.inf
    flat = gain.transpose(1, 0, 2).reshape(m, p * n_thr)
    best = np.argmax(flat, axis=1)
    best_feature, best_q = np.divmod(best, n_thr)
    rows = np.arange(m)
    return flat[rows, best], best_feature, thresholds[best_feature, rows, best_q]


def _log_det(summed: np.ndarray, d: int) -> np.ndarray:
    """log |Lambda + ridge I| of the weighted outputs summarised in ``summed``.

    Parameters
    ----------
    summed : numpy.ndarray, shape (..., 1 + d + d (d + 1) / 2)
        Sums of weight, weight * y and weight * y y^T (packed upper triangle).
    d : int

    Returns
    -------
    numpy.ndarray, shape (...)
        NaN where the matrix is not positive definite.
    """
    w = np.maximum(summed[..., 0], 1e-300)[..., None]
    mean = summed[..., 1:1 + d] / w
    # Gather the packed upper triangle into full matrices in one take (no scatter).
    cov = np.take(summed, 1 + d + _packed_index(d), axis=-1) / w[..., None]
    cov -= mean[..., :, None] * mean[..., None, :]
    cov += SPLIT_COV_RIDGE * np.eye(d)
    sign, log_det = np.linalg.slogdet(cov)
    return np.where(sign > 0, log_det, np.nan)


def _packed_index(d: int) -> np.ndarray:
    """(d, d) positions of each matrix entry in the packed upper triangle of ``np.triu_indices``."""
    packed = np.empty((d, d), dtype=np.intp)
    upper_i, upper_j = np.triu_indices(d)
    packed[upper_i, upper_j] = np.arange(upper_i.size)
    packed[upper_j, upper_i] = np.arange(upper_i.size)
    return packed


def fit_leaves(X_std: np.ndarray, Yw: np.ndarray, weight: np.ndarray, sample_leaf: np.ndarray, n_leaves: int, settings: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bayesian linear regression in every leaf at once (whitened outputs).

    Returns
    -------
    tuple
        W (L, p+1, d), A^-1 (L, p+1, p+1), Sigma (L, d, d), distinct counts (L,).
    """
    n, p = X_std.shape
    d = Yw.shape[1]
    k = p + 1
    phi = np.empty((n, k))
    phi[:, :p] = X_std
    phi[:, p] = 1.0
    by_leaf = scipy.sparse.csr_matrix(
        (weight, sample_leaf, np.arange(n + 1)), shape=(n, n_leaves)).T.tocsr()
    gram = np.asarray(by_leaf @ (phi[:, :, None] * phi[:, None, :]).reshape(n, k * k))
    gram = gram.reshape(n_leaves, k, k) + settings["ridge"] * np.eye(k)
    moment = np.asarray(by_leaf @ (phi[:, :, None] * Yw[:, None, :]).reshape(n, k * d))
    a_inv = np.linalg.inv(gram)
    a_inv = 0.5 * (a_inv + a_inv.transpose(0, 2, 1))
    w_leaf = a_inv @ moment.reshape(n_leaves, k, d)
    residual = Yw - np.einsum("nk,nkd->nd", phi, w_leaf[sample_leaf])
    spread = np.asarray(by_leaf @ (residual[:, :, None] * residual[:, None, :]).reshape(n, d * d))
    total_weight = np.bincount(sample_leaf, weights=weight, minlength=n_leaves)
    dof = np.maximum(total_weight - k, 1.0)
    sigma = spread.reshape(n_leaves, d, d) / dof[:, None, None]
    sigma = 0.5 * (sigma + sigma.transpose(0, 2, 1)) + settings["noise_floor"] * np.eye(d)
    leaf_count = np.bincount(sample_leaf, minlength=n_leaves)
    return w_leaf, a_inv, sigma, leaf_count


def concatenate_trees(trees: list) -> tuple:
    """Stack per-tree arrays into flat forest arrays with global node and leaf indices."""
    roots, features, thresholds, lefts, rights, leaves = [], [], [], [], [], []
    weights, a_invs, sigmas, counts = [], [], [], []
    node_offset = leaf_offset = depth = 0
    for (feature, threshold, left, right, leaf, tree_depth, w_leaf, a_inv, sigma, count) in trees:
        roots.append(node_offset)
        features.append(feature)
        thresholds.append(threshold)
        lefts.append(left + node_offset)
        rights.append(right + node_offset)
        leaves.append(np.where(leaf >= 0, leaf + leaf_offset, -1))
        weights.append(w_leaf)
        a_invs.append(a_inv)
        sigmas.append(sigma)
        counts.append(count)
        node_offset += feature.shape[0]
        leaf_offset += w_leaf.shape[0]
        depth = max(depth, tree_depth)
    return (np.array(roots, dtype=np.intp), np.concatenate(features), np.concatenate(thresholds),
            np.concatenate(lefts), np.concatenate(rights), np.concatenate(leaves), depth,
            np.concatenate(weights), np.concatenate(a_invs), np.concatenate(sigmas),
            np.concatenate(counts))
