"""When an evolution counts as stable: one stated criterion on |S_n|, used everywhere.

The paper judges stability by eye ("after generations 73, 67, 41 and 85 the grasping manifolds
do not change significantly anymore"). Here, over the generations of a *phase* (since the
training set last changed): the mean |S_n| of a window of ``window`` generations is at most
``fraction`` of the phase's first window's mean. |S_n| itself, not per experience: Eq. 6 gives
each experience about |M_M| / |M_E| samples, so the total does not grow with the batch (the
random batches of balanced-random do not count as change). The first window, not |S_1| alone:
m, and so every N_r, is unsettled in the first generations.

- :func:`is_stable` asks it online, of the newest window (``gmctl evolve --until-stable``);
- :func:`first_stable` answers it in hindsight: the first generation from which every later
  window stays below (the calibration in ``docs/manifold-defaults.md``, ``report --paper``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class StabilityCriterion:
    """When an evolution counts as stable (see the module docstring).

    Attributes
    ----------
    window : int
        Generations averaged (a phase needs two windows' worth before it can be stable).
    fraction : float
        A window's mean |S_n| must be at most this share of the phase's first window's.
    """

    window: int = 5
    fraction: float = 0.5

    def describe(self) -> str:
        return (f"the mean |S_n| over {self.window} generations is at most {self.fraction:g} x that of the "
                f"first {self.window} generations since the training set changed")

    def window_means(self, new_samples: Sequence[float]) -> np.ndarray:
        """(k - window + 1,) means of every window of consecutive generations (empty if k < window)."""
        values = np.asarray(list(new_samples), dtype=float)
        if values.size < self.window:
            return np.zeros(0)
        return np.convolve(values, np.ones(self.window) / self.window, mode="valid")


def is_stable(new_samples: Sequence[float], criterion: StabilityCriterion = StabilityCriterion()) -> bool:
    """Whether a phase is stable now: its newest window is below the threshold.

    Parameters
    ----------
    new_samples : sequence of float, shape (k,)
        |S_n| of the phase's generations, oldest first.
    criterion : StabilityCriterion

    Returns
    -------
    bool
        False until the phase has ``2 * window`` generations (the newest window must not
        overlap the first); then whether the newest window's mean is at most ``fraction``
        times the first window's (a phase that starts with no new samples is stable when the
        newest window has none either).
    """
    means = criterion.window_means(new_samples)
    if means.size <= criterion.window:
        return False
    if means[0] == 0.0:
        return bool(means[-1] == 0.0)
    return bool(means[-1] <= criterion.fraction * means[0])


def first_stable(new_samples: Sequence[float], criterion: StabilityCriterion = StabilityCriterion()) -> int | None:
    """The first generation (1-based position in the phase) from which it stays stable, or None.

    The window starting there and every later window have a mean at most ``fraction`` times
    the first window's mean.
    """
    means = criterion.window_means(new_samples)
    if means.size == 0:
        return None
    below = means <= criterion.fraction * means[0] if means[0] > 0 else means == 0.0
    above = np.flatnonzero(~below)
    start = 0 if above.size == 0 else int(above[-1]) + 1
    return start + 1 if start < means.size else None
