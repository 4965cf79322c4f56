"""``gmctl hand``: the SDH model (joints and limits), forward kinematics, C_free samples."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
import numpy as np

if TYPE_CHECKING:
    import h5py

from gmctl.cli.common import csv_option, emit, json_option, print_table, progress, seed_option
from gmctl.errors import InputError

#: Most configurations one ``hand sample`` draws: 10^7 x 7 float64 is 560 MB in memory and on disk.
MAX_SAMPLES = 10**7


def _hand_record() -> dict:
    from gmctl.hand.model import FINGERTIP_NAMES, JOINT_NAMES, LOWER, UPPER

    return {
        "schema": "gmctl.hand/1",
        "joints": [{"name": name, "lower": float(lo), "upper": float(hi)}
                   for name, lo, hi in zip(JOINT_NAMES, LOWER, UPPER, strict=True)],
        "fingertips": list(FINGERTIP_NAMES),
        "joint_order": list(JOINT_NAMES),
    }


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
    record = _hand_record()
    if as_json:
        emit(record)
        return
    rows = [(str(i), j["name"], f"{j['lower']:.4f}", f"{j['upper']:.4f}") for i, j in enumerate(record["joints"])]
    print_table("Schunk SDH joints (rad)", ("#", "joint", "lower", "upper"), rows, as_csv,
                notes=["fingertips (contacts c1, c2, c3): " + ", ".join(record["fingertips"])],
                right=("#", "lower", "upper"))


def _parse_joints(text: str) -> np.ndarray:
    """``K,A1,A2,T1,T2,B1,B2`` -> validated (7,) array (``InputError`` naming the joint)."""
    from gmctl.hand.model import validate_joints

    items = [item.strip() for item in text.split(",")]
    return validate_joints(items)


@command.command("fk")
@click.option("--joints", "joints_text", required=True, metavar="K,A1,A2,T1,T2,B1,B2",
              help="7 joint angles (rad), comma-separated, in the joint order.")
@json_option
@csv_option
def fk_command(joints_text: Any, as_json: bool, as_csv: bool) -> None:
    """Fingertip positions (m) and pad normals in the palm frame, and self-collision.

    Rows are the fingertips finger1, thumb, finger2. Values outside the joint
    limits are refused (exit 3).

    \b
    Example:
      gmctl hand fk --joints 0,0.3,0.3,0.3,0.3,0.3,0.3 --json
    """
    from gmctl.hand.collision import SelfCollisionChecker
    from gmctl.hand.kinematics import forward_kinematics
    from gmctl.hand.model import FINGERTIP_NAMES, JOINT_NAMES

    joints = _parse_joints(joints_text)
    positions, normals = forward_kinematics(joints)
    with SelfCollisionChecker() as checker:
        collides = bool(checker.in_collision(joints))
    record = {
        "schema": "gmctl.fk/1",
        "joints": joints.tolist(),
        "joint_order": list(JOINT_NAMES),
        "fingertips": list(FINGERTIP_NAMES),
        "positions": positions.tolist(),
        "normals": normals.tolist(),
        "self_collision": collides,
    }
    if as_json:
        emit(record)
        return
    rows = [(name, *(f"{v:.5f}" for v in point), *(f"{v:+.4f}" for v in normal))
            for name, point, normal in zip(FINGERTIP_NAMES, positions, normals, strict=True)]
    columns = ("fingertip", "x (m)", "y (m)", "z (m)", "nx", "ny", "nz")
    print_table("fingertips in the palm frame", columns, rows, as_csv,
                notes=[f"self-collision: {'yes' if collides else 'no'}"], right=columns[1:])


@command.command("sample")
@click.option("-n", "count", type=click.IntRange(1, MAX_SAMPLES), required=True,
              help=f"Number of collision-free configurations (1 to {MAX_SAMPLES:,}).")
@seed_option
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="HDF5 file to write (dataset 'joints' (N, 7)).")
@click.option("--force", is_flag=True, help="Replace OUTPUT if it exists.")
@json_option
def sample_command(count: int, seed: int, output: Any, force: bool, as_json: bool) -> None:
    """Draw N configurations uniformly from C_free into an HDF5 file.

    Uniform within the joint limits, self-colliding draws redrawn; the same
    seed gives the same file contents. The file is written atomically.

    \b
    Example:
      gmctl hand sample -n 100000 --seed 0 -o cfree.h5 --json
    """
    from gmctl import __version__
    from gmctl.hand.collision import sample_free
    from gmctl.hand.model import JOINT_NAMES, LOWER, UPPER
    from gmctl.store.atomic import write_h5_atomic

    if output.exists() and not force:
        raise InputError(f"{output} exists; pass --force to replace it or choose another -o")
    if output.is_dir():
        raise InputError(f"{output} is a folder; give a file name for -o")
    start = time.perf_counter()
    with progress("sampling C_free", total=count) as advance:
        joints = sample_free(count, seed=seed, progress=advance)
    seconds = time.perf_counter() - start

    def fill(h5: h5py.Group) -> None:
        dataset = h5.create_dataset("joints", data=joints.astype(np.float64))
        dataset.attrs["units"] = "rad"
        h5.attrs["schema"] = "gmctl.samples/1"
        h5.attrs["seed"] = int(seed)
        h5.attrs["joint_names"] = list(JOINT_NAMES)
        h5.attrs["lower"] = LOWER
        h5.attrs["upper"] = UPPER
        h5.attrs["gmctl_version"] = __version__

    try:
        write_h5_atomic(output, fill, overwrite=force, in_store=False)
    except FileExistsError:
        raise InputError(f"{output} exists; pass --force to replace it or choose another -o") from None
    except OSError as exc:
        raise InputError(f"cannot write {output}: {exc.strerror or exc}") from None
    summary = {
        "schema": "gmctl.samples/1",
        "path": str(output),
        "n": int(joints.shape[0]),
        "seed": int(seed),
        "joint_names": list(JOINT_NAMES),
        "gmctl_version": __version__,
        "datasets": {"joints": {"shape": list(joints.shape), "dtype": "float64", "units": "rad"}},
        "seconds": round(seconds, 3),
    }
    if as_json:
        emit(summary)
    else:
        click.echo(f"wrote {summary['n']} collision-free configurations to {output} "
                   f"(seed {seed}, {seconds:.1f} s)", err=True)


@command.command("urdf")
@click.option("-o", "--output", required=True, metavar="FILE|-",
              help="File to write the URDF to ('-': stdout).")
@click.option("--force", is_flag=True, help="Replace OUTPUT if it exists.")
def urdf_command(output: Any, force: bool) -> None:
    """Write the URDF of the SDH that gmctl uses (primitive shapes, ROS joint geometry).

    Its joint origins, axes and limits are those of ROS's schunk_description SDH (the
    names are gmctl's: see 'gmctl export --help' for the ROS names). pybullet ignores
    <mimic>: drive both knuckle joints (knuckle, knuckle_mirror) with the knuckle angle.
    An existing file is refused (exit 3) unless --force.

    \b
    Example:
      gmctl hand urdf -o sdh.urdf
    """
    from gmctl.files import write_atomic
    from gmctl.hand import urdf_path

    text = urdf_path().read_text(encoding="utf-8")
    if output == "-":
        click.echo(text, nl=False)
        return
    path = write_atomic(output, text.encode("utf-8"), overwrite=force)
    click.echo(f"wrote the SDH URDF to {path}", err=True)
