"""Cache files: derived data (HFTS hierarchies ...) that can be rebuilt, so may be deleted at any time.

``cache/<key>.h5`` (schema ``gmctl.cache/1``) holds a dict of arrays under ``arrays/`` and a
JSON ``meta`` attribute. A damaged or foreign cache file is treated as missing (and rewritten
by the next put), never as an error.
"""

from __future__ import annotations

from typing import Callable

import h5py

import logging
from pathlib import Path

from gmctl.errors import InputError, StoreError
from gmctl.store.h5io import attr_json, attr_str, content_digest, dumps_attr, open_checked, read_arrays, \
    stamp, write_arrays
from gmctl.store.layout import CACHE_KEY, CACHE_SCHEMA, CHECKSUM_ATTRIBUTE

log = logging.getLogger(__name__)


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
        with open_checked(path, CACHE_SCHEMA) as h5:
            if attr_str(h5, CHECKSUM_ATTRIBUTE, path) != content_digest(h5):
                raise StoreError(f"{path}: checksum mismatch")
            if attr_str(h5, "key", path) != key:
                raise StoreError(f"{path}: written for another key")
            return CacheEntry(read_arrays(h5["arrays"]), attr_json(h5, "meta", path))
    except StoreError as exc:
        log.warning("ignoring cache file: %s", exc)
        return None
