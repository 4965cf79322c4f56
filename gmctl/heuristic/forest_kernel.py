"""The forest's prediction (Eq. 9 and 10) compiled with numba: one input row at a time.

:meth:`gmctl.heuristic.forest.ProbabilisticForest.predict` for the small batches the planner
asks for (a search table of tens of rows, R*'s neighbours one by one): walk each tree to its
leaf, evaluate the leaf's linear model and its predictive scale, average the means, and take
the log of the mixture density of that average, with no temporaries of shape (N, T, ...). The
numpy arrays of the fitted forest go in unchanged; :meth:`~.ProbabilisticForest.log_density`
(numpy, batched) computes the same density and a test holds the two together.

On a 10-tree forest it takes 0.014 ms for one row where the numpy version spent 0.13 ms, and
0.3 ms for 64 rows against 0.57 ms (the overhead of numpy's array calls); at 1000 rows the two
are about even, so :meth:`~.ProbabilisticForest.predict` sends only batches under
``KERNEL_MAX_ROWS`` here.
"""

from __future__ import annotations

import math

import numpy as np

from gmctl.compiled import compiled

_LOG_2PI = math.log(2.0 * math.pi)


@compiled
def predict(X: np.ndarray, x_mean: np.ndarray, x_scale: np.ndarray, tree_root: np.ndarray, node_feature: np.ndarray,
            node_threshold: np.ndarray, node_left: np.ndarray, node_right: np.ndarray, node_leaf: np.ndarray,
            leaf_weights: np.ndarray, leaf_a_inv: np.ndarray, leaf_precision_factor: np.ndarray,
            leaf_log_det_sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Expected configuration (N, d) and its log density (N,) for inputs X (N, p).

    The arrays are the fitted attributes of :class:`~gmctl.heuristic.forest.ProbabilisticForest`
    of the same names (their shapes are in its docstring).
    """
    n, p = X.shape
    n_trees, d = tree_root.shape[0], leaf_weights.shape[2]
    theta, reach = np.zeros((n, d)), np.empty(n)
    phi, leaves, scales = np.empty(p + 1), np.empty(n_trees, dtype=np.int64), np.empty(n_trees)
    means, whitened, log_tree = np.empty((n_trees, d)), np.empty(d), np.empty(n_trees)
    for row in range(n):
        for i in range(p):
            phi[i] = (X[row, i] - x_mean[i]) / x_scale[i]
        phi[p] = 1.0
        for t in range(n_trees):
            node = tree_root[t]
            while node_leaf[node] < 0:
                node = node_left[node] if X[row, node_feature[node]] <= node_threshold[node] else node_right[node]
            leaf = node_leaf[node]
            leaves[t] = leaf
            quadratic = 0.0
            for i in range(p + 1):
                inner = 0.0
                for j in range(p + 1):
                    inner += leaf_a_inv[leaf, i, j] * phi[j]
                quadratic += phi[i] * inner
            scales[t] = 1.0 + quadratic
            for k in range(d):
                total = 0.0
                for i in range(p + 1):
                    total += phi[i] * leaf_weights[leaf, i, k]
                means[t, k] = total
                theta[row, k] += total
        for k in range(d):
            theta[row, k] /= n_trees
        top = -np.inf
        for t in range(n_trees):
            leaf = leaves[t]
            for i in range(d):
                total = 0.0
                for j in range(i, d):   # the factor is upper triangular
                    total += leaf_precision_factor[leaf, i, j] * (theta[row, j] - means[t, j])
                whitened[i] = total
            mahalanobis = 0.0
            for i in range(d):
                mahalanobis += whitened[i] * whitened[i]
            log_tree[t] = -0.5 * (d * _LOG_2PI + leaf_log_det_sigma[leaf] + d * math.log(scales[t])
                                  + mahalanobis / scales[t])
            top = max(top, log_tree[t])
        total = 0.0
        for t in range(n_trees):
            total += math.exp(log_tree[t] - top)
        reach[row] = top + math.log(total / n_trees)
    return theta, reach


def compile_kernel() -> None:
    """Compile :func:`predict` for the forest's arrays, or load it from numba's cache."""
    p, d = 6, 7
    predict(np.zeros((1, p)), np.zeros(p), np.ones(p), np.zeros(1, dtype=np.intp), np.zeros(1, dtype=np.intp),
            np.full(1, np.inf), np.zeros(1, dtype=np.intp), np.zeros(1, dtype=np.intp), np.zeros(1, dtype=np.intp),
            np.zeros((1, p + 1, d)), np.zeros((1, p + 1, p + 1)), np.eye(d)[None], np.zeros(1))
