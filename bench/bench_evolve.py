"""Generations of ``gmctl evolve`` at the sizes of ``make paper`` (the numbers its budget rests on).

Bootstraps a temporary store, then times three generations of the protocol (plan 2 x 20 grasps
with R, execute them, record, dream) at N_i = 10^5 (the balanced evolution) and at N_i = 2 x 10^4
(the Fig. 6 presets), split into planning, execution and dreaming; then one epsilon evaluation of
R on the eight evaluated objects with 10 grasps each (100 in ``make paper``: ten times this).
"""

import tempfile
import time

import numpy as np

from bench.util import figure
from gmctl.store import Store
from gmctl.workflow.evolve import Evolution, settings_for_preset

GENERATIONS = 3


def _generations(n_samples: int) -> list[dict]:
    with tempfile.TemporaryDirectory() as folder:
        store = Store(folder)
        start = time.perf_counter()
        Evolution(store, settings_for_preset("balanced", n_samples=n_samples, generations=0)).run()
        figure(f"bootstrap, N_i = {n_samples}", time.perf_counter() - start, "s")
        records = Evolution(store, settings_for_preset("balanced", n_samples=n_samples,
                                                      generations=GENERATIONS)).run()
        evaluation = settings_for_preset("balanced", n_samples=n_samples, generations=GENERATIONS,
                                         evaluate_every=GENERATIONS, evaluate_grasps=10)
        start = time.perf_counter()
        Evolution(store, evaluation).evaluate(GENERATIONS)
        figure("epsilon evaluation, 8 objects x 10 grasps (R; kd-tree once)", time.perf_counter() - start, "s")
    return records


def run() -> None:
    for n_samples, target in ((100_000, "make paper: 100 of them"), (20_000, "make paper: 300 of them")):
        records = _generations(n_samples)
        timings = {key: np.mean([r["timings_s"][key] for r in records]) for key in ("plan", "execute", "dream")}
        figure(f"one generation, N_i = {n_samples}, 2 x 20 grasps: total", sum(timings.values()), "s", target)
        for key, value in timings.items():
            figure(f"  {key}", value, "s")
