"""Planning on many objects in one call: grasps per second with 1 process against 2 (``--jobs``).

20 meshes: the catalogue's objects (all but the large rivella_big and disk), each scaled by a
factor in [0.8, 1.2] and its vertices perturbed by up to 1 mm (a fixed seed), exported as STL
to a temporary folder. A store with a small generation 0 (10^4 samples) is made first; then
``plan_objects`` plans 5 grasps on each mesh (forest, 20 iterations a level) with jobs = 1 and
jobs = 2, HFTS caches warmed by a first pass so both measure planning alone.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from bench.util import figure
from gmctl.manifold.dream import bootstrap
from gmctl.manifold.evolve import EvolutionParams
from gmctl.objects import builtin_names, load_object
from gmctl.store import Store
from gmctl.workflow.plan_many import ObjectSpec, PlanSettings, plan_objects

N_MESHES = 20
N_GRASPS = 5
N_SAMPLES = 10_000
SKIP = ("rivella_big", "disk")


def make_meshes(folder: Path, count: int = N_MESHES, seed: int = 0) -> list[ObjectSpec]:
    """``count`` scaled and perturbed catalogue objects as STL files in ``folder``."""
    rng = np.random.default_rng(seed)
    names = [name for name in builtin_names() if name not in SKIP]
    specs = []
    for i in range(count):
        mesh = load_object(names[i % len(names)]).mesh.copy()
        mesh.apply_scale(rng.uniform(0.8, 1.2))
        mesh.vertices = mesh.vertices + rng.uniform(-1e-3, 1e-3, size=mesh.vertices.shape)
        path = folder / f"{names[i % len(names)]}_{i:02d}.stl"
        mesh.export(path)
        specs.append(ObjectSpec(str(path)))
    return specs


def run() -> None:
    with tempfile.TemporaryDirectory(prefix="gmctl-bench-many-") as folder:
        folder = Path(folder)
        store = Store(folder / "store")
        with store.lock(timeout=0):
            bootstrap(store, EvolutionParams(n_samples=N_SAMPLES), seed=0)
        specs = make_meshes(folder)
        settings = PlanSettings(count=N_GRASPS, iterations=20)
        list(plan_objects(specs, store.root, settings, jobs=1))   # warm the HFTS caches
        rates = {}
        for jobs in (1, 2):
            started = time.perf_counter()
            records = list(plan_objects(specs, store.root, settings, jobs=jobs))
            rates[jobs] = len(records) / (time.perf_counter() - started)
            figure(f"plan {N_MESHES} meshes x {N_GRASPS} grasps, --jobs {jobs}", rates[jobs], "grasps/s")
        figure("speed-up of --jobs 2 over --jobs 1", rates[2] / rates[1], "x", target="about 2 on 2 free cores")
