"""``gmctl evolve``: the paper's protocol as one resumable command (plan, execute, dream; repeat)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import click

from gmctl.cli.common import FiniteFloat, always_json_option, emit, info, progress, seed_option, store_option
from gmctl.cli.plan import planner_options
from gmctl.defaults import (
    EVOLVE_EVALUATE_ATTEMPTS,
    EVOLVE_EVALUATE_GRASPS,
    EVOLVE_GRASPS,
    EVOLVE_MAX_GENERATIONS,
    P5_GRASPS,
    P5_OBJECTS,
    RANDOM_PRESET,
    TRAINING_OBJECTS,
)
from gmctl.errors import InputError
from gmctl.manifold.schedule import SCHEDULES
from gmctl.manifold.stability import StabilityCriterion

#: The presets evolve accepts (``workflow.evolve.preset_names()``, without loading the core).
PRESET_NAMES = sorted(set(SCHEDULES) | {RANDOM_PRESET})


def _names(text: str) -> tuple:
    return tuple(n.strip() for n in str(text).split(",") if n.strip())


@contextmanager
def _progress_bar(total: int | None) -> Iterator[tuple[Callable, Callable]]:
    """The bar of :func:`gmctl.cli.common.progress` at the newest generation; notes through
    ``info``.

    Yields ``(advance(generation), log(message))``.
    """
    with progress("evolve", total, text="evolving: generation {task.completed}") as advance:
        yield (lambda generation: advance(to=generation)), info


@click.command("evolve")
@store_option
@seed_option
@click.option("--objects", default=",".join(TRAINING_OBJECTS), show_default=True, metavar="A,B",
              help="Training objects from the start.")
@click.option("--grasps", type=click.IntRange(min=1), default=EVOLVE_GRASPS, show_default=True,
              help="Grasps planned per object and generation (balanced-random: a random 10-30).")
@click.option("--grasps-range", default=None, metavar="LOW-HIGH",
              help="A random number of grasps per object and generation in [LOW, HIGH] instead of --grasps "
                   "(default 10-30 with --preset balanced-random).")
@click.option("--generations", type=click.IntRange(min=0), default=None, metavar="N",
              help="Evolve until the store's newest generation is N.")
@click.option("--until-stable", is_flag=True,
              help="Stop once stable with no introduction left (the criterion: see --help's text).")
@click.option("--max-generations", type=click.IntRange(min=1), default=EVOLVE_MAX_GENERATIONS,
              show_default=True, help="With --until-stable and no --generations: stop here at the latest.")
@click.option("--introduce", "introductions", multiple=True, metavar="NAME@stable[:G]|NAME@G",
              help="Add an object to the training set when stable (at G at the latest) or at generation G; repeatable, in order.")
@click.option("--preset", type=click.Choice(PRESET_NAMES), default="balanced", show_default=True,
              help="Evolution preset passed to dream (balanced-random: |M_E| random, Fig. 4b).")
@click.option("--samples", "n_samples", type=click.IntRange(min=100), default=None,
              help="N_i, manifold samples per generation (default 100000).")
@click.option("--beta", type=FiniteFloat(low=0, low_open=True), default=None, help="Override the preset's beta (rad^7; Eq. 6).")
@click.option("--rho", type=FiniteFloat(low=0, low_open=True), default=None, help="Override the preset's rho (rad^7; Eq. 6, rho >= beta).")
@click.option("--sigma", type=FiniteFloat(low=0, low_open=True), default=None, help="Override the preset's sigma (rad^2; the neighbourhood variance).")
@click.option("--m-max", type=click.IntRange(1, 64), default=None,
              help="Largest number of GMM components tried by BIC.")
@click.option("--trees", type=click.IntRange(min=1), default=10, show_default=True, help="Forest size T.")
@click.option("--depth", type=click.IntRange(min=1), default=10, show_default=True, help="Tree depth.")
@click.option("--physics", is_flag=True, help="Add the dynamics check to each execution.")
@click.option("--support-plane", is_flag=True,
              help="The objects rest on a table in a stable pose: no hand link may touch it, and --physics "
                   "lifts the object off it (the lift test) instead of pulling it in free space.")
@click.option("--pose-index", type=click.IntRange(0, 1000), default=0, show_default=True,
              help="With --support-plane: the stable pose, 0 = most probable.")
@click.option("--evaluate-every", type=click.IntRange(min=0), default=0, show_default=True, metavar="K",
              help="Evaluate R and the kd-tree by planning every K generations (0: never).")
@click.option("--evaluate-grasps", type=click.IntRange(min=1), default=EVOLVE_EVALUATE_GRASPS,
              show_default=True, help="Grasps per object of an evaluation.")
@click.option("--evaluate-attempts", type=click.IntRange(min=1), default=EVOLVE_EVALUATE_ATTEMPTS,
              show_default=True, help="Searches per evaluated grasp (epsilon counts every grasp, valid or not).")
@click.option("--evaluate-objects", default="rivella,box,pen,jug,ball,key", show_default=True, metavar="A,B",
              help="Evaluated objects (the training and introduced ones are added).")
@click.option("--stable-window", type=click.IntRange(min=1), default=StabilityCriterion.window, show_default=True,
              help="Stability: generations averaged.")
@click.option("--stable-fraction", type=FiniteFloat(low=0, high=1, low_open=True, high_open=True),
              default=StabilityCriterion.fraction, show_default=True,
              help="Stability: their mean |S_n| per experience below this share (between 0 and 1) of the phase's first.")
@click.option("--rstar", is_flag=True,
              help="At the end: train R*, compare it with R (Fig. 9) and try its grasps in physics (P.5).")
@click.option("--rstar-grasps", type=click.IntRange(min=1), default=100, show_default=True,
              help="With --rstar: grasps per object and heuristic of the comparison.")
@click.option("--p5-objects", default=",".join(P5_OBJECTS), show_default=True, metavar="A,B",
              help="With --rstar: objects of the physics check.")
@click.option("--p5-grasps", type=click.IntRange(min=1), default=P5_GRASPS, show_default=True,
              help="With --rstar: grasps per object tried in physics.")
@click.option("--rstar-min-experiences", type=click.IntRange(min=10), default=None, metavar="N",
              help="With --rstar: fewest experiences to train R* on (default 100).")
@planner_options
@always_json_option
def command(store_dir: str, seed: int, objects: str, grasps: int, grasps_range: str | None, generations: int | None, until_stable: bool, max_generations: int, introductions: tuple, preset: str,
            n_samples: int | None, beta: float | None, rho: float | None, sigma: float | None, m_max: int | None, trees: int, depth: int, physics: bool, support_plane: bool, pose_index: int, evaluate_every: int, evaluate_grasps: int, evaluate_attempts: int, evaluate_objects: str, stable_window: int,
            stable_fraction: float, rstar: bool, rstar_grasps: int, p5_objects: str, p5_grasps: int, rstar_min_experiences: int | None, iterations: int, attempts: int) -> None:
    """Run the paper's protocol: plan, execute and dream, generation after generation.

    Per generation: plan --grasps grasps on each training object with the newest R,
    execute them (the analytic Ferrari-Canny check; --physics adds the dynamics one),
    record the successes as one experience batch and dream the next generation. One
    gmctl.evolve/1 record per generation on stdout. Killed at any point, the same
    command resumes where it was: the store is the state, and a batch already recorded
    for a generation is never recorded again. Stable: the mean |S_n| per experience over
    the last --stable-window generations is below --stable-fraction of the first
    generation's since the training set last changed. --introduce NAME@stable adds an
    object at the next stable generation (Fig. 8). Every --evaluate-every K generations
    R and the kd-tree plan --evaluate-grasps grasps per object; the results go to
    STORE/evaluations/ for gmctl report --paper.

    \b
    Examples:
      gmctl evolve --generations 10
      gmctl evolve --until-stable --introduce rivella_big@stable --introduce disk@stable \\
                   --evaluate-every 10 --rstar > evolve.ndjson
      gmctl evolve --preset aggressive --samples 20000 --generations 100 --store s-aggr
    """
    from dataclasses import replace

    from gmctl.sim.support import SupportSettings
    from gmctl.store import Store
    from gmctl.workflow.evolve import Evolution, Introduction, settings_for_preset
    from gmctl.workflow.rstar import RStarSettings, evaluate_rstar

    if generations is None and not until_stable and not rstar:
        raise click.UsageError("say how long to evolve: --generations N and/or --until-stable")
    if seed < 0:
        raise click.BadParameter(f"the seed must be >= 0, got {seed}", param_hint="'--seed'")
    if pose_index and not support_plane:
        raise click.UsageError("--pose-index needs --support-plane")
    intros = tuple(Introduction.parse(text) for text in introductions)
    changes = {"n_samples": n_samples, "beta": beta, "rho": rho, "sigma": sigma, "m_max": m_max}
    if grasps_range is not None:
        low, _, high = grasps_range.partition("-")
        if not (low.strip().isdigit() and high.strip().isdigit() and 1 <= int(low) <= int(high)):
            raise click.BadParameter(f"expected LOW-HIGH with 1 <= LOW <= HIGH, e.g. 10-30, got {grasps_range!r}",
                                     param_hint="'--grasps-range'")
        changes["grasps_range"] = (int(low), int(high))
    try:
        settings = settings_for_preset(
            preset, objects=_names(objects), grasps=grasps, generations=generations, until_stable=until_stable,
            max_generations=max_generations, introductions=intros,
            forest_settings={"n_trees": trees, "max_depth": depth},
            physics=physics, support=SupportSettings(pose_index=pose_index) if support_plane else None,
            seed=seed, iterations=iterations, attempts=attempts, evaluate_every=evaluate_every,
            evaluate_grasps=evaluate_grasps, evaluate_attempts=evaluate_attempts,
            evaluate_objects=_names(evaluate_objects),
            stability=StabilityCriterion(stable_window, stable_fraction), **changes)
    except InputError as exc:  # the dreaming constants, e.g. rho below beta: a wrong command line, as in dream
        raise click.UsageError(str(exc)) from None
    if generations is None and not until_stable:
        # --rstar alone: R* on what the store has, no new generation
        settings = replace(settings, generations=0)
    store = Store(store_dir)
    with _progress_bar(settings.generations if settings.generations is not None else None) as (advance, log):
        evolution = Evolution(store, settings, log=log, progress=advance)
        made = evolution.run(emit=emit)
        newest = store.latest_generation().index
        log(f"gmctl evolve: {len(made)} generation(s) made; the store is at generation {newest}")
        if rstar:
            rstar_settings = RStarSettings(objects=settings.evaluate_objects, grasps=rstar_grasps,
                                           p5_objects=_names(p5_objects), p5_grasps=p5_grasps, seed=seed,
                                           iterations=iterations, attempts=evaluate_attempts,
                                           p5_attempts=attempts,
                                           **({"min_experiences": rstar_min_experiences} if rstar_min_experiences else {}))
            records, path = evaluate_rstar(store, rstar_settings, log=log)
            for record in records:
                emit(record)
            log(f"gmctl evolve: R against R* written to {path}")
