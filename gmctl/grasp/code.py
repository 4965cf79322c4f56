"""The affine-invariant grasp code C of three contacts or fingertips (paper Eq. 1).

C(gamma) = (|p1 - p2|, |p2 - p3|, |p3 - p1|, |n1 - n2|, |n2 - n3|, |n3 - n1|).

The first three entries are in metres, the last three unitless (each in [0, 2]
for unit normals). The code does not change under a rigid motion of the three
contacts, nor under negating all three normals, so it is the same whether it is
computed from contacts with outward surface normals or from fingertips with
their pad normals (which point the other way). Contact order is
(finger1, thumb, finger2) = (c1, c2, c3) everywhere.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from gmctl.errors import InputError

#: Number of entries of the grasp code.
CODE_SIZE = 6

# Pairs (i, j) in the order of Eq. 1: (1, 2), (2, 3), (3, 1).
_FIRST = np.array([0, 1, 2])
_SECOND = np.array([1, 2, 0])


def _as_triples(array: ArrayLike, name: str) -> np.ndarray:
    array = np.asarray(array, dtype=float)
    if array.ndim < 2 or array.shape[-2:] != (3, 3):
        raise InputError(f"{name} must have shape (..., 3, 3) (three contacts of x, y, z), "
                         f"got {array.shape}")
    return array


def grasp_code(positions: ArrayLike, normals: ArrayLike) -> np.ndarray:
    """The grasp code C of Eq. 1, vectorised over any leading shape.

    Parameters
    ----------
    positions : array_like, shape (..., 3, 3)
        Contact (or fingertip) positions, rows (c1, c2, c3), metres.
    normals : array_like, shape (..., 3, 3)
        Their normals (outward surface normals or pad normals), unit length.

    Returns
    -------
    code : ndarray, shape (..., 6)
        (|p1-p2|, |p2-p3|, |p3-p1|, |n1-n2|, |n2-n3|, |n3-n1|).
    """
    positions = _as_triples(positions, "positions")
    normals = _as_triples(normals, "normals")
    if positions.shape != normals.shape:
        # Broadcasting would hide a mismatched pairing of contacts and normals.
        raise InputError(f"positions and normals must have the same shape, got {positions.shape} "
                         f"and {normals.shape}")
    position_gaps = positions[..., _FIRST, :] - positions[..., _SECOND, :]
    normal_gaps = normals[..., _FIRST, :] - normals[..., _SECOND, :]
    return np.concatenate([np.linalg.norm(position_gaps, axis=-1),
                           np.linalg.norm(normal_gaps, axis=-1)], axis=-1)


def contact_radius(positions: ArrayLike, center: ArrayLike) -> np.ndarray:
    """r of Sec. III-D: distance from the object's centre of mass to the contacts' centroid.

    Parameters
    ----------
    positions : array_like, shape (..., 3, 3)
        Contact positions, rows (c1, c2, c3), in the object frame (metres).
    center : array_like, shape (3,)
        The object's centre of mass in the same frame.

    Returns
    -------
    r : ndarray, shape (...)
        Distance in metres (a 0-d array for a single triple).
    """
    positions = _as_triples(positions, "positions")
    center = np.asarray(center, dtype=float)
    if center.shape != (3,):
        raise InputError(f"center must be 3 numbers, got shape {center.shape}")
    return np.linalg.norm(positions.mean(axis=-2) - center, axis=-1)
