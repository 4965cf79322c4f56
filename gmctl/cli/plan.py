"""``gmctl plan``: plan fingertip grasps on an object, one gmctl.grasp/1 record a line."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import click

from gmctl.cli.common import (
    FiniteFloat,
    always_json_option,
    emit,
    info,
    planner_options,
    progress,
    seed_option,
    store_option,
)
from gmctl.defaults import PLANNER_ALPHA as DEFAULT_ALPHA
from gmctl.errors import EXIT_FAILURE, InputError
from gmctl.hand.model import FINGERTIP_NAMES
from gmctl.heuristic.base import KINDS

if TYPE_CHECKING:
    from gmctl.objects import GraspObject
    from gmctl.planner.region import ContactRegion

#: --region-fingers: the region holds all contacts, any one, or the named finger's (as planner.region).
FINGER_CHOICES = ("all", "any", *FINGERTIP_NAMES)


def contact_region(ctx: click.Context, box: str | None, near: str | None, radius: float | None,
                   fingers: str | None = None) -> ContactRegion | None:
    """The ``ContactRegion`` of ``--region`` / ``--near`` / ``--radius`` / ``--region-fingers`` (None: none given).

    Malformed values are usage errors (exit 2), named by their option.
    """
    from gmctl.planner.region import ContactRegion

    if box is None and near is None and radius is None:
        if fingers is not None:
            raise click.UsageError("--region-fingers needs --region or --near/--radius", ctx=ctx)
        return None
    if (near is None) != (radius is None):
        raise click.UsageError("--near X,Y,Z and --radius R go together (the ball the contacts lie in)", ctx=ctx)
    try:
        return ContactRegion.from_text(box=box, near=near, radius=radius, fingers=fingers or "all")
    except InputError as exc:
        hint = "'--region'" if box is not None and "centre" not in str(exc) else "'--near'"
        raise click.BadParameter(str(exc), ctx=ctx, param_hint=hint) from None




@click.command("plan")
@click.option("--object", "object_names", metavar="NAME", multiple=True,
              help="A built-in object (see 'gmctl objects'); repeat for several.")
@click.option("--mesh", "meshes", type=click.Path(dir_okay=False, path_type=Path), multiple=True,
              help="A mesh file (STL, OBJ, PLY, OFF); repeat for several.")
@click.option("--scale", type=FiniteFloat(low=0, low_open=True), default=1.0, show_default=True,
              help="Scale of every --mesh (e.g. 0.001 for mm).")
@click.option("--objects-from", "objects_from", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A file naming objects, one built-in name or mesh path a line with an optional scale "
                   "after it ('#' comments).")
@click.option("-n", "count", type=click.IntRange(0, 10**6), default=1, show_default=True,
              help="Number of grasps per object.")
@click.option("--heuristic", "kind", type=click.Choice(KINDS), default="forest", show_default=True,
              help="forest: R of the newest generation; kdtree: the baseline of ref. [14]; rstar: R* "
                   "(objective R* alone; falls back to forest on objects R* has not seen).")
@click.option("--alpha", type=FiniteFloat(low=0.0), default=None,
              help=f"Weight (>= 0) of R in Gamma = Q + alpha R (default forest {DEFAULT_ALPHA['forest']}, "
                   f"kdtree {DEFAULT_ALPHA['kdtree']}; unused by rstar).")
@click.option("--allow-duplicates", is_flag=True,
              help="Allow grasps with the same contacts (by default every grasp of an object is distinct).")
@click.option("--support-plane", is_flag=True,
              help="The object rests on a table in a stable pose; no hand link may touch the table.")
@click.option("--pose-index", type=click.IntRange(min=0), default=0, show_default=True,
              help="With --support-plane: the stable pose, 0 = most probable.")
@click.option("--region", "region_box", metavar="X0,Y0,Z0,X1,Y1,Z1", default=None,
              help="Plan only grasps whose three contacts lie in this box (object frame, m), e.g. the jug's "
                   "handle: -0.095,-0.015,-0.06,-0.053,0.015,0.06.")
@click.option("--near", "region_near", metavar="X,Y,Z", default=None,
              help="With --radius: plan only grasps whose three contacts lie within --radius of this point "
                   "(object frame, m; with --region too: in both).")
@click.option("--radius", "region_radius", type=FiniteFloat(low=0, low_open=True), default=None,
              help="With --near: the radius (m) of the ball the contacts lie in.")
@click.option("--region-fingers", type=click.Choice(FINGER_CHOICES), default=None,
              help="Whose contacts lie in the region: all three (default), at least one (any: e.g. one on a "
                   "handle, the others where they hold best), or one finger's.")
@click.option("--jobs", type=click.IntRange(min=1), default=None,
              help="Processes planning objects in parallel (default: the number of cores).")
@planner_options
@store_option
@seed_option
@click.pass_context
@always_json_option
def command(ctx: click.Context, object_names: tuple[str, ...], meshes: tuple[Path, ...], scale: float,
            objects_from: Path | None, count: int, kind: str,
            alpha: float | None, allow_duplicates: bool, support_plane: bool, pose_index: int | None,
            region_box: str | None, region_near: str | None, region_radius: float | None, region_fingers: str | None,
            jobs: int | None, iterations: int, attempts: int, store_dir: Path, seed: int) -> None:
    """Plan N fingertip grasps on each object; one gmctl.grasp/1 JSON record a line on stdout.

    Each grasp is an HFTS search maximising Q1 + alpha R (R* alone with --heuristic rstar),
    realised with the heuristic's hand configuration, post-optimised and checked; an invalid
    one is re-planned up to --attempts times. Records carry the object, contacts, joints, the
    hand pose (palm in the object frame), quality, errors and validity. No two grasps of an
    object have the same contacts (unless --allow-duplicates); when fewer distinct grasps
    exist, a line on stderr says so and those are returned. With --support-plane the object
    rests on a table in stable pose --pose-index (records carry it as support) and a grasp
    whose hand comes within 2 mm of the table is invalid and re-planned. Several objects
    (--object, --mesh, --objects-from, in that order) are planned in --jobs processes; the
    records come object by object, the same as with --jobs 1. --region and/or --near/--radius
    restrict the contacts to a part of each object, all three or as --region-fingers says
    (records carry it as region; exit 2 when it holds no surface point). Uses the newest generation of
    the store (an empty store is bootstrapped first). Exit code 1 when some grasp found no
    valid realisation (its record is still printed, valid false); 3 for a bad object or mesh.

    \b
    Examples:
      gmctl plan --object rivella -n 10 > grasps.ndjson
      gmctl plan --mesh mug.stl --scale 0.001 -n 5 --heuristic kdtree --seed 3
      gmctl plan --object box --object pen -n 20 --jobs 2 | gmctl execute
      gmctl plan --object jug -n 10 --support-plane | gmctl execute --physics
      gmctl plan --object jug -n 10 --region -0.095,-0.015,-0.06,-0.053,0.015,0.06 --region-fingers any
    """
    from gmctl.sim.support import SupportSettings
    from gmctl.workflow.plan_many import ObjectSpec, PlanSettings, available_cores, plan_objects, read_object_list

    specs = [ObjectSpec(name) for name in object_names] + [ObjectSpec(str(mesh), scale) for mesh in meshes]
    if objects_from is not None:
        specs += read_object_list(objects_from)
    if not specs:
        raise click.UsageError("give at least one of --object NAME, --mesh PATH or --objects-from FILE", ctx=ctx)
    if seed < 0:
        raise click.BadParameter(f"the seed must be >= 0, got {seed}", ctx=ctx, param_hint="'--seed'")
    if alpha is not None and not math.isfinite(alpha):
        raise click.BadParameter(f"alpha must be a finite number, got {alpha}", ctx=ctx, param_hint="'--alpha'")
    if pose_index and not support_plane:
        raise click.UsageError("--pose-index needs --support-plane", ctx=ctx)
    region = contact_region(ctx, region_box, region_near, region_radius, region_fingers)
    settings = PlanSettings(kind=kind, count=count, seed=seed, alpha=alpha, iterations=iterations, attempts=attempts,
                            distinct=not allow_duplicates,
                            support=SupportSettings(pose_index=pose_index) if support_plane else None,
                            region=region)
    jobs = available_cores() if jobs is None else jobs
    tally = {}   # object name -> [records, valid, kind used, generation]
    failed = []
    order = []

    skipped = {}

    def on_object(obj: GraspObject) -> None:
        order.append(obj.name)

    def on_skip(obj: GraspObject, message: str) -> None:
        skipped[obj.name] = message

    with progress(f"planning {count} grasps on {len(specs)} object(s)", count * len(specs)) as advance:
        for record in plan_objects(specs, store_dir, settings, jobs=jobs, on_object=on_object, on_bootstrap=info,
                                   on_skip=on_skip if len(specs) > 1 else None):
            name = record["object"]["name"]
            if name not in tally:
                tally[name] = [0, 0, record["heuristic"], record["generation"]]
                if record.get("note"):
                    info(f"gmctl plan: note: {record['note']}")
            tally[name][0] += 1
            tally[name][1] += bool(record["valid"])
            emit(record)
            advance()
            if not record["valid"]:
                failed.append(f"{name}:{record['index']}" if len(specs) > 1 else str(record["index"]))
    for name in order:
        if name in skipped:
            info(f"gmctl plan: no grasp planned on {name}: {skipped[name]}")
            continue
        returned, valid, used, generation = tally.get(name, [0, 0, kind, None])
        made_by = f"heuristic {used}" + (f", generation {generation}" if generation is not None else "")
        info(f"gmctl plan: {valid}/{count} valid grasps on {name} ({made_by}, seed {seed})")
        if returned < count:
            info(f"gmctl plan: only {returned} distinct grasps found on {name} (asked for {count}); "
                 "pass --allow-duplicates to get repeats, or more --attempts")
    if count == 0:
        info(f"gmctl plan: -n 0: nothing planned on {len(specs)} object(s)")
    if failed:
        shown = ", ".join(failed[:10]) + (" ..." if len(failed) > 10 else "")
        info(f"gmctl plan: no valid grasp within {attempts} attempts for grasp(s) {shown}")
    if failed or skipped:
        ctx.exit(EXIT_FAILURE)
