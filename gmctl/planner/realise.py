"""Realising a fingertip grasp: hand configuration, hand pose, post-optimisation, validity.

Given three contacts (positions and outward surface normals in the object frame) and a hand
configuration ``theta0`` from the heuristic (Eq. 5), this module

1. fits the hand pose H0 that puts the fingertips F(theta0) onto the contacts in the
   least-squares sense (Kabsch, :func:`gmctl.grasp.pose.fit_rigid`) and measures the heuristic's
   positioning error epsilon = mean_i |c_i - T_O(F(theta0), H0)_i| (the paper's measure, Fig. 7-9);
2. post-optimises the 7 joints and the 6-D pose together (bounded least squares: the batched
   Levenberg-Marquardt of :mod:`gmctl.planner.lm`, joint limits by projection) to minimise the
   fingertip position error plus the misalignment of each fingertip pad normal (turned by H)
   against the inward contact normal -n_i, weighted by ``normal_weight``;
3. judges validity: position error after <= ``tolerance``, no self-collision, and no contact of
   a non-fingertip link with the object (the pybullet scene of :mod:`gmctl.sim.scene`);
4. when the hand meets the object, repairs the run: pybullet's closest points between the
   offending links and the object give tangent planes, and the post-optimisation runs again from
   where it ended with clearance constraints that hold the links off those planes
   (:func:`clearance_constraints`, :class:`gmctl.planner.lm.Clearances`), up to
   ``repairs`` rounds, each judged again. Collisions are checked after each run, not kept away
   during it: a distance query inside the optimiser would cost a pybullet call per residual
   evaluation, the linearised planes cost nothing;
5. when the result is still not valid, restarts from perturbed starts (seeded by ``rng``), all
   solved in one batch, and keeps the first valid result, else the best.

Pose convention: ``pose`` is the 4x4 homogeneous transform of the palm frame in the object
frame, x_object = R x_palm + t.

Parameterisation of the optimiser (13 parameters): the 7 joints, a rotation increment and the
translation t (:mod:`gmctl.planner.lm`). ``_GraspResiduals`` keeps the residuals and analytic
Jacobian of the first formulation (rotation vector omega with R = exp([omega]x) R0, left
Jacobian of SO(3)) for reference; both Jacobians are tested against finite differences.

Object contact rule (documented choice): links other than the three distal links must keep a
signed distance > ``clearance`` (default 0: touching counts) from the object; the distal links
(which carry the fingertips) may touch, but must not penetrate deeper than
``gmctl.tolerances.FINGERTIP_PENETRATION_TOL`` (5 mm: the fingertip may sit up to
``REALISED_TOL`` inside the surface and the pad rounds off towards the tip).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike

from gmctl import tolerances
from gmctl.errors import InputError
from gmctl.grasp.pose import fit_rigid
from gmctl.grasp.reasons import REALISATION_REASONS, FailureReason, reason_text
from gmctl.hand.collision import SelfCollisionChecker
from gmctl.hand.kinematics import LINK_NAMES, LINK_RADIUS, forward_kinematics, link_segments
from gmctl.hand.model import LOWER, N_JOINTS, UPPER
from gmctl.objects import GraspObject
from gmctl.planner.lm import Clearances, LmSettings, solve_batch
from gmctl.rotations import left_jacobian as _left_jacobian
from gmctl.rotations import matrix_to_quaternion, pose_matrix, rotation_from_vector, skew
from gmctl.rotations import orthonormalise as _orthonormalise
from gmctl.sim.scene import HandObjectScene, default_checker, get_scene

#: Weight of the normal residuals (metres per unit of normal difference): a pad normal off by
#: 0.1 rad costs as much as a fingertip 1 mm off its contact. Positions decide validity, so
#: normals are a soft preference that must not pull the fingertips off the contacts.
DEFAULT_NORMAL_WEIGHT = 0.01
#: Residual evaluations allowed per post-optimisation run.
DEFAULT_MAX_NFEV = 60
#: Extra post-optimisation runs from perturbed starts when the first result is not valid.
DEFAULT_RESTARTS = 4
#: Standard deviation (rad) of the joint perturbation of restart k is k times this.
RESTART_SIGMA = 0.25
#: Central-difference step (rad) of the joint Jacobian.
_JOINT_STEP = 1e-6
#: Repair rounds for a run whose hand meets the object (each: pybullet's closest points, then one
#: post-optimisation with clearance constraints from them, then the judge again).
DEFAULT_REPAIRS = 2
#: Distance (m) a repaired link is held beyond what the contact rule allows, so the linearised
#: constraints leave it clear of the curved surface too.
REPAIR_MARGIN = 1e-3

#: Failures of a realisation, in the order of severity (:data:`gmctl.grasp.reasons.REALISATION_REASONS`).
REASONS = REALISATION_REASONS
#: First-run failures the planner restarts the post-optimisation for; after an object collision
#: (and its repair) it re-plans instead (perturbed restarts freed 1 of 37 such grasps on rivella
#: and box).
PLANNER_RESTART_REASONS = (FailureReason.ERROR_ABOVE_TOLERANCE, FailureReason.SELF_COLLISION)


@dataclass(frozen=True)
class RealiseSettings:
    """How :func:`realise_grasp` post-optimises and judges a grasp.

    Attributes
    ----------
    tolerance : float
        Largest accepted mean fingertip error after post-optimisation (m).
    normal_weight : float
        Weight (m) of the normal residuals; 0 ignores normals.
    max_nfev : int
        Residual evaluations per post-optimisation run.
    restarts : int
        Extra runs from perturbed starts (standard deviation ``k * RESTART_SIGMA`` for run k)
        while the result is not valid; the first valid one is kept, else the best (collisions
        rank before misses, ties by the error).
    clearance : float
        Non-fingertip links closer than this to the object (m) count as touching it.
    restart_reasons : tuple of FailureReason
        The failures of the first run that the restarts are tried for (default: all). The
        planner leaves out ``object_collision`` (:data:`PLANNER_REALISATION`): restarts freed 1
        of 37 such grasps on rivella and box, so it re-plans at once instead.
    repairs : int
        Repair rounds when the first run's hand meets the object (0: none): each post-optimises
        again with clearance constraints on the links that came within ``clearance`` plus
        ``REPAIR_MARGIN`` of it (:func:`clearance_constraints`), from where the run ended.
        Deterministic: they draw nothing from ``rng``.
    """

    tolerance: float = tolerances.REALISED_TOL
    normal_weight: float = DEFAULT_NORMAL_WEIGHT
    max_nfev: int = DEFAULT_MAX_NFEV
    restarts: int = DEFAULT_RESTARTS
    clearance: float = 0.0
    restart_reasons: tuple = REASONS
    repairs: int = DEFAULT_REPAIRS


#: The planner's realisation: restarts only for misses and self-collisions.
PLANNER_REALISATION = RealiseSettings(restart_reasons=PLANNER_RESTART_REASONS)


@dataclass
class Realisation:
    """A realised grasp: the hand configuration, its pose and the verdict.

    Attributes
    ----------
    joints : ndarray (7,)
        Post-optimised joint angles (rad), within the joint limits.
    pose : ndarray (4, 4)
        Palm frame in the object frame after post-optimisation (proper rotation).
    error_before_m : float
        Heuristic's positioning error epsilon (m): mean fingertip-to-contact distance of
        F(theta0) after the least-squares rigid fit H0.
    error_after_m : float
        The same after post-optimisation (m).
    normal_error : float
        Mean angle (rad) between the turned fingertip pad normals and the inward contact normals.
    valid : bool
        True when the error is within the tolerance and no collision was found.
    reason : str or None
        None when valid, else the first failure of ``"error_above_tolerance"``,
        ``"self_collision"``, ``"object_collision"``.
    self_collision : bool
        The hand collides with itself in ``joints``.
    object_collision : tuple of str
        Names of the links that touch the object although they must not (non-fingertip links
        touching, distal links penetrating too deep).
    object_checked : bool
        False when no object was given (only contacts are known): no object check was done.
    theta0 : ndarray (7,)
        The start configuration (clipped to the joint limits).
    pose0 : ndarray (4, 4)
        The initial rigid fit H0.
    nfev : int
        Residual evaluations spent in post-optimisation (all runs).
    """

    joints: np.ndarray
    pose: np.ndarray
    error_before_m: float
    error_after_m: float
    normal_error: float
    valid: bool
    reason: str | None
    self_collision: bool
    object_collision: tuple = ()
    object_checked: bool = True
    theta0: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    pose0: np.ndarray = field(default_factory=lambda: np.eye(4))
    nfev: int = 0

    def to_dict(self) -> dict:
        """The realisation as plain JSON-ready fields (shared by ``gmctl ik`` and grasp records).

        Returns
        -------
        dict
            ``joints`` (7), ``pose`` (4x4 rows), ``position`` (3), ``quaternion`` (x, y, z, w),
            ``error_before_m``, ``error_after_m``, ``normal_error_rad``, ``valid``, ``reason``,
            ``self_collision``, ``object_collision`` (list), ``object_checked``.
        """
        return {
            "joints": [float(v) for v in self.joints],
            "pose": [[float(v) for v in row] for row in self.pose],
            "position": [float(v) for v in self.pose[:3, 3]],
            # w >= 0, as in the grasp records of gmctl plan
            "quaternion": [float(v) for v in matrix_to_quaternion(self.pose[:3, :3])[0]],
            "error_before_m": float(self.error_before_m),
            "error_after_m": float(self.error_after_m),
            "normal_error_rad": float(self.normal_error),
            "valid": bool(self.valid),
            "reason": reason_text(self.reason),
            "self_collision": bool(self.self_collision),
            "object_collision": list(self.object_collision),
            "object_checked": bool(self.object_checked),
        }


# ------------------------------------------------------------------ residuals
class _GraspResiduals:
    """Residuals (18,) and Jacobian (18, 13) of the post-optimisation.

    x = (theta (7), omega (3), t (3)); R = exp([omega]x) R0.
    Residuals: 9 position components R p_i(theta) + t - c_i, then 9 weighted normal
    components w (R n_i(theta) + n_c_i) (zero when the pad normal points along -n_c_i).
    """

    def __init__(self, contacts: np.ndarray, contact_normals: np.ndarray, rotation0: np.ndarray,
                 normal_weight: float) -> None:
        self.contacts = contacts
        self.contact_normals = contact_normals
        self.rotation0 = rotation0
        self.weight = float(normal_weight)
        self.nfev = 0
        steps = _JOINT_STEP * np.eye(N_JOINTS)
        self._steps = np.concatenate([steps, -steps])  # (14, 7)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return x[:N_JOINTS], rotation_from_vector(x[7:10]) @ self.rotation0, x[10:13]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        self.nfev += 1
        theta, rotation, translation = self.unpack(x)
        tips, pads = forward_kinematics(theta[None])
        r_pos = tips[0] @ rotation.T + translation - self.contacts
        r_nrm = self.weight * (pads[0] @ rotation.T + self.contact_normals)
        return np.concatenate([r_pos.ravel(), r_nrm.ravel()])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        theta, rotation, translation = self.unpack(x)
        tips, pads = forward_kinematics(theta[None] + self._steps)  # (14, 3, 3) each
        d_tips = (tips[:N_JOINTS] - tips[N_JOINTS:]) / (2 * _JOINT_STEP)  # (7, 3, 3)
        d_pads = (pads[:N_JOINTS] - pads[N_JOINTS:]) / (2 * _JOINT_STEP)
        jac = np.zeros((18, 13))
        # joints: R dp/dtheta_j, columns per joint
        jac[:9, :7] = (d_tips @ rotation.T).reshape(N_JOINTS, 9).T
        jac[9:, :7] = self.weight * (d_pads @ rotation.T).reshape(N_JOINTS, 9).T
        # rotation: d(R u)/d omega = -[R u]x J_l(omega)
        left = _left_jacobian(x[7:10])
        base_tips = 0.5 * (tips[0] + tips[N_JOINTS])  # F(theta) to O(h^2)
        base_pads = 0.5 * (pads[0] + pads[N_JOINTS])
        jac[:9, 7:10] = (-skew(base_tips @ rotation.T) @ left).reshape(9, 3)
        jac[9:, 7:10] = self.weight * (-skew(base_pads @ rotation.T) @ left).reshape(9, 3)
        # translation
        jac[:9, 10:13] = np.tile(np.eye(3), (3, 1))
        return jac


# ------------------------------------------------------------------ public API
def initial_pose(theta: ArrayLike, positions: ArrayLike) -> tuple[np.ndarray, float]:
    """The hand pose H0 that fits the fingertips F(theta) onto the contacts.

    Parameters
    ----------
    theta : ndarray (7,)
        Hand configuration.
    positions : ndarray (3, 3)
        Contact positions in the object frame (rows finger1, thumb, finger2).

    Returns
    -------
    pose : ndarray (4, 4)
        Palm frame in the object frame (least squares over the three point pairs).
    error : float
        Mean fingertip-to-contact distance after the fit (m): epsilon.
    """
    tips, _ = forward_kinematics(np.asarray(theta, dtype=float)[None])
    positions = np.asarray(positions, dtype=float)
    rotation, translation = fit_rigid(tips, positions[None])
    pose = pose_matrix(rotation, translation)[0]
    return pose, _placed_error(tips[0], pose, positions)


def initial_poses(thetas: ArrayLike, positions: ArrayLike) -> np.ndarray:
    """H0 of each of several configurations (B, 7) for one set of contacts (3, 3): (B, 4, 4)."""
    tips, _ = forward_kinematics(np.asarray(thetas, dtype=float))
    target = np.broadcast_to(np.asarray(positions, dtype=float), tips.shape)
    rotation, translation = fit_rigid(tips, target)
    return pose_matrix(rotation, translation)


def _placed_error(tips: np.ndarray, pose: np.ndarray, positions: np.ndarray) -> float:
    """Mean distance (m) between fingertips (3, 3) in the palm frame placed by ``pose`` and the contacts."""
    placed = tips @ pose[:3, :3].T + pose[:3, 3]
    return float(np.mean(np.linalg.norm(placed - positions, axis=1)))


def normal_misalignment(theta: ArrayLike, pose: np.ndarray, normals: np.ndarray) -> float:
    """Mean angle (rad) between the turned fingertip pad normals and the inward normals -n_i.

    Parameters
    ----------
    theta : ndarray (7,)
    pose : ndarray (4, 4)
    normals : ndarray (3, 3)
        Outward unit contact normals in the object frame.
    """
    _, pads = forward_kinematics(np.asarray(theta, dtype=float)[None])
    turned = pads[0] @ pose[:3, :3].T
    cosines = np.clip(np.sum(turned * -normals, axis=1), -1.0, 1.0)
    return float(np.mean(np.arccos(cosines)))


def post_optimise(positions: ArrayLike, normals: ArrayLike, theta0: ArrayLike, pose0: np.ndarray, *,
                  normal_weight: float = DEFAULT_NORMAL_WEIGHT,
                  max_nfev: int = DEFAULT_MAX_NFEV) -> tuple[np.ndarray, np.ndarray, int]:
    """Bounded least-squares refinement of the joints and the hand pose (one start).

    Parameters
    ----------
    positions : ndarray (3, 3)
        Contact positions in the object frame.
    normals : ndarray (3, 3)
        Outward unit contact normals in the object frame.
    theta0 : ndarray (7,)
        Start configuration, within the joint limits.
    pose0 : ndarray (4, 4)
        Start pose (palm in object frame).
    normal_weight : float
        Weight (m) of the normal residuals against the position residuals.
    max_nfev : int
        Residual evaluations allowed (the Levenberg-Marquardt of
        :mod:`gmctl.planner.lm` spends one per iteration).

    Returns
    -------
    joints : ndarray (7,)
    pose : ndarray (4, 4)
    nfev : int
    """
    settings = LmSettings(max_iterations=max(int(max_nfev) - 1, 0))
    theta, rotation, translation, nfev = solve_batch(
        positions, normals, np.asarray(theta0, float)[None], pose0[None, :3, :3], pose0[None, :3, 3],
        normal_weight=normal_weight, settings=settings)
    return theta[0], pose_matrix(_orthonormalise(rotation[0]), translation[0])[0], nfev


def _check_contacts(positions: ArrayLike, normals: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    positions = np.asarray(positions, dtype=float)
    normals = np.asarray(normals, dtype=float)
    if positions.shape != (3, 3) or normals.shape != (3, 3):
        raise InputError(f"expected 3 contact positions and 3 normals of shape (3, 3), got "
                         f"{positions.shape} and {normals.shape}; give one contact per fingertip")
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(normals))):
        raise InputError("contact positions and normals must be finite numbers")
    lengths = np.linalg.norm(normals, axis=1)
    if np.any(lengths < tolerances.NORMAL_MIN_NORM):
        raise InputError(f"contact normal {int(np.argmin(lengths)) + 1} has zero length; "
                         "give outward unit surface normals")
    return positions, normals / lengths[:, None]


def _check_theta(theta0: ArrayLike) -> np.ndarray:
    theta0 = np.asarray(theta0, dtype=float).reshape(-1)
    if theta0.shape != (N_JOINTS,) or not np.all(np.isfinite(theta0)):
        raise InputError(f"theta0 must be {N_JOINTS} finite joint angles, got shape {theta0.shape}")
    # a heuristic's mean may sit an ulp outside: clip rather than refuse
    return np.clip(theta0, LOWER, UPPER)


def realise_grasp(positions: np.ndarray, normals: np.ndarray, theta0: np.ndarray, obj: GraspObject | None = None,
                  *, scene: HandObjectScene | None = None, checker: SelfCollisionChecker | None = None,
                  rng: np.random.Generator | None = None,
                  settings: RealiseSettings = RealiseSettings()) -> Realisation:
    """Realise a fingertip grasp: H0, epsilon, post-optimisation, validity.

    Never raises for an unreachable grasp: it comes back with ``valid=False`` and a reason.

    Parameters
    ----------
    positions : ndarray (3, 3)
        Contact positions in the object frame (rows finger1, thumb, finger2).
    normals : ndarray (3, 3)
        Outward surface normals at the contacts (normalised here).
    theta0 : ndarray (7,)
        Hand configuration from the heuristic (clipped to the joint limits).
    obj : GraspObject, optional
        The object; None skips the object check (``object_checked=False``).
    scene : HandObjectScene, optional
        Scene to check object contacts in; default the process's cached scene of ``obj``.
    checker : SelfCollisionChecker, optional
        Default: one created (and cached) for this process.
    rng : numpy.random.Generator, optional
        Draws the restart perturbations; default ``default_rng(0)`` (deterministic).
    settings : RealiseSettings
        Tolerance, normal weight, evaluations, restarts, clearance and the failures restarted for.

    Returns
    -------
    Realisation

    Raises
    ------
    InputError
        Malformed contacts or ``theta0`` (wrong shapes, non-finite, zero normals).
    """
    positions, normals = _check_contacts(positions, normals)
    theta0 = _check_theta(theta0)
    rng = np.random.default_rng(0) if rng is None else rng
    tolerance, clearance = settings.tolerance, settings.clearance

    pose0, error_before = initial_pose(theta0, positions)
    if checker is None:
        checker = default_checker()
    object_checked = obj is not None or scene is not None
    if obj is not None and scene is None:
        scene = get_scene(obj)

    def self_colliding(joints: np.ndarray) -> bool:
        return bool(np.asarray(checker.in_collision(joints[None])).reshape(-1)[0])

    def links_touching(joints: np.ndarray, pose: np.ndarray) -> tuple:
        return object_collisions(scene, joints, pose, clearance=clearance) if scene is not None else ()

    def judge(joints: np.ndarray, pose: np.ndarray) -> tuple[bool, tuple]:
        return self_colliding(joints), links_touching(joints, pose)

    def judged_run(joints: np.ndarray, rotation: np.ndarray, translation: np.ndarray, tips: np.ndarray) -> tuple:
        """A post-optimised run as the runs are ranked: ``(rank, joints, pose, error, reason, checked)``.

        Collisions are checked only within the tolerance: a miss ranks last whatever it touches.
        A run in self-collision is not judged against the object (``checked`` None): it ranks
        the same whatever it touches, and only the run returned is judged in full, at the end
        (a hand deep in a fine mesh costs pybullet up to 15 ms).
        """
        pose = pose_matrix(_orthonormalise(rotation), translation)[0]
        error = _placed_error(tips, pose, positions)
        if error > tolerance:
            return (2, error), joints, pose, error, FailureReason.ERROR_ABOVE_TOLERANCE, None
        if self_colliding(joints):
            return (1, error), joints, pose, error, FailureReason.SELF_COLLISION, None
        links = links_touching(joints, pose)
        reason = FailureReason.OBJECT_COLLISION if links else None
        return (0 if reason is None else 1, error), joints, pose, error, reason, (False, links)

    # Run 0 starts at the heuristic's answer; a run 0 whose hand meets the object is repaired
    # (_repaired); the restarts (wider and wider around it) are solved in one call, only when run 0
    # is still not valid. Runs are judged in run order; the first valid run is kept, else the
    # best: collisions rank before misses, ties by the error.
    lm_settings = LmSettings(max_iterations=max(int(settings.max_nfev) - 1, 0))
    best: tuple | None = None
    nfev = 0
    batches = [(theta0[None], pose0[None])]
    n_restarts = max(int(settings.restarts), 0)
    for batch_index in range(2 if n_restarts else 1):
        if batch_index == 1:
            sigma = RESTART_SIGMA * np.arange(1, n_restarts + 1)[:, None]
            starts = np.clip(theta0 + sigma * rng.standard_normal((n_restarts, N_JOINTS)), LOWER, UPPER)
            batches.append((starts, initial_poses(starts, positions)))
        starts, start_poses = batches[batch_index]
        thetas, rotations, translations, used = solve_batch(
            positions, normals, starts, start_poses[:, :3, :3], start_poses[:, :3, 3],
            normal_weight=settings.normal_weight, settings=lm_settings)
        nfev += used * starts.shape[0]
        tips, _ = forward_kinematics(thetas)
        for run in map(judged_run, thetas, rotations, translations, tips):
            if best is None or run[0] < best[0]:
                best = run
            if run[4] is None:
                break
        assert best is not None   # every batch holds at least one start
        if batch_index == 0 and best[4] == FailureReason.OBJECT_COLLISION and scene is not None:
            best, used = _repaired(best, scene, judged_run, positions, normals, settings, lm_settings)
            nfev += used
        if best[4] is None or best[4] not in settings.restart_reasons:
            break

    assert best is not None
    _, joints, pose, error_after, reason, checked = best
    self_collision, touching = judge(joints, pose) if checked is None else checked
    return Realisation(
        joints=joints, pose=pose, error_before_m=float(error_before),
        error_after_m=float(error_after),
        normal_error=normal_misalignment(joints, pose, normals), valid=reason is None,
        reason=reason, self_collision=self_collision, object_collision=touching,
        object_checked=object_checked, theta0=theta0, pose0=pose0, nfev=int(nfev))


def _repaired(run: tuple, scene: HandObjectScene, judged_run: Callable, positions: np.ndarray, normals: np.ndarray,
              settings: RealiseSettings, lm_settings: LmSettings) -> tuple[tuple, int]:
    """A run whose hand met the object, repaired with clearance constraints (up to ``settings.repairs`` rounds).

    Each round adds the constraints of where the hand is now (:func:`clearance_constraints`) to
    those of the rounds before and post-optimises from where the last round ended. A run is the
    tuple ``(rank, joints, pose, error, reason, checked)`` of ``realise_grasp``'s ``judged_run``;
    the best of the original and the rounds is returned, with the evaluations spent.
    """
    best = run
    _, joints, pose, _, _, checked = run
    constraints: Clearances | None = None
    nfev = 0
    for _ in range(max(int(settings.repairs), 0)):
        found = clearance_constraints(scene, joints, pose, checked[1], clearance=settings.clearance)
        if found is None:
            break   # a link wholly inside the object: no way out is known
        constraints = found if constraints is None else constraints.merged(found)
        thetas, rotations, translations, used = solve_batch(
            positions, normals, joints[None], pose[None, :3, :3], pose[None, :3, 3],
            normal_weight=settings.normal_weight, settings=lm_settings, clearances=constraints)
        nfev += used
        tips, _ = forward_kinematics(thetas)
        repaired = judged_run(thetas[0], rotations[0], translations[0], tips[0])
        if repaired[4] == FailureReason.ERROR_ABOVE_TOLERANCE:
            break   # clear of the object only off the contacts
        if repaired[0] < best[0]:
            best = repaired
        if repaired[4] != FailureReason.OBJECT_COLLISION:
            break
        _, joints, pose, _, _, checked = repaired
    return best, nfev


def clearance_constraints(scene: HandObjectScene, joints: np.ndarray, pose: np.ndarray, touching: tuple, *,
                          clearance: float = 0.0, margin: float = REPAIR_MARGIN) -> Clearances | None:
    """Clearance constraints that would move the hand off the object, from pybullet's closest points.

    Every non-fingertip link within ``clearance + margin`` of the object, and every fingertip link
    in ``touching`` (too deep in it), gets one plane per closest point: the object's tangent plane
    there, which the link must keep ``clearance + margin`` from (a fingertip link: may enter by at
    most ``FINGERTIP_PENETRATION_TOL - margin``). A finger link's point is the point of its capsule
    axis nearest to the contact (offset: the capsule radius); a palm or base point is fixed in
    the palm frame.

    Parameters
    ----------
    scene : HandObjectScene
    joints : ndarray (7,)
    pose : ndarray (4, 4)
        Palm frame in the object frame.
    touching : tuple of str
        The links that broke the contact rule (:func:`object_collisions`).
    clearance, margin : float
        As in :class:`RealiseSettings` and :data:`REPAIR_MARGIN` (m).

    Returns
    -------
    Clearances or None
        None when a link of ``touching`` has no closest point (it lies wholly inside the object).
    """
    scene.set_hand(joints, pose)
    fingertip_links = set(scene.fingertip_links)
    names = tuple(name for name in scene.link_names if name not in fingertip_links or name in touching)
    points = scene.closest_point_arrays(max(clearance, 0.0) + margin, names)
    if not {scene.link_index[name] for name in touching} <= set(points.links.tolist()):
        return None
    # per pybullet link index (+1: the base is -1): its finger link in LINK_NAMES (-1: fixed in
    # the palm frame) and whether it carries a fingertip; a deep hand has hundreds of points
    size = max(scene.link_index.values()) + 2
    finger_link, is_tip = np.full(size, -1, dtype=np.int64), np.zeros(size, dtype=bool)
    for name, index in scene.link_index.items():
        finger_link[index + 1] = LINK_NAMES.index(name) if name in LINK_NAMES else -1
        is_tip[index + 1] = name in fingertip_links
    links, tips = finger_link[points.links + 1], is_tip[points.links + 1]
    required = np.where(tips, margin - tolerances.FINGERTIP_PENETRATION_TOL, max(clearance, 0.0) + margin)
    rotation, translation = pose[:3, :3], pose[:3, 3]
    axes = link_segments(joints) @ rotation.T + translation          # (6, 2, 3), object frame
    on_finger = links >= 0
    start, along = axes[links, 0], axes[links, 1] - axes[links, 0]  # palm rows (-1): masked below
    fractions = np.where(on_finger, np.clip(_row_dot(points.on_hand - start, along) / _row_dot(along, along),
                                            0.0, 1.0), 0.0)
    relative = points.on_hand - translation
    palm_points = np.where(on_finger[:, None], 0.0, relative[:, :1] * rotation[0] + relative[:, 1:2] * rotation[1]
                           + relative[:, 2:] * rotation[2])   # rotation.T @ relative, row by row
    offsets = np.where(on_finger, LINK_RADIUS + required, required)
    return Clearances(links, fractions, palm_points, points.on_object, points.normals, offsets)


def _row_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products (M,) of two (M, 3) arrays."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def object_collisions(scene: HandObjectScene, joints: np.ndarray, pose: np.ndarray, *,
                      clearance: float = 0.0) -> tuple:
    """Names of the links that touch the object against the rule of this module.

    Parameters
    ----------
    scene : HandObjectScene
    joints : ndarray (7,)
    pose : ndarray (4, 4)
        Palm frame in the object frame.
    clearance : float
        Non-fingertip links closer than this (m) count as touching.

    Returns
    -------
    tuple of str
        Offending link names, sorted (empty when the hand is clear).
    """
    scene.set_hand(joints, pose)
    query = max(clearance, 0.0) + 1e-9
    distances = scene.link_contacts(distance=query)
    fingertip_links = set(scene.fingertip_links)
    bad = []
    for name, distance in distances.items():
        if name in fingertip_links:
            if distance < -tolerances.FINGERTIP_PENETRATION_TOL:
                bad.append(name)
        elif distance <= clearance:
            bad.append(name)
    return tuple(sorted(bad))

