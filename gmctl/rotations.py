"""Rotations, quaternions and rigid poses: the one home of the SO(3) helpers.

Quaternions are (x, y, z, w), scalar last (scipy's and pybullet's order). Rotation matrices are
(3, 3) or batched (N, 3, 3); a pose is the homogeneous 4x4 matrix [[R, t], [0, 1]] (the hand pose
H of every record). scipy's :class:`~scipy.spatial.transform.Rotation` does the conversions;
Rodrigues' formula and its left Jacobian are written out because the planner's solvers need
them batched and with a series below :data:`~gmctl.tolerances.SMALL_ROTATION_ANGLE`.
:func:`check_pose` is the one validation of a pose (records, execution, physics, scenes,
rendering, export).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from gmctl.errors import InputError
from gmctl.tolerances import POSE_ROTATION_TOL, SMALL_ROTATION_ANGLE

#: Rotation parts of a pose must be orthonormal to this.
POSE_TOL = POSE_ROTATION_TOL


# ----------------------------------------------------------------- rotation vectors (Rodrigues)
def skew(vectors: ArrayLike) -> np.ndarray:
    """Cross-product matrices [v]x of vectors (..., 3) -> (..., 3, 3): ``skew(v) @ u == cross(v, u)``."""
    vectors = np.asarray(vectors, dtype=float)
    out = np.zeros(vectors.shape + (3,))
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    out[..., 0, 1], out[..., 0, 2] = -z, y
    out[..., 1, 0], out[..., 1, 2] = z, -x
    out[..., 2, 0], out[..., 2, 1] = -y, x
    return out


def rotation_from_vector(omega: ArrayLike) -> np.ndarray:
    """Rodrigues' formula: rotation vector (3,) -> rotation matrix (3, 3)."""
    omega = np.asarray(omega, dtype=float)
    angle = float(np.linalg.norm(omega))
    K = skew(omega)
    if angle < SMALL_ROTATION_ANGLE:
        return np.eye(3) + K + 0.5 * K @ K
    return (np.eye(3) + np.sin(angle) / angle * K
            + (1.0 - np.cos(angle)) / angle**2 * K @ K)


def rotations_from_vectors(omega: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, batched: rotation vectors (B, 3) -> rotation matrices (B, 3, 3)."""
    angle = np.linalg.norm(omega, axis=-1)
    small = angle < SMALL_ROTATION_ANGLE
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0, np.sin(safe) / safe)
    b = np.where(small, 0.5, (1.0 - np.cos(safe)) / safe**2)
    k = skew(omega)
    return np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k)


def left_jacobian(omega: ArrayLike) -> np.ndarray:
    """Left Jacobian J_l (3, 3) of SO(3) at a rotation vector (3,): exp(omega + d) ~ exp(J_l d) exp(omega)."""
    angle = float(np.linalg.norm(omega))
    K = skew(omega)
    if angle < 1e-6:  # the series: the closed form loses all digits to cancellation here
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return (np.eye(3) + (1.0 - np.cos(angle)) / angle**2 * K
            + (angle - np.sin(angle)) / angle**3 * K @ K)


def orthonormalise(rotation: ArrayLike) -> np.ndarray:
    """Nearest proper rotation (3, 3) of a matrix (3, 3) (removes round-off of composed rotations)."""
    u, _, vt = np.linalg.svd(np.asarray(rotation, dtype=float))
    fixed = u @ vt
    if np.linalg.det(fixed) < 0:
        u[:, -1] *= -1
        fixed = u @ vt
    return fixed


def rotation_angle(rotation: ArrayLike) -> float:
    """Angle (rad) of a rotation matrix (3, 3)."""
    return float(np.linalg.norm(Rotation.from_matrix(rotation).as_rotvec()))


# ----------------------------------------------------------------- quaternions
def matrix_to_quaternion(rotation: ArrayLike) -> np.ndarray:
    """Unit quaternions of rotation matrices, in (x, y, z, w) order (scalar last).

    Parameters
    ----------
    rotation : array_like, shape (N, 3, 3)

    Returns
    -------
    quaternion : ndarray, shape (N, 4)
        (x, y, z, w), with w >= 0 (the canonical one of the pair q, -q).
    """
    rotation = np.asarray(rotation, dtype=float).reshape(-1, 3, 3)
    quaternion = Rotation.from_matrix(rotation).as_quat()
    # q and -q are the same rotation: pick w >= 0 so output is reproducible.
    return np.where(quaternion[:, 3:4] < 0, -quaternion, quaternion)


def quaternion_xyzw(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) (4,) of a rotation matrix (3, 3), with w >= 0 (records).

    :func:`bullet_quaternion`'s plain-float path (every grasp record has one; scipy's batched
    ``from_matrix`` cost 0.3 ms for a single matrix).
    """
    quaternion = np.array(bullet_quaternion(rotation))
    return -quaternion if quaternion[3] < 0 else quaternion


def bullet_quaternion(rotation: ArrayLike) -> list[float]:
    """Quaternion (x, y, z, w) of a rotation matrix (3, 3) as pybullet takes it: a list (pybullet
    reads q and -q alike).

    Shepperd's method on the largest of the four squared components, in plain floats: the scene
    places the hand with it several times per grasp, and scipy's ``from_matrix`` cost 0.3 ms a call.
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(rotation, dtype=float).tolist()
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s]
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = [0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s]
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = [(m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = [(m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s]
    norm = math.sqrt(sum(v * v for v in q))
    return [v / norm for v in q]


def quaternion_angle(q_from: ArrayLike, q_to: ArrayLike) -> float:
    """Angle (rad) of the rotation between two xyzw quaternions (4,)."""
    dot = abs(float(np.dot(q_from, q_to)))
    return 2.0 * float(np.arccos(min(1.0, dot)))


def quaternion_z_to(direction: ArrayLike) -> list[float]:
    """Quaternion (x, y, z, w) of a rotation taking +z onto ``direction`` (3,) (unit)."""
    direction = np.asarray(direction, dtype=float)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    sine, cosine = np.linalg.norm(axis), float(np.dot(z, direction))
    if sine < 1e-12:  # parallel or antiparallel: no axis to turn about
        return [0.0, 0.0, 0.0, 1.0] if cosine > 0 else [1.0, 0.0, 0.0, 0.0]
    return list(Rotation.from_rotvec(axis / sine * math.atan2(sine, cosine)).as_quat())


# ----------------------------------------------------------------- rigid poses
def pose_matrix(rotation: ArrayLike, translation: ArrayLike) -> np.ndarray:
    """Homogeneous 4x4 matrices [[R, t], [0, 1]].

    Parameters
    ----------
    rotation : array_like, shape (N, 3, 3)
    translation : array_like, shape (N, 3)

    Returns
    -------
    matrix : ndarray, shape (N, 4, 4)
    """
    rotation = np.asarray(rotation, dtype=float).reshape(-1, 3, 3)
    translation = np.asarray(translation, dtype=float).reshape(-1, 3)
    matrix = np.zeros((rotation.shape[0], 4, 4))
    matrix[:, :3, :3] = rotation
    matrix[:, :3, 3] = translation
    matrix[:, 3, 3] = 1.0
    return matrix


def pose_from_quaternion(position: ArrayLike, quaternion: ArrayLike) -> np.ndarray:
    """Homogeneous 4x4 matrix of a position (3,) and an xyzw quaternion (4,) (pybullet's pose)."""
    x, y, z, w = np.asarray(quaternion, dtype=float).reshape(4).tolist()
    norm = math.sqrt(x * x + y * y + z * z + w * w)   # pybullet's are unit to round-off
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    out = np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w), 0.0],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w), 0.0],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y), 0.0],
        [0.0, 0.0, 0.0, 1.0]])
    out[:3, 3] = position
    return out


def transform_points(rotation: ArrayLike, translation: ArrayLike, points: ArrayLike) -> np.ndarray:
    """Apply rigid motions to point sets: R p + t.

    Parameters
    ----------
    rotation : array_like, shape (N, 3, 3)
    translation : array_like, shape (N, 3)
    points : array_like, shape (N, k, 3)

    Returns
    -------
    moved : ndarray, shape (N, k, 3)
    """
    rotation = np.asarray(rotation, dtype=float)
    translation = np.asarray(translation, dtype=float)
    points = np.asarray(points, dtype=float)
    return np.einsum("nij,nkj->nki", rotation, points) + translation[:, None, :]


_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_EYE3 = np.eye(3)
_ALLCLOSE_RTOL = 1e-5   # np.allclose's default rtol


def check_pose(pose: ArrayLike, tolerance: float = POSE_TOL) -> np.ndarray:
    """A 4x4 homogeneous pose with a proper rotation, as floats (4, 4).

    Parameters
    ----------
    pose : array_like, shape (4, 4)
    tolerance : float
        How far the last row may be from (0, 0, 0, 1) and R^T R from I. Poses the planner and
        execution write pass the default; experience records from elsewhere may be printed with
        fewer digits (``gmctl.records`` passes a looser one).

    Raises
    ------
    InputError
        Wrong shape, non-finite entries, last row not (0, 0, 0, 1), rotation not orthonormal
        (to ``tolerance``) or a reflection.
    """
    try:
        pose = np.asarray(pose, dtype=float)
    except (TypeError, ValueError):
        raise InputError("pose must be a 4x4 matrix of numbers (rows of the palm pose)") from None
    if pose.shape != (4, 4):
        raise InputError(f"pose must be a 4x4 matrix, got shape {pose.shape}")
    if not np.isfinite(pose).all():
        raise InputError("pose must hold finite numbers")
    # np.allclose's test (|a - b| <= atol + 1e-5 |b|) written out: the scene checks every pose it
    # is given, several times per planned grasp, and np.allclose and det cost 0.2 ms a pose
    if not (np.abs(pose[3] - _LAST_ROW) <= tolerance + _ALLCLOSE_RTOL * _LAST_ROW).all():
        raise InputError("pose must be homogeneous: its last row must be 0 0 0 1")
    rotation = pose[:3, :3]
    orthonormal = (np.abs(rotation.T @ rotation - _EYE3) <= tolerance + _ALLCLOSE_RTOL * _EYE3).all()
    (a, b, c), (d, e, f), (g, h, i) = rotation.tolist()
    if not orthonormal or a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) < 0:
        raise InputError("pose's rotation part is not a proper rotation (orthonormal, det +1)")
    return pose
