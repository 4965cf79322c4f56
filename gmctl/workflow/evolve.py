"""The paper's protocol (Sec. IV-A) as one resumable loop: plan, execute, record, dream; repeat.

Per generation g (the newest in the store): plan ``grasps`` grasps on each training object with
R of generation g, execute them (the analytic Ferrari-Canny check, and the dynamics check when
``physics``), record the successes as ONE experience batch, and dream generation g + 1. Objects
join the training set later (Fig. 8) at a given generation or when the evolution is stable; every
``evaluate_every`` generations R and the kd-tree are evaluated by planning and the records are
written to the store (``evaluations/``, immutable).

Resuming: the store is the whole state. The loop starts at the newest generation; the batch of
generation g is recognised by its rows (``generation`` = g, ``seed`` = the planning seed of
(seed, g, object)), so a run killed after recording and before dreaming dreams at once and never
records g's grasps twice; a run killed before recording replans them, with the same seeds, so the
same grasps. Which objects train at g, and whether the evolution is stable, is recomputed from
the stored |S_n| of every generation (:func:`training_schedule`), so a resumed run introduces
objects exactly where an uninterrupted one would.

Choices made here (the paper leaves them open):

- Stability (:func:`gmctl.manifold.stability.is_stable`, the one criterion of evolve, the report
  and the calibration): over the generations since the training set last changed (a *phase*),
  the mean |S_n| of the newest ``window`` (5) generations is at most ``fraction`` (0.5) of the
  phase's first window's.
- Planning seeds: ``SeedSequence([seed, g, crc32(object)])``, so no generation repeats another's
  grasps, and introducing an object changes no other object's grasps.
- ``balanced-random`` (Fig. 4b): per generation and object a number of grasps drawn uniformly in
  ``grasps_range`` ([10, 30], the paper's n_r, n_b) from ``SeedSequence([seed, g, crc32, 1])``;
  the paper counts experiences, this counts planned grasps (most succeed).
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from gmctl.defaults import (
    EVOLVE_EVALUATE_ATTEMPTS,
    EVOLVE_EVALUATE_GRASPS,
    EVOLVE_GRASPS,
    EVOLVE_MAX_GENERATIONS,
    RANDOM_PRESET,
    TRAINING_OBJECTS,
)
from gmctl.errors import InputError, InsufficientDataError
from gmctl.heuristic.forest import ProbabilisticForest
from gmctl.manifold.dream import dream
from gmctl.manifold.evolve import PRESETS, EvolutionParams
from gmctl.manifold.heuristics import ensure_generation, require_generation
from gmctl.manifold.stability import StabilityCriterion, is_stable
from gmctl.objects import builtin_names, load_object
from gmctl.planner.plan import DEFAULT_ATTEMPTS, plan_grasps
from gmctl.planner.search import DEFAULT_ITERATIONS
from gmctl.report.evaluate import DEFAULT_OBJECTS, Evaluator, evaluate_generation
from gmctl.sim.execute import execute_grasp, experience_arrays
from gmctl.sim.settings import ExecutionSettings
from gmctl.sim.support import SupportSettings, support_for

if TYPE_CHECKING:  # annotations only
    from gmctl.objects.load import GraspObject
    from gmctl.store import Store
    from gmctl.store.generations import Generation

EVOLVE_SCHEMA = "gmctl.evolve/1"
# the defaults --help shows live in gmctl.defaults (light: evolve --help loads no core)
DEFAULT_TRAINING = TRAINING_OBJECTS
DEFAULT_GRASPS = EVOLVE_GRASPS
DEFAULT_EVALUATE_GRASPS = EVOLVE_EVALUATE_GRASPS
DEFAULT_EVALUATE_ATTEMPTS = EVOLVE_EVALUATE_ATTEMPTS
#: n_r, n_b in [10, 30] of Fig. 4b.
RANDOM_GRASPS = (10, 30)
#: Largest generation ``until_stable`` goes to when it never becomes stable.
DEFAULT_MAX_GENERATIONS = EVOLVE_MAX_GENERATIONS
#: Word of the seed sequence of the random |M_E|, apart from the planning seeds.
_RANDOM_STREAM = 1


def preset_names() -> list[str]:
    """The presets ``evolve`` accepts: those of ``gmctl dream`` and ``balanced-random``."""
    return sorted(set(PRESETS) | {RANDOM_PRESET})


def preset_params(name: str) -> EvolutionParams:
    """The dreaming constants of a preset (``balanced-random`` dreams as ``balanced`` unless defined)."""
    if name in PRESETS:
        return PRESETS[name]
    if name == RANDOM_PRESET:
        return PRESETS["balanced"]
    raise InputError(f"unknown preset {name!r}; choose one of {', '.join(preset_names())}")


# ---------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Introduction:
    """An object that joins the training set later (Fig. 8).

    Attributes
    ----------
    object : str
        A built-in object.
    at : int or None
        The generation whose R first plans on it; None: the first generation at which the
        evolution is stable (after the introductions before it).
    latest : int or None
        With ``at`` None: join at this generation at the latest, stable or not.
    """

    object: str
    at: int | None = None
    latest: int | None = None

    @classmethod
    def parse(cls, text: str) -> "Introduction":
        """From ``NAME@stable``, ``NAME@stable:G`` (stable, or at G at the latest) or ``NAME@G``."""
        name, _, when = str(text).strip().partition("@")
        when = when.strip().lower() or "stable"
        usage = f"--introduce {text!r}: expected NAME@stable, NAME@stable:G or NAME@G, e.g. disk@stable"
        if not name:
            raise InputError(usage)
        when, _, latest = when.partition(":")
        try:
            at = None if when == "stable" else int(when)
            bound = int(latest) if latest else None
        except ValueError:
            raise InputError(f"{usage}; {text.partition('@')[2]!r} is not one of those") from None
        if (at is not None and (at < 0 or latest)) or (bound is not None and bound < 0):
            raise InputError(f"{usage}; generations are integers >= 0")
        return cls(name, at, bound)

    def label(self) -> str:
        if self.at is not None:
            return f"{self.object}@{self.at}"
        return f"{self.object}@stable" + ("" if self.latest is None else f":{self.latest}")


@dataclass(frozen=True)
class EvolveSettings:
    """Everything that determines an evolution (the same settings and seed give the same store).

    Attributes
    ----------
    objects : tuple of str
        Training objects from the start.
    grasps : int
        Grasps planned per object and generation.
    grasps_range : tuple of int or None
        (low, high): a random number of grasps per object and generation instead (Fig. 4b).
    generations : int or None
        Evolve until the store's newest generation is this one.
    until_stable : bool
        Stop once stable with no introduction left (at ``max_generations`` at the latest).
    max_generations : int
    introductions : tuple of Introduction
    preset : str
        Name recorded with each generation; ``params`` are its constants.
    params : EvolutionParams
    forest_settings : dict or None
        Forest settings of R (``n_trees``, ``max_depth``), default the paper's.
    physics : bool
        Add the dynamics check to the execution (with ``support``: the lift test).
    support : SupportSettings or None
        The objects rest on a table in a stable pose (``--support-plane``): grasps leave the table
        alone, and ``physics`` lifts the object off it; None: free space (the paper's setting).
    seed : int
    iterations, attempts : int
        Planner settings.
    evaluate_attempts : int
        Searches per evaluated grasp (:data:`DEFAULT_EVALUATE_ATTEMPTS`).
    evaluate_every : int
        Evaluate every K generations (0: never); generation 0 and the last are evaluated too.
    evaluate_grasps : int
    evaluate_objects : tuple of str
        Evaluated objects (the introduced ones are added).
    stability : StabilityCriterion
    """

    objects: tuple = DEFAULT_TRAINING
    grasps: int = DEFAULT_GRASPS
    grasps_range: tuple | None = None
    generations: int | None = None
    until_stable: bool = False
    max_generations: int = DEFAULT_MAX_GENERATIONS
    introductions: tuple = ()
    preset: str = "balanced"
    params: EvolutionParams = field(default_factory=lambda: PRESETS["balanced"])
    forest_settings: dict | None = None
    physics: bool = False
    support: SupportSettings | None = None
    seed: int = 0
    iterations: int = DEFAULT_ITERATIONS
    attempts: int = DEFAULT_ATTEMPTS
    evaluate_attempts: int = DEFAULT_EVALUATE_ATTEMPTS
    evaluate_every: int = 0
    evaluate_grasps: int = DEFAULT_EVALUATE_GRASPS
    evaluate_objects: tuple = DEFAULT_OBJECTS
    stability: StabilityCriterion = StabilityCriterion()

    def checked(self) -> "EvolveSettings":
        """Validate; return self. Raises ``InputError`` naming the bad setting."""
        known = set(builtin_names())
        names = list(self.objects) + [i.object for i in self.introductions] + list(self.evaluate_objects)
        for name in names:
            if name not in known:
                raise InputError(f"unknown object {name!r}; choose built-in objects (gmctl objects)")
        if not self.objects:
            raise InputError("give at least one training object")
        trained = list(self.objects) + [i.object for i in self.introductions]
        twice = sorted({name for name in trained if trained.count(name) > 1})
        if twice:
            raise InputError(f"{', '.join(twice)}: an object is either trained from the start (--objects) or "
                             "introduced once (--introduce), not both or twice")
        for name, value, smallest in (("grasps", self.grasps, 1), ("seed", self.seed, 0),
                                      ("evaluate_every", self.evaluate_every, 0),
                                      ("evaluate_grasps", self.evaluate_grasps, 1),
                                      ("max_generations", self.max_generations, 1),
                                      ("iterations", self.iterations, 0), ("attempts", self.attempts, 1),
                                      ("evaluate_attempts", self.evaluate_attempts, 1)):
            if isinstance(value, bool) or int(value) != value or value < smallest:
                raise InputError(f"{name} must be an integer >= {smallest}, got {value!r}")
        if self.generations is None and not self.until_stable:
            raise InputError("say how long to evolve: --generations N, --until-stable, or both")
        if self.generations is not None and self.generations < 0:
            raise InputError(f"generations must be >= 0, got {self.generations}")
        if self.grasps_range is not None:
            low, high = self.grasps_range
            if not (1 <= low <= high):
                raise InputError(f"grasps_range must be 1 <= low <= high, got {self.grasps_range}")
        if self.stability.window < 1 or not 0 < self.stability.fraction < 1:
            raise InputError("the stability window must be >= 1 and its fraction in (0, 1)")
        self.params.validate()
        return self

    def all_evaluated_objects(self) -> list[str]:
        """Evaluated objects: ``evaluate_objects``, the training ones, then the introduced ones."""
        names = list(self.evaluate_objects) + list(self.objects) + [i.object for i in self.introductions]
        return list(dict.fromkeys(names))

    def evaluation_settings(self) -> dict:
        """What names an epsilon evaluation file (its settings key)."""
        return {"grasps": self.evaluate_grasps, "seed": self.seed, "objects": self.all_evaluated_objects(),
                "iterations": self.iterations, "attempts": self.evaluate_attempts, "heuristics": ["forest", "kdtree"]}


def settings_for_preset(preset: str, **changes) -> EvolveSettings:
    """Settings of a named preset (``balanced-random`` gets its random |M_E|), with ``changes``.

    ``n_samples``, ``beta``, ``rho``, ``sigma`` and ``m_max`` among the changes replace the
    preset's dreaming constants (None: keep the preset's).
    """
    params = preset_params(preset)
    constants = {name: changes.pop(name) for name in ("n_samples", "beta", "rho", "sigma", "m_max")
                 if name in changes}
    constants = {name: value for name, value in constants.items() if value is not None}
    if constants:
        params = params.with_(**constants)
    base = EvolveSettings(preset=preset, params=params,
                          grasps_range=RANDOM_GRASPS if preset == RANDOM_PRESET else None)
    return replace(base, **changes)


# ---------------------------------------------------------------------------- seeds and counts
def _object_word(name: str) -> int:
    return zlib.crc32(name.encode("utf-8"))


def planning_seed(seed: int, generation: int, name: str) -> int:
    """The planning seed of ``name`` at ``generation`` (>= 0; different for every pair)."""
    sequence = np.random.SeedSequence([int(seed), int(generation), _object_word(name)])
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def grasps_for(settings: EvolveSettings, generation: int, name: str) -> int:
    """How many grasps are planned on ``name`` at ``generation``."""
    if settings.grasps_range is None:
        return int(settings.grasps)
    low, high = settings.grasps_range
    rng = np.random.default_rng(np.random.SeedSequence([int(settings.seed), int(generation),
                                                        _object_word(name), _RANDOM_STREAM]))
    return int(rng.integers(low, high + 1))


# ---------------------------------------------------------------------------- stability, schedule
@dataclass
class Schedule:
    """What the stored generations say about the evolution.

    Attributes
    ----------
    training : dict of int -> list of str
        The objects planned on at each generation 0 .. newest.
    introduced : dict of int -> list of str
        Objects first planned on at a generation (after 0).
    stable : dict of int -> bool
        Whether the evolution was stable at each generation.
    pending : list of Introduction
        Introductions not made yet.
    phase_start : int
        The first generation of the current phase.
    """

    training: dict
    introduced: dict
    stable: dict
    pending: list
    phase_start: int


def new_samples_series(store: Store) -> dict[int, float]:
    """|S_n| of every generation after 0 (what the stability criterion judges)."""
    return {info.index: float(info.stats.get("new_samples", 0)) for info in store.generations() if info.index > 0}


def training_schedule(series: dict[int, float], newest: int, settings: EvolveSettings) -> Schedule:
    """Replay the introductions and the stability test over generations 0 .. ``newest``.

    Parameters
    ----------
    series : dict of int -> float
        :func:`new_samples_series` of the store.
    newest : int
        The newest generation.
    settings : EvolveSettings

    Returns
    -------
    Schedule
    """
    active = list(settings.objects)
    pending = list(settings.introductions)
    phase_start = 1
    training, introduced, stable = {}, {}, {}
    for g in range(newest + 1):
        phase = [series[x] for x in range(phase_start, g + 1) if x in series]
        stable[g] = is_stable(phase, settings.stability)
        joining = [i for i in pending if i.at is not None and i.at <= g]
        waiting = [i for i in pending if i.at is None]
        if waiting and not joining and (stable[g] or (waiting[0].latest is not None and g >= waiting[0].latest)):
            joining = [waiting[0]]  # one object per stable phase, in the order given
        for intro in joining:
            pending.remove(intro)
            active.append(intro.object)
        if joining:
            introduced[g] = [i.object for i in joining]
            phase_start = g + 1  # the first generation dreamt with the new object's experiences
        training[g] = list(active)
    return Schedule(training, introduced, stable, pending, phase_start)


# ---------------------------------------------------------------------------- one generation
def recorded_batch(store: Store, generation: int, seeds: set) -> str | None:
    """A pending batch holding the grasps planned at ``generation`` with one of ``seeds``, or None."""
    pending = store.pending_batches()
    if not pending:
        return None
    experiences = store.load_experiences(pending)
    mine = (np.asarray(experiences.generation) == generation) & np.isin(np.asarray(experiences.seed),
                                                                          sorted(seeds))
    return str(np.asarray(experiences.batch)[mine][0]) if mine.any() else None


class Evolution:
    """Runs an evolution on a store (see the module docstring).

    Parameters
    ----------
    store : gmctl.store.Store
    settings : EvolveSettings
    on_event : callable, optional
        ``on_event(name, generation)`` at ``planned``, ``recorded``, ``dreamed`` and ``evaluated``;
        tests raise in it to simulate a kill.
    log : callable, optional
        ``log(message)``: one line for people per generation.
    progress : callable, optional
        ``progress(generation)`` after each generation.
    """

    def __init__(self, store: Store, settings: EvolveSettings, on_event: Callable | None = None,
                 log: Callable | None = None, progress: Callable | None = None):
        self.store = store
        self.settings = settings.checked()
        self.on_event = on_event or (lambda name, generation: None)
        self.log = log or (lambda message: None)
        self.progress = progress or (lambda generation: None)
        self._objects: dict = {}
        self._evaluator = Evaluator(store, settings.evaluate_grasps, settings.seed, settings.iterations,
                                    settings.evaluate_attempts)

    def grasp_object(self, name: str) -> GraspObject:
        if name not in self._objects:
            self._objects[name] = load_object(name)
        return self._objects[name]

    # ---- the stop rule
    def target(self) -> int:
        """The last generation this run may reach."""
        s = self.settings
        if s.generations is not None:
            return int(s.generations)
        return int(s.max_generations)

    def finished(self, newest: int, schedule: Schedule) -> bool:
        """Whether the run is done at generation ``newest``."""
        if newest >= self.target():
            return True
        return bool(self.settings.until_stable and schedule.stable.get(newest) and not schedule.pending
                    and newest not in schedule.introduced)

    # ---- the loop
    def run(self, emit: Callable | None = None) -> list[dict]:
        """Evolve until finished; ``emit(record)`` each generation's ``gmctl.evolve/1`` record.

        Returns
        -------
        list of dict
            The records of the generations this call made.
        """
        emit = emit or (lambda record: None)
        s = self.settings
        latest = ensure_generation(self.store, s.params, s.seed, on_bootstrap=self.log)
        self.progress(latest.index)  # a resumed run starts where the store is
        made: list = []
        while True:
            newest = latest.index
            self.evaluate_missing(newest)
            schedule = training_schedule(new_samples_series(self.store), newest, s)
            if self.finished(newest, schedule):
                self.evaluate_missing(newest, final=True)
                return made
            record = self.step(latest, schedule)
            made.append(record)
            emit(record)
            self.progress(record["generation"])
            latest = ensure_generation(self.store, s.params, s.seed)  # the generation just written

    def step(self, latest: Generation, schedule: Schedule) -> dict:
        """Plan, execute and record at generation ``latest`` (unless recorded), then dream the next."""
        s = self.settings
        g = latest.index
        names = schedule.training[g]
        seeds = {name: planning_seed(s.seed, g, name) for name in names}
        timings = {"plan": 0.0, "execute": 0.0, "dream": 0.0}
        batch = recorded_batch(self.store, g, set(seeds.values()))
        resumed = batch is not None
        per_object = {}
        if batch is None:
            forest = ProbabilisticForest.from_arrays(latest.forest_arrays)
            execution = ExecutionSettings(physics=s.physics)
            outcomes = []
            for name in names:
                obj = self.grasp_object(name)
                started = time.perf_counter()
                support = support_for(obj, s.support) if s.support is not None else None
                records = list(plan_grasps(obj, forest, "forest", grasps_for(s, g, name), seeds[name],
                                           iterations=s.iterations, attempts=s.attempts, generation=g,
                                           cache=self.store, support=support))
                timings["plan"] += time.perf_counter() - started
                started = time.perf_counter()
                mine = [execute_grasp(r, obj, settings=execution, support=support) for r in records]
                timings["execute"] += time.perf_counter() - started
                per_object[name] = {"planned": len(records), "valid": sum(bool(r["valid"]) for r in records),
                                    "succeeded": sum(o.success for o in mine)}
                outcomes += mine
            self.on_event("planned", g)
            batch = self.store.add_experiences(experience_arrays(outcomes), source="simulation")
            if batch is None:
                raise InsufficientDataError(
                    f"no grasp planned at generation {g} succeeded on {', '.join(names)}; nothing to dream "
                    "from: plan more grasps (--grasps) or check the objects")
        self.on_event("recorded", g)
        started = time.perf_counter()
        with self.store.lock(timeout=600.0):
            summary = dream(self.store, s.params, s.seed, s.forest_settings)
        timings["dream"] = time.perf_counter() - started
        if summary is None:  # another process dreamt our batch meanwhile: go on from its generation
            summary_record = {}
        else:
            summary_record = summary.record()
        self.on_event("dreamed", g)
        newest = require_generation(self.store)
        series = new_samples_series(self.store)
        after = training_schedule(series, newest.index, s)
        stats = newest.info.stats
        experiences = int(stats.get("experiences", newest.info.n_experiences))
        record = {
            "schema": EVOLVE_SCHEMA,
            "generation": newest.index,
            "planned_at": g,
            "seed": s.seed,
            "preset": s.preset,
            "objects": names,
            "introduced": schedule.introduced.get(g, []),
            "planning_seeds": seeds,
            "grasps": per_object,
            "resumed": resumed,
            "batch": batch,
            "experiences": experiences,
            "new_samples": int(stats.get("new_samples", 0)),
            "new_samples_per_experience": series.get(newest.index),
            "components": int(stats.get("components", 0)),
            "holdout_error_m": stats.get("holdout_error_m"),
            "kdtree_holdout_error_m": stats.get("kdtree_holdout_error_m"),
            "stable": bool(after.stable.get(newest.index, False)),
            "samples": int(newest.info.n_samples),
            "dream_timings_s": summary_record.get("timings_s", {}),
            "timings_s": {k: round(v, 4) for k, v in timings.items()},
        }
        self.log(f"gmctl evolve: generation {newest.index}: {', '.join(names)}; "
                 + ("batch recorded before, " if resumed else
                    f"{sum(p['succeeded'] for p in per_object.values())}/"
                    f"{sum(p['planned'] for p in per_object.values())} grasps succeeded, ")
                 + f"|S_n| = {record['new_samples']} ({experiences} experiences), "
                 f"m = {record['components']}, stable: {'yes' if record['stable'] else 'no'}")
        return record

    # ---- evaluations
    def evaluation_due(self, generation: int) -> bool:
        k = self.settings.evaluate_every
        return bool(k) and generation % k == 0

    def evaluate_missing(self, newest: int, final: bool = False) -> list:
        """Evaluate every due generation up to ``newest`` that has no evaluation file yet.

        ``final``: also the newest generation (the end of the run), when evaluations are on.
        """
        if not self.settings.evaluate_every:
            return []
        due = [g for g in range(newest + 1) if self.evaluation_due(g)]
        if final and newest not in due:
            due.append(newest)
        written = []
        for g in due:
            path = self.evaluate(g)
            if path is not None:
                written.append(path)
        return written

    def evaluate(self, generation: int) -> Path | None:
        """Write the epsilon evaluation of ``generation`` unless it exists; its path or None."""
        settings = self.settings.evaluation_settings()
        if self.store.find_evaluation("epsilon", generation, settings) is not None:
            return None
        started = time.perf_counter()
        records = evaluate_generation(self.store, generation, settings["objects"], self.settings.evaluate_grasps,
                                      self.settings.seed, ("forest", "kdtree"), evaluator=self._evaluator)
        path = self.store.write_evaluation("epsilon", generation, settings, records)
        self.on_event("evaluated", generation)
        forest = {r["object"]["name"]: r["error_before_m"]["mean"] for r in records if r["heuristic"] == "forest"}
        shown = ", ".join(f"{n} {1000 * v:.1f}" for n, v in forest.items() if v is not None)
        self.log(f"gmctl evolve: evaluated generation {generation} ({self.settings.evaluate_grasps} grasps per "
                 f"object, {time.perf_counter() - started:.0f} s): R's epsilon (mm) {shown}")
        return path
