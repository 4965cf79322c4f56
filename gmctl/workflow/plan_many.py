"""Planning on many objects in one call, in several processes (``gmctl plan --object A --object B --jobs N``).

The objects are loaded (and their support poses found) first, so a bad one fails before
anything is planned. Then each object's grasps are planned by :func:`gmctl.planner.plan.plan_grasps`
with the same settings and seed, either here (``jobs`` = 1: records streamed as they are
planned) or in ``jobs`` worker processes, each of which loads the heuristic from the store once
(:func:`_init_worker`) and plans whole objects. The records come out in the objects' order
either way (object 1's, then object 2's, ...) and are the same records apart from their
``time_s`` and ``timings``: every grasp draws only from its own seed stream.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Iterator

from threadpoolctl import threadpool_limits

from gmctl.errors import InputError, PlanningError
from gmctl.manifold.heuristics import LoadedHeuristic, load_heuristic, planner_heuristic
from gmctl.objects import load_object
from gmctl.objects.load import GraspObject
from gmctl.planner.plan import DEFAULT_ATTEMPTS, GraspPlanner, PlannerSettings
from gmctl.planner.region import ContactRegion, region_points
from gmctl.planner.search import DEFAULT_ITERATIONS
from gmctl.sim.scene import clear_scene_cache
from gmctl.sim.support import SupportSettings, support_for
from gmctl.store import Store


@dataclass(frozen=True)
class ObjectSpec:
    """One object to plan on: a built-in name or a mesh path, and the mesh's scale."""

    source: str
    scale: float = 1.0

    def load(self) -> GraspObject:
        return load_object(self.source, scale=self.scale)


@dataclass(frozen=True)
class PlanSettings:
    """Everything but the objects that a ``gmctl plan`` call plans with.

    Attributes
    ----------
    kind : {"forest", "kdtree", "rstar"}
    count : int
        Grasps per object.
    seed : int
    alpha : float or None
    iterations, attempts : int
    distinct : bool
        No two grasps of an object share a contact triple.
    support : SupportSettings or None
        The object rests on a table (None: free space, the paper's setting).
    region : ContactRegion or None
        Where the contacts may lie, in each object's frame (None: anywhere on the surface).
    """

    kind: str = "forest"
    count: int = 1
    seed: int = 0
    alpha: float | None = None
    iterations: int = DEFAULT_ITERATIONS
    attempts: int = DEFAULT_ATTEMPTS
    distinct: bool = True
    support: SupportSettings | None = None
    region: ContactRegion | None = None


def available_cores() -> int:
    """Cores this process may run on (the default of ``--jobs``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:   # not on Linux
        return max(1, os.cpu_count() or 1)


def read_object_list(path: str | os.PathLike) -> list[ObjectSpec]:
    """Objects from a file: one built-in name or mesh path a line, optionally a scale after it.

    ``#`` starts a comment; blank lines are skipped. A relative mesh path is relative to the
    file's folder when it exists there.

    Raises
    ------
    InputError
        An unreadable file, or ``FILE:LINE: ...`` for a malformed line; an empty list.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte order mark is not part of a name
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the object list {path}: {getattr(exc, 'strerror', None) or exc}") from None
    specs = []
    for number, line in enumerate(text.splitlines(), start=1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        if len(words) > 2:
            raise InputError(f"{path}:{number}: expected 'NAME_OR_PATH [SCALE]', got {len(words)} words")
        scale = 1.0
        if len(words) == 2:
            try:
                scale = float(words[1])
            except ValueError:
                raise InputError(f"{path}:{number}: the scale {words[1]!r} is not a number") from None
            if not scale > 0 or scale == float("inf"):
                raise InputError(f"{path}:{number}: the scale must be a positive number, got {words[1]}")
        source = words[0]
        beside = path.parent / source
        if not Path(source).is_absolute() and ("/" in source or "." in source) and beside.exists():
            source = str(beside)
        specs.append(ObjectSpec(source, scale))
    if not specs:
        raise InputError(f"the object list {path} names no object; write one name or mesh path a line")
    return specs


def plan_object(obj: GraspObject, store: Store, settings: PlanSettings,
                loaded: dict[str, LoadedHeuristic] | None = None) -> Iterator[dict]:
    """The grasp records of one object (lazily), each carrying the R* fall-back note if any.

    ``loaded`` (``{kind: LoadedHeuristic}``, filled in) keeps each kind read once across objects.
    """
    heuristic, note = planner_heuristic(store, settings.kind, obj, seed=settings.seed, loaded=loaded)
    support = None if settings.support is None else support_for(obj, settings.support)
    planner_settings = PlannerSettings(alpha=settings.alpha, iterations=settings.iterations,
                                       attempts=settings.attempts, distinct=settings.distinct)
    # the planner owns its pybullet scene and checker for this object, released when the object is done
    with GraspPlanner(obj, heuristic.model, heuristic.kind, planner_settings, generation=heuristic.generation,
                      cache=store, support=support, region=settings.region) as planner:
        for record in planner.plan(settings.count, settings.seed):
            if note:
                record["note"] = note
            yield record


# ------------------------------------------------------------------ worker processes
_WORKER: dict = {}


def _init_worker(store_dir: str, settings: PlanSettings) -> None:
    """Once per worker: the store and the heuristic(s) (a forked child builds its own pybullet clients)."""
    # one BLAS / OpenMP thread a worker: N workers on N cores, not N x cores threads
    _WORKER["threads"] = threadpool_limits(limits=1)
    clear_scene_cache()
    store = Store(store_dir)
    loaded = {settings.kind: load_heuristic(store, settings.kind, seed=settings.seed)}
    _WORKER.update(store=store, settings=settings, loaded=loaded)


def _plan_in_worker(spec: ObjectSpec) -> tuple[list[dict], str | None]:
    """An object's records, or why none could be planned."""
    obj = spec.load()
    try:
        return list(plan_object(obj, _WORKER["store"], _WORKER["settings"], _WORKER["loaded"])), None
    except PlanningError as exc:
        return [], str(exc)


def plan_objects(specs: list[ObjectSpec], store_dir: str | os.PathLike, settings: PlanSettings, jobs: int = 1,
                 on_object: Callable | None = None, on_bootstrap: Callable | None = None,
                 progress: Callable | None = None, on_skip: Callable | None = None) -> Iterator[dict]:
    """Grasp records of every object, in the objects' order, planned in ``jobs`` processes.

    Parameters
    ----------
    specs : list of ObjectSpec
    store_dir : path
        The store (bootstrapped first when empty, here in the calling process).
    settings : PlanSettings
    jobs : int
        Processes; 1 plans here and streams each record as it is planned.
    on_object : callable, optional
        ``on_object(obj)`` before an object's records are yielded.
    on_bootstrap, progress : callable, optional
        Told when an empty store is bootstrapped, and of the bootstrap's progress.
    on_skip : callable, optional
        ``on_skip(obj, message)`` for an object no grasp can be planned on (a ``PlanningError``,
        e.g. too flat to grasp on the table); the other objects are planned. Without it the
        error is raised.

    Raises
    ------
    InputError
        A bad object, scale or pose index (before anything is planned), or ``jobs`` < 1.
    UsageError
        ``settings.region`` misses an object's surface (before anything is planned).
    """
    if isinstance(jobs, bool) or int(jobs) != jobs or jobs < 1:
        raise InputError(f"jobs must be an integer >= 1, got {jobs!r}")
    if not specs:
        raise InputError("no object to plan on: give --object NAME, --mesh PATH or --objects-from FILE")
    objects = [spec.load() for spec in specs]
    if settings.support is not None:
        for obj in objects:
            support_for(obj, settings.support)   # an impossible pose index fails now
    if settings.region is not None:
        for obj in objects:
            region_points(obj, settings.region)   # so does a region that misses an object
    if settings.count == 0:
        return   # nothing asked for: an empty store is not bootstrapped for it
    store = Store(store_dir)
    loaded: dict[str, LoadedHeuristic] = {}
    # bootstraps an empty store, once, here
    planner_heuristic(store, settings.kind, objects[0], seed=settings.seed, on_bootstrap=on_bootstrap,
                      progress=progress, loaded=loaded)
    jobs = min(int(jobs), len(objects))
    if jobs == 1:
        for obj in objects:
            if on_object:
                on_object(obj)
            try:
                yield from plan_object(obj, store, settings, loaded)
            except PlanningError as exc:
                if on_skip is None:
                    raise
                on_skip(obj, str(exc))
        return
    context = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_init_worker,
                             initargs=(str(store.root), replace(settings))) as pool:
        futures = [pool.submit(_plan_in_worker, spec) for spec in specs]
        for obj, future in zip(objects, futures, strict=True):
            records, skipped = future.result()
            if on_object:
                on_object(obj)
            if skipped is not None:
                if on_skip is None:
                    raise PlanningError(skipped)
                on_skip(obj, skipped)
            yield from records


__all__ = ["ObjectSpec", "PlanSettings", "available_cores", "plan_object", "plan_objects",
           "read_object_list"]
