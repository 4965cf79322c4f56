"""Training sets and held-out accuracy of the reachability heuristics.

The training set of R is T = {(C(F(Theta)), Theta) : Theta in M_M} (paper Eq. 7);
R* adds r, the distance of the contacts' centre from the object's centre of mass
(Eq. 12). Accuracy is measured as the paper measures the heuristic: the fingertip
positioning error epsilon of the predicted configuration after the best rigid fit.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from gmctl.grasp.code import grasp_code
from gmctl.grasp.pose import positioning_error
from gmctl.hand.kinematics import forward_kinematics
from gmctl.heuristic.forest import ProbabilisticForest
from gmctl.heuristic.kdtree import KdTreeHeuristic

if TYPE_CHECKING:  # annotations only
    from gmctl.heuristic.base import Heuristic

#: The paper's forest settings (Sec. IV): T = 10 trees, depth 10, 20 samples to split.
FOREST_SETTINGS = {"n_trees": 10, "max_depth": 10, "min_samples_split": 20}
#: Bootstrap draws per tree (issue 9): 0.5 N, at most 25 000. On 10^5 uniform samples the draws
#: cut the CPU to grow the forest 2.1x (0.25 N: 3.45 s against 7.27 s with N draws; 0.5 N: 4.95 s)
#: at the same held-out error (10.70 and 10.73 mm against 10.76 mm). On the 4000-sample stores of
#: tests/test_reach_scale.py 0.25 N widened the standardised R's spread over an object's table 2-3x
#: relative to Q's (alpha would mean another balance); 0.5 N kept it within the test's factor 2.
TREE_FRACTION, TREE_DRAWS = 0.5, 25_000
#: Training sets at least this large grow their trees in parallel processes (joblib), one per
#: CPU up to the number of trees; smaller ones in this process, where starting the workers
#: would cost more than it saves. The forest does not depend on it.
PARALLEL_MIN_SAMPLES = 20_000
#: Configurations held out of a generation's training set for its accuracy figures.
HOLDOUT_SIZE = 1000


def fingertip_codes(joints: npt.ArrayLike) -> np.ndarray:
    """Grasp codes of hand configurations.

    Parameters
    ----------
    joints : array_like, shape (N, 7)

    Returns
    -------
    ndarray, shape (N, 6)
        C(F(Theta)) for each configuration (paper Eq. 1).
    """
    positions, normals = forward_kinematics(np.asarray(joints, dtype=float))
    return grasp_code(positions, normals)


def split_holdout(samples: npt.ArrayLike, size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Split manifold samples into a training set and a held-out set.

    Parameters
    ----------
    samples : ndarray, shape (N, 7)
    size : int
        Held-out rows (at most N // 10, so small test stores still train on most samples).
    rng : numpy.random.Generator

    Returns
    -------
    train : ndarray, shape (N - h, 7)
    holdout : ndarray, shape (h, 7)
    """
    samples = np.asarray(samples, dtype=float)
    size = int(min(size, samples.shape[0] // 10))
    order = rng.permutation(samples.shape[0])
    return samples[np.sort(order[size:])], samples[np.sort(order[:size])]


def train_forest(samples: np.ndarray, seed: int, settings: dict | None = None) -> ProbabilisticForest:
    """Train the forest R on manifold samples (Eq. 7).

    Parameters
    ----------
    samples : ndarray, shape (N, 7)
    seed : int
    settings : dict, optional
        ``n_trees``, ``max_depth``, ``min_samples_split`` (default :data:`FOREST_SETTINGS`), and
        ``n_jobs`` (default :func:`fit_jobs`).

    Returns
    -------
    ProbabilisticForest
        Fitted, mapping codes (6,) to configurations (7,).
    """
    settings = dict(FOREST_SETTINGS, **(settings or {}))
    if "max_samples" not in settings:
        settings["max_samples"] = min(TREE_FRACTION, TREE_DRAWS / max(len(samples), 1))
    if "n_jobs" not in settings:
        settings["n_jobs"] = fit_jobs(len(samples), settings["n_trees"])
    forest = ProbabilisticForest(random_state=seed, **settings)
    return forest.fit(fingertip_codes(samples), np.asarray(samples, dtype=float))


def fit_jobs(n_samples: int, n_trees: int) -> int:
    """Processes to grow a forest of ``n_trees`` on ``n_samples`` with (see PARALLEL_MIN_SAMPLES)."""
    if n_samples < PARALLEL_MIN_SAMPLES:
        return 1
    return max(1, min(int(n_trees), os.cpu_count() or 1))


def train_kdtree(samples: npt.ArrayLike) -> KdTreeHeuristic:
    """The kd-tree baseline of ref. [14] on (uniform) configurations.

    Parameters
    ----------
    samples : ndarray, shape (N, 7)

    Returns
    -------
    KdTreeHeuristic
    """
    return KdTreeHeuristic().fit(fingertip_codes(samples), np.asarray(samples, dtype=float))


def holdout_error(heuristic: Heuristic, holdout: np.ndarray) -> float:
    """Mean fingertip positioning error of a heuristic on held-out configurations.

    For each held-out Theta, the heuristic predicts Theta_gamma from C(F(Theta));
    the error is the mean distance of F(Theta_gamma)'s fingertips to F(Theta)'s
    after the best rigid fit (the paper's epsilon, before post-optimisation).

    Parameters
    ----------
    heuristic : object with ``predict(codes (N, 6)) -> (theta (N, 7), reach (N,))``
    holdout : ndarray, shape (H, 7)

    Returns
    -------
    float
        Mean error in metres (NaN for an empty hold-out set).
    """
    holdout = np.asarray(holdout, dtype=float)
    if holdout.shape[0] == 0:
        return float("nan")
    target, target_normals = forward_kinematics(holdout)
    predicted, _ = heuristic.predict(grasp_code(target, target_normals))
    reached, _ = forward_kinematics(predicted)
    return float(np.mean(positioning_error(reached, target)))
