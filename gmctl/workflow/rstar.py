"""R* at the end of an evolution: train it, compare it with R (Fig. 9), try its grasps in physics (P.5).

Once the evolution is stable the paper trains R* on every experience (Sec. III-D) and compares
R and R* over 100 simulated grasps per object (Fig. 9: Err, Q, planning time), then runs R*'s
grasps on a real robot (P.5: 27 of 30 pick-and-place trials succeeded). Here the robot is the
dynamics check of ``gmctl execute --physics`` (:func:`gmctl.sim.physics.physics_check`): the
object held by the planned grasp and pulled by its weight in six directions.

Both results go into ONE ``rstar`` evaluation file of the generation (``evaluations/``): the
``gmctl.evaluation/1`` records of R and R* per object, then one ``gmctl.rstar_physics/1``
record per P.5 object. R* falls back to R where it has no data (``RStar.covers``), and the
records say so (``fallback``).

Choices made here: P.5's objects default to rivella, box, pen, jug and ball (the evaluation
objects R* has data for; the paper's robot objects were rivella, glue, crayola, toblerone and
cheezit, with R* trained on them), six grasps each as the paper's six trials per object.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from gmctl import defaults
from gmctl.errors import StoreError
from gmctl.heuristic.forest import ProbabilisticForest
from gmctl.heuristic.rstar import MIN_EXPERIENCES, RStar, train_rstar
from gmctl.manifold.heuristics import require_generation
from gmctl.objects import load_object
from gmctl.planner.plan import DEFAULT_ATTEMPTS, plan_grasps
from gmctl.planner.search import DEFAULT_ITERATIONS
from gmctl.report.evaluate import DEFAULT_OBJECTS, Evaluator
from gmctl.sim.execute import execute_grasp
from gmctl.sim.settings import ExecutionSettings

if TYPE_CHECKING:  # annotations only
    from gmctl.store import Store

PHYSICS_SCHEMA = "gmctl.rstar_physics/1"
#: The objects of the P.5 check and the trials per object (the paper: six per object, 30 in all).
#: (gmctl.defaults, where evolve --help reads them without the core)
P5_OBJECTS, P5_GRASPS = defaults.P5_OBJECTS, defaults.P5_GRASPS
#: The paper's own P.5 result (Fig. 11): successful real pick-and-place trials.
PAPER_P5 = (27, 30)
#: Plans per P.5 trial until one is valid (the paper re-planned until a grasp was reachable).
P5_MAX_PLANS = 10
#: The failure of a P.5 trial none of whose plans was valid.
NO_VALID_PLAN = "no_valid_plan"
#: Word of the P.5 planning seed, apart from the evaluation's.
_P5_STREAM = 5


@dataclass(frozen=True)
class RStarSettings:
    """How R* is compared with R and checked in physics.

    Attributes
    ----------
    objects : tuple of str
        Objects of the Fig. 9 comparison.
    grasps : int
        Grasps per object and heuristic (the paper: 100).
    p5_objects : tuple of str
    p5_grasps : int
        Trials per P.5 object: each plans until a grasp is valid and tries it in physics.
    seed : int
    iterations, attempts : int
        Planner settings of the comparison (one search per grasp by default, as the evaluations).
    p5_attempts : int
        Searches per P.5 grasp until one is valid (a robot would re-plan too).
    min_experiences : int
        Fewest experiences R* is trained on (``gmctl.heuristic.rstar.MIN_EXPERIENCES``; the quick
        run of the tests lowers it).
    """

    objects: tuple = DEFAULT_OBJECTS
    grasps: int = 100
    p5_objects: tuple = P5_OBJECTS
    p5_grasps: int = P5_GRASPS
    seed: int = 0
    iterations: int = DEFAULT_ITERATIONS
    attempts: int = 1
    p5_attempts: int = DEFAULT_ATTEMPTS
    min_experiences: int = MIN_EXPERIENCES

    def key(self, generation: int, rstar_version: int) -> dict:
        """The settings that name the ``rstar`` evaluation file."""
        return {"objects": list(self.objects), "grasps": self.grasps, "p5_objects": list(self.p5_objects),
                "p5_grasps": self.p5_grasps, "seed": self.seed, "iterations": self.iterations,
                "attempts": self.attempts, "p5_attempts": self.p5_attempts, "p5_max_plans": P5_MAX_PLANS,
                "generation": int(generation),
                "rstar_version": int(rstar_version)}


def ensure_rstar(store: Store, seed: int, log: Callable | None = None, min_experiences: int = MIN_EXPERIENCES) -> tuple[RStar, int]:
    """The newest R* when it saw every experience batch and the newest generation; else train one.

    Returns
    -------
    rstar : RStar
    version : int

    Raises
    ------
    InsufficientDataError
        Fewer experiences than R* needs.
    """
    latest = require_generation(store)
    batches = store.experience_batches()
    stored = store.latest_rstar()
    if (stored is not None and sorted(stored.batches) == sorted(batches)
            and stored.meta.get("generation") == latest.index):
        return RStar.from_stored(stored), int(stored.version)
    with store.lock(timeout=600.0):
        experiences = store.load_experiences(batches)
        model = train_rstar(experiences, seed=seed, generation=latest.index, min_experiences=min_experiences)
        path = store.write_rstar(model.forest.to_arrays(), model.meta, batches)
    if log is not None:
        log(f"gmctl evolve: R* trained on {model.meta['experiences']} experiences "
            f"({', '.join(model.meta['objects'])}) at generation {latest.index} -> {path}")
    model_file = store.latest_rstar()
    if model_file is None:  # written just above; gone only if the store's folder was changed meanwhile
        raise StoreError(f"the R* just written to {path} is not in the store; check {store.root}")
    return RStar.from_stored(model_file), int(model_file.version)


def physics_trials(store: Store, rstar: RStar, forest: Any, generation: int, name: str, grasps: int, seed: int,
                   iterations: int = DEFAULT_ITERATIONS, attempts: int = DEFAULT_ATTEMPTS,
                   max_plans: int = P5_MAX_PLANS) -> dict:
    """``grasps`` trials on ``name``: plan with R* (R where R* has no data) until a grasp is valid, try it in physics.

    As on the paper's robot (Fig. 11), a trial plans grasps anew until one is valid (reachable
    without collision), at most ``max_plans`` of them, and executes that one; the record keeps
    how many plans each trial needed (the paper's #Trials).

    Returns
    -------
    dict
        A ``gmctl.rstar_physics/1`` record: ``object``, ``heuristic_used``, ``fallback``, ``grasps``
        (trials), ``planned_valid`` (trials that found a valid grasp), ``successes`` (trials whose
        grasp passed every check, the dynamics one included), ``plans`` (per trial), ``reasons``
        (failure reason -> count; ``no_valid_plan`` when none of the plans was valid), ``seed``,
        ``generation``, ``time_s``.
    """
    obj = load_object(name)
    covered = rstar.covers(obj)
    kind, heuristic = ("rstar", rstar) if covered else ("forest", forest)
    p5_seed = int(np.random.SeedSequence([int(seed), int(generation), _P5_STREAM]).generate_state(1)[0])
    started = time.perf_counter()
    plans: list = []
    outcomes: list = []
    reasons: Counter[str] = Counter()
    for trial in range(int(grasps)):
        trial_seed = int(np.random.SeedSequence([p5_seed, trial]).generate_state(1)[0])
        chosen, used = None, 0
        for record in plan_grasps(obj, heuristic, kind, max_plans, trial_seed, iterations=iterations,
                                  attempts=attempts, generation=generation, cache=store):
            used += 1
            if record["valid"]:
                chosen = record
                break
        plans.append(used)
        if chosen is None:
            reasons[NO_VALID_PLAN] += 1
            continue
        outcome = execute_grasp(chosen, obj, settings=ExecutionSettings(physics=True))
        outcomes.append(outcome)
        if not outcome.success:
            reasons[str(outcome.reason)] += 1   # a failed execution names its reason
    return {"schema": PHYSICS_SCHEMA, "object": {"name": obj.name, "mesh_hash": obj.mesh_hash},
            "heuristic_used": kind, "fallback": not covered, "grasps": int(grasps),
            "planned_valid": len(outcomes), "successes": int(sum(o.success for o in outcomes)),
            "plans": plans, "reasons": dict(sorted(reasons.items())), "seed": p5_seed,
            "generation": int(generation), "time_s": round(time.perf_counter() - started, 3)}


def evaluate_rstar(store: Store, settings: RStarSettings, log: Callable | None = None) -> tuple[list, object]:
    """Train (or reuse) R*, compare it with R (Fig. 9) and try its grasps in physics (P.5).

    The result is written once as the ``rstar`` evaluation of the newest generation; a second
    call with the same settings and R* reads it back.

    Returns
    -------
    records : list of dict
        ``gmctl.evaluation/1`` records (``forest`` and ``rstar`` per object) then the
        ``gmctl.rstar_physics/1`` records.
    path : Path
        The evaluation file.
    """
    log = log or (lambda message: None)
    rstar, version = ensure_rstar(store, settings.seed, log, settings.min_experiences)
    generation = require_generation(store)
    key = settings.key(generation.index, version)
    found = store.find_evaluation("rstar", generation.index, key)
    if found is not None:
        return found.records, found.path
    evaluator = Evaluator(store, settings.grasps, settings.seed, settings.iterations, settings.attempts)
    records = []
    for name in settings.objects:
        for kind in ("forest", "rstar"):
            records.append(evaluator.evaluate(generation.index, name, kind))
        r, star = records[-2], records[-1]
        log(f"gmctl evolve: Fig. 9 {name}: R err {100 * r['error_before_m']['mean']:.2f} cm, "
            f"Q {_mean(r['quality'])}; R*{' (-> R)' if star['fallback'] else ''} err "
            f"{100 * star['error_before_m']['mean']:.2f} cm, Q {_mean(star['quality'])}")
    forest = ProbabilisticForest.from_arrays(generation.forest_arrays)
    for name in settings.p5_objects:
        trial = physics_trials(store, rstar, forest, generation.index, name, settings.p5_grasps, settings.seed,
                               settings.iterations, settings.p5_attempts)
        records.append(trial)
        log(f"gmctl evolve: P.5 {name}: {trial['successes']}/{trial['grasps']} trials held in physics "
            f"({np.mean(trial['plans']):.1f} plans per trial until a valid grasp, heuristic {trial['heuristic_used']})")
    path = store.write_evaluation("rstar", generation.index, key, records)
    return records, path


def _mean(stat: dict) -> str:
    return "-" if stat.get("mean") is None else f"{stat['mean']:.3f}"
