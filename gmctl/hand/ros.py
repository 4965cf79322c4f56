"""The SDH's joints as ROS names them (``schunk_description`` URDF and the ``schunk_sdh`` driver).

gmctl's URDF (``gmctl/hand/sdh.urdf``) is written from the same numbers as the ROS
``schunk_description/urdf/sdh/sdh.urdf.xacro`` (ipa320/schunk_modular_robotics): the same joint
origins, axes and limits (knuckle at (0.01905, +-0.033, 0.0745) with yaw pi, proximal joints
0.0165 m and distal joints 0.0865 m above, thumb base at (-0.03811, 0, 0.0745)), so gmctl's palm
frame is ROS's ``sdh_palm_link`` and the angles carry over unchanged, sign and zero included.
Only the names differ:

=====================  ======================
gmctl                  ROS
=====================  ======================
knuckle                sdh_knuckle_joint
finger1_proximal       sdh_finger_12_joint
finger1_distal         sdh_finger_13_joint
thumb_proximal         sdh_thumb_2_joint
thumb_distal           sdh_thumb_3_joint
finger2_proximal       sdh_finger_22_joint
finger2_distal         sdh_finger_23_joint
(knuckle_mirror)       sdh_finger_21_joint, ``<mimic joint="sdh_knuckle_joint" multiplier="1" offset="0"/>``
=====================  ======================

The ROS driver (``schunk_sdh/ros/src/sdh.cpp``) publishes ``/joint_states`` with its 7 joints in
the order of :data:`DRIVER_ORDER` (knuckle, thumb, finger 1, finger 2), and the mimic joint
``sdh_finger_21_joint`` (= the knuckle angle) in a second message of its own, "because the
robot_state_publisher doesn't know about the mimic joint"; its trajectory goals take the
positions in the same order.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from gmctl.hand.model import JOINT_NAMES, N_JOINTS

#: ROS name of each gmctl joint, in gmctl's order (``JOINT_NAMES``).
ROS_JOINT_NAMES = (
    "sdh_knuckle_joint",
    "sdh_finger_12_joint",
    "sdh_finger_13_joint",
    "sdh_thumb_2_joint",
    "sdh_thumb_3_joint",
    "sdh_finger_22_joint",
    "sdh_finger_23_joint",
)
#: ``{gmctl name: ROS name}``.
ROS_NAME = dict(zip(JOINT_NAMES, ROS_JOINT_NAMES, strict=True))
#: The order of the ROS driver's joint states and trajectory goals.
DRIVER_ORDER = (
    "sdh_knuckle_joint",
    "sdh_thumb_2_joint",
    "sdh_thumb_3_joint",
    "sdh_finger_12_joint",
    "sdh_finger_13_joint",
    "sdh_finger_22_joint",
    "sdh_finger_23_joint",
)
#: Column of gmctl's 7-vector for each joint of ``DRIVER_ORDER``.
DRIVER_COLUMNS = np.array([ROS_JOINT_NAMES.index(name) for name in DRIVER_ORDER])
#: The coupled knuckle of finger 2: the mimic of ``sdh_knuckle_joint`` (multiplier 1, offset 0).
MIMIC_JOINT = "sdh_finger_21_joint"
MIMIC_OF = "sdh_knuckle_joint"
MIMIC_MULTIPLIER = 1.0
MIMIC_OFFSET = 0.0
#: The ROS link that is gmctl's palm frame.
PALM_LINK = "sdh_palm_link"


def to_driver_order(joints: ArrayLike) -> np.ndarray:
    """gmctl joint vectors in the ROS driver's order.

    Parameters
    ----------
    joints : array_like (7,) or (N, 7)
        Angles (rad) in gmctl's order (``JOINT_NAMES``).

    Returns
    -------
    ndarray (7,) or (N, 7)
        The same angles for ``DRIVER_ORDER`` (unchanged values: the URDFs agree).
    """
    joints = np.asarray(joints, dtype=float)
    if joints.shape[-1] != N_JOINTS:
        raise ValueError(f"expected {N_JOINTS} joint angles in the last axis, got shape {joints.shape}")
    return joints[..., DRIVER_COLUMNS]


def mimic_position(joints: ArrayLike) -> np.ndarray:
    """Angle of ``sdh_finger_21_joint`` for gmctl joint vectors (7,) or (N, 7): the knuckle's."""
    joints = np.asarray(joints, dtype=float)
    return MIMIC_MULTIPLIER * joints[..., 0] + MIMIC_OFFSET
