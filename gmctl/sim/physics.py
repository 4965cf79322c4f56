"""A dynamic check of an executed grasp: would physics drop the object? (``gmctl execute --physics``)

The analytic check of :mod:`gmctl.sim.execute` (force closure, Q1 at the reached contacts) says
the contacts *could* resist any wrench; this check asks whether the hand at the reached
configuration, squeezing with finite motor torques, actually holds the object when it is
pulled in turn along +x, -x, +y, -y, +z and -z (object frame = world frame), as DexGraspNet
and BODex validate grasps.

The simulation (its own pybullet DIRECT client, never the shared scene's)
- time step 1/240 s, ``SOLVER_ITERATIONS`` solver iterations, no gravity (the load is an
  external force on the object alone, so the fingers do not sag under their own weight);
- the object is a DYNAMIC body: mass = volume x ``density`` (500 kg/m^3), raised to
  ``min_mass`` (50 g); inertia from trimesh (``mesh.moment_inertia`` at that density) in its
  principal axes; collision shape the object's convex parts (:mod:`gmctl.sim.decompose`: its
  convex hull when it is at least 0.97 convex, else a CoACD decomposition loaded as one compound
  shape), so a handle or a rim is simulated as it is. The result names the shape (``shape``,
  ``parts``); ``hull_approximation`` is true only when a hull stood in for an object less than
  ``CONVEXITY_MIN`` (0.9) convex (an explicit ``parts`` of one hull);
- friction set explicitly: pybullet combines lateral friction as the product of the two
  bodies' coefficients and spinning / rolling friction as ``s_a mu_b + s_b mu_a``, so the object
  carries ``mu`` (gmctl's one ``DEFAULT_MU``), spinning ``SPINNING_FRICTION`` and rolling
  ``ROLLING_FRICTION``, and every hand link lateral 1, spinning and rolling 0: every contact
  then has exactly friction ``mu``, spinning 0.1 and rolling 1e-4;
- the hand has a fixed base at the palm pose H; its 8 revolute joints (the knuckle DoF drives
  both knuckle joints) are position controlled: the knuckle holds its reached angle, every
  proximal and distal joint is driven ``squeeze`` (0.05 rad) beyond its reached angle, like the
  paper's real hand closing the fingers a little further after the touch, with at most
  ``finger_torque`` (2 N m, about the SDH's own) - moderate, so the fingers neither penetrate
  and explode (very high forces) nor drift.

Steps
1. Squeeze (``settle_s``, no load). If the object moves more than ``max_displacement`` or turns
   more than ``max_rotation`` already, the grasp is ``unstable_start`` (the fingers push it
   away: squeezed out of an unstable grasp, or the convex hull overlapping the fingers).
2. The squeezed state is saved; for each direction it is restored (pybullet's saveState /
   restoreState, contacts included) and a force of ``load_factor`` x the object's weight pulls
   the object's centre of mass along that direction for ``duration_s`` seconds. The load
   factor is 1 by default: the object's own weight in each direction, as in DexGraspNet's six
   gravity directions (BODex's 10 x weight assumes a squeeze designed for it; use
   ``load_factor`` for a safety margin against the arm's accelerations).
3. In each direction the object's displacement (of its centre of mass) and rotation from the
   squeezed pose are measured at the end. A direction stops early once the object is
   ``DROP_DISTANCE`` away, or once, after ``REST_AFTER_S`` of load, it is at rest
   (``REST_SPEED``, ``REST_SPIN``): static friction holds it there. Stable if every direction
   stays within ``max_displacement`` (2 cm) and ``max_rotation`` (0.5 rad); otherwise
   ``dropped`` if in some direction the object was farther than ``DROP_DISTANCE`` or touched no
   link of the hand at the end, else ``slipped``.

pybullet in DIRECT mode is deterministic when everything is built afresh: each check builds its
own world, so the same input gives the same numbers.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from gmctl.errors import InputError
from gmctl.grasp.reasons import PHYSICS_REASONS, PhysicsReason, reason_text
from gmctl.hand import urdf_path
from gmctl.hand.kinematics import connect_pybullet, import_pybullet, pybullet_joint_arrays, pybullet_load_flags
from gmctl.hand.model import UPPER, validate_joints
from gmctl.objects import ObjectOrMesh, object_mesh
from gmctl.rotations import bullet_quaternion, check_pose, pose_from_quaternion, quaternion_angle
from gmctl.sim.decompose import SHAPE_HULL, ConvexParts, convex_parts
from gmctl.sim.settings import (  # noqa: F401  (the defaults are re-exported: they were defined here)
    DEFAULT_DENSITY,
    DEFAULT_DURATION_S,
    DEFAULT_FINGER_TORQUE,
    DEFAULT_LOAD_FACTOR,
    DEFAULT_MAX_DISPLACEMENT,
    DEFAULT_MAX_ROTATION,
    DEFAULT_MIN_MASS,
    DEFAULT_SETTLE_S,
    DEFAULT_SQUEEZE,
    DIRECTION_NAMES,
    DIRECTIONS,
    PhysicsSettings,
    load_directions,
)

#: Simulation time step (s) and constraint-solver iterations (VGN and BURG use these values).
TIME_STEP = 1.0 / 240.0
SOLVER_ITERATIONS = 150
#: Gravitational acceleration (m/s^2): the load is ``load_factor`` x mass x G.
G = 9.81
#: An object this far (m) from its squeezed pose has left the hand ("dropped").
DROP_DISTANCE = 0.05
#: A direction ends early once the object, loaded at least ``REST_AFTER_S`` seconds, moves
#: slower than ``REST_SPEED`` (m/s) and turns slower than ``REST_SPIN`` (rad/s) (tested every
#: ``REST_EVERY`` steps): held in static friction, it stays (a creep that slow would take 10 s
#: to reach the 2 cm threshold).
REST_AFTER_S = 0.2
REST_SPEED = 2e-3
REST_SPIN = 2e-2
REST_EVERY = 12
#: volume / hull volume below this: the convex hull collision shape is a coarse stand-in.
CONVEXITY_MIN = 0.9
#: Spinning and rolling friction of every contact (BURG toolkit's values).
SPINNING_FRICTION = 0.1
ROLLING_FRICTION = 1e-4
#: Collision margin (m) of the object's hull: small, so a touching fingertip is not pushed away
#: at the start, but not 0 (convex-convex queries need a little margin to be robust).
HULL_MARGIN = 5e-4



@dataclass
class PhysicsResult:
    """The verdict of :func:`physics_check`.

    Attributes
    ----------
    stable : bool
        The object stayed within the thresholds in every direction.
    reason : str or None
        None when stable, else ``unstable_start``, ``dropped`` or ``slipped``.
    max_displacement_m, max_rotation_rad : float
        Largest displacement (m) and rotation (rad) over the directions (over the squeeze for
        ``unstable_start``, when no load was applied).
    directions : tuple of str
        Names of the load directions ("+x", ...), k of them (0 for ``unstable_start``).
    displacements_m, rotations_rad : ndarray (k,)
        Per direction, from the squeezed pose.
    contact : ndarray (k,) bool
        Per direction, whether the object still touched the hand at the end.
    settle_displacement_m, settle_rotation_rad : float
        How far the squeeze alone moved and turned the object from its start pose.
    mass_kg : float
        Simulated mass.
    load_n : float
        The pulling force (N).
    convexity : float
        Object volume / convex hull volume (1 for convex objects; NaN for an open mesh).
    hull_approximation : bool
        ``convexity < CONVEXITY_MIN`` (or unknown) and the convex hull stood in for the object.
    steps : int
        Simulation steps taken.
    shape : str
        The object's collision shape: ``convex_hull`` or ``decomposition``.
    parts : int
        Convex parts of that shape.
    test : str
        ``pull`` (free space, six directions) or ``lift`` (on a table, :mod:`gmctl.sim.lift`).
    """

    stable: bool
    reason: str | None
    max_displacement_m: float
    max_rotation_rad: float
    directions: tuple = ()
    displacements_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rotations_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    contact: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    settle_displacement_m: float = 0.0
    settle_rotation_rad: float = 0.0
    mass_kg: float = 0.0
    load_n: float = 0.0
    convexity: float = 1.0
    hull_approximation: bool = False
    steps: int = 0
    shape: str = SHAPE_HULL
    parts: int = 1
    test: str = "pull"

    def to_record(self) -> dict:
        """The result as JSON-ready dict (the ``physics`` field of ``gmctl.outcome/1``)."""
        return {
            "stable": bool(self.stable),
            "reason": reason_text(self.reason),
            "max_displacement_m": float(self.max_displacement_m),
            "max_rotation_rad": float(self.max_rotation_rad),
            "directions": {name: {"displacement_m": float(d), "rotation_rad": float(r), "contact": bool(c)}
                           for name, d, r, c in zip(self.directions, self.displacements_m, self.rotations_rad,
                                                    self.contact, strict=True)},
            "settle_displacement_m": float(self.settle_displacement_m),
            "settle_rotation_rad": float(self.settle_rotation_rad),
            "mass_kg": float(self.mass_kg),
            "load_n": float(self.load_n),
            "convexity": float(self.convexity) if np.isfinite(self.convexity) else None,
            "hull_approximation": bool(self.hull_approximation),
            "steps": int(self.steps),
            "shape": self.shape,
            "parts": int(self.parts),
            "test": self.test,
        }


# ------------------------------------------------------------------ helpers
def mass_properties(mesh: trimesh.Trimesh, density: float = DEFAULT_DENSITY,
                    min_mass: float = DEFAULT_MIN_MASS) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Mass, centre of mass and principal inertia of a mesh at a density.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    density : float
        kg/m^3.
    min_mass : float
        Lighter objects are raised to this mass (kg); the inertia scales with it.

    Returns
    -------
    mass : float
    center : ndarray (3,)
        Centre of mass (object frame).
    inertia_diagonal : ndarray (3,)
        Principal moments (kg m^2).
    axes : ndarray (3, 3)
        Principal axes as columns (a proper rotation, object frame).
    """
    volume = float(abs(mesh.volume)) if mesh.is_watertight else 0.0
    if not volume > 0:
        volume = float(mesh.convex_hull.volume)   # an open mesh has no volume: its hull's
        source = mesh.convex_hull
    else:
        source = mesh
    mass = max(density * volume, min_mass)
    # trimesh's moment_inertia is at unit density about the centre of mass, object axes
    inertia = np.asarray(source.moment_inertia, dtype=float) * (mass / volume)
    moments, axes = np.linalg.eigh((inertia + inertia.T) / 2)
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return mass, np.asarray(source.center_mass, dtype=float), np.maximum(moments, 1e-12), axes


def object_shape(p: Any, cid: int, parts: ConvexParts) -> int:
    """A pybullet collision shape of the object's convex parts (object frame); -1 on failure.

    One part is a convex mesh from vertices; several are written as one OBJ file with an ``o``
    group per part, which pybullet loads as a compound of convex hulls (its
    ``createCollisionShapeArray`` takes no vertex lists).
    """
    if len(parts.parts) == 1:
        return p.createCollisionShape(p.GEOM_MESH, vertices=np.asarray(parts.parts[0], float).tolist(),
                                      physicsClientId=cid)
    with tempfile.TemporaryDirectory(prefix="gmctl-parts-") as folder:
        path = os.path.join(folder, "parts.obj")
        with open(path, "w") as handle:
            handle.write(parts.to_obj_text())
        return p.createCollisionShape(p.GEOM_MESH, fileName=path, physicsClientId=cid)


# ------------------------------------------------------------------ the world
class PybulletWorld:
    """A physics world of its own pybullet client (``p``, ``cid``), closed once with :meth:`close`."""

    p: Any  # the pybullet module
    cid: int | None

    def close(self) -> None:
        if getattr(self, "cid", None) is not None:
            try:
                self.p.disconnect(physicsClientId=self.cid)
            except Exception:  # already gone
                pass
            self.cid = None

    def load_hand(self, palm_pose: np.ndarray, joints: ArrayLike, *, fixed_base: bool) -> np.ndarray:
        """Load the SDH as ``self.hand`` with its palm at ``palm_pose`` and its joints at ``joints``
        (``self.joint_indices``), every link with neutral friction multipliers, so that the
        object's coefficients are those of every contact.

        The base is placed by its inertial frame, which pybullet's base pose means (the pitfall of
        gmctl.sim.scene); ``self.hand_inertial`` (4, 4) is that frame in the palm's.

        Parameters
        ----------
        palm_pose : np.ndarray, shape (4, 4)
            The palm in the world frame.
        joints : array_like, shape (7,)
        fixed_base : bool
            A fixed hand (the physics check), or a free body that a constraint carries (the lift).

        Returns
        -------
        np.ndarray, shape (4, 4)
            The pose the base's inertial frame was given.
        """
        p, cid = self.p, self.cid
        self.hand = p.loadURDF(str(urdf_path()), useFixedBase=fixed_base, flags=pybullet_load_flags(),
                               physicsClientId=cid)
        inertial = p.getDynamicsInfo(self.hand, -1, physicsClientId=cid)
        self.hand_inertial = pose_from_quaternion(inertial[3], inertial[4])
        base = palm_pose @ self.hand_inertial
        p.resetBasePositionAndOrientation(self.hand, base[:3, 3].tolist(), bullet_quaternion(base[:3, :3]),
                                          physicsClientId=cid)
        joint_indices, angles = pybullet_joint_arrays(joints)
        self.joint_indices = [int(i) for i in joint_indices]
        for index, angle in zip(self.joint_indices, angles, strict=True):
            p.resetJointState(self.hand, index, float(angle), 0.0, physicsClientId=cid)
        for link in range(-1, p.getNumJoints(self.hand, physicsClientId=cid)):
            p.changeDynamics(self.hand, link, lateralFriction=1.0, spinningFriction=0.0, rollingFriction=0.0,
                             physicsClientId=cid)
        return base


class _World(PybulletWorld):
    """One physics world: the fixed hand at the palm pose and the dynamic object."""

    def __init__(self, mesh: trimesh.Trimesh, joints: ArrayLike, pose: ArrayLike, *, density: Any, min_mass: Any, mu: float,
                 finger_torque: float, parts: ConvexParts):
        self.p = p = import_pybullet()
        self.cid = cid = connect_pybullet()
        try:
            p.setPhysicsEngineParameter(fixedTimeStep=TIME_STEP, numSolverIterations=SOLVER_ITERATIONS,
                                        deterministicOverlappingPairs=1, physicsClientId=cid)
            p.setGravity(0.0, 0.0, 0.0, physicsClientId=cid)
            self.load_hand(np.asarray(pose, dtype=float), joints, fixed_base=True)
            self.joints = np.asarray(joints, dtype=float).copy()
            self.finger_torque = finger_torque

            # the object: its convex parts, centre of mass and principal axes as inertial frame
            mass, center, moments, axes = mass_properties(mesh, density, min_mass)
            shape = object_shape(p, cid, parts)
            if shape < 0:
                raise InputError("pybullet could not build a convex collision shape of the object")
            self.inertial_quat = np.asarray(bullet_quaternion(axes))
            self.center = center
            self.mass = mass
            self.object = p.createMultiBody(baseMass=mass, baseCollisionShapeIndex=shape,
                                            baseInertialFramePosition=center.tolist(),
                                            baseInertialFrameOrientation=self.inertial_quat.tolist(),
                                            basePosition=[0.0, 0.0, 0.0], physicsClientId=cid)
            p.changeDynamics(self.object, -1, localInertiaDiagonal=moments.tolist(), lateralFriction=mu,
                             spinningFriction=SPINNING_FRICTION, rollingFriction=ROLLING_FRICTION,
                             linearDamping=0.0, angularDamping=0.0, collisionMargin=HULL_MARGIN,
                             physicsClientId=cid)
        except Exception:
            self.close()
            raise

    def drive(self, squeeze: float) -> None:
        """Position control of all 8 joints: the knuckle (both joints) held, the fingers squeezing."""
        p = self.p
        squeezed = self.joints.copy()
        squeezed[1:] = np.minimum(squeezed[1:] + squeeze, UPPER[1:])   # no knuckle: it only spreads
        targets = pybullet_joint_arrays(squeezed)[1]
        p.setJointMotorControlArray(self.hand, self.joint_indices, p.POSITION_CONTROL,
                                    targetPositions=[float(t) for t in targets],
                                    targetVelocities=[0.0] * len(targets),
                                    forces=[self.finger_torque] * len(targets), physicsClientId=self.cid)

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        position, quat = self.p.getBasePositionAndOrientation(self.object, physicsClientId=self.cid)
        return np.array(position), np.array(quat)

    def touching(self) -> bool:
        return bool(self.p.getContactPoints(self.hand, self.object, physicsClientId=self.cid))

    def step(self, force: bool | None = None, at: Any = None) -> None:
        """One time step; ``force`` (3,) N on the object's centre of mass ``at`` (3,), world frame."""
        p = self.p
        if force is not None:
            # pybullet clears external forces after every step: apply it each time
            p.applyExternalForce(self.object, -1, force, at, p.WORLD_FRAME, physicsClientId=self.cid)
        p.stepSimulation(physicsClientId=self.cid)

    def at_rest(self) -> bool:
        """Whether the object moves slower than ``REST_SPEED`` and turns slower than ``REST_SPIN``."""
        linear, angular = self.p.getBaseVelocity(self.object, physicsClientId=self.cid)
        return bool(np.linalg.norm(linear) < REST_SPEED and np.linalg.norm(angular) < REST_SPIN)



def physics_check(obj: ObjectOrMesh, joints: ArrayLike, pose: ArrayLike, settings: PhysicsSettings | None = None, *,
                  parts: ConvexParts | None = None, **changes: Any) -> PhysicsResult:
    """Hold the object with the hand at ``joints``, ``pose`` and pull it along each direction.

    Parameters
    ----------
    obj : GraspObject or trimesh.Trimesh
        The object (mesh in the object frame = the world frame).
    joints : array_like (7,)
        The reached configuration (fingertips touching), order of ``JOINT_NAMES``.
    pose : array_like (4, 4)
        Palm frame in the object frame.
    settings : PhysicsSettings, optional
        Directions, durations, load, squeeze, torque, mass, friction and thresholds (default
        ``PhysicsSettings()``).
    parts : ConvexParts, optional
        The object's collision shape; default :func:`gmctl.sim.decompose.convex_parts` of the
        object (computed once per process, or read from a store's cache by the caller).
    **changes
        Fields of ``settings`` to change for this call (``physics_check(obj, j, H, load_factor=2)``).

    Returns
    -------
    PhysicsResult

    Raises
    ------
    InputError
        Bad joints, pose or parameters.
    """
    mesh = object_mesh(obj)
    if not hasattr(mesh, "vertices") or not hasattr(mesh, "faces"):
        raise InputError("physics_check needs an object with a triangle mesh (GraspObject or trimesh)")
    joints = validate_joints(joints)
    pose = check_pose(pose)
    settings = (settings or PhysicsSettings()).with_(**changes).validated()

    if parts is None:
        parts = convex_parts(obj)
    world = _World(mesh, joints, pose, density=settings.density, min_mass=settings.min_mass, mu=settings.mu,
                   finger_torque=settings.finger_torque, parts=parts)
    try:
        return _run(world, settings, parts)
    finally:
        world.close()


def shape_fields(parts: ConvexParts) -> dict:
    """The fields of a :class:`PhysicsResult` that describe the object's collision shape."""
    return dict(convexity=parts.convexity, shape=parts.shape, parts=len(parts.parts),
                hull_approximation=parts.shape == SHAPE_HULL and not parts.convexity >= CONVEXITY_MIN)


def _run(world: _World, settings: PhysicsSettings, parts: ConvexParts) -> PhysicsResult:
    p, cid = world.p, world.cid
    units, names = load_directions(settings.directions)
    duration_s, settle_s, load_factor = settings.duration_s, settings.settle_s, settings.load_factor
    squeeze, max_displacement, max_rotation = settings.squeeze, settings.max_displacement, settings.max_rotation
    start_position, start_quat = world.object_pose()
    common = dict(mass_kg=world.mass, load_n=load_factor * world.mass * G, **shape_fields(parts))
    world.drive(squeeze)
    steps = 0
    for _ in range(int(round(settle_s / TIME_STEP))):
        world.step()
        steps += 1
    settled_position, settled_quat = world.object_pose()
    settle_displacement = float(np.linalg.norm(settled_position - start_position))
    settle_rotation = quaternion_angle(start_quat, settled_quat)
    common.update(settle_displacement_m=settle_displacement, settle_rotation_rad=settle_rotation)
    if settle_displacement > max_displacement or settle_rotation > max_rotation:
        return PhysicsResult(stable=False, reason=PhysicsReason.UNSTABLE_START, max_displacement_m=settle_displacement,
                             max_rotation_rad=settle_rotation, steps=steps, **common)

    saved = p.saveState(physicsClientId=cid)
    load = load_factor * world.mass * G
    n_steps = max(1, int(round(duration_s / TIME_STEP)))
    min_steps = int(round(REST_AFTER_S / TIME_STEP))
    moved_by, turned_by, touching = [], [], []
    for unit in units:
        p.restoreState(stateId=saved, physicsClientId=cid)
        world.drive(squeeze)
        force = (unit * load).tolist()
        position = settled_position
        for step in range(1, n_steps + 1):
            world.step(force, position.tolist())
            steps += 1
            position, _ = world.object_pose()
            if np.linalg.norm(position - settled_position) > DROP_DISTANCE:
                break
            # held at rest under the load: static friction keeps it there
            if step >= min_steps and step % REST_EVERY == 0 and world.at_rest():
                break
        position, quat = world.object_pose()
        moved_by.append(float(np.linalg.norm(position - settled_position)))
        turned_by.append(quaternion_angle(settled_quat, quat))
        touching.append(world.touching())
    displacements, rotations, contact = np.array(moved_by), np.array(turned_by), np.array(touching)
    moved = (displacements > max_displacement) | (rotations > max_rotation)
    reason = None
    if np.any(moved & ((displacements > DROP_DISTANCE) | ~contact)):
        reason = PhysicsReason.DROPPED
    elif np.any(moved):
        reason = PhysicsReason.SLIPPED
    return PhysicsResult(stable=reason is None, reason=reason, max_displacement_m=float(displacements.max()),
                         max_rotation_rad=float(rotations.max()), directions=tuple(names),
                         displacements_m=displacements, rotations_rad=rotations, contact=contact, steps=steps,
                         **common)


__all__ = ["CONVEXITY_MIN", "DEFAULT_DURATION_S", "DEFAULT_FINGER_TORQUE", "DEFAULT_LOAD_FACTOR",
           "DEFAULT_MAX_DISPLACEMENT", "DEFAULT_MAX_ROTATION", "DEFAULT_SQUEEZE", "DIRECTIONS", "DIRECTION_NAMES",
           "PHYSICS_REASONS", "PhysicsResult", "PhysicsSettings", "mass_properties", "object_shape", "physics_check",
           "shape_fields"]
