"""Numerical tolerances and fixed scales, in one place (trimesh style).

Units are metres and radians everywhere.
"""

#: Q1 below this is treated as no force closure (qhull noise, joggled hulls).
Q1_MIN = 1e-6
#: Singular values of a wrench set below this (relative) make it rank deficient.
WRENCH_RANK_RTOL = 1e-9
#: A normal (or a direction) shorter than this is refused as zero length.
NORMAL_MIN_NORM = 1e-9
#: A joint this close to a limit (rad) is at the limit: input that far outside is clipped onto it
#: (angles printed with many digits of pi/2 must pass), and the simulator counts it as there.
JOINT_LIMIT_TOL = 1e-9
#: The rotation part R of a hand pose must satisfy R R^T = I to this (and det R = +1).
POSE_ROTATION_TOL = 1e-6
#: Below this rotation angle (rad) Rodrigues' formula takes its second-order series (no 0/0).
SMALL_ROTATION_ANGLE = 1e-8
#: Smallest and largest object extent accepted without ``--scale`` (m).
OBJECT_MIN_EXTENT = 0.005
OBJECT_MAX_EXTENT = 2.0
#: The SDH's largest fingertip-to-fingertip distance over its whole joint box (m): forward
#: kinematics of 4*10^5 uniform configurations gives 0.332 m (tests/test_objects.py checks it).
#: An object whose smallest extent exceeds it has no part that fits between the fingertips.
HAND_SPAN_MAX = 0.335
#: A planned contact must lie this close to the surface (m).
SURFACE_TOL = 1e-3
#: Realised fingertips must lie this close to the contacts after post-optimisation (m).
REALISED_TOL = 2e-3
#: A distal (fingertip) link may penetrate the object this deep before it counts as an object
#: collision (m); other links must not touch at all (gmctl.planner.realise).
FINGERTIP_PENETRATION_TOL = 5e-3
