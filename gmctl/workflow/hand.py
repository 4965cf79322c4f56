"""``gmctl hand`` as library calls: the SDH's joints, forward kinematics, C_free samples, the URDF."""

from __future__ import annotations

import time
from pathlib import Path

import h5py
import numpy as np
from numpy.typing import ArrayLike

from gmctl import __version__
from gmctl.defaults import MAX_SAMPLES
from gmctl.errors import InputError
from gmctl.files import write_atomic
from gmctl.hand import urdf_path
from gmctl.hand.collision import SelfCollisionChecker, sample_free
from gmctl.hand.kinematics import forward_kinematics
from gmctl.hand.model import FINGERTIP_NAMES, JOINT_NAMES, LOWER, UPPER, validate_joints
from gmctl.store.atomic import write_h5_atomic
from gmctl.workflow.hooks import SILENT, Hooks

HAND_SCHEMA = "gmctl.hand/1"
FK_SCHEMA = "gmctl.fk/1"
SAMPLES_SCHEMA = "gmctl.samples/1"


def hand_record() -> dict:
    """The ``gmctl.hand/1`` record: joint names and limits (rad) in the fixed order, fingertip names."""
    return {
        "schema": HAND_SCHEMA,
        "joints": [{"name": name, "lower": float(lo), "upper": float(hi)}
                   for name, lo, hi in zip(JOINT_NAMES, LOWER, UPPER, strict=True)],
        "fingertips": list(FINGERTIP_NAMES),
        "joint_order": list(JOINT_NAMES),
    }


def fk_record(joints: ArrayLike) -> dict:
    """The ``gmctl.fk/1`` record of one configuration: fingertips and pad normals in the palm frame.

    Parameters
    ----------
    joints : array_like (7,)
        Joint angles (rad) in the order of ``JOINT_NAMES``; numbers or numeric strings.

    Raises
    ------
    InputError
        Not seven finite angles, or an angle outside its limits (naming the joint).
    """
    joints = validate_joints(joints)
    positions, normals = forward_kinematics(joints)
    with SelfCollisionChecker() as checker:
        collides = bool(checker.in_collision(joints))
    return {
        "schema": FK_SCHEMA,
        "joints": joints.tolist(),
        "joint_order": list(JOINT_NAMES),
        "fingertips": list(FINGERTIP_NAMES),
        "positions": positions.tolist(),
        "normals": normals.tolist(),
        "self_collision": collides,
    }


def sample_configurations(count: int, seed: int, output: str | Path, force: bool = False,
                          hooks: Hooks = SILENT) -> dict:
    """Draw ``count`` configurations uniformly from C_free into an HDF5 file (written atomically).

    Parameters
    ----------
    count : int
        1 to ``MAX_SAMPLES`` configurations.
    seed : int
        The same seed gives the same file contents.
    output : path
        The file (dataset ``joints`` (count, 7), rad); refused if it exists unless ``force``.
    hooks : Hooks
        A progress bar over the draws.

    Returns
    -------
    dict
        The ``gmctl.samples/1`` summary of the file.

    Raises
    ------
    InputError
        A bad count, an existing file (without ``force``), a folder, or a file that cannot be written.
    """
    output = Path(output)
    if not 1 <= int(count) <= MAX_SAMPLES:
        raise InputError(f"the number of samples must be 1 to {MAX_SAMPLES:,}, got {count}")
    if output.exists() and not force:
        raise InputError(f"{output} exists; pass --force to replace it or choose another -o")
    if output.is_dir():
        raise InputError(f"{output} is a folder; give a file name for -o")
    start = time.perf_counter()
    with hooks.progress("sampling C_free", int(count)) as advance:
        joints = sample_free(int(count), seed=seed, progress=advance)
    seconds = time.perf_counter() - start

    def fill(h5: h5py.Group) -> None:
        dataset = h5.create_dataset("joints", data=joints.astype(np.float64))
        dataset.attrs["units"] = "rad"
        h5.attrs["schema"] = SAMPLES_SCHEMA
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
    return {
        "schema": SAMPLES_SCHEMA,
        "path": str(output),
        "n": int(joints.shape[0]),
        "seed": int(seed),
        "joint_names": list(JOINT_NAMES),
        "gmctl_version": __version__,
        "datasets": {"joints": {"shape": list(joints.shape), "dtype": "float64", "units": "rad"}},
        "seconds": round(seconds, 3),
    }


def urdf_text() -> str:
    """The URDF of the SDH that gmctl uses (its joint geometry is ROS's schunk_description's)."""
    return urdf_path().read_text(encoding="utf-8")


def write_urdf(output: str | Path, force: bool = False) -> Path:
    """Write :func:`urdf_text` to ``output`` atomically (an existing file only with ``force``)."""
    return write_atomic(output, urdf_text().encode("utf-8"), overwrite=force)


__all__ = ["FK_SCHEMA", "HAND_SCHEMA", "MAX_SAMPLES", "SAMPLES_SCHEMA", "fk_record", "hand_record",
           "sample_configurations", "urdf_text", "write_urdf"]
