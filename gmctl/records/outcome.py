"""Outcome records (``gmctl.outcome/1``): the result of executing a grasp, and its experiences.

:class:`Outcome` is what :func:`gmctl.sim.execute.execute_grasp` returns; ``to_record`` writes
it as a ``gmctl.outcome/1`` record, :func:`experience_arrays` turns the successful ones into
the arrays of a store experience batch. The physics and support fields hold the sim layer's
``PhysicsResult`` and ``Support`` (records sit below sim, so they are typed by what is used:
``to_record()``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable

import numpy as np

from gmctl.grasp.reasons import reason_text
from gmctl.hand.model import N_JOINTS

OUTCOME_SCHEMA = "gmctl.outcome/1"


@dataclass
class Outcome:
    """The result of executing one grasp.

    Attributes
    ----------
    success : bool
        A stable grasp: every check passed.
    reason : str or None
        None on success, else one of :data:`REASONS`.
    joints : ndarray (7,)
        The configuration reached (the planned one for ``invalid_plan`` and ``cannot_open``:
        the fingers as far open as they went).
    pose : ndarray (4, 4)
        The palm pose (as planned).
    positions : ndarray (3, 3) or None
        Contact points on the object (object frame, rows finger1, thumb, finger2); None unless
        every fingertip touched.
    normals : ndarray (3, 3) or None
        Outward unit surface normals at those points.
    quality : float or None
        Q1 at the reached contacts (None unless every fingertip touched).
    force_closure : bool
        Q1 > 0 at the reached contacts.
    planned_quality : float or None
        Q1 the planner predicted.
    generation, seed : int
        From the plan (-1 if unknown).
    touched : dict
        ``{finger name: link that stopped it}`` (finger1, thumb, finger2; absent: no touch).
    colliding_links : tuple of str
        Links touching the object that must not (non-fingertip links).
    r : float
        Distance (m) from the object's centre of mass to the contacts' centroid (NaN if unknown).
    code : ndarray (6,)
        Grasp code of the fingertips at the reached joints (Eq. 1, forward kinematics).
    object_name, mesh_hash : str
        The object executed on.
    steps : int
        Kinematic steps taken (opening and closing).
    physics : PhysicsResult or None
        The dynamic check (:func:`gmctl.sim.physics.physics_check`); None when it was not run
        (``physics=False``, or an analytic check failed first).
    support : Support or None
        The table the object rested on (None: free space).
    table_links : tuple of str
        Links that came within the clearance of the table.
    """

    success: bool
    reason: str | None
    joints: np.ndarray
    pose: np.ndarray
    positions: np.ndarray | None = None
    normals: np.ndarray | None = None
    quality: float | None = None
    force_closure: bool = False
    planned_quality: float | None = None
    generation: int = -1
    seed: int = -1
    touched: dict = field(default_factory=dict)
    colliding_links: tuple = ()
    r: float = float("nan")
    code: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))
    object_name: str = ""
    mesh_hash: str = ""
    steps: int = 0
    physics: Any = None            # gmctl.sim.physics.PhysicsResult or None
    index: int | None = None
    object_ref: dict | None = None
    support: Any = None            # gmctl.sim.support.Support or None
    table_links: tuple = ()

    def to_record(self, line: int | None = None) -> dict:
        """The outcome as a ``gmctl.outcome/1`` record (JSON-ready).

        Parameters
        ----------
        line : int, optional
            Line number of the grasp record in the input (1-based); None if not from a file.
        """
        def rows(array: np.ndarray | None) -> list | None:
            return None if array is None else [[float(v) for v in row] for row in array]

        return {
            "schema": OUTCOME_SCHEMA,
            "index": self.index,
            "line": line,
            "object": self.object_ref or {"name": self.object_name, "mesh_hash": self.mesh_hash},
            "success": bool(self.success),
            "reason": reason_text(self.reason),
            "quality": None if self.quality is None else float(self.quality),
            "force_closure": bool(self.force_closure),
            "positions": rows(self.positions),
            "normals": rows(self.normals),
            "joints": [float(v) for v in self.joints],
            "pose": rows(self.pose),
            "touched": {k: v for k, v in self.touched.items()},
            "colliding_links": list(self.colliding_links),
            "r": None if not np.isfinite(self.r) else float(self.r),
            "planned_quality": None if self.planned_quality is None else float(self.planned_quality),
            "generation": int(self.generation),
            "seed": int(self.seed),
            "steps": int(self.steps),
            "physics": None if self.physics is None else self.physics.to_record(),
            "support": None if self.support is None else self.support.to_record(),
            "table_links": list(self.table_links),
        }


def experience_arrays(outcomes: Iterable[Outcome]) -> dict[str, np.ndarray]:
    """The successful outcomes as arrays for :meth:`gmctl.store.Store.add_experiences`.

    Parameters
    ----------
    outcomes : iterable of Outcome

    Returns
    -------
    dict
        ``joints`` (n, 7) reached, ``object`` (n,), ``mesh_hash`` (n,), ``r`` (n,) from the
        reached contacts, ``code`` (n, 6) of the fingertips, ``quality`` (n,) Q1 at the reached
        contacts, ``source`` "simulation", ``generation`` (n,), ``seed`` (n,). n may be 0.
    """
    good = [o for o in outcomes if o.success]
    return {
        "joints": np.array([o.joints for o in good], dtype=float).reshape(-1, N_JOINTS),
        "object": np.array([o.object_name for o in good], dtype=str),
        "mesh_hash": np.array([o.mesh_hash for o in good], dtype=str),
        "r": np.array([o.r for o in good], dtype=float),
        "code": np.array([o.code for o in good], dtype=float).reshape(-1, 6),
        "quality": np.array([o.quality for o in good], dtype=float),
        "source": np.array(["simulation"] * len(good), dtype=str),
        "generation": np.array([o.generation for o in good], dtype=np.int64),
        "seed": np.array([o.seed for o in good], dtype=np.int64),
    }


__all__ = ["OUTCOME_SCHEMA", "Outcome", "experience_arrays"]
