"""Realising a grasp: time per grasp and fingertip error before/after post-optimisation.

Reachable random triples: a self-collision-free configuration, its fingertips moved by a random
rigid transform (contact normals = minus the pad normals). Two starts: the true configuration
perturbed by N(0, 0.15 rad), and the prediction of a forest R trained on 20,000 uniform C_free
samples (the heuristic's start, as the planner sees it).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from bench.util import figure, timeit

N_GRASPS = 200


def _cases(rng: Any, thetas: Any) -> Any:
    from gmctl.hand.kinematics import forward_kinematics

    cases = []
    for theta in thetas:
        rotation = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        translation = rng.normal(0.0, 0.2, 3)
        tips, pads = forward_kinematics(theta)
        cases.append((tips @ rotation.T + translation, -(pads @ rotation.T)))
    return cases


def _run_starts(label: Any, cases: Any, starts: Any, checker: Any) -> None:
    from gmctl.planner.realise import realise_grasp

    times, before, after, valid, nfev = [], [], [], [], []
    for (positions, normals), theta0 in zip(cases, starts, strict=True):
        start = time.perf_counter()
        result = realise_grasp(positions, normals, theta0, checker=checker)
        times.append(time.perf_counter() - start)
        before.append(result.error_before_m)
        after.append(result.error_after_m)
        valid.append(result.valid)
        nfev.append(result.nfev)
    times, before, after = np.array(times), np.array(before), np.array(after)
    figure(f"{label}: time per grasp, median", 1e3 * np.median(times), "ms", "a few ms")
    figure(f"{label}: time per grasp, 90th percentile", 1e3 * np.percentile(times, 90), "ms")
    figure(f"{label}: error before (epsilon), median", 1e3 * np.median(before), "mm")
    figure(f"{label}: error after, median", 1e3 * np.median(after), "mm")
    figure(f"{label}: error after, 90th percentile", 1e3 * np.percentile(after, 90), "mm", "< 2 mm")
    figure(f"{label}: share with error after < 0.1 mm", 100 * np.mean(after < 1e-4), "%")
    figure(f"{label}: share valid", 100 * np.mean(valid), "%")
    figure(f"{label}: residual evaluations, median", float(np.median(nfev)), "")


def run() -> None:
    from gmctl.grasp.code import grasp_code
    from gmctl.hand.collision import SelfCollisionChecker, sample_free
    from gmctl.hand.kinematics import forward_kinematics
    from gmctl.hand.model import LOWER, UPPER
    from gmctl.heuristic.forest import ProbabilisticForest
    from gmctl.objects import load_object
    from gmctl.planner.realise import object_collisions
    from gmctl.sim.scene import HandObjectScene

    rng = np.random.default_rng(0)
    with SelfCollisionChecker() as checker:
        truths = sample_free(N_GRASPS, seed=1, checker=checker)
        cases = _cases(rng, truths)
        perturbed = np.clip(truths + rng.normal(0.0, 0.15, truths.shape), LOWER, UPPER)
        _run_starts("perturbed start", cases, perturbed, checker)

        samples = sample_free(20000, seed=2, checker=checker)
        tips, pads = forward_kinematics(samples)
        forest = ProbabilisticForest(random_state=0).fit(grasp_code(tips, pads), samples)
        codes = np.array([grasp_code(p, n) for p, n in cases])
        predicted, _ = forest.predict(codes)
        _run_starts("forest start (20k samples)", cases, predicted, checker)

    with HandObjectScene(load_object("rivella")) as scene:
        joints = truths[0]
        pose = np.eye(4)
        pose[:3, 3] = (0.0, 0.0, -0.2)
        times = timeit(lambda: object_collisions(scene, joints, pose), repeat=50)
        figure("object check (rivella, scene query)", 1e3 * np.median(times), "ms")
        start = time.perf_counter()
        HandObjectScene(load_object("rivella")).close()
        figure("scene build (rivella)", 1e3 * (time.perf_counter() - start), "ms")


if __name__ == "__main__":
    run()
