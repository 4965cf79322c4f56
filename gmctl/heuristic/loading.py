"""Heuristics from what the store holds: R of a generation, the kd-tree baseline, R*.

Pure loaders: each takes a stored generation or the store's R* and builds the heuristic; none
writes. Loading from the newest generation of a store, bootstrapping an empty one first, is
:mod:`gmctl.manifold.heuristics` (it needs the dreaming of ``gmctl.manifold``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gmctl.errors import InsufficientDataError
from gmctl.heuristic.base import KINDS  # noqa: F401 - re-exported: the kinds a store holds
from gmctl.heuristic.forest import ProbabilisticForest
from gmctl.heuristic.rstar import RStar
from gmctl.heuristic.scaling import ReachScale, StandardisedReach, measure_reach_scale
from gmctl.heuristic.training import train_kdtree

if TYPE_CHECKING:  # annotations only
    from gmctl.store import Store
    from gmctl.store.generations import Generation
    from gmctl.store.rstar import RStarModel


def generation_forest(generation: Generation) -> StandardisedReach:
    """The forest R of a generation, its reach standardised (``gmctl.heuristic.scaling``).

    Generations written before the scale was stored get it measured now, on their samples.

    Returns
    -------
    StandardisedReach
        Wrapping the ``ProbabilisticForest``.
    """
    forest = ProbabilisticForest.from_arrays(generation.forest_arrays)
    stored = (generation.stats.get("reach_scale") or {}).get("forest")
    scale = ReachScale.from_dict(stored) if stored else measure_reach_scale(forest, generation.samples,
                                                                            seed=generation.seed)
    return StandardisedReach(forest, scale)


def baseline_kdtree(generation0: Generation) -> StandardisedReach:
    """The kd-tree baseline on generation 0's uniform samples, its reach standardised.

    Returns
    -------
    StandardisedReach
        Wrapping the ``KdTreeHeuristic``.
    """
    kdtree = train_kdtree(generation0.baseline)
    stored = (generation0.stats.get("reach_scale") or {}).get("kdtree")
    scale = ReachScale.from_dict(stored) if stored else measure_reach_scale(kdtree, generation0.holdout,
                                                                            seed=generation0.seed)
    return StandardisedReach(kdtree, scale)


def load_rstar(store: Store) -> tuple[RStar, int]:
    """The newest R* model and the generation it was trained at.

    Returns
    -------
    rstar : RStar
    generation : int

    Raises
    ------
    InsufficientDataError
        No R* has been trained in this store.
    """
    model, _ = latest_rstar(store)
    return model, model.generation


def latest_rstar(store: Store) -> tuple[RStar, RStarModel]:
    """The newest R* model and its stored file (``gmctl.store.rstar.RStarModel``: path, checksum).

    Raises
    ------
    InsufficientDataError
        No R* has been trained in this store.
    """
    found = store.latest_rstar()
    if found is None:
        raise InsufficientDataError(f"no R* in {store.root}; train one first with 'gmctl train'")
    return RStar.from_stored(found), found
