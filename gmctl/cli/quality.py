"""``gmctl quality``: Ferrari-Canny Q1 and the grasp code of contact records."""

from __future__ import annotations

import click

from gmctl.cli.common import FiniteFloat, always_json_option, each_record, emit, input_source, read_json_records


@click.command()
@click.argument("source", metavar="[FILE|-]", required=False)
@click.option("--mu", type=FiniteFloat(low=0, low_open=True), default=None,
              help="Friction coefficient; overrides the record's mu (default 1.0).")
@click.option("--edges", type=click.IntRange(min=3), default=None,
              help="Edges per linearised friction cone (default 8).")
@always_json_option
def command(source: str | None, mu: float | None, edges: int | None) -> None:
    """Ferrari-Canny Q1 and grasp code of three contacts, one JSON record each on stdout.

    Reads a contact record (FILE, or stdin for -), or NDJSON of them, one a line (the
    grasp and outcome records of plan and execute are contact records): one result
    record for each, in order. A contact record has "positions" and "normals"
    (3 rows of x, y, z: c1 finger1, c2 thumb, c3 finger2; OUTWARD surface normals,
    metres), and either "object" (a built-in name or mesh path: its centre of mass
    and torque scale) or "center" [x, y, z]; optional "mu" and "torque_scale".
    Edge forces have unit normal component; torques are divided by the torque
    scale (the object's largest centre-of-mass-to-vertex distance). Q1 is 0 when
    the grasp is not force closure. Bad input exits 3 with one line on stderr.

    \b
    Examples:
      gmctl quality contacts.json
      echo '{"positions": [[0.035,0,0],[-0.0175,0.0303,0],[-0.0175,-0.0303,0]],
             "normals": [[1,0,0],[-0.5,0.866,0],[-0.5,-0.866,0]],
             "object": "ball"}' | gmctl quality --mu 0.5 | jq .q1
      gmctl plan --object box -n 5 | gmctl quality - | jq .q1
    """
    from gmctl.objects.reference import ObjectLoader
    from gmctl.workflow.quality import quality_record

    source = input_source(source, "pipe contact records into it (gmctl plan ... | gmctl quality)")
    loader = ObjectLoader()  # each record's mesh loaded once, however many lines name it
    results = each_record(read_json_records(source, what="contact record"), source,
                          lambda record: quality_record(record, mu=mu, edges=edges, loader=loader))
    for result in results:  # all computed first: a bad record prints nothing
        emit(result)
