"""Stochastic search for a fingertip grasp down the HFTS, maximising Gamma = Q + alpha R (Eq. 4).

The algorithm is that of the HFTS planner (``shared/reference/hfts-planner.md``): a grasp node is
one HFTS node per fingertip (finger1, thumb, finger2), three distinct contacts. Start at a random
triple of distinct top-level nodes; at each level run ``iterations`` (40, the paper's value) of
stochastic hill climbing, each proposing a neighbour (one finger moves to another node of its
level under the same parent; at the top level a finger may also swap nodes with another finger)
and accepting it when Gamma improves; then descend: each finger's node is replaced by one of its
children (a leaf stays), the triple of children with the highest bound on Gamma.

Objective. ``Q`` is the Ferrari-Canny Q1 of the three node contacts
(:func:`gmctl.grasp.quality.ferrari_canny`: torques divided by ``obj.torque_scale`` about
``obj.center_mass``, ``mu = DEFAULT_MU``, the one definition of gmctl). ``R`` is the heuristic's
reach for the contacts' grasp code (``forest``: log density, ``kdtree``: minus the distance).
``kind="rstar"`` makes the objective R*'s posterior alone (Sec. III-D): no Q, and the input is
(code, r). ``alpha`` defaults per heuristic (:data:`DEFAULT_ALPHA`) so that alpha R spans about
what Q spans (measured, see the constant).

Speed. A level's neighbours live in a small table: at the top level all ordered triples of
distinct top-level nodes (12 * 11 * 10 = 1320), below it the product of the three fingers'
sibling sets (at most 4**3 = 64). The search evaluates a level's whole table at once: one
heuristic call and the exact Q1 of every row by the batched polygon method
(:func:`gmctl.grasp.polygon_q1.exact_q1_rows`, compiled, no qhull). Rows that method leaves open
(two contacts on one plane, say) go through the vectorised necessary condition for force closure
(:func:`~gmctl.grasp.quality.possible_from_wrenches`; where it fails Q is exactly 0), and those
that pass get a vectorised upper bound on Q1 instead (the support function of
the wrench hull in a few refined directions, since Q1 = min over unit d of max_i d . w_i), and
qhull (about 1 ms) runs only for such a proposal whose bound ``Q_upper + alpha R`` beats the
current Gamma. Exact Q1 values are cached per contact triple (up to a cyclic rotation, under
which Q1 is unchanged) and tables per parent triple, so later attempts and grasps on the same
object reuse them. The Gamma compared is always exact, so the
search takes the same steps as one that ran qhull on every proposal.

A lower table whose lists are a cyclic rotation of an evaluated table's, (B, C, A) after
(A, B, C), holds the same triples rotated, whose wrench sets, and so Q1, are the same: its
quality part is that table's, rows permuted (:meth:`SearchSpace._rotated_quality`; 15% of the
lower tables' rows on box, 6% on rivella; the same values to round-off, as for the Q1 cache).

The top-level table's quality part (which triples can close force, their exact Q1 or bound)
depends on the hierarchy's top nodes, the object's centre of mass and torque scale, ``mu`` and
``edges`` only: not on the heuristic, alpha or the seed. Given a ``quality_cache`` (the store,
which also caches the hierarchy), it is kept there under a key hashed from those inputs, so only
an object's first plan pays for it (0.1 to 0.5 s for 1320 triples: the rows the polygon method
leaves open get their qhull Q1 then, once, instead of lazily in every plan). The values come
back bit for bit, so a search on a cached table takes the same steps (the tests compare them).

Measured and left out (forest, 20 grasps on rivella and box, generation 0): computing Q1 only for
the lower-table rows that can still win does not pay, because no cheap bound is tight enough.
Rows whose bound + alpha R reaches the best exact Gamma: with the 12 signed torque axes 87% (rivella)
and 99% (box); with the exact facet normal of a sibling row 74% and 90%; with 30 subgradient steps
43% and 65%, at 0.02 ms a row against the numpy polygon method's 0.05 ms; with 50 steps 11% and
23%, at more than the polygon method costs. The compiled polygon method (0.01 ms a row) makes
bounds pay even less.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from typing import Any, Protocol, Sequence

import numpy as np
from numpy.typing import ArrayLike

from gmctl import defaults
from gmctl.errors import InputError, PlanningError
from gmctl.grasp.code import contact_radius, grasp_code
from gmctl.grasp.polygon_q1 import exact_q1_rows

# Q1 of one wrench set, the last step of ferrari_canny: the search reuses the table's wrenches
# instead of rebuilding them (and re-running the necessary condition) per call.
from gmctl.grasp.quality import (
    DEFAULT_EDGES,
    DEFAULT_MU,
    contact_wrenches,
    hull_q1,
    possible_from_wrenches,
    q1_upper_bound,
)
from gmctl.heuristic.base import KINDS  # the kinds the search accepts
from gmctl.objects import GraspObject
from gmctl.planner.hfts import Hierarchy

# the planner's defaults live in gmctl.defaults (command-line help shows them without loading this)
DEFAULT_ITERATIONS = defaults.PLANNER_ITERATIONS
DEFAULT_ATTEMPTS = defaults.PLANNER_ATTEMPTS
DEFAULT_ALPHA = dict(defaults.PLANNER_ALPHA)
#: Subgradient steps of the Q1 upper bound on the lower levels' small tables (more: a tighter bound
#: and fewer qhull calls, but more numpy per table), and on the top-level table (built once per
#: object and search space, so it can afford a tight bound).
BOUND_ITERATIONS = 50
TOP_BOUND_ITERATIONS = 40
#: Part of the top-level quality cache key: raise it when the cached arrays or their meaning change.
QUALITY_CACHE_VERSION = 2
#: The arrays of a table's quality part, as the quality cache holds them.
_QUALITY_ARRAYS = ("possible", "q_upper", "known", "directions")


class QualityCache(Protocol):
    """Where the top-level quality table is kept (a ``gmctl.store.Store``, as for hierarchies).

    ``cache_get`` returns None on a miss, else the arrays (a dict) or a pair ``(arrays, meta)``.
    """

    def cache_get(self, key: str) -> Any: ...

    def cache_put(self, key: str, arrays: dict, meta: dict | None = None) -> Any: ...


def default_alpha(kind: str) -> float | None:
    """The default alpha of a heuristic kind (None for ``rstar``)."""
    check_kind(kind)
    return DEFAULT_ALPHA[kind]


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise InputError(f"unknown heuristic {kind!r}; use one of {', '.join(KINDS)}")
    return kind


# ------------------------------------------------------------------ the search space
@dataclass
class LevelTable:
    """All candidate triples of one level of the search, evaluated at once.

    Attributes
    ----------
    lists : tuple of 3 np.ndarray
        Each finger's candidate nodes; the table is their product, flat index
        ``(i * len(b) + j) * len(c) + k``.
    nodes : np.ndarray, shape (K, 3)
        Node triple of every row.
    valid : np.ndarray, shape (K,), bool
        The three nodes are distinct.
    reach : np.ndarray, shape (K,)
        Heuristic reach R (-inf where invalid).
    theta : np.ndarray, shape (K, 7)
        Heuristic hand configuration.
    possible : np.ndarray, shape (K,), bool
        Force closure is possible (Q is exactly 0 where not).
    q_upper : np.ndarray, shape (K,)
        Upper bound on Q1 (0 where not possible), Q1 itself where ``known``.
    wrenches : np.ndarray, shape (K, M, 6)
        Contact wrenches of the rows where force closure is possible (zeros elsewhere).
    directions : np.ndarray, shape (K, 6)
        The wrench-space direction that gave each row's bound (zeros where ``known``).
    known : np.ndarray, shape (K,), bool, optional
        ``q_upper`` is the exact Q1 (the polygon method decided the row; else qhull does, lazily).
    """

    lists: tuple
    nodes: np.ndarray
    valid: np.ndarray
    reach: np.ndarray
    theta: np.ndarray
    possible: np.ndarray
    q_upper: np.ndarray
    wrenches: np.ndarray
    directions: np.ndarray
    known: np.ndarray | None = None

    @property
    def shape(self) -> tuple:
        return tuple(len(values) for values in self.lists)


@dataclass
class SearchResult:
    """One search's grasp.

    Attributes
    ----------
    nodes : np.ndarray, shape (3,), int
        HFTS node per fingertip (finger1, thumb, finger2).
    positions, normals : np.ndarray, shape (3, 3)
        The contacts (node means) and their outward unit normals, object frame.
    code : np.ndarray, shape (6,)
    r : float
        Contact radius (Sec. III-D).
    theta : np.ndarray, shape (7,)
        The heuristic's hand configuration for the contacts.
    reach : float
        The heuristic's R (R* posterior for ``rstar``).
    quality : float or None
        Exact Q1 of the contacts (None for ``rstar``, which does not compute it).
    objective : float
        Gamma of the grasp.
    levels : int
        Levels searched.
    proposals : int
        Proposals looked at (all levels).
    exact_evaluations : int
        Proposals whose exact Gamma was needed (the rest were pruned by the bound).
    """

    nodes: np.ndarray
    positions: np.ndarray
    normals: np.ndarray
    code: np.ndarray
    r: float
    theta: np.ndarray
    reach: float
    quality: float | None
    objective: float
    levels: int
    proposals: int
    exact_evaluations: int


@dataclass
class SearchStats:
    """Counters and time (s) spent, accumulated over every search of a space."""

    heuristic_calls: int = 0
    heuristic_rows: int = 0
    qhull_calls: int = 0
    q_cache_hits: int = 0
    table_hits: int = 0
    table_rotations: int = 0
    table_exact: int = 0
    time_heuristic: float = 0.0
    time_q1: float = 0.0
    time_bound: float = 0.0
    time_search: float = 0.0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class SearchSpace:
    """A hierarchy, an object and a heuristic: everything a search needs, with its caches.

    Parameters
    ----------
    hierarchy : gmctl.planner.hfts.Hierarchy
    center : np.ndarray, shape (3,)
        The object's centre of mass (torque origin of Q1; r is measured from it).
    torque_scale : float
        The object's torque scale L (m).
    heuristic : object
        ``predict(X (K, p)) -> theta (K, 7), reach (K,)``; p = 6 (forest, kdtree) or 7 (rstar).
    kind : {"forest", "kdtree", "rstar"}
    alpha : float, optional
        Weight of R (default :data:`DEFAULT_ALPHA`); unused for ``rstar``.
    mu : float
        Friction coefficient of Q1 (default: gmctl's one ``DEFAULT_MU``).
    edges : int
        Friction cone edges of Q1.
    bound_iterations, top_bound_iterations : int
        Refinement steps of the Q1 upper bound below the top level and at it.
    prune : bool
        Skip qhull for proposals whose bound cannot beat the current Gamma (True). False runs
        qhull on every proposal: slower, and the same grasps (the tests check that).
    quality_cache : QualityCache, optional
        Where the top-level table's quality part is kept between plans (module docstring).
    """

    def __init__(self, hierarchy: Hierarchy, center: ArrayLike, torque_scale: float, heuristic: Any, kind: str,
                 alpha: float | None = None, mu: float = DEFAULT_MU, edges: int = DEFAULT_EDGES,
                 bound_iterations: int = BOUND_ITERATIONS, top_bound_iterations: int = TOP_BOUND_ITERATIONS,
                 prune: bool = True, quality_cache: QualityCache | None = None) -> None:
        self.kind = check_kind(kind)
        self.tree = hierarchy
        self.center = np.asarray(center, float)
        self.torque_scale = float(torque_scale)
        self.heuristic = heuristic
        self.uses_quality = kind != "rstar"
        chosen = DEFAULT_ALPHA[kind] if alpha is None else alpha
        #: weight of R in Gamma (None for ``rstar``, whose objective is R* alone)
        self.alpha: float | None = float(chosen) if self.uses_quality and chosen is not None else None
        if self.uses_quality and (self.alpha is None or not np.isfinite(self.alpha)):
            raise InputError(f"alpha must be a finite number, got {alpha}")
        self._weight = self.alpha if self.alpha is not None else 0.0   # alpha as a float, for the arithmetic
        self.mu = float(mu)
        self.edges = int(edges)
        self.bound_iterations = int(bound_iterations)
        self.top_bound_iterations = int(top_bound_iterations)
        self.prune = bool(prune)
        self.quality_cache = quality_cache
        #: take a table's quality part from its lists' cyclic rotation when evaluated (False: compute it)
        self.reuse_rotations = True
        self.stats = SearchStats()
        self._q1: dict[tuple[int, int, int], float] = {}
        self._tables: dict[tuple, LevelTable] = {}
        #: bound iterations each table's open rows were bounded with (a rotated table must match)
        self._table_iterations: dict[tuple, int] = {}
        self.start_level, self.start_nodes = self._find_start_level()

    @classmethod
    def for_object(cls, hierarchy: Hierarchy, obj: GraspObject, heuristic: Any, kind: str,
                   alpha: float | None = None, **kwargs: Any) -> "SearchSpace":
        """The search space of a ``GraspObject`` (its centre of mass and torque scale)."""
        return cls(hierarchy, obj.center_mass, obj.torque_scale, heuristic, kind, alpha=alpha, **kwargs)

    def _find_start_level(self) -> tuple[int, np.ndarray]:
        tree = self.tree
        for level in range(1, tree.depth + 1):
            nodes = tree.nodes_at(level)
            if nodes.shape[0] >= 3:
                return level, nodes
        raise PlanningError(f"the object's surface gave fewer than 3 distinct contact clusters "
                            f"({tree.meta.get('points_used', '?')} points); sample more surface points "
                            "or use a larger mesh")

    # -------------------------------------------------------------- exact values
    def exact_quality(self, table: LevelTable, row: int) -> float:
        """Exact Q1 of a table row: ``ferrari_canny`` of its contacts, from the table's wrenches.

        Cached per node triple up to a cyclic rotation (which leaves the wrench set, hence Q1,
        unchanged: each contact's tangent basis is built from its neighbours in the cycle).
        """
        if not table.possible[row]:
            return 0.0  # ferrari_canny gives exactly 0 where the necessary condition fails
        if table.known is not None and table.known[row]:
            self.stats.table_exact += 1
            return float(table.q_upper[row])  # computed exactly with the table
        value, cached = self._hull_q1(table.nodes[row], table.wrenches[row])
        if cached:
            self.stats.q_cache_hits += 1
        return value

    def _hull_q1(self, nodes: np.ndarray, wrenches: np.ndarray) -> tuple[float, bool]:
        """qhull's Q1 of a node triple (3,) with its wrenches (M, 6), cached per cyclic rotation
        of the triple; and whether it came from the cache."""
        a, b, c = (int(v) for v in nodes)
        key = min((a, b, c), (b, c, a), (c, a, b))
        value = self._q1.get(key)
        if value is not None:
            return value, True
        start = time.perf_counter()
        value = float(hull_q1(wrenches))
        self.stats.time_q1 += time.perf_counter() - start
        self.stats.qhull_calls += 1
        self._q1[key] = value
        return value, False

    def exact_gamma(self, table: LevelTable, row: int) -> tuple[float, float | None]:
        """Exact Gamma of a table row and its Q (None for ``rstar``)."""
        if not self.uses_quality:
            return float(table.reach[row]), None
        q = self.exact_quality(table, row)
        return q + self._weight * float(table.reach[row]), q

    def gamma_upper(self, table: LevelTable) -> np.ndarray:
        """Upper bound on Gamma of every row, shape (K,) (exact for ``rstar``)."""
        if not self.uses_quality:
            return table.reach
        if not self.prune:
            return np.where(table.valid, np.inf, -np.inf)
        with np.errstate(invalid="ignore"):  # alpha = 0 times the -inf of invalid rows
            upper = table.q_upper + self._weight * table.reach
        return np.where(table.valid, upper, -np.inf)

    # -------------------------------------------------------------- tables
    def inputs(self, positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Heuristic input of contact triples (K, 3, 3): the code (K, 6), plus r for R* (K, 7)."""
        code = grasp_code(positions, normals)
        if self.kind == "rstar":
            return np.hstack([code, contact_radius(positions, self.center)[:, None]])
        return code

    def top_table(self) -> LevelTable:
        """The top level's table: all ordered triples of distinct start nodes, its quality part kept
        in ``quality_cache`` when there is one."""
        top = self.start_nodes
        return self.table((top, top, top), bound_iterations=self.top_bound_iterations,
                          keep_quality=self.quality_cache is not None)

    def quality_key(self, lists: tuple[np.ndarray, ...], iterations: int) -> str:
        """The quality cache key of a table: a hash of everything its quality part depends on."""
        digest = hashlib.sha256()
        for values in lists:
            digest.update(np.ascontiguousarray(self.tree.position[values], dtype=float).tobytes())
            digest.update(np.ascontiguousarray(self.tree.normal[values], dtype=float).tobytes())
            digest.update(b"|")
        digest.update(np.ascontiguousarray(self.center, dtype=float).tobytes())
        digest.update(repr((self.torque_scale, self.mu, self.edges, int(iterations), QUALITY_CACHE_VERSION,
                            self.uses_quality)).encode())
        return "q1table-" + digest.hexdigest()[:32]

    def _cached_quality(self, key: str, k: int) -> dict | None:
        """The quality arrays of a table of ``k`` rows from the cache, None on a miss or a foreign entry."""
        assert self.quality_cache is not None
        found = self.quality_cache.cache_get(key)
        if found is None:
            return None
        arrays = found[0] if isinstance(found, tuple) else found
        try:
            values = {name: np.asarray(arrays[name]) for name in _QUALITY_ARRAYS}
        except (KeyError, TypeError):
            return None
        shapes = {"possible": (k,), "q_upper": (k,), "known": (k,), "directions": (k, 6)}
        if any(values[name].shape != shape for name, shape in shapes.items()):
            return None
        return {"possible": values["possible"].astype(bool), "q_upper": values["q_upper"].astype(float),
                "known": values["known"].astype(bool), "directions": values["directions"].astype(float)}

    def table(self, lists: Sequence[ArrayLike], bound_iterations: int | None = None,
              keep_quality: bool = False) -> LevelTable:
        """The (cached) table of the product of three candidate lists.

        Parameters
        ----------
        lists : sequence of 3 int arrays
            Each finger's candidate nodes.
        bound_iterations : int, optional
            Refinement steps of the Q1 bound (default ``self.bound_iterations``).
        keep_quality : bool
            Take the quality part from ``quality_cache`` (and put it there when missing).
        """
        arrays = tuple(np.asarray(values, dtype=np.int64) for values in lists)
        key = tuple(tuple(values.tolist()) for values in arrays)
        found = self._tables.get(key)
        if found is not None:
            self.stats.table_hits += 1
            return found
        grid = np.stack(np.meshgrid(*arrays, indexing="ij"), axis=-1).reshape(-1, 3)
        valid = (grid[:, 0] != grid[:, 1]) & (grid[:, 1] != grid[:, 2]) & (grid[:, 0] != grid[:, 2])
        k = grid.shape[0]
        reach = np.full(k, -np.inf)
        theta = np.zeros((k, 7))
        possible = np.zeros(k, dtype=bool)
        q_upper = np.zeros(k)
        known = np.zeros(k, dtype=bool)
        directions = np.zeros((k, 6))
        wrenches = np.zeros((k, 3 * self.edges, 6)) if self.uses_quality else np.zeros((k, 0, 6))
        rows = np.flatnonzero(valid)
        if rows.size:
            positions = self.tree.position[grid[rows]]
            normals = self.tree.normal[grid[rows]]
            start = time.perf_counter()
            theta_rows, reach_rows = self.heuristic.predict(self.inputs(positions, normals))
            self.stats.time_heuristic += time.perf_counter() - start
            self.stats.heuristic_calls += 1
            self.stats.heuristic_rows += rows.size
            theta[rows] = np.asarray(theta_rows, float)
            reach_rows = np.asarray(reach_rows, float)
            # a heuristic may say -inf (unreachable); keep the comparison well defined
            reach[rows] = np.where(np.isfinite(reach_rows), reach_rows, np.finfo(float).min / 4)
            if self.uses_quality:
                start = time.perf_counter()
                iterations = self.bound_iterations if bound_iterations is None else bound_iterations
                kept_key = self.quality_key(arrays, iterations) if keep_quality and self.quality_cache else None
                kept = self._cached_quality(kept_key, k) if kept_key is not None else None
                rotated = self._rotated_quality(key, iterations) if kept is None and self.reuse_rotations else None
                if rotated is not None:
                    possible, q_upper, known, directions, wrenches = rotated
                    self.stats.table_rotations += 1
                elif kept is not None:
                    possible, q_upper, known, directions = (kept[name] for name in _QUALITY_ARRAYS)
                    # only the rows qhull may still be asked about need their wrenches
                    open_rows = np.flatnonzero(possible & ~known)
                    if open_rows.size:
                        open_nodes = grid[open_rows]
                        wrenches[open_rows] = contact_wrenches(self.tree.position[open_nodes],
                                                               self.tree.normal[open_nodes], self.center,
                                                               self.torque_scale, mu=self.mu, edges=self.edges)[0]
                else:
                    row_wrenches, valid_normals = contact_wrenches(positions, normals, self.center,
                                                                   self.torque_scale, mu=self.mu, edges=self.edges)
                    usable = np.flatnonzero(valid_normals)
                    if usable.size:
                        self._fill_quality(rows[usable], row_wrenches[usable], normals[usable],
                                           _QualityParts(possible, q_upper, known, directions, wrenches), iterations)
                    if kept_key is not None:
                        assert self.quality_cache is not None
                        self._settle_open_rows(grid, wrenches, possible, q_upper, known, directions)
                        self.quality_cache.cache_put(kept_key, {"possible": possible, "q_upper": q_upper, "known": known,
                                                           "directions": directions},
                                                     {"rows": int(k), "edges": self.edges, "mu": self.mu})
                self.stats.time_bound += time.perf_counter() - start
        table = LevelTable(lists=arrays, nodes=grid, valid=valid, reach=reach, theta=theta, possible=possible,
                           q_upper=q_upper, wrenches=wrenches, directions=directions, known=known)
        self._tables[key] = table
        if self.uses_quality:
            self._table_iterations[key] = self.bound_iterations if bound_iterations is None else bound_iterations
        return table

    def _settle_open_rows(self, grid: np.ndarray, wrenches: np.ndarray, possible: np.ndarray, q_upper: np.ndarray,
                          known: np.ndarray, directions: np.ndarray) -> None:
        """Exact Q1 (qhull) of the rows the polygon method left open, for a table that is kept.

        A kept table is computed once per hierarchy, so the qhull calls the searches would make
        lazily (about 1 ms each; a third of box's top level) are made once here; each value is
        the Q1 cache's (:meth:`exact_quality`), so the searches take the same steps.
        """
        for row in np.flatnonzero(possible & ~known).tolist():
            q_upper[row], known[row] = self._hull_q1(grid[row], wrenches[row])[0], True
            directions[row] = 0.0

    def _rotated_quality(self, key: tuple, iterations: int) -> tuple[np.ndarray, ...] | None:
        """The quality part of a table from an evaluated table of its lists in cyclic rotation, or None.

        Row (i, j, k) of lists (A, B, C) is the triple (A_i, B_j, C_k); row (j, k, i) of the table of
        (B, C, A) is (B_j, C_k, A_i), a cyclic rotation of it: the same wrench set, so the same
        necessary condition and Q1 (to round-off, as for the Q1 cache of :meth:`exact_quality`).

        Returns
        -------
        (possible (K,), q_upper (K,), known (K,), directions (K, 6), wrenches (K, M, 6)), or None
        """
        shape = tuple(len(values) for values in key)
        for shift in (1, 2):
            other_key = key[shift:] + key[:shift]
            other = self._tables.get(other_key) if other_key != key else None
            if other is None or self._table_iterations.get(other_key) != iterations:
                continue
            # our axis m is the other table's axis (m - shift) % 3
            order = [(m - shift) % 3 for m in range(3)]
            assert tuple(other.shape[i] for i in order) == shape
            known = other.known if other.known is not None else np.zeros(other.possible.shape, dtype=bool)
            return tuple(_rotated_rows(values, other.shape, order) for values in (
                other.possible, other.q_upper, known, other.directions, other.wrenches))
        return None

    def _fill_quality(self, rows: np.ndarray, row_wrenches: np.ndarray, normals: np.ndarray, parts: "_QualityParts",
                      iterations: int) -> None:
        """The quality part of a table's rows: exact Q1 (``known``) where the polygon method decides it.

        Every row at once (:func:`gmctl.grasp.polygon_q1.exact_q1_rows`, about 0.01 ms a row): a
        set it decides has its exact Q1, so it needs no necessary condition first (a set that
        fails the condition has Q1 far below ``Q1_MIN``: its wrenches have a support of at most
        ``WRENCH_RANK_RTOL`` times their largest component in some direction, or a rank below 6
        to that tolerance, and either bounds Q1). The condition
        (:func:`~gmctl.grasp.quality.possible_from_wrenches`, whose SVD cost more than the polygon
        method now) runs on the rows it leaves open; those that pass keep an upper bound
        (``iterations`` steps) and go to qhull lazily, when the hill climbing needs them.

        Parameters
        ----------
        rows : ndarray of int, shape (R,)
            The table rows, distinct contacts with usable normals.
        row_wrenches : ndarray, shape (R, 3 E, 6)
            Their edge wrenches.
        normals : ndarray, shape (R, 3, 3)
            Their contact normals.
        parts : _QualityParts
            The table's arrays, filled in place at ``rows``.
        iterations : int
        """
        exact, open_rows = exact_q1_rows(row_wrenches, self.edges)
        # a decided Q1 of 0 is "not possible" (Q exactly 0), as the necessary condition says
        hopeful = np.flatnonzero(~open_rows & (exact > 0.0))
        parts.possible[rows[hopeful]] = True
        parts.q_upper[rows[hopeful]] = exact[hopeful]
        parts.known[rows[hopeful]] = True
        if open_rows.any():
            undecided = np.flatnonzero(open_rows)
            passing = undecided[possible_from_wrenches(row_wrenches[undecided], np.ones(undecided.size, dtype=bool),
                                                       normals[undecided])]
            if passing.size:
                parts.possible[rows[passing]] = True
                parts.q_upper[rows[passing]], parts.directions[rows[passing]] = q1_upper_bound(row_wrenches[passing],
                                                                                              iterations)
                hopeful = np.concatenate([hopeful, passing])
        # qhull may be asked about the open rows, and a rotated table takes every possible row's
        parts.wrenches[rows[hopeful]] = row_wrenches[hopeful]

    def descent_start(self, table: LevelTable) -> int:
        """Where the hill climbing of a lower level starts: the children with the best bound on Gamma.

        The bound is a fixed function of the table (not of what the caches hold, nor of
        ``prune``), so the grasp of a seed stays the same. Starting there rather than at the
        best R alone gave a higher final Gamma with half the qhull calls on rivella and box.
        """
        if not self.uses_quality:
            score = table.reach
        else:
            with np.errstate(invalid="ignore"):
                score = table.q_upper + self._weight * table.reach
        return int(np.argmax(np.where(table.valid, score, -np.inf)))

    def candidates(self, node: int) -> np.ndarray:
        """A finger's candidates one level down: the node's children, or the node if a leaf."""
        children = self.tree.children(node)
        return children if children.size else np.array([node], dtype=np.int64)


@dataclass(frozen=True)
class _QualityParts:
    """The quality arrays of a table being built (see :class:`LevelTable`), filled in place."""

    possible: np.ndarray
    q_upper: np.ndarray
    known: np.ndarray
    directions: np.ndarray
    wrenches: np.ndarray


def _rotated_rows(values: np.ndarray, shape: tuple, order: list[int]) -> np.ndarray:
    """Rows (K, ...) of a table of ``shape`` (3 list lengths) with its list axes put in ``order``."""
    tail = values.shape[1:]
    axes = order + list(range(3, 3 + len(tail)))
    return np.ascontiguousarray(values.reshape(tuple(shape) + tail).transpose(axes)).reshape((-1,) + tail)


# ------------------------------------------------------------------ the search
def _hill_climb(space: SearchSpace, table: LevelTable, start: int, iterations: int, rng: np.random.Generator,
                swaps: bool) -> tuple[int, float, float | None, int, int]:
    """40-iteration (``iterations``) stochastic hill climbing on one level's table.

    Returns (row, gamma, q, proposals, exact_evaluations).
    """
    shape = np.array(table.shape)
    upper = space.gamma_upper(table)
    row = int(start)
    gamma, q = space.exact_gamma(table, row)
    exact = 1
    proposals = 0
    movable = np.flatnonzero(shape > 1)
    if movable.size == 0 or iterations <= 0:
        return row, gamma, q, proposals, exact
    fingers = movable[rng.integers(0, movable.size, size=iterations)]
    fractions = rng.random(iterations)
    if upper[table.valid].max() <= gamma:
        # no row can beat the start (a lower level starts at its table's best exact Gamma when the
        # polygon method decided every row): every proposal would be refused. The draws above are
        # still made, so the generator's later draws do not depend on this shortcut.
        return row, gamma, q, iterations, exact
    # plain Python ints and floats in the loop: numpy's per-call cost on scalars was most of its time
    sizes = [int(v) for v in shape]
    stride0, stride1 = sizes[1] * sizes[2], sizes[2]
    valid, upper_values = table.valid.tolist(), upper.tolist()
    for finger, fraction in zip(fingers.tolist(), fractions.tolist(), strict=True):
        first, rest = divmod(row, stride0)
        index = [first, *divmod(rest, stride1)]
        size = sizes[finger]
        new_value = (index[finger] + 1 + int(fraction * (size - 1))) % size
        if swaps and new_value in index:
            # top level: taking another finger's node swaps the two (keeps the contacts distinct)
            index[index.index(new_value)] = index[finger]
        index[finger] = new_value
        new_row = index[0] * stride0 + index[1] * stride1 + index[2]
        proposals += 1
        if new_row == row or not valid[new_row] or upper_values[new_row] <= gamma:
            continue
        new_gamma, new_q = space.exact_gamma(table, new_row)
        exact += 1
        if new_gamma > gamma:
            row, gamma, q = new_row, new_gamma, new_q
    return row, gamma, q, proposals, exact


def search_grasp(space: SearchSpace, rng: np.random.Generator, iterations: int = DEFAULT_ITERATIONS) -> SearchResult:
    """One stochastic HFTS search from a random start.

    Parameters
    ----------
    space : SearchSpace
    rng : np.random.Generator
        Draws the start and the proposals (same generator state -> same grasp).
    iterations : int
        Hill-climbing iterations per level (the paper's 40).

    Returns
    -------
    SearchResult
    """
    if int(iterations) < 0:
        raise InputError(f"iterations must be >= 0, got {iterations}")
    started = time.perf_counter()
    n_top = space.start_nodes.shape[0]
    table = space.top_table()
    start = rng.choice(n_top, size=3, replace=False)
    row = int((start[0] * n_top + start[1]) * n_top + start[2])
    proposals = exact = 0
    levels = 0
    swaps = True
    while True:
        row, gamma, q, p, e = _hill_climb(space, table, row, int(iterations), rng, swaps)
        proposals += p
        exact += e
        levels += 1
        nodes = table.nodes[row]
        if all(space.tree.first_child[n] < 0 for n in nodes):
            break
        table = space.table([space.candidates(n) for n in nodes])
        row = space.descent_start(table)
        swaps = False
    tree = space.tree
    positions = tree.position[nodes]
    normals = tree.normal[nodes]
    space.stats.time_search += time.perf_counter() - started
    return SearchResult(nodes=nodes.copy(), positions=positions.copy(), normals=normals.copy(),
                        code=grasp_code(positions, normals), r=float(contact_radius(positions, space.center)),
                        theta=table.theta[row].copy(), reach=float(table.reach[row]), quality=q,
                        objective=float(gamma), levels=levels, proposals=proposals, exact_evaluations=exact)
