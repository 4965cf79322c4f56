"""Reading and writing gmctl HDF5 files: common attributes, content digest, refusal of foreign files.

Every store file carries ``schema``, ``gmctl_version``, ``created`` and ``content_sha256``
(see :mod:`gmctl.store.layout`). :func:`open_checked` is the one way files are opened for
reading: it refuses non-HDF5 files, foreign HDF5 files (no ``schema``), unknown schema
versions and files of the wrong kind with a :class:`~gmctl.errors.StoreError` naming the file
and what to do, and turns low-level read failures inside its block into the same error.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from gmctl import __version__
from gmctl.errors import GmctlError, InputError, StoreError
from gmctl.store.layout import CHECKSUM_ATTRIBUTE, KNOWN_SCHEMAS

#: Marks a dataset written from a numpy unicode array, so it is read back as one.
UNICODE_MARK = "gmctl_unicode"


def utc_now() -> str:
    """The current time as ISO 8601 UTC, e.g. ``2026-03-14T10:15:02.123456Z``."""
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


# ------------------------------------------------------------------ JSON attributes
def _plain(value: Any) -> Any:
    """``value`` with numpy types made plain and non-finite floats made None (JSON null)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def dumps_attr(value: Any) -> str:
    """JSON text for an attribute; NaN and infinities become null (strict JSON everywhere)."""
    try:
        return json.dumps(_plain(value), sort_keys=True, allow_nan=False)
    except TypeError as exc:
        raise InputError(f"cannot store {value!r} as JSON: {exc}") from None


def loads_attr(text: str, path: str | os.PathLike, name: str) -> Any:
    """Parse a JSON attribute; a broken one is store damage."""
    try:
        return json.loads(text)
    except (TypeError, json.JSONDecodeError) as exc:
        raise StoreError(f"{path}: attribute {name} is not valid JSON ({exc}); "
                         "the file is damaged, restore it or move it out of the store") from None


# ------------------------------------------------------------------ stamping
def stamp(h5: h5py.File, schema: str, attributes: dict) -> None:
    """Write the common attributes and ``attributes``, then the content digest.

    Call last in a ``fill`` function, after every dataset is written: the digest covers
    what is in the file.

    Parameters
    ----------
    h5 : h5py.File
        The file being written.
    schema : str
        Its versioned kind, e.g. ``gmctl.generation/1``.
    attributes : dict
        Further root attributes: str, int, float or small arrays.
    """
    h5.attrs["schema"] = schema
    h5.attrs["gmctl_version"] = __version__
    h5.attrs["created"] = utc_now()
    for name, value in attributes.items():
        h5.attrs[name] = value
    h5.flush()
    h5.attrs[CHECKSUM_ATTRIBUTE] = content_digest(h5)


# ------------------------------------------------------------------ digest
def _canonical_value(value: Any) -> bytes:
    """Bytes that identify an attribute value (type, shape and content)."""
    if isinstance(value, str):
        return b"str:" + value.encode("utf-8")
    if isinstance(value, bytes):
        return b"bytes:" + value
    array = np.asarray(value)
    if array.dtype.kind in "OSU":
        items = [v.decode("utf-8", "surrogateescape") if isinstance(v, bytes) else str(v)
                 for v in array.ravel().tolist()]
        return b"strs:" + repr(array.shape).encode() + _join_strings(items)
    return array.dtype.str.encode() + repr(array.shape).encode() + np.ascontiguousarray(array).tobytes()


def _join_strings(items: Any) -> bytes:
    parts = []
    for item in items:
        encoded = item.encode("utf-8", "surrogateescape")
        parts.append(len(encoded).to_bytes(8, "little") + encoded)
    return b"".join(parts)


def _dataset_bytes(ds: h5py.Dataset) -> tuple[str, bytes]:
    """(canonical dtype, canonical bytes) of a dataset's content."""
    if h5py.check_string_dtype(ds.dtype) is not None:
        values = ds.asstr()[()]
        items = np.asarray(values, dtype=object).ravel().tolist()
        return "vlen-str", _join_strings([str(v) for v in items])
    if ds.size == 0:
        return ds.dtype.str, b""
    return ds.dtype.str, np.ascontiguousarray(ds[()]).tobytes()


def content_digest(h5: h5py.File) -> str:
    """sha256 (hex) over every group and dataset, sorted by path, and every attribute but the digest.

    A dataset contributes its path, dtype, shape and bytes; a group its path; an attribute
    its owner's path, name and value. The root's ``content_sha256`` is left out, so the digest
    recorded in a file can be recomputed from it (``gmctl store verify``).
    """
    objects = {"/": h5}
    h5.visititems(lambda name, obj: objects.__setitem__("/" + name, obj))
    digest = hashlib.sha256()
    for path in sorted(objects):
        obj = objects[path]
        if isinstance(obj, h5py.Dataset):
            dtype, content = _dataset_bytes(obj)
            digest.update(b"D" + path.encode() + b"\0" + dtype.encode() + repr(obj.shape).encode())
            digest.update(len(content).to_bytes(8, "little"))
            digest.update(content)
        else:
            digest.update(b"G" + path.encode() + b"\0")
        for name in sorted(obj.attrs):
            if path == "/" and name == CHECKSUM_ATTRIBUTE:
                continue
            digest.update(b"A" + name.encode() + b"\0" + _canonical_value(obj.attrs[name]))
    return digest.hexdigest()


# ------------------------------------------------------------------ arrays in groups
def write_arrays(group: h5py.Group, arrays: dict, what: str) -> None:
    """Store a dict of arrays under ``group`` (keys with ``/`` become subgroups).

    Numeric and bool arrays are stored as they are; unicode string arrays as UTF-8 strings,
    read back as unicode. Object arrays are refused: nothing is pickled.
    """
    for key in sorted(arrays):
        if not isinstance(key, str) or not key or key.startswith("/"):
            raise InputError(f"{what}: array name {key!r} must be a non-empty relative name")
        value = np.asarray(arrays[key])
        if value.dtype.kind == "U":
            ds = group.create_dataset(key, data=value.astype(object), dtype=h5py.string_dtype("utf-8"))
            ds.attrs[UNICODE_MARK] = 1
        elif value.dtype.kind in "biufc":
            group.create_dataset(key, data=value)
        else:
            raise InputError(f"{what}: array {key!r} has dtype {value.dtype}, which cannot be stored "
                             "without pickling; use numeric or string arrays")


def read_arrays(group: h5py.Group) -> dict[str, np.ndarray]:
    """The arrays under ``group`` as a dict keyed by relative path (inverse of :func:`write_arrays`)."""
    arrays = {}

    def visit(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Dataset):
            arrays[name] = read_dataset(obj)

    group.visititems(visit)
    return arrays


def read_dataset(ds: h5py.Dataset) -> np.ndarray:
    """A dataset's content as numpy (strings as a unicode array)."""
    if h5py.check_string_dtype(ds.dtype) is not None:
        return np.asarray(ds.asstr()[()], dtype=object).astype(str)
    return ds[()]


def string_dataset(group: h5py.Group, name: str, values: Any) -> None:
    """A (n,) dataset of UTF-8 strings."""
    group.create_dataset(name, data=np.asarray(list(values), dtype=object),
                         dtype=h5py.string_dtype("utf-8"))


# ------------------------------------------------------------------ opening
def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def check_schema(h5: h5py.File, path: str | os.PathLike, expected: str | None) -> str:
    """The file's schema; refuse a foreign file, an unknown version or the wrong kind."""
    schema = h5.attrs.get("schema")
    if isinstance(schema, bytes):
        schema = schema.decode("utf-8", "replace")
    if schema is None:
        raise StoreError(f"{path} is not a gmctl file (no schema attribute); move it out of the store")
    schema = str(schema)
    family = schema.partition("/")[0]
    known = KNOWN_SCHEMAS.get(family)
    if known is None:
        raise StoreError(f"{path} has schema {schema!r}, which is not a gmctl store file; "
                         "move it out of the store")
    if schema != known:
        raise StoreError(f"{path} has schema {schema}, which gmctl {__version__} does not read "
                         f"(it reads {known}); upgrade gmctl or move the file out of the store")
    if expected is not None and schema != expected:
        raise StoreError(f"{path} is a {schema} file where a {expected} file belongs; "
                         "move it to its folder or out of the store")
    return schema


#: The files whose digest this process has recomputed and found right, each as its bytes on disk
#: (device, inode, size, mtime and ctime of the open file: any write to it changes its ctime) with
#: the digest it records. Store files are never changed in place (a writer renames a new file over
#: the old), so a file read again is not hashed again; ``gmctl store verify`` always hashes.
_VERIFIED: dict[tuple, None] = {}
_VERIFIED_MAX = 4096


def _disk_identity(h5: h5py.File) -> tuple | None:
    """What identifies the open file's bytes on disk, or None if its driver has no descriptor."""
    try:
        info = os.fstat(h5.id.get_vfd_handle())
    except (OSError, TypeError, ValueError, RuntimeError, NotImplementedError):
        return None
    return (info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns, info.st_ctime_ns)


def check_digest(h5: h5py.File, path: str | os.PathLike) -> None:
    """Recompute the file's content digest (once per process and file); a mismatch is damage (``StoreError``)."""
    recorded = h5.attrs.get(CHECKSUM_ATTRIBUTE)
    if isinstance(recorded, bytes):
        recorded = recorded.decode("utf-8", "replace")
    identity = _disk_identity(h5)
    key = None if identity is None or not recorded else (*identity, str(recorded))
    if key is not None and key in _VERIFIED:
        return
    if not recorded or content_digest(h5) != str(recorded):
        raise StoreError(f"{path} fails its checksum (content_sha256): the file is damaged; "
                         "run gmctl store verify, then restore it or move it out of the store")
    if key is not None:
        if len(_VERIFIED) >= _VERIFIED_MAX:
            _VERIFIED.pop(next(iter(_VERIFIED)))  # the oldest
        _VERIFIED[key] = None


@contextmanager
def open_checked(path: str | os.PathLike, expected: str | None = None, verify: bool = False) -> Iterator[h5py.File]:
    """Open a store file read-only after checking it is a gmctl file of the ``expected`` schema.

    Yields the open ``h5py.File``. Any low-level failure while reading inside the block
    (a damaged file) becomes a ``StoreError`` naming the file. With ``verify`` the content
    digest is recomputed first: whatever uses a file's arrays checks them so.

    Raises
    ------
    StoreError
        Not HDF5, truncated or damaged, no ``schema`` attribute, unknown version, wrong kind.
    """
    path = Path(path)
    if not path.is_file():
        raise StoreError(f"{path} does not exist; it was moved or deleted while gmctl read the store")
    if not h5py.is_hdf5(path):
        raise StoreError(f"{path} is not an HDF5 file; move it out of the store")
    try:
        # locking=False: readers never wait for (or block) anyone; store files are immutable
        h5 = h5py.File(path, "r", locking=False)
    except OSError as exc:
        raise StoreError(f"{path} is damaged and cannot be opened ({_one_line(exc)}); "
                         "restore it or move it out of the store") from None
    try:
        check_schema(h5, path, expected)
        if verify:
            check_digest(h5, path)
        yield h5
    except GmctlError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError, TypeError) as exc:
        raise StoreError(f"{path} is damaged ({_one_line(exc)}); restore it or move it out of the store") \
            from None
    finally:
        try:
            h5.close()
        except Exception:  # noqa: BLE001 - closing a damaged file may fail again; the error is raised above
            pass


def attr_str(h5: h5py.File, name: str, path: str | os.PathLike) -> str:
    """A required string attribute."""
    if name not in h5.attrs:
        raise StoreError(f"{path} lacks attribute {name}; the file is damaged, restore it or move it out")
    value = h5.attrs[name]
    return value.decode("utf-8") if isinstance(value, bytes) else str(value)


def attr_int(h5: h5py.File, name: str, path: str | os.PathLike) -> int:
    """A required integer attribute."""
    if name not in h5.attrs:
        raise StoreError(f"{path} lacks attribute {name}; the file is damaged, restore it or move it out")
    try:
        return int(h5.attrs[name])
    except (TypeError, ValueError):
        raise StoreError(f"{path}: attribute {name} is not an integer; the file is damaged") from None


def attr_json(h5: h5py.File, name: str, path: str | os.PathLike) -> Any:
    """A required JSON attribute, parsed."""
    return loads_attr(attr_str(h5, name, path), path, name)
