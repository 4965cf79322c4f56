"""A support surface: the object rests on a table in one of its stable poses (``--support-plane``).

The paper plans in free space; a real robot finds the object on a table, and a grasp whose
hand touches the table cannot be executed. With a :class:`Support`, planning and execution stay
in the object frame (grasp records mean what they always meant) and the table is a plane in
that frame: the object rests on it in stable pose ``pose_index`` of
``trimesh.poses.compute_stable_poses`` (sorted by probability, 0 = most probable).

Frames
- ``transform`` (4x4) takes object coordinates to table coordinates: the table surface is
  z = 0, up is +z, the object lies in z >= 0 touching z = 0.
- In the object frame the table is ``{x : normal . x = offset}`` with ``normal`` (unit, up,
  pointing into the object's side) = the third row of the rotation and ``offset`` = -t_z;
  the table fills ``normal . x < offset``.

:func:`table_contacts` tells which hand links (the palm included) are within a clearance of
the table, with pybullet's exact distances of the links' primitive shapes to a static plane
body added to the scene's client (one per scene, moved when the support changes).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from gmctl.errors import InputError
from gmctl.hand.kinematics import import_pybullet
from gmctl.objects import ObjectOrMesh, mesh_hash, object_mesh

if TYPE_CHECKING:
    from gmctl.sim.scene import HandObjectScene  # for annotations only

#: A hand link closer than this (m) to the table touches it (leaves room for the fingers'
#: closing sweep, which is checked at its ends only).
DEFAULT_CLEARANCE = 0.002


@dataclass(frozen=True)
class SupportSettings:
    """Where the object rests (the settings of ``--support-plane``).

    Attributes
    ----------
    pose_index : int
        Stable pose, 0 = most probable.
    clearance : float
        Smallest distance (m) of any hand link to the table.
    """

    pose_index: int = 0
    clearance: float = DEFAULT_CLEARANCE

    def __post_init__(self):
        if isinstance(self.pose_index, bool) or int(self.pose_index) != self.pose_index or self.pose_index < 0:
            raise InputError(f"pose index must be an integer >= 0, got {self.pose_index!r}")
        if not (np.isfinite(self.clearance) and self.clearance >= 0):
            raise InputError(f"table clearance must be a distance >= 0 m, got {self.clearance}")


@dataclass(frozen=True)
class Support:
    """The object resting on a table (object frame; see the module docstring).

    Attributes
    ----------
    pose_index : int
    transform : ndarray (4, 4)
        Object frame -> table frame (table z = 0, up +z).
    normal : ndarray (3,)
        The table's up direction in the object frame (unit).
    offset : float
        The table surface is ``normal . x = offset`` (m).
    probability : float
        trimesh's probability of this stable pose.
    poses : int
        How many stable poses the object has.
    clearance : float
        Smallest hand-table distance allowed (m).
    """

    pose_index: int
    transform: np.ndarray
    normal: np.ndarray
    offset: float
    probability: float
    poses: int
    clearance: float = DEFAULT_CLEARANCE

    def height(self, points: ArrayLike) -> np.ndarray:
        """Height (m) of points (n, 3) in the object frame above the table: (n,)."""
        return np.asarray(points, float).reshape(-1, 3) @ self.normal - self.offset

    def table_in_object(self) -> np.ndarray:
        """The table frame in the object frame (4, 4): the inverse of ``transform``."""
        return np.linalg.inv(self.transform)

    def to_record(self) -> dict:
        """The ``support`` field of grasp and outcome records."""
        return {"pose_index": int(self.pose_index), "transform": self.transform.tolist(),
                "plane": {"normal": self.normal.tolist(), "offset": float(self.offset)},
                "probability": float(self.probability), "poses": int(self.poses),
                "clearance": float(self.clearance)}


#: Stable poses per mesh hash (computing them takes 0.02-3 s).
_POSES: dict = {}


def stable_poses(obj: ObjectOrMesh) -> tuple[np.ndarray, np.ndarray]:
    """The object's stable poses on a plane, most probable first.

    Returns
    -------
    transforms : ndarray (k, 4, 4)
        Object frame -> table frame (table z = 0).
    probabilities : ndarray (k,)
    """
    mesh = object_mesh(obj)
    key = getattr(obj, "mesh_hash", None) or mesh_hash(mesh)
    if key not in _POSES:
        transforms, probabilities = mesh.compute_stable_poses()
        transforms = np.asarray(transforms, float).reshape(-1, 4, 4)
        probabilities = np.asarray(probabilities, float).reshape(-1)
        order = np.argsort(-probabilities, kind="stable")
        _POSES[key] = (transforms[order], probabilities[order])
    return _POSES[key]


def support_for(obj: ObjectOrMesh, settings: SupportSettings = SupportSettings()) -> Support:
    """The object resting on a table in stable pose ``settings.pose_index``.

    Raises
    ------
    InputError
        No such pose (the message gives how many there are).
    """
    transforms, probabilities = stable_poses(obj)
    if len(transforms) == 0:
        raise InputError(f"{getattr(obj, 'name', 'the object')} has no stable pose on a plane; plan in free space")
    index = int(settings.pose_index)
    if index >= len(transforms):
        raise InputError(f"pose index {index} is out of range: {getattr(obj, 'name', 'the object')} has "
                         f"{len(transforms)} stable poses (0-{len(transforms) - 1}); pass a smaller --pose-index")
    transform = transforms[index]
    return Support(pose_index=index, transform=transform.copy(), normal=transform[2, :3].copy(),
                   offset=float(-transform[2, 3]), probability=float(probabilities[index]), poses=len(transforms),
                   clearance=float(settings.clearance))


def support_from_record(record: dict, obj: ObjectOrMesh) -> Support | None:
    """The support a grasp record was planned with (its ``support`` field), recomputed for ``obj``.

    Returns None for a record planned in free space (``support`` absent or null).
    """
    field = record.get("support") if isinstance(record, dict) else None
    if field is None:
        return None
    if not isinstance(field, dict) or "pose_index" not in field:
        raise InputError("support must be null or an object with pose_index (as gmctl plan --support-plane prints)")
    clearance = field.get("clearance", DEFAULT_CLEARANCE)
    return support_for(obj, SupportSettings(pose_index=field["pose_index"], clearance=clearance))


# ------------------------------------------------------------------ the table in a scene
#: scene -> (plane body id, the support it is placed for)
_PLANES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _plane_body(scene: HandObjectScene, support: Support) -> int:
    p, cid = import_pybullet(), scene.client
    found = _PLANES.get(scene)
    if found is None or found[2] != cid:
        shape = p.createCollisionShape(p.GEOM_PLANE, planeNormal=[0.0, 0.0, 1.0], physicsClientId=cid)
        body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape, physicsClientId=cid)
        p.changeDynamics(body, -1, collisionMargin=0.0, physicsClientId=cid)
        found = (body, None, cid)
    body, placed, _ = found
    if placed is not support:
        frame = support.table_in_object()
        p.resetBasePositionAndOrientation(body, frame[:3, 3].tolist(),
                                          Rotation.from_matrix(frame[:3, :3]).as_quat().tolist(),
                                          physicsClientId=cid)
    _PLANES[scene] = (body, support, cid)
    return body


def table_contacts(scene: HandObjectScene, support: Support, clearance: float | None = None) -> dict:
    """Hand links within ``clearance`` of the table, at the scene's current hand state.

    Parameters
    ----------
    scene : gmctl.sim.scene.HandObjectScene
    support : Support
    clearance : float, optional
        Default ``support.clearance``.

    Returns
    -------
    dict[str, float]
        ``{link name: signed distance (m)}`` (negative: below the table surface).
    """
    p, cid = import_pybullet(), scene.client
    body = _plane_body(scene, support)
    radius = float(support.clearance if clearance is None else clearance)
    found = {}
    for name, index in scene.link_index.items():
        points = p.getClosestPoints(scene.hand_id, body, radius, linkIndexA=index, physicsClientId=cid)
        if points:
            found[name] = float(min(point[8] for point in points))
    return found


def hand_table_collisions(scene: HandObjectScene, joints: ArrayLike, pose: ArrayLike, support: Support) -> tuple:
    """Names of the hand links touching the table with the hand at ``joints``, ``pose`` (sorted)."""
    scene.set_hand(joints, pose)
    return tuple(sorted(table_contacts(scene, support)))


__all__ = ["DEFAULT_CLEARANCE", "Support", "SupportSettings", "hand_table_collisions",
           "stable_poses", "support_for", "support_from_record", "table_contacts"]
