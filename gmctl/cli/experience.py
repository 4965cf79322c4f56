"""``gmctl experience``: import experiences made elsewhere (e.g. on a real robot)."""

from __future__ import annotations

from pathlib import Path

import click

from gmctl.cli.common import always_json_option, emit, info, input_source, iter_ndjson, source_name, store_option


@click.group()
def command() -> None:
    """Import experiences made elsewhere into the store.

    \b
    Example:
      gmctl experience add robot-grasps.ndjson
    """


@command.command()
@click.argument("source", metavar="[FILE|-]", required=False)
@store_option
@click.option("--dry-run", is_flag=True, help="Check the records and print the summary; write nothing.")
@always_json_option
def add(source: str | None, store_dir: Path, dry_run: bool) -> None:
    """Import successful grasps as NDJSON records (one gmctl.experience/1 object a line).

    gmctl's own records are read too: valid grasp records of gmctl plan and successful
    outcomes of gmctl execute (others are skipped, with a note), so
    `gmctl execute --no-record | gmctl experience add --store OTHER` copies experiences.

    A record needs "joints" (7 angles, rad) and "object" (built-in name or mesh path).
    The grasp code is computed from the joints; r (centre of mass to the contacts'
    centroid) from "pose" (4x4 hand pose in the object frame), else from "positions"
    (3x3 contacts in the object frame), else from "r", else it is left NaN (R* skips
    such rows). Optional: "quality" (Q1), "generation", "seed", "mesh_hash", "scale".
    A bad record rejects the whole input (nothing is written) naming its line. Prints a
    gmctl.import/1 summary on stdout; the batch is pending for the next gmctl dream.

    \b
    Example:
      echo '{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box"}' | gmctl experience add -
      gmctl experience add robot.ndjson --store ./store --dry-run
      gmctl plan --object box -n 10 | gmctl execute --no-record | gmctl experience add --store other
    """
    from gmctl.workflow.experience import import_experiences

    source = input_source(source, "pipe records into it (gmctl execute --no-record | gmctl experience add)")
    result = import_experiences(iter_ndjson(source, "experience record (gmctl.experience/1), grasp or outcome record"),
                                store_dir, dry_run, where=source_name(source))
    record = result.record
    if result.skipped:
        info(f"skipped {result.skipped} record(s) that are no experience (invalid plans, failed executions)")
    if result.count == 0:
        info(f"no experience among the {result.skipped} record(s); nothing written")
    elif dry_run:
        info(f"{result.count} experience(s) are valid; nothing written (--dry-run)")
    else:
        info(f"imported {result.count} experience(s) as batch {record['batch']} ({record['r_known']} with a known r)")
    emit(record)
