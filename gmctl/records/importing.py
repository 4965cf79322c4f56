"""Experiences made elsewhere (e.g. on a real robot) as records, checked and completed for the store.

A record (schema ``gmctl.experience/1``) needs ``joints`` (7 numbers) and ``object`` (a built-in
name or a mesh path); gmctl's own grasp and outcome records are read too (:func:`as_experience`),
so ``gmctl execute --no-record | gmctl experience add --store OTHER`` copies experiences. The rest
is computed or optional:

- ``code``: always computed, from the forward kinematics of the joints (fingertip points and
  pad normals, Eq. 1).
- ``r`` (centre of mass to the contacts' centroid): from ``pose`` (4x4 hand pose in the object
  frame: the fingertips are moved into the object frame), else from ``positions`` (3x3 contacts
  in the object frame), else the given ``r``, else NaN (such experiences are not used by R*).
- ``quality`` (Q1), ``generation``, ``seed``: optional (NaN, -1, -1).
- ``mesh_hash``: taken from the loaded object; a given one must match it.

Any bad record rejects the whole batch, naming its line.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import jsonschema
import numpy as np

from gmctl.errors import InputError
from gmctl.grasp.code import contact_radius, grasp_code
from gmctl.hand.kinematics import forward_kinematics
from gmctl.hand.model import validate_joints
from gmctl.objects import load_object
from gmctl.objects.reference import BUILTIN_SOURCE, parse_reference
from gmctl.rotations import check_pose
from gmctl.schemas import load_schema
from gmctl.store.experiences import ExperienceBatch

RECORD_SCHEMA = "gmctl.experience/1"
#: How far a pose's rotation part may be from orthonormal.
ROTATION_TOL = 1e-4


def _schema_message(error: Any) -> str:
    where = "/".join(str(p) for p in error.absolute_path)
    text = " ".join(str(error.message).split())
    if len(text) > 160:
        text = text[:157] + "..."
    return f"{where}: {text}" if where else text


#: gmctl's own records that ``experience add`` reads as experiences, and the field saying each
#: one is an experience worth keeping (a valid plan, a successful execution).
KEPT_IF = {"gmctl.grasp/1": "valid", "gmctl.outcome/1": "success"}


def as_experience(record: dict) -> dict | None:
    """An experience record (``gmctl.experience/1``) from a grasp or outcome record, or as it is.

    Returns None for a grasp record that is not valid and an outcome that did not succeed:
    those are not experiences. Other records are returned unchanged (and checked later).

    Raises
    ------
    InputError
        A grasp or outcome record whose object field cannot be read.
    """
    schema = record.get("schema") if isinstance(record, dict) else None
    if schema not in KEPT_IF:
        return record
    if record.get(KEPT_IF[schema]) is not True:
        return None
    if record.get("object") is None:
        raise InputError(f"a {schema} record needs its object to be an experience")
    ref = parse_reference(record["object"])
    experience = {"schema": RECORD_SCHEMA, "joints": record.get("joints"),
                  "object": ref["name"] if ref["source"] in (None, BUILTIN_SOURCE) else ref["source"]}
    if ref["scale"] is not None:
        experience["scale"] = ref["scale"]
    if ref["mesh_hash"] is not None:
        experience["mesh_hash"] = ref["mesh_hash"]
    for name in ("pose", "positions", "r", "quality", "generation", "seed"):
        if record.get(name) is not None:
            experience[name] = record[name]
    return experience


def experience_records(records: Any) -> tuple[list[tuple[int, dict]], int]:
    """``(line, record)`` pairs with gmctl's own records turned into experiences.

    Returns
    -------
    kept : list of (int, dict)
    skipped : int
        Grasp records that were not valid and outcomes that did not succeed.
    """
    kept, skipped = [], 0
    for line, record in records:
        try:
            experience = as_experience(record)
        except InputError as exc:
            raise InputError(f"line {line}: {exc}") from None
        if experience is None:
            skipped += 1
        else:
            kept.append((line, experience))
    return kept, skipped


def records_to_batch(records: Any) -> ExperienceBatch:
    """Check and complete import records into one batch (all or nothing).

    Parameters
    ----------
    records : iterable of (int, dict)
        ``(line_number, record)`` pairs, as ``gmctl.cli.common.iter_ndjson`` yields them.

    Returns
    -------
    ExperienceBatch
        With ``source`` "import"; possibly empty.

    Raises
    ------
    InputError
        ``line N: ...`` for the first bad record (schema, joint limits, unknown object,
        mismatched mesh_hash, bad pose).
    """
    validator = jsonschema.Draft202012Validator(load_schema(RECORD_SCHEMA))
    objects = {}
    rows: dict[str, list] = {"joints": [], "object": [], "mesh_hash": [], "r": [], "quality": [],
                             "generation": [], "seed": []}
    centres: list = []
    pose_rows: list = []
    position_rows: list = []
    for line, record in records:
        try:
            errors = sorted(validator.iter_errors(record), key=lambda e: list(e.absolute_path))
            if errors:
                raise InputError(_schema_message(errors[0]))
            joints = validate_joints(record["joints"])
            key = (record["object"], float(record.get("scale", 1.0)))
            if key not in objects:
                objects[key] = load_object(key[0], scale=key[1])
            obj = objects[key]
            if "mesh_hash" in record and record["mesh_hash"] != obj.mesh_hash:
                raise InputError(f"mesh_hash {record['mesh_hash'][:12]}... does not match object "
                                 f"{record['object']!r} (mesh_hash {obj.mesh_hash[:12]}...); "
                                 "the experience was made on another mesh")
            pose = check_pose(record["pose"], tolerance=ROTATION_TOL) if "pose" in record else None
        except InputError as exc:
            raise InputError(f"line {line}: {exc}") from None
        rows["joints"].append(joints)
        rows["object"].append(obj.name)
        rows["mesh_hash"].append(obj.mesh_hash)
        rows["quality"].append(np.nan if record.get("quality") is None else float(record["quality"]))
        rows["generation"].append(int(record.get("generation", -1)))
        rows["seed"].append(int(record.get("seed", -1)))
        rows["r"].append(np.nan if record.get("r") is None else float(record["r"]))
        pose_rows.append(pose)
        position_rows.append(np.asarray(record["positions"], dtype=float) if "positions" in record else None)
        centres.append(obj.center_mass)
    n = len(rows["joints"])
    if n == 0:
        return ExperienceBatch.from_arrays({"joints": np.zeros((0, 7)), "object": np.zeros(0, dtype=str)},
                                           source="import")
    joints = np.stack(rows["joints"])
    positions, normals = forward_kinematics(joints)  # (n, 3, 3) fingertips in the palm frame
    code = grasp_code(positions, normals)
    r = np.array(rows["r"], dtype=float)
    for i in range(n):
        if pose_rows[i] is not None:
            in_object = positions[i] @ pose_rows[i][:3, :3].T + pose_rows[i][:3, 3]
            r[i] = float(contact_radius(in_object, centres[i]))
        elif position_rows[i] is not None:
            r[i] = float(contact_radius(position_rows[i], centres[i]))
    return ExperienceBatch.from_arrays({**{k: v for k, v in rows.items() if k not in ("joints", "r")},
                                        "joints": joints, "r": r, "code": code}, source="import")


def summarise(batch: ExperienceBatch) -> dict:
    """Experiences per object and how many have a known r."""
    return {"objects": dict(sorted(Counter(batch.object.tolist()).items())),
            "r_known": int(np.isfinite(batch.r).sum())}
