"""``gmctl ik`` as a library call: joints and palm pose that put the fingertips on three contacts.

The heuristic of the store's newest generation proposes the joints for the contacts' grasp code
(Eq. 5), a rigid fit places the palm and the post-optimisation refines both
(:func:`gmctl.planner.realise.realise_grasp`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gmctl.grasp.code import grasp_code
from gmctl.hand.model import JOINT_NAMES
from gmctl.manifold.heuristics import load_heuristic
from gmctl.objects import GraspObject
from gmctl.objects.reference import ObjectLoader
from gmctl.planner.realise import realise_grasp
from gmctl.records.contacts import parse_contact_record
from gmctl.store import Store
from gmctl.workflow.hooks import SILENT, Hooks

#: The heuristics that propose a start configuration (R* needs r and plans alone).
IK_HEURISTICS = ("forest", "kdtree")
IK_SCHEMA = "gmctl.ik/1"


@dataclass(frozen=True)
class IkProblem:
    """A contact record checked and its object loaded, ready for :meth:`IkSolver.solve`.

    Attributes
    ----------
    positions, normals : np.ndarray, shape (3, 3)
        Contacts of finger1, thumb, finger2 and their outward normals (metres).
    obj : GraspObject or None
        The record's object, for the collision check (None: only a centre was given).
    """

    positions: np.ndarray
    normals: np.ndarray
    obj: GraspObject | None


def prepare_ik(record: dict, loader: ObjectLoader | None = None) -> IkProblem:
    """Check a contact record (``schemas/gmctl.contacts.v1.json``, as ``gmctl quality`` reads it)
    and load its object (with ``loader``: one for all records of an input, each mesh loaded once);
    InputError when it cannot be used."""
    contacts = parse_contact_record(record, loader)  # the object as the record names it (mesh, scale, hash)
    return IkProblem(np.asarray(contacts.positions, dtype=float), np.asarray(contacts.normals, dtype=float),
                     contacts.grasp_object)


class IkSolver:
    """The heuristic of a store's newest generation, loaded once, for any number of problems.

    Parameters
    ----------
    store_dir : path
        The store whose newest generation supplies the heuristic (an empty store is
        bootstrapped first, as ``gmctl dream`` would).
    kind : {"forest", "kdtree"}
    seed : int
        Seeds the restarts of the post-optimisation (each problem's afresh: the same record
        gives the same result wherever it comes in the input).
    hooks : Hooks
        Told when an empty store is bootstrapped.
    """

    def __init__(self, store_dir: str | Path, kind: str, seed: int, hooks: Hooks = SILENT) -> None:
        self.kind = kind
        self.seed = seed
        self.loaded = load_heuristic(Store(store_dir), kind, seed=seed, on_bootstrap=hooks.info)

    def solve(self, problem: IkProblem) -> dict:
        """The ``gmctl.ik/1`` record: the realisation (joints, pose, errors, validity), the
        heuristic, its generation and reach."""
        code = grasp_code(problem.positions, problem.normals)
        theta, reach = self.loaded.model.predict(code[None])
        realisation = realise_grasp(problem.positions, problem.normals, theta[0], problem.obj,
                                    rng=np.random.default_rng(self.seed))
        return {
            "schema": IK_SCHEMA,
            **realisation.to_dict(),
            "joint_names": list(JOINT_NAMES),
            "object": None if problem.obj is None else problem.obj.name,
            "heuristic": self.kind,
            "generation": int(self.loaded.generation),
            "reach": float(reach[0]),
            "seed": int(self.seed),
            "code": [float(v) for v in code],
        }


def solve_ik(record: dict, store_dir: str | Path, kind: str, seed: int, hooks: Hooks = SILENT) -> dict:
    """The ``gmctl.ik/1`` record for one contact record (see :class:`IkSolver` for the parameters).

    The record is checked before the heuristic is loaded: a bad one bootstraps no empty store.
    """
    problem = prepare_ik(record)
    return IkSolver(store_dir, kind, seed, hooks).solve(problem)


__all__ = ["IK_HEURISTICS", "IK_SCHEMA", "IkProblem", "IkSolver", "prepare_ik", "solve_ik"]
