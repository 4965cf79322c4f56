"""Experience batches: immutable files of successful grasps (M_E pending, M_E* all).

Each writing process writes its own batch file (schema ``gmctl.experiences/1``) under a
unique name (UTC time, pid, random suffix), so any number of ``gmctl execute`` or
``gmctl experience add`` processes can record at once, without a lock, and lose nothing.
"""

from __future__ import annotations

import os
import secrets
import socket
from dataclasses import dataclass, fields
from datetime import datetime, timezone
from typing import Any, Callable

import h5py
import numpy as np

from gmctl.errors import InputError
from gmctl.store.h5io import open_checked, read_dataset, stamp, string_dataset
from gmctl.store.layout import EXPERIENCE_SOURCES, EXPERIENCES_SCHEMA

N_JOINTS = 7
CODE_SIZE = 6


@dataclass
class ExperienceBatch:
    """A batch of experiences, one row per grasp.

    Attributes
    ----------
    joints : ndarray, shape (n, 7)
        Hand configuration of the grasp (rad).
    object : ndarray of str, shape (n,)
        Object name.
    mesh_hash : ndarray of str, shape (n,)
        sha256 of the object's mesh.
    r : ndarray, shape (n,)
        Distance between the object's centre of mass and the contacts' centroid (m); NaN if unknown.
    code : ndarray, shape (n, 6)
        Grasp code of the fingertips (Eq. 1).
    quality : ndarray, shape (n,)
        Ferrari-Canny Q1; NaN if unknown.
    source : ndarray of str, shape (n,)
        "simulation" or "import".
    generation : ndarray of int, shape (n,)
        The generation whose heuristic planned it, -1 if none.
    seed : ndarray of int, shape (n,)
        The seed of the planning run, -1 if none.
    """

    joints: np.ndarray
    object: np.ndarray
    mesh_hash: np.ndarray
    r: np.ndarray
    code: np.ndarray
    quality: np.ndarray
    source: np.ndarray
    generation: np.ndarray
    seed: np.ndarray

    def __len__(self) -> int:
        return int(np.asarray(self.joints).shape[0])

    @classmethod
    def from_arrays(cls, arrays: dict, source: str = "simulation") -> "ExperienceBatch":
        """A checked batch from a dict of arrays.

        ``joints`` and ``object`` are required (one object name may stand for all rows);
        the others default: ``mesh_hash`` to "", ``r`` and ``quality`` to NaN, ``generation``
        and ``seed`` to -1, ``source`` to the ``source`` argument. ``code`` is required when
        there are rows.

        Raises
        ------
        InputError
            A missing field, a wrong shape or an unknown source.
        """
        unknown = set(arrays) - {f.name for f in fields(cls)}
        if unknown:
            raise InputError(f"experiences: unknown field(s) {', '.join(sorted(unknown))}")
        if "joints" not in arrays:
            raise InputError("experiences: the field joints (n, 7) is required")
        joints = np.asarray(arrays["joints"], dtype=np.float64)
        if joints.ndim == 1 and joints.shape[0] == N_JOINTS:
            joints = joints[None, :]
        if joints.ndim != 2 or joints.shape[1] != N_JOINTS:
            raise InputError(f"experiences: joints has shape {joints.shape}, expected (n, 7)")
        n = joints.shape[0]
        if not np.all(np.isfinite(joints)):
            raise InputError("experiences: joints must be finite numbers")

        def strings(name: str, default: Any) -> np.ndarray:
            value = arrays.get(name, default)
            if value is None:
                raise InputError(f"experiences: the field {name} is required")
            value = np.asarray(value, dtype=object)
            if value.ndim == 0:
                value = np.full(n, value.item(), dtype=object)
            if value.shape != (n,):
                raise InputError(f"experiences: {name} has shape {value.shape}, expected ({n},)")
            return np.array([str(v) for v in value], dtype=str) if n else np.zeros(0, dtype=str)

        def numbers(name: str, default: Any, shape: Any, dtype: Any) -> np.ndarray:
            value = arrays.get(name, default)
            if value is None:
                raise InputError(f"experiences: the field {name} {('(n, %d)' % shape) if shape else '(n,)'} "
                                 "is required")
            value = np.asarray(value, dtype=dtype)
            wanted = (n, shape) if shape else (n,)
            if value.ndim == 0 and not shape:
                value = np.full(n, value, dtype=dtype)
            if value.shape != wanted:
                raise InputError(f"experiences: {name} has shape {value.shape}, expected {wanted}")
            return value

        object_names = strings("object", None)
        if n and np.any(np.char.str_len(object_names) == 0):
            raise InputError("experiences: object names must not be empty")
        source_names = strings("source", source)
        bad = sorted(set(source_names.tolist()) - set(EXPERIENCE_SOURCES))
        if bad:
            raise InputError(f"experiences: source {bad[0]!r} is not one of {', '.join(EXPERIENCE_SOURCES)}")
        code = numbers("code", None if n else np.zeros((0, CODE_SIZE)), CODE_SIZE, np.float64)
        return cls(joints=joints, object=object_names, mesh_hash=strings("mesh_hash", ""),
                   r=numbers("r", np.nan, 0, np.float64), code=code,
                   quality=numbers("quality", np.nan, 0, np.float64), source=source_names,
                   generation=numbers("generation", -1, 0, np.int64),
                   seed=numbers("seed", -1, 0, np.int64))

    def to_arrays(self) -> dict:
        """The fields as a dict of arrays."""
        return {f.name: getattr(self, f.name) for f in fields(ExperienceBatch)}


@dataclass
class Experiences(ExperienceBatch):
    """Experiences of several batches, concatenated in batch-name (time) order.

    Attributes
    ----------
    batch : ndarray of str, shape (n,)
        The batch each row came from.
    """

    batch: np.ndarray | None = None

    @classmethod
    def empty(cls) -> "Experiences":
        """No experiences (every array with zero rows)."""
        return cls.concatenate([], [])

    @classmethod
    def concatenate(cls, batches: list, names: list) -> "Experiences":
        """Rows of ``batches`` (ExperienceBatch) after one another, labelled with ``names``."""
        columns = {}
        for f in fields(ExperienceBatch):
            parts = [np.asarray(getattr(b, f.name)) for b in batches]
            if parts:
                columns[f.name] = np.concatenate(parts, axis=0)
            else:
                columns[f.name] = _EMPTY[f.name]()
        label = np.array([name for b, name in zip(batches, names, strict=True) for _ in range(len(b))], dtype=str) \
            if batches else np.zeros(0, dtype=str)
        return cls(batch=label.astype(str), **columns)


    def select(self, keep: np.ndarray) -> "Experiences":
        """The rows where ``keep`` (bool, shape (n,)) is true."""
        keep = np.asarray(keep, dtype=bool)
        return Experiences(**{f.name: np.asarray(getattr(self, f.name))[keep] for f in fields(self)})

    def identity(self) -> list:
        """One hashable key per row: the object's mesh and the joints to 1e-9 rad.

        Two rows with the same key are the same experience (the same grasp of the same mesh,
        recorded twice, e.g. by running the same ``plan | execute`` twice).
        """
        joints = np.round(np.asarray(self.joints, dtype=np.float64), 9) + 0.0  # -0.0 and 0.0 alike
        return [(str(h), row.tobytes()) for h, row in zip(self.mesh_hash, joints, strict=True)]

    def first_occurrences(self, seen: "Experiences | None" = None) -> np.ndarray:
        """bool (n,): rows that repeat neither an earlier row nor a row of ``seen``."""
        known = set(seen.identity()) if seen is not None else set()
        keep = np.zeros(len(self), dtype=bool)
        for i, key in enumerate(self.identity()):
            keep[i] = key not in known
            known.add(key)
        return keep


_EMPTY = {
    "joints": lambda: np.zeros((0, N_JOINTS)), "object": lambda: np.zeros(0, dtype=str),
    "mesh_hash": lambda: np.zeros(0, dtype=str), "r": lambda: np.zeros(0),
    "code": lambda: np.zeros((0, CODE_SIZE)), "quality": lambda: np.zeros(0),
    "source": lambda: np.zeros(0, dtype=str), "generation": lambda: np.zeros(0, dtype=np.int64),
    "seed": lambda: np.zeros(0, dtype=np.int64),
}


def new_batch_name() -> str:
    """A unique batch name: UTC time with microseconds, pid and a random suffix."""
    now = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")
    return f"{now}-{os.getpid()}-{secrets.token_hex(4)}"


def fill_batch(batch: ExperienceBatch) -> Callable[[h5py.Group], None]:
    """The ``fill(h5)`` function that writes a checked batch."""

    def fill(h5: h5py.Group) -> None:
        h5.create_dataset("joints", data=batch.joints)
        string_dataset(h5, "object", batch.object)
        string_dataset(h5, "mesh_hash", batch.mesh_hash)
        h5.create_dataset("r", data=batch.r)
        h5.create_dataset("code", data=batch.code)
        h5.create_dataset("quality", data=batch.quality)
        string_dataset(h5, "source", batch.source)
        h5.create_dataset("generation", data=batch.generation)
        h5.create_dataset("seed", data=batch.seed)
        stamp(h5, EXPERIENCES_SCHEMA, {"count": np.int64(len(batch)), "pid": np.int64(os.getpid()),
                                       "host": socket.gethostname()})

    return fill


def read_batch(path: str | os.PathLike) -> ExperienceBatch:
    """Read one batch file (refuses foreign or unknown files)."""
    with open_checked(path, EXPERIENCES_SCHEMA, verify=True) as h5:
        arrays = {f.name: read_dataset(h5[f.name]) for f in fields(ExperienceBatch)}
    return ExperienceBatch(**arrays)
