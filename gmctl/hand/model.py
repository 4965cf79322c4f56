"""The Schunk SDH: joint order, names, limits and fingertip names.

One joint order everywhere (memory files, forest outputs, JSON):
(knuckle, finger1 proximal, finger1 distal, thumb proximal, thumb distal,
finger2 proximal, finger2 distal). Units: radians. Numbers from
``shared/reference/sdh-hand.md``.
"""

from __future__ import annotations

import numpy as np

JOINT_NAMES = (
    "knuckle",
    "finger1_proximal",
    "finger1_distal",
    "thumb_proximal",
    "thumb_distal",
    "finger2_proximal",
    "finger2_distal",
)
N_JOINTS = len(JOINT_NAMES)

#: Lower and upper joint limits (rad), shape (7,).
LOWER = np.array([0.0] + [-np.pi / 2] * 6)
UPPER = np.array([np.pi / 2] + [np.pi / 2] * 6)

#: Fingertip order of every (N, 3, ...) fingertip array.
FINGERTIP_NAMES = ("finger1", "thumb", "finger2")
N_FINGERTIPS = len(FINGERTIP_NAMES)
