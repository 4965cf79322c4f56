"""``gmctl execute`` as a library call: execute planned grasps and record the successes as experiences.

Every grasp record is checked first (:func:`read_grasps`: a bad one fails before anything is
executed or written); then each grasp is executed (:func:`gmctl.sim.execute.execute_grasp`), on
a table when asked, with the physics check or lift test when asked, and the successful outcomes
are written as one experience batch at the end (:func:`execute_grasps`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from gmctl.errors import EmptyInputError, InputError
from gmctl.grasp.reasons import FailureReason
from gmctl.objects import load_object
from gmctl.objects.load import GraspObject
from gmctl.objects.reference import ObjectLoader
from gmctl.records.grasp import PlannedGrasp, planned_grasp
from gmctl.records.outcome import Outcome, experience_arrays
from gmctl.sim.decompose import DecompositionSettings, convex_parts, convexity, decomposition_key
from gmctl.sim.execute import execute_grasp
from gmctl.sim.lift import LiftSettings
from gmctl.sim.settings import DEFAULT_MIN_QUALITY, DEFAULT_OPEN_BY, DEFAULT_STEP, ExecutionSettings, PhysicsSettings
from gmctl.sim.support import SupportSettings, support_for
from gmctl.store import Store
from gmctl.workflow.hooks import SILENT, Hooks

#: One checked input grasp: its line in the input, the plan, and the object it is planned on.
Grasp = tuple[int, PlannedGrasp, GraspObject]


class ReadOnlyCache:
    """A store's cache for reading only (``--no-record`` writes nothing)."""

    def __init__(self, store: Store) -> None:
        self.store = store

    def cache_get(self, key: str) -> Any:
        return self.store.cache_get(key)

    def cache_put(self, key: str, arrays: dict, meta: dict | None = None) -> None:
        return None


def cache_has_parts(cache: Any, obj: GraspObject) -> bool:
    """Whether the object's convex decomposition is already at hand (no need to say it is computed)."""
    if convexity(obj.mesh) >= DecompositionSettings().min_convexity:
        return True
    return cache.cache_get(decomposition_key(obj.mesh_hash)) is not None


def object_loader(mesh: Path | None, scale: float) -> ObjectLoader:
    """The loader of the records' objects, with the user's ``--mesh`` (if any) first."""
    return ObjectLoader(load_object(mesh, scale=scale) if mesh is not None else None)


def read_grasps(records: Iterable[tuple[int, Any]], loader: ObjectLoader, where: str = "the input") -> list[Grasp]:
    """Check every grasp record first; the ``(line, PlannedGrasp, GraspObject)`` list.

    Each record's object is loaded from the record itself (built-in name, or mesh source and
    scale, checked against its mesh hash), or is the ``--mesh`` the user gave.

    Parameters
    ----------
    records : iterable of (line, record)
    loader : ObjectLoader
    where : str
        The input's name for the message of an empty input (``stdin``, a file name).

    Raises
    ------
    InputError
        ``line N: ...`` for the first malformed record (nothing has been executed or written).
    EmptyInputError
        The input holds no record (exit 1: a broken upstream stage must not pass unnoticed).
    """
    grasps = []
    for line, record in records:
        try:
            planned = planned_grasp(record)
            obj = loader.load(planned.object_ref) if planned.object_ref else loader.override
            if obj is None:
                raise InputError("the record names no object; give object {name, mesh_hash} or pass --mesh PATH")
        except InputError as exc:
            raise InputError(f"line {line}: {exc}") from None
        grasps.append((line, planned, obj))
    if not grasps:
        raise EmptyInputError(f"no grasp records in {where}; pipe the output of gmctl plan, or give a FILE of "
                              "grasp records")
    return grasps


@dataclass(frozen=True)
class ExecuteSettings:
    """How ``gmctl execute`` tries grasps.

    Attributes
    ----------
    min_quality, open_by, step : float
        Of :func:`gmctl.sim.execute.execute_grasp`.
    physics : bool
        Also the physics check (free space) or the lift test (on a table).
    physics_settings : PhysicsSettings
        The physics check's settings (e.g. its load factor).
    support_plane : bool
        The object rests on a table.
    pose_index : int or None
        The table pose; None: each record's own support pose, else 0.
    shake : bool
        The lift test also shakes the lifted object.
    record : bool
        Write the successes to the store (False: judge only, write nothing, not even the cache).
    """

    min_quality: float = DEFAULT_MIN_QUALITY
    open_by: float = DEFAULT_OPEN_BY
    step: float = DEFAULT_STEP
    physics: bool = False
    physics_settings: PhysicsSettings = field(default_factory=PhysicsSettings)
    support_plane: bool = False
    pose_index: int | None = None
    shake: bool = False
    record: bool = True

    def __post_init__(self) -> None:
        if (self.pose_index is not None or self.shake) and not self.support_plane:
            raise InputError("pose_index and shake need support_plane")

    def execution(self) -> ExecutionSettings:
        """The settings of each grasp's execution (:func:`gmctl.sim.execute.execute_grasp`)."""
        return ExecutionSettings(open_by=self.open_by, step=self.step, min_quality=self.min_quality,
                                 physics=self.physics, physics_settings=self.physics_settings,
                                 lift=LiftSettings(shake=self.shake))


@dataclass(frozen=True)
class ExecuteResult:
    """Every outcome, in the input's order, and the experience batch written (None: nothing written)."""

    outcomes: list[Outcome]
    batch: str | None

    @property
    def successes(self) -> int:
        return sum(outcome.success for outcome in self.outcomes)

    @property
    def dropped(self) -> int:
        """Grasps the physics check or lift test dropped."""
        return sum(outcome.reason == FailureReason.PHYSICS_DROP for outcome in self.outcomes)


def execute_grasps(grasps: list[Grasp], store_dir: str | Path, settings: ExecuteSettings,
                   on_outcome: Callable[[int, Outcome], None] | None = None, hooks: Hooks = SILENT) -> ExecuteResult:
    """Execute checked grasps (:func:`read_grasps`) and write the successes as one experience batch.

    Parameters
    ----------
    grasps : list of (line, PlannedGrasp, GraspObject)
    store_dir : path
        The store: its cache holds the objects' convex parts, its experiences the successes.
    settings : ExecuteSettings
    on_outcome : callable, optional
        ``on_outcome(line, outcome)`` as soon as a grasp is executed (the CLI prints its record).
    hooks : Hooks
        A note when an object is decomposed into convex parts, a progress bar over the grasps.
    """
    store = Store(store_dir)
    cache = store if settings.record else ReadOnlyCache(store)

    def table_pose(planned: PlannedGrasp) -> int | None:
        return planned.support_pose if settings.pose_index is None else settings.pose_index

    supports, parts = {}, {}
    for _line, planned, obj in grasps:
        key = (obj.mesh_hash, table_pose(planned))
        if settings.support_plane and key not in supports:
            supports[key] = support_for(obj, SupportSettings(pose_index=key[1] or 0))
        if settings.physics and obj.mesh_hash not in parts:
            if not cache_has_parts(cache, obj):
                hooks.info(f"decomposing {obj.name} into convex parts for physics (once; cached in the store)")
            parts[obj.mesh_hash] = convex_parts(obj, cache=cache)
    execution = settings.execution()
    outcomes = []
    with hooks.progress("executing grasps", len(grasps)) as advance:
        for line, planned, obj in grasps:
            outcome = execute_grasp(planned, obj, settings=execution, parts=parts.get(obj.mesh_hash),
                                    support=supports.get((obj.mesh_hash, table_pose(planned))))
            if on_outcome is not None:
                on_outcome(line, outcome)
            outcomes.append(outcome)
            advance()
    batch = None
    if settings.record and any(outcome.success for outcome in outcomes):
        batch = store.add_experiences(experience_arrays(outcomes), source="simulation")
    return ExecuteResult(outcomes, batch)


__all__ = ["ExecuteResult", "ExecuteSettings", "Grasp", "ReadOnlyCache", "cache_has_parts", "execute_grasps",
           "object_loader", "read_grasps"]
