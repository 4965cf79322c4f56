"""R*: the heuristic that also predicts quality (paper Sec. III-D).

R* is the forest of Sec. III-C trained on every experience M_E* with the input
(C(gamma), r), r the distance from the object's centre of mass to the contacts'
centre (Eq. 11, 12). It is generative: the planner's objective becomes R*'s
posterior alone. It does not generalise to new kinds of objects, so the planner falls back
to R where R* has no data: :meth:`RStar.covers` decides by the data, not by the object's name
or mesh (see :class:`CoverageTest`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from gmctl.errors import InsufficientDataError
from gmctl.grasp.code import contact_radius, grasp_code
from gmctl.heuristic.forest import ProbabilisticForest
from gmctl.heuristic.training import FOREST_SETTINGS, fingertip_codes
from gmctl.objects import surface_points

if TYPE_CHECKING:  # annotations only
    from gmctl.objects.load import GraspObject

#: Fewest usable experiences (finite r) to train R*: a forest with 20 samples to
#: split needs a few hundred to grow past its root in a useful way.
MIN_EXPERIENCES = 100
#: Quantiles of the training inputs that bound what R* was trained on (robust to a stray row).
TRAINED_QUANTILES = (0.01, 0.99)


@dataclass(frozen=True)
class CoverageTest:
    """Whether R* can plan on an object: its queries must lie where R* was trained.

    The planner's queries on an object are (code, r) of contact triples on its surface. The
    test draws ``triples`` random triples of surface points, keeps those the hand spans as in the
    experiences (their three fingertip distances, the code's first three columns, each inside its
    trained 1-99% range widened by ``margin`` of the range's width on each side; the normal
    differences are left out, since random triples have arbitrary ones) and counts the share of
    those whose r lies inside the trained r range (widened the same way). R* covers the object when at least ``min_share`` of the
    spannable triples do (and at least ``min_spannable`` triples are spannable at all): an object
    much larger than the training objects (rivella_big, disk) has r far outside, a similar one
    inside.

    Attributes
    ----------
    triples : int
    margin : float
    min_share : float
    min_spannable : int
    points : int
        Surface points the triples are drawn from.
    seed : int
    """

    triples: int = 4000
    margin: float = 0.1
    min_share: float = 0.8
    min_spannable: int = 20
    points: int = 2000
    seed: int = 0


def trained_bounds(X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The (low, high) quantiles of R*'s training inputs X (k, 7), per column (:data:`TRAINED_QUANTILES`)."""
    X = np.asarray(X, dtype=float)
    return np.quantile(X, TRAINED_QUANTILES[0], axis=0), np.quantile(X, TRAINED_QUANTILES[1], axis=0)


def object_queries(obj: GraspObject, test: CoverageTest = CoverageTest()) -> np.ndarray:
    """(code (6), r) of ``test.triples`` random contact triples on ``obj``'s surface, shape (triples, 7)."""
    rng = np.random.default_rng(test.seed)
    positions, normals = surface_points(obj, test.points, seed=rng)
    pick = rng.integers(0, positions.shape[0], size=(test.triples, 3))
    p, n = positions[pick], normals[pick]
    return np.column_stack([grasp_code(p, n), contact_radius(p, obj.center_mass)])


def coverage(queries: np.ndarray, low: np.ndarray, high: np.ndarray, test: CoverageTest = CoverageTest()) -> dict:
    """The coverage figures of queries (k, 7) against trained bounds (7,) each (see :class:`CoverageTest`).

    Returns
    -------
    dict
        ``spannable`` (count), ``share`` (of the spannable ones with r inside; None when none),
        ``covers`` (bool), ``r_range`` (the widened trained r range).
    """
    queries = np.asarray(queries, dtype=float)
    low, high = np.asarray(low, float), np.asarray(high, float)
    width = high - low
    lo, hi = low - test.margin * width, high + test.margin * width
    spannable = np.all((queries[:, :3] >= lo[:3]) & (queries[:, :3] <= hi[:3]), axis=1)
    r = queries[spannable, 6]
    inside = (r >= lo[6]) & (r <= hi[6])
    count = int(spannable.sum())
    share = float(inside.mean()) if count else None
    return {"spannable": count, "share": share, "r_range": [float(lo[6]), float(hi[6])],
            "covers": bool(count >= test.min_spannable and share is not None and share >= test.min_share)}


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

    def __init__(self, forest: Any, mesh_hashes: Any, generation: int, meta: dict | None = None):
        self.forest = forest
        self.mesh_hashes = list(mesh_hashes)
        self.generation = int(generation)
        self.meta = dict(meta or {})

    def knows(self, mesh_hash: str) -> bool:
        """Whether R* was trained on experiences on this object (a record; planning uses :meth:`covers`)."""
        return mesh_hash in self.mesh_hashes

    def coverage(self, obj: GraspObject, test: CoverageTest = CoverageTest()) -> dict:
        """How well the object's queries lie inside R*'s training data (:func:`coverage`).

        A model stored without its trained bounds (before they were recorded) covers exactly the
        objects it saw (``knows``); the figures then say so (``by``: ``mesh``).
        """
        low, high = self.meta.get("input_low"), self.meta.get("input_high")
        if low is None or high is None:
            return {"spannable": None, "share": None, "r_range": None, "covers": self.knows(obj.mesh_hash),
                    "by": "mesh"}
        return {**coverage(object_queries(obj, test), low, high, test), "by": "data"}

    def covers(self, obj: GraspObject, test: CoverageTest = CoverageTest()) -> bool:
        """Whether R* can plan on ``obj`` (else the planner falls back to R); see :class:`CoverageTest`."""
        return bool(self.coverage(obj, test)["covers"])

    def predict(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Theta and log R*(gamma) for inputs ``X`` (N, 7) = (code (6), r).

        Returns
        -------
        theta : ndarray, shape (N, 7)
        reach : ndarray, shape (N,)
            log p(Theta_gamma | C, r).
        """
        return self.forest.predict(X)

    @classmethod
    def from_stored(cls, stored: Any) -> "RStar":
        """From a ``gmctl.store.rstar.RStarModel``."""
        meta = stored.meta
        return cls(ProbabilisticForest.from_arrays(stored.arrays), meta.get("mesh_hashes", []),
                   meta.get("generation", -1), meta)


def rstar_fallback_reason(rstar: RStar, obj: GraspObject) -> str:
    """Why R* does not cover ``obj``, in words (for the planner's note)."""
    figures = rstar.coverage(obj)
    if figures["by"] == "mesh":
        return f"this R* records no training range and never saw mesh {obj.mesh_hash[:12]}..."
    low, high = figures["r_range"]
    if not figures["spannable"] or figures["share"] is None:
        return "none of its sampled contact triples has fingertip distances R* was trained on"
    return (f"only {100 * figures['share']:.0f}% of its spannable contact triples have r inside the "
            f"trained {100 * max(low, 0.0):.1f}-{100 * high:.1f} cm")


def rstar_training_set(experiences: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


def train_rstar(experiences: Any, seed: int, generation: int, settings: dict | None = None,
                min_experiences: int = MIN_EXPERIENCES) -> RStar:
    """Train R* on all experiences.

    Raises
    ------
    InsufficientDataError
        Fewer than ``min_experiences`` experiences with a known r.
    """
    X, Y, used = rstar_training_set(experiences)
    if X.shape[0] < min_experiences:
        raise InsufficientDataError(
            f"R* needs at least {min_experiences} experiences with a known r; the store has "
            f"{X.shape[0]} (of {used.size}); execute more grasps first (gmctl plan | gmctl execute)")
    settings = dict(FOREST_SETTINGS, **(settings or {}))
    forest = ProbabilisticForest(random_state=seed, **settings).fit(X, Y)
    hashes = sorted({str(h) for h in np.asarray(experiences.mesh_hash)[used]})
    objects = sorted({str(o) for o in np.asarray(experiences.object)[used]})
    low, high = trained_bounds(X)
    meta = {"mesh_hashes": hashes, "objects": objects, "generation": int(generation),
            "experiences": int(X.shape[0]), "seed": int(seed), "forest": settings,
            "input_low": low.tolist(), "input_high": high.tolist()}
    return RStar(forest, hashes, generation, meta)
