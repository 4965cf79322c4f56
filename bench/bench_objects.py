"""Objects: building the catalogue, loading meshes, sampling surface points."""

import tempfile
from pathlib import Path

import numpy as np

from bench.util import figure, timeit
from gmctl.objects import load_object, surface_points
from gmctl.objects.catalogue import SPECS


def run() -> None:
    build = timeit(lambda: [spec.build() for spec in SPECS.values()], repeat=3, warmup=1)
    figure("build all 12 built-in meshes (uncached)", 1e3 * np.median(build), "ms", "< 1000 ms")
    jug = timeit(lambda: SPECS["jug"].build(), repeat=5, warmup=1)
    figure("build the jug (stitched handle)", 1e3 * np.median(jug), "ms")
    cached = timeit(lambda: load_object("jug"), repeat=20)
    figure("load_object('jug') from the cache", 1e3 * np.median(cached), "ms", "< 20 ms")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "rivella_big.stl"
        load_object("rivella_big").mesh.export(str(path))
        user = timeit(lambda: load_object(path), repeat=10)
        figure("load_object(STL, 1536 faces) with checks", 1e3 * np.median(user), "ms", "< 50 ms")
    obj = load_object("jug")
    sample = timeit(lambda: surface_points(obj, 100_000, seed=0), repeat=10)
    figure("surface_points(jug, 1e5)", 1e3 * np.median(sample), "ms", "< 50 ms")
    figure("surface points per second", 1e5 / np.median(sample), "1/s")
