"""Speed of the reachability heuristics: forest fit and prediction, kd-tree build and query.

The data are synthetic but shaped like the real training set of R: 10^5 joint vectors in
[-1.5, 1.5]^7 and, as inputs, a smooth nonlinear 6-D function of them (three "distances" and
three "normal differences"), so the forest maps 6 -> 7 as in Sec. III-C.
"""

import time
from typing import Any

import numpy as np

from bench.util import figure, timeit
from gmctl.heuristic.forest import ProbabilisticForest
from gmctl.heuristic.kdtree import KdTreeHeuristic

N_SAMPLES = 100_000
BATCH_SIZES = (1, 16, 160, 1000)


def synthetic_training_set(n: Any = N_SAMPLES, seed: int = 0) -> Any:
    """Joints (n, 7) uniform in [-1.5, 1.5]^7 and a smooth code-like function of them (n, 6)."""
    rng = np.random.default_rng(seed)
    joints = rng.uniform(-1.5, 1.5, size=(n, 7))
    mix = rng.normal(size=(7, 6)) / np.sqrt(7)
    angles = joints @ mix
    distances = 0.05 + 0.04 * np.abs(np.sin(angles[:, :3]) + 0.3 * np.cos(joints[:, :3]))
    normals = 2.0 * np.abs(np.sin(0.5 * (angles[:, 3:] + joints[:, 4:7] * joints[:, :3])))
    return np.hstack([distances, normals]), joints


def run() -> None:
    codes, joints = synthetic_training_set()
    queries = codes[np.random.default_rng(1).choice(len(codes), 1000, replace=False)]

    start, cpu_start = time.perf_counter(), time.process_time()
    forest = ProbabilisticForest(random_state=0).fit(codes, joints)
    figure("forest fit, 10 trees, 1e5 x (6 -> 7), 1 process", time.perf_counter() - start, "s",
           "< 10 s")
    # CPU time says less about what other processes on the machine are doing.
    figure("forest fit, 1 process, CPU time", time.process_time() - cpu_start, "s")
    figure("forest nodes (all trees)", forest.node_feature_.shape[0], "")
    figure("forest leaves (all trees)", forest.leaf_weights_.shape[0], "")
    start = time.perf_counter()
    ProbabilisticForest(random_state=0, n_jobs=2).fit(codes, joints)
    figure("forest fit, 10 trees, 1e5 x (6 -> 7), 2 processes", time.perf_counter() - start, "s",
           "< 10 s")
    for size in BATCH_SIZES:
        batch = queries[:size]
        seconds = np.median(timeit(lambda batch=batch: forest.predict(batch), repeat=30 if size < 1000 else 10))
        figure(f"forest predict, batch of {size}", seconds * 1e3, "ms",
               "a few ms" if size == 1000 else None)
        figure(f"forest predict per query, batch of {size}", seconds / size * 1e6, "us")

    start = time.perf_counter()
    kdtree = KdTreeHeuristic().fit(codes, joints)
    figure("kd-tree build, 1e5 codes", (time.perf_counter() - start) * 1e3, "ms")
    for size in BATCH_SIZES:
        batch = queries[:size]
        seconds = np.median(timeit(lambda batch=batch: kdtree.predict(batch), repeat=30))
        figure(f"kd-tree query, batch of {size}", seconds * 1e3, "ms")
