"""Levenberg-Marquardt post-optimisation of grasps: joints and hand pose (compiled, :mod:`.lm_kernel`).

The problem is that of :func:`gmctl.planner.realise.post_optimise`: 13 parameters per grasp (the 7
joints, a rotation and a translation of the palm in the object frame) and 18 residuals (the 9
fingertip position components ``R p_i(theta) + t - c_i`` and the 9 weighted pad-normal components
``w (R n_i(theta) + n_c_i)``). The Jacobian is analytic in the pose and central differences of the
forward kinematics in the joints. :func:`solve_batch` solves B starts of one grasp (the perturbed
restarts), each on its own; the loop is numba's (:mod:`gmctl.planner.lm_kernel`): the numpy
version, batched over the starts, spent 1-12 ms a run on the overhead of its 40 array calls an
iteration, where the kernel takes 0.1-0.5 ms.

Rotation: each iteration turns R by a left increment, R <- exp([delta]x) R, so the Jacobian of the
rotation is ``-[R u]x`` at delta = 0 and the parameterisation never nears a singularity.

Joint limits: a step is projected onto the box (clipped), and a joint that sits on a bound while
the gradient pushes it outwards is held for that step (removed from the normal equations), so
the remaining joints still move the full step (projected Levenberg-Marquardt with an active set).

Clearance (optional, :class:`Clearances`): hinge residuals ``w min(0, n . (x - p) - offset)`` that
hold points of the hand (on a finger link's capsule axis, or fixed in the palm) on the outer side
of planes touching the object (point p, outward normal n), as pybullet's closest points gave them
after a run whose hand met the object (:mod:`gmctl.planner.realise` repairs such runs). They are
zero, and add nothing to the Jacobian, while the point keeps its distance.

Damping: Marquardt's scaling (lambda diag(J^T J)); lambda shrinks by ``decrease`` after a step
that lowered the cost and grows by ``increase`` after one that did not (which is not taken).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from gmctl.hand.model import N_JOINTS
from gmctl.planner import lm_kernel


@dataclass(frozen=True)
class LmSettings:
    """Settings of the Levenberg-Marquardt.

    Attributes
    ----------
    max_iterations : int
        Iterations per start (each one residual and Jacobian evaluation).
    initial_damping : float
        Starting lambda (relative to diag(J^T J)).
    decrease, increase : float
        lambda factors after a taken and after a refused step.
    max_damping : float
        A start whose lambda grows past this has converged (no step lowers its cost).
    cost_rtol : float
        A start has converged when a taken step lowered its cost by less than this fraction.
        1e-6 rather than 1e-10: on 600 planned grasps (rivella and box, forest, kd-tree, R*) the
        last steps moved the mean fingertip error by under 0.1 um and cost 10% of the realisation
        time; the grasps, attempts and Q of the forest and kd-tree plans stayed the same.
    cost_atol : float
        ... or when its cost (half the squared residual norm, m^2) is below this.
    joint_step : float
        Central-difference step (rad) of the joint Jacobian.
    """

    max_iterations: int = 40
    initial_damping: float = 1e-3
    decrease: float = 0.3
    increase: float = 4.0
    max_damping: float = 1e8
    cost_rtol: float = 1e-6
    cost_atol: float = 1e-16
    joint_step: float = 1e-6


@dataclass(frozen=True)
class Clearances:
    """Linearised clearance constraints between the hand and the object (M planes).

    Constraint k holds a point of the hand at ``n_k . (x_k - p_k) >= offset_k``, x_k in the
    object frame; the residual is ``weight * min(0, n_k . (x_k - p_k) - offset_k)``.

    Attributes
    ----------
    links : ndarray (M,) int
        Index of the point's finger link in ``gmctl.hand.kinematics.LINK_NAMES``, or -1 for
        a point fixed in the palm frame (the palm, the finger bases).
    fractions : ndarray (M,)
        Where a link's point lies on its capsule axis (0 start, 1 end); unused for -1.
    palm_points : ndarray (M, 3)
        The palm-frame points of the rows with link -1 (unused for the others).
    object_points : ndarray (M, 3)
        A point of each plane (on the object surface), object frame.
    normals : ndarray (M, 3)
        Unit normal of each plane, pointing away from the object.
    offsets : ndarray (M,)
        Required distance (m) of the point from its plane: a capsule's radius plus the
        clearance wanted.
    weight : float
        Weight of the residuals (1: a millimetre too close costs as much as a fingertip a
        millimetre off its contact).
    """

    links: np.ndarray
    fractions: np.ndarray
    palm_points: np.ndarray
    object_points: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    weight: float = 1.0

    def __len__(self) -> int:
        return int(len(self.links))

    def merged(self, other: "Clearances") -> "Clearances":
        """These constraints and ``other``'s (this weight)."""
        def both(name: str) -> np.ndarray:
            return np.concatenate([getattr(self, name), getattr(other, name)])

        return Clearances(both("links"), both("fractions"), both("palm_points"), both("object_points"),
                          both("normals"), both("offsets"), weight=self.weight)


_NO_CLEARANCES = Clearances(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)),
                            np.zeros((0, 3)), np.zeros(0))


def _kernel_clearances(clearances: Clearances | None) -> tuple:
    """The clearance columns as the kernel takes them (contiguous, int64 / float64)."""
    c = _NO_CLEARANCES if clearances is None else clearances
    return (np.ascontiguousarray(c.links, dtype=np.int64), np.ascontiguousarray(c.fractions, dtype=float),
            np.ascontiguousarray(c.palm_points, dtype=float).reshape(-1, 3),
            np.ascontiguousarray(c.object_points, dtype=float).reshape(-1, 3),
            np.ascontiguousarray(c.normals, dtype=float).reshape(-1, 3),
            np.ascontiguousarray(c.offsets, dtype=float), float(c.weight))


def residuals(contacts: ArrayLike, contact_normals: ArrayLike, theta: ArrayLike, rotation: ArrayLike,
              translation: ArrayLike, *, normal_weight: float, joint_step: float = LmSettings.joint_step,
              clearances: Clearances | None = None) -> tuple[np.ndarray, float, np.ndarray]:
    """Residuals (18 + M,), cost and Jacobian (18 + M, 13) of one state, as the optimiser sees them.

    Parameters are those of :func:`solve_batch` for one start: theta (7,), rotation (3, 3),
    translation (3,).
    """
    m = 0 if clearances is None else len(clearances)
    residual, jac = np.empty(18 + m), np.empty((18 + m, 13))
    cost = lm_kernel.evaluate(np.array(theta, dtype=float), np.ascontiguousarray(rotation, dtype=float),
                              np.array(translation, dtype=float), np.ascontiguousarray(contacts, dtype=float),
                              np.ascontiguousarray(contact_normals, dtype=float), float(normal_weight),
                              float(joint_step), *_kernel_clearances(clearances), residual, jac)
    return residual, float(cost), jac


def solve_batch(contacts: ArrayLike, contact_normals: ArrayLike, theta0: ArrayLike, rotation0: ArrayLike,
                translation0: ArrayLike, *, normal_weight: float, settings: LmSettings = LmSettings(),
                clearances: Clearances | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Post-optimise B starts of one grasp, each on its own (the restarts come in one call).

    Parameters
    ----------
    contacts : ndarray (3, 3)
        Contact positions in the object frame.
    contact_normals : ndarray (3, 3)
        Outward unit contact normals in the object frame.
    theta0 : ndarray (B, 7)
        Start joints, within the limits.
    rotation0 : ndarray (B, 3, 3)
        Start palm rotations (object frame).
    translation0 : ndarray (B, 3)
        Start palm positions (object frame).
    normal_weight : float
        Weight (m) of the normal residuals.
    settings : LmSettings
    clearances : Clearances, optional
        Clearance constraints between hand and object (none: fingertips and normals only).

    Returns
    -------
    theta : ndarray (B, 7)
        Joints, within the limits.
    rotation : ndarray (B, 3, 3)
    translation : ndarray (B, 3)
    evaluations : int
        Residual evaluations per start (iterations + 1).
    """
    # the kernel clips the starts to the joint limits and copies all three
    theta = np.ascontiguousarray(theta0, dtype=float).reshape(-1, N_JOINTS)
    rotation = np.ascontiguousarray(rotation0, dtype=float).reshape(-1, 3, 3)
    translation = np.ascontiguousarray(translation0, dtype=float).reshape(-1, 3)
    theta, rotation, translation, evaluations = lm_kernel.solve(
        np.ascontiguousarray(contacts, dtype=float), np.ascontiguousarray(contact_normals, dtype=float),
        theta, rotation, translation, float(normal_weight), float(settings.joint_step),
        int(settings.max_iterations), float(settings.initial_damping), float(settings.decrease),
        float(settings.increase), float(settings.max_damping), float(settings.cost_rtol),
        float(settings.cost_atol), *_kernel_clearances(clearances))
    return theta, rotation, translation, int(evaluations)
