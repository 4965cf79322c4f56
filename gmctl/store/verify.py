"""``gmctl store verify``: check every file of a store and say what is wrong.

Checks each file's schema, its ``content_sha256`` against its content, the expected datasets,
shapes and attributes (:data:`gmctl.store.layout.EXPECTED`), and the lineage: generation
indices contiguous from 0, each parent present with the recorded ``parent_sha256``, consumed
experience batches present and consumed once. Leftover ``.tmp-*`` files, stray files and
damaged cache files are warnings (the cache is rebuilt on demand); everything else is damage.
"""

from __future__ import annotations

import os
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, cast

import h5py

from gmctl.errors import StoreError
from gmctl.store.h5io import attr_int, attr_str, content_digest, loads_attr, open_checked
from gmctl.store.layout import (
    BATCH_NAME,
    CACHE_DIR,
    CACHE_SCHEMA,
    CHECKSUM_ATTRIBUTE,
    COMMON_ATTRIBUTES,
    EVALUATION_NAME,
    EVALUATIONS_DIR,
    EVALUATIONS_SCHEMA,
    EXPECTED,
    EXPERIENCE_SOURCES,
    EXPERIENCES_DIR,
    EXPERIENCES_SCHEMA,
    GENERATION_NAME,
    GENERATION_SCHEMA,
    GENERATIONS_DIR,
    RSTAR_DIR,
    RSTAR_NAME,
    RSTAR_SCHEMA,
    is_temporary,
    require_store_folder,
)

ERROR = "error"
WARNING = "warning"


@dataclass
class Problem:
    """One thing wrong with the store: ``severity`` ("error" or "warning"), the file, a message."""

    severity: str
    path: str
    message: str

    def line(self) -> str:
        """One line for people: ``error: store/x.h5: what is wrong; what to do``."""
        text = self.message if self.message.startswith(self.path) else f"{self.path}: {self.message}"
        return f"{self.severity}: {text}"


@dataclass
class VerifyReport:
    """The verdict on a store.

    Attributes
    ----------
    store : str
    files_checked : int
    generations, experience_batches, rstar_models, evaluations, cache_files : int
        Files of each kind found.
    problems : list of Problem
        Errors and warnings, in the order found.
    """

    store: str
    files_checked: int = 0
    generations: int = 0
    experience_batches: int = 0
    rstar_models: int = 0
    evaluations: int = 0
    cache_files: int = 0
    problems: list = field(default_factory=list)

    @property
    def errors(self) -> list:
        return [p for p in self.problems if p.severity == ERROR]

    @property
    def warnings(self) -> list:
        return [p for p in self.problems if p.severity == WARNING]

    @property
    def sound(self) -> bool:
        """No errors (warnings allowed)."""
        return not self.errors

    def to_record(self) -> dict:
        """The ``gmctl.verify/1`` record."""
        return {"schema": "gmctl.verify/1", "store": self.store, "sound": self.sound,
                "files_checked": self.files_checked, "generations": self.generations,
                "experience_batches": self.experience_batches, "rstar_models": self.rstar_models,
                "evaluations": self.evaluations, "cache_files": self.cache_files, "errors": len(self.errors), "warnings": len(self.warnings),
                "problems": [asdict(p) for p in self.problems]}


def _matched(pattern: re.Pattern, name: str) -> re.Match:
    """The match of a name already filtered by ``pattern``."""
    found = pattern.match(name)
    assert found is not None, name
    return found


class _Checker:
    def __init__(self, root: Path):
        self.root = root
        self.report = VerifyReport(store=str(root))

    def add(self, severity: str, path: str | os.PathLike, message: str) -> None:
        self.report.problems.append(Problem(severity, str(path), message))

    # ---------------------------------------------------------------- one file
    def check_file(self, path: Path, schema: str, severity: str = ERROR) -> dict | None:
        """Schema, checksum, expected layout; returns the root attributes (None if unreadable)."""
        self.report.files_checked += 1
        try:
            with open_checked(path, schema) as h5:
                recorded = h5.attrs.get(CHECKSUM_ATTRIBUTE)
                computed = content_digest(h5)
                if recorded is None:
                    self.add(severity, path, "has no content_sha256 attribute; the file is damaged, "
                                             "restore it or move it out of the store")
                elif str(recorded) != computed:
                    self.add(severity, path, f"content does not match its content_sha256 (recorded "
                                             f"{str(recorded)[:12]}..., computed {computed[:12]}...); "
                                             "the file is damaged, restore it or move it out of the store")
                self.check_layout(h5, path, schema, severity)
                return {name: h5.attrs[name] for name in h5.attrs}
        except StoreError as exc:
            self.add(severity, path, str(exc))
            return None

    def check_layout(self, h5: h5py.Group, path: str | os.PathLike, schema: str, severity: str) -> None:
        datasets, groups, attributes = cast(Any, EXPECTED[schema])
        for name in list(COMMON_ATTRIBUTES) + list(attributes):
            if name not in h5.attrs:
                self.add(severity, path, f"lacks attribute {name}; the file is damaged")
        for name, kind in attributes.items():
            if name in h5.attrs and kind == "json":
                try:
                    loads_attr(attr_str(h5, name, path), path, name)
                except StoreError as exc:
                    self.add(severity, path, str(exc))
        for name in groups:
            if not isinstance(h5.get(name), h5py.Group):
                self.add(severity, path, f"lacks group {name}/; the file is damaged")
        sizes: dict = {}
        for name, (kinds, shape) in datasets.items():
            ds = h5.get(name)
            if not isinstance(ds, h5py.Dataset):
                self.add(severity, path, f"lacks dataset {name}; the file is damaged")
                continue
            kind = "O" if h5py.check_string_dtype(ds.dtype) is not None else ds.dtype.kind
            if kind not in kinds:
                self.add(severity, path, f"dataset {name} has dtype {ds.dtype}, expected kind {kinds!r}")
            if len(ds.shape) != len(shape):
                self.add(severity, path, f"dataset {name} has shape {ds.shape}, expected {_shape_text(shape)}")
                continue
            for actual, wanted in zip(ds.shape, shape, strict=True):
                if isinstance(wanted, int) and actual != wanted:
                    self.add(severity, path, f"dataset {name} has shape {ds.shape}, expected {_shape_text(shape)}")
                    break
                if isinstance(wanted, str):
                    seen = sizes.setdefault(wanted, (actual, name))
                    if seen[0] != actual:
                        self.add(severity, path, f"dataset {name} has {actual} rows where {seen[1]} has "
                                                 f"{seen[0]}; they must agree")
                        break

    # ---------------------------------------------------------------- folders
    def entries(self, folder: str, pattern: Callable[[str], object]) -> list:
        """Matching file names in ``folder``, sorted; warns about leftovers and strays."""
        directory = self.root / folder
        if directory.is_symlink():
            self.add(ERROR, directory, "is a symbolic link; gmctl never reads or writes through links in the "
                                       "store: replace it with a folder")
            return []
        if not directory.is_dir():
            if directory.exists():
                self.add(ERROR, directory, "is not a folder; move it away, gmctl needs a folder here")
            return []
        names = []
        for entry in sorted(directory.iterdir()):
            if entry.is_symlink():
                self.add(ERROR, entry, "is a symbolic link; gmctl never reads or writes through links in "
                                       "the store: replace it with the file it points to, or remove it")
            elif pattern(entry.name) and not entry.is_file():
                self.add(ERROR, entry, f"has the name of a gmctl {folder} file but is not a plain file; "
                                       "move it out of the store")
            elif is_temporary(entry.name):
                self.add(WARNING, entry, "is a leftover of an interrupted write; delete it when no gmctl "
                                         "process is writing (gmctl store clean)")
            elif entry.is_file() and pattern(entry.name):
                names.append(entry.name)
            else:
                self.add(WARNING, entry, f"is not a gmctl {folder} file; readers ignore it, move it out "
                                         "of the store")
        return names

    def run(self) -> VerifyReport:
        batches = self.check_experiences()
        self.check_generations(batches)
        self.check_rstar(batches)
        self.check_evaluations()
        self.check_cache()
        return self.report

    def check_experiences(self) -> set:
        names = self.entries(EXPERIENCES_DIR, lambda n: n.endswith(".h5") and BATCH_NAME.match(n[:-3]))
        self.report.experience_batches = len(names)
        for name in names:
            path = self.root / EXPERIENCES_DIR / name
            attrs = self.check_file(path, EXPERIENCES_SCHEMA)
            if attrs is None:
                continue
            try:
                with open_checked(path, EXPERIENCES_SCHEMA) as h5:
                    if "joints" in h5 and "count" in h5.attrs and int(h5.attrs["count"]) != h5["joints"].shape[0]:
                        self.add(ERROR, path, f"count attribute {int(h5.attrs['count'])} differs from its "
                                              f"{h5['joints'].shape[0]} rows; the file is damaged")
                    if "source" in h5:
                        bad = set(h5["source"].asstr()[()].tolist()) - set(EXPERIENCE_SOURCES)
                        if bad:
                            self.add(ERROR, path, f"unknown source {sorted(bad)[0]!r}; the file is damaged")
            except StoreError as exc:
                self.add(ERROR, path, str(exc))
        return {name[:-3] for name in names}

    def check_generations(self, batches: set) -> None:
        names = self.entries(GENERATIONS_DIR, GENERATION_NAME.match)
        self.report.generations = len(names)
        digests: dict = {}
        consumed_by: dict = {}
        for name in names:
            path = self.root / GENERATIONS_DIR / name
            index = int(GENERATION_NAME.match(name).group(1))  # type: ignore[union-attr]  # listed by this pattern
            attrs = self.check_file(path, GENERATION_SCHEMA)
            if attrs is None:
                continue
            digests[index] = str(attrs.get(CHECKSUM_ATTRIBUTE, ""))
            try:
                with open_checked(path, GENERATION_SCHEMA) as h5:
                    if attr_int(h5, "generation", path) != index:
                        self.add(ERROR, path, f"says it is generation {int(h5.attrs['generation'])}, but its "
                                              "name says otherwise; rename it back or move it out")
                    parent = attr_int(h5, "parent", path)
                    if parent != index - 1:
                        self.add(ERROR, path, f"has parent {parent}, expected {index - 1}")
                    parent_sha = attr_str(h5, "parent_sha256", path)
                    consumed = loads_attr(attr_str(h5, "consumed_batches", path), path, "consumed_batches")
            except StoreError as exc:
                self.add(ERROR, path, str(exc))
                continue
            if index == 0 and parent_sha != "":
                self.add(ERROR, path, "generation 0 records a parent_sha256; the file is damaged")
            if index > 0:
                parent_path = self.root / GENERATIONS_DIR / f"gen-{index - 1:06d}.h5"
                if not parent_path.is_file():
                    self.add(ERROR, path, f"its parent {parent_path} is missing; restore it")
                elif index - 1 in digests and digests[index - 1] != parent_sha:
                    self.add(ERROR, path, f"records parent_sha256 {parent_sha[:12]}..., but its parent "
                                          f"{parent_path.name} has {digests[index - 1][:12]}...; the parent "
                                          "was replaced, restore the original")
            if not isinstance(consumed, list):
                self.add(ERROR, path, "consumed_batches is not a JSON list; the file is damaged")
                continue
            for batch in consumed:
                if batch not in batches:
                    self.add(ERROR, path, f"consumed experience batch {batch}, which is missing from "
                                          f"{self.root / EXPERIENCES_DIR}; restore it")
                if batch in consumed_by:
                    self.add(ERROR, path, f"consumed experience batch {batch}, which generation "
                                          f"{consumed_by[batch]} consumed already")
                consumed_by.setdefault(batch, index)
        indices = sorted(int(GENERATION_NAME.match(n).group(1)) for n in names)  # type: ignore[union-attr]
        missing = sorted(set(range(indices[-1] + 1)) - set(indices)) if indices else []
        if missing:
            self.add(ERROR, self.root / GENERATIONS_DIR,
                     f"generation(s) {', '.join(map(str, missing))} missing: indices must run from 0 "
                     "without gaps; restore them")

    def check_rstar(self, batches: set) -> None:
        names = self.entries(RSTAR_DIR, RSTAR_NAME.match)
        self.report.rstar_models = len(names)
        for name in names:
            path = self.root / RSTAR_DIR / name
            if self.check_file(path, RSTAR_SCHEMA) is None:
                continue
            try:
                with open_checked(path, RSTAR_SCHEMA) as h5:
                    version = attr_int(h5, "version", path)
                    seen = loads_attr(attr_str(h5, "batches", path), path, "batches")
            except StoreError as exc:
                self.add(ERROR, path, str(exc))
                continue
            if version != int(RSTAR_NAME.match(name).group(1)):  # type: ignore[union-attr]  # listed by this pattern
                self.add(ERROR, path, f"says it is version {version}, but its name says otherwise")
            for batch in seen if isinstance(seen, list) else []:
                if batch not in batches:
                    self.add(ERROR, path, f"was trained on experience batch {batch}, which is missing; "
                                          "restore it")

    def check_evaluations(self) -> None:
        names = self.entries(EVALUATIONS_DIR, EVALUATION_NAME.match)
        self.report.evaluations = len(names)
        generations = {int(_matched(GENERATION_NAME, n).group(1)) for n in self.entries_quiet(GENERATIONS_DIR)}
        for name in names:
            path = self.root / EVALUATIONS_DIR / name
            if self.check_file(path, EVALUATIONS_SCHEMA) is None:
                continue
            kind, index = _matched(EVALUATION_NAME, name).group(1), int(_matched(EVALUATION_NAME, name).group(2))
            try:
                with open_checked(path, EVALUATIONS_SCHEMA) as h5:
                    recorded_kind, generation = attr_str(h5, "kind", path), attr_int(h5, "generation", path)
            except StoreError as exc:
                self.add(ERROR, path, str(exc))
                continue
            if recorded_kind != kind or generation != index:
                self.add(ERROR, path, f"says it is the {recorded_kind} evaluation of generation {generation}, "
                                      "but its name says otherwise; rename it back or move it out")
            elif index not in generations:
                self.add(ERROR, path, f"evaluates generation {index}, which is not in the store; restore it "
                                      "or move the evaluation out")

    def entries_quiet(self, folder: str) -> list:
        """Generation file names in ``folder`` without reporting anything (already reported)."""
        directory = self.root / folder
        if not directory.is_dir():
            return []
        return sorted(e.name for e in directory.iterdir() if e.is_file() and GENERATION_NAME.match(e.name))

    def check_cache(self) -> None:
        names = self.entries(CACHE_DIR, lambda n: n.endswith(".h5"))
        self.report.cache_files = len(names)
        for name in names:
            path = self.root / CACHE_DIR / name
            before = len(self.report.problems)
            self.check_file(path, CACHE_SCHEMA, severity=WARNING)
            if len(self.report.problems) > before:
                self.add(WARNING, path, "the cache file will be ignored and rebuilt; delete it to save the work")


def _shape_text(shape: Any) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def verify_store(root: str | Path) -> VerifyReport:
    """Check every file of the store at ``root``.

    Returns
    -------
    VerifyReport
        ``sound`` is False when any file is damaged; ``problems`` says what and where.

    Raises
    ------
    StoreError
        ``root`` is not a folder.
    """
    root = require_store_folder(root)
    return _Checker(root).run()
