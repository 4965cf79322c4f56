"""The Levenberg-Marquardt of :mod:`gmctl.planner.lm`, compiled with numba: one start at a time.

The same residuals, Jacobian, damping, active set and stopping rules as the module docstring of
:mod:`gmctl.planner.lm` states, as loops over the 3 fingertips, 13 parameters and M clearance
constraints of one start, with no temporaries. Forward kinematics is the planar chain of
:func:`gmctl.hand.kinematics.forward_kinematics` written out for one configuration (a finger
moves in its base plane after the knuckle's yaw), with that module's numbers.

Compiled, one post-optimisation run takes 0.1-0.5 ms where the numpy loop (about 40 array calls
per iteration for a single start) took 1-12 ms; on 300 random problems the two agreed to 7e-8
rad and m, with the same number of evaluations. Compiling the module takes about 10 s (numba
keeps it, ``make install`` does it once).
"""

from __future__ import annotations

import math

import numpy as np

from gmctl.compiled import compiled
from gmctl.hand.kinematics import (
    BASE_ORIGINS,
    BASE_YAW,
    DISTAL_LENGTH,
    DISTAL_OFFSET,
    FINGER_JOINTS,
    FINGERTIP_POINT,
    KNUCKLE_SIGN,
    PROXIMAL_OFFSET,
)
from gmctl.hand.model import LOWER, UPPER
from gmctl.tolerances import SMALL_ROTATION_ANGLE

# module constants as plain values and arrays: numba freezes them into the machine code
_ORIGINS = np.ascontiguousarray(BASE_ORIGINS, dtype=np.float64)
_YAW = np.ascontiguousarray(BASE_YAW, dtype=np.float64)
_KNUCKLE = np.ascontiguousarray(KNUCKLE_SIGN, dtype=np.float64)
_PROXIMAL_COLUMN = np.ascontiguousarray(FINGER_JOINTS[:, 1], dtype=np.int64)
_DISTAL_COLUMN = np.ascontiguousarray(FINGER_JOINTS[:, 2], dtype=np.int64)
_LOWER = np.ascontiguousarray(LOWER, dtype=np.float64)
_UPPER = np.ascontiguousarray(UPPER, dtype=np.float64)
_TIP_X = float(FINGERTIP_POINT[0])
_TIP_Z = float(FINGERTIP_POINT[2])
_PROXIMAL = float(PROXIMAL_OFFSET)
_DISTAL = float(DISTAL_OFFSET)
_DISTAL_LENGTH = float(DISTAL_LENGTH)
_SMALL_ANGLE = float(SMALL_ROTATION_ANGLE)


@compiled
def _fingertips(q: np.ndarray, tips: np.ndarray, pads: np.ndarray) -> None:
    """Fingertip points and pad normals (3, 3) of one configuration q (7,) in the palm frame."""
    for f in range(3):
        yaw = _YAW[f] + _KNUCKLE[f] * q[0]
        a1 = q[_PROXIMAL_COLUMN[f]]
        a2 = a1 + q[_DISTAL_COLUMN[f]]
        cy, sy = math.cos(yaw), math.sin(yaw)
        c1, s1 = math.cos(a1), math.sin(a1)
        c2, s2 = math.cos(a2), math.sin(a2)
        x = _DISTAL * s1 + _TIP_X * c2 + _TIP_Z * s2
        z = _PROXIMAL + _DISTAL * c1 - _TIP_X * s2 + _TIP_Z * c2
        tips[f, 0] = _ORIGINS[f, 0] + cy * x
        tips[f, 1] = _ORIGINS[f, 1] + sy * x
        tips[f, 2] = _ORIGINS[f, 2] + z
        pads[f, 0] = cy * c2
        pads[f, 1] = sy * c2
        pads[f, 2] = -s2


@compiled
def _hand_point(q: np.ndarray, link: int, fraction: float, palm_point: np.ndarray, out: np.ndarray) -> None:
    """A constrained point (3,) in the palm frame: on finger link ``link``'s capsule axis, or fixed (-1)."""
    if link < 0:
        out[0], out[1], out[2] = palm_point[0], palm_point[1], palm_point[2]
        return
    f = link // 2
    yaw = _YAW[f] + _KNUCKLE[f] * q[0]
    a1 = q[_PROXIMAL_COLUMN[f]]
    a2 = a1 + q[_DISTAL_COLUMN[f]]
    s1, c1 = math.sin(a1), math.cos(a1)
    knuckle_x, knuckle_z = _DISTAL * s1, _PROXIMAL + _DISTAL * c1   # the distal joint
    if link % 2 == 0:    # proximal: from the proximal joint to the distal joint
        x, z = fraction * knuckle_x, _PROXIMAL + fraction * (knuckle_z - _PROXIMAL)
    else:                # distal: from the distal joint to the fingertip's centre
        x = knuckle_x + fraction * _DISTAL_LENGTH * math.sin(a2)
        z = knuckle_z + fraction * _DISTAL_LENGTH * math.cos(a2)
    out[0] = _ORIGINS[f, 0] + math.cos(yaw) * x
    out[1] = _ORIGINS[f, 1] + math.sin(yaw) * x
    out[2] = _ORIGINS[f, 2] + z


@compiled
def _rotate(rotation: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    for r in range(3):
        out[r] = rotation[r, 0] * u[0] + rotation[r, 1] * u[1] + rotation[r, 2] * u[2]


@compiled
def evaluate(theta: np.ndarray, rotation: np.ndarray, translation: np.ndarray, contacts: np.ndarray,
             contact_normals: np.ndarray, weight: float, step: float, links: np.ndarray, fractions: np.ndarray,
             palm_points: np.ndarray, object_points: np.ndarray, plane_normals: np.ndarray, offsets: np.ndarray,
             clearance_weight: float, residual: np.ndarray, jac: np.ndarray) -> float:
    """Residuals (18 + M,) and Jacobian (18 + M, 13) of one state into ``residual`` and ``jac``; the cost.

    theta (7,), rotation (3, 3), translation (3,); the problem as :func:`gmctl.planner.lm.solve_batch`
    takes it, the M clearance constraints as the columns of :class:`gmctl.planner.lm.Clearances`.
    """
    m, n_joints, n_params = links.shape[0], theta.shape[0], jac.shape[1]   # shapes, not literals (see _step)
    tips, pads = np.empty((3, 3)), np.empty((3, 3))
    plus_tips, plus_pads = np.empty((3, 3)), np.empty((3, 3))
    minus_tips, minus_pads = np.empty((3, 3)), np.empty((3, 3))
    a, b, point, plus, minus = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for row in range(18 + m):
        for col in range(n_params):
            jac[row, col] = 0.0
    _fingertips(theta, tips, pads)
    for i in range(3):
        _rotate(rotation, tips[i], a)
        _rotate(rotation, pads[i], b)
        for r in range(3):
            residual[3 * i + r] = a[r] + translation[r] - contacts[i, r]
            residual[9 + 3 * i + r] = weight * (b[r] + contact_normals[i, r])
            jac[3 * i + r, 10 + r] = 1.0
        # d(R u)/d delta = -[R u]x for R <- exp([delta]x) R at delta = 0
        for base, v, w in ((3 * i, a, 1.0), (9 + 3 * i, b, weight)):
            jac[base, 8], jac[base, 9] = w * v[2], -w * v[1]
            jac[base + 1, 7], jac[base + 1, 9] = -w * v[2], w * v[0]
            jac[base + 2, 7], jac[base + 2, 8] = w * v[1], -w * v[0]
    scale = 0.5 / step
    q = theta.copy()
    for j in range(n_joints):
        q[j] = theta[j] + step
        _fingertips(q, plus_tips, plus_pads)
        q[j] = theta[j] - step
        _fingertips(q, minus_tips, minus_pads)
        q[j] = theta[j]
        for i in range(3):
            for r in range(3):
                d_tip = d_pad = 0.0
                for k in range(3):
                    d_tip += rotation[r, k] * (plus_tips[i, k] - minus_tips[i, k])
                    d_pad += rotation[r, k] * (plus_pads[i, k] - minus_pads[i, k])
                jac[3 * i + r, j] = d_tip * scale
                jac[9 + 3 * i + r, j] = weight * d_pad * scale
    for k in range(m):
        _hand_point(theta, links[k], fractions[k], palm_points[k], point)
        _rotate(rotation, point, a)
        gap = -offsets[k]
        for r in range(3):
            gap += plane_normals[k, r] * (a[r] + translation[r] - object_points[k, r])
        row = 18 + k
        if gap >= 0.0:
            residual[row] = 0.0   # clear of its plane: no residual, no gradient
            continue
        residual[row] = clearance_weight * gap
        n = plane_normals[k]
        # n . d(R u)/d delta = n . (-[R u]x delta) = (R u x n) . delta
        jac[row, 7] = clearance_weight * (a[1] * n[2] - a[2] * n[1])
        jac[row, 8] = clearance_weight * (a[2] * n[0] - a[0] * n[2])
        jac[row, 9] = clearance_weight * (a[0] * n[1] - a[1] * n[0])
        for r in range(3):
            jac[row, 10 + r] = clearance_weight * n[r]
        if links[k] >= 0:
            for j in range(n_joints):
                q[j] = theta[j] + step
                _hand_point(q, links[k], fractions[k], palm_points[k], plus)
                q[j] = theta[j] - step
                _hand_point(q, links[k], fractions[k], palm_points[k], minus)
                q[j] = theta[j]
                _rotate(rotation, plus, a)
                _rotate(rotation, minus, b)
                jac[row, j] = clearance_weight * scale * (n[0] * (a[0] - b[0]) + n[1] * (a[1] - b[1])
                                                          + n[2] * (a[2] - b[2]))
    cost = 0.0
    for row in range(18 + m):
        cost += residual[row] * residual[row]
    return 0.5 * cost


@compiled
def _turned(step: np.ndarray, rotation: np.ndarray, out: np.ndarray) -> None:
    """``out = exp([step]x) rotation`` (Rodrigues, the series below the small angle)."""
    angle = math.sqrt(step[0] * step[0] + step[1] * step[1] + step[2] * step[2])
    if angle < _SMALL_ANGLE:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(angle) / angle, (1.0 - math.cos(angle)) / (angle * angle)
    k = np.zeros((3, 3))
    k[0, 1], k[0, 2], k[1, 0] = -step[2], step[1], step[2]
    k[1, 2], k[2, 0], k[2, 1] = -step[0], -step[1], step[0]
    turn = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            square = k[r, 0] * k[0, c] + k[r, 1] * k[1, c] + k[r, 2] * k[2, c]
            turn[r, c] = (1.0 if r == c else 0.0) + a * k[r, c] + b * square
    for r in range(3):
        for c in range(3):
            out[r, c] = turn[r, 0] * rotation[0, c] + turn[r, 1] * rotation[1, c] + turn[r, 2] * rotation[2, c]


@compiled
def _solve_in_place(system: np.ndarray, right: np.ndarray) -> None:
    """``right <- system^-1 right`` by Gaussian elimination with partial pivoting (LAPACK's getrf and
    getrs do the same); ``system`` (n, n) is overwritten. A 13 x 13 system, written out: numba's
    ``np.linalg.solve`` would take most of the kernel's compile time."""
    n = right.shape[0]
    for k in range(n):
        pivot = k
        for r in range(k + 1, n):
            if abs(system[r, k]) > abs(system[pivot, k]):
                pivot = r
        if pivot != k:
            for c in range(n):
                system[k, c], system[pivot, c] = system[pivot, c], system[k, c]
            right[k], right[pivot] = right[pivot], right[k]
        for r in range(k + 1, n):
            factor = system[r, k] / system[k, k]
            for c in range(k + 1, n):
                system[r, c] -= factor * system[k, c]
            right[r] -= factor * right[k]
    for k in range(n - 1, -1, -1):
        total = right[k]
        for c in range(k + 1, n):
            total -= system[k, c] * right[c]
        right[k] = total / system[k, k]


@compiled
def _step(jac: np.ndarray, residual: np.ndarray, theta: np.ndarray, damping: float, normal: np.ndarray,
          system: np.ndarray, gradient: np.ndarray, free: np.ndarray, delta: np.ndarray) -> None:
    """The damped Gauss-Newton step (13,) into ``delta``, joints on a bound held (the module docstring)."""
    # loop bounds from the shapes, not literals: LLVM unrolled the constant 13 x 13 loops in full,
    # and the module took 17 s to compile instead of 10
    rows, n = jac.shape
    for r in range(n):
        for c in range(r, n):
            total = 0.0
            for k in range(rows):
                total += jac[k, r] * jac[k, c]
            normal[r, c] = normal[c, r] = total
    for c in range(n):
        g = 0.0
        for r in range(rows):
            g += jac[r, c] * residual[r]
        gradient[c] = g
        # hold joints on a bound that the descent direction would push further out
        free[c] = not (c < 7 and ((theta[c] <= _LOWER[c] and g > 0.0) or (theta[c] >= _UPPER[c] and g < 0.0)))
    for r in range(n):
        for c in range(n):
            system[r, c] = normal[r, c] if free[r] and free[c] else 0.0
        system[r, r] += damping * max(normal[r, r], 1e-12) + (0.0 if free[r] else 1.0)
    for c in range(n):
        delta[c] = -gradient[c] if free[c] else 0.0
    _solve_in_place(system, delta)


@compiled
def solve(contacts: np.ndarray, contact_normals: np.ndarray, theta0: np.ndarray, rotation0: np.ndarray,
          translation0: np.ndarray, weight: float, step: float, max_iterations: int, initial_damping: float,
          decrease: float, increase: float, max_damping: float, cost_rtol: float, cost_atol: float,
          links: np.ndarray, fractions: np.ndarray, palm_points: np.ndarray, object_points: np.ndarray,
          plane_normals: np.ndarray, offsets: np.ndarray,
          clearance_weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Post-optimise each of B starts (theta0 (B, 7), rotation0 (B, 3, 3), translation0 (B, 3)).

    Returns the joints, rotations and translations, and the residual evaluations per start of a
    batch (1 + the most iterations any start ran), as :func:`gmctl.planner.lm.solve_batch`.
    """
    n_starts, rows = theta0.shape[0], 18 + links.shape[0]
    thetas, rotations, translations = theta0.copy(), rotation0.copy(), translation0.copy()
    residual, jac = np.empty(rows), np.empty((rows, 13))
    trial_residual, trial_jac = np.empty(rows), np.empty((rows, 13))
    trial_theta, trial_rotation, trial_translation = np.empty(7), np.empty((3, 3)), np.empty(3)
    gradient, delta, free = np.empty(13), np.empty(13), np.empty(13, dtype=np.bool_)
    normal, system = np.empty((13, 13)), np.empty((13, 13))
    most = 0
    for s in range(n_starts):
        theta, rotation, translation = thetas[s], rotations[s], translations[s]
        for j in range(7):
            trial_theta[j] = min(max(theta[j], _LOWER[j]), _UPPER[j])
        trial_rotation[:, :] = rotation
        trial_translation[:] = translation
        cost = np.inf
        damping = initial_damping
        ran = -1   # the first pass evaluates the start (one call site of evaluate: half the compile time)
        while True:
            trial_cost = evaluate(trial_theta, trial_rotation, trial_translation, contacts, contact_normals, weight,
                                  step, links, fractions, palm_points, object_points, plane_normals, offsets,
                                  clearance_weight, trial_residual, trial_jac)
            converged = False
            if ran < 0 or trial_cost < cost:
                converged = ran >= 0 and (cost - trial_cost <= cost_rtol * cost or trial_cost <= cost_atol)
                theta[:] = trial_theta
                rotation[:, :] = trial_rotation
                translation[:] = trial_translation
                residual[:] = trial_residual
                jac[:, :] = trial_jac
                cost = trial_cost
                if ran >= 0:
                    damping *= decrease
                ran = max(ran, 0)
            else:
                damping *= increase
            if converged or damping > max_damping or ran >= max_iterations:
                break
            ran += 1
            _step(jac, residual, theta, damping, normal, system, gradient, free, delta)
            for j in range(7):
                trial_theta[j] = min(max(theta[j] + delta[j], _LOWER[j]), _UPPER[j])
            _turned(delta[7:10], rotation, trial_rotation)
            for r in range(3):
                trial_translation[r] = translation[r] + delta[10 + r]
        most = max(most, ran)
    return thetas, rotations, translations, most + 1


def compile_kernel() -> None:
    """Compile :func:`solve` and :func:`evaluate` for the planner's arrays, or load them from numba's cache.

    ``make install`` runs it (``python -m gmctl.planner.compile_kernels``), so that the first plan after
    an install does not spend seconds compiling.
    """
    eye, none = np.eye(3), np.zeros((0, 3))
    solve(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((1, 7)), eye[None].copy(), np.zeros((1, 3)), 0.01, 1e-6, 1,
          1e-3, 0.3, 4.0, 1e8, 1e-6, 1e-16, np.zeros(0, dtype=np.int64), np.zeros(0), none, none, none, np.zeros(0), 1.0)
