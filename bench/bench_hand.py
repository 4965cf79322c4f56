"""Speed of the SDH model: forward kinematics, self-collision checks, C_free sampling."""

import time

import numpy as np

from bench.util import figure, timeit
from gmctl.hand.collision import SelfCollisionChecker, clearance, sample_free
from gmctl.hand.kinematics import forward_kinematics, link_segments
from gmctl.hand.model import LOWER, UPPER


def run() -> None:
    rng = np.random.default_rng(0)
    batch = rng.uniform(LOWER, UPPER, size=(100_000, 7))

    seconds = np.median(timeit(lambda: forward_kinematics(batch), repeat=5, warmup=1))
    figure("forward_kinematics, batch of 10^5", batch.shape[0] / seconds, "configurations/s")
    seconds = np.median(timeit(lambda: link_segments(batch), repeat=5, warmup=1))
    figure("link_segments, batch of 10^5", batch.shape[0] / seconds, "configurations/s")

    checks = batch[:20_000]
    seconds = np.median(timeit(lambda: clearance(checks), repeat=3, warmup=1))
    figure("numpy clearance (prefilter), batch of 2*10^4", checks.shape[0] / seconds, "configurations/s")

    with SelfCollisionChecker(prefilter=False) as exact:
        exact.pybullet_in_collision(checks[:100])
        start = time.perf_counter()
        colliding = exact.pybullet_in_collision(checks)
        seconds = time.perf_counter() - start
    figure("self-collision checks, pybullet only", checks.shape[0] / seconds, "checks/s")
    figure("fraction of uniform configurations colliding", colliding.mean(), "")

    with SelfCollisionChecker() as checker:
        checker.in_collision(checks[:100])
        checker.pybullet_checks = 0
        start = time.perf_counter()
        checker.in_collision(checks)
        seconds = time.perf_counter() - start
        figure("self-collision checks, numpy prefilter + pybullet", checks.shape[0] / seconds, "checks/s")
        figure("fraction sent to pybullet", checker.pybullet_checks / checks.shape[0], "")

        start = time.perf_counter()
        samples = sample_free(100_000, seed=0, checker=checker)
        seconds = time.perf_counter() - start
    assert samples.shape == (100_000, 7)
    figure("sample_free: 10^5 collision-free samples", seconds, "s", target="< 20 s")
