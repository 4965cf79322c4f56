"""``gmctl dream`` as a library call: one dreaming phase of a store under its writer lock (Alg. 1).

The parameters come from a preset of the paper (Sec. IV-A, Fig. 4) with optional changes; the
balanced-random preset dreams only once the experiences it waits for are pending
(:mod:`gmctl.manifold.schedule`). An empty store is bootstrapped (generation 0). When nothing
is written, the result says why and still carries a ``gmctl.dream/1`` record (generation null).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gmctl.errors import InputError
from gmctl.manifold.dream import DreamSummary, dream, experiences_needed
from gmctl.manifold.evolve import PRESETS, EvolutionParams
from gmctl.manifold.schedule import SCHEDULES
from gmctl.store import Store
from gmctl.workflow.hooks import SILENT, Hooks

DREAM_SCHEMA = "gmctl.dream/1"


@dataclass(frozen=True)
class DreamSettings:
    """One dream: the preset, its changed parameters, the forest's size and the seed.

    Attributes
    ----------
    preset : str
        A key of ``gmctl.manifold.evolve.PRESETS``.
    changes : dict
        ``EvolutionParams`` fields to change (beta, rho, sigma, n_samples, m_max).
    trees, depth : int
        The forest R's size T and tree depth.
    seed : int
    wait_s : float
        How long to wait for the store's writer lock.
    """

    preset: str = "balanced"
    changes: tuple[tuple[str, float], ...] = ()
    trees: int = 10
    depth: int = 10
    seed: int = 0
    wait_s: float = 0.0

    def params(self) -> EvolutionParams:
        """The evolution parameters (``InputError`` for an unknown preset or bad values, e.g. rho < beta)."""
        if self.preset not in PRESETS:
            raise InputError(f"unknown preset {self.preset!r}; choose one of {', '.join(sorted(PRESETS))}")
        base = PRESETS[self.preset]
        return base.with_(**dict(self.changes)) if self.changes else base.validate()


@dataclass(frozen=True)
class DreamResult:
    """What a dream did: its summary, or why nothing was written; and its ``gmctl.dream/1`` record."""

    summary: DreamSummary | None
    reason: str | None
    record: dict


def _nothing_written(store: Store, seed: int, reason: str) -> DreamResult:
    """A dream that wrote nothing: a script still gets its record and can tell "nothing to do" from a failure."""
    newest = store.latest_generation()
    record: dict = {"schema": DREAM_SCHEMA, "generation": None, "newest": newest.index if newest else None,
              "reason": reason, "samples": 0, "new_samples": 0, "components": 0, "experiences": 0,
              "batches": [], "seed": seed, "holdout_error_m": None, "kdtree_holdout_error_m": None,
              "bootstrapped": False, "timings_s": {}}
    return DreamResult(None, reason, record)


def dream_store(store_dir: str | Path, settings: DreamSettings, hooks: Hooks = SILENT) -> DreamResult:
    """One dreaming phase of the store: bootstrap an empty store, else evolve from the pending experiences.

    Parameters
    ----------
    store_dir : path
    settings : DreamSettings
    hooks : Hooks
        A note and a progress bar for the bootstrap, a spinner for the evolution.

    Raises
    ------
    InputError
        Bad parameters (:meth:`DreamSettings.params`).
    LockedError
        Another writer holds the store past ``settings.wait_s``.
    """
    params = settings.params()
    forest_settings = {"n_trees": settings.trees, "max_depth": settings.depth}
    seed = settings.seed
    store = Store(store_dir)
    # balanced-random (Fig. 4b) dreams only after n_r + n_b experiences, drawn per generation
    schedule = SCHEDULES[settings.preset]
    waits = settings.preset if schedule.low != schedule.high else None
    with store.lock(timeout=settings.wait_s):
        if waits is not None:
            needed, pending = experiences_needed(store, seed, waits)
            newest = store.latest_generation()
            if pending and pending < needed and newest is not None:  # needed is 0 on an empty store
                return _nothing_written(store, seed, f"preset {settings.preset} waits for {needed} experiences "
                                        f"before generation {newest.index + 1}; {pending} pending")
        if store.latest_generation() is None:
            hooks.info(f"empty store {store_dir}: bootstrapping generation 0 ({params.n_samples} uniform C_free "
                       "samples)")
            with hooks.progress("sampling C_free", params.n_samples) as advance:
                summary = dream(store, params, seed, forest_settings, progress=advance)
        else:
            with hooks.status("dreaming: GMM/BIC, new samples around the experiences, forest R"):
                summary = dream(store, params, seed, forest_settings, schedule=waits)
    if summary is None:
        return _nothing_written(store, seed, "the pending experiences all repeat experiences dreamt of before"
                                if store.pending_batches() else f"no pending experiences in {store_dir}")
    return DreamResult(summary, None, summary.record())


__all__ = ["DREAM_SCHEMA", "DreamResult", "DreamSettings", "dream_store"]
