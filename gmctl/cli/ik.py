"""``gmctl ik``: multi-fingered inverse kinematics for three given contacts."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from gmctl.cli.common import (
    each_record,
    emit,
    hooks,
    input_source,
    json_option,
    read_json_records,
    seed_option,
    store_option,
    table_console,
)
from gmctl.errors import EXIT_FAILURE

#: gmctl.workflow.ik.IK_HEURISTICS, written out so that --help imports no planner (a test compares).
IK_HEURISTICS = ("forest", "kdtree")


def _table(result: dict, line: int | None = None) -> None:
    from rich.table import Table

    which = "" if line is None else f" of line {line}"  # several records in: which one this is
    table = Table(title=f"ik{which} ({result['heuristic']}, generation {result['generation']})")
    table.add_column("quantity")
    table.add_column("value")
    table.add_row("valid", "yes" if result["valid"] else f"no ({result['reason']})")
    table.add_row("error before / after (mm)",
                  f"{1000 * result['error_before_m']:.2f} / {1000 * result['error_after_m']:.3f}")
    table.add_row("normal error (deg)", f"{np.degrees(result['normal_error_rad']):.1f}")
    table.add_row("joints (deg)", " ".join(f"{np.degrees(v):.1f}" for v in result["joints"]))
    table.add_row("palm position (m)", " ".join(f"{v:.4f}" for v in result["position"]))
    table.add_row("palm quaternion x y z w", " ".join(f"{v:.4f}" for v in result["quaternion"]))
    checked = "yes" if result["object_checked"] else "no (no object given, only a centre)"
    table.add_row("object checked", checked)
    if result["object_collision"]:
        table.add_row("links touching the object", ", ".join(result["object_collision"]))
    table_console().print(table)


@click.command()
@click.argument("source", metavar="[FILE|-]", required=False)
@click.option("--heuristic", "kind", type=click.Choice(IK_HEURISTICS), default="forest", show_default=True,
              help="Heuristic that proposes the start configuration: the forest R or the kd-tree baseline.")
@store_option
@seed_option
@json_option
@click.pass_context
def command(ctx: click.Context, source: str | None, kind: str, store_dir: Path, seed: int, as_json: bool) -> None:
    """Joints and palm pose that put the fingertips on three contacts.

    Reads a contact record (the format of `gmctl quality`: positions and outward normals
    of the contacts for finger1, thumb, finger2, and an object name or a centre), or NDJSON
    of them, one a line (plan's grasp records): one result for each, in order. The
    heuristic of the newest generation proposes the joints, a least-squares fit places the
    palm, and a bounded post-optimisation refines both. With an object name, links other
    than the fingertips must not touch the object; with only a centre, that check is
    skipped (object_checked: false). Exit 0 when every result is valid, 1 when one is not
    (the records are printed either way), 3 on a malformed record (nothing printed).

    \b
    Example:
      gmctl ik contacts.json --json
      gmctl ik - --heuristic kdtree --json < contacts.json | jq .error_after_m
      gmctl plan --object box -n 5 | gmctl ik - --json | jq .valid
    """
    from gmctl.objects.reference import ObjectLoader
    from gmctl.workflow.ik import IkSolver, prepare_ik

    source = input_source(source, "pipe contact records into it (gmctl plan ... | gmctl ik)")
    records = read_json_records(source, what="contact record")
    lines = [line for line, _ in records]
    loader = ObjectLoader()  # each record's mesh loaded once, however many lines name it
    problems = each_record(records, source, lambda record: prepare_ik(record, loader))
    # every record checked before the heuristic is loaded: a bad one bootstraps no empty store
    solver = IkSolver(store_dir, kind, seed, hooks())
    results = each_record(zip(lines, problems, strict=True), source, solver.solve)
    for line, result in zip(lines, results, strict=True):  # all solved first: a bad record prints nothing
        if as_json:
            emit(result)
        else:
            _table(result, line)
    if not all(result["valid"] for result in results):
        ctx.exit(EXIT_FAILURE)
