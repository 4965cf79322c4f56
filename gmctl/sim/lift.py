"""The lift test: does the hand pick the object up from the table? (``execute --physics --support-plane``)

Where :func:`gmctl.sim.physics.physics_check` holds the object in free space and pulls it along
six directions (the paper's setting), this test is what a robot does on a table: the object
rests on the table (:class:`gmctl.sim.support.Support`, the world is the table frame, z up,
gravity -z), the hand at the reached configuration closes on it, then lifts and holds it.

The world (its own pybullet DIRECT client, 1/240 s steps, the solver and friction settings of
``physics.py``): a static plane at z = 0; the object a dynamic body (its convex parts, the
density and smallest mass of ``physics.py``) at its resting pose; the hand a free body held by
a fixed constraint (``HOLD_FORCE``) that the test moves, its joints position controlled like
``physics.py`` (the knuckle held, the fingers squeezing ``squeeze`` beyond the touch with at
most ``finger_torque``).

Phases (times in :class:`LiftSettings`)
1. ``settle``: squeeze with the object on the table. Moved more than ``max_displacement`` or
   turned more than ``max_rotation`` (world frame) -> ``unstable_start``.
2. ``lift``: the hand rises ``lift_m`` (10 cm) along +z in ``lift_s`` (a smooth ramp).
3. ``hold``: the hand stays for ``hold_s`` (1 s).
4. ``shake`` (optional): the hand moves ``shake_amplitude_m`` back and forth along x, then y,
   at ``shake_hz``, for ``shake_s`` per axis.

Criterion: at the end of every phase after the settle, the object's pose *in the palm frame*
has moved at most ``max_displacement`` (2 cm) and turned at most ``max_rotation`` (0.5 rad)
from where the settle left it, and at the end the object is off the table (no contact) having
risen at least ``lift_m - max_displacement``. Otherwise ``dropped`` when it ends more than
``DROP_DISTANCE`` from its place in the hand, on the table, or touching no hand link, else
``slipped``. The per-phase numbers are the result's ``directions`` (named by phase).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from gmctl.errors import InputError
from gmctl.grasp.quality import DEFAULT_MU
from gmctl.grasp.reasons import PhysicsReason
from gmctl.hand.kinematics import connect_pybullet, import_pybullet, pybullet_joint_arrays
from gmctl.hand.model import UPPER, validate_joints
from gmctl.objects import ObjectOrMesh, object_mesh
from gmctl.rotations import bullet_quaternion, pose_from_quaternion, rotation_angle
from gmctl.sim.decompose import ConvexParts, convex_parts
from gmctl.sim.physics import (
    DEFAULT_DENSITY,
    DEFAULT_FINGER_TORQUE,
    DEFAULT_MAX_DISPLACEMENT,
    DEFAULT_MAX_ROTATION,
    DEFAULT_MIN_MASS,
    DEFAULT_SETTLE_S,
    DEFAULT_SQUEEZE,
    DROP_DISTANCE,
    HULL_MARGIN,
    ROLLING_FRICTION,
    SOLVER_ITERATIONS,
    SPINNING_FRICTION,
    TIME_STEP,
    G,
    PhysicsResult,
    PybulletWorld,
    mass_properties,
    object_shape,
    shape_fields,
)
from gmctl.sim.support import Support

#: Largest force (N) of the constraint that carries the hand (the hand weighs about 2 kg).
HOLD_FORCE = 500.0
#: Lateral friction of the table (pybullet multiplies it by the object's mu).
TABLE_FRICTION = 1.0


@dataclass(frozen=True)
class LiftSettings:
    """The lift test's parameters (module docstring).

    Attributes
    ----------
    lift_m, lift_s : float
        How high (m) the hand rises and in how long (s).
    hold_s : float
        Seconds held at the top.
    shake : bool
        Also shake the hand along x and y.
    shake_amplitude_m, shake_hz, shake_s : float
        Amplitude (m), frequency (Hz) and seconds per axis of the shake.
    settle_s, squeeze, finger_torque, density, min_mass, mu : float
        As in :func:`gmctl.sim.physics.physics_check`.
    max_displacement, max_rotation : float
        Thresholds (m, rad) of the object's pose in the palm frame.
    """

    lift_m: float = 0.10
    lift_s: float = 1.0
    hold_s: float = 1.0
    shake: bool = False
    shake_amplitude_m: float = 0.02
    shake_hz: float = 2.0
    shake_s: float = 1.0
    settle_s: float = DEFAULT_SETTLE_S
    squeeze: float = DEFAULT_SQUEEZE
    finger_torque: float = DEFAULT_FINGER_TORQUE
    density: float = DEFAULT_DENSITY
    min_mass: float = DEFAULT_MIN_MASS
    mu: float = DEFAULT_MU
    max_displacement: float = DEFAULT_MAX_DISPLACEMENT
    max_rotation: float = DEFAULT_MAX_ROTATION

    def __post_init__(self):
        for name in ("lift_m", "lift_s", "shake_hz", "shake_s", "finger_torque", "density", "max_displacement",
                     "max_rotation"):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"lift test: {name} must be a positive number, got {value}")
        for name in ("hold_s", "shake_amplitude_m", "settle_s", "squeeze", "min_mass", "mu"):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"lift test: {name} must be a number >= 0, got {value}")


class _TableWorld(PybulletWorld):
    """The table, the object resting on it and the hand carried by a constraint (table frame)."""

    def __init__(self, mesh: trimesh.Trimesh, parts: ConvexParts, joints: ArrayLike, pose: ArrayLike, support: Support,
                 settings: LiftSettings):
        self.p = p = import_pybullet()
        self.cid = cid = connect_pybullet()
        try:
            p.setPhysicsEngineParameter(fixedTimeStep=TIME_STEP, numSolverIterations=SOLVER_ITERATIONS,
                                        deterministicOverlappingPairs=1, physicsClientId=cid)
            p.setGravity(0.0, 0.0, -G, physicsClientId=cid)
            plane = p.createCollisionShape(p.GEOM_PLANE, planeNormal=[0.0, 0.0, 1.0], physicsClientId=cid)
            self.table = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=plane, physicsClientId=cid)
            p.changeDynamics(self.table, -1, lateralFriction=TABLE_FRICTION, spinningFriction=0.0,
                             rollingFriction=0.0, physicsClientId=cid)
            # the object at rest: its inertial frame (centre of mass, principal axes) placed by the support
            mass, center, moments, axes = mass_properties(mesh, settings.density, settings.min_mass)
            shape = object_shape(p, cid, parts)
            if shape < 0:
                raise InputError("pybullet could not build a collision shape of the object's convex parts")
            inertial = np.eye(4)
            inertial[:3, :3], inertial[:3, 3] = axes, center
            placed = support.transform @ inertial
            self.object_inertial = inertial
            self.object = p.createMultiBody(baseMass=mass, baseCollisionShapeIndex=shape,
                                            baseInertialFramePosition=center.tolist(),
                                            baseInertialFrameOrientation=bullet_quaternion(axes), physicsClientId=cid)
            p.resetBasePositionAndOrientation(self.object, placed[:3, 3].tolist(),
                                              bullet_quaternion(placed[:3, :3]),
                                              physicsClientId=cid)
            p.changeDynamics(self.object, -1, localInertiaDiagonal=moments.tolist(), lateralFriction=settings.mu,
                             spinningFriction=SPINNING_FRICTION, rollingFriction=ROLLING_FRICTION,
                             linearDamping=0.0, angularDamping=0.0, collisionMargin=HULL_MARGIN,
                             physicsClientId=cid)
            self.mass = mass
            # the hand: a free body, its base held where the palm pose puts it
            base = self.load_hand(support.transform @ pose, joints, fixed_base=False)
            self.base_start = base
            self.carrier = p.createConstraint(self.hand, -1, -1, -1, p.JOINT_FIXED, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                                              base[:3, 3].tolist(),
                                              childFrameOrientation=bullet_quaternion(base[:3, :3]),
                                              physicsClientId=cid)
            p.changeConstraint(self.carrier, maxForce=HOLD_FORCE, physicsClientId=cid)
            self.joints = np.asarray(joints, float).copy()
        except Exception:
            self.close()
            raise

    def drive(self, squeeze: float, finger_torque: float) -> None:
        squeezed = self.joints.copy()
        squeezed[1:] = np.minimum(squeezed[1:] + squeeze, UPPER[1:])
        targets = pybullet_joint_arrays(squeezed)[1]
        self.p.setJointMotorControlArray(self.hand, self.joint_indices, self.p.POSITION_CONTROL,
                                         targetPositions=[float(t) for t in targets],
                                         targetVelocities=[0.0] * len(targets),
                                         forces=[finger_torque] * len(targets), physicsClientId=self.cid)

    def move_hand(self, offset: Any) -> None:
        """Carry the hand to its start pose shifted by ``offset`` (3,) m, table frame."""
        target = self.base_start[:3, 3] + np.asarray(offset, float)
        self.p.changeConstraint(self.carrier, jointChildPivot=target.tolist(),
                                jointChildFrameOrientation=bullet_quaternion(self.base_start[:3, :3]),
                                maxForce=HOLD_FORCE, physicsClientId=self.cid)

    def step(self) -> None:
        self.p.stepSimulation(physicsClientId=self.cid)

    def object_frame(self) -> np.ndarray:
        """The object frame in the table frame (4, 4)."""
        position, quat = self.p.getBasePositionAndOrientation(self.object, physicsClientId=self.cid)
        return pose_from_quaternion(position, quat) @ np.linalg.inv(self.object_inertial)

    def palm_frame(self) -> np.ndarray:
        position, quat = self.p.getBasePositionAndOrientation(self.hand, physicsClientId=self.cid)
        return pose_from_quaternion(position, quat) @ np.linalg.inv(self.hand_inertial)

    def object_in_palm(self) -> np.ndarray:
        return np.linalg.inv(self.palm_frame()) @ self.object_frame()

    def on_table(self) -> bool:
        return bool(self.p.getContactPoints(self.object, self.table, physicsClientId=self.cid))

    def in_hand(self) -> bool:
        return bool(self.p.getContactPoints(self.hand, self.object, physicsClientId=self.cid))


def _smooth(fraction: float) -> float:
    """A ramp from 0 to 1 with zero speed at both ends (smoothstep)."""
    fraction = min(max(fraction, 0.0), 1.0)
    return fraction * fraction * (3.0 - 2.0 * fraction)


def lift_check(obj: ObjectOrMesh, joints: ArrayLike, pose: ArrayLike, support: Support, settings: LiftSettings = LiftSettings(),
               parts: ConvexParts | None = None) -> PhysicsResult:
    """Close the hand on the object resting on the table, lift it, hold it (and shake it).

    Parameters
    ----------
    obj : GraspObject or trimesh.Trimesh
        Object frame, metres.
    joints : array_like (7,)
        The reached configuration (fingertips touching).
    pose : array_like (4, 4)
        Palm frame in the object frame.
    support : Support
        The table and the object's resting pose.
    settings : LiftSettings
    parts : ConvexParts, optional
        The object's collision shape (default :func:`gmctl.sim.decompose.convex_parts`).

    Returns
    -------
    PhysicsResult
        ``test`` "lift"; ``directions`` the phases ("lift", "hold", then "shake x", "shake y"),
        with the object's displacement and rotation in the palm frame at the end of each, and
        whether it touched the hand; ``load_n`` its weight.
    """
    mesh = object_mesh(obj)
    if not hasattr(mesh, "vertices") or not hasattr(mesh, "faces"):
        raise InputError("lift_check needs an object with a triangle mesh (GraspObject or trimesh)")
    joints = validate_joints(joints)
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise InputError(f"pose must be a finite 4x4 matrix, got shape {pose.shape}")
    parts = convex_parts(obj) if parts is None else parts
    world = _TableWorld(mesh, parts, joints, pose, support, settings)
    try:
        return _run(world, settings, parts)
    finally:
        world.close()


def _phases(settings: LiftSettings) -> list:
    """(name, seconds, hand offset as a function of the time in the phase) for each phase after the settle."""
    up = np.array([0.0, 0.0, settings.lift_m])
    phases: list = [("lift", settings.lift_s, lambda t: up * _smooth(t / settings.lift_s)),
              ("hold", settings.hold_s, lambda t: up)]
    if settings.shake:
        omega = 2 * np.pi * settings.shake_hz
        for axis, name in ((0, "shake x"), (1, "shake y")):
            unit = np.eye(3)[axis]
            phases.append((name, settings.shake_s,
                           lambda t, unit=unit: up + unit * settings.shake_amplitude_m * np.sin(omega * t)))
    return phases


def _run(world: _TableWorld, settings: LiftSettings, parts: ConvexParts) -> PhysicsResult:
    common = dict(mass_kg=world.mass, load_n=world.mass * G, test="lift", **shape_fields(parts))
    start = world.object_frame()
    world.drive(settings.squeeze, settings.finger_torque)
    steps = 0
    for _ in range(int(round(settings.settle_s / TIME_STEP))):
        world.step()
        steps += 1
    settled = world.object_frame()
    settle_displacement = float(np.linalg.norm(settled[:3, 3] - start[:3, 3]))
    settle_rotation = rotation_angle(start[:3, :3].T @ settled[:3, :3])
    common.update(settle_displacement_m=settle_displacement, settle_rotation_rad=settle_rotation)
    if settle_displacement > settings.max_displacement or settle_rotation > settings.max_rotation:
        return PhysicsResult(stable=False, reason=PhysicsReason.UNSTABLE_START, max_displacement_m=settle_displacement,
                             max_rotation_rad=settle_rotation, steps=steps, **common)
    held = world.object_in_palm()
    names, moved_by, turned_by, touching = [], [], [], []
    for name, seconds, offset in _phases(settings):
        for step in range(1, max(1, int(round(seconds / TIME_STEP))) + 1):
            world.move_hand(offset(step * TIME_STEP))
            world.step()
            steps += 1
        now = world.object_in_palm()
        names.append(name)
        moved_by.append(float(np.linalg.norm(now[:3, 3] - held[:3, 3])))
        turned_by.append(rotation_angle(held[:3, :3].T @ now[:3, :3]))
        touching.append(world.in_hand())
    displacements, rotations, contact = np.array(moved_by), np.array(turned_by), np.array(touching)
    risen = float(world.object_frame()[2, 3] - settled[2, 3])
    lifted = risen >= settings.lift_m - settings.max_displacement and not world.on_table()
    moved = (displacements > settings.max_displacement) | (rotations > settings.max_rotation)
    reason = None
    if not lifted or np.any(moved & ((displacements > DROP_DISTANCE) | ~contact)):
        reason = PhysicsReason.DROPPED if (not lifted or displacements[-1] > DROP_DISTANCE or not contact[-1]) \
            else PhysicsReason.SLIPPED
    elif np.any(moved):
        reason = PhysicsReason.SLIPPED
    return PhysicsResult(stable=reason is None, reason=reason, max_displacement_m=float(displacements.max()),
                         max_rotation_rad=float(rotations.max()), directions=tuple(names),
                         displacements_m=displacements, rotations_rad=rotations, contact=contact, steps=steps,
                         **common)


__all__ = ["HOLD_FORCE", "LiftSettings", "lift_check"]
