"""Speed of the HDF5 store: writing and reading generations, experience batches, verify, the lock."""

import tempfile
import time
from typing import Any

import numpy as np

from bench.util import figure, timeit
from gmctl.store import GenerationData, Store

N_SAMPLES = 100_000  # a large manifold (the paper's N_i is of this order after a few dreams)


def _generation(rng: Any, parent: Any, n: Any = N_SAMPLES, n_exp: int = 40) -> Any:
    return GenerationData(
        samples=rng.uniform(-1.5, 1.5, (n, 7)),
        forest_arrays={f"tree{t}/{k}": rng.normal(size=2000) for t in range(10) for k in ("a", "b")},
        holdout=rng.uniform(-1, 1, (1000, 7)), seed=0, parent=parent, params={"beta": 1.0},
        gmm=None if parent < 0 else {"weights": np.full(8, 1 / 8), "means": rng.normal(size=(8, 7)),
                                     "covariances": np.tile(np.eye(7), (8, 1, 1))},
        n_r=np.zeros(n_exp if parent >= 0 else 0, dtype=int),
        experience_joints=rng.normal(size=(n_exp if parent >= 0 else 0, 7)), stats={"new_samples": 0})


def run() -> None:
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as root:
        store = Store(root)
        times = []
        with store.lock():
            for parent in range(-1, 9):
                data = _generation(rng, parent)
                start = time.perf_counter()
                store.write_generation(data)
                times.append(time.perf_counter() - start)
        size_mb = (N_SAMPLES * 7 * 8 + 20 * 2000 * 8) / 1e6
        figure("write_generation, 100k samples (+ forest, digest, fsync)", np.median(times), "s", "< 0.5 s")
        figure("write throughput", size_mb / np.median(times), "MB/s")
        figure("generations() listing 10 generations", np.median(timeit(store.generations, 10, 1)) * 1e3,
               "ms", "< 50 ms")
        figure("latest_generation().samples (100k x 7)",
               np.median(timeit(lambda: store.latest_generation().samples, 10, 1)) * 1e3, "ms")

        arrays = {"joints": rng.uniform(-1, 1, (40, 7)), "object": "box", "code": rng.random((40, 6))}
        add_times = timeit(lambda: store.add_experiences(arrays), 50, 2)
        figure("add_experiences, one batch of 40 (two fsyncs)", np.median(add_times) * 1e3, "ms", "< 50 ms")
        figure("pending_batches() with 52 batches, 10 generations",
               np.median(timeit(store.pending_batches, 10, 1)) * 1e3, "ms")
        load_s = np.median(timeit(store.load_experiences, 5, 1))
        figure("load_experiences() of 52 batches (2080 rows)", load_s * 1e3, "ms")
        figure("load_experiences() per batch", load_s / 52 * 1e3, "ms", "< 10 ms")

        start = time.perf_counter()
        report = store.verify()
        elapsed = time.perf_counter() - start
        assert report.sound
        figure("verify (10 generations of 5.9 MB, 52 batches)", elapsed, "s", "< 2 s")

        def lock_cycle() -> None:
            with store.lock():
                pass

        figure("lock acquire + release", np.median(timeit(lock_cycle, 50, 2)) * 1e6, "us")
