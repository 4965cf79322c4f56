"""Grasps for a robot: ROS joint states, moveit_msgs/Grasp-shaped records and CSV rows.

Each grasp (a ``gmctl.grasp/1`` record of ``gmctl plan``, or a ``gmctl.outcome/1`` record of
``gmctl execute``: its reached joints) becomes

- the grasp posture: the 7 joint angles under the ROS SDH driver's names and in its order
  (:mod:`gmctl.hand.ros`), with the mimic joint ``sdh_finger_21_joint`` (= the knuckle);
- the pre-grasp posture: the opening ``gmctl execute`` starts from, every finger's proximal
  and distal joints opened by ``open_by`` (0.15 rad, clipped to the limits), the knuckle kept;
- the palm pose: ``sdh_palm_link`` (gmctl's palm frame) in the object frame, whose frame id
  is the object's name unless given;
- the approach: along the palm normal (the palm frame's z axis, towards the fingers, in the
  object frame), and the retreat: back along it, each with a desired and a minimum distance.

:func:`moveit_grasp` lays these out as a ``moveit_msgs/Grasp`` message (field names and
nesting of the ROS message, durations as ``{secs, nsecs}``), which ``rospy_message_converter``
or a YAML loader turns into the message; :func:`joint_state_record` as ``sensor_msgs/JointState``
messages; :func:`csv_row` as one flat row (:data:`CSV_COLUMNS`).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np
from numpy.typing import ArrayLike

from gmctl.errors import InputError
from gmctl.hand.kinematics import FINGER_JOINTS
from gmctl.hand.model import LOWER
from gmctl.hand.ros import DRIVER_ORDER, MIMIC_JOINT, PALM_LINK, mimic_position, to_driver_order
from gmctl.records.grasp import joints_and_pose
from gmctl.rotations import matrix_to_quaternion
from gmctl.sim.settings import DEFAULT_OPEN_BY

JOINTSTATE_SCHEMA = "gmctl.jointstate/1"
MOVEIT_SCHEMA = "gmctl.moveit_grasp/1"


@dataclass(frozen=True)
class ExportSettings:
    """How grasps are exported.

    Attributes
    ----------
    open_by : float
        Opening (rad) of every finger's proximal and distal joints in the pre-grasp posture
        (``gmctl execute --open-by``).
    approach_distance, approach_min_distance : float
        Desired and smallest travel (m) along the palm normal before the grasp.
    retreat_distance, retreat_min_distance : float
        Desired and smallest travel (m) back along the palm normal after the grasp.
    frame_id : str or None
        Frame of the palm pose and directions; None: the object's name (its frame in a
        planning scene where the object is a collision object of that name).
    posture_time_s : float
        ``time_from_start`` of the single point of each posture trajectory (s).
    """

    open_by: float = DEFAULT_OPEN_BY
    approach_distance: float = 0.10
    approach_min_distance: float = 0.05
    retreat_distance: float = 0.10
    retreat_min_distance: float = 0.05
    frame_id: str | None = None
    posture_time_s: float = 1.0

    def __post_init__(self):
        for name in ("open_by", "approach_distance", "approach_min_distance", "retreat_distance",
                     "retreat_min_distance", "posture_time_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
        if self.approach_min_distance > self.approach_distance or self.retreat_min_distance > self.retreat_distance:
            raise InputError("a minimum distance must not exceed its desired distance")


@dataclass
class RobotGrasp:
    """One grasp as a robot needs it (gmctl's joint order; see :mod:`gmctl.hand.ros` for ROS's).

    Attributes
    ----------
    index : int
        The record's ``index`` (its position in the input when it has none).
    object_name, mesh_hash : str
    frame_id : str
        Frame of ``pose``, ``approach`` and ``retreat``.
    valid : bool or None
        The planner's ``valid`` (or the execution's ``success``); None if not given.
    quality : float or None
        Q1 of the record.
    joints : ndarray (7,)
        Grasp posture (rad).
    pregrasp : ndarray (7,)
        Pre-grasp posture (rad).
    pose : ndarray (4, 4)
        Palm frame (``sdh_palm_link``) in ``frame_id``.
    approach, retreat : ndarray (3,)
        Unit directions in ``frame_id``: the palm normal, and its opposite.
    """

    index: int
    object_name: str
    mesh_hash: str
    frame_id: str
    valid: bool | None
    quality: float | None
    joints: np.ndarray
    pregrasp: np.ndarray
    pose: np.ndarray
    approach: np.ndarray
    retreat: np.ndarray


def pregrasp_joints(joints: ArrayLike, open_by: float = DEFAULT_OPEN_BY) -> np.ndarray:
    """The pre-grasp posture of ``gmctl execute``: fingers opened by ``open_by``, knuckle kept.

    Parameters
    ----------
    joints : array_like (7,)
        Grasp posture (rad, ``JOINT_NAMES`` order).
    open_by : float
        Opening (rad) of each proximal and distal joint (towards its lower limit, clipped).

    Returns
    -------
    ndarray (7,)
    """
    opened = np.asarray(joints, dtype=float).reshape(-1).copy()
    columns = FINGER_JOINTS[:, 1:].reshape(-1)
    opened[columns] = np.maximum(opened[columns] - float(open_by), LOWER[columns])
    return opened


def robot_grasp(record: dict, settings: ExportSettings = ExportSettings(), index: int = 0) -> RobotGrasp:
    """A grasp record (``gmctl.grasp/1``) or an outcome (``gmctl.outcome/1``) as a :class:`RobotGrasp`.

    Raises
    ------
    InputError
        An unknown schema, or missing or malformed ``joints`` / ``pose`` / ``object``.
    """
    schema, joints, pose = joints_and_pose(record)
    obj = record.get("object") or {}
    if not isinstance(obj, dict):
        raise InputError("object must be a JSON object {\"name\": ..., \"mesh_hash\": ...}")
    name = obj.get("name") or "object"
    if not isinstance(name, str):
        raise InputError(f"object.name must be a string, got {name!r}")
    mesh_hash = obj.get("mesh_hash") or ""
    verdict = record.get("valid") if schema == "gmctl.grasp/1" else record.get("success")
    quality = record.get("quality")
    quality = float(quality) if isinstance(quality, (int, float)) and not isinstance(quality, bool) else None
    shown = record.get("index")
    shown = shown if isinstance(shown, int) and not isinstance(shown, bool) else index
    approach = pose[:3, 2] / np.linalg.norm(pose[:3, 2])
    return RobotGrasp(index=int(shown), object_name=name, mesh_hash=str(mesh_hash),
                      frame_id=settings.frame_id or name, valid=verdict if isinstance(verdict, bool) else None,
                      quality=quality, joints=joints, pregrasp=pregrasp_joints(joints, settings.open_by),
                      pose=pose, approach=approach, retreat=-approach)


# ---------------------------------------------------------------- messages
def _duration(seconds: float) -> dict:
    secs = int(math.floor(seconds))
    return {"secs": secs, "nsecs": int(round((seconds - secs) * 1e9))}


def _header(frame_id: str) -> dict:
    return {"seq": 0, "stamp": {"secs": 0, "nsecs": 0}, "frame_id": frame_id}


def _joint_state(joints: ArrayLike) -> tuple[dict, dict]:
    """A sensor_msgs/JointState of the driver's 7 joints, and the driver's message of the mimic joint."""
    main = {"header": _header(""), "name": list(DRIVER_ORDER),
            "position": [float(v) for v in to_driver_order(joints)], "velocity": [], "effort": []}
    mimic = {"header": _header(""), "name": [MIMIC_JOINT], "position": [float(mimic_position(joints))],
             "velocity": [], "effort": []}
    return main, mimic


def _pose(matrix: Any) -> dict:
    x, y, z = (float(v) for v in matrix[:3, 3])
    qx, qy, qz, qw = (float(v) for v in matrix_to_quaternion(matrix[:3, :3])[0])
    return {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}


def _vector(v: Any) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _translation(frame_id: str, direction: ArrayLike, desired: Any, smallest: Any) -> dict:
    """A moveit_msgs/GripperTranslation."""
    return {"direction": {"header": _header(frame_id), "vector": _vector(direction)},
            "desired_distance": float(desired), "min_distance": float(smallest)}


def _posture(joints: ArrayLike, seconds: float) -> dict:
    """A trajectory_msgs/JointTrajectory of one point, driver order."""
    return {"header": _header(""), "joint_names": list(DRIVER_ORDER),
            "points": [{"positions": [float(v) for v in to_driver_order(joints)], "velocities": [],
                        "accelerations": [], "effort": [], "time_from_start": _duration(seconds)}]}


def grasp_id(grasp: RobotGrasp) -> str:
    """The grasp's id: object name and index (``box-3``)."""
    return f"{grasp.object_name}-{grasp.index}"


def joint_state_record(grasp: RobotGrasp, settings: ExportSettings = ExportSettings()) -> dict:
    """One ``gmctl.jointstate/1`` record: the grasp's joint states (ROS names, driver order), the
    pre-grasp's, the palm pose and the approach and retreat."""
    state, mimic = _joint_state(grasp.joints)
    pre_state, pre_mimic = _joint_state(grasp.pregrasp)
    return {
        "schema": JOINTSTATE_SCHEMA,
        "id": grasp_id(grasp),
        "index": grasp.index,
        "object": {"name": grasp.object_name, "mesh_hash": grasp.mesh_hash},
        "valid": grasp.valid,
        "quality": grasp.quality,
        "joint_state": state,
        "mimic_joint_state": mimic,
        "pregrasp_joint_state": pre_state,
        "pregrasp_mimic_joint_state": pre_mimic,
        "open_by": float(settings.open_by),
        "palm_pose": {"header": _header(grasp.frame_id), "child_frame_id": PALM_LINK, "pose": _pose(grasp.pose)},
        "approach": _translation(grasp.frame_id, grasp.approach, settings.approach_distance,
                                 settings.approach_min_distance),
        "retreat": _translation(grasp.frame_id, grasp.retreat, settings.retreat_distance,
                                settings.retreat_min_distance),
    }


def moveit_grasp(grasp: RobotGrasp, settings: ExportSettings = ExportSettings()) -> dict:
    """The grasp as a ``moveit_msgs/Grasp`` message (a dict with the message's fields only).

    ``grasp_pose`` is the pose of ``sdh_palm_link`` in ``frame_id``; the approach and retreat
    directions are in ``frame_id`` too; the postures name the driver's 7 joints (the mimic
    joint follows from the URDF).
    """
    return {
        "id": grasp_id(grasp),
        "pre_grasp_posture": _posture(grasp.pregrasp, settings.posture_time_s),
        "grasp_posture": _posture(grasp.joints, settings.posture_time_s),
        "grasp_pose": {"header": _header(grasp.frame_id), "pose": _pose(grasp.pose)},
        "grasp_quality": 0.0 if grasp.quality is None else float(grasp.quality),
        "pre_grasp_approach": _translation(grasp.frame_id, grasp.approach, settings.approach_distance,
                                           settings.approach_min_distance),
        "post_grasp_retreat": _translation(grasp.frame_id, grasp.retreat, settings.retreat_distance,
                                           settings.retreat_min_distance),
        "post_place_retreat": _translation(grasp.frame_id, grasp.retreat, settings.retreat_distance,
                                           settings.retreat_min_distance),
        "max_contact_force": 0.0,
        "allowed_touch_objects": [grasp.object_name],
    }


def moveit_record(grasp: RobotGrasp, settings: ExportSettings = ExportSettings()) -> dict:
    """One ``gmctl.moveit_grasp/1`` record: ``grasp`` is the moveit_msgs/Grasp, beside what it is of."""
    return {
        "schema": MOVEIT_SCHEMA,
        "index": grasp.index,
        "object": {"name": grasp.object_name, "mesh_hash": grasp.mesh_hash},
        "valid": grasp.valid,
        "palm_link": PALM_LINK,
        "grasp": moveit_grasp(grasp, settings),
    }


# --------------------------------------------------------------------- CSV
#: Columns of :func:`csv_row` (angles in rad, lengths in m, directions and pose in ``frame_id``).
CSV_COLUMNS = (
    ["id", "index", "object", "mesh_hash", "frame_id", "valid", "quality"]
    + list(DRIVER_ORDER) + [MIMIC_JOINT]
    + [f"pre_{name}" for name in DRIVER_ORDER] + [f"pre_{MIMIC_JOINT}"]
    + ["x", "y", "z", "qx", "qy", "qz", "qw"]
    + ["approach_x", "approach_y", "approach_z", "approach_distance",
       "retreat_x", "retreat_y", "retreat_z", "retreat_distance"]
)


def csv_row(grasp: RobotGrasp, settings: ExportSettings = ExportSettings()) -> list:
    """One CSV row of a grasp, in the order of :data:`CSV_COLUMNS`."""
    pose = _pose(grasp.pose)
    position, orientation = pose["position"], pose["orientation"]
    return ([grasp_id(grasp), grasp.index, grasp.object_name, grasp.mesh_hash, grasp.frame_id,
             "" if grasp.valid is None else str(grasp.valid).lower(),
             "" if grasp.quality is None else repr(grasp.quality)]
            + [repr(float(v)) for v in to_driver_order(grasp.joints)] + [repr(float(mimic_position(grasp.joints)))]
            + [repr(float(v)) for v in to_driver_order(grasp.pregrasp)]
            + [repr(float(mimic_position(grasp.pregrasp)))]
            + [repr(position[k]) for k in "xyz"] + [repr(orientation[k]) for k in "xyzw"]
            + [repr(float(v)) for v in grasp.approach] + [repr(float(settings.approach_distance))]
            + [repr(float(v)) for v in grasp.retreat] + [repr(float(settings.retreat_distance))])


def write_csv(grasps: Iterable[RobotGrasp], stream: Any, settings: ExportSettings = ExportSettings()) -> int:
    """Write a header and one row a grasp to a text stream; returns the number of rows."""
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    count = 0
    for grasp in grasps:
        writer.writerow(csv_row(grasp, settings))
        count += 1
    return count
