"""``gmctl quality`` as a library call: Ferrari-Canny Q1 and the grasp code of one contact record."""

from __future__ import annotations

from gmctl.grasp.code import contact_radius, grasp_code
from gmctl.grasp.quality import DEFAULT_EDGES, DEFAULT_MU, ferrari_canny
from gmctl.objects.reference import ObjectLoader
from gmctl.records.contacts import parse_contact_record

QUALITY_SCHEMA = "gmctl.quality/1"


def quality_record(record: dict, mu: float | None = None, edges: int | None = None,
                   loader: ObjectLoader | None = None) -> dict:
    """The ``gmctl.quality/1`` record of one contact record.

    Parameters
    ----------
    record : dict
        A contact record (``schemas/gmctl.contacts.v1.json``).
    mu : float, optional
        Overrides the record's ``mu`` (which overrides ``DEFAULT_MU``).
    edges : int, optional
        Friction cone edges, default ``DEFAULT_EDGES``.
    loader : ObjectLoader, optional
        Loads the record's object (one for all records of an input: each mesh loaded once).

    Raises
    ------
    InputError
        A malformed contact record.
    """
    contacts = parse_contact_record(record, loader)
    mu = mu if mu is not None else (contacts.mu if contacts.mu is not None else DEFAULT_MU)
    edges = edges if edges is not None else DEFAULT_EDGES
    q1 = ferrari_canny(contacts.positions, contacts.normals, contacts.center, contacts.torque_scale,
                       mu=mu, edges=edges)
    return {
        "schema": QUALITY_SCHEMA,
        "q1": q1,
        "force_closure": bool(q1 > 0),
        "code": grasp_code(contacts.positions, contacts.normals).tolist(),
        "radius": float(contact_radius(contacts.positions, contacts.center)),
        "mu": float(mu),
        "edges": int(edges),
        "torque_scale": float(contacts.torque_scale),
        "center": contacts.center.tolist(),
        "object": contacts.object_name,
    }


__all__ = ["QUALITY_SCHEMA", "quality_record"]
