"""R*: the heuristic that also predicts quality (paper Sec. III-D).

R* is the forest of Sec. III-C trained on every experience M_E* with the input
(C(gamma), r), r the distance from the object's centre of mass to the contacts'
centre (Eq. 11, 12). It is generative: the planner's objective becomes R*'s
posterior alone. It does not generalise to new kinds of objects, so it records the
objects (mesh hashes) it saw and the planner falls back to R elsewhere.
"""

from __future__ import annotations

import numpy as np

from gmctl.errors import InsufficientDataError
from gmctl.heuristic.training import FOREST_SETTINGS, fingertip_codes

#: Fewest usable experiences (finite r) to train R*: a forest with 20 samples to
#: split needs a few hundred to grow past its root in a useful way.
MIN_EXPERIENCES = 100


class RStar:
    """A trained R* with the facts needed to use it.

    Parameters
    ----------
    forest : ProbabilisticForest
        Fitted on inputs (code (6), r) -> joints (7).
    mesh_hashes : list of str
        Objects it was trained on.
    generation : int
        Newest generation of the store when it was trained.
    """

    def __init__(self, forest, mesh_hashes, generation: int, meta: dict | None = None):
        self.forest = forest
        self.mesh_hashes = list(mesh_hashes)
        self.generation = int(generation)
        self.meta = dict(meta or {})

    def knows(self, mesh_hash: str) -> bool:
        """Whether R* was trained on experiences on this object."""
        return mesh_hash in self.mesh_hashes

    def predict(self, X):
        """Theta and log R*(gamma) for inputs ``X`` (N, 7) = (code (6), r).

        Returns
        -------
        theta : ndarray, shape (N, 7)
        reach : ndarray, shape (N,)
            log p(Theta_gamma | C, r).
        """
        return self.forest.predict(X)

    @classmethod
    def from_stored(cls, stored) -> "RStar":
        """From a ``gmctl.store.rstar.RStarModel``."""
        from gmctl.heuristic.forest import ProbabilisticForest

        meta = stored.meta
        return cls(ProbabilisticForest.from_arrays(stored.arrays), meta.get("mesh_hashes", []),
                   meta.get("generation", -1), meta)


def rstar_training_set(experiences):
    """T* = {(Theta, (C(F(Theta)), r))} over the experiences with a known r (Eq. 12).

    Parameters
    ----------
    experiences : object with ``joints`` (n, 7) and ``r`` (n,)

    Returns
    -------
    X : ndarray, shape (k, 7)
        (code, r) per usable experience.
    Y : ndarray, shape (k, 7)
        Joints.
    used : ndarray of bool, shape (n,)
    """
    joints = np.asarray(experiences.joints, dtype=float)
    r = np.asarray(experiences.r, dtype=float)
    used = np.isfinite(r) & np.all(np.isfinite(joints), axis=1)
    X = np.column_stack([fingertip_codes(joints[used]), r[used]]) if used.any() else np.zeros((0, 7))
    return X, joints[used], used


def train_rstar(experiences, seed: int, generation: int, settings: dict | None = None,
                min_experiences: int = MIN_EXPERIENCES) -> RStar:
    """Train R* on all experiences.

    Raises
    ------
    InsufficientDataError
        Fewer than ``min_experiences`` experiences with a known r.
    """
    from gmctl.heuristic.forest import ProbabilisticForest

    X, Y, used = rstar_training_set(experiences)
    if X.shape[0] < min_experiences:
        raise InsufficientDataError(
            f"R* needs at least {min_experiences} experiences with a known r; the store has "
            f"{X.shape[0]} (of {used.size}); execute more grasps first (gmctl plan | gmctl execute)")
    settings = dict(FOREST_SETTINGS, **(settings or {}))
    forest = ProbabilisticForest(random_state=seed, **settings).fit(X, Y)
    hashes = sorted({str(h) for h in np.asarray(experiences.mesh_hash)[used]})
    objects = sorted({str(o) for o in np.asarray(experiences.object)[used]})
    meta = {"mesh_hashes": hashes, "objects": objects, "generation": int(generation),
            "experiences": int(X.shape[0]), "seed": int(seed), "forest": settings}
    return RStar(forest, hashes, generation, meta)
