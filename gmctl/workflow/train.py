"""``gmctl train`` as a library call: R* trained on every experience of a store (Sec. III-D)."""

from __future__ import annotations

from pathlib import Path

from gmctl.heuristic.rstar import MIN_EXPERIENCES, train_rstar
from gmctl.store import Store
from gmctl.store.layout import require_store_folder
from gmctl.workflow.hooks import SILENT, Hooks

TRAIN_SCHEMA = "gmctl.train/1"


def train_store_rstar(store_dir: str | Path, seed: int = 0, min_experiences: int | None = None,
                      wait_s: float = 0.0, hooks: Hooks = SILENT) -> dict:
    """Train R* on all experiences of the store and write it as a new version (under the lock).

    Parameters
    ----------
    store_dir : path
    seed : int
    min_experiences : int, optional
        Fewest experiences with a known r to train on (default ``MIN_EXPERIENCES``).
    wait_s : float
        How long to wait for the store's lock.
    hooks : Hooks
        A spinner while training.

    Returns
    -------
    dict
        The ``gmctl.train/1`` record: the file written, experiences and objects, the newest
        generation, seed and the number of batches.

    Raises
    ------
    InsufficientDataError
        Too few experiences with a known r.
    LockedError
        Another writer holds the store past ``wait_s``.
    StoreError
        ``store_dir`` is not a folder: a mistyped --store is not made a store by taking its lock.
    """
    store = Store(require_store_folder(store_dir))
    with store.lock(timeout=wait_s):
        batches = store.experience_batches()
        experiences = store.load_experiences(batches)
        latest = store.latest_generation()
        generation = latest.index if latest is not None else -1
        with hooks.status(f"training R* on {len(experiences)} experiences"):
            model = train_rstar(experiences, seed=seed, generation=generation,
                                min_experiences=min_experiences or MIN_EXPERIENCES)
        path = store.write_rstar(model.forest.to_arrays(), model.meta, batches)
    return {"schema": TRAIN_SCHEMA, "path": str(path), "experiences": model.meta["experiences"],
            "objects": model.meta["objects"], "generation": generation, "seed": seed,
            "batches": len(batches)}


__all__ = ["TRAIN_SCHEMA", "train_store_rstar"]
