"""The dynamic check of ``gmctl execute --physics``: its speed, and how many grasps it keeps.

Grasps planned on box and rivella with a small forest (5 trees on 10^4 uniform C_free samples,
10 search iterations a level), executed analytically; the analytic successes are checked in
physics (6 directions x 0.5 s at 1/240 s, after a 0.25 s squeeze) at the default load (the
object's weight) and at 3 x and 10 x (BODex's) weight, to show how much margin they have.
"""

from __future__ import annotations

import time

import numpy as np

from bench.util import figure

OBJECTS = ("box", "rivella")
N_GRASPS = 20
N_SAMPLES = 10_000
LOADS = (1.0, 3.0, 10.0)


def run() -> None:
    from gmctl.hand.collision import sample_free
    from gmctl.heuristic.training import train_forest
    from gmctl.objects import load_object
    from gmctl.planner.plan import plan_grasps
    from gmctl.sim.execute import execute_grasp
    from gmctl.sim.physics import physics_check

    forest = train_forest(sample_free(N_SAMPLES, seed=0), seed=0,
                          settings={"n_trees": 5, "max_depth": 8, "min_samples_split": 20})
    seconds, kept_by_load = [], {load: [] for load in LOADS}
    for name in OBJECTS:
        obj = load_object(name)
        records = [r for r in plan_grasps(obj, forest, "forest", N_GRASPS, seed=1, iterations=10) if r["valid"]]
        outcomes = [execute_grasp(r, obj) for r in records]
        good = [o for o in outcomes if o.success]
        figure(f"{name}: analytic successes of {len(records)} valid planned grasps", len(good), "")
        for load in LOADS:
            results = []
            for outcome in good:
                start = time.perf_counter()
                results.append(physics_check(obj, outcome.joints, outcome.pose, load_factor=load))
                seconds.append(time.perf_counter() - start)
            kept = [r.stable for r in results]
            kept_by_load[load] += kept
            reasons = {}
            for r in results:
                if r.reason:
                    reasons[r.reason] = reasons.get(r.reason, 0) + 1
            figure(f"{name}: share physics keeps, load {load:g} x weight", float(np.mean(kept or [np.nan])), "")
            for reason, count in sorted(reasons.items()):
                figure(f"  {name}, {load:g} x weight: {reason}", count, "grasps")
        if good:
            mean = np.mean([physics_check(obj, o.joints, o.pose).max_displacement_m for o in good])
            figure(f"{name}: mean largest displacement at 1 x weight", mean * 1000, "mm")
    for load in LOADS:
        figure(f"all: share physics keeps, load {load:g} x weight", float(np.mean(kept_by_load[load] or [np.nan])),
               "")
    figure("physics checks per second", 1.0 / float(np.mean(seconds)), "1/s", ">= 2")
    figure("time per physics check, p90", float(np.percentile(seconds, 90)), "s", "< 1")
