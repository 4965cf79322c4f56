"""R on a scale that does not drift with the generation: the search's R is a standardised reach.

Gamma = Q + alpha R (Eq. 4) needs alpha R to spread like Q. The forest's raw reach is a log
density, and it grows as the manifold concentrates: after some evolution its largest values
are about 3x those of generation 0, so an alpha calibrated at generation 0 lets R swamp Q. So
the search uses

    R = (reach - median) / (p90 - p10)

where median, p10 and p90 are those of the heuristic's own reach over the configurations it
was trained on (the forest: a seeded subsample of its generation's training samples; the
kd-tree, whose reach on its own samples is 0: generation 0's uniform hold-out), computed when
the generation is written and stored in its statistics (``stats["reach_scale"]``). Quantiles,
not mean and sd, because a log density has a long lower tail. On its training set the
standardised R spans 1 between its 10th and 90th percentiles in every generation, so one alpha
per heuristic keeps alpha R spreading like Q as the manifold evolves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from gmctl.errors import InputError
from gmctl.heuristic.training import fingertip_codes

if TYPE_CHECKING:  # annotations only
    from gmctl.heuristic.base import Heuristic

#: Configurations the scale is measured on (a seeded subsample of the training set).
SCALE_SAMPLES = 2000
#: Fourth word of the subsample's seed sequence.
SCALE_STREAM = 3571


@dataclass(frozen=True)
class ReachScale:
    """Centre and spread of a heuristic's reach on its own configurations.

    Attributes
    ----------
    center : float
        Median reach.
    spread : float
        p90 - p10 of the reach (> 0).
    n : int
        Configurations it was measured on.
    """

    center: float
    spread: float
    n: int

    def apply(self, reach: npt.ArrayLike) -> np.ndarray:
        """Standardised reach (reach - center) / spread; -inf stays -inf.

        Parameters
        ----------
        reach : array_like, shape (N,)

        Returns
        -------
        ndarray, shape (N,)
        """
        return (np.asarray(reach, dtype=float) - self.center) / self.spread

    def to_dict(self) -> dict:
        """JSON-ready (stored in a generation's statistics)."""
        return {"center": float(self.center), "spread": float(self.spread), "n": int(self.n)}

    @classmethod
    def from_dict(cls, values: dict) -> "ReachScale":
        """From :meth:`to_dict`; raises InputError on a missing or non-positive spread."""
        try:
            scale = cls(float(values["center"]), float(values["spread"]), int(values["n"]))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"reach scale {values!r} lacks center, spread or n; rewrite the generation") from None
        if not (np.isfinite(scale.center) and np.isfinite(scale.spread) and scale.spread > 0):
            raise InputError(f"reach scale {values!r} must have a finite center and a positive spread")
        return scale


def measure_reach_scale(heuristic: Heuristic, joints: npt.ArrayLike, seed: int = 0, max_samples: int = SCALE_SAMPLES) -> ReachScale:
    """The reach scale of ``heuristic`` on configurations ``joints`` (their fingertip codes).

    Parameters
    ----------
    heuristic : object with ``predict(codes (N, 6)) -> (theta (N, 7), reach (N,))``
    joints : ndarray, shape (N, 7)
        E.g. the generation's training samples.
    seed : int
        Seeds the subsample.
    max_samples : int
        At most this many configurations are used.

    Returns
    -------
    ReachScale

    Raises
    ------
    InputError
        Fewer than 10 configurations with a finite reach, or no spread among them.
    """
    joints = np.asarray(joints, dtype=float)
    if joints.ndim != 2 or joints.shape[1] != 7:
        raise InputError(f"configurations must have shape (N, 7); got {joints.shape}")
    if joints.shape[0] > max_samples:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0, 0, SCALE_STREAM]))
        joints = joints[np.sort(rng.choice(joints.shape[0], max_samples, replace=False))]
    _, reach = heuristic.predict(fingertip_codes(joints))
    reach = np.asarray(reach, dtype=float)
    reach = reach[np.isfinite(reach)]
    if reach.size < 10:
        raise InputError(f"only {reach.size} configurations have a finite reach; give at least 10")
    low, center, high = np.percentile(reach, [10, 50, 90])
    if not high > low:
        raise InputError("the reach has no spread on these configurations; give configurations the heuristic "
                         "has not stored exactly")
    return ReachScale(float(center), float(high - low), int(reach.size))


class StandardisedReach:
    """A heuristic whose ``predict`` returns the standardised reach (theta unchanged).

    Parameters
    ----------
    heuristic : object with ``predict``
    scale : ReachScale

    Attributes of the wrapped heuristic stay reachable (``wrapper.n_features_in_``, ...);
    ``wrapper.raw`` is the heuristic itself.
    """

    def __init__(self, heuristic: Heuristic, scale: ReachScale):
        self.raw = heuristic
        self.scale = scale

    def predict(self, X: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``theta (M, 7)`` and the standardised reach ``(M,)`` for codes ``X (M, p)``."""
        theta, reach = self.raw.predict(X)
        return theta, self.scale.apply(reach)

    def __getattr__(self, name: str):
        # only called for names the wrapper lacks: delegate to the heuristic
        return getattr(self.__dict__["raw"], name)


def standardised(heuristic: Heuristic, joints: npt.ArrayLike, seed: int = 0) -> StandardisedReach:
    """``heuristic`` with its reach standardised on configurations ``joints`` (as a generation's).

    For the forest: its training samples; for the kd-tree: configurations it does not store.
    """
    return StandardisedReach(heuristic, measure_reach_scale(heuristic, joints, seed=seed))
