"""Self-collision of the SDH and uniform sampling of its collision-free space C_free.

The reference is pybullet (DIRECT mode, its own client) on ``sdh.urdf``: a
configuration collides when two links that are not parent and child penetrate
(contact distance below zero). pybullet costs 25-60 us per configuration, and
about 60 % of uniform configurations collide, so batches are first sorted by a
numpy clearance of the same primitive shapes (capsules, the palm box, the base
cylinders): configurations clearly free or clearly colliding are decided there,
only those within ``BORDER_BAND`` of contact go to pybullet. pybullet's distances
differ from the exact ones by its collision margins and solver tolerances (up to
0.43 mm measured on 10^4 configurations near contact), which the band covers
five times over.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gmctl.errors import InputError
from gmctl.hand import kinematics as kin
from gmctl.hand import urdf_path
from gmctl.hand.model import LOWER, N_JOINTS, UPPER

#: Configurations whose numpy clearance is within this of zero (m) are decided by pybullet.
BORDER_BAND = 2e-3
#: Number of configurations handled at once by the numpy clearance (bounds the memory).
CHUNK = 8192
#: Fewer configurations than this go to pybullet without the numpy pre-filter: pybullet takes
#: about 0.03 ms a configuration, the pre-filter 1-4 ms a call whatever its size below a few
#: hundred (measured: 1 configuration 0.05 against 1.0 ms, 64: 1.9 against 3.6 ms, 128: 3.7
#: against 4.2 ms). The planner's judge checks one configuration at a time.
PREFILTER_MIN_BATCH = 128
#: Golden-section steps for the distance of a capsule axis to a box or cylinder:
#: 0.618**40 of an 86.5 mm link is far below a micrometre.
_GOLDEN_STEPS = 40
_INV_PHI = (np.sqrt(5.0) - 1.0) / 2.0

# Pairs of shapes that can touch (everything else is parent/child or out of reach:
# a proximal capsule stays 2.7 mm above the palm, a distal one never reaches its own base).
# Capsules: indices into LINK_NAMES; bases: rows (finger1, thumb, finger2).
_CAPSULE_FINGER = np.array([0, 0, 1, 1, 2, 2])
_CAPSULE_PAIRS = np.array([(a, b) for a in range(6) for b in range(a + 1, 6)
                           if _CAPSULE_FINGER[a] != _CAPSULE_FINGER[b]])          # (12, 2)
_BASE_PAIRS = np.array([(c, f) for c in range(6) for f in range(3) if _CAPSULE_FINGER[c] != f])  # (12, 2)
_PALM_CAPSULES = np.array([1, 3, 5])                                              # the distal links


# ------------------------------------------------------------ numpy geometry
def _segment_distance(p1: Any, q1: Any, p2: Any, q2: Any) -> np.ndarray:
    """Distance between segments [p1, q1] and [p2, q2], all (..., 3) -> (...)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    b = np.einsum("...i,...i->...", d1, d2)
    c = np.einsum("...i,...i->...", d1, r)
    f = np.einsum("...i,...i->...", d2, r)
    denom = a * e - b * b
    # parallel axes (denominator ~ 0): any s works, take 0
    s = np.where(denom > 1e-14 * a * e, np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0), 0, 1), 0.0)
    t = (b * s + f) / e
    # clamp t and recompute s for the clamped t
    t_clamped = np.clip(t, 0.0, 1.0)
    s = np.where(t != t_clamped, np.clip((b * t_clamped - c) / a, 0.0, 1.0), s)
    t = t_clamped
    closest1 = p1 + d1 * s[..., None]
    closest2 = p2 + d2 * t[..., None]
    return np.linalg.norm(closest1 - closest2, axis=-1)


def _box_sdf(points: np.ndarray, lower: Any, upper: Any) -> np.ndarray:
    """Signed distance of points (..., 3) to an axis-aligned box (negative inside)."""
    centre, half = (upper + lower) / 2, (upper - lower) / 2
    q = np.abs(points - centre) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    return outside + inside


def _vertical_cylinder_sdf(points: np.ndarray, axis_xy: Any, z_low: Any, z_high: Any, radius: Any) -> np.ndarray:
    """Signed distance of points (..., 3) to vertical cylinders (axis_xy (..., 2) broadcast)."""
    radial = np.linalg.norm(points[..., :2] - axis_xy, axis=-1) - radius
    axial = np.abs(points[..., 2] - (z_low + z_high) / 2) - (z_high - z_low) / 2
    outside = np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0))
    return outside + np.minimum(np.maximum(radial, axial), 0.0)


def _min_along_segment(start: Any, end: Any, sdf: Any) -> np.ndarray:
    """min over t in [0, 1] of sdf(start + t (end - start)), start/end (..., 3) -> (...).

    The signed distance to a convex shape is convex along a line, so a golden-section
    search finds the minimum.
    """
    direction = end - start
    low = np.zeros(start.shape[:-1])
    high = np.ones(start.shape[:-1])
    t1 = high - _INV_PHI * (high - low)
    t2 = low + _INV_PHI * (high - low)
    f1 = sdf(start + direction * t1[..., None])
    f2 = sdf(start + direction * t2[..., None])
    for _ in range(_GOLDEN_STEPS):
        left = f1 < f2                       # the minimum lies in [low, t2]
        high = np.where(left, t2, high)
        low = np.where(left, low, t1)
        new_t = np.where(left, high - _INV_PHI * (high - low), low + _INV_PHI * (high - low))
        new_f = sdf(start + direction * new_t[..., None])
        t1, t2, f1, f2 = (np.where(left, new_t, t2), np.where(left, t1, new_t),
                          np.where(left, new_f, f2), np.where(left, f1, new_f))
    ends = np.minimum(sdf(start), sdf(end))  # the minimum may sit on an end point
    return np.minimum(np.minimum(f1, f2), ends)


def clearance(joints: ArrayLike, cap: float = np.inf) -> np.ndarray | float:
    """Smallest signed distance between links that may touch (numpy, same shapes as the URDF).

    Parameters
    ----------
    joints : array_like, shape (N, 7) or (7,)

    cap : float
        Distances above ``cap`` (m) need not be exact: they are reported as some value >= cap
        (saves the exact searches when only the sign near zero matters).

    Returns
    -------
    np.ndarray, shape (N,) (or a float for one vector)
        Metres; negative means the shapes penetrate. Parent/child pairs are left out.
    """
    q = np.asarray(joints, dtype=float)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    out = np.empty(q.shape[0])
    for start in range(0, q.shape[0], CHUNK):
        out[start:start + CHUNK] = _clearance_chunk(q[start:start + CHUNK], cap)
    return float(out[0]) if single else out


def _clearance_chunk(q: Any, cap: Any = np.inf) -> np.ndarray:
    """Clearance of (n, 7) configurations; values >= ``cap`` are only known to be >= cap."""
    segments = kin.link_segments(q)                                   # (n, 6, 2, 3)
    radius = kin.LINK_RADIUS
    a, b = _CAPSULE_PAIRS[:, 0], _CAPSULE_PAIRS[:, 1]
    gap = (_segment_distance(segments[:, a, 0], segments[:, a, 1],
                             segments[:, b, 0], segments[:, b, 1]) - 2 * radius).min(axis=1)

    # distal capsules against the palm box; points above the box are at least (z - top) away,
    # so only low capsules need the exact search
    lower, upper = kin.PALM_BOX
    distal = segments[:, _PALM_CAPSULES]                              # (n, 3, 2, 3)
    low_bound = distal[..., 2].min(axis=-1) - upper[2] - radius       # (n, 3)
    near = low_bound < np.minimum(gap, cap)[:, None]
    palm = low_bound.copy()
    if near.any():
        palm[near] = _min_along_segment(distal[near][:, 0], distal[near][:, 1],
                                        lambda p: _box_sdf(p, lower, upper)) - radius
    gap = np.minimum(gap, palm.min(axis=1))

    # capsules against the base cylinders; the cylinder lies inside the capsule of radius
    # BASE_RADIUS around its axis, which gives a cheap lower bound
    capsules, bases = _BASE_PAIRS[:, 0], _BASE_PAIRS[:, 1]
    axes = kin.base_axes(np.zeros(N_JOINTS))[bases]                   # (12, 2, 3), fixed
    starts, ends = segments[:, capsules, 0], segments[:, capsules, 1]  # (n, 12, 3)
    low_bound = _segment_distance(starts, ends, axes[None, :, 0], axes[None, :, 1]) - kin.BASE_RADIUS - radius
    near = low_bound < np.minimum(gap, cap)[:, None]
    base = low_bound.copy()
    if near.any():
        pair = np.broadcast_to(np.arange(len(bases)), near.shape)[near]
        axis_xy = axes[pair, 0, :2]
        z_low, z_high = axes[pair, 0, 2], axes[pair, 1, 2]
        base[near] = _min_along_segment(
            starts[near], ends[near],
            lambda p: _vertical_cylinder_sdf(p, axis_xy, z_low, z_high, kin.BASE_RADIUS)) - radius
    return np.minimum(gap, base.min(axis=1))


# ------------------------------------------------------------------ pybullet
class SelfCollisionChecker:
    """Self-collision of SDH configurations, decided by pybullet (DIRECT mode, own client).

    Parameters
    ----------
    prefilter : bool
        Decide configurations far from contact (more than ``band``) with the numpy
        :func:`clearance` and send only the others to pybullet (default True), in batches
        of ``PREFILTER_MIN_BATCH`` configurations or more (smaller ones go to pybullet whole).
        False: pybullet for every configuration.
    band : float
        Half width (m) of the clearance band sent to pybullet.

    Notes
    -----
    The pybullet client is created on first use and closed by :meth:`close` (or
    ``with SelfCollisionChecker() as checker:``).
    """

    def __init__(self, prefilter: bool = True, band: float = BORDER_BAND):
        self.prefilter = prefilter
        self.band = band
        self._client: int | None = None
        self._body = None
        self.pybullet_checks = 0   # how many configurations pybullet decided (for benchmarks)

    # -- pybullet session
    def _connect(self) -> None:
        pybullet = kin.import_pybullet()

        self._client = kin.connect_pybullet()
        flags = (kin.pybullet_load_flags() | pybullet.URDF_USE_SELF_COLLISION
                 | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT)
        self._body = pybullet.loadURDF(str(urdf_path()), useFixedBase=True, flags=flags,
                                       physicsClientId=self._client)
        # parent/child links always touch at their joints; exclude them explicitly as well
        for joint in range(pybullet.getNumJoints(self._body, physicsClientId=self._client)):
            parent = pybullet.getJointInfo(self._body, joint, physicsClientId=self._client)[16]
            pybullet.setCollisionFilterPair(self._body, self._body, parent, joint, 0,
                                            physicsClientId=self._client)

    def close(self) -> None:
        """Disconnect the pybullet client (if one was opened)."""
        if self._client is not None:
            pybullet = kin.import_pybullet()

            try:
                pybullet.disconnect(physicsClientId=self._client)
            except pybullet.error:
                pass
            self._client = None
            self._body = None

    def __enter__(self):
        return self

    def __exit__(self, *exc: Any):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def pybullet_in_collision(self, joints: ArrayLike) -> np.ndarray:
        """pybullet's verdict for every configuration (no prefilter).

        Parameters
        ----------
        joints : array_like, shape (N, 7)

        Returns
        -------
        np.ndarray of bool, shape (N,)
        """
        pybullet = kin.import_pybullet()
        q = _as_batch(joints)
        if self._client is None:
            self._connect()
        joint_indices, angles = kin.pybullet_joint_arrays(q)
        indices = [int(i) for i in joint_indices]
        body, client = self._body, self._client
        result = np.zeros(q.shape[0], dtype=bool)
        for row, config in enumerate(angles.tolist()):
            pybullet.resetJointStatesMultiDof(body, indices, [[v] for v in config], physicsClientId=client)
            pybullet.performCollisionDetection(physicsClientId=client)
            # contacts within the processing threshold are reported too: only penetration counts
            result[row] = any(point[8] < 0.0 for point in
                              pybullet.getContactPoints(body, body, physicsClientId=client))
        self.pybullet_checks += q.shape[0]
        return result

    def colliding_links(self, joints: ArrayLike) -> list[tuple[str, str, float]]:
        """The pairs of links that penetrate in one configuration, by pybullet.

        Parameters
        ----------
        joints : array_like, shape (7,)

        Returns
        -------
        list of (link_a, link_b, depth)
            URDF link names (sorted pairs, each pair once) and the deepest penetration (m, > 0).
        """
        pybullet = kin.import_pybullet()
        q = _as_batch(joints)[:1]
        self.pybullet_in_collision(q)        # leaves the body in this configuration
        names = {-1: pybullet.getBodyInfo(self._body, physicsClientId=self._client)[0].decode()}
        for joint in range(pybullet.getNumJoints(self._body, physicsClientId=self._client)):
            names[joint] = pybullet.getJointInfo(self._body, joint, physicsClientId=self._client)[12].decode()
        depth: dict[tuple[str, str], float] = {}
        for point in pybullet.getContactPoints(self._body, self._body, physicsClientId=self._client):
            if point[8] < 0.0:
                pair = tuple(sorted((names[point[3]], names[point[4]])))
                depth[pair] = max(depth.get(pair, 0.0), -point[8])
        return [(a, b, d) for (a, b), d in sorted(depth.items())]

    def in_collision(self, joints: ArrayLike) -> np.ndarray | bool:
        """Whether each configuration collides with itself.

        Parameters
        ----------
        joints : array_like, shape (N, 7) or (7,)
            Joint angles (rad), order ``JOINT_NAMES``.

        Returns
        -------
        np.ndarray of bool, shape (N,) (or a bool for one vector)
        """
        q, single = kin._as_batch(joints)
        if not self.prefilter or q.shape[0] < PREFILTER_MIN_BATCH:
            result = self.pybullet_in_collision(q)
        else:
            gap = np.asarray(clearance(q, cap=self.band))   # an array: q is a batch
            result = gap < 0.0
            border = np.abs(gap) <= self.band
            if border.any():
                result[border] = self.pybullet_in_collision(q[border])
        return bool(result[0]) if single else result


def _as_batch(joints: ArrayLike) -> np.ndarray:
    """Joint vectors as a float (N, 7) array (``InputError`` on another shape)."""
    return kin._as_batch(joints)[0]


# ------------------------------------------------------------------ sampling
def sample_free(n: int, seed: int | None = None, rng: np.random.Generator | None = None,
                checker: SelfCollisionChecker | None = None, progress: Any = None) -> np.ndarray:
    """Draw ``n`` configurations uniformly from C_free (within the limits, no self-collision).

    Rejection sampling: draw uniformly in the joint limits, redraw the colliding ones.

    Parameters
    ----------
    n : int
        Number of configurations, >= 0.
    seed : int, optional
        Seed of a new generator (used when ``rng`` is None). The same seed gives the same samples.
    rng : np.random.Generator, optional
        Generator to draw from (takes precedence over ``seed``).
    checker : SelfCollisionChecker, optional
        Reused if given (a new one is opened and closed otherwise).
    progress : callable, optional
        ``progress(k)`` is called with the number of new accepted samples after each batch.

    Returns
    -------
    np.ndarray, shape (n, 7)
        Collision-free joint vectors, in the order they were accepted.
    """
    if n < 0:
        raise InputError(f"number of samples must be >= 0, got {n}")
    if rng is None:
        rng = np.random.default_rng(seed)
    own_checker = checker is None
    checker = SelfCollisionChecker() if checker is None else checker
    accepted = []
    count = 0
    try:
        while count < n:
            # about 40 % of uniform draws are free: draw enough for the rest in one batch
            batch = max(256, int((n - count) * 2.6) + 64)
            candidates = rng.uniform(LOWER, UPPER, size=(batch, N_JOINTS))
            free = candidates[~checker.in_collision(candidates)][: n - count]
            accepted.append(free)
            count += free.shape[0]
            if progress is not None and free.shape[0]:
                progress(free.shape[0])
    finally:
        if own_checker:
            checker.close()
    return np.concatenate(accepted, axis=0) if accepted else np.empty((0, N_JOINTS))
