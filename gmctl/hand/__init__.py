"""gmctl.hand: the Schunk SDH (joints and limits, URDF, kinematics, self-collision)."""

from __future__ import annotations

from pathlib import Path


def urdf_path() -> Path:
    """Path of gmctl's own URDF of the SDH (``gmctl/hand/sdh.urdf``, primitive collision shapes).

    Load it in pybullet with ``gmctl.hand.kinematics.pybullet_load_flags()``; drive the knuckle
    DoF on both knuckle joints (``gmctl.hand.kinematics.pybullet_joint_targets``).
    """
    return Path(__file__).resolve().parent / "sdh.urdf"
