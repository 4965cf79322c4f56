"""Executing a planned grasp in pybullet: open, close until the fingertips touch, judge.

This is the paper's "stable grasp evaluated in simulation using [4]" (Sec. IV): the hand is
put at the planned pose H with the fingers opened a little, the fingers are closed until each
fingertip touches the object, and the grasp is judged at the contacts actually reached by
Ferrari and Canny's Q1 (:func:`gmctl.grasp.quality.ferrari_canny`, the one mu and torque
scale of gmctl), with no self-collision and no contact of a non-fingertip link.

The execution is kinematic (joint positions are set, no dynamics): contacts are found by
pybullet's closest-point queries of the links against the object's triangle mesh in a
:class:`gmctl.sim.scene.HandObjectScene`.

Steps
-----
1. ``invalid_plan``: a record with ``valid = false`` is not executed.
2. Open: every finger's proximal and distal joints move towards open by ``open_by`` (rad,
   clipped to the limits). A finger that still touches the object opens further in steps of
   ``step`` until it is free or at its limit. When any link still touches the object (also
   the palm and the finger bases, which opening cannot free, and links wholly inside a closed
   object) the grasp fails with ``cannot_open``.
3. Close: each finger closes alone (its proximal and distal joints together), by conservative
   advancement: a step is never longer than the link's distance to the object divided by
   ``LINK_SPEED`` (the fastest any point of the finger moves per radian), and at most ``step``,
   so no link passes through a surface and the stop is within ``TOUCH_TOL`` of the first touch.
   The finger stops when its distal link touches (``TOUCH_TOL``); its proximal link touching
   first gives ``link_collision``; both joints at their limits without a touch gives
   ``no_contact`` (a finger whose every point stays farther than the object's bounding sphere
   goes straight to its limits).
4. Judge at the reached configuration: a non-fingertip link touching -> ``link_collision``
   (the planner's distal-penetration allowance does not apply: nothing penetrates here);
   all three distal links touching is required, else ``no_contact``; self-collision ->
   ``self_collision``. The contact of each fingertip is pybullet's closest point on the
   object to its distal link (a pad lying flat on a face touches along a line: of the touching
   points the one nearest the fingertip's pad point); its normal is the outward normal of the
   nearest mesh face, or pybullet's contact normal where the two differ by more than
   ``EDGE_ANGLE`` (an edge or a corner). Q1 = 0 -> ``no_force_closure``; Q1 < ``min_quality``
   -> ``low_quality``.

5. Optionally (``physics=True``), when every analytic check passed: the dynamic check of
   :func:`gmctl.sim.physics.physics_check` at the reached configuration (the object a dynamic
   body, the fingers squeezing, pulled by its weight along +-x, +-y, +-z in turn). A grasp that
   physics drops (``unstable_start``, ``dropped`` or ``slipped``) fails with ``physics_drop``;
   the outcome carries the physics result either way (``physics``, None when not run).

With a ``support`` (:class:`gmctl.sim.support.Support`: the object rests on a table) the hand
must keep off the table: any link within the clearance after opening or at the reached
configuration fails the grasp with ``table_collision`` (the closing sweep between the two is
not checked; the clearance leaves room for it), and ``physics=True`` runs the lift test of
:func:`gmctl.sim.lift.lift_check` (close, lift 10 cm, hold, optionally shake) instead of the
free-space pulls.

The first failing check names the reason (the order of :data:`REASONS`).
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from gmctl.grasp.code import contact_radius, grasp_code
from gmctl.grasp.quality import ferrari_canny
from gmctl.grasp.reasons import EXECUTION_REASONS, FailureReason
from gmctl.hand.collision import SelfCollisionChecker
from gmctl.hand.kinematics import (
    DISTAL_LENGTH,
    FINGER_JOINTS,
    LINK_RADIUS,
    PROXIMAL_LENGTH,
    finger_frames,
    forward_kinematics,
    import_pybullet,
)
from gmctl.hand.model import FINGERTIP_NAMES, LOWER, UPPER
from gmctl.objects.load import GraspObject
from gmctl.objects.reference import object_reference
from gmctl.records.grasp import (  # noqa: F401  (PlannedGrasp, joints_and_pose, planned_grasp: re-exported)
    EXECUTABLE_SCHEMAS,
    PlannedGrasp,
    as_planned,
    joints_and_pose,
    planned_grasp,
)
from gmctl.records.outcome import Outcome, experience_arrays  # noqa: F401  (experience_arrays: re-exported)
from gmctl.rotations import check_pose  # noqa: F401  (re-exported: it was defined here)
from gmctl.sim.decompose import ConvexParts
from gmctl.sim.lift import LiftSettings, lift_check
from gmctl.sim.physics import physics_check
from gmctl.sim.scene import FINGER_LINKS, HandObjectScene, default_checker, get_scene
from gmctl.sim.settings import DEFAULT_MIN_QUALITY, DEFAULT_OPEN_BY, DEFAULT_STEP, ExecutionSettings
from gmctl.sim.support import Support, hand_table_collisions
from gmctl.tolerances import JOINT_LIMIT_TOL

#: A link this close to the object (m) touches it.
TOUCH_TOL = 1e-4
#: Upper bound (m/rad) of the speed of any point of a finger's links when its proximal and
#: distal joints turn together by one radian: the distal capsule's far end lies at most
#: 0.0865 + 0.0545 + 2 * 0.014 m from the proximal axis and 0.0545 + 2 * 0.014 m from the
#: distal axis (0.253 m), rounded up.
LINK_SPEED = 0.26
#: Every point of a finger's links lies within this (m) of its proximal joint (both capsules).
FINGER_REACH = PROXIMAL_LENGTH + DISTAL_LENGTH + LINK_RADIUS + 1e-3
#: Smallest closing step, as a fraction of ``step`` (bounds the steps spent hovering near a
#: surface; the overshoot it allows is below ``step / 64 * LINK_SPEED`` = 0.08 mm).
MIN_STEP_FRACTION = 1.0 / 64.0

#: Failure reasons, in the order they are checked (``physics_drop``, the dynamic check of
#: ``physics=True``, after every analytic reason).
REASONS = EXECUTION_REASONS

#: How far (rad) a finger joint may be from its limit and count as at the limit.
_LIMIT_EPS = JOINT_LIMIT_TOL
#: At an edge, pybullet's contact normal replaces the nearest face's normal when they differ
#: by more than this (rad).
EDGE_ANGLE = np.radians(10.0)


# ------------------------------------------------------------------- the scene
class _FingerQueries:
    """pybullet link indices of a scene's hand, per finger, and closest-point queries."""

    def __init__(self, scene: HandObjectScene):
        self.p = import_pybullet()   # without its banner on stdout
        names = scene.link_index
        self.finger_links = FINGER_LINKS
        vertices = np.asarray(scene.mesh.vertices, dtype=float)
        centre = vertices.min(axis=0) / 2 + vertices.max(axis=0) / 2
        self.sphere = (centre, float(np.linalg.norm(vertices - centre, axis=1).max()))
        self.finger_link_names = frozenset(name for links in FINGER_LINKS for name in links)
        self.index = np.array([[names[proximal], names[distal]] for proximal, distal in FINGER_LINKS])

    def distance(self, scene: HandObjectScene, link_index: int, radius: float) -> float:
        """Smallest signed distance (m) of one link to the object, or inf beyond ``radius``."""
        points = self.p.getClosestPoints(scene.hand_id, scene.object_id, float(radius),
                                         linkIndexA=int(link_index), physicsClientId=scene.client)
        return min((point[8] for point in points), default=np.inf)

    def contact(self, scene: HandObjectScene, link_index: int, radius: float,
                near: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Where one link touches the object: the point (3,) on the object and pybullet's normal (3,).

        A pad lying flat on a face touches it along a line, and pybullet reports one point per
        triangle; of the points within ``TOUCH_TOL`` of the closest one, the one nearest to
        ``near`` (the fingertip's pad point, object frame) is taken. None beyond ``radius``.
        """
        points = self.p.getClosestPoints(scene.hand_id, scene.object_id, float(radius),
                                         linkIndexA=int(link_index), physicsClientId=scene.client)
        if not points:
            return None
        closest = min(point[8] for point in points)
        touching = [point for point in points if point[8] <= closest + TOUCH_TOL]
        best = min(touching, key=lambda point: float(np.sum((np.array(point[6]) - near) ** 2)))
        return np.array(best[6], dtype=float), np.array(best[7], dtype=float)


_QUERIES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _queries(scene: HandObjectScene) -> _FingerQueries:
    found = _QUERIES.get(scene)
    if found is None:
        found = _QUERIES[scene] = _FingerQueries(scene)
    return found


def surface_normals(mesh: trimesh.Trimesh, points: ArrayLike, hints: Any = None, max_angle: float = EDGE_ANGLE) -> np.ndarray:
    """Outward unit normals (k, 3) at contact points (k, 3) on a mesh.

    The normal of the face nearest to each point; at an edge or a corner the nearest face is
    any one of those that meet there, so where a ``hints`` normal (pybullet's contact normal,
    the direction the link was pushed away in) is more than ``max_angle`` (rad) from that face
    normal, the hint is taken instead.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    _, _, triangles = mesh.nearest.on_surface(points)
    normals = np.asarray(mesh.face_normals, dtype=float)[np.asarray(triangles, dtype=int)]
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    if hints is not None:
        hints = np.asarray(hints, dtype=float).reshape(-1, 3)
        length = np.linalg.norm(hints, axis=1)
        usable = length > 0.5
        hints = hints / np.where(usable, length, 1.0)[:, None]
        off = usable & (np.sum(hints * normals, axis=1) < np.cos(max_angle))
        normals[off] = hints[off]
    return normals


# ------------------------------------------------------------------ executing
def _finger_columns(finger: int) -> np.ndarray:
    return FINGER_JOINTS[finger, 1:]


def _open(scene: HandObjectScene, joints: np.ndarray, pose: np.ndarray, open_by: float,
          step: float) -> tuple[np.ndarray, dict, int]:
    """Open the fingers by ``open_by``, then further until free; returns joints, contacts, steps."""
    joints = joints.copy()
    for finger in range(3):
        columns = _finger_columns(finger)
        joints[columns] = np.maximum(joints[columns] - open_by, LOWER[columns])
    scene.set_hand(joints, pose)
    contacts = scene.link_contacts(0.0)
    steps = 1
    queries = None
    while contacts:
        queries = queries or _queries(scene)
        if any(name not in queries.finger_link_names for name in contacts):
            break  # the palm or a finger base touches: opening the fingers cannot free it
        moved = False
        for finger, links in enumerate(queries.finger_links):
            columns = _finger_columns(finger)
            if any(name in contacts for name in links) and np.any(joints[columns] > LOWER[columns] + _LIMIT_EPS):
                joints[columns] = np.maximum(joints[columns] - step, LOWER[columns])
                moved = True
        if not moved:  # the palm, a base, or fingers at their limits: opening cannot free the hand
            break
        scene.set_hand(joints, pose)
        contacts = scene.link_contacts(0.0)
        steps += 1
    return joints, contacts, steps


def _out_of_reach(queries: _FingerQueries, joints: np.ndarray, pose: np.ndarray, finger: int) -> bool:
    """Whether no point of the finger can reach the object whatever its proximal and distal angles.

    The object lies in a sphere about its bounding box centre that holds every vertex; every
    point of the finger's links lies within ``FINGER_REACH`` of its proximal joint.
    """
    obj_centre, obj_radius = queries.sphere
    proximal_origin = finger_frames(joints)[finger, 1, :3, 3]
    origin = pose[:3, :3] @ proximal_origin + pose[:3, 3]
    return float(np.linalg.norm(origin - obj_centre)) > obj_radius + FINGER_REACH


def _close_finger(scene: HandObjectScene, queries: _FingerQueries, joints: np.ndarray, pose: np.ndarray, finger: int,
                  step: float) -> tuple[str | None, int]:
    """Close one finger by conservative advancement; returns (link name or None, steps)."""
    columns = _finger_columns(finger)
    proximal, distal = queries.index[finger]
    names = queries.finger_links[finger]
    radius = step * LINK_SPEED + TOUCH_TOL  # the farthest a link moves in one full step
    min_step = step * MIN_STEP_FRACTION
    steps = 0
    if _out_of_reach(queries, joints, pose, finger):
        joints[columns] = UPPER[columns]   # nothing to touch anywhere on the way: straight to the limit
        scene.set_hand(joints, pose)
        return None, 1
    while True:
        distances = (queries.distance(scene, proximal, radius), queries.distance(scene, distal, radius))
        if distances[1] <= TOUCH_TOL:
            # the distal link touches; its proximal link touching as well is a link collision
            return (names[0] if distances[0] <= TOUCH_TOL else names[1]), steps
        if distances[0] <= TOUCH_TOL:
            return names[0], steps
        if np.all(joints[columns] >= UPPER[columns] - _LIMIT_EPS):
            return None, steps
        nearest = min(distances)
        delta = step if not np.isfinite(nearest) else float(np.clip(nearest / LINK_SPEED, min_step, step))
        joints[columns] = np.minimum(joints[columns] + delta, UPPER[columns])
        scene.set_hand(joints, pose)
        steps += 1


def execute_grasp(record_or_arrays: PlannedGrasp | dict | tuple, obj: GraspObject,
                  scene: HandObjectScene | None = None, settings: ExecutionSettings | None = None, *,
                  support: Support | None = None, parts: ConvexParts | None = None,
                  checker: SelfCollisionChecker | None = None, **changes: Any) -> Outcome:
    """Execute one planned grasp kinematically in pybullet and judge it (module docstring).

    Parameters
    ----------
    record_or_arrays : dict, PlannedGrasp or (joints (7,), pose (4, 4))
        A grasp record as ``gmctl plan`` prints it (``joints``, ``pose``, optional ``valid``,
        ``quality``, ``generation``, ``seed``), or the planned joints and palm pose.
    obj : GraspObject
        The object (mesh in the object frame, ``center_mass``, ``torque_scale``).
    scene : HandObjectScene, optional
        A scene of ``obj``; default the process's cached one (:func:`gmctl.sim.scene.get_scene`).
    settings : ExecutionSettings, optional
        Opening, step, Q1 threshold, friction, and whether (and how) physics checks the grasp;
        default ``ExecutionSettings()``.
    support : Support, optional
        The object rests on this table: the hand must keep off it, and ``physics`` is the lift test.
    parts : ConvexParts, optional
        The object's convex parts for the physics check or lift test (default computed once per
        process; a caller with a store passes its cached ones).
    checker : SelfCollisionChecker, optional
        Default: one per process.
    **changes
        Fields of ``settings`` to change for this call (``execute_grasp(g, obj, step=0.05)``, the
        keywords this function took before ``ExecutionSettings``); also ``physics_options``, a dict
        of ``physics_settings`` fields to change and optionally ``parts``.

    Returns
    -------
    Outcome
        Never raises for a grasp that fails: the failure is the ``reason``.

    Raises
    ------
    InputError
        A malformed record or bad settings.
    """
    planned = as_planned(record_or_arrays)
    options = dict(changes.pop("physics_options", None) or {})
    parts = options.pop("parts", parts)
    settings = (settings or ExecutionSettings()).with_(**changes).validated()
    physics_settings = settings.physics_or_default().with_(**options)
    mu = settings.mu
    if scene is None:
        scene = get_scene(obj)
    common = dict(pose=planned.pose.copy(), planned_quality=planned.quality, generation=planned.generation,
                  seed=planned.seed, object_name=str(getattr(obj, "name", "")),
                  mesh_hash=str(getattr(obj, "mesh_hash", "")), index=planned.index,
                  object_ref=object_reference(obj) if isinstance(obj, GraspObject) else None,
                  support=support)
    if not planned.valid:
        return Outcome(success=False, reason=FailureReason.INVALID_PLAN, joints=planned.joints.copy(), **common)

    joints, contacts, steps = _open(scene, planned.joints, planned.pose, settings.open_by, settings.step)
    if contacts:
        return Outcome(success=False, reason=FailureReason.CANNOT_OPEN, joints=joints,
                       colliding_links=tuple(sorted(contacts)), steps=steps, **common)
    if support is not None:
        on_table = hand_table_collisions(scene, joints, planned.pose, support)
        if on_table:
            return Outcome(success=False, reason=FailureReason.TABLE_COLLISION, joints=joints, table_links=on_table,
                           steps=steps, **common)

    queries = _queries(scene)
    touched = {}
    for finger in range(3):
        link, finger_steps = _close_finger(scene, queries, joints, planned.pose, finger, settings.step)
        steps += finger_steps
        if link is not None:
            touched[FINGERTIP_NAMES[finger]] = link
    scene.set_hand(joints, planned.pose)

    # every link at the end: a non-fingertip link touching fails the grasp
    final = scene.link_contacts(TOUCH_TOL)
    fingertip_links = set(scene.fingertip_links)
    colliding = tuple(sorted(name for name in final if name not in fingertip_links))
    all_touch = all(touched.get(name) == queries.finger_links[f][1] for f, name in enumerate(FINGERTIP_NAMES))
    tips, pads = forward_kinematics(joints)
    result = Outcome(success=False, reason=None, joints=joints, touched=touched, colliding_links=colliding,
                     code=grasp_code(tips, pads), steps=steps, **common)

    if all_touch:
        pad_points = tips @ planned.pose[:3, :3].T + planned.pose[:3, 3]   # object frame
        # all three distal links touch, so each has a closest point
        found: list[Any] = [queries.contact(scene, queries.index[f, 1], 2 * TOUCH_TOL, pad_points[f]) for f in range(3)]
        points = np.array([point for point, _ in found])
        normals = surface_normals(scene.mesh, points, hints=np.array([normal for _, normal in found]))
        result.positions, result.normals = points, normals
        result.quality = float(ferrari_canny(points, normals, obj.center_mass, obj.torque_scale, mu=mu,
                                             edges=settings.edges))
        result.force_closure = result.quality > 0.0
        result.r = float(contact_radius(points, obj.center_mass))

    if checker is None:
        checker = default_checker()
    if support is not None:
        result.table_links = hand_table_collisions(scene, joints, planned.pose, support)
    if result.table_links:
        result.reason = FailureReason.TABLE_COLLISION
    elif colliding:
        result.reason = FailureReason.LINK_COLLISION
    elif not all_touch:
        result.reason = FailureReason.NO_CONTACT
    elif bool(np.asarray(checker.in_collision(joints[None]))[0]):
        result.reason = FailureReason.SELF_COLLISION
    elif not result.force_closure:
        result.reason = FailureReason.NO_FORCE_CLOSURE
    elif result.quality is None or result.quality < settings.min_quality:   # set: all three touch
        result.reason = FailureReason.LOW_QUALITY
    if result.reason is None and settings.physics:
        if support is None:
            result.physics = physics_check(obj, joints, planned.pose, physics_settings, parts=parts)
        else:
            result.physics = lift_check(obj, joints, planned.pose, support, settings.lift or LiftSettings(mu=mu),
                                        parts=parts)
        if not result.physics.stable:
            result.reason = FailureReason.PHYSICS_DROP
    result.success = result.reason is None
    return result


__all__ = ["DEFAULT_MIN_QUALITY", "DEFAULT_OPEN_BY", "DEFAULT_STEP", "ExecutionSettings", "LINK_SPEED", "Outcome", "PlannedGrasp",
           "REASONS", "TOUCH_TOL", "check_pose", "execute_grasp", "experience_arrays",
           "planned_grasp", "surface_normals"]
