"""``gmctl quality``: Ferrari-Canny Q1 and the grasp code of one contact record."""

from __future__ import annotations

import click

from gmctl.cli.common import FiniteFloat, emit, read_json


def quality_record(record: dict, mu: float | None = None, edges: int | None = None) -> dict:
    """The ``gmctl.quality/1`` record of one contact record (the core of the command).

    Parameters
    ----------
    record : dict
        A contact record (``schemas/gmctl.contacts.v1.json``).
    mu : float, optional
        Overrides the record's ``mu`` (which overrides ``DEFAULT_MU``).
    edges : int, optional
        Friction cone edges, default ``DEFAULT_EDGES``.
    """
    from gmctl.grasp.code import contact_radius, grasp_code
    from gmctl.grasp.quality import DEFAULT_EDGES, DEFAULT_MU, ferrari_canny
    from gmctl.records.contacts import parse_contact_record

    contacts = parse_contact_record(record)
    mu = mu if mu is not None else (contacts.mu if contacts.mu is not None else DEFAULT_MU)
    edges = edges if edges is not None else DEFAULT_EDGES
    q1 = ferrari_canny(contacts.positions, contacts.normals, contacts.center, contacts.torque_scale,
                       mu=mu, edges=edges)
    return {
        "schema": "gmctl.quality/1",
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


@click.command()
@click.argument("source", metavar="[FILE|-]", default="-", required=False)
@click.option("--mu", type=FiniteFloat(low=0, low_open=True), default=None,
              help="Friction coefficient; overrides the record's mu (default 1.0).")
@click.option("--edges", type=click.IntRange(min=3), default=None,
              help="Edges per linearised friction cone (default 8).")
@click.option("--json", "as_json", is_flag=True, hidden=True,
              help="Accepted for symmetry with other commands; the output is always JSON.")
def command(source, mu, edges, as_json):
    """Ferrari-Canny Q1 and grasp code of three contacts, as one JSON record on stdout.

    Reads one contact record (FILE, or stdin for -): "positions" and "normals"
    (3 rows of x, y, z: c1 finger1, c2 thumb, c3 finger2; OUTWARD surface normals,
    metres), and either "object" (a built-in name or mesh path: its centre of mass
    and torque scale) or "center" [x, y, z]; optional "mu" and "torque_scale".
    Edge forces have unit normal component; torques are divided by the torque
    scale (the object's largest centre-of-mass-to-vertex distance). Q1 is 0 when
    the grasp is not force closure. Bad input exits 3 with one line on stderr.

    \b
    Examples:
      gmctl quality contacts.json
      echo '{"positions": [[0.035,0,0],[-0.0175,0.0303,0],[-0.0175,-0.0303,0]],
             "normals": [[1,0,0],[-0.5,0.866,0],[-0.5,-0.866,0]],
             "object": "ball"}' | gmctl quality --mu 0.5 | jq .q1
    """
    emit(quality_record(read_json(source, what="contact record"), mu=mu, edges=edges))
