"""One dreaming step: evolve the grasping manifold towards the experiences (paper Alg. 1).

Fit the GMM to M_M (Alg. 2), give each experience N_r new samples by Eq. 6,
draw them from N(Theta_E, sigma I) inside the joint limits and C_free, and
resample N_i of S_n united with M_M uniformly without replacement.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.special import ndtr, ndtri

from gmctl.errors import InputError, InsufficientDataError
from gmctl.hand.model import LOWER, UPPER
from gmctl.manifold.gmm import DEFAULT_M_MAX, DEFAULT_MAX_FIT_SAMPLES, BicChoice, BicSettings, Mixture, fit_gmm_bic
from gmctl.manifold.novelty import neighbourhood_integral, new_sample_counts

log = logging.getLogger(__name__)

#: Experiences may lie this far outside the joint limits (rad, rounding); further is refused.
LIMIT_SLACK = 1e-6
#: Rounds of redrawing rejected Gaussian samples before giving up on the rest.
MAX_SAMPLING_ROUNDS = 30
#: Lowest acceptance rate assumed when oversampling a round (bounds one round's size).
MIN_ACCEPTANCE = 1.0 / 32.0


@dataclass(frozen=True)
class EvolutionParams:
    """Constants of Alg. 1.

    The paper gives no numbers for beta, rho, sigma. The defaults ("balanced")
    were chosen with real ``gmctl evolve`` runs (real planning and execution;
    written up in ``docs/manifold-defaults.md``). I(Theta_E) is a density (rad^-7), so:

    - 1/(rho m) is the density at which an experience counts as familiar
      (rho = 0.1, m = 8: 1.25 rad^-7, ~800x the bootstrap density of C_free).
      The real protocol's grasps are spread: rho = 0.01 (12.5) left every
      experience novel for 87 generations, rho = 0.05 (2.5) let |S_n| fall to
      0.65 of its start and no further in 100 generations; with rho = 0.1 it
      fell below half after 65 generations;
    - a wholly novel experience gets beta |M_M| / (|M_E| rho m) samples: the
      generation replaces a share beta / (rho m) of the manifold (0.375 % for
      balanced), and the number of generations to stability goes as 1 / beta.

    The presets share rho and sigma (the same target manifold) and differ in beta.

    Attributes
    ----------
    beta : float
        Evolution speed (rad^7). "aggressive" is larger, "conservative" smaller.
    rho : float
        Relaxation (rad^7), rho >= beta.
    sigma : float
        Variance (rad^2) on the diagonal of the neighbourhood Gaussian N(Theta_E, sigma I).
    n_samples : int
        N_i, the manifold size after resampling.
    m_max : int
        Largest number of GMM components tried by BIC.
    max_fit_samples : int or None
        EM runs on a seeded subsample of this many manifold samples (None: all).
    """

    beta: float = 0.0022
    rho: float = 0.1
    sigma: float = 0.01
    n_samples: int = 100_000
    m_max: int = DEFAULT_M_MAX
    max_fit_samples: int | None = DEFAULT_MAX_FIT_SAMPLES

    def validate(self) -> "EvolutionParams":
        """Check the constants; return self. Raises InputError naming the bad one."""
        for name in ("beta", "rho", "sigma"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise InputError(f"{name} must be a positive number; got {value!r}")
        if self.rho < self.beta:
            raise InputError(
                f"rho ({self.rho:g}) must be at least beta ({self.beta:g}) (paper Sec. III-B); "
                "raise rho or lower beta"
            )
        for name in ("n_samples", "m_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise InputError(f"{name} must be a positive whole number; got {value!r}")
        if self.max_fit_samples is not None and (int(self.max_fit_samples) != self.max_fit_samples or self.max_fit_samples < 2):
            raise InputError(f"max_fit_samples must be a whole number >= 2 or None; got {self.max_fit_samples!r}")
        return self

    def with_(self, **changes) -> "EvolutionParams":
        """A copy with some fields changed, validated."""
        return replace(self, **changes).validate()

    def to_dict(self) -> dict:
        """The constants as a JSON-ready dict (recorded with each generation)."""
        return asdict(self)


#: The paper's presets (Sec. IV-A): balanced, aggressive (larger beta), conservative (smaller beta).
PRESETS: dict[str, EvolutionParams] = {
    "balanced": EvolutionParams(),
    # Fig. 4b: the balanced constants; only the dream schedule differs (gmctl.manifold.schedule)
    "balanced-random": EvolutionParams(),
    "aggressive": EvolutionParams(beta=0.0036),
    "conservative": EvolutionParams(beta=0.0018),
}


@dataclass
class EvolutionResult:
    """What one dreaming step produced.

    Attributes
    ----------
    samples : ndarray, shape (N_i, d)
        The new manifold M_M (fewer rows only if |S_n| + |M_M| < N_i).
    new_samples : int
        |S_n|, the number of new samples drawn (after any sampling shortfall).
    n_r : ndarray of int, shape (n,)
        N_r requested per experience (Eq. 6).
    integral : ndarray, shape (n,)
        I(Theta_E) per experience (rad^-d).
    mixture : Mixture
        The GMM fitted to the old manifold.
    bic : ndarray, shape (m_max,)
        BIC per m tried (NaN: not tried).
    components : int
        m, the number of components of ``mixture``.
    shortfall : int
        Requested new samples that could not be drawn inside C_free (0 normally).
    timings_s : dict
        Seconds spent in ``gmm`` (Alg. 2 and Eq. 6), ``sampling`` (S_n) and ``resample``.
    bic_choice : BicChoice
        How m was chosen (best m, kept m, the parent's m, warm-started m).
    """

    samples: np.ndarray
    new_samples: int
    n_r: np.ndarray
    integral: np.ndarray
    mixture: Mixture
    bic: np.ndarray
    components: int
    shortfall: int = 0
    timings_s: dict = field(default_factory=dict)
    bic_choice: BicChoice | None = None


def _default_limits(lower: npt.ArrayLike | None, upper: npt.ArrayLike | None, d: int) -> tuple[np.ndarray, np.ndarray]:
    if lower is None or upper is None:
        lower = LOWER if lower is None else lower
        upper = UPPER if upper is None else upper
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if lower.shape != (d,) or upper.shape != (d,) or np.any(lower >= upper):
        raise InputError(f"joint limits must be two ({d},) arrays with lower < upper")
    return lower, upper


def _truncated_gaussian(centers: np.ndarray, std: float, lower: np.ndarray, upper: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Draw one point per row of N(center, std^2 I) truncated to the box [lower, upper].

    The isotropic Gaussian factorises, so rejecting points outside the box is the
    same as drawing each coordinate from its 1-D truncated normal (inverse CDF).

    Parameters
    ----------
    centers : ndarray, shape (k, d)
    std : float
    lower, upper : ndarray, shape (d,)

    Returns
    -------
    ndarray, shape (k, d)
    """
    lo_cdf = ndtr((lower[None, :] - centers) / std)
    hi_cdf = ndtr((upper[None, :] - centers) / std)
    u = lo_cdf + rng.random(centers.shape) * (hi_cdf - lo_cdf)
    return np.clip(centers + std * ndtri(u), lower, upper)


def _sample_gaussian_free_many(centers: np.ndarray, counts: npt.ArrayLike, sigma: float, rng: np.random.Generator, checker: Any, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Draw counts[i] points from N(centers[i], sigma I) inside the limits and C_free.

    Rejected points are redrawn in vectorised rounds (oversampled by each centre's
    observed acceptance rate), for at most MAX_SAMPLING_ROUNDS rounds.

    Returns
    -------
    points : ndarray, shape (K, d)
        Grouped by centre, in centre order; K <= counts.sum().
    owners : ndarray of int, shape (K,)
        Index of the centre each point was drawn around.
    """
    centers = np.asarray(centers, dtype=float)
    need = np.asarray(counts, dtype=np.int64).copy()
    std = math.sqrt(sigma)
    acceptance = np.ones(len(centers))
    got_points, got_owners = [], []
    for _ in range(MAX_SAMPLING_ROUNDS):
        active = np.flatnonzero(need > 0)
        if active.size == 0:
            break
        draws = np.ceil(need[active] / np.maximum(acceptance[active], MIN_ACCEPTANCE)).astype(np.int64)
        owners = np.repeat(active, draws)
        points = _truncated_gaussian(centers[owners], std, lower, upper, rng)
        ok = np.ones(len(points), dtype=bool) if checker is None else ~np.asarray(checker.in_collision(points), dtype=bool)
        accepted = np.bincount(owners[ok], minlength=len(centers))
        acceptance[active] = accepted[active] / draws
        points, owners = points[ok], owners[ok]
        # Owners are grouped (np.repeat), so a point's rank in its group is its offset from the group start.
        rank = np.arange(len(owners)) - np.searchsorted(owners, owners, side="left")
        keep = rank < need[owners]
        got_points.append(points[keep])
        got_owners.append(owners[keep])
        need -= np.minimum(accepted, need)
    if not got_points:
        return np.empty((0, centers.shape[1])), np.empty(0, dtype=np.int64)
    points = np.concatenate(got_points)
    owners = np.concatenate(got_owners)
    order = np.argsort(owners, kind="stable")
    return points[order], owners[order]


def sample_gaussian_free(center: npt.ArrayLike, sigma: float, n: int, rng: np.random.Generator, checker: Any, lower: npt.ArrayLike | None = None, upper: npt.ArrayLike | None = None) -> np.ndarray:
    """SAMPLEGAUSSIAN of Alg. 1: n points of N(center, sigma I) inside the limits and C_free.

    Points outside the joint limits or in self-collision are redrawn (vectorised, in
    rounds). After a bounded number of rounds the rest is given up: fewer rows are
    returned and a warning is logged.

    Parameters
    ----------
    center : array_like, shape (d,)
    sigma : float
        Variance (rad^2) on the diagonal.
    n : int
    rng : numpy.random.Generator
    checker : object with ``in_collision(joints (k, d)) -> bool (k,)``, or None (limits only)
    lower, upper : array_like, shape (d,), optional
        Joint limits; default ``gmctl.hand.model.LOWER`` / ``UPPER``.

    Returns
    -------
    ndarray, shape (n', d), n' <= n
    """
    center = np.asarray(center, dtype=float)
    if center.ndim != 1:
        raise InputError(f"center must have shape (d,); got {center.shape}")
    sigma = float(sigma)
    if not math.isfinite(sigma) or sigma <= 0:
        raise InputError(f"sigma must be a positive number; got {sigma}")
    lower, upper = _default_limits(lower, upper, center.shape[0])
    points, _ = _sample_gaussian_free_many(
        np.clip(center, lower, upper)[None, :], [int(n)], sigma, rng, checker, lower, upper
    )
    if len(points) < n:
        log.warning("drew only %d of %d collision-free samples around an experience", len(points), n)
    return points


#: Third word of EM's seed sequence, apart from the generation's main stream.
EM_STREAM = 104729


def em_seed(seed: int, generation: int) -> int:
    """EM's seed for ``generation`` under the user's ``seed``: from SeedSequence([seed, generation]).

    A stream of its own, so EM's initialisations do not shift when other draws of the
    generation change, and every generation gets a different one.
    """
    return int(np.random.SeedSequence([int(seed), int(generation), EM_STREAM]).generate_state(1)[0])


def evolve(samples: npt.ArrayLike, experiences: Any, params: EvolutionParams, rng: np.random.Generator, checker: Any, lower: npt.ArrayLike | None = None, upper: npt.ArrayLike | None = None, *,
           warm_start: Mixture | None = None, gmm_seed: int | None = None,
           bic_settings: BicSettings | None = None, full_scan: bool = True) -> EvolutionResult:
    """One dreaming step of Alg. 1 (lines 6-12).

    Parameters
    ----------
    samples : array_like, shape (N, d)
        The current manifold M_M.
    experiences : array_like, shape (n, d)
        The pending experiences M_E (post-optimised joint vectors of stable grasps).
    params : EvolutionParams
    rng : numpy.random.Generator
        The only source of randomness: the same state gives the same new manifold.
    checker : object with ``in_collision(joints (k, d)) -> bool (k,)``, or None (limits only)
    lower, upper : array_like, shape (d,), optional
        Joint limits; default ``gmctl.hand.model.LOWER`` / ``UPPER``.
    warm_start : Mixture, optional
        The parent generation's GMM: EM starts from it and BIC keeps its m unless another m
        is clearly better (``gmctl.manifold.gmm``).
    gmm_seed : int, optional
        EM's seed (:func:`em_seed`); default: drawn from ``rng``.
    bic_settings : BicSettings, optional
    full_scan : bool
        BIC over every m (default); False with a warm start: only the parent's m - 1 .. m + 1,
        warm-started (``gmctl.manifold.gmm``; the dream decides by ``BicSettings.full_scan``).

    Returns
    -------
    EvolutionResult

    Raises
    ------
    InsufficientDataError
        No experiences.
    InputError
        Bad parameters, shapes, non-finite values, or experiences outside the joint limits.
    """
    params.validate()
    samples = np.asarray(samples, dtype=float)
    experiences = np.asarray(experiences, dtype=float)
    if samples.ndim != 2:
        raise InputError(f"manifold samples must have shape (N, d); got {samples.shape}")
    d = samples.shape[1]
    if experiences.size == 0:
        raise InsufficientDataError("no pending experiences to evolve the manifold from; execute grasps first")
    if experiences.ndim != 2 or experiences.shape[1] != d:
        raise InputError(f"experiences must have shape (n, {d}); got {experiences.shape}")
    if not np.all(np.isfinite(experiences)):
        raise InputError("experiences contain NaN or infinite joint values")
    lower, upper = _default_limits(lower, upper, d)
    outside = np.flatnonzero(np.any((experiences < lower - LIMIT_SLACK) | (experiences > upper + LIMIT_SLACK), axis=1))
    if outside.size:
        raise InputError(
            f"experience {int(outside[0])} lies outside the joint limits ({outside.size} in all); "
            "record only joint vectors within the hand's limits"
        )
    experiences = np.clip(experiences, lower, upper)

    timings = {}
    start = time.perf_counter()
    if gmm_seed is None:
        gmm_seed = int(rng.integers(0, 2**32))
    mixture, bic, choice = fit_gmm_bic(
        samples, m_max=params.m_max, seed=int(gmm_seed), max_fit_samples=params.max_fit_samples,
        warm_start=warm_start, settings=bic_settings, return_choice=True, full_scan=full_scan,
    )
    integral = neighbourhood_integral(experiences, mixture, params.sigma)
    n_r = new_sample_counts(integral, len(samples), len(experiences), params.beta, params.rho, mixture.n_components)
    timings["gmm"] = time.perf_counter() - start

    start = time.perf_counter()
    new_points, _ = _sample_gaussian_free_many(experiences, n_r, params.sigma, rng, checker, lower, upper)
    shortfall = int(n_r.sum()) - len(new_points)
    if shortfall:
        log.warning("drew %d of %d new samples; %d could not be found in C_free", len(new_points), int(n_r.sum()), shortfall)
    timings["sampling"] = time.perf_counter() - start

    start = time.perf_counter()
    union = np.concatenate([samples, new_points]) if len(new_points) else samples
    if len(union) > params.n_samples:
        # SAMPLEUNIFORM without replacement; sorted so surviving old samples keep their order.
        pick = np.sort(rng.choice(len(union), params.n_samples, replace=False))
        union = union[pick]
    timings["resample"] = time.perf_counter() - start
    return EvolutionResult(
        samples=union.copy(),
        new_samples=len(new_points),
        n_r=n_r,
        integral=integral,
        mixture=mixture,
        bic=bic,
        components=mixture.n_components,
        shortfall=shortfall,
        timings_s=timings,
        bic_choice=choice,
    )
