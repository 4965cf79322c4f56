"""The probabilistic regression forest of Sec. III-C (heuristic R) and III-D (R*).

Each tree splits the input space with axis-aligned thresholds chosen by the Gaussian
information gain of the *outputs* (ref. [23] of the paper),

    I = H(S) - sum_i |S_i| / |S| H(S_i),   H(S) = 0.5 log((2 pi e)^d |Lambda_S|),

and each leaf holds a Bayesian linear regression with a Gaussian output,

    y = W^T phi(x) + e,  phi(x) = [x_std, 1],  e ~ N(0, Sigma),

whose predictive density is N(W^T phi, Sigma (1 + phi^T A^-1 phi)), A = Phi^T Phi + ridge I:
its spread grows away from the leaf's training inputs. The forest's posterior is the
average of the tree densities (Eq. 8); ``predict`` returns its mean (Eq. 9) and the
log density at that mean (Eq. 10 in log form), the reachability score.

Choices the paper leaves open (recorded here on purpose):

- Split gain is computed on outputs whitened by the covariance of the whole training set,
  with a fixed ridge ``SPLIT_COV_RIDGE`` added in those units. The chosen splits are then
  invariant under any invertible affine map of the outputs (the log-determinant gain is, and
  the ridge scales with the data), so joint angles need no hand-made scaling.
- Split candidates for a feature in a node are ``n_thresholds`` quantiles of that feature in
  the node (midpoints between neighbouring distinct values), so the splits do not depend on
  how the inputs (metres and unitless normal differences in the grasp code) are scaled either.
- The bootstrap is done by weights: a sample drawn k times carries weight k. Sample counts
  for ``min_samples_split`` / ``min_samples_leaf`` are counts of *distinct* samples, so every
  leaf regression is well posed.
- The leaf regression is fitted on whitened outputs (the ``ridge`` prior on W then shrinks
  towards the training mean, and is scale-free) and mapped back exactly to joint space.
  Sigma is the leaf's weighted residual covariance (divided by its degrees of freedom) plus
  ``noise_floor`` times the training covariance.

Everything fitted is held as flat arrays (:meth:`ProbabilisticForest.to_arrays`); prediction
walks all trees for all queries at once, one vectorised step per tree level.
"""

from __future__ import annotations

import numbers
from typing import Mapping

import numpy as np
import scipy.sparse
from joblib import Parallel, delayed  # scikit-learn's dependency

from gmctl.errors import InputError, InsufficientDataError
from gmctl.heuristic.base import Heuristic, check_inputs, check_training_data, require_arrays

#: Ridge added to the (whitened) output covariance of a node before its log-determinant.
SPLIT_COV_RIDGE = 1e-6
#: A split must raise the information by more than this (nats) to be made.
MIN_SPLIT_GAIN = 1e-9
#: Queries are evaluated in chunks of this many rows to bound memory.
PREDICT_CHUNK = 4096

_LOG_2PI = float(np.log(2.0 * np.pi))


class ProbabilisticForest(Heuristic):
    """Regression forest with probabilistic (Bayesian linear) leaves.

    Parameters
    ----------
    n_trees : int
        Number of trees T.
    max_depth : int
        Largest depth of a tree (the root has depth 0).
    min_samples_split : int
        A node with fewer distinct samples is not split.
    min_samples_leaf : int or None
        Fewest distinct samples in a leaf. ``None`` means ``2 * (p + 1)`` for ``p`` input
        features: twice the number of leaf regression weights per output, enough for a
        well-posed regression with residual degrees of freedom left for Sigma.
    n_thresholds : int
        Candidate thresholds per feature and node (quantiles of the feature in the node).
    bootstrap : bool
        Train each tree on a bootstrap sample (drawn with replacement, N draws).
    ridge : float
        Prior precision of the leaf regression weights (in standardised input and whitened
        output units).
    noise_floor : float
        Added to each leaf's noise covariance, as a fraction of the training covariance.
    n_jobs : int
        Processes used to grow the trees (joblib); 1 grows them in this process. The result
        does not depend on it.
    random_state : int, numpy.random.Generator or None
        Seed of the bootstraps; the same seed gives the same forest.

    Attributes
    ----------
    n_features_in_ : int
        p, the number of input features.
    n_outputs_ : int
        d, the number of outputs.
    min_samples_leaf_ : int
        The leaf size used.
    depth_ : int
        Depth of the deepest tree.
    tree_root_ : numpy.ndarray, shape (T,)
        Index of each tree's root in the node arrays.
    node_feature_, node_threshold_, node_left_, node_right_, node_leaf_ : numpy.ndarray, shape (M,)
        Flat node arrays of all trees. An input goes left when
        ``x[node_feature] <= node_threshold``. Leaves have ``node_leaf >= 0``, threshold
        +inf and both children pointing at themselves, so a walk stays put in a leaf.
    leaf_weights_ : numpy.ndarray, shape (L, p + 1, d)
        W of each leaf (joint space; the last row is the bias).
    leaf_a_inv_ : numpy.ndarray, shape (L, p + 1, p + 1)
        A^-1 of each leaf.
    leaf_precision_factor_ : numpy.ndarray, shape (L, d, d)
        Upper-triangular R with R^T R = Sigma^-1 (the Cholesky factor of Sigma^-1), so the
        Mahalanobis term is |R (y - mean)|^2.
    leaf_log_det_sigma_ : numpy.ndarray, shape (L,)
        log |Sigma| of each leaf.
    leaf_n_samples_ : numpy.ndarray, shape (L,)
        Distinct training samples in each leaf.
    x_mean_, x_scale_ : numpy.ndarray, shape (p,)
        Standardisation of the inputs for phi.

    Examples
    --------
    >>> forest = ProbabilisticForest(random_state=0).fit(codes, joints)   # (N, 6), (N, 7)
    >>> theta, reach = forest.predict(query_codes)                         # (M, 7), (M,)
    """

    def __init__(
        self,
        n_trees=10,
        max_depth=10,
        min_samples_split=20,
        min_samples_leaf=None,
        n_thresholds=16,
        bootstrap=True,
        ridge=1e-3,
        noise_floor=1e-6,
        n_jobs=1,
        random_state=None,
    ):
        self.n_trees = n_trees
        self.max_depth = max_depth
        self.min_samples_split = min_samples_split
        self.min_samples_leaf = min_samples_leaf
        self.n_thresholds = n_thresholds
        self.bootstrap = bootstrap
        self.ridge = ridge
        self.noise_floor = noise_floor
        self.n_jobs = n_jobs
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting
    def fit(self, X, Y) -> "ProbabilisticForest":
        """Grow the forest on inputs ``X`` and outputs ``Y``.

        Parameters
        ----------
        X : array_like, shape (N, p)
            Inputs (grasp codes, p = 6; or codes with r, p = 7).
        Y : array_like, shape (N, d) or (N,)
            Outputs (hand configurations, d = 7).

        Returns
        -------
        self

        Raises
        ------
        InputError
            On malformed data or settings.
        InsufficientDataError
            With fewer than p + 2 samples.
        """
        X, Y = check_training_data(X, Y, min_samples=2)
        n, p = X.shape
        d = Y.shape[1]
        if n < p + 2:
            raise InsufficientDataError(
                f"{n} training samples are too few for {p} input features: at least {p + 2} "
                "are needed for a leaf regression"
            )
        self._check_settings()
        min_leaf = 2 * (p + 1) if self.min_samples_leaf is None else int(self.min_samples_leaf)

        x_mean = X.mean(axis=0)
        x_scale = X.std(axis=0)
        x_scale[x_scale <= 1e-12 * np.maximum(1.0, np.abs(x_mean))] = 1.0
        y_mean = Y.mean(axis=0)
        y_to_white, white_to_y = _whitening(Y - y_mean)
        Y_white = (Y - y_mean) @ y_to_white.T
        X_std = (X - x_mean) / x_scale

        settings = dict(
            max_depth=int(self.max_depth),
            min_split=int(self.min_samples_split),
            min_leaf=min_leaf,
            n_thresholds=int(self.n_thresholds),
            ridge=float(self.ridge),
            noise_floor=float(self.noise_floor),
        )
        seeds = _tree_seeds(self.random_state, int(self.n_trees))
        jobs = [(X, X_std, Y_white, seed, bool(self.bootstrap), settings) for seed in seeds]
        if int(self.n_jobs) == 1 or len(jobs) == 1:
            trees = [_fit_tree(*job) for job in jobs]
        else:
            trees = Parallel(n_jobs=int(self.n_jobs))(delayed(_fit_tree)(*job) for job in jobs)

        self._set_fitted(
            _concatenate_trees(trees),
            x_mean=x_mean,
            x_scale=x_scale,
            y_mean=y_mean,
            y_to_white=y_to_white,
            white_to_y=white_to_y,
            n_outputs=d,
            min_leaf=min_leaf,
        )
        return self

    def _check_settings(self) -> None:
        def positive_int(name, value, smallest):
            integral = isinstance(value, numbers.Integral) and not isinstance(value, bool)
            if not integral or value < smallest:
                raise InputError(f"{name} must be an integer >= {smallest}, got {value!r}")

        positive_int("n_trees", self.n_trees, 1)
        positive_int("max_depth", self.max_depth, 0)
        positive_int("min_samples_split", self.min_samples_split, 2)
        positive_int("n_thresholds", self.n_thresholds, 1)
        positive_int("n_jobs", self.n_jobs, 1)
        if self.min_samples_leaf is not None:
            positive_int("min_samples_leaf", self.min_samples_leaf, 1)
        for name in ("ridge", "noise_floor"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or not np.isfinite(float(value)) or value <= 0:
                raise InputError(f"{name} must be a positive number, got {value!r}")

    def _set_fitted(self, tree_arrays, x_mean, x_scale, y_mean, y_to_white, white_to_y,
                    n_outputs, min_leaf):
        """Map the whitened leaf models to joint space and store the flat arrays."""
        (roots, feature, threshold, left, right, leaf, depth,
         w_white, a_inv, sigma_white, leaf_count) = tree_arrays
        p = x_mean.shape[0]
        weights = w_white @ white_to_y.T  # (L, p+1, d): y = y_mean + white_to_y @ y_white
        weights[:, p, :] += y_mean
        # Sigma = B S B^T with B = white_to_y, so Sigma^-1 = F^T F for F = chol(S)^-1 B^-1.
        # Factorising S (well conditioned) and triangularising F by QR stays accurate even
        # when joint space has nearly constant directions.
        factor = np.linalg.inv(np.linalg.cholesky(sigma_white)) @ y_to_white
        upper = np.linalg.qr(factor, mode="r")
        signs = np.sign(np.diagonal(upper, axis1=1, axis2=2))
        upper = upper * np.where(signs == 0, 1.0, signs)[:, :, None]
        self.leaf_precision_factor_ = upper
        self.leaf_log_det_sigma_ = -2.0 * np.log(np.diagonal(upper, axis1=1, axis2=2)).sum(axis=1)
        self.leaf_weights_ = weights
        self.leaf_a_inv_ = a_inv
        self.leaf_n_samples_ = leaf_count
        self.tree_root_ = roots
        self.node_feature_ = feature
        self.node_threshold_ = threshold
        self.node_left_ = left
        self.node_right_ = right
        self.node_leaf_ = leaf
        self.depth_ = int(depth)
        self.x_mean_ = x_mean
        self.x_scale_ = x_scale
        self.n_outputs_ = int(n_outputs)
        self.min_samples_leaf_ = int(min_leaf)
        self.n_features_in_ = int(p)

    # ------------------------------------------------------------------ prediction
    def apply(self, X) -> np.ndarray:
        """Leaf index reached in every tree.

        Parameters
        ----------
        X : array_like, shape (N, p)

        Returns
        -------
        numpy.ndarray of int, shape (N, T)
            Indices into the ``leaf_*_`` arrays.
        """
        self._check_is_fitted()
        X = check_inputs(X, self.n_features_in_)
        return self._apply(X)

    def _apply(self, X: np.ndarray) -> np.ndarray:
        n, p = X.shape
        node = np.broadcast_to(self.tree_root_, (n, self.tree_root_.shape[0]))
        row_offset = (np.arange(n) * p)[:, None]
        flat = X.ravel()
        for _ in range(self.depth_):
            value = flat[row_offset + self.node_feature_[node]]
            node = np.where(value <= self.node_threshold_[node], self.node_left_[node],
                            self.node_right_[node])
        return self.node_leaf_[node]

    def predict_components(self, X) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The per-tree predictive Gaussians N(mean_t, Sigma_t * scale_t) of Eq. 8.

        Parameters
        ----------
        X : array_like, shape (N, p)

        Returns
        -------
        means : numpy.ndarray, shape (N, T, d)
        scales : numpy.ndarray, shape (N, T)
            1 + phi^T A^-1 phi (>= 1; grows away from the leaf's training inputs).
        leaves : numpy.ndarray of int, shape (N, T)
            The leaf of each tree (its Sigma is ``leaf_precision_factor_`` /
            ``leaf_log_det_sigma_``).
        """
        self._check_is_fitted()
        X = check_inputs(X, self.n_features_in_)
        return self._components(X)

    def _components(self, X):
        leaves = self._apply(X)
        phi = np.empty((X.shape[0], X.shape[1] + 1))
        np.divide(X - self.x_mean_, self.x_scale_, out=phi[:, :-1])
        phi[:, -1] = 1.0
        # Batched matmul is about twice as fast as einsum for these small stacks.
        row = phi[:, None, None, :]  # (N, 1, 1, k)
        means = (row @ self.leaf_weights_[leaves])[:, :, 0, :]
        scales = 1.0 + (row @ self.leaf_a_inv_[leaves] @ row.swapaxes(2, 3))[:, :, 0, 0]
        return means, scales, leaves

    def _log_density_given(self, Y, means, scales, leaves):
        """log (1/T) sum_t N(Y; mean_t, Sigma_t scale_t), shape (N,)."""
        d = means.shape[2]
        residual = Y[:, None, :] - means
        whitened = (self.leaf_precision_factor_[leaves] @ residual[..., None])[..., 0]
        mahalanobis = np.einsum("nti,nti->nt", whitened, whitened) / scales
        log_tree = -0.5 * (d * _LOG_2PI + self.leaf_log_det_sigma_[leaves]
                           + d * np.log(scales) + mahalanobis)
        top = log_tree.max(axis=1)
        return top + np.log(np.exp(log_tree - top[:, None]).mean(axis=1))

    def predict(self, X) -> tuple[np.ndarray, np.ndarray]:
        """Expected configuration (Eq. 9) and its log density (Eq. 10, log form).

        Parameters
        ----------
        X : array_like, shape (N, p)
            Inputs (grasp codes; for R* codes with r).

        Returns
        -------
        theta : numpy.ndarray, shape (N, d)
            E[Theta | x] = mean over trees of the leaf predictive means.
        reach : numpy.ndarray, shape (N,)
            log p(theta | x) under the forest; larger is more reachable.
        """
        self._check_is_fitted()
        X = check_inputs(X, self.n_features_in_)
        theta = np.empty((X.shape[0], self.n_outputs_))
        reach = np.empty(X.shape[0])
        for start in range(0, X.shape[0], PREDICT_CHUNK):
            part = slice(start, start + PREDICT_CHUNK)
            means, scales, leaves = self._components(X[part])
            theta[part] = means.mean(axis=1)
            reach[part] = self._log_density_given(theta[part], means, scales, leaves)
        return theta, reach

    def log_density(self, X, Y) -> np.ndarray:
        """log p(Y | X) under the forest (Eq. 8).

        Parameters
        ----------
        X : array_like, shape (N, p)
        Y : array_like, shape (N, d)

        Returns
        -------
        numpy.ndarray, shape (N,)
        """
        self._check_is_fitted()
        X = check_inputs(X, self.n_features_in_)
        Y = check_inputs(Y, self.n_outputs_, name="Y")
        if Y.shape[0] != X.shape[0]:
            raise InputError(f"X has {X.shape[0]} rows but Y has {Y.shape[0]}; pass one Y per X")
        out = np.empty(X.shape[0])
        for start in range(0, X.shape[0], PREDICT_CHUNK):
            part = slice(start, start + PREDICT_CHUNK)
            out[part] = self._log_density_given(Y[part], *self._components(X[part]))
        return out

    # ------------------------------------------------------------------ storage
    _SETTINGS = ("n_trees", "max_depth", "min_samples_split", "n_thresholds", "bootstrap",
                 "ridge", "noise_floor")
    _FITTED = ("tree_root_", "node_feature_", "node_threshold_", "node_left_", "node_right_",
               "node_leaf_", "leaf_weights_", "leaf_a_inv_", "leaf_precision_factor_",
               "leaf_log_det_sigma_", "leaf_n_samples_", "x_mean_", "x_scale_")

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The fitted forest as a flat dict of arrays (for HDF5; no pickle).

        Returns
        -------
        dict[str, numpy.ndarray]
            The ``_FITTED`` arrays under their names without the trailing underscore, the
            settings as 0-d arrays, ``depth``, ``n_outputs``, ``min_samples_leaf``,
            ``random_state`` (-1 for None) and ``format_version``.
        """
        self._check_is_fitted()
        arrays = {name.rstrip("_"): np.array(getattr(self, name)) for name in self._FITTED}
        for name in self._SETTINGS:
            arrays[name] = np.array(getattr(self, name))
        arrays["bootstrap"] = np.array(bool(self.bootstrap))
        arrays["min_samples_leaf"] = np.array(self.min_samples_leaf_)
        seed = self.random_state
        arrays["random_state"] = np.array(int(seed) if isinstance(seed, numbers.Integral) else -1)
        arrays["depth"] = np.array(self.depth_)
        arrays["n_outputs"] = np.array(self.n_outputs_)
        arrays["format_version"] = np.array(self.FORMAT_VERSION)
        return arrays

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "ProbabilisticForest":
        """Rebuild a fitted forest from :meth:`to_arrays` output.

        Raises
        ------
        StoreError
            If arrays are missing or of another format version.
        """
        keys = [name.rstrip("_") for name in cls._FITTED] + list(cls._SETTINGS) + [
            "min_samples_leaf", "random_state", "depth", "n_outputs", "format_version"]
        require_arrays(arrays, keys, "regression forest", cls.FORMAT_VERSION)

        def scalar(name, kind):
            return kind(np.asarray(arrays[name]))

        seed = scalar("random_state", int)
        forest = cls(
            n_trees=scalar("n_trees", int),
            max_depth=scalar("max_depth", int),
            min_samples_split=scalar("min_samples_split", int),
            min_samples_leaf=scalar("min_samples_leaf", int),
            n_thresholds=scalar("n_thresholds", int),
            bootstrap=scalar("bootstrap", bool),
            ridge=scalar("ridge", float),
            noise_floor=scalar("noise_floor", float),
            random_state=None if seed < 0 else seed,
        )
        dtypes = {"tree_root_": np.intp, "node_feature_": np.intp, "node_left_": np.intp,
                  "node_right_": np.intp, "node_leaf_": np.intp, "leaf_n_samples_": np.int64}
        for name in cls._FITTED:
            value = np.asarray(arrays[name.rstrip("_")], dtype=dtypes.get(name, np.float64))
            setattr(forest, name, np.ascontiguousarray(value))
        forest.depth_ = scalar("depth", int)
        forest.n_outputs_ = scalar("n_outputs", int)
        forest.min_samples_leaf_ = scalar("min_samples_leaf", int)
        forest.n_features_in_ = int(forest.x_mean_.shape[0])
        return forest


# ---------------------------------------------------------------------- helpers
def _whitening(Y_centred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def _tree_seeds(random_state, n_trees: int) -> list[np.random.SeedSequence]:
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


def _fit_tree(X, X_std, Y_white, seed, bootstrap, settings):
    """Grow one tree and fit its leaves (a module-level function so joblib can ship it).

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
        counts = np.bincount(rng.integers(0, n, size=n), minlength=n)
        drawn = np.flatnonzero(counts)
        weight = counts[drawn].astype(np.float64)
    else:
        drawn = np.arange(n)
        weight = np.ones(n)
    X, X_std, Y_white = X[drawn], X_std[drawn], Y_white[drawn]
    nodes, sample_leaf = _grow(X, Y_white, weight, settings)
    leaves = _fit_leaves(X_std, Y_white, weight, sample_leaf, int(nodes[4].max()) + 1, settings)
    return nodes + leaves


def _grow(X, Yw, weight, settings):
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
            gain, feat, thr = _best_splits(X_by_feature, stats, node_of, cand, count[cand],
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


def _best_splits(X_by_feature, stats, node_of, cand, cand_count, order_by_feature, has_ties,
                 n_thr, min_leaf, d):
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


def _log_det(summed, d):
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


def _packed_index(d):
    """(d, d) positions of each matrix entry in the packed upper triangle of ``np.triu_indices``."""
    packed = np.empty((d, d), dtype=np.intp)
    upper_i, upper_j = np.triu_indices(d)
    packed[upper_i, upper_j] = np.arange(upper_i.size)
    packed[upper_j, upper_i] = np.arange(upper_i.size)
    return packed


def _fit_leaves(X_std, Yw, weight, sample_leaf, n_leaves, settings):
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


def _concatenate_trees(trees):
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
