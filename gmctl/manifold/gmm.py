"""The GMM p(Theta | Omega) of the grasping manifold, chosen by BIC (paper Alg. 2).

``fit_gmm_bic`` runs EM with full covariances for m = 1 .. m_max and keeps the
mixture of lowest BIC. Two speed measures, both recorded here so the store and
the README can state them:

- EM runs on a seeded subsample of at most ``max_fit_samples`` points
  (default 20 000 of the paper's N_i = 10^5). With 36 free parameters per 7-D
  component, 2*10^4 points give about 70 points per parameter at m = 8; the
  benchmark and the tests show the chosen m equals the one on the full set for
  a known mixture. BIC values are those of the subsample.
- Optionally (``patience=k``) the m loop stops once BIC has risen for k
  consecutive m, a deviation from Alg. 2. It is off by default: on manifold
  samples (C_free is far from Gaussian) BIC keeps falling up to m_max but is
  noisy from EM's local optima, so an early stop ends at a random m (m = 4 of
  8 seen at N_i = 10^5), and m enters Eq. 6 through 1/(rho m). Untried m have
  BIC = NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gmctl.errors import InputError, InsufficientDataError

#: Largest number of components tried (Alg. 2 leaves it open; see docs/manifold-defaults.md).
DEFAULT_M_MAX = 8
#: EM runs on at most this many (seeded, uniformly drawn) samples.
DEFAULT_MAX_FIT_SAMPLES = 20_000
#: Stop the m loop after BIC has risen this many consecutive times (None: try all m, as Alg. 2).
DEFAULT_PATIENCE = None
#: Added to the covariance diagonals by EM (rad^2); keeps them positive definite.
REG_COVAR = 1e-6
#: EM stops when the mean log-likelihood gain per iteration falls below this ...
EM_TOL = 1e-3
#: ... or after this many iterations.
EM_MAX_ITER = 100

_LOG_2PI = np.log(2.0 * np.pi)


@dataclass
class Mixture:
    """A Gaussian mixture with full covariances.

    Attributes
    ----------
    weights : ndarray, shape (m,)
        Mixing weights, non-negative, summing to 1.
    means : ndarray, shape (m, d)
    covariances : ndarray, shape (m, d, d)
        Symmetric positive definite.
    """

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def __post_init__(self):
        self.weights = np.asarray(self.weights, dtype=float)
        self.means = np.asarray(self.means, dtype=float)
        self.covariances = np.asarray(self.covariances, dtype=float)
        m = self.weights.shape[0] if self.weights.ndim == 1 else -1
        if (
            m < 1
            or self.means.ndim != 2
            or self.means.shape[0] != m
            or self.covariances.shape != (m, self.means.shape[1], self.means.shape[1])
        ):
            raise InputError(
                f"mixture arrays have inconsistent shapes: weights {self.weights.shape}, "
                f"means {self.means.shape}, covariances {self.covariances.shape}; "
                "expected (m,), (m, d), (m, d, d)"
            )
        if np.any(self.weights < 0) or not np.isclose(self.weights.sum(), 1.0, atol=1e-6):
            raise InputError("mixture weights must be non-negative and sum to 1; refit the mixture")

    @property
    def n_components(self) -> int:
        """Number of components m."""
        return int(self.weights.shape[0])

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self.means.shape[1])

    def _cholesky(self, covariances: np.ndarray) -> np.ndarray:
        try:
            return np.linalg.cholesky(covariances)
        except np.linalg.LinAlgError:
            raise InputError(
                "mixture covariance is not positive definite; refit the mixture"
            ) from None

    def component_log_pdf(self, X) -> np.ndarray:
        """log(w_k N(x; mu_k, Sigma_k)) for every point and component.

        Parameters
        ----------
        X : array_like, shape (n, d)

        Returns
        -------
        ndarray, shape (n, m)
        """
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise InputError(f"points must have shape (n, {self.dim}); got {X.shape}")
        chol = self._cholesky(self.covariances)  # (m, d, d), lower
        log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)  # (m,)
        out = np.empty((X.shape[0], self.n_components))
        for k in range(self.n_components):  # m is small; each step is vectorised over n
            # Solve L z = (x - mu)^T for all points at once: Mahalanobis = |z|^2.
            diff = X - self.means[k]
            z = np.linalg.solve(chol[k], diff.T)  # (d, n)
            maha = np.einsum("ij,ij->j", z, z)
            out[:, k] = -0.5 * (self.dim * _LOG_2PI + log_det[k] + maha)
        with np.errstate(divide="ignore"):
            out += np.log(self.weights)[None, :]
        return out

    def log_pdf(self, X) -> np.ndarray:
        """Log density log p(x | Omega) of each point.

        Parameters
        ----------
        X : array_like, shape (n, d)

        Returns
        -------
        ndarray, shape (n,)
        """
        per_component = self.component_log_pdf(X)
        top = per_component.max(axis=1)
        top_safe = np.where(np.isfinite(top), top, 0.0)
        return top_safe + np.log(np.exp(per_component - top_safe[:, None]).sum(axis=1))

    def convolved(self, variance: float) -> "Mixture":
        """The mixture convolved with N(0, variance I): covariances Sigma_k + variance I."""
        return Mixture(
            self.weights.copy(),
            self.means.copy(),
            self.covariances + float(variance) * np.eye(self.dim)[None, :, :],
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays for storage: ``weights`` (m,), ``means`` (m,d), ``covariances`` (m,d,d)."""
        return {
            "weights": self.weights.copy(),
            "means": self.means.copy(),
            "covariances": self.covariances.copy(),
        }

    @classmethod
    def from_arrays(cls, arrays) -> "Mixture":
        """Rebuild from the arrays of :meth:`to_arrays` (checks shapes and weights)."""
        missing = {"weights", "means", "covariances"} - set(arrays)
        if missing:
            raise InputError(f"mixture arrays lack {sorted(missing)}; expected weights, means, covariances")
        return cls(
            np.array(arrays["weights"], dtype=float),
            np.array(arrays["means"], dtype=float),
            np.array(arrays["covariances"], dtype=float),
        )


def _component_seed(seed: int, m: int) -> int:
    """A deterministic random_state for the EM run with m components."""
    return int(np.random.SeedSequence([int(seed), 1, int(m)]).generate_state(1)[0])


def fit_gmm_bic(
    samples,
    m_max: int = DEFAULT_M_MAX,
    seed: int = 0,
    max_fit_samples: int | None = DEFAULT_MAX_FIT_SAMPLES,
    patience: int | None = DEFAULT_PATIENCE,
) -> tuple[Mixture, np.ndarray]:
    """Fit the manifold's GMM by EM for m = 1 .. m_max, keeping the lowest BIC (Alg. 2).

    Parameters
    ----------
    samples : array_like, shape (N, d)
        Manifold samples M_M.
    m_max : int
        Largest number of components tried.
    seed : int
        Seeds the subsample and every EM initialisation; same seed, same mixture.
    max_fit_samples : int or None
        EM runs on a uniform subsample of this many points (None: all points).
    patience : int or None
        Stop once BIC has risen for this many consecutive m (default None: try all, as Alg. 2).

    Returns
    -------
    mixture : Mixture
        The lowest-BIC mixture.
    bic : ndarray, shape (m_max,)
        BIC of the fit with m = index + 1 components on the fitted subsample; NaN if
        not tried (early stop, or fewer points than the model has parameters).

    Raises
    ------
    InputError
        Samples not a finite (N, d) array, or m_max < 1.
    InsufficientDataError
        Fewer than 2 samples, or fewer samples than one component's parameters.
    """
    from sklearn.mixture import GaussianMixture
    from threadpoolctl import threadpool_limits

    X = np.asarray(samples, dtype=float)
    if X.ndim != 2 or X.shape[1] < 1:
        raise InputError(f"samples must have shape (N, d); got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise InputError("samples contain NaN or infinite values; clean the manifold samples")
    m_max = int(m_max)
    if m_max < 1:
        raise InputError(f"m_max must be at least 1; got {m_max}")
    n, d = X.shape
    params_per_component = d + d * (d + 1) // 2 + 1
    if n < max(2, params_per_component):
        raise InsufficientDataError(
            f"{n} samples cannot fit a {d}-D Gaussian (needs at least {params_per_component}); "
            "give more manifold samples"
        )
    if max_fit_samples is not None and n > int(max_fit_samples):
        pick = np.random.default_rng(np.random.SeedSequence([int(seed), 0])).choice(
            n, int(max_fit_samples), replace=False
        )
        X = X[np.sort(pick)]
        n = X.shape[0]

    bic = np.full(m_max, np.nan)
    best, best_bic, rises, previous = None, np.inf, 0, np.inf
    for m in range(1, m_max + 1):
        if m * params_per_component - 1 > n:  # more parameters than points: BIC meaningless
            break
        gm = GaussianMixture(
            n_components=m,
            covariance_type="full",
            reg_covar=REG_COVAR,
            tol=EM_TOL,
            max_iter=EM_MAX_ITER,
            init_params="k-means++",
            random_state=_component_seed(seed, m),
        )
        # EM's arrays are small (n x d, d = 7): BLAS threads only contend on a shared machine.
        with threadpool_limits(limits=1):
            gm.fit(X)
            bic[m - 1] = gm.bic(X)
        if bic[m - 1] < best_bic:
            best, best_bic = gm, bic[m - 1]
        rises = rises + 1 if bic[m - 1] > previous else 0
        previous = bic[m - 1]
        if patience is not None and rises >= int(patience):
            break
    mixture = Mixture(best.weights_ / best.weights_.sum(), best.means_, best.covariances_)
    return mixture, bic
