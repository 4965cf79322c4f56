"""Planning time per grasp with the forest R, the kd-tree baseline and R*, on rivella and box.

Generation 0 as ``gmctl dream`` bootstraps it: the forest on 10^5 uniform C_free samples, the
kd-tree on another 10^5. R* is a forest on (code, r) of the experiences the forest and kd-tree
plans of seed 0 produce here (their valid grasps, 80 at most), marked as trained on both objects.
Each heuristic plans ``N_GRASPS`` grasps per object in one call (one search space: the caches warm
up as in ``gmctl plan -n N``), once per seed of ``SEEDS``, each call a new planner as a new
``gmctl plan`` is (the hierarchy and the top-level quality table come from the cache, as from the
store after an object's first plan). The times are per grasp over all calls, all attempts and the
realisation included. Several seeds, because one call's median depends on how many of its grasps
repeat an earlier one (a cached search and realisation, about 1 ms): seed 0 alone put box's
median at 7.5 ms where five seeds put it at 19 ms. Beside them: epsilon (the heuristic's
positioning error before post-optimisation, ``error_before_m``), the valid fraction, the time
split and the ranges of Q and R that set the default alpha.

The module runs unchanged against an older gmctl (``python -m bench --baseline DIR --same-bench``):
where that has no standardised R (``gmctl.heuristic.scaling``), the planner got the raw forest
and kd-tree, and so does the benchmark.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from bench.util import figure

N_SAMPLES = 100_000
N_GRASPS = 20
#: One planning call per seed and heuristic and object.
SEEDS = (0, 1, 2, 3, 4)
OBJECTS = ("rivella", "box")
TARGET_S = 0.05


def _generation_zero() -> Any:
    from gmctl.hand.collision import SelfCollisionChecker, sample_free
    from gmctl.heuristic.training import train_forest, train_kdtree

    try:
        from gmctl.heuristic.scaling import standardised
    except ImportError:   # an older gmctl (a baseline): its planner took R unscaled
        def standardised(heuristic: Any, _samples: Any) -> Any:
            return heuristic

    start = time.perf_counter()
    with SelfCollisionChecker() as checker:
        manifold = sample_free(N_SAMPLES, seed=0, checker=checker)
        baseline = sample_free(N_SAMPLES, seed=1, checker=checker)
    # R as the planner gets it from a generation: standardised (gmctl.heuristic.scaling)
    forest = standardised(train_forest(manifold, seed=0), manifold)
    kdtree = standardised(train_kdtree(baseline), sample_free(1000, seed=2))
    figure("generation 0 (2 x 1e5 samples, forest, kd-tree)", time.perf_counter() - start, "s")
    return manifold, forest, kdtree


def _rstar(records: Any, objects: Any) -> Any:
    """R* trained on the experiences the forest and kd-tree plans produced (their valid grasps)."""
    from gmctl.heuristic.forest import ProbabilisticForest
    from gmctl.heuristic.rstar import RStar
    from gmctl.heuristic.training import FOREST_SETTINGS, fingertip_codes

    valid = [r for r in records if r["valid"]]
    joints = np.array([r["joints"] for r in valid])
    X = np.column_stack([fingertip_codes(joints), [r["r"] for r in valid]])
    forest = ProbabilisticForest(random_state=0, **FOREST_SETTINGS).fit(X, joints)
    figure(f"R*: trained on {len(valid)} planned grasps (experiences)", len(valid), "")
    return RStar(forest, [obj.mesh_hash for obj in objects.values()], generation=0)


def _report(label: Any, records: Any, kind: Any, cpu: Any = None) -> None:
    times = np.array([r["time_s"] for r in records])
    figure(f"{label}: time per grasp, median", np.median(times), "s", f"< {TARGET_S} s")
    figure(f"{label}: time per grasp, p90", np.percentile(times, 90), "s")
    figure(f"{label}: time per grasp, p90 / median", np.percentile(times, 90) / np.median(times), "", "< 3")
    figure(f"{label}: valid fraction ({len(records)} grasps)", np.mean([r["valid"] for r in records]), "")
    figure(f"{label}: attempts per grasp, mean", np.mean([r["attempts"] for r in records]), "")
    figure(f"{label}: Q1, mean", np.mean([r["quality"] for r in records]), "")
    if kind != "rstar":
        figure(f"{label}: epsilon (error_before_m), mean", np.mean([r["error_before_m"] for r in records]), "m")
    figure(f"{label}: epsilon after post-optimisation, mean", np.mean([r["error_after_m"] for r in records]), "m")
    if cpu is not None:
        # CPU time says less about the other processes on a shared machine than time_s does
        figure(f"{label}: CPU time per grasp, median", np.median(cpu), "s")
        figure(f"{label}: CPU time per grasp, p90", np.percentile(cpu, 90), "s")
        figure(f"{label}: CPU time per grasp, p90 / median", np.percentile(cpu, 90) / np.median(cpu), "", "< 3")
    for part in ("search_s", "q1_s", "heuristic_s", "bound_s", "realise_s"):
        figure(f"{label}: split {part[:-2]}, mean per grasp", np.mean([r["timings"][part] for r in records]), "s")


def _timed(records: Any) -> Any:
    """The records of a plan iterator and the CPU time (s) each took."""
    out, cpu = [], []
    while True:
        start = time.process_time()
        try:
            out.append(next(records))
        except StopIteration:
            return out, np.array(cpu)
        cpu.append(time.process_time() - start)


def _alpha_ranges(objects: Any, trees: Any, forest: Any, kdtree: Any) -> None:
    """The Q and R spans over the top-level tables, and the alpha they imply."""
    from gmctl.planner.search import SearchSpace

    for name, obj in objects.items():
        for kind, heuristic in (("forest", forest), ("kdtree", kdtree)):
            space = SearchSpace.for_object(trees[name], obj, heuristic, kind)
            top = space.table((space.start_nodes,) * 3, bound_iterations=80)
            q = top.q_upper[top.valid]
            reach = top.reach[top.valid]
            q_span = np.percentile(q, 90) - np.percentile(q, 10)
            r_span = np.percentile(reach, 90) - np.percentile(reach, 10)
            figure(f"{name} {kind}: R span p10-p90", r_span, "")
            figure(f"{name} {kind}: implied alpha (Q span {q_span:.3f} / R span)", q_span / r_span, "")


def run() -> None:
    from gmctl.objects import load_object
    from gmctl.planner.hfts import build_hierarchy
    from gmctl.planner.plan import plan_grasps

    _, forest, kdtree = _generation_zero()
    objects = {name: load_object(name) for name in OBJECTS}
    trees = {}
    for name, obj in objects.items():
        start = time.perf_counter()
        trees[name] = build_hierarchy(obj)
        figure(f"{name}: HFTS build ({trees[name].n_nodes} nodes, cached after)", time.perf_counter() - start, "s")
    _alpha_ranges(objects, trees, forest, kdtree)

    cache = _TreeCache(trees)
    # warm up the process-wide pieces (pybullet scene and checker) and what the store keeps after
    # an object's first plan, outside the figures
    for obj in objects.values():
        list(plan_grasps(obj, forest, "forest", 1, seed=999, cache=cache))
    experiences = []
    for kind, heuristic in (("forest", forest), ("kdtree", kdtree)):
        for name, obj in objects.items():
            records, cpu = _planned(obj, heuristic, kind, cache)
            _report(f"{name} {kind}", records, kind, cpu)
            experiences += [r for r in records if r["seed"] == SEEDS[0]]
    rstar = _rstar(experiences, objects)
    for name, obj in objects.items():
        records, cpu = _planned(obj, rstar, "rstar", cache)
        _report(f"{name} rstar", records, "rstar", cpu)


def _planned(obj: Any, heuristic: Any, kind: str, cache: Any) -> tuple[list, np.ndarray]:
    """The records of one planning call per seed of ``SEEDS`` and the CPU time (s) of each grasp."""
    from gmctl.planner.plan import plan_grasps

    records, cpu = [], []
    for seed in SEEDS:
        some, times = _timed(plan_grasps(obj, heuristic, kind, N_GRASPS, seed=seed, generation=0, cache=cache))
        records += some
        cpu.append(times)
    return records, np.concatenate(cpu)


class _TreeCache:
    """Serves the hierarchies built above, as the store's cache does after the first plan."""

    def __init__(self, trees: Any) -> None:
        from gmctl.planner.hfts import HftsParams, hierarchy_key

        self.entries = {hierarchy_key(tree.meta["mesh_hash"], HftsParams()): (tree.to_arrays(), tree.meta)
                        for tree in trees.values()}

    def cache_get(self, key: Any) -> Any:
        return self.entries.get(key)

    def cache_put(self, key: Any, arrays: Any, meta: Any = None) -> None:
        self.entries[key] = (arrays, meta or {})


if __name__ == "__main__":
    run()
