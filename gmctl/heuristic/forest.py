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
from typing import Any, Mapping

import numpy as np
import numpy.typing as npt

from gmctl.errors import InputError, InsufficientDataError
from gmctl.heuristic import forest_kernel
from gmctl.heuristic.base import Heuristic, check_inputs, check_training_data, require_arrays
from gmctl.heuristic.forest_tree import concatenate_trees, fit_tree, tree_seeds, whitening
from gmctl.lazy import LazyModule

#: scikit-learn's dependency, for n_jobs > 1 only: 0.09 s of every planning process's start-up
_joblib = LazyModule("joblib")

#: Queries are evaluated in chunks of this many rows to bound memory.
PREDICT_CHUNK = 4096
#: Batches of fewer rows go to the compiled kernel, larger ones to numpy: at 1000 rows the two take
#: the same time (6.5 and 7.1 ms), at 16 rows 0.08 against 0.23 ms; a process that predicts only
#: large batches (dreaming's R scale over 10^5 samples) then never starts numba's dispatcher (0.6 s).
KERNEL_MAX_ROWS = 256
#: The fitted arrays :func:`gmctl.heuristic.forest_kernel.predict` takes, in its order.
_KERNEL_ARRAYS = ("x_mean_", "x_scale_", "tree_root_", "node_feature_", "node_threshold_", "node_left_",
                  "node_right_", "node_leaf_", "leaf_weights_", "leaf_a_inv_", "leaf_precision_factor_",
                  "leaf_log_det_sigma_")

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
        Train each tree on a bootstrap sample (drawn with replacement, ``max_samples * N`` draws).
    max_samples : float
        Bootstrap draws per tree as a fraction of N, in (0, 1] (1: the classical bootstrap).
        Fewer draws grow each tree on fewer distinct samples: faster, and more diverse trees.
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
        n_trees: int = 10,
        max_depth: int = 10,
        min_samples_split: int = 20,
        min_samples_leaf: int | None = None,
        n_thresholds: int = 16,
        bootstrap: bool = True,
        max_samples: float = 1.0,
        ridge: float = 1e-3,
        noise_floor: float = 1e-6,
        n_jobs: int = 1,
        random_state: Any = None,
    ):
        self.n_trees = n_trees
        self.max_depth = max_depth
        self.min_samples_split = min_samples_split
        self.min_samples_leaf = min_samples_leaf
        self.n_thresholds = n_thresholds
        self.bootstrap = bootstrap
        self.max_samples = max_samples
        self.ridge = ridge
        self.noise_floor = noise_floor
        self.n_jobs = n_jobs
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting
    def fit(self, X: npt.ArrayLike, Y: npt.ArrayLike) -> "ProbabilisticForest":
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
        y_to_white, white_to_y = whitening(Y - y_mean)
        Y_white = (Y - y_mean) @ y_to_white.T
        X_std = (X - x_mean) / x_scale

        settings = dict(
            max_depth=int(self.max_depth),
            min_split=int(self.min_samples_split),
            min_leaf=min_leaf,
            n_thresholds=int(self.n_thresholds),
            max_samples=float(self.max_samples),
            ridge=float(self.ridge),
            noise_floor=float(self.noise_floor),
        )
        seeds = tree_seeds(self.random_state, int(self.n_trees))
        jobs = [(X, X_std, Y_white, seed, bool(self.bootstrap), settings) for seed in seeds]
        if int(self.n_jobs) == 1 or len(jobs) == 1:
            trees = [fit_tree(*job) for job in jobs]
        else:
            trees = _joblib.Parallel(n_jobs=int(self.n_jobs))(_joblib.delayed(fit_tree)(*job) for job in jobs)

        self._set_fitted(
            concatenate_trees(trees),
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
        def positive_int(name: str, value: Any, smallest: int) -> None:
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
        fraction = self.max_samples
        if not isinstance(fraction, numbers.Real) or isinstance(fraction, bool) or not 0 < float(fraction) <= 1:
            raise InputError(f"max_samples must be a fraction in (0, 1], got {fraction!r}")

    def _set_fitted(self, tree_arrays: tuple, x_mean: np.ndarray, x_scale: np.ndarray, y_mean: np.ndarray, y_to_white: np.ndarray, white_to_y: np.ndarray,
                    n_outputs: int, min_leaf: int) -> None:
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
        upper = np.asarray(np.linalg.qr(factor, mode="r"))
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
    def apply(self, X: npt.ArrayLike) -> np.ndarray:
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

    def predict_components(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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

    def _components(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        leaves = self._apply(X)
        phi = np.empty((X.shape[0], X.shape[1] + 1))
        np.divide(X - self.x_mean_, self.x_scale_, out=phi[:, :-1])
        phi[:, -1] = 1.0
        # Batched matmul is about twice as fast as einsum for these small stacks.
        row = phi[:, None, None, :]  # (N, 1, 1, k)
        means = (row @ self.leaf_weights_[leaves])[:, :, 0, :]
        scales = 1.0 + (row @ self.leaf_a_inv_[leaves] @ row.swapaxes(2, 3))[:, :, 0, 0]
        return means, scales, leaves

    def _log_density_given(self, Y: np.ndarray, means: np.ndarray, scales: np.ndarray, leaves: np.ndarray) -> np.ndarray:
        """log (1/T) sum_t N(Y; mean_t, Sigma_t scale_t), shape (N,)."""
        d = means.shape[2]
        residual = Y[:, None, :] - means
        whitened = (self.leaf_precision_factor_[leaves] @ residual[..., None])[..., 0]
        mahalanobis = np.einsum("nti,nti->nt", whitened, whitened) / scales
        log_tree = -0.5 * (d * _LOG_2PI + self.leaf_log_det_sigma_[leaves]
                           + d * np.log(scales) + mahalanobis)
        top = log_tree.max(axis=1)
        return top + np.log(np.exp(log_tree - top[:, None]).mean(axis=1))

    def predict(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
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
        X = np.ascontiguousarray(check_inputs(X, self.n_features_in_), dtype=np.float64)
        if X.shape[0] < KERNEL_MAX_ROWS:
            # compiled (gmctl.heuristic.forest_kernel): the planner asks for tables of tens of rows,
            # where the numpy path spent its time on array-call overhead
            return forest_kernel.predict(X, *(getattr(self, name) for name in _KERNEL_ARRAYS))
        theta = np.empty((X.shape[0], self.n_outputs_))
        reach = np.empty(X.shape[0])
        for start in range(0, X.shape[0], PREDICT_CHUNK):
            part = slice(start, start + PREDICT_CHUNK)
            means, scales, leaves = self._components(X[part])
            theta[part] = means.mean(axis=1)
            reach[part] = self._log_density_given(theta[part], means, scales, leaves)
        return theta, reach

    def log_density(self, X: npt.ArrayLike, Y: npt.ArrayLike) -> np.ndarray:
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
        arrays["max_samples"] = np.array(float(self.max_samples))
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

        def scalar(name: str, kind: type) -> Any:
            return kind(np.asarray(arrays[name]))

        seed = scalar("random_state", int)
        forest = cls(
            n_trees=scalar("n_trees", int),
            max_depth=scalar("max_depth", int),
            min_samples_split=scalar("min_samples_split", int),
            min_samples_leaf=scalar("min_samples_leaf", int),
            n_thresholds=scalar("n_thresholds", int),
            bootstrap=scalar("bootstrap", bool),
            # forests stored before max_samples existed drew N per tree
            max_samples=scalar("max_samples", float) if "max_samples" in arrays else 1.0,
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
