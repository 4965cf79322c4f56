"""When an evolution counts as stable: one stated criterion on |S_n| (used by evolve and the report).

The paper judges stability by eye ("after generations 73, 67, 41 and 85 the grasping manifolds
do not change significantly anymore"). Here: over the generations since the training set last
changed (a *phase*), the mean of |S_n| / |M_E| over the last ``window`` generations is below
``fraction`` of the phase's first generation's. |S_n| per experience, not |S_n|, so that a
random |M_E| (Fig. 4b) does not count as change.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class StabilityCriterion:
    """When an evolution counts as stable (see :func:`is_stable`).

    Attributes
    ----------
    window : int
        Generations averaged (and the fewest a phase needs).
    fraction : float
        The window's mean |S_n| per experience must be below this share of the phase's first.
    """

    window: int = 5
    fraction: float = 0.2

    def describe(self) -> str:
        return (f"the mean |S_n| per experience of the last {self.window} generations is below "
                f"{self.fraction:g} x that of the first generation since the training set changed")


def is_stable(per_experience: Sequence[float], criterion: StabilityCriterion = StabilityCriterion()) -> bool:
    """Whether a phase of the evolution is stable (the module's stated criterion).

    Parameters
    ----------
    per_experience : sequence of float, shape (k,)
        |S_n| / |M_E| of the generations of the phase, oldest first.
    criterion : StabilityCriterion

    Returns
    -------
    bool
        True when k >= ``window`` and the mean of the last ``window`` values is below
        ``fraction`` times the first value (a phase that starts with no new samples at all is
        stable once the window has none either).
    """
    values = np.asarray(list(per_experience), dtype=float)
    if values.size < criterion.window:
        return False
    if values[0] == 0.0:
        return bool(np.all(values[-criterion.window:] == 0.0))
    return bool(values[-criterion.window:].mean() < criterion.fraction * values[0])


def first_stable(per_experience: Sequence[float], criterion: StabilityCriterion = StabilityCriterion()) -> int | None:
    """The first k (1-based count of generations of the phase) at which the phase is stable, or None."""
    values = list(per_experience)
    for k in range(1, len(values) + 1):
        if is_stable(values[:k], criterion):
            return k
    return None
