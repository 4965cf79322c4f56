"""Rigid pose fit of fingertips onto contacts (the hand pose H) and the positioning error.

``fit_rigid`` is the Kabsch / Umeyama least-squares fit without scaling, batched,
always returning proper rotations (det = +1: a best fit that would need a reflection
is replaced by the best proper rotation). Quaternions are (x, y, z, w), scalar last
(scipy's order). ``check_pose`` validates a 4x4 hand pose H (every record's ``pose``); the
execution, the physics check, rendering and export all read poses through it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from gmctl.errors import InputError
from gmctl.tolerances import POSE_ROTATION_TOL

#: Rotation parts of a pose must be orthonormal to this.
POSE_TOL = POSE_ROTATION_TOL


def _as_point_sets(array: ArrayLike, name: str) -> np.ndarray:
    array = np.asarray(array, dtype=float)
    if array.ndim == 2:
        array = array[None]
    if array.ndim != 3 or array.shape[-1] != 3 or array.shape[1] < 1:
        raise InputError(f"{name} must have shape (N, k, 3) or (k, 3), got {np.shape(array)}")
    return array


def fit_rigid(source: ArrayLike, target: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Best rigid motion taking ``source`` points onto ``target`` (least squares, no scaling).

    Minimises sum_i |target_i - (R source_i + t)|^2 per set.

    Parameters
    ----------
    source : array_like, shape (N, k, 3) or (k, 3)
        Points to move (e.g. fingertips in the palm frame).
    target : array_like, shape (N, k, 3) or (k, 3)
        Where they should go (e.g. contacts in the object frame), same shape.

    Returns
    -------
    rotation : ndarray, shape (N, 3, 3)
        Proper rotations (det +1).
    translation : ndarray, shape (N, 3)
    """
    source = _as_point_sets(source, "source")
    target = _as_point_sets(target, "target")
    if source.shape != target.shape:
        raise InputError(f"source and target must have the same shape, got {source.shape} "
                         f"and {target.shape}")
    source_mean = source.mean(axis=1)
    target_mean = target.mean(axis=1)
    covariance = (target - target_mean[:, None]).transpose(0, 2, 1) @ (source - source_mean[:, None])
    u, _, vt = np.linalg.svd(covariance)
    # Flip the weakest axis where the unconstrained optimum is a reflection.
    sign = np.sign(np.linalg.det(u @ vt))
    sign[sign == 0] = 1.0
    correction = np.ones((source.shape[0], 3))
    correction[:, 2] = sign
    rotation = (u * correction[:, None, :]) @ vt
    translation = target_mean - (rotation @ source_mean[:, :, None])[:, :, 0]
    return rotation, translation


def transform_points(rotation, translation, points) -> np.ndarray:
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


def positioning_error(fingertips: ArrayLike, contacts: ArrayLike) -> np.ndarray:
    """The paper's epsilon: mean fingertip-to-contact distance after the best rigid fit.

    Parameters
    ----------
    fingertips : array_like, shape (N, 3, 3)
        Fingertip positions (palm frame), rows (finger1, thumb, finger2).
    contacts : array_like, shape (N, 3, 3)
        Desired contacts (object frame), same row order.

    Returns
    -------
    error : ndarray, shape (N,)
        mean_i |contact_i - (R p_i + t)| in metres, with (R, t) from ``fit_rigid``.
    """
    fingertips = _as_point_sets(fingertips, "fingertips")
    contacts = _as_point_sets(contacts, "contacts")
    rotation, translation = fit_rigid(fingertips, contacts)
    moved = transform_points(rotation, translation, fingertips)
    return np.linalg.norm(contacts - moved, axis=-1).mean(axis=-1)


def pose_matrix(rotation, translation) -> np.ndarray:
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


def matrix_to_quaternion(rotation) -> np.ndarray:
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


def check_pose(pose: ArrayLike) -> np.ndarray:
    """A 4x4 homogeneous pose with a proper rotation, as floats (4, 4).

    Raises
    ------
    InputError
        Wrong shape, non-finite entries, last row not (0, 0, 0, 1), rotation not orthonormal
        (to ``POSE_TOL``) or a reflection.
    """
    try:
        pose = np.asarray(pose, dtype=float)
    except (TypeError, ValueError):
        raise InputError("pose must be a 4x4 matrix of numbers (rows of the palm pose)") from None
    if pose.shape != (4, 4):
        raise InputError(f"pose must be a 4x4 matrix, got shape {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise InputError("pose must hold finite numbers")
    if not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0], atol=POSE_TOL):
        raise InputError("pose must be homogeneous: its last row must be 0 0 0 1")
    rotation = pose[:3, :3]
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=POSE_TOL) or np.linalg.det(rotation) < 0:
        raise InputError("pose's rotation part is not a proper rotation (orthonormal, det +1)")
    return pose


def skew(vectors: ArrayLike) -> np.ndarray:
    """Cross-product matrices [v]x of vectors (..., 3) -> (..., 3, 3): ``skew(v) @ u == cross(v, u)``."""
    vectors = np.asarray(vectors, dtype=float)
    out = np.zeros(vectors.shape + (3,))
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    out[..., 0, 1], out[..., 0, 2] = -z, y
    out[..., 1, 0], out[..., 1, 2] = z, -x
    out[..., 2, 0], out[..., 2, 1] = -y, x
    return out
