"""The ``Store``: one folder of immutable HDF5 files, the memory of gmctl.

Readers take no lock and never see a half-written file (every file is written to a
``.tmp-*`` name and renamed; readers ignore those). Dreaming and training hold the writer
lock (``Store.lock``) while they write generations and R* models; experience writers need
no lock, since each writes its own batch file.
"""

from __future__ import annotations

import logging
import os
import re
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from gmctl.errors import InputError, StoreError
from gmctl.store.atomic import write_h5_atomic
from gmctl.store.cache import CacheEntry, SharedCache, check_key, fill_cache, read_cache
from gmctl.store.evaluations import EvaluationFile, evaluation_file_name, fill_evaluation, read_evaluation
from gmctl.store.experiences import ExperienceBatch, Experiences, fill_batch, new_batch_name, read_batch
from gmctl.store.generations import Generation, GenerationData, GenerationInfo, fill_generation, read_info
from gmctl.store.layout import (
    BATCH_NAME,
    CACHE_DIR,
    EVALUATION_NAME,
    EVALUATIONS_DIR,
    EXPERIENCES_DIR,
    GENERATION_NAME,
    GENERATIONS_DIR,
    LOCK_NAME,
    RSTAR_DIR,
    RSTAR_NAME,
    generation_file_name,
    is_temporary,
    rstar_file_name,
)
from gmctl.store.lock import WriterLock
from gmctl.store.rstar import RStarModel, fill_rstar, read_rstar
from gmctl.store.verify import VerifyReport, verify_store

logger = logging.getLogger("gmctl.store")

#: Shared caches (their folders) this process could not write to and has said so.
_UNWRITABLE_SHARED: set[str] = set()

#: Attempts at a fresh name when a concurrent writer took the one chosen.
NAME_ATTEMPTS = 20
_TEMP_PID = re.compile(r"\.(\d+)\.[0-9a-f]{8}$")


class Store:
    """A gmctl store folder (created on the first write).

    Parameters
    ----------
    path : path-like
        The store folder, e.g. ``./store``. Paths in messages are shown as given.
    shared_cache : SharedCache, optional
        Where the cache looks after the store's own (default: ``GMCTL_CACHE`` if set).

    Raises
    ------
    StoreError
        ``path`` exists and is not a folder.
    """

    def __init__(self, path: str | os.PathLike = "store", shared_cache: SharedCache | None = None):
        self.root = Path(path)
        self.shared_cache = shared_cache if shared_cache is not None else SharedCache.from_environment()
        if self.root.exists() and not self.root.is_dir():
            raise StoreError(f"{self.root} is a file, not a store folder; pass --store DIR")
        self._lock = WriterLock(self.root / LOCK_NAME)

    def __repr__(self):
        return f"Store({str(self.root)!r})"

    @property
    def path(self) -> Path:
        """The store folder (as given)."""
        return self.root

    @property
    def lock_path(self) -> Path:
        return self.root / LOCK_NAME

    def _folder(self, folder: str) -> Path | None:
        """``STORE/folder`` when it exists as a real folder, None when it does not exist yet.

        Raises
        ------
        StoreError
            A symbolic link or a file stands where the folder belongs.
        """
        directory = self.root / folder
        if directory.is_symlink():
            raise StoreError(f"{directory} is a symbolic link; gmctl never reads or writes through links "
                             "in the store: replace it with a folder (gmctl store verify)")
        if not directory.exists():
            return None
        if not directory.is_dir():
            raise StoreError(f"{directory} is a file where gmctl needs a folder; move it out of the store "
                             "(gmctl store verify lists what is wrong)")
        return directory

    def _files(self, folder: str, pattern: Callable[[str], object]) -> list[Path]:
        directory = self._folder(folder)
        if directory is None:
            return []
        # links are not store files: whatever they point at is outside the store's care
        return sorted(p for p in directory.iterdir()
                      if not is_temporary(p.name) and pattern(p.name) and p.is_file() and not p.is_symlink())

    def _generation_paths(self) -> list[Path]:
        """Every generation file, oldest first, after checking the folder's layout.

        Raises
        ------
        StoreError
            A generation name that is not a plain file (a folder, a link), or a gap in the
            generation numbers: the lineage is broken, nothing may build on it.
        """
        directory = self._folder(GENERATIONS_DIR)
        if directory is None:
            return []
        paths = {}
        for entry in directory.iterdir():
            match = GENERATION_NAME.match(entry.name)
            if match is None:
                continue
            if entry.is_symlink() or not entry.is_file():
                kind = "a symbolic link" if entry.is_symlink() else "not a plain file"
                raise StoreError(f"{entry} is {kind}, not a generation file; move it out of the store "
                                 "(gmctl store verify lists what is wrong)")
            paths[int(match.group(1))] = entry
        missing = sorted(set(range(max(paths) + 1)) - set(paths)) if paths else []
        if missing:
            raise StoreError(f"generation {missing[0]} is missing from {directory} (generations must run "
                             "from 0 without gaps); restore it, gmctl store verify lists what is wrong")
        return [paths[i] for i in sorted(paths)]

    # ------------------------------------------------------------------ lock
    @contextmanager
    def lock(self, timeout: float = 0.0) -> Iterator[Store]:
        """Hold the writer lock for the block (reentrant within this ``Store``).

        Parameters
        ----------
        timeout : float
            Seconds to keep trying while another process holds it (0: try once).

        Raises
        ------
        LockedError
            Still held by another process after ``timeout``; names the lock file and holder.
        """
        if self._lock.held:
            yield self
            return
        self._lock.acquire(timeout)
        try:
            yield self
        finally:
            self._lock.release()

    @property
    def locked_by_me(self) -> bool:
        """True while this process holds the writer lock through this ``Store``."""
        return self._lock.held

    def _require_lock(self, what: str) -> None:
        if not self._lock.held:
            raise RuntimeError(f"{what} needs the store's writer lock: wrap it in `with store.lock():`")

    # ------------------------------------------------------------------ generations
    def generations(self) -> list[GenerationInfo]:
        """Every generation, oldest first, from the files' attributes (no big arrays read).

        Raises
        ------
        StoreError
            A generation file is foreign, of an unknown version or damaged.
        """
        return [read_info(p) for p in self._generation_paths()]

    def _generation_path(self, index: int) -> Path:
        return self.root / GENERATIONS_DIR / generation_file_name(index)

    def _newest_generation_path(self) -> Path | None:
        paths = self._generation_paths()
        return paths[-1] if paths else None

    def latest_generation(self, eager: bool = False) -> Generation | None:
        """The newest generation (highest index), or None in an empty store."""
        path = self._newest_generation_path()
        return Generation(read_info(path), eager=eager) if path is not None else None

    def load_generation(self, index: int, eager: bool = False) -> Generation:
        """Generation ``index`` (arrays read lazily unless ``eager``).

        Raises
        ------
        InputError
            No such generation.
        """
        path = self._generation_path(int(index))
        if not path.is_file():
            newest = self._newest_generation_path()
            hint = (f"the newest is {int(GENERATION_NAME.match(newest.name).group(1))}" if newest  # type: ignore[union-attr]
                    else "the store has no generations yet; run gmctl dream")
            raise InputError(f"no generation {index} in {self.root}; {hint}")
        return Generation(read_info(path), eager=eager)

    def write_generation(self, data: GenerationData) -> Path:
        """Write the next generation (index = newest + 1, or 0) as a new immutable file.

        Needs the writer lock (``with store.lock():``). ``data.parent`` must be the newest
        generation's index (-1 in an empty store) and, when given, ``data.parent_sha256`` its
        ``content_sha256``: a dream whose parent changed meanwhile is refused.

        Returns
        -------
        Path
            The new file.

        Raises
        ------
        StoreError
            The parent changed meanwhile, or a consumed batch is missing or consumed already.
        InputError
            Arrays of the wrong shape.
        """
        self._require_lock("write_generation")
        data = data.checked()
        infos = self.generations()
        newest = infos[-1] if infos else None
        newest_index = newest.index if newest else -1
        if data.parent != newest_index:
            raise StoreError(f"the newest generation in {self.root} is {newest_index}, but this one was "
                             f"derived from {data.parent}; the store changed meanwhile, run the dream again")
        if newest is not None and data.parent_sha256 is not None and data.parent_sha256 != newest.sha256:
            raise StoreError(f"generation {newest_index} in {self.root} was replaced after the dream read it; "
                             "run the dream again")
        known = set(self.experience_batches())
        consumed_already = {b for info in infos for b in info.consumed}
        for batch in data.consumed_batches:
            if batch not in known:
                raise StoreError(f"experience batch {batch} is not in {self.root / EXPERIENCES_DIR}; "
                                 "consume only pending batches")
            if batch in consumed_already:
                raise StoreError(f"experience batch {batch} was consumed by an earlier generation; "
                                 "consume only pending batches")
        index = newest_index + 1
        path = self._generation_path(index)
        try:
            return write_h5_atomic(path, fill_generation(data, index, newest.sha256 if newest else ""))
        except FileExistsError:
            raise StoreError(f"{path} appeared while writing (another writer ignored the lock); "
                             "run gmctl store verify") from None

    # ------------------------------------------------------------------ experiences
    def add_experiences(self, batch: ExperienceBatch | dict, source: str = "simulation") -> str | None:
        """Write experiences as a new immutable batch file; no lock needed.

        Parameters
        ----------
        batch : ExperienceBatch or dict of arrays
            See :meth:`ExperienceBatch.from_arrays` for the fields and defaults.
        source : str
            "simulation" or "import", for rows that carry no ``source`` of their own.

        Returns
        -------
        str or None
            The batch name; None for an empty batch (nothing is written).
        """
        arrays = batch.to_arrays() if isinstance(batch, ExperienceBatch) else dict(batch)
        checked = ExperienceBatch.from_arrays(arrays, source=source)
        if len(checked) == 0:
            return None
        for _ in range(NAME_ATTEMPTS):
            name = new_batch_name()
            try:
                write_h5_atomic(self.root / EXPERIENCES_DIR / f"{name}.h5", fill_batch(checked))
                return name
            except FileExistsError:
                continue  # the same microsecond, pid and suffix: draw another suffix
        raise StoreError(f"could not find a free batch name in {self.root / EXPERIENCES_DIR}")

    def experience_batches(self) -> list[str]:
        """Names of every experience batch (M_E*), oldest first."""
        return [p.name[:-3] for p in
                self._files(EXPERIENCES_DIR, lambda n: n.endswith(".h5") and BATCH_NAME.match(n[:-3]))]

    def consumed_batches(self) -> set[str]:
        """Batches listed in some generation's ``consumed_batches``."""
        return {b for info in self.generations() for b in info.consumed}

    def pending_batches(self) -> list[str]:
        """Batches no generation has consumed yet (M_E), oldest first."""
        consumed = self.consumed_batches()
        return [b for b in self.experience_batches() if b not in consumed]

    def pending_experiences(self) -> tuple[list[str], Experiences, int]:
        """M_E for a dream: the pending batches and their rows, without repeats.

        A row that repeats an experience of a consumed batch, or an earlier pending row, is
        left out (running the README's ``plan | execute`` twice on one generation records the
        same grasps twice; the dream sees each once).

        Returns
        -------
        batches : list of str
            The pending batches (all of them count as consumed).
        experiences : Experiences
            Their distinct new rows.
        repeats : int
            Rows left out.
        """
        pending = self.pending_batches()
        consumed = [b for b in self.experience_batches() if b not in set(pending)]
        rows, repeats = self._distinct_rows(pending, consumed)
        return pending, rows, repeats

    def _distinct_rows(self, batches: list[str], earlier: list[str]) -> tuple[Experiences, int]:
        """The rows of ``batches`` that repeat no row of ``earlier`` and no earlier row; how many did."""
        rows = self.load_experiences(batches)
        keep = rows.first_occurrences(self.load_experiences(earlier))
        return rows.select(keep), int((~keep).sum())

    def experiences_of(self, info: GenerationInfo) -> Experiences:
        """The rows a generation's dream consumed, as its ``experience_joints`` holds them.

        Its consumed batches less the rows that repeat an experience of an earlier generation's
        batches or an earlier row (what :meth:`pending_experiences` gave that dream).
        """
        earlier = [b for g in self.generations() if g.index < info.index for b in g.consumed]
        return self._distinct_rows(list(info.consumed), earlier)[0]

    def load_experiences(self, batches: list[str] | None = None) -> Experiences:
        """The rows of ``batches`` (default: all, M_E*) concatenated, with ``batch`` per row.

        Raises
        ------
        InputError
            A named batch does not exist.
        """
        names = self.experience_batches() if batches is None else list(batches)
        parts = []
        for name in names:
            path = self.root / EXPERIENCES_DIR / f"{name}.h5"
            if not BATCH_NAME.match(str(name)) or not path.is_file():
                raise InputError(f"no experience batch {name!r} in {self.root / EXPERIENCES_DIR}")
            parts.append(read_batch(path))
        return Experiences.concatenate(parts, names)

    # ------------------------------------------------------------------ R*
    def rstar_models(self) -> list[Path]:
        """R* files, oldest version first."""
        return self._files(RSTAR_DIR, RSTAR_NAME.match)

    def write_rstar(self, arrays: dict, meta: dict, batches: list[str]) -> Path:
        """Write a new R* version (newest + 1, from 1) with the batches it was trained on.

        Raises
        ------
        StoreError
            A batch is not in the store.
        """
        known = set(self.experience_batches())
        missing = [b for b in batches if b not in known]
        if missing:
            raise StoreError(f"R* was trained on experience batch {missing[0]}, which is not in "
                             f"{self.root / EXPERIENCES_DIR}")
        for _ in range(NAME_ATTEMPTS):
            existing = self.rstar_models()
            version = int(RSTAR_NAME.match(existing[-1].name).group(1)) + 1 if existing else 1  # type: ignore[union-attr]
            try:
                return write_h5_atomic(self.root / RSTAR_DIR / rstar_file_name(version),
                                       fill_rstar(arrays, meta, batches, version))
            except FileExistsError:
                continue  # another trainer took this version: take the next
        raise StoreError(f"could not find a free R* version in {self.root / RSTAR_DIR}")

    def latest_rstar(self) -> RStarModel | None:
        """The newest R* model, or None when none was trained."""
        existing = self.rstar_models()
        return read_rstar(existing[-1]) if existing else None

    # ------------------------------------------------------------------ evaluations
    def evaluation_path(self, kind: str, generation: int, settings: dict) -> Path:
        """Where the evaluation of ``kind`` of ``generation`` with ``settings`` is (or will be)."""
        return self.root / EVALUATIONS_DIR / evaluation_file_name(kind, generation, settings)

    def write_evaluation(self, kind: str, generation: int, settings: dict, records: list) -> Path:
        """Write an evaluation of ``generation`` once; no lock needed (its name is its settings).

        Returns
        -------
        Path
            The file. When it exists already (another process wrote the same evaluation, which
            is the same since its settings are), it is kept and its path returned.

        Raises
        ------
        InputError
            Unknown kind or a bad generation.
        """
        path = self.evaluation_path(kind, generation, settings)
        try:
            return write_h5_atomic(path, fill_evaluation(kind, int(generation), settings, list(records)))
        except FileExistsError:
            return path

    def find_evaluation(self, kind: str, generation: int, settings: dict) -> EvaluationFile | None:
        """The stored evaluation of ``kind`` of ``generation`` with exactly ``settings``, or None."""
        path = self.evaluation_path(kind, generation, settings)
        if not path.is_file():
            return None
        found = read_evaluation(path)
        return found if found.settings == settings else None

    def evaluations(self, kind: str | None = None) -> list[EvaluationFile]:
        """Every evaluation file (of ``kind`` if given), by generation, then by time of writing.

        Raises
        ------
        StoreError
            An evaluation file is foreign or damaged.
        """
        found = [read_evaluation(p) for p in self._files(EVALUATIONS_DIR, EVALUATION_NAME.match)
                 if kind is None or EVALUATION_NAME.match(p.name).group(1) == kind]  # type: ignore[union-attr]
        return sorted(found, key=lambda e: (e.generation, e.created))

    # ------------------------------------------------------------------ cache
    def cache_path(self, key: str) -> Path:
        return self.root / CACHE_DIR / f"{check_key(key)}.h5"

    def cache_get(self, key: str) -> CacheEntry | None:
        """The cached arrays for ``key`` (a dict with ``.meta``), None if missing or damaged.

        On a miss the shared cache (``GMCTL_CACHE``) is asked, and what it has is copied into
        the store's cache.
        """
        found = read_cache(self.cache_path(key), key)
        if found is None and self.shared_cache is not None:
            found = self.shared_cache.get(key)
            if found is not None:
                self._cache_write(key, found, found.meta)
        return found

    def cache_put(self, key: str, arrays: dict, meta: dict | None = None) -> Path | None:
        """Store derived arrays under ``key``, replacing what was there (atomically), also in the
        shared cache if there is one.

        The cache only saves time: when it cannot be written (a read-only store, a file in the
        way) a warning is logged and None returned, and the caller goes on without it.
        """
        if self.shared_cache is not None:
            try:
                self.shared_cache.put(key, arrays, meta or {})
            except (InputError, StoreError) as exc:
                if str(self.shared_cache.root) not in _UNWRITABLE_SHARED:  # once a process, not once a key
                    _UNWRITABLE_SHARED.add(str(self.shared_cache.root))
                    logger.warning("the shared cache is not written to (%s); each store keeps its own", exc)
        return self._cache_write(key, arrays, meta or {})

    def _cache_write(self, key: str, arrays: dict, meta: dict) -> Path | None:
        try:
            return write_h5_atomic(self.cache_path(key), fill_cache(key, arrays, meta), overwrite=True)
        except (InputError, StoreError) as exc:
            logger.warning("not caching %s: %s", key, exc)
            return None

    # ------------------------------------------------------------------ upkeep
    def verify(self) -> VerifyReport:
        """Check every file; see :func:`gmctl.store.verify.verify_store`."""
        return verify_store(self.root)

    def leftover_temporaries(self) -> list[Path]:
        """``.tmp-*`` files of interrupted writes in the store's folders."""
        found = []
        for folder in (GENERATIONS_DIR, EXPERIENCES_DIR, RSTAR_DIR, EVALUATIONS_DIR, CACHE_DIR):
            directory = self.root / folder
            if directory.is_dir():
                found += sorted(p for p in directory.iterdir() if is_temporary(p.name))
        return found

    def clean(self, cache: bool = False) -> list[Path]:
        """Delete leftovers of interrupted writes whose writer is gone (and the cache if asked).

        Needs the writer lock. A temporary file of a live process on this host is kept
        (an experience writer may be filling it).

        Returns
        -------
        list of Path
            What was deleted.
        """
        self._require_lock("clean")
        removed = []
        for path in self.leftover_temporaries():
            match = _TEMP_PID.search(path.name)
            if match and _process_alive(int(match.group(1))):
                continue
            path.unlink(missing_ok=True)
            removed.append(path)
        if cache and (self.root / CACHE_DIR).is_dir():
            for path in sorted((self.root / CACHE_DIR).iterdir()):
                if path.is_file() and path.suffix == ".h5":
                    path.unlink(missing_ok=True)
                    removed.append(path)
        return removed


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True

