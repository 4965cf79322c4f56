"""How many processes grow a forest: one for small sets, one per CPU (up to the trees) for large."""

import os

from gmctl.heuristic.training import PARALLEL_MIN_SAMPLES, fit_jobs


def test_small_training_sets_stay_in_this_process():
    assert fit_jobs(3000, 10) == 1
    assert fit_jobs(PARALLEL_MIN_SAMPLES - 1, 10) == 1


def test_large_training_sets_use_every_cpu_up_to_the_trees():
    cpus = os.cpu_count() or 1
    assert fit_jobs(100_000, 10) == min(10, cpus)
    assert fit_jobs(100_000, 1) == 1
