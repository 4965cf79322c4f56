"""A contact record (JSON, ``schemas/gmctl.contacts.v1.json``) parsed into arrays.

Shared by ``gmctl quality`` and ``gmctl ik``. The record::

    {"schema": "gmctl.contacts/1",                       (optional)
     "positions": [[x, y, z], [x, y, z], [x, y, z]],     c1 finger1, c2 thumb, c3 finger2 (m)
     "normals":   [[x, y, z], [x, y, z], [x, y, z]],     OUTWARD surface normals (normalised here)
     "object": "box"            or    "center": [x, y, z],   exactly one of the two
               (or the object reference {name, mesh_hash, source, scale} of a grasp record)
     "mu": 1.0,                                          optional friction coefficient
     "torque_scale": 0.08}                               optional L (m)

With ``object``, the centre of mass and the torque scale come from
``gmctl.objects.load_object(NAME)`` (a built-in name or a mesh path); a ``torque_scale``
in the record overrides the object's. With ``center`` only, the torque scale is the
record's ``torque_scale``, else the largest distance from the centre to a contact
(an approximation of the object's largest centre-to-vertex distance, which is unknown
without a mesh). Other fields (such as ``schema``) are ignored, so richer records that
carry these fields can be read too: a grasp record of ``gmctl plan`` or an outcome of
``gmctl execute`` (its reached contacts) is a contact record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gmctl.errors import InputError
from gmctl.objects.reference import ObjectLoader
from gmctl.tolerances import NORMAL_MIN_NORM

if TYPE_CHECKING:  # annotations only
    from gmctl.objects import GraspObject

#: Name of the record schema (``schemas/gmctl.contacts.v1.json``).
SCHEMA = "gmctl.contacts/1"


@dataclass(frozen=True)
class ContactRecord:
    """Three contacts and what Q1 needs besides them.

    Attributes
    ----------
    positions : ndarray, shape (3, 3)
        Rows c1 (finger1), c2 (thumb), c3 (finger2), object frame (m).
    normals : ndarray, shape (3, 3)
        Outward unit surface normals, same rows.
    center : ndarray, shape (3,)
        Centre of mass (m).
    torque_scale : float
        L (m) that torques are divided by in Q1.
    mu : float or None
        Friction coefficient from the record, None when it gave none.
    grasp_object : GraspObject or None
        The object it names, loaded as the record gives it (a mesh file with its scale, checked
        against its hash); None with a ``center``.
    """

    positions: np.ndarray
    normals: np.ndarray
    center: np.ndarray
    torque_scale: float
    mu: float | None = None
    grasp_object: GraspObject | None = None

    @property
    def object_name(self) -> str | None:
        """The named object's name, None when the record gave a ``center``."""
        return None if self.grasp_object is None else self.grasp_object.name


def _number(value: object, where: str) -> float:
    # bool is an int in Python but never a coordinate.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{where} must be finite, got {value}")
    return value


def _vector(value: object, name: str) -> np.ndarray:
    if not isinstance(value, list):
        raise InputError(f"{name} must be 3 numbers, got {type(value).__name__}")
    if len(value) != 3:
        raise InputError(f"{name} must be 3 numbers, got {len(value)}")
    return np.array([_number(v, f"{name}[{i}]") for i, v in enumerate(value)])


def _rows(record: dict, name: str) -> np.ndarray:
    if name not in record:
        raise InputError(f"contact record has no '{name}': give 3 rows of 3 numbers "
                         "(c1 finger1, c2 thumb, c3 finger2)")
    value = record[name]
    if not isinstance(value, list):
        raise InputError(f"{name} must be 3 rows of 3 numbers, got {type(value).__name__}")
    if len(value) != 3:
        raise InputError(f"{name} must be 3 rows of 3 numbers, got {len(value)} rows")
    for index, row in enumerate(value):
        if not isinstance(row, list) or len(row) != 3:
            got = f"{len(row)} numbers" if isinstance(row, list) else type(row).__name__
            raise InputError(f"{name} must be 3 rows of 3 numbers, row {index} has {got}")
    return np.array([[_number(v, f"{name}[{i}][{j}]") for j, v in enumerate(row)]
                     for i, row in enumerate(value)])


def _positive(record: dict, name: str) -> float | None:
    if record.get(name) is None:
        return None
    value = _number(record[name], name)
    if value <= 0:
        raise InputError(f"{name} must be positive, got {value}")
    return value


def parse_contact_record(record: dict, loader: ObjectLoader | None = None) -> ContactRecord:
    """Check a contact record and turn it into arrays (format in the module docstring).

    Parameters
    ----------
    record : dict
        The decoded JSON object.
    loader : ObjectLoader, optional
        Loads the record's object; share one across the records of an input, so that each mesh
        is loaded once (default: a new one).

    Returns
    -------
    ContactRecord

    Raises
    ------
    InputError
        One line naming the problem: a missing field, wrong shapes, a non-number, a
        non-finite value, a zero-length normal, mu <= 0, torque_scale <= 0, both or
        neither of ``object`` and ``center``, an object that cannot be loaded.
    """
    if not isinstance(record, dict):
        raise InputError(f"a contact record must be a JSON object, got {type(record).__name__}")
    positions = _rows(record, "positions")
    normals = _rows(record, "normals")
    lengths = np.linalg.norm(normals, axis=1)
    for index, length in enumerate(lengths):
        if length < NORMAL_MIN_NORM:
            raise InputError(f"normals row {index} has zero length; give outward surface normals")
    normals = normals / lengths[:, None]
    mu = _positive(record, "mu")
    torque_scale = _positive(record, "torque_scale")

    has_object = record.get("object") is not None
    has_center = record.get("center") is not None
    if has_object == has_center:
        which = "both" if has_object else "neither"
        raise InputError(f"contact record has {which} of 'object' and 'center': give exactly one "
                         "(an object name for its centre of mass, or a centre [x, y, z])")
    grasp_object = None
    if has_object:
        # a name or path, or the object reference of a grasp or outcome record
        grasp_object = (loader or ObjectLoader()).load(record["object"])
        center = np.asarray(grasp_object.center_mass, dtype=float)
        if torque_scale is None:
            torque_scale = float(grasp_object.torque_scale)
    else:
        center = _vector(record["center"], "center")
        if torque_scale is None:
            torque_scale = float(np.linalg.norm(positions - center, axis=1).max())
            if torque_scale <= 0:
                raise InputError("all contacts lie at the centre, so no torque scale follows; "
                                 "give torque_scale")
    return ContactRecord(positions=positions, normals=normals, center=center,
                         torque_scale=torque_scale, mu=mu, grasp_object=grasp_object)
