"""Vectorised forward kinematics of the Schunk SDH, and its collision primitives.

Every function takes a batch of joint vectors ``(N, 7)`` (or one ``(7,)``) in the
order of :data:`gmctl.hand.model.JOINT_NAMES` and works on the whole batch at
once: each finger is a chain of batched 4x4 homogeneous transforms
(palm -> base -> proximal -> distal -> fingertip), the same chain as
``gmctl/hand/sdh.urdf``. Results are in the palm frame (z = palm normal, towards
the fingers), metres. Fingertip rows are (finger1, thumb, finger2).

The numbers are those of ``shared/reference/sdh-hand.md``; the URDF is written
from the same numbers and a test checks both agree with pybullet to 1e-6 m.
"""

from __future__ import annotations

import ctypes
import os
import sys

import numpy as np

from gmctl.errors import InputError
from gmctl.hand.model import FINGERTIP_NAMES, JOINT_NAMES, N_JOINTS

# ------------------------------------------------------------------ the chain
#: Origin of each finger's base joint in the palm frame (m), rows (finger1, thumb, finger2).
BASE_ORIGINS = np.array([
    [0.01905, 0.033, 0.0745],
    [-0.03811, 0.0, 0.0745],
    [0.01905, -0.033, 0.0745],
])
#: Fixed yaw of each base frame about the palm z axis (rad): the coupled fingers face -x.
BASE_YAW = np.array([np.pi, 0.0, np.pi])
#: How the knuckle angle turns each base about z: finger1 +a, thumb fixed, finger2 -a (mirror).
KNUCKLE_SIGN = np.array([1.0, 0.0, -1.0])
#: Proximal joint above the base frame, distal joint above the proximal frame (m, along z).
PROXIMAL_OFFSET = 0.0165
DISTAL_OFFSET = 0.0865
#: Fingertip contact point in the distal frame (m); the pad normal is the distal +x axis.
FINGERTIP_POINT = np.array([0.014, 0.0, 0.045])
PAD_NORMAL = np.array([1.0, 0.0, 0.0])
#: Column of the 7-vector for (base, proximal, distal) of each finger; -1: no base joint (thumb).
FINGER_JOINTS = np.array([[0, 1, 2], [-1, 3, 4], [0, 5, 6]])

# ---------------------------------------------------------- collision shapes
#: Capsule radius of every finger link (m); the real links are about 28 mm wide.
LINK_RADIUS = 0.014
#: Capsule axis lengths (m): proximal joint to distal joint, distal joint to the tip's centre
#: (0.0545 + 0.014 = the 68.5 mm distal link).
PROXIMAL_LENGTH = 0.0865
DISTAL_LENGTH = 0.0545
#: Finger links in the order of :func:`link_segments`' second axis.
LINK_NAMES = (
    "finger1_proximal", "finger1_distal",
    "thumb_proximal", "thumb_distal",
    "finger2_proximal", "finger2_distal",
)
LINK_RADII = np.full(len(LINK_NAMES), LINK_RADIUS)
#: Palm collision box in the palm frame: rows (lower corner, upper corner), m.
PALM_BOX = np.array([[-0.0661, -0.061, -0.0029], [0.047, 0.061, 0.0743]])
#: Finger base (knuckle) collision cylinder in its base frame: radius and z range (m).
BASE_RADIUS = 0.0224
BASE_Z_RANGE = np.array([-0.001, 0.0305])

# ------------------------------------------------------------------- pybullet
#: The pybullet joint index of each URDF joint (the order pybullet loads sdh.urdf in).
PYBULLET_JOINT_INDEX = {
    "knuckle": 0, "finger1_proximal": 1, "finger1_distal": 2,
    "thumb_proximal": 5, "thumb_distal": 6,
    "knuckle_mirror": 8, "finger2_proximal": 9, "finger2_distal": 10,
}
#: pybullet link index of each fingertip frame link (rows finger1, thumb, finger2).
PYBULLET_TIP_LINKS = (3, 7, 11)
#: For each pybullet-driven joint, the column of the 7-vector that sets it (the knuckle twice).
_PYBULLET_INDICES = np.array([0, 1, 2, 5, 6, 8, 9, 10])
_PYBULLET_COLUMNS = np.array([0, 1, 2, 3, 4, 0, 5, 6])


def import_pybullet():
    """Import pybullet without its build-time banner on stdout (stdout carries data only).

    pybullet's C code prints "pybullet build time: ..." with printf when first imported;
    the banner is sent to /dev/null by pointing file descriptor 1 there meanwhile.

    Returns
    -------
    module
        The ``pybullet`` module.
    """
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):
        import pybullet

        return pybullet
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        import pybullet

        try:
            ctypes.CDLL(None).fflush(None)   # the banner sits in C's stdio buffer
        except (OSError, AttributeError):
            pass
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
    return pybullet


def pybullet_load_flags() -> int:
    """Flags to pass to ``pybullet.loadURDF`` for ``sdh.urdf``.

    Smooth (implicit) cylinders for the finger bases, as in the kinematic model.
    Add ``URDF_USE_SELF_COLLISION`` for self-collision.
    """
    pybullet = import_pybullet()

    return pybullet.URDF_USE_IMPLICIT_CYLINDER


def pybullet_joint_arrays(joints) -> tuple[np.ndarray, np.ndarray]:
    """pybullet joint indices and target angles for 7-DoF joint vectors.

    The knuckle DoF is written to both knuckle joints (pybullet ignores ``<mimic>``).

    Parameters
    ----------
    joints : array_like, shape (7,) or (N, 7)

    Returns
    -------
    indices : np.ndarray of int, shape (8,)
        pybullet joint indices of the revolute joints of ``sdh.urdf``.
    angles : np.ndarray, shape (8,) or (N, 8)
        The angle for each index (rad).
    """
    joints = np.asarray(joints, dtype=float)
    return _PYBULLET_INDICES.copy(), joints[..., _PYBULLET_COLUMNS]


def pybullet_joint_targets(joints) -> dict[int, float]:
    """``{pybullet joint index: angle}`` for one 7-DoF joint vector (both knuckle joints set).

    Parameters
    ----------
    joints : array_like, shape (7,)
    """
    joints = np.asarray(joints, dtype=float).reshape(N_JOINTS)
    indices, angles = pybullet_joint_arrays(joints)
    return {int(i): float(a) for i, a in zip(indices, angles)}


# -------------------------------------------------------------- transforms
def _as_batch(joints) -> tuple[np.ndarray, bool]:
    """Joint vectors as a float (N, 7) array; also whether the input was one vector."""
    array = np.asarray(joints, dtype=float)
    single = array.ndim == 1
    if single:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != N_JOINTS:
        raise InputError(f"joint array has shape {np.shape(joints)}; expected (N, {N_JOINTS}) or ({N_JOINTS},) "
                         f"in the order {', '.join(JOINT_NAMES)}")
    return array, single


def _rot_z(angle: np.ndarray) -> np.ndarray:
    """Homogeneous rotations about z, shape (..., 4, 4)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (4, 4))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = out[..., 3, 3] = 1.0
    return out


def _rot_y_shifted(angle: np.ndarray, dz: float) -> np.ndarray:
    """Translation ``dz`` along z followed by a rotation about y, shape (..., 4, 4)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (4, 4))
    out[..., 0, 0], out[..., 0, 2] = c, s
    out[..., 2, 0], out[..., 2, 2] = -s, c
    out[..., 1, 1] = out[..., 3, 3] = 1.0
    out[..., 2, 3] = dz
    return out


def finger_frames(joints) -> np.ndarray:
    """Frames of every finger link in the palm frame.

    Parameters
    ----------
    joints : array_like, shape (N, 7) or (7,)

    Returns
    -------
    np.ndarray, shape (N, 3, 4, 4, 4) (or (3, 4, 4, 4) for one vector)
        ``[n, finger, link]`` is the 4x4 pose of link (base, proximal, distal, fingertip)
        of finger (finger1, thumb, finger2), as the URDF link frames.
    """
    q, single = _as_batch(joints)
    n = q.shape[0]
    knuckle = q[:, 0:1]                                       # (N, 1)
    base_angle = BASE_YAW[None, :] + KNUCKLE_SIGN[None, :] * knuckle   # (N, 3)
    base = _rot_z(base_angle)
    base[..., :3, 3] = BASE_ORIGINS[None, :, :]
    proximal = base @ _rot_y_shifted(q[:, FINGER_JOINTS[:, 1]], PROXIMAL_OFFSET)
    distal = proximal @ _rot_y_shifted(q[:, FINGER_JOINTS[:, 2]], DISTAL_OFFSET)
    tip = distal.copy()
    tip[..., :3, 3] = distal[..., :3, 3] + distal[..., :3, :3] @ FINGERTIP_POINT
    frames = np.stack([base, proximal, distal, tip], axis=2)  # (N, 3, 4, 4, 4)
    assert frames.shape == (n, 3, 4, 4, 4)
    return frames[0] if single else frames


def forward_kinematics(joints) -> tuple[np.ndarray, np.ndarray]:
    """Fingertip contact points and pad normals in the palm frame.

    Parameters
    ----------
    joints : array_like, shape (N, 7) or (7,)
        Joint angles (rad) in the order of ``JOINT_NAMES``. Not checked against the limits.

    Returns
    -------
    positions : np.ndarray, shape (N, 3, 3) (or (3, 3))
        Fingertip points (m), rows (finger1, thumb, finger2).
    normals : np.ndarray, shape (N, 3, 3) (or (3, 3))
        Unit pad normals (pointing out of the pad), same rows.
    """
    frames = finger_frames(joints)
    tip = frames[..., 3, :, :]
    positions = tip[..., :3, 3].copy()
    normals = tip[..., :3, :3] @ PAD_NORMAL
    return positions, normals


def link_segments(joints) -> np.ndarray:
    """Capsule axes of the six finger links in the palm frame.

    Parameters
    ----------
    joints : array_like, shape (N, 7) or (7,)

    Returns
    -------
    np.ndarray, shape (N, 6, 2, 3) (or (6, 2, 3))
        End points (start, end) of each link's capsule axis, links in ``LINK_NAMES``
        order; the capsule radii are ``LINK_RADII``. Together with ``PALM_BOX`` (and the
        base cylinders) this is the hand's collision geometry.
    """
    frames = finger_frames(joints)
    proximal = frames[..., 1, :, :]
    distal = frames[..., 2, :, :]
    prox_start = proximal[..., :3, 3]
    dist_start = distal[..., :3, 3]
    dist_end = dist_start + distal[..., :3, 2] * DISTAL_LENGTH
    segments = np.stack([
        np.stack([prox_start, dist_start], axis=-2),
        np.stack([dist_start, dist_end], axis=-2),
    ], axis=-3)                                               # (..., 3 fingers, 2 links, 2, 3)
    return segments.reshape(segments.shape[:-4] + (len(LINK_NAMES), 2, 3))


def base_axes(joints) -> np.ndarray:
    """Axis of each finger base cylinder in the palm frame.

    Parameters
    ----------
    joints : array_like, shape (N, 7) or (7,)

    Returns
    -------
    np.ndarray, shape (N, 3, 2, 3) (or (3, 2, 3))
        Bottom and top centre of each base cylinder (radius ``BASE_RADIUS``), rows
        (finger1, thumb, finger2). The bases only turn about the palm normal, so the
        axes are fixed vertical lines.
    """
    q, single = _as_batch(joints)
    axes = np.empty((q.shape[0], 3, 2, 3))
    axes[:] = BASE_ORIGINS[None, :, None, :]
    axes[..., 2] += BASE_Z_RANGE[None, None, :]
    return axes[0] if single else axes


__all__ = [
    "BASE_ORIGINS", "BASE_RADIUS", "BASE_Z_RANGE", "FINGERTIP_NAMES", "FINGERTIP_POINT", "LINK_NAMES",
    "LINK_RADII", "PALM_BOX", "PAD_NORMAL", "PYBULLET_JOINT_INDEX", "PYBULLET_TIP_LINKS",
    "base_axes", "finger_frames", "import_pybullet", "forward_kinematics", "link_segments", "pybullet_joint_arrays",
    "pybullet_joint_targets", "pybullet_load_flags",
]
