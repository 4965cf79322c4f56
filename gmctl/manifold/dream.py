"""Dreaming (Algorithm 1) against the store: bootstrap and one evolution step.

This is the offline module of the paper's Fig. 3. It takes the writer lock, reads
the newest generation and the pending experience batches, evolves the manifold
(``gmctl.manifold.evolve``), retrains the forest R on it and writes the next
generation as its own file. Killed at any moment, it leaves the previous
generation intact (the new file appears only by an atomic rename), and the next
dream redoes the work: the pending batches are consumed only by the file that
records them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gmctl.hand.collision import SelfCollisionChecker, sample_free
from gmctl.hand.model import LOWER, UPPER
from gmctl.heuristic.scaling import measure_reach_scale
from gmctl.heuristic.training import (
    FOREST_SETTINGS,
    HOLDOUT_SIZE,
    holdout_error,
    split_holdout,
    train_forest,
    train_kdtree,
)
from gmctl.manifold.evolve import EvolutionParams, em_seed, evolve
from gmctl.manifold.gmm import BicSettings, Mixture
from gmctl.manifold.schedule import DreamSchedule, experiences_to_wait_for
from gmctl.store.generations import GenerationData

if TYPE_CHECKING:  # annotations only
    from gmctl.store import Store

#: Third word of the baseline's seed sequence, apart from every generation's stream.
BASELINE_STREAM = 7919


@dataclass
class DreamSummary:
    """What a dream did (printed by ``gmctl dream --json`` as ``gmctl.dream/1``)."""

    generation: int
    samples: int
    new_samples: int
    components: int
    experiences: int
    batches: list
    seed: int
    holdout_error_m: float
    kdtree_holdout_error_m: float
    timings_s: dict = field(default_factory=dict)
    bootstrapped: bool = False

    def record(self) -> dict:
        """The JSON record ``gmctl.dream/1``."""
        return {"schema": "gmctl.dream/1", "generation": self.generation, "samples": self.samples,
                "new_samples": self.new_samples, "components": self.components,
                "experiences": self.experiences, "batches": list(self.batches), "seed": self.seed,
                "holdout_error_m": self.holdout_error_m,
                "kdtree_holdout_error_m": self.kdtree_holdout_error_m,
                "bootstrapped": self.bootstrapped, "timings_s": dict(self.timings_s)}


def generation_rng(seed: int, index: int) -> np.random.Generator:
    """The random generator of generation ``index`` under the user's ``seed``.

    Each generation gets its own stream, so a cron job with the default seed still
    draws new samples every night, and the same (seed, index) gives the same file.
    """
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def bootstrap(store: Store, params: EvolutionParams, seed: int, forest_settings: dict | None = None,
              progress: Callable | None = None) -> DreamSummary:
    """Write generation 0: N_i uniform C_free samples and R trained on them (Alg. 1, line 3).

    The caller holds the store's writer lock.

    Parameters
    ----------
    store : gmctl.store.Store
    params : EvolutionParams
        ``n_samples`` is N_i.
    seed : int
    forest_settings : dict, optional
    progress : callable, optional
        ``progress(k)`` after each batch of accepted samples.
    """
    timings = {}
    rng = generation_rng(seed, 0)
    # The kd-tree baseline of ref. [14] gets its own uniform samples, as many as the
    # manifold has: held-out manifold configurations are then new to it as well.
    baseline_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0, BASELINE_STREAM]))
    start = time.perf_counter()
    with SelfCollisionChecker() as checker:
        samples = sample_free(params.n_samples, rng=rng, checker=checker, progress=progress)
        baseline = sample_free(params.n_samples, rng=baseline_rng, checker=checker)
    timings["sampling"] = time.perf_counter() - start
    return _train_and_write(store, samples, params, seed, forest_settings, rng, timings,
                            parent=-1, parent_sha256=None, gmm=None, n_r=np.zeros(0, np.int64),
                            experience_joints=np.zeros((0, 7)), batches=[], new_samples=0,
                            components=0, kdtree_samples=baseline, bootstrapped=True)


def experiences_needed(store: Store, seed: int, schedule: DreamSchedule | str) -> tuple[int, int]:
    """How many experiences the next dream waits for under ``schedule``, and how many are pending.

    Returns
    -------
    needed, pending : int
        ``needed`` is 0 on an empty store (the bootstrap needs none).
    """
    latest = store.latest_generation()
    if latest is None:
        return 0, 0
    batches = store.pending_batches()
    pending = int(store.load_experiences(batches).joints.shape[0]) if batches else 0
    return int(experiences_to_wait_for(seed, latest.index + 1, schedule).sum()), pending


def dream(store: Store, params: EvolutionParams, seed: int, forest_settings: dict | None = None,
          progress: Callable | None = None, schedule: DreamSchedule | str | None = None) -> DreamSummary | None:
    """One dreaming phase: bootstrap an empty store, else evolve from the pending experiences.

    The caller holds the store's writer lock.

    Parameters
    ----------
    schedule : DreamSchedule or str, optional
        Dream only once the pending experiences reach what the schedule says for the next
        generation (``gmctl.manifold.schedule``; "balanced-random": n_r + n_b, each in [10, 30]).
        None: dream on any pending experience.

    Returns
    -------
    DreamSummary or None
        None when the store has a generation and no new pending experiences, or fewer than the
        schedule waits for (nothing written; pending rows that only repeat earlier experiences
        stay pending, never dreamt of twice).
    """
    latest = store.latest_generation()
    if latest is None:
        return bootstrap(store, params, seed, forest_settings, progress)
    batches, experiences, repeats = store.pending_experiences()
    if len(experiences) == 0:  # nothing pending, or only repeats of experiences already dreamt of
        return None
    if schedule is not None:
        needed = int(experiences_to_wait_for(seed, latest.index + 1, schedule).sum())
        if experiences.joints.shape[0] < needed:
            return None
    index = latest.index + 1
    rng = generation_rng(seed, index)
    # EM starts from the parent's mixture (none for the uniform generation 0), so m and the
    # components carry over unless BIC clearly prefers others (gmctl.manifold.gmm).
    parent_gmm = latest.gmm
    warm_start = Mixture.from_arrays(parent_gmm) if parent_gmm is not None else None
    bic_settings = BicSettings()
    with SelfCollisionChecker() as checker:
        result = evolve(latest.samples, experiences.joints, params, rng, checker, LOWER, UPPER,
                        warm_start=warm_start, gmm_seed=em_seed(seed, index), bic_settings=bic_settings,
                        full_scan=bic_settings.full_scan(index, warm_start is not None))
    generation0 = store.load_generation(0)
    baseline = generation0.baseline
    return _train_and_write(store, result.samples, params, seed, forest_settings, rng,
                            dict(result.timings_s), parent=latest.index,
                            parent_sha256=latest.info.sha256, gmm=result.mixture.to_arrays(), n_r=result.n_r,
                            experience_joints=experiences.joints, batches=batches,
                            new_samples=result.new_samples, components=result.components,
                            kdtree_samples=baseline, bootstrapped=False, fixed_holdout=generation0.holdout,
                            kdtree_scale=generation0.stats.get("reach_scale", {}).get("kdtree"),
                            extra_stats={"shortfall": int(result.shortfall), "repeated_experiences": repeats,
                                         "bic_choice": result.bic_choice.to_dict() if result.bic_choice else None,
                                         "bic": [None if not np.isfinite(b) else float(b) for b in result.bic]})


def _train_and_write(store: Store, samples: np.ndarray, params: EvolutionParams, seed: int, forest_settings: dict | None, rng: np.random.Generator, timings: dict, *, parent: int,
                     parent_sha256: str | None, gmm: dict | None, n_r: np.ndarray, experience_joints: np.ndarray, batches: list, new_samples: int, components: int,
                     kdtree_samples: np.ndarray, bootstrapped: bool, fixed_holdout: np.ndarray | None = None, kdtree_scale: dict | None = None,
                     extra_stats: dict | None = None) -> DreamSummary:
    settings = dict(FOREST_SETTINGS, **(forest_settings or {}))
    train, holdout = split_holdout(samples, HOLDOUT_SIZE, rng)
    start = time.perf_counter()
    forest = train_forest(train, seed=int(rng.integers(2**31 - 1)), settings=settings)
    timings["forest"] = time.perf_counter() - start
    start = time.perf_counter()
    # the baseline always stands on generation 0's uniform baseline samples, as in ref. [14]
    forest_error = holdout_error(forest, holdout)
    kdtree = train_kdtree(kdtree_samples)
    kdtree_error = holdout_error(kdtree, holdout)
    # P.2's fixed test set: generation 0's uniform hold-out, the same for every generation
    fixed = holdout if fixed_holdout is None else fixed_holdout
    forest_fixed_error = forest_error if fixed_holdout is None else holdout_error(forest, fixed)
    kdtree_fixed_error = kdtree_error if fixed_holdout is None else holdout_error(kdtree, fixed)
    baseline = kdtree_samples if bootstrapped else np.zeros((0, 7))
    timings["holdout"] = time.perf_counter() - start
    # R's scale for the search (gmctl.heuristic.scaling): the forest's on its own training
    # samples; the kd-tree's (reach 0 on its own samples) once, on the uniform hold-out
    reach_scale = {"forest": measure_reach_scale(forest, train, seed=int(seed)).to_dict(),
                   "kdtree": kdtree_scale or measure_reach_scale(kdtree, fixed, seed=int(seed)).to_dict()}
    stats = {"new_samples": int(new_samples), "components": int(components),
             "experiences": int(experience_joints.shape[0]),
             "holdout_error_m": forest_error, "kdtree_holdout_error_m": kdtree_error,
             "fixed_holdout_error_m": forest_fixed_error, "kdtree_fixed_holdout_error_m": kdtree_fixed_error,
             "reach_scale": reach_scale,
             "timings_s": {k: round(float(v), 4) for k, v in timings.items()},
             **(extra_stats or {})}
    data = GenerationData(samples=samples, forest_arrays=forest.to_arrays(), holdout=holdout,
                          seed=int(seed), params={**params.to_dict(), "forest": settings},
                          parent=parent, parent_sha256=parent_sha256, gmm=gmm, n_r=n_r,
                          experience_joints=experience_joints, consumed_batches=list(batches),
                          stats=stats, baseline=baseline)
    start = time.perf_counter()
    store.write_generation(data)
    timings["write"] = time.perf_counter() - start
    return DreamSummary(generation=parent + 1, samples=int(samples.shape[0]),
                        new_samples=int(new_samples), components=int(components),
                        experiences=int(experience_joints.shape[0]), batches=list(batches),
                        seed=int(seed), holdout_error_m=forest_error,
                        kdtree_holdout_error_m=kdtree_error,
                        timings_s={k: round(float(v), 4) for k, v in timings.items()},
                        bootstrapped=bootstrapped)
