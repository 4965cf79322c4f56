"""Timing helpers shared by the benchmarks."""

import time

import numpy as np


def timeit(fn, repeat=20, warmup=2):
    """Run ``fn`` ``warmup + repeat`` times; return the per-call times (s) of the last ``repeat``."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return np.array(times)


def figure(name, value, unit, target=None) -> None:
    """Print one figure, with its target beside it when there is one."""
    line = f"   {name:<56s} {value:>12.4g} {unit}"
    if target is not None:
        line += f"   (target {target})"
    print(line, flush=True)
