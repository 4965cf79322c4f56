"""One dreaming step end to end at the paper's size: N_i = 10^5, |M_E| = 40.

Bootstraps a temporary store (generation 0), imports 40 experiences in two clusters
(like 20 grasps on each of two objects) and times ``gmctl.manifold.dream.dream``,
split into GMM/BIC, sampling S_n, resampling, forest training and the held-out
errors. The paper took 5-10 min per generation; our target is under 30 s.

Two dreams: the first, from the uniform generation 0, has no parent mixture, so BIC
scans every m cold (as every generation does at a full scan, every 10th); the second
is a typical generation: EM warm-started from the parent's mixture at m - 1 .. m + 1.
The figure "evolution step ... total" is the typical (second) one: a8b8c91 scanned
every m cold in every generation, so its figure stands for any of its steps.
"""

import tempfile
import time
from typing import Any

import numpy as np

from bench.util import figure
from gmctl.hand.collision import SelfCollisionChecker, sample_free
from gmctl.heuristic.training import fingertip_codes
from gmctl.manifold.dream import bootstrap, dream
from gmctl.manifold.evolve import EvolutionParams
from gmctl.store import Store


def _experiences(n: int = 40, seed: int = 0) -> Any:
    # two grasp-like clusters of collision-free configurations
    with SelfCollisionChecker() as checker:
        centres = sample_free(2, seed=seed, checker=checker)
        rng = np.random.default_rng(seed)
        joints = []
        while len(joints) < n:
            candidate = centres[len(joints) % 2] + rng.normal(0, 0.05, 7)
            candidate = np.clip(candidate, [0] + [-1.5] * 6, [1.5] * 7)
            if not checker.in_collision(candidate[None])[0]:
                joints.append(candidate)
    joints = np.array(joints)
    return {"joints": joints, "object": np.where(np.arange(n) % 2, "box", "rivella"),
            "code": fingertip_codes(joints), "r": np.full(n, 0.01)}


def run() -> None:
    params = EvolutionParams(n_samples=100_000)
    with tempfile.TemporaryDirectory() as folder:
        store = Store(folder)
        with store.lock():
            start = time.perf_counter()
            boot = bootstrap(store, params, seed=0)
            figure("bootstrap (2 x 10^5 C_free samples, forest, write)", time.perf_counter() - start, "s")
            figure("  of which sampling", boot.timings_s["sampling"], "s")
            figure("  of which forest training", boot.timings_s["forest"], "s")
            store.add_experiences(_experiences(), source="import")
            start = time.perf_counter()
            first = dream(store, params, seed=0)
            first_total = time.perf_counter() - start
            store.add_experiences(_experiences(seed=1), source="import")
            start = time.perf_counter()
            summary = dream(store, params, seed=0)
            total = time.perf_counter() - start
    figure("first step (full BIC scan, no parent): total", first_total, "s")
    figure("  its GMM/BIC (Alg. 2) and Eq. 6", first.timings_s.get("gmm", float("nan")), "s")
    figure("  its forest R training", first.timings_s.get("forest", float("nan")), "s")
    t = summary.timings_s
    figure("evolution step, N_i = 10^5, |M_E| = 40: total", total, "s", "< 30 s")
    figure("  GMM/BIC (Alg. 2) and Eq. 6", t.get("gmm", float("nan")), "s")
    figure("  sampling S_n around the experiences", t.get("sampling", float("nan")), "s")
    figure("  resampling N_i from S_n and M_M", t.get("resample", float("nan")), "s")
    figure("  forest R training (10 trees, depth 10)", t.get("forest", float("nan")), "s")
    figure("  held-out errors (R and kd-tree)", t.get("holdout", float("nan")), "s")
    figure("  write the generation file", t.get("write", float("nan")), "s")
    figure("|S_n| new samples", summary.new_samples, "")
    figure("GMM components chosen by BIC", summary.components, "")
