"""Cost of ``gmctl report --evaluate``: planning an evaluation cold, and reading it from the cache.

Generation 0 of a temporary store (2 x 20000 uniform C_free samples, the default forest).
One evaluation = 10 grasps with one heuristic on one object (the CLI's default --grasps);
a report on G generations and K objects costs about G x K forest evaluations + K kd-tree ones
the first time, and next to nothing afterwards (the cache). The per-grasp time is the planner's.
"""

from __future__ import annotations

import tempfile
import time

from bench.util import figure

N_SAMPLES = 20_000
GRASPS = 10
OBJECTS = ("rivella", "box", "ball")


def run() -> None:
    from gmctl.manifold.dream import bootstrap
    from gmctl.manifold.evolve import EvolutionParams
    from gmctl.report.evaluate import Evaluator, evaluate_generation
    from gmctl.store import Store

    with tempfile.TemporaryDirectory() as folder:
        store = Store(folder)
        with store.lock():
            bootstrap(store, EvolutionParams(n_samples=N_SAMPLES), seed=0)
        # the objects' HFTS hierarchies first, so the figures are the evaluation's own
        warm = Evaluator(store, 1, 99)
        evaluate_generation(store, 0, OBJECTS, evaluator=warm, heuristics=("kdtree",))

        start = time.perf_counter()
        records = evaluate_generation(store, 0, OBJECTS, GRASPS, seed=0)
        cold = time.perf_counter() - start
        start = time.perf_counter()
        evaluate_generation(store, 0, OBJECTS, GRASPS, seed=0)
        cached = time.perf_counter() - start

    n = len(records)
    figure(f"cold evaluation ({GRASPS} grasps, forest and kd-tree, {len(OBJECTS)} objects)", cold / n,
           "s / evaluation")
    figure("cached evaluation (the second report)", cached / n, "s / evaluation", "< 0.05")
    for kind in ("forest", "kdtree"):
        rows = [r for r in records if r["heuristic"] == kind]
        figure(f"{kind}: median planning time per grasp", sum(r["time_s"]["median"] for r in rows) / len(rows), "s")
        figure(f"{kind}: mean epsilon before post-optimisation", 1000 * sum(r["error_before_m"]["mean"]
                                                                           for r in rows) / len(rows), "mm")
        figure(f"{kind}: valid share", sum(r["valid_share"] for r in rows) / len(rows), "")
