"""``gmctl ik`` as a library call: joints and palm pose that put the fingertips on three contacts.

The heuristic of the store's newest generation proposes the joints for the contacts' grasp code
(Eq. 5), a rigid fit places the palm and the post-optimisation refines both
(:func:`gmctl.planner.realise.realise_grasp`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gmctl.grasp.code import grasp_code
from gmctl.hand.model import JOINT_NAMES
from gmctl.manifold.heuristics import load_heuristic
from gmctl.objects import load_object
from gmctl.planner.realise import realise_grasp
from gmctl.records.contacts import parse_contact_record
from gmctl.store import Store
from gmctl.workflow.hooks import SILENT, Hooks

#: The heuristics that propose a start configuration (R* needs r and plans alone).
IK_HEURISTICS = ("forest", "kdtree")
IK_SCHEMA = "gmctl.ik/1"


def solve_ik(record: dict, store_dir: str | Path, kind: str, seed: int, hooks: Hooks = SILENT) -> dict:
    """The ``gmctl.ik/1`` record for one contact record.

    Parameters
    ----------
    record : dict
        A contact record (``schemas/gmctl.contacts.v1.json``), as ``gmctl quality`` reads it.
    store_dir : path
        The store whose newest generation supplies the heuristic (an empty store is
        bootstrapped first, as ``gmctl dream`` would).
    kind : {"forest", "kdtree"}
    seed : int
        Seeds the restarts of the post-optimisation.
    hooks : Hooks
        Told when an empty store is bootstrapped.

    Returns
    -------
    dict
        The realisation (joints, pose, errors, validity), the heuristic, its generation and reach.
    """
    contacts = parse_contact_record(record)
    positions = np.asarray(contacts.positions, dtype=float)
    normals = np.asarray(contacts.normals, dtype=float)
    object_name = contacts.object_name
    obj = load_object(object_name) if object_name is not None else None
    loaded = load_heuristic(Store(store_dir), kind, seed=seed, on_bootstrap=hooks.info)
    code = grasp_code(positions, normals)
    theta, reach = loaded.model.predict(code[None])
    realisation = realise_grasp(positions, normals, theta[0], obj, rng=np.random.default_rng(seed))
    return {
        "schema": IK_SCHEMA,
        **realisation.to_dict(),
        "joint_names": list(JOINT_NAMES),
        "object": object_name,
        "heuristic": kind,
        "generation": int(loaded.generation),
        "reach": float(reach[0]),
        "seed": int(seed),
        "code": [float(v) for v in code],
    }


__all__ = ["IK_HEURISTICS", "IK_SCHEMA", "solve_ik"]
