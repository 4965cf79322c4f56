"""Planning grasps on an object: HFTS search, realisation, re-planning, grasp records.

:class:`GraspPlanner` holds one object, one heuristic and a :class:`PlannerSettings`, with what
its grasps share: the search space and its caches, and its own pybullet scene and
self-collision checker (released by ``close``). :func:`plan_grasps` is the one-call form.

``plan_grasps`` yields one ``gmctl.grasp/1`` record (``schemas/gmctl.grasp.v1.json``) per grasp:
for grasp k it searches the object's HFTS (``search.py``) from a random start, realises the
contacts with the heuristic's hand configuration (``realise.py``: hand pose, post-optimisation,
validity) and, while the realisation is invalid, re-plans from a new random start, up to
``attempts`` times. Contacts without force closure (exact Q1 = 0, computed first) are re-planned
at once, unrealised: no hand configuration makes them a stable grasp. The record says how many
attempts were needed; when none was valid it is the attempt whose fingertips came closest
(``valid`` false, ``reason`` why), or, when no attempt could close force, the first one.

Grasp k draws from its own generator, ``SeedSequence(seed, spawn_key=(k,))``, so grasp k is the
same whatever n. The search's caches (Q1 per contact triple, evaluated level tables) are shared by
the n grasps of one call: they change the time, never the grasps.

Realisations are remembered too (:meth:`GraspPlanner.realise`): the searches of one call often
land on the same contacts with the same theta (5 of 20 grasps on rivella repeated an earlier grasp,
and a re-plan often met a triple that had already failed), and the planner's
:func:`~gmctl.planner.realise.realise_grasp` is a deterministic function of its inputs as long
as it draws nothing from the generator (no perturbed restarts). Only such results are kept, so a
repeat returns what the call would have returned and leaves the generator where the call would
have left it: exact, the grasps do not change (the tests compare them with and without).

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
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Protocol

import numpy as np

from gmctl.errors import InputError, PlanningError
from gmctl.grasp.code import grasp_code
from gmctl.grasp.quality import ferrari_canny
from gmctl.grasp.reasons import FailureReason, reason_text
from gmctl.hand.collision import SelfCollisionChecker
from gmctl.hand.kinematics import LINK_RADIUS
from gmctl.objects import GraspObject
from gmctl.planner.hfts import HftsParams, Hierarchy, load_or_build_hierarchy
from gmctl.planner.realise import PLANNER_REALISATION, Realisation, RealiseSettings, realise_grasp
from gmctl.planner.region import ContactRegion, judged_in_region, region_search_space, restrict_hierarchy
from gmctl.planner.search import (
    DEFAULT_ATTEMPTS,
    DEFAULT_ITERATIONS,
    SearchResult,
    SearchSpace,
    check_kind,
    search_grasp,
)
from gmctl.records.grasp import grasp_record
from gmctl.sim.scene import HandObjectScene, default_checker, get_scene
from gmctl.sim.support import DEFAULT_CLEARANCE, Support, hand_table_collisions

#: A heuristic: ``predict(X (K, p)) -> theta (K, 7), reach (K,)`` (forest, kd-tree or R*).
Heuristic = Any
#: ``realise(positions, normals, theta0, obj, rng=...) -> Realisation``, standing in for the planner's.
RealiseFunction = Callable[..., Realisation]


class HierarchyCache(Protocol):
    """Where hierarchies are cached (a ``gmctl.store.Store``)."""

    def cache_get(self, key: str) -> Any: ...

    def cache_put(self, key: str, arrays: dict, meta: dict | None = None) -> Any: ...

#: With a support, contacts lie at least this high (m) above the table: a fingertip's radius
#: (the distal capsule's) plus the default clearance.
MIN_CONTACT_HEIGHT = LINK_RADIUS + DEFAULT_CLEARANCE
#: With ``distinct``, at most this many times n grasp indices are tried for n distinct grasps.
DISTINCT_EXTRA_FACTOR = 3


def grasp_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of grasp ``index`` of a command run with ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index),)))


def _check_count(name: str, value: object, smallest: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or int(value) != value or value < smallest:
        raise InputError(f"{name} must be an integer >= {smallest}, got {value!r}")
    return int(value)


def _finite(value: float) -> float | None:
    """A float for JSON (None for NaN / infinity, which JSON cannot carry)."""
    value = float(value)
    return value if np.isfinite(value) else None


@dataclass(frozen=True)
class PlannerSettings:
    """How grasps are planned: everything but the object, the heuristic, the count and the seed.

    Attributes
    ----------
    alpha : float, optional
        Weight of R in Gamma = Q + alpha R (default per heuristic,
        :data:`gmctl.planner.search.DEFAULT_ALPHA`; unused for ``rstar``).
    iterations : int
        Hill-climbing iterations per HFTS level (40, the paper's value).
    attempts : int
        Searches per grasp until one realises validly (>= 1).
    distinct : bool
        No two records share a contact triple (module docstring); fewer than ``n`` records
        when fewer distinct grasps were found.
    hfts : HftsParams
        Parameters of the hierarchy.
    realisation : RealiseSettings
        Post-optimisation and validity (default :data:`PLANNER_REALISATION`).

    Raises
    ------
    InputError
        On construction, for iterations < 0, attempts < 1 or a non-finite alpha.
    """

    alpha: float | None = None
    iterations: int = DEFAULT_ITERATIONS
    attempts: int = DEFAULT_ATTEMPTS
    distinct: bool = False
    hfts: HftsParams = HftsParams()
    realisation: RealiseSettings = PLANNER_REALISATION

    def __post_init__(self) -> None:
        object.__setattr__(self, "iterations", _check_count("iterations", self.iterations, 0))
        object.__setattr__(self, "attempts", _check_count("attempts", self.attempts, 1))
        object.__setattr__(self, "distinct", bool(self.distinct))
        if self.alpha is not None and not np.isfinite(self.alpha):
            raise InputError(f"alpha must be a finite number, got {self.alpha}")


def plan_grasps(obj: GraspObject, heuristic: Heuristic, kind: str, n: int, seed: int, alpha: float | None = None,
                iterations: int = DEFAULT_ITERATIONS, attempts: int = DEFAULT_ATTEMPTS, generation: int = -1,
                cache: HierarchyCache | None = None, *, params: HftsParams = HftsParams(),
                realise: RealiseFunction | None = None, scene: HandObjectScene | None = None,
                checker: SelfCollisionChecker | None = None, distinct: bool = False,
                support: Support | None = None, region: ContactRegion | None = None) -> Iterator[dict]:
    """Plan ``n`` grasps on an object: an iterator of ``gmctl.grasp/1`` records, one per grasp.

    A thin wrapper of :class:`GraspPlanner` for callers that plan once per object: the
    options become a :class:`PlannerSettings`, and the planner checks object contacts in the
    process's shared scene of ``obj`` (:func:`gmctl.sim.scene.get_scene`, built once) unless
    ``scene`` is given, so calling it again on the same object costs no new pybullet scene.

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
    alpha, iterations, attempts, distinct :
        As in :class:`PlannerSettings`.
    generation : int
        Generation the heuristic belongs to (recorded; -1 when it is not from a store).
    cache : object with ``cache_get`` / ``cache_put``, optional
        Where the object's HFTS is cached (a ``gmctl.store.Store``); None builds it.
    params : HftsParams
        Parameters of the hierarchy (``PlannerSettings.hfts``).
    realise : callable, optional
        ``realise(positions, normals, theta0, obj, rng=...) -> Realisation`` in place of the
        planner's :func:`gmctl.planner.realise.realise_grasp`.
    scene, checker : optional
        The pybullet scene and self-collision checker to judge realisations in.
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
    settings = PlannerSettings(alpha=alpha, iterations=iterations, attempts=attempts, distinct=distinct,
                               hfts=params)
    planner = GraspPlanner(obj, heuristic, kind, settings, generation=generation, cache=cache, support=support,
                           region=region, realise=realise, scene=scene if scene is not None else _SharedScene(obj),
                           checker=checker if checker is not None else _SHARED_CHECKER)
    return planner.plan(n, seed)


class _SharedScene:
    """Stands for the process's shared scene of an object (built at first use, never closed here)."""

    def __init__(self, obj: GraspObject) -> None:
        self.obj = obj

    def get(self) -> HandObjectScene:
        return get_scene(self.obj)


class _SharedChecker:
    """Stands for the process's shared self-collision checker."""

    def get(self) -> SelfCollisionChecker:
        return default_checker()


_SHARED_CHECKER = _SharedChecker()


def mirrored(space: SearchSpace, found: SearchResult) -> SearchResult:
    """The search result with finger1's and finger2's contacts swapped, and the heuristic's theta for it.

    Q1 does not depend on the fingers' order; the code, theta and R do.
    """
    order = [2, 1, 0]
    positions, normals = found.positions[order], found.normals[order]
    theta, reach = space.heuristic.predict(space.inputs(positions[None], normals[None]))
    return dataclasses.replace(found, nodes=found.nodes[order], positions=positions, normals=normals,
                               code=grasp_code(positions, normals), theta=np.asarray(theta, float)[0],
                               reach=float(np.asarray(reach, float)[0]))


def triple_key(nodes: np.ndarray) -> tuple:
    """A contact triple's identity up to the fingers' order: its sorted HFTS nodes."""
    return tuple(sorted(int(node) for node in nodes))


class GraspPlanner:
    """Plans grasps on one object with one heuristic: the HFTS search, the realisation, re-planning.

    The planner holds what every grasp of the object shares: the hierarchy and the search space
    with its caches (Q1 per triple, level tables), built at the first grasp, and its own pybullet
    scene of hand and object and self-collision checker, made when first needed and released by
    :meth:`close` (or ``with GraspPlanner(...) as planner``). Planning grasp k twice, or with
    another n, gives the same record (times aside).

    Parameters
    ----------
    obj : gmctl.objects.GraspObject
    heuristic : object
        ``predict(X (K, p)) -> theta (K, 7), reach (K,)`` (see :func:`plan_grasps`).
    kind : {"forest", "kdtree", "rstar"}
    settings : PlannerSettings
    generation : int
        Generation the heuristic belongs to (recorded; -1 when it is not from a store).
    cache : object with ``cache_get`` / ``cache_put``, optional
        Where the object's HFTS is cached (a ``gmctl.store.Store``); None builds it.
    support : gmctl.sim.support.Support, optional
        The table the object rests on.
    region : gmctl.planner.region.ContactRegion, optional
        Where the contacts lie (:mod:`gmctl.planner.region`); recorded in every record.
    realise : callable, optional
        ``realise(positions, normals, theta0, obj, rng=...) -> Realisation`` in place of
        :func:`gmctl.planner.realise.realise_grasp` with ``settings.realisation``.
    scene : HandObjectScene, optional
        A scene to use instead of the planner's own (not closed by the planner).
    checker : SelfCollisionChecker, optional
        A checker to use instead of the planner's own (not closed by the planner).

    Raises
    ------
    InputError
        An unknown ``kind``.
    """

    def __init__(self, obj: GraspObject, heuristic: Heuristic, kind: str,
                 settings: PlannerSettings = PlannerSettings(), *, generation: int = -1,
                 cache: HierarchyCache | None = None, support: Support | None = None,
                 region: ContactRegion | None = None, realise: RealiseFunction | None = None, scene: HandObjectScene | _SharedScene | None = None,
                 checker: SelfCollisionChecker | _SharedChecker | None = None) -> None:
        self.obj = obj
        self.heuristic = heuristic
        self.kind = check_kind(kind)
        self.settings = settings
        self.generation = int(generation)
        self.cache = cache
        self.support = support
        self.region = region
        self._realise_override = realise
        self._scene = scene
        self._checker = checker
        self._owned: list = []
        self._space: SearchSpace | None = None
        #: realisations that drew nothing from the generator, by their inputs (see the module docstring)
        self._realised: dict[tuple[bytes, ...], Realisation] = {}
        #: exact Q1 of R*'s search results, by their node triple in the search's order
        self._qualities: dict[tuple[int, ...], float] = {}
        #: realisations answered from ``_realised``
        self.realisation_hits = 0
        #: remember realisations (False: realise every time; the same grasps, slower)
        self.remember_realisations = True

    # -------------------------------------------------------------- resources
    @property
    def scene(self) -> HandObjectScene:
        """The pybullet scene of hand and object that realisations are judged in (made at first use)."""
        if self._scene is None:
            self._scene = HandObjectScene(self.obj)
            self._owned.append(self._scene)
        return self._scene.get() if isinstance(self._scene, _SharedScene) else self._scene

    @property
    def checker(self) -> SelfCollisionChecker:
        """The self-collision checker of realisations (made at first use)."""
        if self._checker is None:
            self._checker = SelfCollisionChecker()
            self._owned.append(self._checker)
        return self._checker.get() if isinstance(self._checker, _SharedChecker) else self._checker

    def close(self) -> None:
        """Release the pybullet clients this planner made (not those it was given)."""
        while self._owned:
            self._owned.pop().close()

    def __enter__(self) -> "GraspPlanner":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def space(self) -> SearchSpace:
        """The search space (hierarchy, heuristic, caches); built at first use.

        Raises
        ------
        PlanningError
            Fewer than three contact clusters, or with a support no part high enough above the table.
        """
        if self._space is None:
            # the store that caches the hierarchy also keeps the top level's quality table
            self._space = region_search_space(self._hierarchy(), self.obj, self.heuristic, self.kind, self.region,
                                              alpha=self.settings.alpha, quality_cache=self.cache)
        return self._space

    def _hierarchy(self) -> Hierarchy:
        obj, support, params = self.obj, self.support, self.settings.hfts
        keep: Callable[[np.ndarray], np.ndarray] | None = None
        keep_key = ""
        if support is not None:
            height = MIN_CONTACT_HEIGHT + max(0.0, support.clearance - DEFAULT_CLEARANCE)
            keep_key = (f"-table-{support.pose_index}-{np.round(support.normal, 9).tolist()}"
                        f"-{support.offset:.9g}-{height:.9g}")
            high = support.height(obj.mesh.vertices).max()
            if high < height:
                raise PlanningError(f"{obj.name} in stable pose {support.pose_index} is {high * 1000:.0f} mm high: "
                                    f"no fingertip can touch it {height * 1000:.0f} mm above the table; try another "
                                    "--pose-index or plan in free space")

            def keep(points: np.ndarray) -> np.ndarray:
                return support.height(points) >= height
        if self.region is not None:
            params, keep, keep_key = restrict_hierarchy(obj, self.region, params, keep, keep_key)
        tree, _ = load_or_build_hierarchy(obj, params, self.cache, keep=keep, keep_key=keep_key)
        return tree

    # -------------------------------------------------------------- realisation
    def realise(self, positions: np.ndarray, normals: np.ndarray, theta0: np.ndarray,
                rng: np.random.Generator) -> Realisation:
        """Realise contacts with ``theta0`` (and, on a support, judge the hand against the table)."""
        if self._realise_override is not None:
            realisation = self._realise_override(positions, normals, theta0, self.obj, rng=rng)
        else:
            realisation = self._planner_realisation(positions, normals, theta0, rng)
        if self.region is not None:
            realisation = judged_in_region(realisation, positions, self.region)
        if self.support is None or not realisation.valid:
            return realisation
        if not hand_table_collisions(self.scene, realisation.joints, realisation.pose, self.support):
            return realisation
        return dataclasses.replace(realisation, valid=False, reason=FailureReason.TABLE_COLLISION)

    def _planner_realisation(self, positions: np.ndarray, normals: np.ndarray, theta0: np.ndarray,
                             rng: np.random.Generator) -> Realisation:
        """``realise_grasp`` of contacts (3, 3), normals (3, 3) and theta0 (7,), remembered when exact.

        A result is kept only when the call left ``rng`` untouched (no perturbed restarts): it is
        then a function of the inputs alone (the scene, checker and settings are the planner's),
        so a later call with the same inputs would return the same and draw nothing either.
        """
        key = tuple(np.ascontiguousarray(values, dtype=float).tobytes() for values in (positions, normals, theta0))
        found = self._realised.get(key) if self.remember_realisations else None
        if found is not None:
            self.realisation_hits += 1
            return dataclasses.replace(found)
        before = rng.bit_generator.state
        realisation = realise_grasp(positions, normals, theta0, self.obj, rng=rng, scene=self.scene,
                                    checker=self.checker, settings=self.settings.realisation)
        if self.remember_realisations and rng.bit_generator.state == before:
            self._realised[key] = realisation
        return dataclasses.replace(realisation)

    def _quality(self, found: SearchResult) -> float:
        """Exact Q1 (``ferrari_canny``) of a search result's contacts (R*'s search has none), per node triple."""
        key = tuple(int(node) for node in found.nodes)
        value = self._qualities.get(key)
        if value is None:
            space, obj = self.space, self.obj
            value = float(ferrari_canny(found.positions, found.normals, obj.center_mass, obj.torque_scale,
                                        mu=space.mu, edges=space.edges))
            self._qualities[key] = value
        return value

    def _realise_attempt(self, found: SearchResult, rng: np.random.Generator) -> tuple[SearchResult, Realisation]:
        """Realise a search result; on a support, a hand that met the table is tried mirrored too.

        Returns the contacts realised (the mirrored ones when that did better) and the realisation.
        """
        realisation = self.realise(found.positions, found.normals, found.theta, rng)
        if self.support is not None and realisation.reason == FailureReason.TABLE_COLLISION:
            # the hand came from the table's side of the contacts: try it from the other side
            swapped = mirrored(self.space, found)
            other = self.realise(swapped.positions, swapped.normals, swapped.theta, rng)
            if other.valid or other.error_after_m < realisation.error_after_m:
                return swapped, other
        return found, realisation

    # -------------------------------------------------------------- planning
    def plan(self, n: int, seed: int) -> Iterator[dict]:
        """Plan ``n`` grasps: an iterator of ``gmctl.grasp/1`` records (see :func:`plan_grasps`).

        Raises
        ------
        InputError
            ``n`` or ``seed`` not an integer >= 0 (at once).
        PlanningError
            At the first grasp, as :attr:`space`.
        """
        return self._records(_check_count("n", n, 0), _check_count("seed", seed, 0))

    def _records(self, n: int, seed: int) -> Iterator[dict]:
        if not self.settings.distinct:
            for index in range(n):
                record = self.plan_one(seed, index)
                assert record is not None   # only an exclude set can leave a grasp without a record
                yield record
            return
        taken: set = set()
        returned = 0
        for index in range(DISTINCT_EXTRA_FACTOR * n):
            if returned == n:
                return
            record = self.plan_one(seed, index, exclude=taken)
            if record is None:
                continue   # every attempt repeated an earlier grasp
            taken.add(triple_key(record.pop("_nodes")))
            returned += 1
            yield record

    def plan_one(self, seed: int, index: int, *, exclude: set | None = None) -> dict | None:
        """Plan grasp ``index`` of a command run with ``seed``; return its record (see :func:`plan_grasps`).

        With ``exclude`` (a set of :func:`triple_key`), attempts landing on those triples are
        re-planned; None when every attempt did. The record then carries the triple as ``_nodes``
        (for the caller to take out).
        """
        space, obj, support = self.space, self.obj, self.support
        iterations, attempts, generation = self.settings.iterations, self.settings.attempts, self.generation
        started = time.perf_counter()
        rng = grasp_rng(seed, index)
        stats_before = space.stats.as_dict()
        realise_time = 0.0
        quality_time = 0.0
        best = None
        used = 0
        unclosed = None   # the first attempt whose contacts cannot close force (not realised)
        for attempt in range(1, int(attempts) + 1):
            used = attempt
            found = search_grasp(space, rng, iterations)
            if exclude is not None and triple_key(found.nodes) in exclude:
                continue   # the same contacts as an earlier grasp of this call: search again
            searched = found   # the contacts in the search's order (Q1 is computed for them)
            # exact Q1 of the contacts first: without force closure no hand configuration makes the
            # grasp stable, so such an attempt is re-planned without its realisation (a Q1 costs
            # about 0.3 ms, a realisation 3 to 10). R*'s search has no Q1: it is computed here.
            quality = searched.quality
            if quality is None:
                clock = time.perf_counter()
                quality = self._quality(searched)
                quality_time += time.perf_counter() - clock
            if not quality > 0.0:
                if unclosed is None:
                    unclosed = searched
                continue
            clock = time.perf_counter()
            found, realisation = self._realise_attempt(found, rng)
            realise_time += time.perf_counter() - clock
            valid = bool(realisation.valid)
            if best is None or valid or realisation.error_after_m < best[1].error_after_m:
                best = (found, realisation, quality, valid, realisation.reason, searched)
            if valid:
                break
        if best is None and unclosed is not None:
            # every attempt lacked force closure: the record is the first one's, realised
            clock = time.perf_counter()
            found, realisation = self._realise_attempt(unclosed, rng)
            realise_time += time.perf_counter() - clock
            reason = realisation.reason if not realisation.valid else FailureReason.NO_FORCE_CLOSURE
            best = (found, realisation, 0.0, False, reason, unclosed)
        if best is None:
            return None
        found, realisation, quality, valid, reason, searched = best
        stats = space.stats.as_dict()
        quality_time += stats["time_q1"] - stats_before["time_q1"]
        record = grasp_record(
            obj, index, positions=found.positions, normals=found.normals, code=found.code, r=found.r,
            joints=realisation.joints, pose=realisation.pose,
            quality=float(quality),
            reachability=_finite(found.reach),
            error_before_m=float(realisation.error_before_m),
            error_after_m=float(realisation.error_after_m),
            valid=valid,
            reason=reason_text(reason),
            attempts=int(used),
            time_s=time.perf_counter() - started,
            timings={
                "search_s": stats["time_search"] - stats_before["time_search"],
                "q1_s": quality_time,
                "heuristic_s": stats["time_heuristic"] - stats_before["time_heuristic"],
                "bound_s": stats["time_bound"] - stats_before["time_bound"],
                "realise_s": realise_time,
            },
            heuristic=space.kind,
            generation=int(generation),
            seed=int(seed),
            alpha=space.alpha,
            iterations=int(iterations),
            support=None if support is None else support.to_record(),
            region=None if self.region is None else self.region.to_record(),
        )
        if exclude is not None:
            record["_nodes"] = found.nodes
        return record
