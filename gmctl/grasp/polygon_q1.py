"""Exact Ferrari-Canny Q1 of three contacts with polygonal friction cones, vectorised, no qhull.

The edge wrenches of contact k lie on a regular E-gon in a 2-D plane of wrench space:
``w_kl = o_k + A_k u_l`` with ``o_k`` the wrench of the normal force, ``A_k`` (6 x 2) the wrenches
of ``mu t1`` and ``mu t2`` and ``u_l = (cos 2 pi l / E, sin 2 pi l / E)``. Q1 is the distance
from the origin to the nearest facet of the hull of the 3E wrenches. In the polar form a facet
is a ``y`` with ``y . w <= 1`` for every wrench and equality on the facet, at distance 1 / |y|;
on each polygon the facet touches a vertex (one equality), an edge (two) or the whole polygon
(``A_k^T y = 0``, ``o_k . y = 1``, rank three), so the six independent equalities of a facet
come in one of three patterns: an edge of every polygon (E^3 facets), a whole polygon, an edge of
another and a vertex of the third (6 E^2), or two whole polygons (3).

With ``G`` the 6 x 6 matrix of the stacked ``A_k^T`` (invertible for a set of rank 6 in general
position) and ``g_k = A_k^T y``, ``s_k = o_k . y``, each pattern is a 3 x 3 (or 2 x 2) linear
system in the unknown scale of each polygon's part, solved for all candidates at once by
Cramer's rule. The solutions are kept homogeneous (the hyperplane ``n . w = det`` with ``n`` from
the numerators), so facets through or behind the origin come out as well: Q1 is the smallest
signed distance of the origin over the supporting candidates, 0 when it is not positive. Whether
a candidate supports the hull (every wrench on one side) reduces to signs and neighbouring-vertex
comparisons on each polygon. Rows where ``G`` is ill conditioned (dependent tangent wrenches, as
for two contacts on one plane) or no candidate supports the hull are left to qhull by the caller
(``needs_hull``), and so are rows whose ``G`` has a large condition estimate.

The candidates' distances go through ``G^-1`` and carry an error of about ``cond(G)^2`` times
the machine precision; where that exceeds ``POLISH_ERROR`` the nearest facet's distance is
recomputed from its own six equations in the wrenches (:func:`polish_distance`), which is as
accurate as qhull's facets.

:func:`polygon_q1` works on many sets at once: numpy inverts the ``G`` and forms the ``H_k v_j``,
and a compiled scan (:mod:`gmctl.grasp.facet_kernel`) goes through every set's candidates.
:func:`polygon_q1_one` is the batch of one set (``ferrari_canny``).
"""

from __future__ import annotations

import functools

import numpy as np

from gmctl.grasp.facet_kernel import nearest_facets
from gmctl.tolerances import Q1_MIN

#: Feasibility slack of the facet equations (relative): only round-off may violate them.
FEASIBILITY_TOL = 1e-9
#: A candidate normal shorter than this (relative to the longest of its pattern) is undefined.
NORM_RTOL = 1e-12
#: G with a relative inversion residual above this is ill conditioned: the row goes to qhull. So
#: does a G whose expected residual (machine precision x its condition number, estimated in the
#: 1-norm) is above it: an exactly singular G can come out of the inversion with a small residual.
INVERSE_TOL = 1e-8
_EPS = float(np.finfo(float).eps)


#: (a, b, c) orders of the pattern "a whole, an edge of b, a vertex of c", and the pairs (a, b)
#: of "a and b whole" with the third polygon c.
_ORDERS = np.array([(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)])
_PAIRS = np.array([(0, 1, 2), (0, 2, 1), (1, 2, 0)])


@functools.lru_cache(maxsize=8)
def _polygon(edges: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices u_l (E, 2) of the unit E-gon and the edge vectors v_j (E, 2) with
    v_j . u_j = v_j . u_j+1 = 1."""
    angles = 2.0 * np.pi * np.arange(edges) / edges
    u = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    mid = angles + np.pi / edges
    v = np.stack([np.cos(mid), np.sin(mid)], axis=-1) / np.cos(np.pi / edges)
    return u, v


def cross_product(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Cross products of broadcast (..., 3) arrays (np.cross costs more on small arrays)."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    y0, y1, y2 = y[..., 0], y[..., 1], y[..., 2]
    return np.stack([x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0], axis=-1)


def polygon_parts(wrenches: np.ndarray, edges: int) -> tuple[np.ndarray, np.ndarray]:
    """Split wrench sets (N, 3 * E, 6) of three E-gons into origins (N, 3, 6) and spans (N, 3, 6, 2).

    Exact for the wrenches of :func:`gmctl.grasp.quality.contact_wrenches` (edge l of contact k at
    angle 2 pi l / E), since the cosines and sines of a regular polygon sum to zero.
    """
    n = wrenches.shape[0]
    grouped = wrenches.reshape(n, 3, edges, 6)
    origins = grouped.mean(axis=2)
    angles = 2.0 * np.pi * np.arange(edges) / edges
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=-1)            # (E, 2)
    spans = (2.0 / edges) * np.einsum("nkld,lc->nkdc", grouped - origins[:, :, None, :], ring)
    return origins, spans


def polygon_q1(origins: np.ndarray, spans: np.ndarray, edges: int) -> tuple[np.ndarray, np.ndarray]:
    """Q1 of N three-contact wrench sets given as polygons, and the rows left to qhull.

    Parameters
    ----------
    origins : ndarray, shape (N, 3, 6)
        Wrench of each contact's unit normal force (the polygon's centre).
    spans : ndarray, shape (N, 3, 6, 2)
        ``A_k``: the polygon's in-plane axes, ``mu`` times the wrenches of the two tangents.
    edges : int
        Vertices E of each polygon.

    Returns
    -------
    q1 : ndarray, shape (N,)
        Distance from the origin to the nearest facet (0.0 when the origin is outside or on the
        hull); meaningless where ``needs_hull``.
    needs_hull : ndarray of bool, shape (N,)
        Rows this method cannot decide (ill-conditioned G, no facet found).
    """
    n = origins.shape[0]
    e = int(edges)
    u, v = _polygon(e)

    G = spans.transpose(0, 1, 3, 2).reshape(n, 6, 6)                        # rows: A_1^T, A_2^T, A_3^T
    with np.errstate(all="ignore"):
        try:
            H = np.linalg.inv(G)
            bad = np.zeros(n, dtype=bool)
        except np.linalg.LinAlgError:
            H = np.zeros((n, 6, 6))
            bad = np.ones(n, dtype=bool)
            for row in range(n):
                try:
                    H[row] = np.linalg.inv(G[row])
                    bad[row] = False
                except np.linalg.LinAlgError:
                    pass
        residual = np.abs(G @ H - np.eye(6)).max(axis=(1, 2))
        condition = np.abs(G).sum(axis=1).max(axis=1) * np.abs(H).sum(axis=1).max(axis=1)
    bad |= ~(residual < INVERSE_TOL) | ~(_EPS * condition < INVERSE_TOL)
    if bad.any():
        # the rest of the method is for the rows it can decide alone (each row's arithmetic is its
        # own, so their values are the same); a lower table with two fingers on one face has no
        # such row at all (each finger's tangent points at the next contact: G loses rank)
        q1, needs_hull = np.zeros(n), np.ones(n, dtype=bool)
        good = np.flatnonzero(~bad)
        if good.size:
            q1[good], needs_hull[good] = polygon_q1(origins[good], spans[good], e)
        return q1, needs_hull
    Hk = np.ascontiguousarray(H.reshape(n, 6, 3, 2).transpose(0, 2, 1, 3))  # (N, 3, 6, 2): y = sum H_k g_k
    h = Hk @ v.T                                                            # (N, 3, 6, E): H_k v_j
    P = np.ascontiguousarray((origins[:, None] @ h).transpose(0, 2, 1, 3))  # o_m . H_k v_j  (N, 3, 3, E)
    Q = np.ascontiguousarray((origins[:, None] @ Hk).transpose(0, 2, 1, 3))  # H_k^T o_m  (N, 3, 3, 2)
    nearest, winner = nearest_facets(h, P, Q, Hk, u, FEASIBILITY_TOL, NORM_RTOL)
    needs_hull = bad | ~np.isfinite(nearest)
    inside = np.flatnonzero(~needs_hull & (nearest > 0.0) & (_EPS * condition * condition > POLISH_ERROR))
    if inside.size:
        parts = np.concatenate([origins[inside, :, None, :], spans[inside].transpose(0, 1, 3, 2)], axis=2)
        nearest[inside] = polish_distance(parts.reshape(-1, 9, 6), winner[inside], nearest[inside], e)
    q1 = np.where(needs_hull, 0.0, np.maximum(nearest, 0.0))
    return q1, needs_hull


def exact_q1_rows(wrenches: np.ndarray, edges: int, chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Q1 (``Q1_MIN`` applied) of wrench sets (N, 3 E, 6) of usable contacts.

    A set the method decides needs no necessary condition first (a set failing it has Q1 far
    below ``Q1_MIN``). Works in chunks of ``chunk`` sets, which bounds the memory of the
    per-set arrays (the time per set is the same for chunks of 64 to 4096).

    Returns
    -------
    q1 : ndarray, shape (N,)
        0.0 below ``Q1_MIN`` (no force closure), as ``ferrari_canny`` reports it.
    needs_hull : ndarray of bool, shape (N,)
        Rows left to qhull (their ``q1`` is meaningless).
    """
    n = wrenches.shape[0]
    q1 = np.zeros(n)
    needs_hull = np.ones(n, dtype=bool)
    for start in range(0, n, chunk):
        part = slice(start, min(start + chunk, n))
        origins, spans = polygon_parts(wrenches[part], edges)
        q1[part], needs_hull[part] = polygon_q1(origins, spans, edges)
    q1[q1 < Q1_MIN] = 0.0
    return q1, needs_hull


#: The Levi-Civita symbol eps[a, b, c]: (x cross y)_c = sum_ab eps_abc x_a y_b.
LEVI_CIVITA = np.zeros((3, 3, 3))
LEVI_CIVITA[0, 1, 2] = LEVI_CIVITA[1, 2, 0] = LEVI_CIVITA[2, 0, 1] = 1.0
LEVI_CIVITA[0, 2, 1] = LEVI_CIVITA[2, 1, 0] = LEVI_CIVITA[1, 0, 2] = -1.0

#: A polished distance further than this (relative) from the polygon method's is not used.
POLISH_RTOL = 1e-6
#: Polish where the expected relative error of the polygon method, machine precision x cond(G)^2
#: (cond estimated in the 1-norm), is above this (cond(G) above about 70).
POLISH_ERROR = 1e-12


@functools.lru_cache(maxsize=8)
def _facet_table(edges: int) -> tuple[np.ndarray, np.ndarray]:
    """The six equations of every candidate facet ``y . w = 1`` of polygon_q1, as row selections.

    Candidates are numbered as the methods fold them: edge/edge/edge (E^3, j0 j1 j2 in C
    order), whole/edge/vertex (6 E^2: order, j, l) and whole/whole (3 pairs). With the parts
    ``X`` (9, 6) of a set, rows (o_k, A_k^T) of each contact k, a candidate's system is
    ``(S @ X) y = r``: a vertex u_i of polygon k gives the row o_k + A_k u_i (r = 1), a whole
    polygon gives o_k (r = 1) and A_k^T (r = 0).

    Returns
    -------
    selection : ndarray, shape (C, 6, 9)
    rhs : ndarray, shape (C, 6)
    """
    u = _polygon(edges)[0]
    e = edges

    def vertices(system: np.ndarray, row: int, k: int, index: np.ndarray) -> None:
        system[:, row, 3 * k] = 1.0
        system[:, row, 3 * k + 1:3 * k + 3] = u[index % e]

    def whole(system: np.ndarray, row: int, k: int) -> None:
        for t in range(3):
            system[:, row + t, 3 * k + t] = 1.0

    edge_edge_edge = np.zeros((e**3, 6, 9))
    j = np.indices((e, e, e)).reshape(3, -1)                           # j0, j1, j2 in C order
    for k in range(3):
        vertices(edge_edge_edge, 2 * k, k, j[k])
        vertices(edge_edge_edge, 2 * k + 1, k, j[k] + 1)
    whole_edge_vertex = np.zeros((6, e * e, 6, 9))
    j, l = np.indices((e, e)).reshape(2, -1)
    for order, (a, b, c) in enumerate(_ORDERS):
        whole(whole_edge_vertex[order], 0, a)
        vertices(whole_edge_vertex[order], 3, b, j)
        vertices(whole_edge_vertex[order], 4, b, j + 1)
        vertices(whole_edge_vertex[order], 5, c, l)
    whole_whole = np.zeros((3, 6, 9))
    for pair, (a, b, _) in enumerate(_PAIRS):
        whole(whole_whole[pair:pair + 1], 0, a)
        whole(whole_whole[pair:pair + 1], 3, b)
    selection = np.concatenate([edge_edge_edge, whole_edge_vertex.reshape(-1, 6, 9), whole_whole])
    rhs = np.ones((len(selection), 6))
    rhs[e**3:, 1:3] = 0.0                                              # A_a^T y = 0
    rhs[-3:, 4:6] = 0.0                                                # A_b^T y = 0
    return selection, rhs


def polish_distance(parts: np.ndarray, winner: np.ndarray, nearest: np.ndarray, edges: int) -> np.ndarray:
    """The distance of each set's nearest facet recomputed from its own six equations.

    The polygon method's distances go through ``G^-1`` and lose about ``cond(G)^2`` times the
    machine precision (1e-9 relative for cond 3000); solving the facet's equations in the
    wrenches themselves is as accurate as the facet's geometry allows (as qhull's).

    Parameters
    ----------
    parts : ndarray, shape (N, 9, 6)
        Rows o_k, A_k^T (2 rows) of each contact k.
    winner : ndarray of int, shape (N,)
        The nearest candidate of each set (numbered as in :func:`_facet_table`).
    nearest : ndarray, shape (N,)
        Its distance by the polygon method (positive).
    edges : int

    Returns
    -------
    distance : ndarray, shape (N,)
        The recomputed distance where it is finite and within ``POLISH_RTOL`` of ``nearest``,
        else ``nearest``.
    """
    selection, rhs = _facet_table(edges)
    system = selection[winner] @ parts                                  # (N, 6, 6)
    right = rhs[winner][..., None]                                      # (N, 6, 1)
    with np.errstate(all="ignore"):
        try:
            y = np.linalg.solve(system, right)[..., 0]
        except np.linalg.LinAlgError:
            y = np.full(right.shape[:2], np.nan)
            for row in range(len(y)):
                try:
                    y[row] = np.linalg.solve(system[row], right[row])[:, 0]
                except np.linalg.LinAlgError:
                    pass
        distance = 1.0 / np.sqrt((y * y).sum(axis=-1))
    good = np.isfinite(distance) & (np.abs(distance - nearest) <= POLISH_RTOL * nearest)
    return np.where(good, distance, nearest)


def polygon_q1_one(origins: np.ndarray, tangent_wrenches: np.ndarray, edges: int) -> tuple[float, bool]:
    """:func:`polygon_q1` of ONE three-contact set, with arrays of one dimension fewer.

    A batch of one: with the compiled scan it takes 0.05 ms, a quarter of what the numpy method
    once written for a single set took.

    Parameters
    ----------
    origins : ndarray, shape (3, 6)
        Wrench of each contact's unit normal force (the polygon's centre).
    tangent_wrenches : ndarray, shape (6, 6)
        ``G``: rows ``A_1^T, A_2^T, A_3^T``, i.e. the wrenches of ``mu t1`` and ``mu t2`` of
        contact 1, then of contact 2, then 3.
    edges : int
        Vertices E of each polygon.

    Returns
    -------
    q1 : float
        Distance from the origin to the nearest facet (0.0 when the origin is outside or on
        the hull; ``Q1_MIN`` not applied); meaningless where ``needs_hull``.
    needs_hull : bool
        The method cannot decide this set (ill-conditioned G, no facet found).
    """
    spans = np.asarray(tangent_wrenches, float).reshape(3, 2, 6).transpose(0, 2, 1)   # A_k = rows of G, transposed
    q1, needs_hull = polygon_q1(np.asarray(origins, float)[None], spans[None], edges)
    return float(q1[0]), bool(needs_hull[0])
