"""Planning grasps on an object: HFTS search, realisation, re-planning, grasp records.

``plan_grasps`` yields one ``gmctl.grasp/1`` record (``schemas/gmctl.grasp.v1.json``) per grasp:
for grasp k it searches the object's HFTS (``search.py``) from a random start, realises the
contacts with the heuristic's hand configuration (``realise.py``: hand pose, post-optimisation,
validity) and, while the realisation is invalid, re-plans from a new random start, up to
``attempts`` times. The record says how many attempts were needed; when none was valid it is the
attempt whose fingertips came closest (``valid`` false, ``reason`` why).

Grasp k draws from its own generator, ``SeedSequence(seed, spawn_key=(k,))``, so grasp k is the
same whatever n. The search's caches (Q1 per contact triple, evaluated level tables) are shared by
the n grasps of one call: they change the time, never the grasps.

Two options wrap the search and the realisation without changing them:

- ``distinct=True``: no two records of a call share a contact triple (the three HFTS leaves,
  in any finger order). A search that lands on a triple already returned counts as an attempt
  and is re-planned; a grasp whose every attempt was a repeat is dropped and grasp k + 1 is
  planned instead, up to ``DISTINCT_EXTRA_FACTOR`` x n grasp indices in all. Fewer than n
  records then means fewer distinct grasps were found (record ``index`` keeps k, so the same
  seed still gives the same grasps).
- ``support`` (:class:`gmctl.sim.support.Support`): the object rests on a table. The hierarchy
  is built from the surface points at least ``MIN_CONTACT_HEIGHT`` above the table (a fingertip
  lower down would touch it; cached per support pose), and a realisation whose hand comes
  within the clearance of the table is invalid (``table_collision``). Such a grasp is first
  tried with finger1 and finger2 swapped (:func:`mirrored`: the hand on the other side of the
  contacts, e.g. from above instead of from below the table), then re-planned like any invalid
  one. Records carry ``support`` (null in free space).
- ``region`` (:class:`gmctl.planner.region.ContactRegion`): a box and/or ball in the object
  frame; all three contacts lie in it (the hierarchy is built from the surface inside it), or
  at least one or one finger's (the search space takes only such triples). Records carry
  ``region`` (null: the whole surface).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Iterator

import numpy as np

from gmctl.errors import InputError, PlanningError
from gmctl.grasp.code import grasp_code
from gmctl.grasp.quality import ferrari_canny
from gmctl.grasp.reasons import FailureReason, reason_text
from gmctl.hand.kinematics import LINK_RADIUS
from gmctl.hand.model import JOINT_NAMES
from gmctl.objects.reference import object_reference
from gmctl.planner.hfts import HftsParams, load_or_build_hierarchy
from gmctl.planner.realise import PLANNER_RESTART_REASONS, realise_grasp
from gmctl.planner.region import ContactRegion, region_search_space, requiring_region, restrict_hierarchy
from gmctl.planner.search import DEFAULT_ATTEMPTS, DEFAULT_ITERATIONS, SearchSpace, check_kind, search_grasp
from gmctl.rotations import quaternion_xyzw
from gmctl.sim.scene import get_scene
from gmctl.sim.support import DEFAULT_CLEARANCE, hand_table_collisions

GRASP_SCHEMA = "gmctl.grasp/1"
#: With a support, contacts lie at least this high (m) above the table: a fingertip's radius
#: (the distal capsule's) plus the default clearance.
MIN_CONTACT_HEIGHT = LINK_RADIUS + DEFAULT_CLEARANCE
#: With ``distinct``, at most this many times n grasp indices are tried for n distinct grasps.
DISTINCT_EXTRA_FACTOR = 3


def grasp_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of grasp ``index`` of a command run with ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index),)))


def _check_arguments(n, seed, iterations, attempts):
    for name, value, smallest in (("n", n, 0), ("seed", seed, 0), ("iterations", iterations, 0),
                                  ("attempts", attempts, 1)):
        if isinstance(value, bool) or int(value) != value or value < smallest:
            raise InputError(f"{name} must be an integer >= {smallest}, got {value!r}")


def _finite(value):
    """A float for JSON (None for NaN / infinity, which JSON cannot carry)."""
    value = float(value)
    return value if np.isfinite(value) else None


def plan_grasps(obj, heuristic, kind: str, n: int, seed: int, alpha: float | None = None,
                iterations: int = DEFAULT_ITERATIONS, attempts: int = DEFAULT_ATTEMPTS, generation: int = -1,
                cache=None, *, params: HftsParams = HftsParams(), realise=None, scene=None,
                checker=None, distinct: bool = False, support=None,
                region: ContactRegion | None = None) -> Iterator[dict]:
    """Plan ``n`` grasps on an object: an iterator of ``gmctl.grasp/1`` records, one per grasp.

    Parameters
    ----------
    obj : gmctl.objects.GraspObject
    heuristic : object
        ``predict(X (K, p)) -> theta (K, 7), reach (K,)``: the forest R, the kd-tree baseline
        (p = 6, the grasp code) or R* (p = 7, code and r).
    kind : {"forest", "kdtree", "rstar"}
        Which one ``heuristic`` is: sets the objective (Q + alpha R, or R* alone) and the input.
    n : int
        Number of grasps.
    seed : int
        Command seed (>= 0); grasp k uses ``SeedSequence(seed, spawn_key=(k,))``.
    alpha : float, optional
        Weight of R in Gamma = Q + alpha R (default per heuristic,
        :data:`gmctl.planner.search.DEFAULT_ALPHA`; unused for ``rstar``).
    iterations : int
        Hill-climbing iterations per HFTS level (40, the paper's value).
    attempts : int
        Searches per grasp until one realises validly.
    generation : int
        Generation the heuristic belongs to (recorded; -1 when it is not from a store).
    cache : object with ``cache_get`` / ``cache_put``, optional
        Where the object's HFTS is cached (a ``gmctl.store.Store``); None builds it.
    params : HftsParams
        Parameters of the hierarchy.
    realise : callable, optional
        ``realise(positions, normals, theta0, obj, rng=...) -> Realisation``; default
        :func:`gmctl.planner.realise.realise_grasp` (with ``scene`` and ``checker`` passed on).
    scene, checker : optional
        Passed to the default ``realise_grasp``.
    distinct : bool
        No two records share a contact triple (module docstring); fewer than ``n`` records
        when fewer distinct grasps were found.
    support : gmctl.sim.support.Support, optional
        The table the object rests on: grasps whose hand touches it are invalid and re-planned.
    region : gmctl.planner.region.ContactRegion, optional
        Where the contacts (all three, or as its ``fingers`` says) lie
        (:mod:`gmctl.planner.region`).

    Returns
    -------
    iterator of dict
        One grasp record per grasp (fields in ``schemas/gmctl.grasp.v1.json``), planned lazily.

    Raises
    ------
    InputError
        Bad arguments (at once, before anything is planned).
    PlanningError
        The object's surface gave fewer than three contact clusters, or with ``support`` no
        part of it is high enough above the table (at the first grasp).
    UsageError
        ``region`` holds fewer than three of the object's surface points (at the first grasp).
    """
    # checked now, not at the first next(): a caller learns of bad arguments before it starts
    check_kind(kind)
    _check_arguments(n, seed, iterations, attempts)
    if alpha is not None and not np.isfinite(alpha):
        raise InputError(f"alpha must be a finite number, got {alpha}")
    return _plan(obj, heuristic, kind, int(n), int(seed), alpha, int(iterations), int(attempts), int(generation),
                 cache, params, realise, scene, checker, bool(distinct), support, region)


def avoiding_table(realise, support, scene=None):
    """``realise`` whose valid realisations are invalid (``table_collision``) when the hand touches the table."""
    def realise_on_table(positions, normals, theta0, obj, rng=None):
        realisation = realise(positions, normals, theta0, obj, rng=rng)
        if not realisation.valid:
            return realisation
        touching = hand_table_collisions(scene or get_scene(obj), realisation.joints, realisation.pose, support)
        if not touching:
            return realisation
        return dataclasses.replace(realisation, valid=False, reason=FailureReason.TABLE_COLLISION)

    return realise_on_table


def mirrored(space: SearchSpace, found):
    """The search result with finger1's and finger2's contacts swapped, and the heuristic's theta for it.

    Q1 does not depend on the fingers' order; the code, theta and R do.
    """
    order = [2, 1, 0]
    positions, normals = found.positions[order], found.normals[order]
    theta, reach = space.heuristic.predict(space.inputs(positions[None], normals[None]))
    return dataclasses.replace(found, nodes=found.nodes[order], positions=positions, normals=normals,
                               code=grasp_code(positions, normals), theta=np.asarray(theta, float)[0],
                               reach=float(np.asarray(reach, float)[0]))


def triple_key(nodes) -> tuple:
    """A contact triple's identity up to the fingers' order: its sorted HFTS nodes."""
    return tuple(sorted(int(node) for node in nodes))


def _plan(obj, heuristic, kind, n, seed, alpha, iterations, attempts, generation, cache, params, realise, scene,
          checker, distinct, support, region):
    if realise is None:
        def realise(positions, normals, theta0, obj, rng=None):
            return realise_grasp(positions, normals, theta0, obj, rng=rng, scene=scene, checker=checker,
                                 restart_reasons=PLANNER_RESTART_REASONS)

    keep, keep_key = None, ""
    if support is not None:
        realise = avoiding_table(realise, support, scene)
        height = MIN_CONTACT_HEIGHT + max(0.0, support.clearance - DEFAULT_CLEARANCE)
        keep_key = f"-table-{support.pose_index}-{np.round(support.normal, 9).tolist()}-{support.offset:.9g}-{height:.9g}"
        high = support.height(obj.mesh.vertices).max()
        if high < height:
            raise PlanningError(f"{obj.name} in stable pose {support.pose_index} is {high * 1000:.0f} mm high: no "
                                f"fingertip can touch it {height * 1000:.0f} mm above the table; try another "
                                "--pose-index or plan in free space")

        def keep(points: np.ndarray) -> np.ndarray:
            return support.height(points) >= height
    if region is not None:
        params, keep, keep_key = restrict_hierarchy(obj, region, params, keep, keep_key)
    tree, _ = load_or_build_hierarchy(obj, params, cache, keep=keep, keep_key=keep_key)
    space = region_search_space(tree, obj, heuristic, kind, region, alpha=alpha)
    if region is not None:
        realise = requiring_region(realise, region)
    if not distinct:
        for index in range(int(n)):
            yield plan_one(space, obj, realise, seed, index, iterations, attempts, generation, support=support,
                           region=region)
        return
    taken: set = set()
    returned = 0
    for index in range(DISTINCT_EXTRA_FACTOR * int(n)):
        if returned == n:
            return
        record = plan_one(space, obj, realise, seed, index, iterations, attempts, generation, exclude=taken,
                          support=support, region=region)
        if record is None:
            continue   # every attempt repeated an earlier grasp
        taken.add(triple_key(record.pop("_nodes")))
        returned += 1
        yield record


def plan_one(space: SearchSpace, obj, realise, seed: int, index: int, iterations: int = DEFAULT_ITERATIONS,
             attempts: int = DEFAULT_ATTEMPTS, generation: int = -1, *, exclude: set | None = None,
             support=None, region: ContactRegion | None = None) -> dict | None:
    """Plan grasp ``index`` in a prepared search space; return its record (see ``plan_grasps``).

    With ``exclude`` (a set of :func:`triple_key`), attempts landing on those triples are
    re-planned; None when every attempt did. The record then carries the triple as ``_nodes``
    (for the caller to take out). ``region`` is only recorded (the space was built inside it).
    """
    started = time.perf_counter()
    rng = grasp_rng(seed, index)
    stats_before = space.stats.as_dict()
    realise_time = 0.0
    quality_time = 0.0
    best = None
    used = 0
    for attempt in range(1, int(attempts) + 1):
        used = attempt
        found = search_grasp(space, rng, iterations)
        if exclude is not None and triple_key(found.nodes) in exclude:
            continue   # the same contacts as an earlier grasp of this call: search again
        # exact Q1 of the contacts: without force closure no hand configuration makes the grasp
        # stable, so it is not valid however well it is realised. The search has it, except R*'s
        quality = found.quality
        if quality is None:
            clock = time.perf_counter()
            quality = ferrari_canny(found.positions, found.normals, obj.center_mass, obj.torque_scale,
                                    mu=space.mu, edges=space.edges)
            quality_time += time.perf_counter() - clock
        clock = time.perf_counter()
        realisation = realise(found.positions, found.normals, found.theta, obj, rng=rng)
        if support is not None and realisation.reason == FailureReason.TABLE_COLLISION:
            # the hand came from the table's side of the contacts: try it from the other side
            swapped = mirrored(space, found)
            other = realise(swapped.positions, swapped.normals, swapped.theta, obj, rng=rng)
            if other.valid or other.error_after_m < realisation.error_after_m:
                found, realisation = swapped, other
        realise_time += time.perf_counter() - clock
        valid = bool(realisation.valid) and quality > 0.0
        reason = realisation.reason if not realisation.valid else (None if valid else FailureReason.NO_FORCE_CLOSURE)
        if best is None or valid or realisation.error_after_m < best[1].error_after_m:
            best = (found, realisation, quality, valid, reason)
        if valid:
            break
    if best is None:
        return None
    found, realisation, quality, valid, reason = best
    stats = space.stats.as_dict()
    quality_time += stats["time_q1"] - stats_before["time_q1"]
    pose = np.asarray(realisation.pose, float)
    record = {
        "schema": GRASP_SCHEMA,
        "object": object_reference(obj),
        "index": int(index),
        "positions": found.positions.tolist(),
        "normals": found.normals.tolist(),
        "code": found.code.tolist(),
        "r": float(found.r),
        "joints": np.asarray(realisation.joints, float).tolist(),
        "joint_names": list(JOINT_NAMES),
        "pose": pose.tolist(),
        "position": pose[:3, 3].tolist(),
        "quaternion": quaternion_xyzw(pose[:3, :3]).tolist(),
        "quality": float(quality),
        "reachability": _finite(found.reach),
        "error_before_m": float(realisation.error_before_m),
        "error_after_m": float(realisation.error_after_m),
        "valid": valid,
        "reason": reason_text(reason),
        "attempts": int(used),
        "time_s": time.perf_counter() - started,
        "timings": {
            "search_s": stats["time_search"] - stats_before["time_search"],
            "q1_s": quality_time,
            "heuristic_s": stats["time_heuristic"] - stats_before["time_heuristic"],
            "bound_s": stats["time_bound"] - stats_before["time_bound"],
            "realise_s": realise_time,
        },
        "heuristic": space.kind,
        "generation": int(generation),
        "seed": int(seed),
        "alpha": space.alpha,
        "iterations": int(iterations),
        "support": None if support is None else support.to_record(),
        "region": None if region is None else region.to_record(),
    }
    if exclude is not None:
        record["_nodes"] = found.nodes
    return record
