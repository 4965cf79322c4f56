"""``gmctl experience``: import experiences made elsewhere (e.g. on a real robot)."""

from __future__ import annotations

import click

from gmctl.cli.common import emit, info, iter_ndjson, store_option
from gmctl.records.importing import experience_records, records_to_batch, summarise
from gmctl.store import Store


@click.group()
def command():
    """Import experiences made elsewhere into the store.

    \b
    Example:
      gmctl experience add robot-grasps.ndjson
    """


@command.command()
@click.argument("source", metavar="[FILE|-]", default="-")
@store_option
@click.option("--dry-run", is_flag=True, help="Check the records and print the summary; write nothing.")
def add(source, store_dir, dry_run):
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
    kept, skipped = experience_records(iter_ndjson(source, "experience record (gmctl.experience/1), "
                                                           "grasp or outcome record"))
    if skipped:
        info(f"skipped {skipped} record(s) that are no experience (invalid plans, failed executions)")
    batch = records_to_batch(kept)
    name = None
    if not dry_run:
        name = Store(store_dir).add_experiences(batch, source="import")
    summary = summarise(batch)
    if len(batch) == 0:
        info("no records in the input; nothing written")
    elif dry_run:
        info(f"{len(batch)} experience(s) are valid; nothing written (--dry-run)")
    else:
        info(f"imported {len(batch)} experience(s) as batch {name} ({summary['r_known']} with a known r)")
    emit({"schema": "gmctl.import/1", "store": str(store_dir), "batch": name, "count": len(batch), **summary})
