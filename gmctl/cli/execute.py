"""``gmctl execute``: try planned grasps in pybullet and record the successes as experiences."""

from __future__ import annotations

from pathlib import Path

import click

from gmctl.cli.common import (
    FiniteFloat,
    always_json_option,
    emit,
    hooks,
    info,
    input_source,
    iter_ndjson,
    source_name,
    store_option,
)
from gmctl.sim.settings import DEFAULT_LOAD_FACTOR, DEFAULT_MIN_QUALITY, DEFAULT_OPEN_BY, DEFAULT_STEP


@click.command("execute")
@click.argument("source", metavar="[FILE|-]", required=False)
@store_option
@click.option("--mesh", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Mesh file of a user object (its mesh_hash must match the records').")
@click.option("--scale", type=FiniteFloat(low=0, low_open=True), default=1.0, show_default=True, help="Scale of --mesh (e.g. 0.001 for mm).")
@click.option("--min-quality", type=FiniteFloat(low=0.0), default=DEFAULT_MIN_QUALITY, show_default=True,
              help="Smallest Q1 at the reached contacts that counts as a stable grasp.")
@click.option("--open-by", type=FiniteFloat(low=0.0), default=DEFAULT_OPEN_BY, show_default=True,
              help="Opening (rad) of every finger joint before closing.")
@click.option("--step", type=FiniteFloat(low=1e-4, high=0.5), default=DEFAULT_STEP, show_default=True,
              help="Largest joint step (rad) while opening and closing.")
@click.option("--physics", is_flag=True,
              help="Also check each analytically good grasp in physics simulation (0.1-0.3 s a grasp).")
@click.option("--physics-load", type=FiniteFloat(low=0.0), default=DEFAULT_LOAD_FACTOR, show_default=True,
              help="With --physics: the pull on the object in each direction, in object weights.")
@click.option("--support-plane", is_flag=True,
              help="The object rests on a table in a stable pose: the hand must keep off the table, and "
                   "--physics is the lift test.")
@click.option("--pose-index", type=click.IntRange(min=0), default=None,
              help="With --support-plane: the stable pose (default: the record's support pose, else 0).")
@click.option("--shake", is_flag=True, help="With --support-plane --physics: also shake the lifted object.")
@click.option("--no-record", is_flag=True, help="Judge the grasps but write nothing to the store.")
@always_json_option
def command(source: str | None, store_dir: Path, mesh: Path | None, scale: float, min_quality: float, open_by: float,
            step: float, physics: bool, physics_load: float, support_plane: bool, pose_index: int | None, shake: bool,
            no_record: bool) -> None:
    """Execute planned grasps in pybullet; record the successes as experiences.

    Reads grasp records (NDJSON, gmctl.grasp/1, as gmctl plan prints them) from FILE
    or stdin. Every record is checked first; a malformed one fails the command
    (exit 3, naming its line) before anything is executed or written. For each grasp
    the hand is placed at its pose with the fingers opened by --open-by, the fingers
    close until each fingertip touches, and the grasp is judged at the contacts reached:
    force closure with Q1 >= --min-quality, no self-collision, no link but the
    fingertips touching. One gmctl.outcome/1 record a grasp goes to stdout (reason
    null on success, else invalid_plan, cannot_open, link_collision, no_contact,
    self_collision, no_force_closure or low_quality). With --physics, a grasp that passed
    all of these is also held in a pybullet dynamics simulation (the object a dynamic
    body of 500 kg/m^3, the fingers squeezing 0.05 rad further with 2 N m) and pulled by
    --physics-load times its weight along +x, -x, +y, -y, +z, -z in turn; if it moves
    more than 2 cm or turns more than 0.5 rad in any direction the grasp fails with
    physics_drop (the record's physics field says how: unstable_start, dropped or
    slipped). Only grasps that passed every check run are written to the store, as one
    experience batch at the end, pending for the next gmctl dream. Failed grasps are
    data: the exit code is 0 unless the input is bad (3).

    With --support-plane the object rests on a table in stable pose --pose-index (by
    default the pose the grasp was planned for): a hand link within 2 mm of the table
    fails the grasp (table_collision), and --physics runs the lift test instead of the
    pulls: under gravity the hand closes on the object, lifts it 10 cm in 1 s and holds
    it 1 s (--shake: then shakes it 2 cm at 2 Hz along x and y); it succeeds when the
    object came up with the hand, moving at most 2 cm and 0.5 rad in the palm frame.
    The physics record's test field says which check ran (pull or lift).

    \b
    Example:
      gmctl plan --object box -n 40 | gmctl execute
      gmctl execute grasps.ndjson --no-record | jq -c '{success, reason, quality}'
      gmctl plan --object ./cup.stl -n 10 | gmctl execute --mesh ./cup.stl
      gmctl plan --object box -n 20 | gmctl execute --physics --physics-load 2
      gmctl plan --object jug -n 10 --support-plane | gmctl execute --support-plane --physics --shake
    """
    from gmctl.sim.settings import PhysicsSettings
    from gmctl.workflow.execute import ExecuteSettings, execute_grasps, object_loader, read_grasps

    if (pose_index is not None or shake) and not support_plane:
        raise click.UsageError("--pose-index and --shake need --support-plane")
    settings = ExecuteSettings(min_quality=min_quality, open_by=open_by, step=step, physics=physics,
                               physics_settings=PhysicsSettings(load_factor=physics_load), support_plane=support_plane,
                               pose_index=pose_index, shake=shake, record=not no_record)
    source = input_source(source, "pipe grasp records into it (gmctl plan ... | gmctl execute)")
    records = iter_ndjson(source, "grasp record (gmctl.grasp/1)")
    grasps = read_grasps(records, object_loader(mesh, scale), source_name(source))
    result = execute_grasps(grasps, store_dir, settings, lambda line, outcome: emit(outcome.to_record(line=line)),
                            hooks())
    summary = f"{result.successes}/{len(result.outcomes)} grasps succeeded"
    if physics:
        summary += f" ({result.dropped} dropped in physics)"
    if no_record:
        info(f"{summary}; nothing recorded (--no-record)")
    else:
        info(f"{summary}; recorded batch {result.batch}" if result.batch else f"{summary}; nothing recorded")
