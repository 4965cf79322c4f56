"""The heuristic a planner uses, from the newest generation of a store: R, the kd-tree baseline, or R*.

An empty store is bootstrapped first (generation 0, as ``gmctl dream`` would), which is why
this sits above the dreaming of :mod:`gmctl.manifold.dream`; the loaders of stored heuristics
themselves are :mod:`gmctl.heuristic.loading`. Readers take no lock; only the bootstrap does.
What is loaded comes as a :class:`LoadedHeuristic` (the model, its kind, its generation and the
checksum of the file it came from); the R* -> R fall-back of the planner is :func:`planner_heuristic`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from gmctl.errors import InputError, InsufficientDataError, StoreError
from gmctl.heuristic.base import KINDS
from gmctl.heuristic.loading import baseline_kdtree, generation_forest, latest_rstar
from gmctl.heuristic.rstar import rstar_fallback_reason
from gmctl.manifold.dream import bootstrap
from gmctl.manifold.evolve import EvolutionParams

if TYPE_CHECKING:  # annotations only
    from gmctl.objects.load import GraspObject
    from gmctl.store import Store
    from gmctl.store.generations import Generation

#: How long a planner waits for another process's bootstrap or dream (s).
BOOTSTRAP_WAIT_S = 900.0


@dataclass(frozen=True)
class LoadedHeuristic:
    """A heuristic loaded from a store, with where it came from.

    Attributes
    ----------
    model : object
        ``predict(X) -> (theta (N, 7), reach (N,))`` (R and the kd-tree wrapped in
        ``StandardisedReach``, or ``RStar``); what ``plan_grasps`` takes as its heuristic.
    kind : {"forest", "kdtree", "rstar"}
    generation : int
        The generation it belongs to (for R*, the newest generation at training).
    source_sha256 : str
        ``content_sha256`` of the file it was read from (the generation's, generation 0's for
        the kd-tree, the R* file's).
    source : str
        That file's path.
    """

    model: Any
    kind: str
    generation: int
    source_sha256: str
    source: str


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


def load_heuristic(store: Store, kind: str, *, params: EvolutionParams | None = None, seed: int = 0,
                   on_bootstrap: Callable | None = None, progress: Callable | None = None) -> LoadedHeuristic:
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
    LoadedHeuristic
    """
    if kind not in KINDS:
        raise InputError(f"unknown heuristic {kind!r}; choose one of {', '.join(KINDS)}")
    latest = ensure_generation(store, params, seed, on_bootstrap, progress)
    if kind == "forest":
        return LoadedHeuristic(generation_forest(latest), kind, latest.index, latest.sha256, str(latest.path))
    if kind == "kdtree":
        first = store.load_generation(0)
        return LoadedHeuristic(baseline_kdtree(first), kind, latest.index, first.sha256, str(first.path))
    model, found = latest_rstar(store)
    return LoadedHeuristic(model, kind, model.generation, found.sha256, str(found.path))


def planner_heuristic(store: Store, kind: str, obj: GraspObject, *, seed: int = 0,
                      on_bootstrap: Callable | None = None, progress: Callable | None = None,
                      loaded: dict[str, LoadedHeuristic] | None = None
                      ) -> tuple[LoadedHeuristic, str | None]:
    """The heuristic to plan on ``obj`` with: ``kind``, or R where R* has no data for ``obj``.

    Whether R* can plan ``obj`` is decided by the data (``RStar.covers``: the object's contact
    triples against the (code, r) R* was trained on), not by the object's name or mesh.

    Parameters
    ----------
    loaded : dict, optional
        ``{kind: LoadedHeuristic}`` already loaded (filled in): each kind is read once.

    Returns
    -------
    heuristic : LoadedHeuristic
        Its ``kind`` is the kind used (``forest`` after a fall-back).
    note : str or None
        Why R* fell back to R.
    """
    loaded = {} if loaded is None else loaded

    def get(which: str) -> LoadedHeuristic:
        if which not in loaded:
            loaded[which] = load_heuristic(store, which, seed=seed, on_bootstrap=on_bootstrap, progress=progress)
        return loaded[which]

    heuristic = get(kind)
    if kind == "rstar" and not heuristic.model.covers(obj):
        note = (f"R* does not cover {obj.name!r} ({rstar_fallback_reason(heuristic.model, obj)}); "
                "planning with the forest R instead")
        return get("forest"), note
    return heuristic, None
