"""Timing helpers shared by the benchmarks."""

import time
from typing import Callable

import numpy as np


def timeit(fn: Callable[[], object], repeat: int = 20, warmup: int = 2) -> np.ndarray:
    """Run ``fn`` ``warmup + repeat`` times; return the per-call times (s) of the last ``repeat``."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return np.array(times)


def figure(name: str, value: float, unit: str, target: str | None = None) -> None:
    """Print one figure, with its target beside it when there is one."""
    line = f"   {name:<56s} {value:>12.4g} {unit}"
    if target is not None:
        line += f"   (target {target})"
    print(line, flush=True)
