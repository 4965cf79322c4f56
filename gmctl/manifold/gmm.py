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

Stable from generation to generation (issue 7, item 1). EM has local optima,
and a fresh seed with one EM run per m made m jump between generations of the
same manifold (5 to 8 over 8 seeds), and m enters Eq. 6 twice. So:

- ``warm_start``: the parent generation's mixture (stored in its generation
  file) initialises EM at the parent's m; at m - 1 it loses its lightest
  component, at m + 1 its heaviest is split along its main axis. Each of
  these runs competes with ``BicSettings.restarts`` seeded k-means++ starts of
  the same m; the highest likelihood wins.
- Hysteresis: m leaves the parent's m only when the best BIC beats the
  parent's m by more than ``BicSettings.switch_margin`` per fitted point
  (default 0.01 nats, i.e. 200 BIC units at 2*10^4 points; see
  docs/manifold-defaults.md). Smaller BIC differences are within what EM's
  restarts and the subsample scatter.
- The caller fixes EM's random stream per generation (``em_seed`` in
  ``gmctl.manifold.evolve``, from SeedSequence([seed, generation])).

Fast from generation to generation (issue 7, item 1; issue 9). A full scan
(m = 1 .. m_max, each m from ``restarts`` k-means++ starts and, next to the
parent's m, the warm start) costs about 4 s per restart on 2*10^4 points (8 s with the
default 2 restarts), most of it cold EM at large m (57 iterations at m = 8). Between full scans
(``BicSettings.full_scan_every`` generations) only the parent's m - 1, m and
m + 1 are fitted from their warm starts, and the parent's m also from
``BicSettings.local_restarts`` k-means++ starts (the higher likelihood wins).
That k-means++ run is needed: warm EM alone stops after 2-5 iterations near the
parent's components (EM's tolerance is met before the components move), so the
mixture ignores where the new samples gather. Measured on a real evolution
(N_i = 2*10^4, 9 generations of about 240 new samples each): warm EM alone
scored -7.235 nats per point and put a median density of 0.013 rad^-7 at the
experiences; one k-means++ run -7.140 and 0.38 (the threshold 1/(rho m) was
1.25). The periodic full scan is what lets m move further.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from threadpoolctl import threadpool_limits

from gmctl.errors import InputError, InsufficientDataError
from gmctl.lazy import LazyModule

if TYPE_CHECKING:  # annotations only
    from sklearn.mixture import GaussianMixture

#: scikit-learn's GMM, imported when dreaming first fits one (planning on a store needs none)
_mixture = LazyModule("sklearn.mixture")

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

#: Seeded k-means++ starts of EM per m in a full scan (besides the warm start).
DEFAULT_RESTARTS = 2
#: A full BIC scan over m = 1 .. m_max every this many generations; between them m - 1 .. m + 1.
DEFAULT_FULL_SCAN_EVERY = 10
#: Between full scans, k-means++ starts at the parent's m beside its warm start.
DEFAULT_LOCAL_RESTARTS = 1
#: m leaves the parent's m only if BIC improves by more than this per fitted point (nats).
DEFAULT_SWITCH_MARGIN = 0.01

_LOG_2PI = np.log(2.0 * np.pi)


@dataclass(frozen=True)
class BicSettings:
    """How BIC picks m when a parent mixture is known.

    Attributes
    ----------
    restarts : int
        Seeded k-means++ initialisations of EM for every m (>= 1).
    switch_margin : float
        BIC per fitted point (nats, >= 0) by which another m must beat the parent's m.
    full_scan_every : int
        Generations between full scans (>= 1; 1: every generation scans m = 1 .. m_max).
    local_restarts : int
        Between full scans: k-means++ starts at the parent's m beside its warm start (>= 0).
    """

    restarts: int = DEFAULT_RESTARTS
    switch_margin: float = DEFAULT_SWITCH_MARGIN
    full_scan_every: int = DEFAULT_FULL_SCAN_EVERY
    local_restarts: int = DEFAULT_LOCAL_RESTARTS

    def full_scan(self, generation: int, has_parent: bool) -> bool:
        """Whether the dream making ``generation`` scans every m (no parent mixture: always)."""
        return (not has_parent) or int(generation) % int(self.full_scan_every) == 0

    def validate(self) -> "BicSettings":
        """Check the settings; return self. Raises InputError naming the bad one."""
        if isinstance(self.restarts, bool) or int(self.restarts) != self.restarts or self.restarts < 1:
            raise InputError(f"restarts must be a whole number >= 1; got {self.restarts!r}")
        if not np.isfinite(self.switch_margin) or self.switch_margin < 0:
            raise InputError(f"switch_margin must be a number >= 0; got {self.switch_margin!r}")
        every = self.full_scan_every
        if isinstance(every, bool) or int(every) != every or every < 1:
            raise InputError(f"full_scan_every must be a whole number >= 1; got {every!r}")
        local = self.local_restarts
        if isinstance(local, bool) or int(local) != local or local < 0:
            raise InputError(f"local_restarts must be a whole number >= 0; got {local!r}")
        return self


@dataclass(frozen=True)
class BicChoice:
    """How :func:`fit_gmm_bic` chose m (recorded with the generation).

    Attributes
    ----------
    best_m : int
        The m of lowest BIC.
    chosen_m : int
        The m kept (the parent's m when ``best_m`` did not beat it by the margin).
    parent_m : int or None
        Components of the warm start (None: no warm start).
    warm_started : list of int
        The m whose winning EM run started from the parent's mixture.
    full_scan : bool
        Whether every m = 1 .. m_max was fitted (else only the parent's m - 1 .. m + 1).
    """

    best_m: int
    chosen_m: int
    parent_m: int | None
    warm_started: list
    full_scan: bool = True

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"best_m": self.best_m, "chosen_m": self.chosen_m, "parent_m": self.parent_m,
                "warm_started": list(self.warm_started), "full_scan": bool(self.full_scan)}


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

    def component_log_pdf(self, X: npt.ArrayLike) -> np.ndarray:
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

    def log_pdf(self, X: npt.ArrayLike) -> np.ndarray:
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
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "Mixture":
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
    """A deterministic random_state for the EM runs with m components."""
    return int(np.random.SeedSequence([int(seed), 1, int(m)]).generate_state(1)[0])


def warm_start_for(parent: Mixture, m: int) -> Mixture | None:
    """An initial mixture of m components made from the parent's (None if m is not next to its m).

    m = parent's m: the parent itself; m - 1: without its lightest component; m + 1: its
    heaviest component split in two along its main axis (means +- one standard deviation
    along it, that variance quartered).

    Parameters
    ----------
    parent : Mixture
    m : int

    Returns
    -------
    Mixture or None
    """
    p = parent.n_components
    if m == p:
        return parent
    if m == p - 1 and m >= 1:
        keep = np.sort(np.argsort(parent.weights)[1:])
        weights = parent.weights[keep]
        return Mixture(weights / weights.sum(), parent.means[keep], parent.covariances[keep])
    if m == p + 1:
        k = int(np.argmax(parent.weights))
        values, vectors = np.linalg.eigh(parent.covariances[k])
        step = np.sqrt(max(values[-1], 0.0)) * vectors[:, -1]
        split_cov = parent.covariances[k] - 0.75 * values[-1] * np.outer(vectors[:, -1], vectors[:, -1])
        weights = np.r_[parent.weights, parent.weights[k] / 2]
        weights[k] /= 2
        means = np.concatenate([parent.means, (parent.means[k] - step)[None]])
        means[k] = parent.means[k] + step
        covariances = np.concatenate([parent.covariances, split_cov[None]])
        covariances[k] = split_cov
        return Mixture(weights, means, covariances)
    return None


def _em(X: np.ndarray, m: int, seed: int, restarts: int,
        init: Mixture | None) -> tuple[GaussianMixture, bool, float]:
    """Best of ``restarts`` seeded k-means++ EM runs (and one from ``init``): (model, warm won, its
    mean log-likelihood on X).

    ``restarts`` = 0 runs EM from ``init`` alone (which must then be given).
    """
    common = dict(n_components=m, covariance_type="full", reg_covar=REG_COVAR, tol=EM_TOL, max_iter=EM_MAX_ITER)
    candidates = []
    if restarts > 0 or init is None:
        candidates.append((_mixture.GaussianMixture(init_params="k-means++", n_init=max(int(restarts), 1),
                                                    random_state=_component_seed(seed, m), **common), False))
    if init is not None:
        covariances = init.covariances + REG_COVAR * np.eye(init.dim)[None]
        candidates.append((_mixture.GaussianMixture(weights_init=init.weights, means_init=init.means,
                                                    precisions_init=np.linalg.inv(covariances),
                                                    random_state=_component_seed(seed, m), **common), True))
    best, best_score, warm = None, -np.inf, False
    for gm, is_warm in candidates:
        gm.fit(X)
        score = gm.score(X)
        if score > best_score:
            best, best_score, warm = gm, score, is_warm
    return best, warm, best_score


def bic_from_score(score: float, m: int, n: int, d: int) -> float:
    """``GaussianMixture.bic(X)`` of a full-covariance mixture from its ``score(X)`` (the mean
    log-likelihood), without another pass over X: -2 n score + p log n, p its free parameters."""
    parameters = int(m * d * (d + 1) / 2.0 + d * m + m - 1)
    return -2 * score * n + parameters * math.log(n)


def fit_gmm_bic(
    samples: np.ndarray,
    m_max: int = DEFAULT_M_MAX,
    seed: int = 0,
    max_fit_samples: int | None = DEFAULT_MAX_FIT_SAMPLES,
    patience: int | None = DEFAULT_PATIENCE,
    warm_start: Mixture | None = None,
    settings: BicSettings | None = None,
    return_choice: bool = False,
    full_scan: bool = True,
) -> tuple:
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
    warm_start : Mixture, optional
        The parent generation's mixture: initialises EM near its m, and m leaves its m only
        when BIC improves by ``settings.switch_margin`` per point (see the module notes).
    settings : BicSettings, optional
        Restarts and switching margin (default :class:`BicSettings`).
    return_choice : bool
        Also return the :class:`BicChoice`.
    full_scan : bool
        Fit every m = 1 .. m_max (Alg. 2). False (only with ``warm_start``): fit the
        parent's m - 1, m, m + 1 from their warm starts, m also from
        ``settings.local_restarts`` k-means++ starts (see the module notes).

    Returns
    -------
    mixture : Mixture
        The chosen mixture.
    bic : ndarray, shape (m_max,)
        BIC of the fit with m = index + 1 components on the fitted subsample; NaN if
        not tried (early stop, or fewer points than the model has parameters).
    choice : BicChoice
        Only with ``return_choice``.

    Raises
    ------
    InputError
        Samples not a finite (N, d) array, m_max < 1, bad settings or a warm start of
        another dimension.
    InsufficientDataError
        Fewer than 2 samples, or fewer samples than one component's parameters.
    """
    settings = (settings or BicSettings()).validate()
    X = np.asarray(samples, dtype=float)
    if X.ndim != 2 or X.shape[1] < 1:
        raise InputError(f"samples must have shape (N, d); got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise InputError("samples contain NaN or infinite values; clean the manifold samples")
    m_max = int(m_max)
    if m_max < 1:
        raise InputError(f"m_max must be at least 1; got {m_max}")
    n, d = X.shape
    if warm_start is not None and warm_start.dim != d:
        raise InputError(f"the warm-start mixture is {warm_start.dim}-D but the samples are {d}-D")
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

    full_scan = bool(full_scan) or warm_start is None or warm_start.n_components - 1 > m_max
    if full_scan or warm_start is None:
        tried = range(1, m_max + 1)
    else:
        parent = warm_start.n_components
        tried = range(max(1, parent - 1), min(m_max, parent + 1) + 1)
    bic = np.full(m_max, np.nan)
    fits, warm_won = {}, []
    rises, previous = 0, np.inf
    # EM's arrays are small (n x d, d = 7): BLAS threads only contend on a shared machine. One
    # limit for all m (each threadpool_limits scans the loaded libraries, 3 ms), entered after
    # scikit-learn is imported so that its OpenMP runtime is limited too.
    _mixture.load()
    with threadpool_limits(limits=1):
        for m in tried:
            if m * params_per_component - 1 > n:  # more parameters than points: BIC meaningless
                break
            init = None if warm_start is None else warm_start_for(warm_start, m)
            if full_scan or warm_start is None:
                restarts = settings.restarts
            else:  # the parent's m also from k-means++: warm EM alone stays near the parent's components
                restarts = settings.local_restarts if m == warm_start.n_components else 0
            gm, warm, score = _em(X, m, seed, restarts, init)
            fits[m] = gm
            bic[m - 1] = bic_from_score(score, m, n, d)
            if warm:
                warm_won.append(m)
            rises = rises + 1 if bic[m - 1] > previous else 0
            previous = bic[m - 1]
            if patience is not None and rises >= int(patience):
                break
    best_m = int(np.nanargmin(bic)) + 1
    chosen_m = best_m
    parent_m = None if warm_start is None else warm_start.n_components
    if parent_m in fits and bic[parent_m - 1] - bic[best_m - 1] <= settings.switch_margin * n:
        chosen_m = parent_m  # the improvement is within EM's scatter: keep the parent's m
    chosen = fits[chosen_m]
    mixture = Mixture(chosen.weights_ / chosen.weights_.sum(), chosen.means_, chosen.covariances_)
    if return_choice:
        return mixture, bic, BicChoice(best_m, chosen_m, parent_m, warm_won, full_scan)
    return mixture, bic
