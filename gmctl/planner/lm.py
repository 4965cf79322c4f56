"""Batched Levenberg-Marquardt post-optimisation of grasps: joints and hand pose, in numpy.

The problem is that of :func:`gmctl.planner.realise.post_optimise`: 13 parameters per grasp (the 7
joints, a rotation and a translation of the palm in the object frame) and 18 residuals (the 9
fingertip position components ``R p_i(theta) + t - c_i`` and the 9 weighted pad-normal components
``w (R n_i(theta) + n_c_i)``). Solving B such problems together (several starts of one grasp)
costs about what one costs: each iteration is one forward-kinematics call of the B x 15
configurations (the state and its central joint differences), a (B, 18, 13) Jacobian and a batched
13 x 13 solve, with no per-iteration Python work per start.

Rotation: each iteration turns R by a left increment, R <- exp([delta]x) R, so the Jacobian of the
rotation is ``-[R u]x`` at delta = 0 and the parameterisation never nears a singularity.

Joint limits: a step is projected onto the box (clipped), and a joint that sits on a bound while
the gradient pushes it outwards is held for that step (removed from the normal equations), so
the remaining joints still move the full step (projected Levenberg-Marquardt with an active set).

Damping: Marquardt's scaling (lambda diag(J^T J)); lambda shrinks by ``decrease`` after a step
that lowered the cost and grows by ``increase`` after one that did not (which is not taken).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from gmctl.hand.kinematics import forward_kinematics
from gmctl.hand.model import LOWER, N_JOINTS, UPPER
from gmctl.rotations import rotations_from_vectors


@dataclass(frozen=True)
class LmSettings:
    """Settings of the batched Levenberg-Marquardt.

    Attributes
    ----------
    max_iterations : int
        Iterations (each one forward-kinematics call for the batch).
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


#: d(R p_i + t - c_i)/dt for the 3 fingertips: three 3 x 3 identities stacked (9, 3).
_TRANSLATION_JACOBIAN = np.tile(np.eye(3), (3, 1))


def _minus_skew_into(out: np.ndarray, vectors: np.ndarray, weight: float) -> None:
    """``out[...] = -weight * skew(vectors)`` for vectors (B, 3, 3) into a view ``out`` (B, 3, 3, 3).

    Entry by entry as :func:`gmctl.rotations.skew` builds it, the signs flipped, so the numbers are
    exactly those of ``-weight * skew(vectors)`` (a change of sign is exact).
    """
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    if weight == 1.0:
        wx, wy, wz = x, y, z
    else:
        wx, wy, wz = weight * x, weight * y, weight * z
    out[..., 0, 0] = out[..., 1, 1] = out[..., 2, 2] = -0.0   # as -(0.0) is
    out[..., 0, 1], out[..., 0, 2] = wz, -wy
    out[..., 1, 0], out[..., 1, 2] = -wz, wx
    out[..., 2, 0], out[..., 2, 1] = wy, -wx


class _Problem:
    """Residuals and Jacobians of B starts of one grasp."""

    def __init__(self, contacts: np.ndarray, contact_normals: np.ndarray, normal_weight: float,
                 joint_step: float) -> None:
        self.contacts = contacts
        self.contact_normals = contact_normals
        self.weight = float(normal_weight)
        self.step = float(joint_step)
        steps = self.step * np.eye(N_JOINTS)
        self.offsets = np.concatenate([np.zeros((1, N_JOINTS)), steps, -steps])  # (15, 7)

    def evaluate(self, theta: np.ndarray, rotation: np.ndarray,
                 translation: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Residuals (B, 18), cost (B,) and Jacobian (B, 18, 13) at the given states."""
        b = theta.shape[0]
        tips, pads = forward_kinematics((theta[:, None, :] + self.offsets).reshape(-1, N_JOINTS))
        tips = tips.reshape(b, 15, 3, 3) @ rotation.swapaxes(1, 2)[:, None]   # object frame
        pads = pads.reshape(b, 15, 3, 3) @ rotation.swapaxes(1, 2)[:, None]
        base_tips, base_pads = tips[:, 0], pads[:, 0]
        residual = np.concatenate([
            (base_tips + translation[:, None, :] - self.contacts).reshape(b, 9),
            self.weight * (base_pads + self.contact_normals).reshape(b, 9)], axis=1)
        jac = np.empty((b, 18, 13))
        scale = 0.5 / self.step
        d_tips = (tips[:, 1:8] - tips[:, 8:15]) * scale          # (B, 7, 3, 3)
        d_pads = (pads[:, 1:8] - pads[:, 8:15]) * (scale * self.weight)
        jac[:, :9, :7] = d_tips.reshape(b, 7, 9).swapaxes(1, 2)
        jac[:, 9:, :7] = d_pads.reshape(b, 7, 9).swapaxes(1, 2)
        # d(R u)/d delta = -[R u]x for R <- exp([delta]x) R at delta = 0, written into jac
        # (sign changes are exact: the same numbers as -skew(u) and -w skew(u), without temporaries)
        _minus_skew_into(jac[:, :9, 7:10].reshape(b, 3, 3, 3), base_tips, 1.0)
        _minus_skew_into(jac[:, 9:, 7:10].reshape(b, 3, 3, 3), base_pads, self.weight)
        jac[:, :9, 10:13] = _TRANSLATION_JACOBIAN
        jac[:, 9:, 10:13] = 0.0
        cost = 0.5 * (residual * residual).sum(axis=1)
        return residual, cost, jac


def solve_batch(contacts: ArrayLike, contact_normals: ArrayLike, theta0: ArrayLike, rotation0: ArrayLike,
                translation0: ArrayLike, *, normal_weight: float,
                settings: LmSettings = LmSettings()) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Post-optimise B starts of one grasp at once.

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

    Returns
    -------
    theta : ndarray (B, 7)
        Joints, within the limits.
    rotation : ndarray (B, 3, 3)
    translation : ndarray (B, 3)
    evaluations : int
        Residual evaluations per start (iterations + 1).
    """
    theta = np.clip(np.array(theta0, dtype=float), LOWER, UPPER)
    rotation = np.array(rotation0, dtype=float)
    translation = np.array(translation0, dtype=float)
    problem = _Problem(np.asarray(contacts, float), np.asarray(contact_normals, float), normal_weight,
                       settings.joint_step)
    b = theta.shape[0]
    residual, cost, jac = problem.evaluate(theta, rotation, translation)
    damping = np.full(b, settings.initial_damping)
    active = np.ones(b, dtype=bool)
    evaluations = 1
    eye = np.eye(13)
    for _ in range(int(settings.max_iterations)):
        if not active.any():
            break
        gradient = (jac.swapaxes(1, 2) @ residual[:, :, None])[:, :, 0]  # (B, 13)
        normal = jac.swapaxes(1, 2) @ jac                                # (B, 13, 13)
        # hold joints on a bound that the descent direction would push further out
        held = np.zeros((b, 13), dtype=bool)
        held[:, :7] = (((theta <= LOWER) & (gradient[:, :7] > 0))
                       | ((theta >= UPPER) & (gradient[:, :7] < 0)))
        free = ~held
        diagonal = np.diagonal(normal, axis1=1, axis2=2)
        system = normal * (free[:, :, None] & free[:, None, :])
        system = system + eye * (damping[:, None] * np.maximum(diagonal, 1e-12)
                                 + np.where(free, 0.0, 1.0))[:, :, None]
        step = -np.linalg.solve(system, np.where(free, gradient, 0.0)[..., None])[..., 0]
        trial_theta = np.clip(theta + step[:, :7], LOWER, UPPER)
        trial_rotation = rotations_from_vectors(step[:, 7:10]) @ rotation
        trial_translation = translation + step[:, 10:13]
        trial_residual, trial_cost, trial_jac = problem.evaluate(trial_theta, trial_rotation,
                                                                 trial_translation)
        evaluations += 1
        better = active & (trial_cost < cost)
        gain = np.where(better, cost - trial_cost, 0.0)
        theta[better] = trial_theta[better]
        rotation[better] = trial_rotation[better]
        translation[better] = trial_translation[better]
        residual[better] = trial_residual[better]
        jac[better] = trial_jac[better]
        converged = better & ((gain <= settings.cost_rtol * cost) | (trial_cost <= settings.cost_atol))
        cost = np.where(better, trial_cost, cost)
        damping = np.where(better, damping * settings.decrease, damping * settings.increase)
        active &= ~converged & (damping <= settings.max_damping)
    return theta, rotation, translation, evaluations
