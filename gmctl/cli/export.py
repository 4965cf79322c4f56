"""``gmctl export``: grasps for a robot (ROS joint states, moveit_msgs/Grasp, CSV)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import click

from gmctl.cli.common import FiniteFloat, info, input_source, iter_ndjson, source_name, to_json, writing_stdout
from gmctl.files import check_writable, write_atomic
from gmctl.sim.settings import DEFAULT_OPEN_BY

#: The formats (``gmctl.workflow.export.FORMATS``; a test holds the two equal).
FORMATS = ("jointstate", "moveit", "csv")


def _yaml_module() -> Any:
    """PyYAML when it is installed, else None (JSON is valid YAML 1.2 and is written instead)."""
    try:
        import yaml
    except ImportError:
        return None
    return yaml


@click.command("export")
@click.argument("source", metavar="[FILE|-]", required=False)
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="moveit", show_default=True,
              help="jointstate: sensor_msgs/JointState messages (grasp and pre-grasp) with the palm pose, "
                   "approach and retreat; moveit: moveit_msgs/Grasp messages; csv: one row a grasp.")
@click.option("--yaml", "as_yaml", is_flag=True,
              help="With --format moveit: one YAML document (a list of the records) instead of NDJSON.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write to this file instead of stdout (refused if it exists, unless --force).")
@click.option("--force", is_flag=True, help="Replace OUTPUT if it exists.")
@click.option("--frame", "frame_id", default=None, metavar="FRAME",
              help="frame_id of the palm pose and directions, which are in the object frame: the name of "
                   "that frame on the robot (default: the object's name).")
@click.option("--open-by", type=FiniteFloat(low=0.0), default=DEFAULT_OPEN_BY, show_default=True,
              help="Pre-grasp opening (rad) of every finger joint, as in gmctl execute.")
@click.option("--approach", "approach_distance", type=FiniteFloat(low=0.0), default=0.10,
              show_default=True, help="Desired approach distance along the palm normal (m).")
@click.option("--retreat", "retreat_distance", type=FiniteFloat(low=0.0), default=0.10,
              show_default=True, help="Desired retreat distance back along the palm normal (m).")
@click.option("--valid-only", is_flag=True, help="Leave out grasps whose record says valid (or success) false.")
@click.pass_context
def command(ctx: click.Context, source: str | None, fmt: str, as_yaml: bool, output: Path | None, force: bool,
            frame_id: str | None, open_by: float, approach_distance: float, retreat_distance: float,
            valid_only: bool) -> None:
    """Export grasps for a robot with the ROS SDH driver's joint names and order.

    Reads gmctl.grasp/1 (gmctl plan) or gmctl.outcome/1 (gmctl execute) records from FILE
    or stdin, all checked first (exit 3 naming the line; exit 1 for an input without
    records). For each grasp: the joint state under the names of ROS's schunk_description
    URDF, in the order of the schunk_sdh driver (sdh_knuckle_joint, sdh_thumb_2_joint,
    sdh_thumb_3_joint, sdh_finger_12_joint, sdh_finger_13_joint, sdh_finger_22_joint,
    sdh_finger_23_joint; sdh_finger_21_joint is the mimic of the knuckle), the pre-grasp
    posture (fingers opened by --open-by), the palm pose (sdh_palm_link in --frame), the
    approach along the palm normal and the retreat back along it. gmctl's URDF has the same
    joint origins, axes and limits as ROS's, so angles carry over unchanged. --format moveit
    prints gmctl.moveit_grasp/1 records whose "grasp" field is a moveit_msgs/Grasp;
    jointstate prints gmctl.jointstate/1 records; csv prints a header and one row a grasp.

    \b
    Examples:
      gmctl plan --object box -n 5 | gmctl export --format moveit | jq -c .grasp
      gmctl plan --object box -n 5 | gmctl export --format csv -o grasps.csv
      gmctl export grasps.ndjson --format moveit --yaml --frame world -o grasps.yaml
    """
    from gmctl.workflow.export import export_grasps, export_settings

    if as_yaml and fmt != "moveit":
        raise click.UsageError("--yaml applies to --format moveit only", ctx=ctx)
    if output is not None:
        check_writable(output, force)  # before reading and converting every record
    source = input_source(source, "pipe grasp records into it (gmctl plan ... | gmctl export)")
    settings = export_settings(open_by, approach_distance, retreat_distance, frame_id)
    records = iter_ndjson(source, "grasp record (gmctl.grasp/1) or outcome (gmctl.outcome/1)")
    result = export_grasps(records, fmt, settings, valid_only, where=source_name(source))
    if result.csv is not None:
        text = result.csv
    elif as_yaml:
        yaml = _yaml_module()
        if yaml is None:
            info("gmctl export: PyYAML is not installed; writing the list as JSON, which YAML 1.2 "
                 "loaders read as YAML")
            text = json.dumps(result.records, indent=1) + "\n"
        else:
            text = yaml.safe_dump(result.records, sort_keys=False)
    else:
        text = "".join(to_json(record) + "\n" for record in result.records)
    if output is None:
        with writing_stdout():
            sys.stdout.write(text)
            sys.stdout.flush()
    else:
        write_atomic(output, text.encode("utf-8"), overwrite=force)
    skipped, exported = result.left_out, len(result.grasps)
    info(f"exported {exported} grasp{'s' if exported != 1 else ''} ({fmt})"
         + (f", left out {skipped} invalid" if skipped else "")
         + (f" to {output}" if output is not None else ""))
