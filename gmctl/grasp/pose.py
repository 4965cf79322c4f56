"""Rigid pose fit of fingertips onto contacts (the hand pose H) and the positioning error.

``fit_rigid`` is the Kabsch / Umeyama least-squares fit without scaling, batched,
always returning proper rotations (det = +1: a best fit that would need a reflection
is replaced by the best proper rotation). Quaternions are (x, y, z, w), scalar last
(scipy's order). The rotation and pose helpers (``pose_matrix``, ``matrix_to_quaternion``,
``transform_points``, ``check_pose``, ``skew``) live in :mod:`gmctl.rotations`; the names are
imported here so that older imports keep working.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from gmctl.errors import InputError
from gmctl.rotations import (  # noqa: F401  (re-exported: they were defined here)
    POSE_TOL,
    check_pose,
    matrix_to_quaternion,
    pose_matrix,
    skew,
    transform_points,
)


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
