"""``gmctl objects``: the built-in objects, a mesh's properties, exporting a mesh."""

from __future__ import annotations

from pathlib import Path

import click

from gmctl.cli.common import FiniteFloat, csv_option, emit, info, json_option, print_table

scale_option = click.option("--scale", type=FiniteFloat(low=0, low_open=True), default=1.0, show_default=True,
                            help="Factor applied to the mesh, e.g. 0.001 for a file in millimetres.")


def _cm(value: float) -> str:
    return f"{100 * value:.1f}"


@click.group(invoke_without_command=True)
@json_option
@csv_option
@click.pass_context
def command(ctx: click.Context, as_json: bool, as_csv: bool) -> None:
    """The built-in objects (a table on stderr, or JSON with --json) and user meshes.

    Built-in objects are single watertight meshes in metres with the centre of mass at
    the origin. Anywhere an object is asked for, a mesh file (OBJ, STL, PLY, GLB, OFF)
    is accepted too.

    \b
    Example:
      gmctl objects
      gmctl objects --json | jq -r '.[].name'
      gmctl objects show jug --json
      gmctl objects export rivella -o rivella.stl
    """
    if ctx.invoked_subcommand is not None:
        return
    from gmctl.workflow.objects import object_records

    records = object_records()
    if as_json:
        emit(records)
        return
    rows = [(r["name"], " x ".join(_cm(e) for e in r["extents_m"]),
             ", ".join(f"{key} {_cm(value)}" for key, value in r["dimensions_m"].items()), r["description"])
            for r in records]
    # the unit in the headers: the CSV has no title
    print_table("built-in objects", ("name", "extents x y z (cm)", "dimensions (cm)", "description"), rows, as_csv)


@command.command("show")
@click.argument("name_or_path")
@scale_option
@json_option
@csv_option
def show(name_or_path: str, scale: float, as_json: bool, as_csv: bool) -> None:
    """Properties of a built-in object or a mesh file, after the checks gmctl makes.

    Extents, bounds, centre of mass, volume, area, watertightness, the mesh hash and
    the torque scale (largest distance from the centre of mass to a vertex).

    \b
    Example:
      gmctl objects show rivella
      gmctl objects show part_in_mm.stl --scale 0.001 --json
    """
    from gmctl.workflow.objects import show_object

    record = show_object(name_or_path, scale)
    if as_json:
        emit(record)
        return
    volume = record["volume_m3"]
    rows = [
        ("source", record["source"]),
        ("scale", f"{record['scale']:g}"),
        ("extents (m)", "  ".join(f"{e:.4f}" for e in record["extents_m"])),
        ("centre of mass (m)", "  ".join(f"{c:.4f}" for c in record["center_mass"])),
        ("volume", "n/a (not watertight)" if volume is None else f"{volume:.4g} m^3 ({1000 * volume:.3g} l)"),
        ("area (m^2)", f"{record['area_m2']:.4g}"),
        ("watertight", str(record["watertight"]).lower()),
        ("torque scale (m)", f"{record['torque_scale']:.4f}"),
        ("vertices / faces", f"{record['vertex_count']} / {record['face_count']}"),
        ("mesh hash", record["mesh_hash"]),  # folded, never cut to an ellipsis
    ]
    print_table(f"object {record['name']}", ("property", "value"), rows, as_csv)


@command.command("export")
@click.argument("name_or_path")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="File to write: .stl, .obj or .ply.")
@scale_option
@click.option("--force", is_flag=True, help="Overwrite the output file if it exists.")
@json_option
def export(name_or_path: str, output: Path, scale: float, force: bool, as_json: bool) -> None:
    """Write an object's mesh (as gmctl uses it: metres, checked) to a file.

    The file is written under a temporary name in the same folder and renamed, so it
    is never seen half-written. An existing file is only replaced with --force.

    \b
    Example:
      gmctl objects export jug -o jug.stl
      gmctl objects export part_in_mm.obj --scale 0.001 -o part.ply --force
    """
    from gmctl.workflow.objects import export_object

    record = export_object(name_or_path, output, scale, force)
    info(f"wrote {output} ({record['vertex_count']} vertices, {record['face_count']} faces)")
    if as_json:
        emit(record)
