"""Speed of ``gmctl execute``'s core: executing planned grasps kinematically in pybullet.

Planned-like grasps: a few grasps per object planned by the HFTS planner with the kd-tree
baseline on 3000 uniform C_free samples (10 iterations a level, to keep the set-up short), then
executed again and again (open, close until contact, judge). Also the worst case of closing: a
grasp in thin air, every finger travelling to its limit.
"""

from typing import Any

import numpy as np

from bench.util import figure, timeit
from gmctl.grasp.code import grasp_code
from gmctl.hand.collision import sample_free
from gmctl.hand.kinematics import forward_kinematics
from gmctl.heuristic.kdtree import KdTreeHeuristic
from gmctl.objects import load_object
from gmctl.planner.plan import plan_grasps
from gmctl.sim.execute import execute_grasp
from gmctl.sim.scene import get_scene

OBJECTS = ("box", "ball", "rivella")
GRASPS_PER_OBJECT = 4


def planned_grasps(name: Any, heuristic: Any, n: Any = GRASPS_PER_OBJECT, seed: int = 1) -> Any:
    """Valid grasp records planned on a built-in object."""
    obj = load_object(name)
    records = [r for r in plan_grasps(obj, heuristic, "kdtree", n, seed, iterations=10) if r["valid"]]
    return obj, records


def run() -> None:
    joints = sample_free(3000, seed=0)
    heuristic = KdTreeHeuristic().fit(grasp_code(*forward_kinematics(joints)), joints)
    rates, outcomes = [], []
    for name in OBJECTS:
        obj, records = planned_grasps(name, heuristic)
        scene = get_scene(obj)
        if not records:
            continue
        per_object = [execute_grasp(r, obj, scene) for r in records]
        outcomes += per_object

        def all_grasps(records: Any = records, obj: Any = obj, scene: Any = scene) -> None:   # this object's, bound now
            for record in records:
                execute_grasp(record, obj, scene)

        seconds = timeit(all_grasps, repeat=3, warmup=1).mean() / len(records)
        rates.append(1.0 / seconds)
        figure(f"executions per second, {name} ({len(records)} planned grasps)", 1.0 / seconds, "1/s", ">= 20")
        figure(f"  kinematic steps per execution, {name}", np.mean([o.steps for o in per_object]), "steps")
    figure("executions per second, all objects (mean)", float(np.mean(rates)), "1/s", ">= 20")
    figure("success rate of valid planned grasps", np.mean([o.success for o in outcomes]), "")
    figure("mean Q1 at the reached contacts (successes)",
           float(np.mean([o.quality for o in outcomes if o.success] or [np.nan])), "")

    # worst case: thin air, every finger closes to its limit
    obj, records = planned_grasps("box", heuristic, n=1)
    far = dict(records[0])
    pose = np.array(far["pose"])
    pose[:3, 3] += [0.0, 0.0, 1.0]
    far["pose"] = pose.tolist()
    scene = get_scene(obj)
    seconds = timeit(lambda: execute_grasp(far, obj, scene), repeat=5, warmup=1).mean()
    figure("grasp in thin air (no_contact), time per execution", seconds * 1000, "ms")
