"""When the next dream runs: how many experiences it waits for (the presets of Fig. 4).

Fig. 4a, c, d dream every 40 experiences, 20 per object. Fig. 4b ("balanced-random") dreams
after n_r + n_b experiences, n_r and n_b drawn uniformly from [10, 30] (rivella and box).
:func:`experiences_to_wait_for` says, from the seed and the generation, how many experiences
of each object the next dream waits for, so an evolve loop (or cron) can follow the preset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gmctl.errors import InputError

#: Fourth word of the schedule's seed sequence, apart from the generation's other streams.
SCHEDULE_STREAM = 6133


@dataclass(frozen=True)
class DreamSchedule:
    """Experiences per object a dream waits for.

    Attributes
    ----------
    low, high : int
        Each object's count is drawn uniformly from [low, high] (inclusive); low == high: fixed.
    objects : int
        Objects the experiences are made on (the paper: 2, rivella and box).
    """

    low: int = 20
    high: int = 20
    objects: int = 2

    def validate(self) -> "DreamSchedule":
        """Check the bounds; return self. Raises InputError naming the bad one."""
        for name in ("low", "high", "objects"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise InputError(f"schedule {name} must be a whole number >= 1; got {value!r}")
        if self.high < self.low:
            raise InputError(f"schedule high ({self.high}) must be at least low ({self.low})")
        return self


#: The schedule of each preset of ``gmctl.manifold.evolve.PRESETS``.
SCHEDULES: dict[str, DreamSchedule] = {
    "balanced": DreamSchedule(),
    "balanced-random": DreamSchedule(10, 30),
    "aggressive": DreamSchedule(),
    "conservative": DreamSchedule(),
}


def experiences_to_wait_for(seed: int, generation: int, schedule: DreamSchedule | str = "balanced") -> np.ndarray:
    """How many experiences of each object the dream that makes ``generation`` waits for.

    Parameters
    ----------
    seed : int
        The evolution's seed.
    generation : int
        The generation the dream will write (>= 1).
    schedule : DreamSchedule or str
        A schedule or a preset name.

    Returns
    -------
    ndarray of int, shape (objects,)
        Per object (e.g. n_r, n_b); the dream waits for their sum. The same (seed, generation)
        always gives the same counts.

    Raises
    ------
    InputError
        An unknown preset name, a bad schedule, or generation < 1.
    """
    if isinstance(schedule, str):
        if schedule not in SCHEDULES:
            raise InputError(f"unknown preset {schedule!r}; choose from {', '.join(sorted(SCHEDULES))}")
        schedule = SCHEDULES[schedule]
    schedule.validate()
    if isinstance(generation, bool) or int(generation) != generation or generation < 1:
        raise InputError(f"generation must be a whole number >= 1; got {generation!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(generation), 0, SCHEDULE_STREAM]))
    return rng.integers(schedule.low, schedule.high + 1, schedule.objects).astype(np.int64)
