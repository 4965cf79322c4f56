"""The heuristic a planner uses, from the newest generation of a store: R, the kd-tree baseline, or R*.

An empty store is bootstrapped first (generation 0, as ``gmctl dream`` would), which is why
this sits above the dreaming of :mod:`gmctl.manifold.dream`; the loaders of stored heuristics
themselves are :mod:`gmctl.heuristic.loading`. Readers take no lock; only the bootstrap does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from gmctl.errors import InputError, InsufficientDataError, StoreError
from gmctl.heuristic.base import KINDS
from gmctl.heuristic.loading import baseline_kdtree, generation_forest, load_rstar
from gmctl.heuristic.rstar import rstar_fallback_reason
from gmctl.manifold.dream import bootstrap
from gmctl.manifold.evolve import EvolutionParams

if TYPE_CHECKING:  # annotations only
    from gmctl.objects.load import GraspObject
    from gmctl.store import Store
    from gmctl.store.generations import Generation

#: How long a planner waits for another process's bootstrap or dream (s).
BOOTSTRAP_WAIT_S = 900.0


def ensure_generation(store: Store, params: EvolutionParams | None = None, seed: int = 0, on_bootstrap: Callable | None = None, progress: Callable | None = None) -> Generation:
    """The newest generation, bootstrapping generation 0 on an empty store.

    Parameters
    ----------
    store : gmctl.store.Store
    params : EvolutionParams, optional
        Bootstrap parameters (N_i); the balanced preset by default.
    seed : int
    on_bootstrap : callable, optional
        Called with a message before bootstrapping (the CLI prints it on stderr).
    progress : callable, optional
        Passed to the sampler.

    Returns
    -------
    Generation
    """
    latest = store.latest_generation()
    if latest is not None:
        return latest
    params = params or EvolutionParams()
    with store.lock(timeout=BOOTSTRAP_WAIT_S):
        latest = store.latest_generation()  # another process may have bootstrapped meanwhile
        if latest is None:
            if on_bootstrap is not None:
                on_bootstrap(f"empty store {store.root}: bootstrapping generation 0 with "
                             f"{params.n_samples} uniform C_free samples (once)")
            bootstrap(store, params, seed, progress=progress)
            latest = store.latest_generation()
    if latest is None:  # the bootstrap wrote generation 0, so only a vanished file gets here
        raise StoreError(f"{store.root} has no generation after the bootstrap; check the store's folder")
    return latest


def require_generation(store: Store) -> Generation:
    """The newest generation of ``store``; InsufficientDataError on an empty store."""
    latest = store.latest_generation()
    if latest is None:
        raise InsufficientDataError(f"{store.root} has no generation yet; run 'gmctl dream' or 'gmctl evolve' first")
    return latest


def load_heuristic(store: Store, kind: str, *, params: EvolutionParams | None = None, seed: int = 0, on_bootstrap: Callable | None = None, progress: Callable | None = None) -> tuple[Any, int]:
    """The heuristic of the given kind from the newest generation of ``store``.

    Parameters
    ----------
    store : gmctl.store.Store
    kind : {"forest", "kdtree", "rstar"}
        ``forest``: R of the newest generation; ``kdtree``: the baseline of ref. [14] on
        generation 0's uniform baseline samples; ``rstar``: the newest R* (``gmctl train``).
    params, seed, on_bootstrap, progress
        For the bootstrap of an empty store (see :func:`ensure_generation`).

    Returns
    -------
    heuristic : object with ``predict(X) -> (theta (N, 7), reach (N,))``
    generation : int
        Index of the generation it belongs to (for R*, the newest generation at training).
    """
    if kind not in KINDS:
        raise InputError(f"unknown heuristic {kind!r}; choose one of {', '.join(KINDS)}")
    latest = ensure_generation(store, params, seed, on_bootstrap, progress)
    if kind == "forest":
        return generation_forest(latest), latest.index
    if kind == "kdtree":
        return baseline_kdtree(store.load_generation(0)), latest.index
    return load_rstar(store)


def planner_heuristic(store: Store, kind: str, obj: GraspObject, *, seed: int = 0, on_bootstrap: Callable | None = None, progress: Callable | None = None) -> tuple[Any, str, int, str | None]:
    """The heuristic to plan on ``obj`` with: ``kind``, or R where R* has no data for ``obj``.

    Whether R* can plan ``obj`` is decided by the data (``RStar.covers``: the object's contact
    triples against the (code, r) R* was trained on), not by the object's name or mesh.

    Returns
    -------
    heuristic, kind_used, generation, note
        ``note`` (str or None) says why R* fell back to R.
    """
    heuristic, generation = load_heuristic(store, kind, seed=seed, on_bootstrap=on_bootstrap, progress=progress)
    if kind == "rstar" and not heuristic.covers(obj):
        note = (f"R* does not cover {obj.name!r} ({rstar_fallback_reason(heuristic, obj)}); "
                "planning with the forest R instead")
        heuristic, generation = load_heuristic(store, "forest", seed=seed, on_bootstrap=on_bootstrap)
        return heuristic, "forest", generation, note
    return heuristic, kind, generation, None
