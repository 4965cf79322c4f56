"""Ferrari-Canny Q1 per evaluation; grasp code and rigid fit throughput.

Targets are ratios to the baseline a8b8c91 measured back to back on the same machine
(``python -m bench --baseline /work/wt-base --repeat 3 quality``): one Q1 call at most a third of
the baseline's (issue 9), the batch no slower than at 88ec65e (0.09-0.13 x a8b8c91 with the load).
"""

import time
from typing import Any

import numpy as np

from bench.util import figure, timeit
from gmctl.grasp.code import grasp_code
from gmctl.grasp.pose import fit_rigid, positioning_error
from gmctl.grasp.quality import ferrari_canny, ferrari_canny_batch, force_closure_possible

RADIUS = 0.05


def _sphere_triples(count: Any, seed: Any) -> Any:
    """Force-closure-ish triples on a sphere: spread directions, normals tilted up to ~15 deg."""
    rng = np.random.default_rng(seed)
    base = 2 * np.pi * np.arange(3) / 3
    angles = base + rng.uniform(-0.6, 0.6, size=(count, 3))
    heights = rng.uniform(-0.5, 0.5, size=(count, 3))
    directions = np.stack([np.cos(angles), np.sin(angles), heights], axis=-1)
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    normals = directions + 0.25 * rng.normal(size=directions.shape)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    return RADIUS * directions, normals


def run() -> None:
    center = np.zeros(3)
    positions, normals = _sphere_triples(500, seed=0)
    # the first Q1 of a process loads the compiled kernel (once); the figures below are warm
    start = time.perf_counter()
    ferrari_canny(positions[0], normals[0], center, RADIUS)
    figure("Q1 first call of a process (loads the compiled kernel)", 1e3 * (time.perf_counter() - start), "ms")
    per_call = []
    for p, n in zip(positions, normals, strict=True):
        start = time.perf_counter()
        ferrari_canny(p, n, center, RADIUS)
        per_call.append(time.perf_counter() - start)
    per_call = np.array(per_call) * 1e3
    figure("Q1 single call, median (3 contacts x 8 edges)", np.median(per_call), "ms",
           "<= 0.33 x a8b8c91")
    figure("Q1 single call, 90th percentile", np.percentile(per_call, 90), "ms")

    batch_positions, batch_normals = _sphere_triples(2000, seed=1)
    start = time.perf_counter()
    q1 = ferrari_canny_batch(batch_positions, batch_normals, center, RADIUS)
    elapsed = time.perf_counter() - start
    figure("Q1 batch of 2000, per grasp", 1e3 * elapsed / len(q1), "ms", "no slower than at 88ec65e")
    figure("  share of force closure in that batch", 100 * np.mean(q1 > 0), "%")
    possible = force_closure_possible(batch_positions, batch_normals, center, RADIUS)
    figure("  share passing the necessary pre-check", 100 * np.mean(possible), "%")

    rng = np.random.default_rng(2)
    many_positions = rng.normal(size=(10_000, 3, 3))
    many_normals = rng.normal(size=(10_000, 3, 3))
    many_normals /= np.linalg.norm(many_normals, axis=-1, keepdims=True)
    seconds = np.median(timeit(lambda: grasp_code(many_positions, many_normals), repeat=10))
    figure("grasp_code, batch of 10^4", 1e3 * seconds, "ms")
    targets = many_positions + rng.normal(size=(10_000, 1, 3))
    seconds = np.median(timeit(lambda: fit_rigid(many_positions, targets), repeat=10))
    figure("fit_rigid, batch of 10^4", 1e3 * seconds, "ms")
    seconds = np.median(timeit(lambda: positioning_error(many_positions, targets), repeat=10))
    figure("positioning_error, batch of 10^4", 1e3 * seconds, "ms")
