"""Generation files: one per generation of the grasping manifold, written once.

A generation file (schema ``gmctl.generation/1``) holds the manifold samples M_M, the GMM
fitted to them (empty for generation 0, which is uniform), the arrays of the trained forest R,
the held-out configurations, the statistics of the dream that made it, and its lineage
(parent index and the parent's ``content_sha256``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import h5py
import numpy as np

from gmctl.errors import InputError
from gmctl.store.h5io import (
    attr_int,
    attr_json,
    attr_str,
    dumps_attr,
    open_checked,
    read_arrays,
    read_dataset,
    stamp,
    write_arrays,
)
from gmctl.store.layout import CHECKSUM_ATTRIBUTE, GENERATION_SCHEMA

N_JOINTS = 7


@dataclass
class GenerationData:
    """What a dream (or the bootstrap) produces; written by ``Store.write_generation``.

    Parameters
    ----------
    samples : ndarray, shape (N, 7)
        Manifold samples M_M (joint configurations, rad).
    forest_arrays : dict of str -> ndarray
        ``ProbabilisticForest.to_arrays()`` of the forest R trained on ``samples``.
    holdout : ndarray, shape (H, 7)
        Configurations held out of training (for the report's errors).
    seed : int
        The seed the generation was made with.
    params : dict
        Parameters: beta, rho, sigma, n_samples, m_max, forest settings ... (JSON-able).
    parent : int
        Index of the generation this one was derived from (-1 for generation 0).
        ``write_generation`` refuses when the newest generation is another.
    parent_sha256 : str, optional
        The parent's ``content_sha256`` as read when the dream started; when given, a parent
        rewritten meanwhile is refused too.
    gmm : dict, optional
        ``weights`` (m,), ``means`` (m, 7), ``covariances`` (m, 7, 7); None or m = 0 for the
        uniform generation 0.
    n_r : ndarray of int, shape (n,)
        New samples drawn around each consumed experience.
    experience_joints : ndarray, shape (n, 7)
        The experiences consumed.
    consumed_batches : list of str
        Names of the experience batches consumed.
    baseline : ndarray, shape (B, 7)
        Uniform C_free configurations of the kd-tree baseline, drawn independently of
        ``samples`` (generation 0 only; no rows in later generations).
    stats : dict
        new_samples (|S_n|), components, holdout_error_m, kdtree_holdout_error_m, timings_s {...}.
    """

    samples: np.ndarray
    forest_arrays: dict
    holdout: np.ndarray
    seed: int
    params: dict
    parent: int = -1
    parent_sha256: str | None = None
    gmm: dict | None = None
    n_r: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    experience_joints: np.ndarray = field(default_factory=lambda: np.zeros((0, N_JOINTS)))
    consumed_batches: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    baseline: np.ndarray = field(default_factory=lambda: np.zeros((0, N_JOINTS)))

    def checked(self) -> "GenerationData":
        """A copy with arrays of the right dtype; raises ``InputError`` on a wrong shape."""
        samples = _float_array(self.samples, (None, N_JOINTS), "samples")
        holdout = _float_array(self.holdout, (None, N_JOINTS), "holdout")
        baseline = _float_array(self.baseline, (None, N_JOINTS), "baseline")
        experience_joints = _float_array(self.experience_joints, (None, N_JOINTS), "experience_joints")
        n_r = np.asarray(self.n_r)
        if n_r.ndim != 1 or n_r.shape[0] != experience_joints.shape[0]:
            raise InputError(f"generation data: n_r has shape {n_r.shape}, expected "
                             f"({experience_joints.shape[0]},), one count per consumed experience")
        if n_r.size and (not np.all(np.isfinite(n_r)) or np.any(n_r != np.round(n_r))):
            raise InputError("generation data: n_r must hold whole numbers of new samples")
        gmm = self.gmm or {}
        weights = _float_array(gmm.get("weights", np.zeros(0)), (None,), "gmm weights")
        m = weights.shape[0]
        means = _float_array(gmm.get("means", np.zeros((0, N_JOINTS))), (m, N_JOINTS), "gmm means")
        covariances = _float_array(gmm.get("covariances", np.zeros((0, N_JOINTS, N_JOINTS))),
                                   (m, N_JOINTS, N_JOINTS), "gmm covariances")
        if not isinstance(self.forest_arrays, dict):
            raise InputError("generation data: forest_arrays must be a dict of arrays (to_arrays())")
        consumed = [str(b) for b in self.consumed_batches]
        if len(set(consumed)) != len(consumed):
            raise InputError("generation data: consumed_batches lists a batch twice")
        return GenerationData(samples=samples, forest_arrays=dict(self.forest_arrays), holdout=holdout,
                              seed=int(self.seed), params=dict(self.params), parent=int(self.parent),
                              parent_sha256=self.parent_sha256,
                              gmm={"weights": weights, "means": means, "covariances": covariances},
                              n_r=n_r.astype(np.int64), experience_joints=experience_joints,
                              consumed_batches=consumed, stats=dict(self.stats), baseline=baseline)


def _float_array(value: Any, shape: Any, what: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != len(shape) or any(s is not None and a != s for a, s in zip(array.shape, shape, strict=True)):
        wanted = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise InputError(f"generation data: {what} has shape {array.shape}, expected {wanted}")
    return array


def fill_generation(data: GenerationData, index: int, parent_sha256: str) -> Callable[[h5py.Group], None]:
    """The ``fill(h5)`` function that writes ``data`` as generation ``index`` (data already checked)."""

    def fill(h5: h5py.Group) -> None:
        h5.create_dataset("manifold/samples", data=data.samples)
        for name in ("weights", "means", "covariances"):
            h5.create_dataset(f"gmm/{name}", data=(data.gmm or {})[name])
        write_arrays(h5.require_group("forest"), data.forest_arrays, "forest_arrays")
        h5.create_dataset("holdout/joints", data=data.holdout)
        h5.create_dataset("baseline/joints", data=data.baseline)
        h5.create_dataset("stats/n_r", data=data.n_r)
        h5.create_dataset("stats/experience_joints", data=data.experience_joints)
        stamp(h5, GENERATION_SCHEMA, {
            "generation": np.int64(index),
            "parent": np.int64(index - 1),
            "parent_sha256": parent_sha256,
            "seed": np.int64(data.seed),
            "params": dumps_attr(data.params),
            "consumed_batches": dumps_attr(list(data.consumed_batches)),
            "stats": dumps_attr(data.stats),
        })

    return fill


@dataclass(frozen=True)
class GenerationInfo:
    """What ``Store.generations()`` lists about one generation (no big arrays loaded).

    Attributes
    ----------
    index, parent : int
    path : Path
    created : str
        ISO UTC time of writing.
    n_samples : int
        |M_M|, the number of manifold samples.
    n_experiences : int
        Experiences consumed by the dream that made it.
    seed : int
    stats, params : dict
    consumed : list of str
        The experience batches consumed.
    sha256, parent_sha256 : str
        Its ``content_sha256`` and its parent's ('' for generation 0).
    """

    index: int
    path: Path
    created: str
    n_samples: int
    n_experiences: int
    seed: int
    parent: int
    stats: dict
    params: dict
    consumed: list
    sha256: str
    parent_sha256: str


def read_info(path: Path) -> GenerationInfo:
    """The attributes and sizes of a generation file (refuses foreign or unknown files)."""
    with open_checked(path, GENERATION_SCHEMA) as h5:
        return _info(h5, path)


def _info(h5: h5py.Group, path: Path) -> GenerationInfo:
    samples = h5.get("manifold/samples")
    experience_joints = h5.get("stats/experience_joints")
    return GenerationInfo(
        index=attr_int(h5, "generation", path), path=Path(path), created=attr_str(h5, "created", path),
        n_samples=int(samples.shape[0]) if samples is not None and samples.ndim == 2 else 0,
        n_experiences=int(experience_joints.shape[0]) if experience_joints is not None else 0,
        seed=attr_int(h5, "seed", path), parent=attr_int(h5, "parent", path),
        stats=attr_json(h5, "stats", path), params=attr_json(h5, "params", path),
        consumed=list(attr_json(h5, "consumed_batches", path)),
        sha256=attr_str(h5, CHECKSUM_ATTRIBUTE, path), parent_sha256=attr_str(h5, "parent_sha256", path))


class Generation:
    """One stored generation: attributes parsed at once, arrays read when first used.

    Parameters
    ----------
    info : GenerationInfo
    eager : bool
        Read every array now (the file is then not touched again).

    Attributes
    ----------
    samples : ndarray, shape (N, 7)
    gmm : dict or None
        ``weights`` (m,), ``means`` (m, 7), ``covariances`` (m, 7, 7); None for the uniform
        generation 0.
    forest_arrays : dict of str -> ndarray
    holdout : ndarray, shape (H, 7)
    n_r : ndarray of int, shape (n,)
    experience_joints : ndarray, shape (n, 7)
    """

    def __init__(self, info: GenerationInfo, eager: bool = False):
        self.info = info
        self._cache: dict = {}
        if eager:
            self.load()

    # the attributes of the file, parsed
    index = property(lambda self: self.info.index)
    path = property(lambda self: self.info.path)
    parent = property(lambda self: self.info.parent)
    seed = property(lambda self: self.info.seed)
    params = property(lambda self: self.info.params)
    stats = property(lambda self: self.info.stats)
    consumed_batches = property(lambda self: self.info.consumed)
    sha256 = property(lambda self: self.info.sha256)
    created = property(lambda self: self.info.created)

    def load(self) -> "Generation":
        """Read every array into memory (after checking the file's checksum); returns self."""
        with open_checked(self.path, GENERATION_SCHEMA, verify=True) as h5:
            for name, read in _READERS.items():
                self._cache[name] = read(h5)
        return self

    def _get(self, name: str) -> Any:
        if name not in self._cache:
            # every read checks the whole file's checksum (hashed once per process, h5io.check_digest):
            # a damaged generation is never used
            with open_checked(self.path, GENERATION_SCHEMA, verify=True) as h5:
                self._cache[name] = _READERS[name](h5)
        return self._cache[name]

    @property
    def samples(self) -> np.ndarray:
        return self._get("samples")

    @property
    def gmm(self) -> dict | None:
        return self._get("gmm")

    @property
    def forest_arrays(self) -> dict:
        return self._get("forest_arrays")

    @property
    def holdout(self) -> np.ndarray:
        return self._get("holdout")

    @property
    def baseline(self) -> np.ndarray:
        """Uniform C_free samples of the kd-tree baseline (generation 0; empty elsewhere)."""
        return self._get("baseline")

    @property
    def n_r(self) -> np.ndarray:
        return self._get("n_r")

    @property
    def experience_joints(self) -> np.ndarray:
        return self._get("experience_joints")

    def __repr__(self):
        return f"Generation({self.index}, {self.info.n_samples} samples, {self.path})"


def _gmm(h5: h5py.Group) -> dict | None:
    if "gmm/weights" not in h5 or h5["gmm/weights"].shape[0] == 0:
        return None
    return {name: read_dataset(h5[f"gmm/{name}"]) for name in ("weights", "means", "covariances")}


#: How each array of a generation file is read, by attribute name of ``Generation``.
_READERS = {
    "samples": lambda h5: read_dataset(h5["manifold/samples"]),
    "gmm": _gmm,
    "forest_arrays": lambda h5: read_arrays(h5["forest"]),
    "holdout": lambda h5: read_dataset(h5["holdout/joints"]),
    "baseline": lambda h5: read_dataset(h5["baseline/joints"]),
    "n_r": lambda h5: read_dataset(h5["stats/n_r"]),
    "experience_joints": lambda h5: read_dataset(h5["stats/experience_joints"]),
}
