"""Vectorised forward kinematics of the Schunk SDH, and its collision primitives.

Every function takes a batch of joint vectors ``(N, 7)`` (or one ``(7,)``) in the
order of :data:`gmctl.hand.model.JOINT_NAMES` and works on the whole batch at
once: each finger is a chain of batched 4x4 homogeneous transforms
(palm -> base -> proximal -> distal -> fingertip), the same chain as
``gmctl/hand/sdh.urdf`` (:func:`finger_frames`). :func:`forward_kinematics` and
:func:`link_segments` use that chain multiplied out (each finger is planar after
its base yaw), which is several times faster on large batches. Results are in
the palm frame (z = palm normal, towards the fingers), metres. Fingertip rows
are (finger1, thumb, finger2).

The numbers are those of ``shared/reference/sdh-hand.md``; the URDF is written
from the same numbers and a test checks both agree with pybullet to 1e-6 m.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from typing import Any, Iterator

import numpy as np
from numpy.typing import ArrayLike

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
_PYBULLET_INDICES = np.array(list(PYBULLET_JOINT_INDEX.values()))
_PYBULLET_COLUMNS = np.array([0 if name == "knuckle_mirror" else JOINT_NAMES.index(name)
                              for name in PYBULLET_JOINT_INDEX])


@contextlib.contextmanager
def quiet_c_output() -> Iterator[None]:
    """Send what C code prints on file descriptors 1 and 2 to /dev/null meanwhile.

    pybullet prints "pybullet build time: ..." on stderr each time it connects; stdout
    carries data and stderr is for people, so the banner goes nowhere.
    """
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(1), os.dup(2)]
    except (OSError, ValueError, AttributeError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        try:
            ctypes.CDLL(None).fflush(None)   # the text may still sit in C's stdio buffers
        except (OSError, AttributeError, TypeError):
            pass
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved + [devnull]:
            os.close(fd)


with quiet_c_output():   # pybullet's banner on import would land in stdout's data
    import pybullet


def import_pybullet() -> Any:
    """Import pybullet (quietly).

    Returns
    -------
    module
        The ``pybullet`` module.
    """
    return pybullet


def connect_pybullet() -> int:
    """A new pybullet client in DIRECT mode, without its banner on stdout.

    Returns
    -------
    int
        The client id (pass it as ``physicsClientId``; ``pybullet.disconnect`` it when done).
    """
    pybullet = import_pybullet()
    with quiet_c_output():
        return pybullet.connect(pybullet.DIRECT)


def pybullet_load_flags() -> int:
    """Flags to pass to ``pybullet.loadURDF`` for ``sdh.urdf``.

    Smooth (implicit) cylinders for the finger bases, as in the kinematic model.
    Add ``URDF_USE_SELF_COLLISION`` for self-collision.
    """
    pybullet = import_pybullet()

    return pybullet.URDF_USE_IMPLICIT_CYLINDER


def pybullet_joint_arrays(joints: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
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


def pybullet_joint_targets(joints: ArrayLike) -> dict[int, float]:
    """``{pybullet joint index: angle}`` for one 7-DoF joint vector (both knuckle joints set).

    Parameters
    ----------
    joints : array_like, shape (7,)
    """
    joints = np.asarray(joints, dtype=float).reshape(N_JOINTS)
    indices, angles = pybullet_joint_arrays(joints)
    return {int(i): float(a) for i, a in zip(indices, angles, strict=True)}


# -------------------------------------------------------------- transforms
def _as_batch(joints: ArrayLike) -> tuple[np.ndarray, bool]:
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


def finger_frames(joints: ArrayLike) -> np.ndarray:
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


def _planar_chain(joints: ArrayLike) -> tuple:
    """The finger chains multiplied out, for speed.

    Each finger moves in the plane spanned by its base frame's x and z axes: after the
    base yaw psi, the products of the y rotations are rotations by q1 and q1 + q2. The
    result equals :func:`finger_frames` (a test checks), at a fraction of its cost.

    Returns
    -------
    single : bool
    yaw : (N, 3) base yaw of each finger (rad)
    proximal_angle, distal_angle : (N, 3) q1 and q1 + q2 of each finger (rad)
    """
    q, single = _as_batch(joints)
    yaw = BASE_YAW[None, :] + KNUCKLE_SIGN[None, :] * q[:, 0:1]
    proximal_angle = q[:, FINGER_JOINTS[:, 1]]
    distal_angle = proximal_angle + q[:, FINGER_JOINTS[:, 2]]
    return single, yaw, proximal_angle, distal_angle


def _to_palm(yaw_cos: Any, yaw_sin: Any, planar_x: Any, planar_z: Any, out: Any = None) -> np.ndarray:
    """Points (x, 0, z) of the base frames to the palm frame, (N, 3) each -> (N, 3, 3)."""
    if out is None:
        out = np.empty(np.shape(planar_x) + (3,))
    out[..., 0] = BASE_ORIGINS[:, 0] + yaw_cos * planar_x
    out[..., 1] = BASE_ORIGINS[:, 1] + yaw_sin * planar_x
    out[..., 2] = BASE_ORIGINS[:, 2] + planar_z
    return out


def forward_kinematics(joints: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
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

    Notes
    -----
    The chain of :func:`finger_frames` multiplied out (fingers are planar after the
    base yaw): elementwise over the batch, no loop and no 4x4 products.
    """
    single, yaw, proximal_angle, distal_angle = _planar_chain(joints)
    yaw_cos, yaw_sin = np.cos(yaw), np.sin(yaw)
    c1, s1 = np.cos(proximal_angle), np.sin(proximal_angle)
    c2, s2 = np.cos(distal_angle), np.sin(distal_angle)
    tip_x, tip_z = FINGERTIP_POINT[0], FINGERTIP_POINT[2]
    planar_x = DISTAL_OFFSET * s1 + tip_x * c2 + tip_z * s2
    planar_z = PROXIMAL_OFFSET + DISTAL_OFFSET * c1 - tip_x * s2 + tip_z * c2
    positions = _to_palm(yaw_cos, yaw_sin, planar_x, planar_z)
    normals = np.empty_like(positions)                        # Ry(q1 + q2) applied to +x
    normals[..., 0] = yaw_cos * c2
    normals[..., 1] = yaw_sin * c2
    normals[..., 2] = -s2
    if single:
        return positions[0], normals[0]
    return positions, normals


def link_segments(joints: ArrayLike) -> np.ndarray:
    """Capsule axes of the six finger links in the palm frame.

    Parameters
    ----------
    joints : array_like, shape (N, 7) or (7,)

    Returns
    -------
    np.ndarray, shape (N, 6, 2, 3) (or (6, 2, 3))
        End points (start, end) of each link's capsule axis, links in ``LINK_NAMES``
        order; the capsule radii are ``LINK_RADII``. Together with ``PALM_BOX`` (and the
        base cylinders of :func:`base_axes`) this is the hand's collision geometry.
    """
    single, yaw, proximal_angle, distal_angle = _planar_chain(joints)
    yaw_cos, yaw_sin = np.cos(yaw), np.sin(yaw)
    s1, c1 = np.sin(proximal_angle), np.cos(proximal_angle)
    s2, c2 = np.sin(distal_angle), np.cos(distal_angle)
    segments = np.empty(s1.shape + (2, 2, 3))                 # (N, 3 fingers, 2 links, 2 ends, 3)
    _to_palm(yaw_cos, yaw_sin, 0.0, PROXIMAL_OFFSET, out=segments[:, :, 0, 0])
    _to_palm(yaw_cos, yaw_sin, DISTAL_OFFSET * s1, PROXIMAL_OFFSET + DISTAL_OFFSET * c1,
             out=segments[:, :, 0, 1])
    segments[:, :, 1, 0] = segments[:, :, 0, 1]
    _to_palm(yaw_cos, yaw_sin, DISTAL_OFFSET * s1 + DISTAL_LENGTH * s2,
             PROXIMAL_OFFSET + DISTAL_OFFSET * c1 + DISTAL_LENGTH * c2, out=segments[:, :, 1, 1])
    segments = segments.reshape(segments.shape[0], len(LINK_NAMES), 2, 3)
    return segments[0] if single else segments


def base_axes(joints: ArrayLike) -> np.ndarray:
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
    "base_axes", "connect_pybullet", "finger_frames", "forward_kinematics", "import_pybullet",
    "link_segments", "pybullet_joint_arrays", "pybullet_joint_targets", "pybullet_load_flags",
    "quiet_c_output",
]
