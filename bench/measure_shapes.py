"""Physics success with the convex hull against the convex decomposition, on the same grasps.

``python -m bench.measure_shapes [STORE]``: for the jug, pybullet's mug (objects/mug.obj) and its
teddy (teddy2_VHACD_CHs.obj at the URDF's scale 0.1), plans ``N_GRASPS`` grasps with the store's
forest (free space, seed 0), executes them analytically, and runs the six-direction physics check
of every analytic success twice: the object's collision shape its convex hull, then its convex
parts. Prints one line per object (the figures of docs/physics-shapes.md).
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np
import pybullet_data

from gmctl.manifold.heuristics import load_heuristic
from gmctl.objects import load_object
from gmctl.planner.plan import plan_grasps
from gmctl.sim.decompose import SHAPE_HULL, ConvexParts, convex_parts, convexity
from gmctl.sim.execute import execute_grasp
from gmctl.sim.physics import physics_check
from gmctl.store import Store

N_GRASPS = 30
OBJECTS = (("jug", 1.0),
           (os.path.join(pybullet_data.getDataPath(), "objects", "mug.obj"), 1.0),
           (os.path.join(pybullet_data.getDataPath(), "teddy2_VHACD_CHs.obj"), 0.1))


def measure(obj: Any, heuristic: Any, store: Any, n: Any = N_GRASPS) -> Any:
    """(analytic successes, stable with the hull, stable with the parts, parts, reasons with the parts)."""
    parts = convex_parts(obj, cache=store)
    hull = ConvexParts([np.asarray(obj.mesh.convex_hull.vertices)], SHAPE_HULL, "hull", convexity(obj.mesh), 1.0)
    analytic = hull_ok = parts_ok = 0
    reasons = {}
    for record in plan_grasps(obj, heuristic, "forest", n, 0, cache=store, distinct=True):
        outcome = execute_grasp(record, obj)
        if not outcome.success:
            continue
        analytic += 1
        hull_ok += physics_check(obj, outcome.joints, outcome.pose, parts=hull).stable
        result = physics_check(obj, outcome.joints, outcome.pose, parts=parts)
        parts_ok += result.stable
        reasons[result.reason] = reasons.get(result.reason, 0) + 1
    return analytic, hull_ok, parts_ok, parts, reasons


def main(argv: Any) -> None:
    store = Store(argv[0] if argv else "store")
    loaded = load_heuristic(store, "forest", seed=0)
    heuristic, generation = loaded.model, loaded.generation
    print(f"forest of generation {generation}, {N_GRASPS} distinct grasps per object, free space, seed 0")
    for source, scale in OBJECTS:
        obj = load_object(source, scale=scale)
        analytic, hull_ok, parts_ok, parts, reasons = measure(obj, heuristic, store)
        print(f"{obj.name:18s} convexity {parts.convexity:.3f}  parts {len(parts.parts):2d} ({parts.method})  "
              f"analytic successes {analytic:2d}  physics stable: hull {hull_ok:2d}, parts {parts_ok:2d}  "
              f"(parts' reasons {reasons})", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
