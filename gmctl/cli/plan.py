"""``gmctl plan``: plan fingertip grasps on an object, one gmctl.grasp/1 record a line."""

from __future__ import annotations

import math
from pathlib import Path

import click

from gmctl.cli.common import emit, info, progress, seed_option, store_option
from gmctl.errors import EXIT_FAILURE
from gmctl.planner.plan import DEFAULT_ATTEMPTS
from gmctl.planner.search import DEFAULT_ALPHA, DEFAULT_ITERATIONS, KINDS


def load_planner_heuristic(store, kind: str, obj, seed: int):
    """The heuristic to plan on ``obj`` with, falling back from R* to R where R* has no data.

    The decision is ``gmctl.heuristic.loading.planner_heuristic``'s (by the data, not the mesh);
    this adds the bootstrap's progress bar and messages.

    Returns
    -------
    heuristic, kind_used, generation, note (str or None)
    """
    from gmctl.heuristic.loading import planner_heuristic

    if store.latest_generation() is None:
        with progress("bootstrapping: sampling C_free", None) as advance:
            return planner_heuristic(store, kind, obj, seed=seed, on_bootstrap=info, progress=advance)
    return planner_heuristic(store, kind, obj, seed=seed, on_bootstrap=info)


def planner_options(f):
    """``--iterations`` and ``--attempts``: the planner's settings (also used by ``gmctl report``)."""
    f = click.option("--attempts", type=click.IntRange(min=1), default=DEFAULT_ATTEMPTS, show_default=True,
                     help="Searches per grasp until one is realised validly.")(f)
    return click.option("--iterations", type=click.IntRange(min=0), default=DEFAULT_ITERATIONS,
                        show_default=True, help="Hill-climbing iterations per HFTS level.")(f)


@click.command("plan")
@click.option("--object", "object_name", metavar="NAME", default=None,
              help="A built-in object (see 'gmctl objects').")
@click.option("--mesh", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A mesh file (STL, OBJ, PLY, OFF) instead of --object.")
@click.option("--scale", type=float, default=1.0, show_default=True, help="Scale of --mesh (e.g. 0.001 for mm).")
@click.option("-n", "count", type=click.IntRange(min=0), default=1, show_default=True, help="Number of grasps.")
@click.option("--heuristic", "kind", type=click.Choice(KINDS), default="forest", show_default=True,
              help="forest: R of the newest generation; kdtree: the baseline of ref. [14]; rstar: R* "
                   "(objective R* alone; falls back to forest on objects R* has not seen).")
@click.option("--alpha", type=float, default=None,
              help=f"Weight of R in Gamma = Q + alpha R (default forest {DEFAULT_ALPHA['forest']}, "
                   f"kdtree {DEFAULT_ALPHA['kdtree']}; unused by rstar).")
@planner_options
@store_option
@seed_option
@click.pass_context
def command(ctx, object_name, mesh, scale, count, kind, alpha, iterations, attempts, store_dir, seed):
    """Plan N fingertip grasps on an object; one gmctl.grasp/1 JSON record a line on stdout.

    Each grasp is an HFTS search maximising Q1 + alpha R (R* alone with --heuristic rstar),
    realised with the heuristic's hand configuration, post-optimised and checked; an invalid
    one is re-planned up to --attempts times. Records carry contacts, joints, the hand pose
    (palm in the object frame), quality, errors and validity. Uses the newest generation of
    the store (an empty store is bootstrapped first). Exit code 1 when some grasp found no
    valid realisation (its record is still printed, valid false); 3 for a bad object or mesh.

    \b
    Examples:
      gmctl plan --object rivella -n 10 > grasps.ndjson
      gmctl plan --mesh mug.stl --scale 0.001 -n 5 --heuristic kdtree --seed 3
      gmctl plan --object box -n 40 | gmctl execute
    """
    from gmctl.objects import load_object
    from gmctl.planner.plan import plan_grasps
    from gmctl.store import Store

    if (object_name is None) == (mesh is None):
        raise click.UsageError("give exactly one of --object NAME or --mesh PATH", ctx=ctx)
    if seed < 0:
        raise click.BadParameter(f"the seed must be >= 0, got {seed}", ctx=ctx, param_hint="'--seed'")
    if alpha is not None and not math.isfinite(alpha):
        raise click.BadParameter(f"alpha must be a finite number, got {alpha}", ctx=ctx, param_hint="'--alpha'")
    # the object first: a bad one fails before anything is read or written
    obj = load_object(object_name if object_name is not None else mesh, scale=scale)
    store = Store(store_dir)
    heuristic, used, generation, note = load_planner_heuristic(store, kind, obj, seed)
    if note:
        info(f"gmctl plan: note: {note}")
    failed = []
    with progress(f"planning {count} grasps on {obj.name}", count) as advance:
        for record in plan_grasps(obj, heuristic, used, count, seed, alpha=alpha, iterations=iterations,
                                  attempts=attempts, generation=generation, cache=store):
            if note:
                record["note"] = note
            emit(record)
            advance()
            if not record["valid"]:
                failed.append(record["index"])
    info(f"gmctl plan: {count - len(failed)}/{count} valid grasps on {obj.name} "
         f"(heuristic {used}, generation {generation}, seed {seed})")
    if failed:
        shown = ", ".join(str(i) for i in failed[:10]) + (" ..." if len(failed) > 10 else "")
        info(f"gmctl plan: no valid grasp within {attempts} attempts for grasp(s) {shown}")
        ctx.exit(EXIT_FAILURE)
