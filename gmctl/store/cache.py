"""Cache files: derived data (HFTS hierarchies ...) that can be rebuilt, so may be deleted at any time.

``cache/<key>.h5`` (schema ``gmctl.cache/1``) holds a dict of arrays under ``arrays/`` and a
JSON ``meta`` attribute. A damaged or foreign cache file is treated as missing (and rewritten
by the next put), never as an error.

A key names everything its entry depends on (a mesh's content hash, the settings, the format,
a generation file's checksum), so stores may share entries: the folder named by ``GMCTL_CACHE``
(:class:`SharedCache`, like DVC's shared cache) holds the same files for every store.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Callable

import h5py

from gmctl.errors import InputError, StoreError
from gmctl.store.atomic import write_h5_atomic
from gmctl.store.h5io import (
    attr_json,
    attr_str,
    dumps_attr,
    open_checked,
    read_arrays,
    stamp,
    write_arrays,
)
from gmctl.store.layout import CACHE_KEY, CACHE_SCHEMA

log = logging.getLogger(__name__)

#: The environment variable naming the cache folder shared by stores.
SHARED_CACHE_ENV = "GMCTL_CACHE"


class CacheEntry(dict):
    """The arrays of a cache file (a dict of str -> ndarray), with its ``meta`` dict."""

    def __init__(self, arrays: dict, meta: dict):
        super().__init__(arrays)
        self.meta = meta


def check_key(key: str) -> str:
    """A cache key usable as a file name (letters, digits, '.', '_', '-')."""
    if not isinstance(key, str) or not CACHE_KEY.match(key):
        raise InputError(f"cache key {key!r} must be 1-201 letters, digits, '.', '_' or '-' "
                         "starting with a letter or digit")
    return key


def fill_cache(key: str, arrays: dict, meta: dict) -> Callable[[h5py.Group], None]:
    """The ``fill(h5)`` function of a cache file."""

    def fill(h5: h5py.Group) -> None:
        write_arrays(h5.require_group("arrays"), arrays, f"cache {key}")
        stamp(h5, CACHE_SCHEMA, {"key": key, "meta": dumps_attr(meta or {})})

    return fill


def read_cache(path: Path, key: str) -> CacheEntry | None:
    """The entry in ``path``, or None when it is missing, damaged, foreign or for another key."""
    if not path.is_file():
        return None
    try:
        with open_checked(path, CACHE_SCHEMA, verify=True) as h5:
            if attr_str(h5, "key", path) != key:
                raise StoreError(f"{path}: written for another key")
            return CacheEntry(read_arrays(h5["arrays"]), attr_json(h5, "meta", path))
    except StoreError as exc:
        log.warning("ignoring cache file: %s", exc)
        return None


class SharedCache:
    """A folder of cache files (``<key>.h5``) that several stores read and fill.

    A store looks here when its own ``cache/`` misses and keeps a copy of what it finds, so each
    store stays complete on its own; what a store computes goes to both. Entries are checked
    like the store's (checksum, key) and anything damaged counts as a miss. Nothing is read or
    written through a symbolic link: the folder and its files must be real.

    Parameters
    ----------
    root : path-like
        The folder, created on the first write.
    """

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def __repr__(self):
        return f"SharedCache({str(self.root)!r})"

    @classmethod
    def from_environment(cls) -> "SharedCache | None":
        """The cache named by ``GMCTL_CACHE``; None when it is unset or empty."""
        folder = os.environ.get(SHARED_CACHE_ENV, "")
        return cls(folder) if folder else None

    def path(self, key: str) -> Path:
        return self.root / f"{check_key(key)}.h5"

    def get(self, key: str) -> CacheEntry | None:
        """The entry of ``key``, None when missing, damaged or behind a link."""
        path = self.path(key)
        if self.root.is_symlink() or path.is_symlink():
            return None
        return read_cache(path, key)

    def put(self, key: str, arrays: dict, meta: dict) -> Path:
        """Write the entry of ``key`` atomically, replacing what was there.

        Raises
        ------
        StoreError, InputError
            The folder or the file is a link or not what it should be, or the folder cannot be
            written; the message names ``GMCTL_CACHE``.
        """
        where = f"{SHARED_CACHE_ENV}={self.root}"
        if self.root.is_symlink():
            raise StoreError(f"{where} is a symbolic link, and gmctl never writes through one: name the folder itself")
        if self.root.exists() and not self.root.is_dir():
            raise StoreError(f"{where} is a file, not a folder: name a folder, or unset {SHARED_CACHE_ENV}")
        try:
            return write_h5_atomic(self.path(key), fill_cache(key, arrays, meta), overwrite=True)
        except (StoreError, InputError) as exc:
            raise type(exc)(f"{where}: {exc}") from None
