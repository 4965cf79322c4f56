"""``gmctl hand``: the SDH model (joints and limits), forward kinematics, C_free samples."""

from __future__ import annotations

from pathlib import Path

import click

from gmctl.cli.common import csv_option, emit, hooks, json_option, print_table, seed_option, writing_stdout
from gmctl.defaults import MAX_SAMPLES


@click.group(invoke_without_command=True)
@json_option
@csv_option
@click.pass_context
def command(ctx: click.Context, as_json: bool, as_csv: bool) -> None:
    """The Schunk SDH: joint names and limits (rad), fingertip names.

    Joint order everywhere: knuckle, finger1_proximal, finger1_distal,
    thumb_proximal, thumb_distal, finger2_proximal, finger2_distal.

    \b
    Examples:
      gmctl hand --json
      gmctl hand fk --joints 0,0.3,0.3,0.3,0.3,0.3,0.3 --json
      gmctl hand sample -n 100000 --seed 0 -o cfree.h5
    """
    if ctx.invoked_subcommand is not None:
        return
    from gmctl.workflow.hand import hand_record

    record = hand_record()
    if as_json:
        emit(record)
        return
    rows = [(str(i), j["name"], f"{j['lower']:.4f}", f"{j['upper']:.4f}") for i, j in enumerate(record["joints"])]
    # the unit in the headers too: the CSV has no title
    columns = ("#", "joint", "lower (rad)", "upper (rad)")
    print_table("Schunk SDH joints", columns, rows, as_csv,
                notes=["fingertips (contacts c1, c2, c3): " + ", ".join(record["fingertips"])],
                right=("#", *columns[2:]))


@command.command("fk")
@click.option("--joints", "joints_text", required=True, metavar="K,A1,A2,T1,T2,B1,B2",
              help="7 joint angles (rad), comma-separated, in the joint order.")
@json_option
@csv_option
def fk_command(joints_text: str, as_json: bool, as_csv: bool) -> None:
    """Fingertip positions (m) and pad normals in the palm frame, and self-collision.

    Rows are the fingertips finger1, thumb, finger2. Values outside the joint
    limits are refused (exit 3).

    \b
    Example:
      gmctl hand fk --joints 0,0.3,0.3,0.3,0.3,0.3,0.3 --json
    """
    from gmctl.workflow.hand import fk_record

    record = fk_record([item.strip() for item in joints_text.split(",")])
    positions, normals = record["positions"], record["normals"]
    if as_json:
        emit(record)
        return
    rows = [(name, *(f"{v:.5f}" for v in point), *(f"{v:+.4f}" for v in normal))
            for name, point, normal in zip(record["fingertips"], positions, normals, strict=True)]
    columns = ("fingertip", "x (m)", "y (m)", "z (m)", "nx", "ny", "nz")
    print_table("fingertips in the palm frame", columns, rows, as_csv,
                notes=[f"self-collision: {'yes' if record['self_collision'] else 'no'}"], right=columns[1:])


@command.command("sample")
@click.option("-n", "count", type=click.IntRange(1, MAX_SAMPLES), required=True,
              help=f"Number of collision-free configurations (1 to {MAX_SAMPLES:,}).")
@seed_option
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="HDF5 file to write (dataset 'joints' (N, 7)).")
@click.option("--force", is_flag=True, help="Replace OUTPUT if it exists.")
@json_option
def sample_command(count: int, seed: int, output: Path, force: bool, as_json: bool) -> None:
    """Draw N configurations uniformly from C_free into an HDF5 file.

    Uniform within the joint limits, self-colliding draws redrawn; the same
    seed gives the same file contents. The file is written atomically.

    \b
    Example:
      gmctl hand sample -n 100000 --seed 0 -o cfree.h5 --json
    """
    from gmctl.workflow.hand import sample_configurations

    summary = sample_configurations(count, seed, output, force, hooks())
    if as_json:
        emit(summary)
    else:
        click.echo(f"wrote {summary['n']} collision-free configurations to {output} "
                   f"(seed {seed}, {summary['seconds']:.1f} s)", err=True)


@command.command("urdf")
@click.option("-o", "--output", required=True, metavar="FILE|-",
              help="File to write the URDF to ('-': stdout).")
@click.option("--force", is_flag=True, help="Replace OUTPUT if it exists.")
def urdf_command(output: str, force: bool) -> None:
    """Write the URDF of the SDH that gmctl uses (primitive shapes, ROS joint geometry).

    Its joint origins, axes and limits are those of ROS's schunk_description SDH (the
    names are gmctl's: see 'gmctl export --help' for the ROS names). pybullet ignores
    <mimic>: drive both knuckle joints (knuckle, knuckle_mirror) with the knuckle angle.
    An existing file is refused (exit 3) unless --force.

    \b
    Example:
      gmctl hand urdf -o sdh.urdf
    """
    from gmctl.workflow.hand import urdf_text, write_urdf

    if output == "-":
        with writing_stdout():
            click.echo(urdf_text(), nl=False)
        return
    path = write_urdf(output, force)
    click.echo(f"wrote the SDH URDF to {path}", err=True)
