"""Grasp records (``gmctl.grasp/1``, and outcomes ``gmctl.outcome/1`` read as grasps) parsed for execution.

What execution, rendering and export read of a record: the schema, the joints, the hand pose
(:func:`joints_and_pose`) and, for execution, the planner's verdict, quality, generation, seed,
object reference and support (:func:`planned_grasp` -> :class:`PlannedGrasp`). A record that
names its schema is validated against the shipped schema as well. The planner writes these
records through :func:`grasp_record` (the record's shape: field order, the derived palm
position and quaternion, plain JSON values); this module also reads them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gmctl.errors import InputError
from gmctl.hand.model import JOINT_NAMES, validate_joints
from gmctl.objects import GraspObject
from gmctl.objects.reference import object_reference, parse_reference
from gmctl.rotations import check_pose, quaternion_xyzw
from gmctl.schemas import check_record

#: The planner's record (``schemas/gmctl.grasp.v1.json``).
GRASP_SCHEMA = "gmctl.grasp/1"
#: Records that can be executed: planned grasps, and outcomes (their joints and pose tried again).
EXECUTABLE_SCHEMAS = ("gmctl.grasp/1", "gmctl.outcome/1")


@dataclass
class PlannedGrasp:
    """The part of a grasp record (``gmctl.grasp/1``) that execution uses.

    Attributes
    ----------
    joints : ndarray (7,)
        Planned hand configuration (rad).
    pose : ndarray (4, 4)
        Palm frame in the object frame (proper rotation).
    valid : bool
        The planner's verdict; invalid plans are not executed.
    quality : float or None
        Q1 the planner predicted at the planned contacts.
    generation, seed : int
        The generation whose heuristic planned it and the planning seed (-1 if unknown).
    object_name : str or None
        ``object.name`` of the record.
    mesh_hash : str or None
        ``object.mesh_hash`` of the record.
    index : int or None
        The grasp's index k in its record (``gmctl plan`` numbers its grasps from 0).
    object_ref : dict or None
        The record's ``object`` field, normalised (:func:`gmctl.objects.reference.parse_reference`).
    support_pose : int or None
        ``support.pose_index`` of a grasp planned on a table (None: planned in free space).
    """

    joints: np.ndarray
    pose: np.ndarray
    valid: bool = True
    quality: float | None = None
    generation: int = -1
    seed: int = -1
    object_name: str | None = None
    mesh_hash: str | None = None
    index: int | None = None
    object_ref: dict | None = None
    support_pose: int | None = None


def _optional_int(record: dict, name: str) -> int:
    value = record.get(name, -1)
    if value is None:
        return -1
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < -1:
        raise InputError(f"{name} must be an integer >= -1, got {value!r}")
    return int(value)


def joints_and_pose(record: dict) -> tuple[str, np.ndarray, np.ndarray]:
    """The schema, joints and pose of a grasp record (``gmctl.grasp/1``) or an outcome (``gmctl.outcome/1``).

    What execution, rendering and export all read first; a record without ``schema`` counts
    as a grasp record.

    Returns
    -------
    schema : str
    joints : ndarray (7,)
        Within the joint limits.
    pose : ndarray (4, 4)
        A proper rigid transform (palm frame in the object frame).

    Raises
    ------
    InputError
        Not a JSON object, another schema, ``joints`` or ``pose`` missing or malformed.
    """
    if not isinstance(record, dict):
        raise InputError(f"a grasp record must be a JSON object, got {type(record).__name__}")
    schema = record.get("schema", "gmctl.grasp/1")
    if schema not in EXECUTABLE_SCHEMAS:
        raise InputError(f"schema {schema!r} is not {' or '.join(EXECUTABLE_SCHEMAS)}; pipe the output of "
                         "gmctl plan (or gmctl execute)")
    for name in ("joints", "pose"):
        if name not in record:
            raise InputError(f"the field {name!r} is missing; a grasp record (gmctl.grasp/1) needs "
                             "joints and pose")
    return schema, validate_joints(record["joints"]), check_pose(record["pose"])


def planned_grasp(record: dict) -> PlannedGrasp:
    """Check a grasp record (a dict as ``gmctl plan`` prints it) and take what execution uses.

    Parameters
    ----------
    record : dict
        Needs ``joints`` (7 angles within the limits) and ``pose`` (4x4, palm in object frame);
        optional ``valid`` (bool, default true), ``quality`` (number or null), ``generation``
        and ``seed`` (integers >= -1), ``object`` (a name, or {name, mesh_hash, source, scale}),
        ``index`` (the grasp's, >= 0), ``support`` ({pose_index, ...} of a grasp planned on a table).

    Returns
    -------
    PlannedGrasp

    Raises
    ------
    InputError
        A missing or malformed field, named in the message.
    """
    _, joints, pose = joints_and_pose(record)
    schema = record.get("schema")  # None: a minimal hand-made record, checked field by field only
    valid = record.get("valid", True)
    if not isinstance(valid, bool):
        raise InputError(f"valid must be true or false, got {valid!r}")
    quality = record.get("quality")
    if schema == "gmctl.outcome/1":
        quality = record.get("planned_quality")  # an outcome's quality is the reached one
    if quality is not None:
        if isinstance(quality, bool) or not isinstance(quality, (int, float)) or not np.isfinite(quality):
            raise InputError(f"quality must be a number or null, got {quality!r}")
        quality = float(quality)
    reference = parse_reference(record["object"]) if record.get("object") is not None else None
    index = record.get("index")
    if index is not None and (isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < 2**63):
        raise InputError(f"index must be a whole number >= 0, got {index!r}")
    support_pose = None
    support = record.get("support")
    if support is not None:
        pose_index = support.get("pose_index") if isinstance(support, dict) else None
        if isinstance(pose_index, bool) or not isinstance(pose_index, (int, np.integer)) or pose_index < 0:
            raise InputError("support must be null or an object with an integer pose_index >= 0 "
                             "(as gmctl plan --support-plane prints)")
        support_pose = int(pose_index)
    if schema is not None:
        check_record(record, schema)  # the other fields of a record that names its schema, too
    return PlannedGrasp(joints=joints, pose=pose, valid=valid, quality=quality,
                        generation=_optional_int(record, "generation"), seed=_optional_int(record, "seed"),
                        object_name=reference["name"] if reference else None,
                        mesh_hash=reference["mesh_hash"] if reference else None,
                        index=index, object_ref=reference, support_pose=support_pose)


def as_planned(record_or_arrays: dict | PlannedGrasp | tuple | list) -> PlannedGrasp:
    """A :class:`PlannedGrasp` from a grasp record, a PlannedGrasp or ``(joints (7,), pose (4, 4))``."""
    if isinstance(record_or_arrays, PlannedGrasp):
        return record_or_arrays
    if isinstance(record_or_arrays, dict):
        return planned_grasp(record_or_arrays)
    if isinstance(record_or_arrays, (tuple, list)) and len(record_or_arrays) == 2:
        joints, pose = record_or_arrays
        return PlannedGrasp(joints=validate_joints(joints), pose=check_pose(pose))
    raise InputError("execute_grasp needs a grasp record (dict), a PlannedGrasp or (joints, pose)")


__all__ = ["EXECUTABLE_SCHEMAS", "PlannedGrasp", "as_planned", "joints_and_pose", "planned_grasp"]


def grasp_record(obj: GraspObject, index: int, *, positions: ArrayLike, normals: ArrayLike, code: ArrayLike,
                 r: float, joints: ArrayLike, pose: ArrayLike, **fields: Any) -> dict:
    """A ``gmctl.grasp/1`` record: the contacts and the hand first, then ``fields`` in their order.

    Parameters
    ----------
    obj : gmctl.objects.GraspObject
        Recorded by reference (name, mesh hash, source, scale) so the next command can load it.
    index : int
        The grasp's index k in its planning call.
    positions, normals : array_like, shape (3, 3)
        The contacts (object frame, finger1, thumb, finger2) and their inward normals.
    code : array_like, shape (6,)
        The grasp code of Eq. 1.
    r : float
        The contacts' radius (the code's scale).
    joints : array_like, shape (7,)
        The hand configuration, in ``JOINT_NAMES`` order (recorded with the names).
    pose : array_like, shape (4, 4)
        The palm pose in the object frame (recorded also as position and quaternion x, y, z, w).
    **fields
        The rest of the record (quality, errors, validity, provenance ...), as plain values.

    Returns
    -------
    dict
        The record, ready for ``json.dumps``.
    """
    pose = np.asarray(pose, dtype=float)
    record = {
        "schema": GRASP_SCHEMA,
        "object": object_reference(obj),
        "index": int(index),
        "positions": np.asarray(positions, dtype=float).tolist(),
        "normals": np.asarray(normals, dtype=float).tolist(),
        "code": np.asarray(code, dtype=float).tolist(),
        "r": float(r),
        "joints": np.asarray(joints, dtype=float).tolist(),
        "joint_names": list(JOINT_NAMES),
        "pose": pose.tolist(),
        "position": pose[:3, 3].tolist(),
        "quaternion": quaternion_xyzw(pose[:3, :3]).tolist(),
    }
    record.update(fields)
    return record
