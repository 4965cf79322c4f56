"""A pybullet scene of the SDH hand and one object, for contact queries and finger closing.

Each :class:`HandObjectScene` owns its own pybullet DIRECT client, so several independent
scenes can live in one process (and beside the self-collision checker's client). The object is
a static concave triangle mesh (mass 0) whose frame is the world frame; the hand is our SDH
URDF with a fixed base, placed by a 4x4 pose of the palm frame in the object frame.

What it is for
- :mod:`gmctl.planner.realise`: is any link touching the object? (:meth:`link_contacts`) Where,
  and which way out? (:meth:`link_closest_points`, for repairing such a grasp)
- ``gmctl execute``: closing the fingers until they touch (:meth:`close_until_contact`),
  opening them until the hand is free (:meth:`open_until_free`), single kinematic steps
  (:meth:`step_close`). For dynamics, ``client``, ``hand_id``, ``object_id`` and
  :meth:`joint_indices` expose the raw pybullet handles; the knuckle DoF drives two URDF joints
  (``gmctl.hand.kinematics.pybullet_joint_arrays``), so a dynamic simulation must drive both.

pybullet pitfalls handled here
- The base of a pybullet body is placed by its *inertial* frame, not by its URDF link frame:
  :meth:`set_hand` composes the palm pose with the palm's local inertial frame.
- A mesh shape has a 1 mm collision margin by default; it is set to 0 so distances are exact.
- A triangle mesh has no inside for the collision detector: a link wholly inside a closed
  object touches no triangle and reports no contact. :meth:`link_contacts` therefore also tests
  the centre of every link's collision shape against the mesh (when the mesh is watertight) and
  reports a link inside it with the (negative) depth of that centre. For a link that crosses
  the surface, pybullet's penetration depth is the shortest way out through the nearest
  triangle (either side), so deep crossings are under-reported: the sign is what to trust.

Scenes cost a mesh collision shape to build; :func:`get_scene` keeps a few per process, keyed
by the object's mesh hash (and the process id: pybullet clients do not survive ``fork``).
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import trimesh
from numpy.typing import ArrayLike
from scipy.spatial import ConvexHull, QhullError
from trimesh.proximity import signed_distance

from gmctl.errors import InputError
from gmctl.hand import urdf_path
from gmctl.hand.collision import SelfCollisionChecker
from gmctl.hand.kinematics import (
    FINGER_JOINTS,
    PYBULLET_TIP_LINKS,
    connect_pybullet,
    import_pybullet,
    pybullet_joint_arrays,
    pybullet_load_flags,
)
from gmctl.hand.model import FINGERTIP_NAMES, LOWER, N_JOINTS, UPPER
from gmctl.objects import ObjectOrMesh, mesh_hash, object_mesh
from gmctl.rotations import bullet_quaternion, check_pose, pose_from_quaternion

#: Links that carry the fingertips: they may touch the object (rows finger1, thumb, finger2).
FINGERTIP_LINKS = ("finger1_distal", "thumb_distal", "finger2_distal")
#: Links of each finger (rows finger1, thumb, finger2), used to stop a closing finger.
FINGER_LINKS = (("finger1_proximal", "finger1_distal"),
                ("thumb_proximal", "thumb_distal"),
                ("finger2_proximal", "finger2_distal"))
#: Direction of closing in joint space: proximal and distal joints of every finger, no knuckle.
CLOSE_DIRECTION = np.array([0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
#: How far (m) outside its convex hull's planes a point still counts as possibly inside the object.
_HULL_SLACK = 1e-9
#: Scenes kept per process by :func:`get_scene`.
SCENE_CACHE_SIZE = 4
#: Every closest-point query asks pybullet for at least this radius (m), and the points of a
#: placement are kept until the hand moves: a narrower query of the same placement is answered by
#: the points within its radius (pybullet's point of a triangle does not depend on the radius),
#: so the planner's repair of a hand that met the object (1 mm, gmctl.planner.realise) costs no
#: second pybullet call after the check that found the contact (3.5 ms a call on rivella). The
#: hand moves only through :meth:`HandObjectScene.set_hand`, which drops the points.
PREFETCH_RADIUS = 1e-3


def _check_joints(joints: ArrayLike) -> np.ndarray:
    joints = np.asarray(joints, dtype=float).reshape(-1)
    if joints.shape != (N_JOINTS,) or not np.all(np.isfinite(joints)):
        raise InputError(f"expected {N_JOINTS} finite joint angles, got shape {joints.shape}")
    return joints


@dataclass(frozen=True)
class ClosestPoints:
    """Closest points between hand links and the object (pybullet's ``getClosestPoints``), as arrays.

    Attributes
    ----------
    links : ndarray (M,) int
        pybullet link index of the hand link of each point.
    on_hand, on_object : ndarray (M, 3)
        The points on the link and on the object (object frame).
    normals : ndarray (M, 3)
        Unit normal on the object, pointing towards the link.
    distances : ndarray (M,)
        Signed distance (m), negative in penetration.
    """

    links: np.ndarray
    on_hand: np.ndarray
    on_object: np.ndarray
    normals: np.ndarray
    distances: np.ndarray

    @classmethod
    def of(cls, found: tuple) -> "ClosestPoints":
        """The arrays of pybullet's point tuples (link A at 3, positions at 5 and 6, normal 7, distance 8)."""
        count = len(found)
        links, distances = cls.links_and_distances(found)
        return cls(links=links,
                   on_hand=np.array([point[5] for point in found], dtype=float).reshape(count, 3),
                   on_object=np.array([point[6] for point in found], dtype=float).reshape(count, 3),
                   normals=np.array([point[7] for point in found], dtype=float).reshape(count, 3),
                   distances=distances)

    @staticmethod
    def links_and_distances(found: tuple) -> tuple[np.ndarray, np.ndarray]:
        """Only the link indices (M,) and signed distances (M,) of pybullet's point tuples."""
        count = len(found)
        return (np.fromiter((point[3] for point in found), dtype=np.int64, count=count),
                np.fromiter((point[8] for point in found), dtype=float, count=count))

    def take(self, rows: np.ndarray) -> "ClosestPoints":
        """The points of ``rows`` (a boolean mask (M,) or indices)."""
        return ClosestPoints(self.links[rows], self.on_hand[rows], self.on_object[rows], self.normals[rows],
                             self.distances[rows])


class HandObjectScene:
    """The SDH and one static object in a private pybullet DIRECT client.

    Parameters
    ----------
    obj : GraspObject or trimesh.Trimesh
        The object (its ``mesh`` in the object frame, metres). The object frame is the world.

    Attributes
    ----------
    client : int
        pybullet physics client id of this scene.
    hand_id, object_id : int
        pybullet body ids.
    link_names : tuple of str
        Names of the hand links with collision geometry.
    link_index : dict[str, int]
        pybullet link index of each of those links.
    fingertip_links : tuple of str
        The distal links (allowed to touch the object).
    joints : ndarray (7,)
        The configuration last set.
    pose : ndarray (4, 4)
        The palm pose last set (palm frame in the object frame).
    """

    fingertip_links = FINGERTIP_LINKS

    def __init__(self, obj: ObjectOrMesh) -> None:
        self._p = import_pybullet()   # without its banner
        mesh = object_mesh(obj)
        if not hasattr(mesh, "vertices") or not hasattr(mesh, "faces"):
            raise InputError("the scene needs an object with a triangle mesh (GraspObject or trimesh)")
        self.mesh = mesh
        self.client: int | None = connect_pybullet()
        try:
            self._build(mesh)
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------- building
    def _build(self, mesh: trimesh.Trimesh) -> None:
        p, cid = self._p, self.client
        self.hand_id = p.loadURDF(str(urdf_path()), useFixedBase=True,
                                  flags=pybullet_load_flags(), physicsClientId=cid)
        vertices = np.asarray(mesh.vertices, dtype=float)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        shape = p.createCollisionShape(p.GEOM_MESH, vertices=vertices.tolist(),
                                       indices=faces.reshape(-1).tolist(),
                                       flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid)
        if shape < 0:
            raise InputError("pybullet could not build a collision shape from the object mesh")
        self.object_id = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape,
                                           basePosition=[0, 0, 0], physicsClientId=cid)
        # a mesh's default 1 mm collision margin shifts every distance: distances must be exact
        p.changeDynamics(self.object_id, -1, collisionMargin=0.0, physicsClientId=cid)
        # link index -> name, for the links with collision geometry (tips are frames only)
        names = {-1: p.getBodyInfo(self.hand_id, physicsClientId=cid)[0].decode()}
        for index in range(p.getNumJoints(self.hand_id, physicsClientId=cid)):
            names[index] = p.getJointInfo(self.hand_id, index, physicsClientId=cid)[12].decode()
        self.link_index = {}
        self._shape_centres = {}  # link index -> (k, 3) collision-shape centres in the link frame
        for index, name in names.items():
            shapes = p.getCollisionShapeData(self.hand_id, index, physicsClientId=cid)
            if shapes:
                self.link_index[name] = index
                self._shape_centres[index] = np.array([s[5] for s in shapes], dtype=float)
        self.link_names = tuple(self.link_index)
        self._names_of = {i: n for n, i in self.link_index.items()}
        # pybullet places a base by its inertial frame: keep the palm's local inertial offset
        dynamics = p.getDynamicsInfo(self.hand_id, -1, physicsClientId=cid)
        self._base_inertial = pose_from_quaternion(dynamics[3], dynamics[4])
        # the inside test needs a closed mesh; an open one is checked on its triangles only
        self._can_test_inside = bool(getattr(mesh, "is_watertight", False))
        self._hull_planes = _hull_planes(vertices) if self._can_test_inside else None
        self.joints = np.zeros(N_JOINTS)
        self.pose = np.eye(4)
        # the closest points of the current placement once asked for: (radius, pybullet's tuples);
        # None until then, and before the hand is first placed
        self._points: tuple[float, tuple] | None = None
        self.set_hand(self.joints, self.pose)

    # --------------------------------------------------------------- state
    def joint_indices(self) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]]:
        """pybullet joint indices and 7-vector columns that drive them.

        Returns
        -------
        indices : ndarray (8,) int
            Revolute joints of the URDF (the knuckle appears twice: both knuckle joints).
        angles_of : callable
            ``angles_of(joints (7,)) -> (8,)`` angles for those indices.
        """
        indices, _ = pybullet_joint_arrays(np.zeros(N_JOINTS))
        return indices, lambda joints: pybullet_joint_arrays(joints)[1]

    def set_hand(self, joints: ArrayLike, pose: ArrayLike) -> None:
        """Place the hand kinematically (no dynamics): joint angles and palm pose.

        Parameters
        ----------
        joints : ndarray (7,)
            Joint angles (rad), order of ``JOINT_NAMES``; the knuckle drives both knuckle joints.
        pose : ndarray (4, 4)
            Palm frame in the object (world) frame.
        """
        joints = _check_joints(joints)
        pose = check_pose(pose)
        if self._points is not None and np.array_equal(joints, self.joints) and np.array_equal(pose, self.pose):
            return   # placed so already: the points found there stay valid
        p, cid = self._p, self.client
        indices, angles = pybullet_joint_arrays(joints)
        # one call for the 8 joints (zero velocities), as resetJointState would set each
        p.resetJointStatesMultiDof(self.hand_id, indices.tolist(), [[angle] for angle in angles.tolist()],
                                   targetVelocities=[[0.0]] * len(angles), physicsClientId=cid)
        base = pose @ self._base_inertial
        p.resetBasePositionAndOrientation(self.hand_id, base[:3, 3].tolist(),
                                          bullet_quaternion(base[:3, :3]), physicsClientId=cid)
        self.joints = joints.copy()
        self.pose = pose.copy()
        self._points = None

    # ------------------------------------------------------------- queries
    def link_contacts(self, distance: float = 0.0) -> dict:
        """Links closer to the object than ``distance`` and their smallest signed distance.

        Parameters
        ----------
        distance : float
            Query radius (m); 0 reports touching and penetrating links only.

        Returns
        -------
        dict[str, float]
            ``{link name: min signed distance (m)}`` (negative = penetration), only for links
            within ``distance``. A link whose collision-shape centre lies inside a watertight
            object but touches no triangle is reported with minus the depth of that centre.
        """
        point_links, distances = ClosestPoints.links_and_distances(self._closest_points(distance))
        # first-seen order of the links, as pybullet lists them (a few links; hundreds of points
        # when the hand is deep in a fine mesh: one mask per link, not a dict update per point)
        links, first = np.unique(point_links, return_index=True)
        found: dict[str, float] = {}
        for link in links[np.argsort(first, kind="stable")]:
            found[self._names_of[int(link)]] = float(distances[point_links == link].min())
        if self._can_test_inside:
            self._add_links_inside(found)
        return found

    def link_closest_points(self, names: tuple, distance: float) -> list[tuple[str, np.ndarray, np.ndarray,
                                                                             np.ndarray, float]]:
        """pybullet's closest points between the named links and the object, within ``distance``.

        Parameters
        ----------
        names : tuple of str
            Link names (of :attr:`link_names`).
        distance : float
            Query radius (m).

        Returns
        -------
        list of (name, on_hand (3,), on_object (3,), normal (3,), distance)
            Per point: the link, the points on the link and on the object (object frame), the unit
            normal on the object pointing towards the link, and the signed distance (m, negative
            in penetration). A link wholly inside the object has none (see the module docstring).
        """
        points = self.closest_point_arrays(distance, names)
        return [(self._names_of[int(link)], on_hand, on_object, normal, float(gap))
                for link, on_hand, on_object, normal, gap in zip(points.links, points.on_hand, points.on_object,
                                                                 points.normals, points.distances, strict=True)]

    def closest_point_arrays(self, distance: float, names: tuple | None = None) -> ClosestPoints:
        """pybullet's closest points between the hand (or the named links) and the object, as arrays.

        One query for the whole hand: the same points as one query per link (tested), at a
        third of the time.

        Parameters
        ----------
        distance : float
            Query radius (m).
        names : tuple of str, optional
            Only the points of these links (of :attr:`link_names`); default every link.

        Returns
        -------
        ClosestPoints
            M points in pybullet's order (object frame).
        """
        points = ClosestPoints.of(self._closest_points(distance))
        if names is None:
            return points
        return points.take(np.isin(points.links, [self.link_index[name] for name in names]))

    def _closest_points(self, distance: float) -> tuple:
        """pybullet's point tuples of every hand link to the object within ``distance`` (m).

        One pybullet query of at least :data:`PREFETCH_RADIUS` per placement of the hand serves
        every query of that placement up to its radius.
        """
        distance = float(distance)
        if self._points is None or self._points[0] < distance:
            radius = max(distance, PREFETCH_RADIUS)
            self._points = (radius, self._p.getClosestPoints(self.hand_id, self.object_id, radius,
                                                             physicsClientId=self.client))
        radius, found = self._points
        return found if radius == distance else tuple(point for point in found if point[8] <= distance)

    def _add_links_inside(self, found: dict) -> None:
        missing = [i for n, i in self.link_index.items() if n not in found]
        if not missing:
            return
        centre_rows, owners = [], []
        for index in missing:
            frame = self._link_frame(index)
            for centre in self._shape_centres[index]:
                centre_rows.append(frame[:3, :3] @ centre + frame[:3, 3])
                owners.append(index)
        centres = np.array(centre_rows)
        # cheap reject: only centres inside the object's bounding box and its convex hull can be
        # inside it (the hull's test is one product; trimesh's ray test costs about 1 ms)
        lo, hi = self.mesh.bounds
        near = np.all((centres >= lo) & (centres <= hi), axis=1)
        if self._hull_planes is not None and np.any(near):
            near &= np.all(centres @ self._hull_planes[:, :3].T + self._hull_planes[:, 3] <= _HULL_SLACK, axis=1)
        if not np.any(near):
            return
        inside = np.zeros(len(centres), dtype=bool)
        inside[near] = self.mesh.contains(centres[near])
        if not np.any(inside):
            return
        depth = signed_distance(self.mesh, centres[inside])  # trimesh: positive inside
        for index, d in zip(np.array(owners)[inside], depth, strict=True):
            name = self._names_of[int(index)]
            found[name] = min(found.get(name, np.inf), -float(d))

    def _link_frame(self, index: int) -> np.ndarray:
        p, cid = self._p, self.client
        if index == -1:
            return self.pose.copy()
        state = p.getLinkState(self.hand_id, index, computeForwardKinematics=True,
                               physicsClientId=cid)
        return pose_from_quaternion(state[4], state[5])

    def fingertip_positions(self) -> np.ndarray:
        """Fingertip contact points from pybullet, in the object frame.

        Returns
        -------
        ndarray (3, 3)
            Rows finger1, thumb, finger2 (the URDF's fingertip frame links).
        """
        p, cid = self._p, self.client
        states = p.getLinkStates(self.hand_id, list(PYBULLET_TIP_LINKS), computeForwardKinematics=True,
                                 physicsClientId=cid)
        return np.array([state[4] for state in states], dtype=float)

    def fingertip_normals(self) -> np.ndarray:
        """Fingertip pad normals (the tip frames' x axes) from pybullet, object frame, (3, 3)."""
        p, cid = self._p, self.client
        states = p.getLinkStates(self.hand_id, list(PYBULLET_TIP_LINKS), computeForwardKinematics=True,
                                 physicsClientId=cid)
        return np.array([pose_from_quaternion(s[4], s[5])[:3, 0] for s in states])

    # ------------------------------------------------------------ closing
    def step_close(self, joint_deltas: Any, distance: float = 0.0) -> dict:
        """Move the joints by ``joint_deltas`` (clipped to the limits) and report contacts.

        Parameters
        ----------
        joint_deltas : ndarray (7,)
            Increments (rad); positive proximal/distal angles close the hand.
        distance : float
            Query radius of :meth:`link_contacts`.

        Returns
        -------
        dict[str, float]
            :meth:`link_contacts` after the step.
        """
        deltas = _check_joints(joint_deltas)
        self.set_hand(np.clip(self.joints + deltas, LOWER, UPPER), self.pose)
        return self.link_contacts(distance)

    def close_until_contact(self, step: float = 0.01, max_steps: int = 200,
                            direction: ArrayLike = CLOSE_DIRECTION) -> tuple[np.ndarray, np.ndarray]:
        """Close each finger along ``direction`` until one of its links touches the object.

        Fingers move together; a finger stops at the first step where one of its links is in
        contact (or its joints reach their limits). The hand pose stays fixed.

        Parameters
        ----------
        step : float
            Joint increment per step (rad), times ``direction``.
        max_steps : int
        direction : ndarray (7,)
            Joint-space direction; the knuckle column is ignored (it moves no finger alone).

        Returns
        -------
        joints : ndarray (7,)
            The final configuration (also the scene's state).
        touched : ndarray (3,) bool
            Which fingers (finger1, thumb, finger2) touch the object.
        """
        return self._move_fingers(+1.0, step, max_steps, direction)

    def open_until_free(self, step: float = 0.01, max_steps: int = 200,
                        direction: ArrayLike = CLOSE_DIRECTION) -> tuple[np.ndarray, np.ndarray]:
        """Open each finger (against ``direction``) until none of its links touches the object.

        Returns
        -------
        joints : ndarray (7,)
        free : ndarray (3,) bool
            Which fingers are free of the object at the end.
        """
        joints, touching = self._move_fingers(-1.0, step, max_steps, direction)
        return joints, ~touching

    def _move_fingers(self, sign: Any, step: float, max_steps: Any,
                      direction: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        direction = _check_joints(direction)
        touching = self._fingers_touching(self.link_contacts())
        # closing stops at contact; opening stops once free
        moving = ~touching if sign > 0 else touching.copy()
        for _ in range(int(max_steps)):
            if not np.any(moving):
                break
            deltas = np.zeros(N_JOINTS)
            for finger in np.flatnonzero(moving):
                columns = FINGER_JOINTS[finger, 1:]
                deltas[columns] = sign * step * direction[columns]
            before = self.joints.copy()
            contacts = self.step_close(deltas)
            touching = self._fingers_touching(contacts)
            stuck = np.array([np.allclose(before[FINGER_JOINTS[f, 1:]], self.joints[FINGER_JOINTS[f, 1:]])
                              for f in range(3)])
            moving &= (~touching if sign > 0 else touching) & ~stuck
        return self.joints.copy(), touching

    def _fingers_touching(self, contacts: dict) -> np.ndarray:
        return np.array([any(name in contacts for name in links) for links in FINGER_LINKS])

    # ------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if getattr(self, "client", None) is not None:
            try:
                self._p.disconnect(physicsClientId=self.client)
            except Exception:  # noqa: BLE001 - already gone (e.g. after fork)
                pass
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc: Any):
        self.close()

    def __del__(self):
        self.close()


# ---------------------------------------------------------------- cache
_CACHE: "OrderedDict[str, HandObjectScene]" = OrderedDict()
_CACHE_PID = os.getpid()


def _hull_planes(vertices: np.ndarray) -> np.ndarray | None:
    """The convex hull's facet planes (F, 4), ``n . x + b <= 0`` inside; None for a flat mesh."""
    try:
        return ConvexHull(vertices).equations
    except QhullError:
        return None


def _mesh_key(obj: ObjectOrMesh) -> str:
    key = getattr(obj, "mesh_hash", None)
    if key:
        return str(key)
    return mesh_hash(object_mesh(obj))


def get_scene(obj: ObjectOrMesh) -> HandObjectScene:
    """The process's scene for ``obj`` (built once, then reused; up to ``SCENE_CACHE_SIZE``).

    Parameters
    ----------
    obj : GraspObject or trimesh.Trimesh

    Returns
    -------
    HandObjectScene
        Shared: its hand state is whatever the last caller set.
    """
    global _CACHE_PID
    if os.getpid() != _CACHE_PID:  # a forked child: the parent's clients are not ours
        _CACHE.clear()
        _CACHE_PID = os.getpid()
    key = _mesh_key(obj)
    scene = _CACHE.get(key)
    if scene is not None and scene.client is not None:
        _CACHE.move_to_end(key)
        return scene
    scene = HandObjectScene(obj)
    _CACHE[key] = scene
    while len(_CACHE) > SCENE_CACHE_SIZE:
        _, old = _CACHE.popitem(last=False)
        old.close()
    return scene


_CHECKER = None


def default_checker() -> SelfCollisionChecker:
    """The process's self-collision checker (it owns a pybullet client), created once.

    Shared by the realisation of planned grasps and their execution.
    """
    global _CHECKER
    if _CHECKER is None:
        _CHECKER = SelfCollisionChecker()
    return _CHECKER


def clear_scene_cache() -> None:
    """Close and forget every cached scene."""
    while _CACHE:
        _, scene = _CACHE.popitem()
        scene.close()


__all__ = ["CLOSE_DIRECTION", "FINGERTIP_LINKS", "FINGERTIP_NAMES", "HandObjectScene",
           "clear_scene_cache", "default_checker", "get_scene"]
