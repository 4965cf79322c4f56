"""Per-object evaluation of the heuristics by planning: the evidence of P.2, P.3 and P.4.

The paper measures a heuristic by planning grasps with it (Sec. IV, Fig. 7-9): per object and
generation, the positioning error epsilon of the heuristic's hand configuration before
post-optimisation over simulated grasps, and for R against R* also Q1 and the planning time.
:func:`evaluate_generation` does this for one generation of a store and returns one
``gmctl.evaluation/1`` record (``schemas/gmctl.evaluation.v1.json``) per object and heuristic;
``gmctl.report.properties`` turns the records of several generations into the verdicts.

Choices made here (the paper leaves them open):

- Every generation, object and heuristic plans with the same command seed, so grasp k of every
  evaluation starts from the same random stream (``gmctl.planner.plan.grasp_rng``).
- The errors (``error_before_m``, ``error_after_m``) are over all planned grasps: an invalid grasp
  still measures the heuristic (its record is the attempt that came closest). Q1 is over the valid
  grasps only, since an invalid grasp is not one the hand can make.
- The kd-tree baseline lives on generation 0's uniform samples and does not evolve: it is planned
  once (cached under generation 0's checksum) and its record repeated for every generation.
- ``rstar``: the newest R* on the objects whose queries lie in its training data (``RStar.covers``);
  elsewhere the planner falls back to R, and so does the record (``fallback: true``, the same
  grasps as the ``forest`` record).
- Each evaluation's per-grasp outcomes are cached in the store (``cache/evaluation-*.h5``) under a
  key made of the heuristic's source checksum (generation or R* file), the object's mesh hash, the
  heuristic, the number of grasps, the seed, the planner settings and the gmctl version. A second
  report reads them and never replans; a damaged entry is planned again and rewritten. Timing
  figures therefore come from the run that filled the cache.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gmctl import __version__
from gmctl.defaults import EVALUATION_GRASPS, EVALUATION_OBJECTS
from gmctl.errors import InputError, InsufficientDataError
from gmctl.heuristic.base import KINDS
from gmctl.heuristic.loading import baseline_kdtree, generation_forest, load_rstar
from gmctl.heuristic.rstar import RStar
from gmctl.objects import load_object
from gmctl.planner.plan import DEFAULT_ATTEMPTS, plan_grasps
from gmctl.planner.search import DEFAULT_ITERATIONS
from gmctl.store.h5io import attr_str, open_checked
from gmctl.store.layout import CHECKSUM_ATTRIBUTE

if TYPE_CHECKING:  # annotations only
    from gmctl.heuristic.base import Heuristic
    from gmctl.objects.load import GraspObject
    from gmctl.store import Store
    from gmctl.store.generations import Generation

EVALUATION_SCHEMA = "gmctl.evaluation/1"
#: The six objects of the paper's Fig. 7 and 9, and the grasps per object, heuristic and
#: generation (the paper used 100): in gmctl.defaults, where report --help reads them without the core.
DEFAULT_OBJECTS = EVALUATION_OBJECTS
DEFAULT_GRASPS = EVALUATION_GRASPS
#: The search objective the cached grasps were planned with (Q + alpha R, R standardised).
OBJECTIVE = "q+alpha*standardised-r/1"
#: Prefix of the cache keys of evaluations.
CACHE_PREFIX = "evaluation-"


# ---------------------------------------------------------------------------- per-grasp outcomes
@dataclass(frozen=True)
class GraspOutcomes:
    """The figures of ``n`` planned grasps that an evaluation summarises (what is cached).

    Attributes
    ----------
    error_before_m, error_after_m : ndarray, shape (n,)
        Positioning error epsilon before and after post-optimisation (m).
    quality : ndarray, shape (n,)
        Ferrari-Canny Q1 of the planned contacts.
    valid : ndarray of bool, shape (n,)
    attempts : ndarray of int, shape (n,)
        Searches the grasp needed.
    time_s : ndarray, shape (n,)
        Planning time per grasp (s), every attempt included.
    """

    error_before_m: np.ndarray
    error_after_m: np.ndarray
    quality: np.ndarray
    valid: np.ndarray
    attempts: np.ndarray
    time_s: np.ndarray

    FLOAT_FIELDS = ("error_before_m", "error_after_m", "quality", "time_s")

    @classmethod
    def from_records(cls, records: list[dict]) -> "GraspOutcomes":
        """From ``gmctl.grasp/1`` records."""
        def column(name: str, dtype: Any) -> np.ndarray:
            return np.array([record[name] for record in records], dtype=dtype).reshape(len(records))

        return cls(error_before_m=column("error_before_m", float), error_after_m=column("error_after_m", float),
                   quality=column("quality", float), valid=column("valid", bool),
                   attempts=column("attempts", np.int64), time_s=column("time_s", float))

    def to_arrays(self) -> dict:
        return {"error_before_m": self.error_before_m, "error_after_m": self.error_after_m,
                "quality": self.quality, "valid": self.valid.astype(np.int8),
                "attempts": self.attempts, "time_s": self.time_s}

    @classmethod
    def from_arrays(cls, arrays: dict, n: int) -> "GraspOutcomes | None":
        """From cached arrays; None when they are not ``n`` sound rows (the entry is then replanned)."""
        try:
            columns = {name: np.asarray(arrays[name]) for name in
                       ("error_before_m", "error_after_m", "quality", "valid", "attempts", "time_s")}
        except KeyError:
            return None
        if any(c.shape != (n,) for c in columns.values()):
            return None
        floats = {name: columns[name].astype(float) for name in cls.FLOAT_FIELDS}
        if not all(np.all(np.isfinite(v)) for v in floats.values()) or np.any(columns["attempts"] < 1):
            return None
        return cls(valid=columns["valid"].astype(bool), attempts=columns["attempts"].astype(np.int64), **floats)


def _stat(values: Any) -> dict:
    """``{"mean", "std", "n"}`` of a 1-D sample (population std; None for an empty one)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(values.mean()), "std": float(values.std()), "n": int(values.size)}


def summarise(outcomes: GraspOutcomes) -> dict:
    """The statistics of an evaluation record from its grasps' outcomes.

    Returns
    -------
    dict
        ``valid`` (count), ``valid_share``, ``error_before_m``, ``error_after_m`` (over all grasps),
        ``quality`` (over the valid grasps), each ``{"mean", "std", "n"}``; ``attempts_mean``;
        ``time_s`` ``{"mean", "std", "median", "p90"}``.
    """
    n = outcomes.valid.size
    times = outcomes.time_s
    return {
        "valid": int(outcomes.valid.sum()),
        "valid_share": float(outcomes.valid.mean()) if n else None,
        "error_before_m": _stat(outcomes.error_before_m),
        "error_after_m": _stat(outcomes.error_after_m),
        "quality": _stat(outcomes.quality[outcomes.valid]),
        "attempts_mean": float(outcomes.attempts.mean()) if n else None,
        "time_s": {"mean": float(times.mean()), "std": float(times.std()),
                   "median": float(np.median(times)), "p90": float(np.percentile(times, 90))} if n else
                  {"mean": None, "std": None, "median": None, "p90": None},
    }


def per_grasp_values(outcomes: GraspOutcomes) -> dict:
    """The per-grasp figures the verdicts test: ``error_before_m`` and ``time_s`` (all grasps),
    ``quality`` (valid grasps), as lists."""
    return {"error_before_m": outcomes.error_before_m.tolist(), "time_s": outcomes.time_s.tolist(),
            "quality": outcomes.quality[outcomes.valid].tolist()}


def cache_key(parts: dict) -> str:
    """A store cache key for an evaluation (a digest of everything that determines its grasps)."""
    digest = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()
    return f"{CACHE_PREFIX}{digest[:40]}"


# ---------------------------------------------------------------------------- the evaluator
def _file_checksum(path: Path | str) -> str:
    with open_checked(path) as h5:
        return attr_str(h5, CHECKSUM_ATTRIBUTE, path)


class Evaluator:
    """Evaluates heuristics of one store by planning; loads objects and heuristics once, lazily.

    Parameters
    ----------
    store : gmctl.store.Store
    grasps : int
        Grasps per (generation, object, heuristic), >= 1.
    seed : int
        Planning seed, the same for every generation, object and heuristic.
    iterations, attempts : int
        Planner settings (see :func:`gmctl.planner.plan.plan_grasps`).
    use_cache : bool
        Read and write the store cache (False: always plan, write nothing).
    """

    def __init__(self, store: Store, grasps: int = DEFAULT_GRASPS, seed: int = 0, iterations: int = DEFAULT_ITERATIONS,
                 attempts: int = DEFAULT_ATTEMPTS, use_cache: bool = True):
        for name, value, smallest in (("grasps", grasps, 1), ("seed", seed, 0), ("iterations", iterations, 0),
                                      ("attempts", attempts, 1)):
            if isinstance(value, bool) or int(value) != value or value < smallest:
                raise InputError(f"{name} must be an integer >= {smallest}, got {value!r}")
        self.store = store
        self.grasps, self.seed = int(grasps), int(seed)
        self.iterations, self.attempts = int(iterations), int(attempts)
        self.use_cache = bool(use_cache)
        self.planned = 0  # evaluations planned (not read from the cache), for the log
        self.cached = 0
        self._objects: dict = {}
        self._generations: dict = {}
        self._forests: dict = {}
        self._kdtree: Any = None
        self._rstar: tuple[RStar, int, str] | None = None

    # ---- lazily loaded pieces
    def grasp_object(self, obj: GraspObject | str) -> GraspObject:
        """A ``GraspObject`` from a built-in name (loaded once) or the object itself."""
        if not isinstance(obj, str):
            return obj
        if obj not in self._objects:
            self._objects[obj] = load_object(obj)
        return self._objects[obj]

    def generation(self, index: int) -> Generation:
        if index not in self._generations:
            self._generations[index] = self.store.load_generation(index)
        return self._generations[index]

    def _forest(self, index: int) -> Heuristic:
        if index not in self._forests:
            self._forests[index] = generation_forest(self.generation(index))
        return self._forests[index]

    def _kd(self) -> Any:
        if self._kdtree is None:
            self._kdtree = baseline_kdtree(self.generation(0))
        return self._kdtree

    def rstar(self) -> tuple[RStar, int, str]:
        """``(RStar, version, checksum)`` of the newest R*.

        Raises
        ------
        InsufficientDataError
            The store has no R* (train one with ``gmctl train``).
        """
        if self._rstar is None:
            stored = self.store.latest_rstar()
            if stored is None:
                load_rstar(self.store)  # raises InsufficientDataError with the usual message
                raise InsufficientDataError(f"no R* in {self.store.root}")
            self._rstar = (RStar.from_stored(stored), int(stored.version), _file_checksum(stored.path))
        return self._rstar

    # ---- planning, through the cache
    def _outcomes(self, source_sha: str, obj: GraspObject, kind: str, heuristic_loader: Callable, generation: int) -> GraspOutcomes:
        parts = {"source": source_sha, "mesh": obj.mesh_hash, "heuristic": kind, "grasps": self.grasps,
                 "objective": OBJECTIVE,
                 "seed": self.seed, "iterations": self.iterations, "attempts": self.attempts,
                 "gmctl": __version__}
        key = cache_key(parts)
        if self.use_cache:
            entry = self.store.cache_get(key)
            if entry is not None and entry.meta.get("parts") == parts:
                outcomes = GraspOutcomes.from_arrays(entry, self.grasps)
                if outcomes is not None:
                    self.cached += 1
                    return outcomes
        records = list(plan_grasps(obj, heuristic_loader(), kind, self.grasps, self.seed,
                                   iterations=self.iterations, attempts=self.attempts, generation=generation,
                                   cache=self.store))
        outcomes = GraspOutcomes.from_records(records)
        self.planned += 1
        if self.use_cache:
            self.store.cache_put(key, outcomes.to_arrays(), {"parts": parts, "object": obj.name})
        return outcomes

    def evaluate(self, index: int, obj: GraspObject | str, kind: str) -> dict:
        """The ``gmctl.evaluation/1`` record of heuristic ``kind`` at generation ``index`` on ``obj``."""
        if kind not in KINDS:
            raise InputError(f"unknown heuristic {kind!r}; choose from {', '.join(KINDS)}")
        obj = self.grasp_object(obj)
        generation = self.generation(int(index))
        used, fallback, rstar_version = kind, False, None
        if kind == "rstar":
            model, rstar_version, rstar_sha = self.rstar()
            if model.covers(obj):
                outcomes = self._outcomes(rstar_sha, obj, "rstar", lambda: model, generation.index)
            else:
                used, fallback = "forest", True
        if used == "forest":
            outcomes = self._outcomes(generation.sha256, obj, "forest", lambda: self._forest(generation.index),
                                      generation.index)
        elif used == "kdtree":
            outcomes = self._outcomes(self.generation(0).sha256, obj, "kdtree", self._kd, generation.index)
        return {
            "schema": EVALUATION_SCHEMA,
            "generation": generation.index,
            "generation_sha256": generation.sha256,
            "object": {"name": obj.name, "mesh_hash": obj.mesh_hash},
            "heuristic": kind,
            "heuristic_used": used,
            "fallback": fallback,
            "rstar_version": rstar_version,
            "grasps": self.grasps,
            "seed": self.seed,
            "iterations": self.iterations,
            "max_attempts": self.attempts,
            **summarise(outcomes),
            "values": per_grasp_values(outcomes),
            "gmctl_version": __version__,
        }


def evaluate_generation(store: Store, index: int, objects: Sequence[str | GraspObject], grasps: int = DEFAULT_GRASPS, seed: int = 0,
                        heuristics: Any = ("forest", "kdtree"), *, iterations: int = DEFAULT_ITERATIONS,
                        attempts: int = DEFAULT_ATTEMPTS, evaluator: Evaluator | None = None,
                        progress: Callable | None = None) -> list[dict]:
    """Plan ``grasps`` grasps per object with each heuristic of generation ``index``; summarise them.

    Parameters
    ----------
    store : gmctl.store.Store
    index : int
        The generation whose forest R is evaluated (``forest``; ``rstar`` falls back to it).
    objects : sequence of str or GraspObject
        Built-in names (see ``gmctl objects``) or loaded objects.
    grasps : int
        Grasps per object and heuristic (>= 1).
    seed : int
        Planning seed (>= 0), the same for every generation, so each sees the same planning seeds.
    heuristics : sequence of {"forest", "kdtree", "rstar"}
    iterations, attempts : int
        Planner settings.
    evaluator : Evaluator, optional
        Shares loaded objects and heuristics between calls (its grasps, seed and settings win).
    progress : callable, optional
        Called once per record made (``advance()``).

    Returns
    -------
    list of dict
        One ``gmctl.evaluation/1`` record per (object, heuristic), objects outer.

    Raises
    ------
    InputError
        No such generation, an unknown object or heuristic, bad counts.
    InsufficientDataError
        ``rstar`` asked for and the store has no R*.
    """
    evaluator = evaluator or Evaluator(store, grasps, seed, iterations, attempts)
    heuristics = list(heuristics)
    unknown = [h for h in heuristics if h not in KINDS]
    if unknown:
        raise InputError(f"unknown heuristic {unknown[0]!r}; choose from {', '.join(KINDS)}")
    evaluator.generation(int(index))  # a missing generation fails before anything is planned
    if "rstar" in heuristics:
        evaluator.rstar()
    records = []
    for obj in objects:
        for kind in heuristics:
            records.append(evaluator.evaluate(index, obj, kind))
            if progress is not None:
                progress()
    return records


# ---------------------------------------------------------------------------- selections
def parse_generations(text: str, available: list[int]) -> list[int]:
    """The generations named by ``all``, ``last``, a list ``0,5,10`` or a range ``0-100:10``.

    Parameters
    ----------
    text : str
    available : list of int
        The store's generations.

    Raises
    ------
    InputError
        Malformed text, or a generation the store does not have.
    """
    text = str(text).strip().lower()
    if not available:
        return []
    if text == "all":
        return sorted(available)
    if text == "last":
        return [max(available)]
    chosen = set()
    try:
        for part in (p.strip() for p in text.split(",")):
            if "-" in part:
                span, _, step_text = part.partition(":")
                first, last = (int(v) for v in span.split("-", 1))
                step = int(step_text) if step_text else 1
                if step < 1 or last < first:
                    raise ValueError(part)
                chosen |= {g for g in available if first <= g <= last and (g - first) % step == 0}
            else:
                chosen.add(int(part))
    except ValueError:
        raise InputError(f"--generations {text!r}: expected all, last, a list like 0,5,10 or a range "
                         "like 0-100:10") from None
    missing = sorted(chosen - set(available))
    if missing:
        raise InputError(f"no generation {missing[0]} in the store (it has {min(available)} to "
                         f"{max(available)}); pick from those")
    if not chosen:
        raise InputError(f"--generations {text!r} names none of the store's generations")
    return sorted(chosen)
