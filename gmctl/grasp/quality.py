"""Ferrari-Canny Q1 (the L1 "epsilon" measure) of point contacts with Coulomb friction.

Definition used everywhere in gmctl (search, validation, reports)
-----------------------------------------------------------------
- Friction coefficient ``DEFAULT_MU = 1.0`` unless a caller passes another.
- Each contact's friction cone is linearised by ``DEFAULT_EDGES = 8`` edges. An edge
  force has **unit normal component**: ``f = -n + mu * (cos a * t1 + sin a * t2)``,
  ``a = 2 pi j / edges``, with ``n`` the OUTWARD unit surface normal (the fingers push
  inwards, along ``-n``) and ``t1, t2`` a tangent basis. This is Ferrari and Canny's L1
  bound (the normal forces sum to at most 1); it makes Q1 non-decreasing in ``mu``
  for an even edge count, because every old edge lies in the new, wider polygon.
- The tangent basis is built from the contacts themselves (``t1`` is the next contact's
  direction projected on the tangent plane, then the previous one's, then the centre's,
  then a fixed axis), so Q1 does not change under a rigid motion of object and contacts.
- The wrench of edge force ``f`` at contact ``p`` is ``(f, (p - c) x f / L)`` with ``c``
  the centre of mass and ``L`` the torque scale: the object's largest distance from the
  centre of mass to a vertex (``GraspObject.torque_scale``). Scaling the object, the
  contacts and ``L`` together leaves Q1 unchanged.
- Q1 is the distance from the origin to the nearest facet of the convex hull of all
  edge wrenches (read off qhull's facet offsets), when the origin is strictly inside.
- Degenerate wrench sets (fewer than three contacts, coincident contacts, zero normals,
  rank below 6 by an SVD with relative tolerance ``WRENCH_RANK_RTOL``, a qhull failure)
  give Q1 = 0, never an exception. Q1 below ``Q1_MIN`` is reported as 0 (no force
  closure). Qhull's joggle option is never used (it invents force closure on flat sets).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import ConvexHull, QhullError

from gmctl.defaults import GRASP_EDGES, GRASP_MU
from gmctl.errors import InputError
from gmctl.grasp.polygon_q1 import LEVI_CIVITA, cross_product, exact_q1_rows, polygon_q1_one
from gmctl.tolerances import NORMAL_MIN_NORM, Q1_MIN, WRENCH_RANK_RTOL

#: Coulomb friction coefficient used by search, validation and reports alike.
DEFAULT_MU = GRASP_MU
#: Edges per linearised friction cone.
DEFAULT_EDGES = GRASP_EDGES

# A tangent candidate shorter than this fraction of its length is parallel to the normal.
_TANGENT_RTOL = 1e-6
# Absolute floor (m) below which two points coincide for choosing a tangent.
_TANGENT_ATOL = 1e-12
# Qhull options tried in turn. "Q0" (no facet merging) is about 3x faster on 24 wrenches
# and gives the same offsets, but refuses nearly coplanar (symmetric) sets with a
# precision error; those are retried with merging ("Qt", triangulated output; only the
# offsets are read), then allowing wide merges ("Q12"). Never "QJ" (joggle).
_QHULL_ATTEMPTS = ("Q0", "Qt", "Qt Q12")


def _check_inputs(positions: ArrayLike, normals: ArrayLike, center: ArrayLike, torque_scale: float, mu: float,
                  edges: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, int]:
    positions = np.asarray(positions, dtype=float)
    normals = np.asarray(normals, dtype=float)
    if positions.ndim != 3 or positions.shape[-1] != 3 or positions.shape != normals.shape:
        raise InputError(f"positions and normals must both have shape (N, k, 3), got "
                         f"{positions.shape} and {normals.shape}")
    return (positions, normals) + _check_parameters(center, torque_scale, mu, edges)


def _check_parameters(center: ArrayLike, torque_scale: float, mu: float,
                      edges: int) -> tuple[np.ndarray, float, float, int]:
    center = np.asarray(center, dtype=float)
    if center.shape != (3,) or not np.isfinite(center).all():
        raise InputError(f"center must be 3 finite numbers, got {center.tolist()}")
    if not (np.isfinite(torque_scale) and torque_scale > 0):
        raise InputError(f"torque_scale must be a positive number, got {torque_scale}")
    if not (np.isfinite(mu) and mu > 0):
        raise InputError(f"mu must be a positive number, got {mu}")
    if int(edges) != edges or edges < 3:
        raise InputError(f"edges must be an integer of at least 3, got {edges}")
    return center, float(torque_scale), float(mu), int(edges)


def _project_on_tangent(vectors: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Component of ``vectors`` (..., 3) orthogonal to unit ``normals`` and whether it is usable."""
    tangent = vectors - np.sum(vectors * normals, axis=-1, keepdims=True) * normals
    length = np.linalg.norm(tangent, axis=-1)
    usable = (length > _TANGENT_RTOL * np.linalg.norm(vectors, axis=-1)) & (length > _TANGENT_ATOL)
    return tangent, length, usable


def tangent_basis(positions: np.ndarray, normals: np.ndarray, center: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangent bases of each contact, chosen from the contacts so they move with them.

    Parameters
    ----------
    positions, normals : ndarray, shape (N, k, 3)
        Contacts and their unit outward normals.
    center : ndarray, shape (3,)
        Centre of mass.

    Returns
    -------
    t1, t2 : ndarray, shape (N, k, 3)
        Orthonormal tangents with ``t2 = n x t1``.
    """
    candidates = [np.roll(positions, -1, axis=1) - positions,  # towards the next contact
                  np.roll(positions, 1, axis=1) - positions,   # towards the previous one
                  center - positions]                          # towards the centre of mass
    # Last resort (coincident contacts on the normal through the centre): the world axis
    # least aligned with n. Not rigid-motion invariant, but such sets have Q1 = 0 anyway.
    axis_index = np.argmin(np.abs(normals), axis=-1)
    candidates.append(np.eye(3)[axis_index])
    t1 = np.zeros_like(normals)
    chosen = np.zeros(normals.shape[:-1], dtype=bool)
    for vectors in candidates:
        tangent, length, usable = _project_on_tangent(vectors, normals)
        take = usable & ~chosen
        t1[take] = tangent[take] / length[take, None]
        chosen |= take
    t2 = cross_product(normals, t1)
    return t1, t2


def contact_wrenches(positions: ArrayLike, normals: ArrayLike, center: ArrayLike, torque_scale: float,
                     mu: float = DEFAULT_MU, edges: int = DEFAULT_EDGES) -> tuple[np.ndarray, np.ndarray]:
    """The edge wrenches of every contact, vectorised.

    Parameters
    ----------
    positions : array_like, shape (N, k, 3)
        Contact positions (object frame, metres).
    normals : array_like, shape (N, k, 3)
        OUTWARD surface normals (normalised here; zero-length ones flag the set as degenerate).
    center : array_like, shape (3,)
        Centre of mass.
    torque_scale : float
        L, torques are divided by it (m).
    mu : float
        Coulomb friction coefficient.
    edges : int
        Edges per friction cone.

    Returns
    -------
    wrenches : ndarray, shape (N, k * edges, 6)
        (force, torque / L) of each edge force with unit normal component.
    valid : ndarray of bool, shape (N,)
        False where some normal had (near) zero length or an input was not finite.
    """
    positions, normals, center, torque_scale, mu, edges = _check_inputs(
        positions, normals, center, torque_scale, mu, edges)
    # Non-finite sets are degenerate too: zero them so the SVD and qhull never see NaN.
    finite = np.all(np.isfinite(positions), axis=(1, 2)) & np.all(np.isfinite(normals), axis=(1, 2))
    positions = np.where(finite[:, None, None], positions, 0.0)
    normals = np.where(finite[:, None, None], normals, 0.0)
    length = np.linalg.norm(normals, axis=-1)
    valid_normals = finite & np.all(length > NORMAL_MIN_NORM, axis=-1)
    normals = normals / np.where(length > NORMAL_MIN_NORM, length, 1.0)[..., None]
    t1, t2 = tangent_basis(positions, normals, center)
    angles = 2.0 * np.pi * np.arange(edges) / edges
    ring = (np.cos(angles)[:, None] * t1[:, :, None, :]
            + np.sin(angles)[:, None] * t2[:, :, None, :])           # (N, k, E, 3)
    forces = -normals[:, :, None, :] + mu * ring                     # push inwards
    lever = (positions - center)[:, :, None, :]
    torques = cross_product(lever, forces) / torque_scale
    wrenches = np.concatenate([forces, torques], axis=-1)
    n_grasps = positions.shape[0]
    return wrenches.reshape(n_grasps, -1, 6), valid_normals


def _full_rank(wrenches: np.ndarray) -> np.ndarray:
    """(N,) bool: the wrench matrix (N, M, 6) has rank 6 (relative tolerance WRENCH_RANK_RTOL)."""
    if wrenches.shape[1] < 6:
        return np.zeros(wrenches.shape[0], dtype=bool)
    singular = np.linalg.svd(wrenches, compute_uv=False)             # (N, 6), descending
    return singular[:, -1] > WRENCH_RANK_RTOL * singular[:, 0]


def hull_q1(wrenches: np.ndarray) -> float:
    """Q1 of one wrench set read off its convex hull (the last step of ``ferrari_canny``).

    For callers that already hold the wrenches of ``contact_wrenches`` and have applied
    ``force_closure_possible`` (which also tests the rank); a flat set that reaches
    qhull still gives 0.0, never an exception.

    Parameters
    ----------
    wrenches : ndarray, shape (M, 6)

    Returns
    -------
    q1 : float
        Distance from the origin to the nearest facet, or 0.0 if the origin is not
        strictly inside (below ``Q1_MIN``) or qhull fails.
    """
    for options in _QHULL_ATTEMPTS:
        try:
            hull = ConvexHull(wrenches, qhull_options=options)
            break
        except (QhullError, ValueError):
            continue
    else:
        return 0.0
    # Facets satisfy normal . x + offset <= 0 inside, with unit normals: the origin's
    # distance to the nearest facet is -max(offset), positive only if strictly inside.
    q1 = -float(hull.equations[:, -1].max())
    return q1 if q1 >= Q1_MIN else 0.0


def _probe_directions(normals: np.ndarray) -> np.ndarray:
    """Directions (N, P, 6) along which some wrench must have a positive component."""
    n_grasps = normals.shape[0]
    summed = normals.sum(axis=1)
    length = np.linalg.norm(summed, axis=-1, keepdims=True)
    # Normals that cancel (e.g. symmetric contacts) give no probe: repeat the first normal.
    summed = np.where(length > 1e-6, summed / np.maximum(length, NORMAL_MIN_NORM), normals[:, 0])
    force_probes = np.concatenate([normals, summed[:, None, :]], axis=1)   # (N, k+1, 3)
    force_probes = np.concatenate([force_probes, np.zeros_like(force_probes)], axis=-1)
    axes = np.concatenate([np.eye(6), -np.eye(6)])                          # (12, 6)
    return np.concatenate([force_probes, np.broadcast_to(axes, (n_grasps, 12, 6))], axis=1)


def force_closure_possible(positions: ArrayLike, normals: ArrayLike, center: ArrayLike, torque_scale: float,
                           mu: float = DEFAULT_MU, edges: int = DEFAULT_EDGES) -> np.ndarray:
    """Cheap NECESSARY condition for force closure, to skip qhull on hopeless sets.

    True does not mean force closure; False means none (Q1 would be 0). A set fails
    when it has fewer than 3 contacts, a zero normal, a wrench matrix of rank below 6,
    or a probe direction ``d`` with ``d . w <= 0`` for every edge wrench ``w`` (the
    origin is then not inside the hull). Probes: each outward normal and the sum of
    the outward normals in force space (e.g. all contacts on one face fail), and the
    12 signed coordinate axes of wrench space.

    Parameters
    ----------
    positions, normals : array_like, shape (N, k, 3)
    center : array_like, shape (3,)
    torque_scale, mu, edges : as for ``ferrari_canny``.

    Returns
    -------
    possible : ndarray of bool, shape (N,)
    """
    wrenches, valid = contact_wrenches(positions, normals, center, torque_scale, mu, edges)
    return possible_from_wrenches(wrenches, valid, np.asarray(normals, dtype=float))


def possible_from_wrenches(wrenches: np.ndarray, valid: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """``force_closure_possible`` of wrenches already built by ``contact_wrenches``.

    Parameters
    ----------
    wrenches : ndarray, shape (N, k * edges, 6)
    valid : ndarray of bool, shape (N,)
        ``contact_wrenches``' flag of usable normals.
    normals : ndarray, shape (N, k, 3)
        The contact normals (outward; normalised here).

    Returns
    -------
    possible : ndarray of bool, shape (N,)
    """
    if normals.shape[1] < 3:
        return np.zeros(normals.shape[0], dtype=bool)
    with np.errstate(invalid="ignore"):   # infinite normals give NaN here; ``valid`` is False there
        unit = normals / np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), NORMAL_MIN_NORM)
    probes = _probe_directions(unit)                                   # (N, P, 6)
    support = (probes @ wrenches.transpose(0, 2, 1)).max(axis=-1)      # (N, P)
    scale = np.abs(wrenches).max(axis=(1, 2))
    # Only a clearly non-positive support rules closure out (necessary condition).
    separated = np.any(support <= WRENCH_RANK_RTOL * scale[:, None], axis=1)
    return valid & ~separated & _full_rank(wrenches)


def ferrari_canny_batch(positions: ArrayLike, normals: ArrayLike, center: ArrayLike, torque_scale: float,
                        mu: float = DEFAULT_MU, edges: int = DEFAULT_EDGES) -> np.ndarray:
    """Ferrari-Canny Q1 of N contact sets (definition in the module docstring).

    The wrenches, the rank test, the necessary-condition pre-check and (for three contacts) the
    hull itself are vectorised (:func:`q1_of_wrenches`); qhull runs only for the sets the
    polygon method leaves open.

    Parameters
    ----------
    positions : array_like, shape (N, k, 3)
        Contact positions, object frame (metres).
    normals : array_like, shape (N, k, 3)
        OUTWARD unit surface normals.
    center : array_like, shape (3,)
        Centre of mass of the object.
    torque_scale : float
        L (m): the object's largest distance from the centre of mass to a vertex.
    mu : float, default DEFAULT_MU
        Coulomb friction coefficient.
    edges : int, default DEFAULT_EDGES
        Edges per friction cone.

    Returns
    -------
    q1 : ndarray, shape (N,)
        Q1 >= Q1_MIN for force closure, exactly 0.0 otherwise (degenerate sets included).
    """
    wrenches, valid = contact_wrenches(positions, normals, center, torque_scale, mu, edges)
    possible = possible_from_wrenches(wrenches, valid, np.asarray(normals, dtype=float))
    return q1_of_wrenches(wrenches, possible, int(edges))


def q1_of_wrenches(wrenches: np.ndarray, possible: np.ndarray, edges: int) -> np.ndarray:
    """Q1 of wrench sets that passed ``force_closure_possible`` (0.0 elsewhere).

    Three contacts go through the exact polygon method of :mod:`gmctl.grasp.polygon_q1` (no
    qhull, vectorised); the rows it leaves open (an ill-conditioned set of tangent wrenches,
    e.g. two contacts on one plane) and other contact counts go to qhull, one call each.

    Parameters
    ----------
    wrenches : ndarray, shape (N, k * edges, 6)
        From :func:`contact_wrenches`.
    possible : ndarray of bool, shape (N,)
        The necessary condition (False rows get 0.0).
    edges : int

    Returns
    -------
    q1 : ndarray, shape (N,)
    """
    q1 = np.zeros(wrenches.shape[0])
    rows = np.flatnonzero(possible)
    if rows.size and wrenches.shape[1] == 3 * edges:
        q1[rows], open_rows = exact_q1_rows(wrenches[rows], edges)
        rows = rows[open_rows]
    for index in rows:
        q1[index] = hull_q1(wrenches[index])
    return q1


def ferrari_canny(positions: ArrayLike, normals: ArrayLike, center: ArrayLike, torque_scale: float,
                  mu: float = DEFAULT_MU, edges: int = DEFAULT_EDGES) -> float:
    """Ferrari-Canny Q1 of one contact set (definition in the module docstring).

    Parameters
    ----------
    positions : array_like, shape (k, 3)
        Contact positions, object frame (metres).
    normals : array_like, shape (k, 3)
        OUTWARD unit surface normals (forces push along -n).
    center : array_like, shape (3,)
        Centre of mass.
    torque_scale : float
        L (m), ``GraspObject.torque_scale``.
    mu : float, default DEFAULT_MU
    edges : int, default DEFAULT_EDGES

    Returns
    -------
    q1 : float
        Positive for force closure (>= Q1_MIN), 0.0 otherwise; never raises on degenerate sets.
    """
    positions = np.asarray(positions, dtype=float)
    normals = np.asarray(normals, dtype=float)
    if positions.ndim != 2 or normals.ndim != 2:
        raise InputError(f"positions and normals must have shape (k, 3), got {positions.shape} "
                         f"and {normals.shape}; use ferrari_canny_batch for (N, k, 3)")
    if positions.shape == normals.shape == (3, 3):
        q1 = _three_contact_q1(positions, normals, *_check_parameters(center, torque_scale, mu, edges))
        if q1 is not None:
            return q1
    return float(ferrari_canny_batch(positions[None], normals[None], center, torque_scale,
                                     mu, edges)[0])


# For each contact k of three: its next and previous contact and the centre of mass (row 3 of
# the stacked points), the first three tangent candidates of ``tangent_basis`` in its order.
_CANDIDATE_POINTS = np.array([[1, 2, 0], [2, 0, 1], [3, 3, 3]])
_CONTACTS = np.arange(3)
_AXES = np.eye(3)
# x @ _CROSS, reshaped (3, 3): the matrix M with y @ M = x cross y
_CROSS = LEVI_CIVITA.reshape(3, 9)
# lever @ _CROSS_TO_WRENCH, reshaped (3, 6), + _FORCE_TO_WRENCH: f @ it = (f, lever x f)
_CROSS_TO_WRENCH = np.concatenate([np.zeros((3, 3, 3)), LEVI_CIVITA], axis=-1).reshape(3, 18)
_FORCE_TO_WRENCH = np.concatenate([np.eye(3), np.zeros((3, 3))], axis=-1)
# Margin on the bound below which the single-set path leaves a Q1 to the pre-check (round-off).
_PRECHECK_MARGIN = 10.0


def _three_contact_q1(positions: np.ndarray, normals: np.ndarray, center: np.ndarray, torque_scale: float,
                      mu: float, edges: int) -> float | None:
    """``ferrari_canny`` of one set of three contacts without its E edge wrenches, or None.

    Builds the polygon origins and the tangent wrenches (``o_k``, ``G``) of
    :func:`gmctl.grasp.polygon_q1.polygon_q1_one` straight from the contacts, with the tangent
    basis of :func:`tangent_basis`, and skips the necessary-condition pre-check where it cannot
    change the answer: the polygon method returns 0 for an origin outside or on the hull, and an
    exact Q1 ``q > 0`` makes every unit probe's support at least ``q`` and the smallest singular
    value of the wrench matrix (M x 6) at least ``q`` while the largest is at most
    ``sqrt(6 M)`` times the largest wrench component, so for ``q`` above that bound (times a
    margin) the pre-check passes. None (the caller takes the batch path, qhull included) where
    the polygon method leaves the set open or Q1 falls between ``Q1_MIN`` and that bound.

    Parameters
    ----------
    positions, normals : ndarray, shape (3, 3)
        Contacts and their outward normals (normalised here).
    center : ndarray, shape (3,)
    torque_scale, mu : float
    edges : int
        As for ``ferrari_canny``, already checked.

    Returns
    -------
    q1 : float or None
    """
    if not (np.isfinite(positions).all() and np.isfinite(normals).all()):
        return 0.0
    length = np.sqrt((normals * normals).sum(axis=-1))
    if not (length > NORMAL_MIN_NORM).all():
        return 0.0
    unit = normals / length[:, None]
    # tangent_basis for one set: the first usable of next, previous, centre, least aligned axis
    candidates = np.empty((4, 3, 3))
    candidates[:3] = np.concatenate([positions, center[None]])[_CANDIDATE_POINTS] - positions
    candidates[3] = _AXES[np.argmin(np.abs(unit), axis=-1)]
    tangent = candidates - (candidates * unit).sum(axis=-1)[..., None] * unit
    tangent_length = np.sqrt((tangent * tangent).sum(axis=-1))
    usable = ((tangent_length > _TANGENT_RTOL * np.sqrt((candidates * candidates).sum(axis=-1)))
              & (tangent_length > _TANGENT_ATOL))
    first = usable.argmax(axis=0)               # the axis candidate is always usable for a unit normal
    t1 = tangent[first, _CONTACTS] / tangent_length[first, _CONTACTS][:, None]
    t2 = (t1[:, None, :] @ (unit @ _CROSS).reshape(3, 3, 3))[:, 0]                  # n x t1
    # forces of the unit normal and of mu t1, mu t2 at each contact (3, 3, 3), and their wrenches
    # f @ [I | [lever]_x^T / L] = (f, lever x f / L), (3, 3, 6)
    forces = np.concatenate([unit, t1, t2], axis=-1).reshape(3, 3, 3) * np.array([-1.0, mu, mu])[:, None]
    to_wrench = ((positions - center) / torque_scale) @ _CROSS_TO_WRENCH
    wrenches = forces @ (to_wrench.reshape(3, 3, 6) + _FORCE_TO_WRENCH)
    q1, needs_hull = polygon_q1_one(wrenches[:, 0], wrenches[:, 1:].reshape(6, 6), edges)
    if needs_hull:
        return None
    if q1 < Q1_MIN:
        return 0.0
    # bound on the largest edge-wrench component: |o_k| + |A_k u| <= |o_k| + |A_k0| + |A_k1|
    scale = np.abs(wrenches).sum(axis=1).max()
    if q1 <= _PRECHECK_MARGIN * WRENCH_RANK_RTOL * np.sqrt(18.0 * edges) * scale:
        return None
    return q1


# Start directions of the Q1 upper bound: the signed torque axes of wrench space. The nearest facet of a
# three-contact hull is nearly always a torque limit; starting from the force axes as well found
# the same bounds on rivella and box at twice the cost.
_STARTS = np.concatenate([np.eye(6)[3:], -np.eye(6)[3:]])
# step size (relative to the largest wrench component) and its geometric decay
_BOUND_STEP = 1.0
_BOUND_DECAY = 0.9


def q1_upper_bound(wrenches: np.ndarray, iterations: int = 50,
                   starts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """An upper bound on Q1 for each wrench set, vectorised.

    For a hull that contains the origin, Q1 (the distance to its nearest facet) equals
    ``min over unit d of h(d)``, ``h(d) = max_i d . w_i``; any direction gives an upper bound. We
    start from the 6 signed torque axes of wrench space (and any ``starts``) and take projected
    subgradient steps on the sphere (the subgradient of h at d is the maximising wrench), keeping
    the smallest h seen.

    Parameters
    ----------
    wrenches : np.ndarray, shape (K, M, 6)
    iterations : int
    starts : np.ndarray, shape (K, s, 6) or (s, 6), optional
        Extra start directions (e.g. the best direction of the parent grasp, whose children's
        hulls are close to its own).

    Returns
    -------
    bound : np.ndarray, shape (K,)
        ``>= Q1`` of each set (when the origin is inside; otherwise Q1 is 0 and so is its bound
        after ``force_closure_possible``).
    direction : np.ndarray, shape (K, 6)
        The unit direction that gave each bound.
    """
    k = wrenches.shape[0]
    if k == 0:
        return np.zeros(0), np.zeros((0, 6))
    directions = np.broadcast_to(_STARTS, (k,) + _STARTS.shape)
    if starts is not None:
        starts = np.asarray(starts, float)
        starts = np.broadcast_to(starts[None] if starts.ndim == 2 else starts, (k,) + starts.shape[-2:])
        starts = starts / np.maximum(np.linalg.norm(starts, axis=-1, keepdims=True), 1e-12)
        directions = np.concatenate([directions, starts], axis=1)
    directions = np.array(directions, dtype=float)                     # (K, S, 6)
    s = directions.shape[1]
    transposed = wrenches.transpose(0, 2, 1)                           # (K, 6, M)
    flat_wrenches = wrenches.reshape(-1, 6)
    offsets = (np.arange(k) * wrenches.shape[1])[:, None]              # row starts in flat_wrenches
    scale = np.abs(wrenches).max(axis=(1, 2))[:, None, None]
    best = np.full((k, s), np.inf)
    best_direction = directions.copy()
    step_size = _BOUND_STEP
    for step in range(int(iterations) + 1):
        support = directions @ transposed                              # (K, S, M)
        arg = support.argmax(axis=-1)                                  # (K, S)
        h = support.max(axis=-1)
        better = h < best
        best = np.where(better, h, best)
        best_direction[better] = directions[better]
        if step == iterations:
            break
        grad = flat_wrenches[arg + offsets]                            # (K, S, 6)
        grad -= (grad * directions).sum(axis=-1)[..., None] * directions
        directions -= (step_size / scale) * grad
        directions /= np.sqrt((directions * directions).sum(axis=-1))[..., None]
        step_size *= _BOUND_DECAY
    which = best.argmin(axis=-1)
    rows = np.arange(k)
    return np.maximum(best[rows, which], 0.0), best_direction[rows, which]
