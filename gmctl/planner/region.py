"""Contact regions: planning grasps on one part of an object (``gmctl plan --region``, ``--near --radius``).

A :class:`ContactRegion` is an axis-aligned box, a ball, or both (their intersection), in the
object's frame (metres), and ``fingers``: whose contacts must lie in it.

- ``fingers="all"`` (the default): the object's HFTS is built from the surface points inside
  the region only, so all three contacts of every grasp lie in it (a contact is a leaf's mean
  point, and the region is convex, so the mean of points inside it is inside it too).
- ``"any"``, ``"finger1"``, ``"thumb"``, ``"finger2"``: the HFTS holds the whole surface, and
  the search (:class:`RegionSearchSpace`) only takes triples with at least one contact (or that
  finger's) in the region; the other contacts go where the objective puts them.

Search, realisation and validity are otherwise unchanged. A grasp whose search still ended
outside the region (a start it could not leave) is re-planned like an invalid one
(``outside_region``).

Why the smoothness radius changes. The HFTS drops "unsmooth" points, those whose neighbours
within ``smooth_radius`` (12 mm) have widely varying normals (edges, corners). On a part thinner
than about two radii the neighbourhood wraps round to the part's other side, so the whole part
looks unsmooth: of the jug's 518 surface points on its 19.5 x 12 mm handle, 9 pass at 12 mm.
The jug's full hierarchy therefore has almost no handle in it, which is why plans on the whole
jug almost never touched it. The hierarchy's own rule already caps the radius at
``smooth_radius_fraction`` (1/4) of the object's smallest extent; with a region the region's
points are filtered at that fraction of *their* smallest extent (the part being grasped is the
object the rule is about), but not below 1.5 point spacings (5 mm at 300 points/m; a flat
region has no extent across its plane): 5 mm on the handle, where about 465 of the 518 points
pass. The rest of the surface (``fingers`` other than ``"all"``) keeps the object's own radius.
The radius, the region and ``fingers`` are part of the hierarchy's cache key.

Which ``fingers`` for a handle. All three contacts on the jug's handle (19.5 x 12 mm, 29 mm
from the body) are a pinch the SDH's 28 mm fingertips can hardly make: of 120 planned grasps
20 were valid, and none survived ``gmctl execute`` (closing from the opened hand, a proximal
link met the jug or a distal link reached the body before the handle: the planner lets distal
links rest on the object anywhere). With ``fingers="any"`` the other contacts go to the body
and most planned grasps are valid and hold (README, "On a part of the object").
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from gmctl.errors import InputError, UsageError
from gmctl.grasp.reasons import FailureReason
from gmctl.hand.model import FINGERTIP_NAMES
from gmctl.objects import GraspObject
from gmctl.planner.hfts import HftsParams, Hierarchy, object_surface_points, smooth_mask
from gmctl.planner.realise import Realisation
from gmctl.planner.search import LevelTable, QualityCache, SearchSpace

#: ``--region-fingers``: whose contacts must lie in the region.
FINGER_CHOICES = ("all", "any", *FINGERTIP_NAMES)
#: Fewest surface points a region must hold (a grasp needs three distinct contacts).
MIN_REGION_POINTS = 3

#: The region's smoothness radius is at least this many surface-point spacings (1 / points_per_metre).
MIN_RADIUS_SPACINGS = 1.5

PointFilter = Callable[[np.ndarray], np.ndarray]


def parse_numbers(text: str, names: Sequence[str], what: str) -> tuple[float, ...]:
    """One finite number per name from comma-separated text such as ``"-0.1,0,0.05"``.

    Raises
    ------
    InputError
        Not ``len(names)`` numbers, or one is not finite; the message names ``what`` and the form.
    """
    parts = [part.strip() for part in str(text).split(",")]
    count = len(names)
    form = ",".join(names)
    if len(parts) != count:
        raise InputError(f"{what} needs {count} comma-separated numbers ({form}), got {len(parts)}: {text!r}")
    values = []
    for part in parts:
        try:
            value = float(part)
        except ValueError:
            raise InputError(f"{what}: {part!r} is not a number (expected {form})") from None
        if not math.isfinite(value):
            raise InputError(f"{what}: {part!r} is not a finite number")
        values.append(value)
    return tuple(values)


def _triple(values: Sequence[float] | None) -> tuple[float, float, float] | None:
    if values is None:
        return None
    x, y, z = (float(v) for v in values)
    return (x, y, z)


@dataclass(frozen=True)
class ContactRegion:
    """Where the contacts may lie: a box, a ball or their intersection, object frame (m).

    Attributes
    ----------
    low, high : tuple of 3 float or None
        Opposite corners of the axis-aligned box (``low < high`` on every axis).
    center : tuple of 3 float or None
        Centre of the ball.
    radius : float or None
        Radius of the ball (> 0); given together with ``center``.
    fingers : {"all", "any", "finger1", "thumb", "finger2"}
        Whose contacts lie in the region: all three (the default), at least one, or that
        finger's (module docstring).
    """

    low: tuple[float, float, float] | None = None
    high: tuple[float, float, float] | None = None
    center: tuple[float, float, float] | None = None
    radius: float | None = None
    fingers: str = "all"

    def __post_init__(self) -> None:
        if self.fingers not in FINGER_CHOICES:
            raise InputError(f"region fingers must be one of {', '.join(FINGER_CHOICES)}, got {self.fingers!r}")
        for name in ("low", "high", "center"):
            value = getattr(self, name)
            if value is not None:
                if len(value) != 3:
                    raise InputError(f"region {name} must have 3 coordinates, got {len(value)}")
                object.__setattr__(self, name, _triple(value))
        if (self.low is None) != (self.high is None):
            raise InputError("a region box needs both corners (x0,y0,z0,x1,y1,z1)")
        if (self.center is None) != (self.radius is None):
            raise InputError("a region ball needs both a centre (--near X,Y,Z) and a radius (--radius R)")
        if self.low is None and self.center is None:
            raise InputError("a region needs a box or a ball (centre and radius)")
        values = [v for part in (self.low, self.high, self.center) if part is not None for v in part]
        if self.radius is not None:
            object.__setattr__(self, "radius", float(self.radius))
            values.append(self.radius)
        if not all(math.isfinite(v) for v in values):
            raise InputError("region coordinates must be finite numbers")
        if self.low is not None and self.high is not None:
            for axis, lo, hi in zip("xyz", self.low, self.high, strict=True):
                if not lo < hi:
                    raise InputError(f"region box: {axis}0 = {lo:g} must be below {axis}1 = {hi:g} "
                                     "(give the corners as x0,y0,z0,x1,y1,z1 with x0 < x1, y0 < y1, z0 < z1)")
        if self.radius is not None and not self.radius > 0:
            raise InputError(f"the region radius must be > 0 m, got {self.radius:g}")

    @classmethod
    def from_text(cls, box: str | None = None, near: str | None = None, radius: float | None = None,
                  fingers: str = "all") -> "ContactRegion":
        """The region of ``--region x0,y0,z0,x1,y1,z1`` and/or ``--near X,Y,Z --radius R``, ``--region-fingers``."""
        low = high = None
        if box is not None:
            numbers = parse_numbers(box, ("x0", "y0", "z0", "x1", "y1", "z1"), "the region box")
            low, high = numbers[:3], numbers[3:]
        center = parse_numbers(near, ("x", "y", "z"), "the region centre") if near is not None else None
        return cls(low=_triple(low), high=_triple(high), center=_triple(center), radius=radius, fingers=fingers)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Which points lie in the region (boundary included).

        Parameters
        ----------
        points : np.ndarray, shape (n, 3)

        Returns
        -------
        np.ndarray, shape (n,), bool
        """
        points = np.asarray(points, float).reshape(-1, 3)
        inside = np.ones(points.shape[0], dtype=bool)
        if self.low is not None and self.high is not None:
            inside &= np.all((points >= np.asarray(self.low)) & (points <= np.asarray(self.high)), axis=1)
        if self.center is not None and self.radius is not None:
            inside &= np.linalg.norm(points - np.asarray(self.center), axis=1) <= self.radius
        return inside

    def to_record(self) -> dict:
        """The region as the grasp record's ``region`` field (``schemas/gmctl.grasp.v1.json``)."""
        return {"box": None if self.low is None or self.high is None else [list(self.low), list(self.high)],
                "center": None if self.center is None else list(self.center),
                "radius": self.radius, "fingers": self.fingers}

    def key(self) -> str:
        """Canonical text of the region (part of the hierarchy's cache key)."""
        return json.dumps(self.to_record(), sort_keys=True)

    def describe(self) -> str:
        """The region in a message: ``box (x0, y0, z0)-(x1, y1, z1) m`` and/or ``ball ... m``."""
        parts = []
        if self.low is not None and self.high is not None:
            parts.append("box ({:g}, {:g}, {:g})-({:g}, {:g}, {:g}) m".format(*self.low, *self.high))
        if self.center is not None and self.radius is not None:
            parts.append("ball of radius {:g} m about ({:g}, {:g}, {:g})".format(self.radius, *self.center))
        return " and ".join(parts)

    def satisfied(self, inside: np.ndarray) -> np.ndarray:
        """Whether contact triples have their contacts in the region as ``fingers`` asks.

        Parameters
        ----------
        inside : np.ndarray, shape (K, 3), bool
            Per triple, whether each finger's contact (finger1, thumb, finger2) is inside.

        Returns
        -------
        np.ndarray, shape (K,), bool
        """
        inside = np.asarray(inside, dtype=bool).reshape(-1, 3)
        if self.fingers == "all":
            return np.asarray(inside.all(axis=1))
        if self.fingers == "any":
            return np.asarray(inside.any(axis=1))
        return inside[:, FINGERTIP_NAMES.index(self.fingers)]


def region_points(obj: GraspObject, region: ContactRegion, params: HftsParams = HftsParams()) -> np.ndarray:
    """The object's sampled surface points (those the hierarchy is built from) inside the region.

    Returns
    -------
    np.ndarray, shape (k, 3)

    Raises
    ------
    UsageError
        Fewer than :data:`MIN_REGION_POINTS` of them lie in the region (it misses the object).
    """
    positions, _, sampled = object_surface_points(obj, params)
    inside = positions[region.contains(positions)]
    if inside.shape[0] < MIN_REGION_POINTS:
        low, high = obj.mesh.bounds
        raise UsageError(f"the region {region.describe()} holds {inside.shape[0]} of the {sampled} surface points of "
                         f"{obj.name}; give a region that meets its surface (the object spans "
                         "({:.3g}, {:.3g}, {:.3g})-({:.3g}, {:.3g}, {:.3g}) m)".format(*low, *high))
    return inside


def restrict_hierarchy(obj: GraspObject, region: ContactRegion, params: HftsParams = HftsParams(),
                       keep: PointFilter | None = None, keep_key: str = "") -> tuple[HftsParams, PointFilter, str]:
    """The hierarchy parameters, point filter and cache-key text of planning inside a region.

    Parameters
    ----------
    obj : GraspObject
    region : ContactRegion
    params : HftsParams
        The parameters without the region.
    keep, keep_key : optional
        Another point filter (e.g. above a table) and its key text, combined with the region's.

    Returns
    -------
    params : HftsParams
        ``params`` with the smoothness radius capped at ``smooth_radius_fraction`` of the
        smallest extent of the region's surface points (module docstring).
    keep : callable
        ``keep(points (n, 3)) -> bool (n,)``: inside the region (and kept by ``keep``).
    keep_key : str

    Raises
    ------
    UsageError
        The region holds fewer than :data:`MIN_REGION_POINTS` surface points.
    """
    inside = region_points(obj, region, params)
    extent = float(np.min(inside.max(axis=0) - inside.min(axis=0)))
    # not below a few point spacings: a region of (nearly) coplanar points, such as one face of
    # a box, has no extent across its plane, and a neighbourhood needs neighbours
    floor = MIN_RADIUS_SPACINGS / params.points_per_metre
    radius = min(params.smooth_radius, max(params.smooth_radius_fraction * extent, floor))
    whole_radius = min(params.smooth_radius, params.smooth_radius_fraction * float(np.min(obj.mesh.extents)))
    params = dataclasses.replace(params, smooth_radius=radius)
    other = keep
    smooth_outside: set = set()
    if region.fingers != "all":
        # the rest of the surface is filtered as without a region: the points smooth at the
        # object's own radius (the same sampled points the build filters at the region's)
        positions, normals, _ = object_surface_points(obj, params)
        smooth = smooth_mask(positions, normals, whole_radius, params.smooth_max_variance, params.min_points)
        smooth_outside = {row.tobytes() for row in positions[smooth]}

    def keep_in_region(points: np.ndarray) -> np.ndarray:
        kept = region.contains(points)
        if region.fingers != "all":
            kept |= np.array([row.tobytes() in smooth_outside for row in np.asarray(points, float)], dtype=bool)
        return kept if other is None else kept & np.asarray(other(points), dtype=bool)

    return params, keep_in_region, f"{keep_key}-region-{region.key()}"


class RegionSearchSpace(SearchSpace):
    """A search space whose candidate triples must have their contacts in a region as it asks.

    For ``fingers`` other than ``"all"`` the hierarchy holds the whole surface; a node "reaches"
    the region when one of its leaves lies in it. Every level's table then marks as invalid the
    triples without the asked-for nodes reaching the region (``any``: at least one; a finger:
    that finger's), so the hill climbing and the descent never choose them, and at the leaves
    the contacts are in the region. A start triple that does not qualify has Gamma = -inf, so
    the first qualifying proposal replaces it.
    """

    def __init__(self, hierarchy: Hierarchy, center: np.ndarray, torque_scale: float, heuristic: object,
                 kind: str, region: ContactRegion, alpha: float | None = None, **kwargs: Any) -> None:
        self.region = region
        self.reaches = _nodes_reaching(hierarchy, region)
        super().__init__(hierarchy, center, torque_scale, heuristic, kind, alpha=alpha, **kwargs)

    def table(self, lists: Sequence[ArrayLike], bound_iterations: int | None = None,
              keep_quality: bool = False) -> LevelTable:
        table = super().table(lists, bound_iterations, keep_quality)
        table.valid &= self.region.satisfied(self.reaches[table.nodes])
        return table

    def exact_gamma(self, table: LevelTable, row: int) -> tuple[float, float | None]:
        if not table.valid[row]:
            return -np.inf, 0.0 if self.uses_quality else None
        return super().exact_gamma(table, row)


def _nodes_reaching(tree: Hierarchy, region: ContactRegion) -> np.ndarray:
    """Per node (M,), bool: one of its leaves (its own mean, for a leaf) lies in the region."""
    reaches = np.zeros(tree.n_nodes, dtype=bool)
    leaves = tree.first_child < 0
    reaches[leaves] = region.contains(tree.position[leaves])
    # children come after their parents (breadth first): one pass from the last node up
    for node in range(tree.n_nodes - 1, 0, -1):
        if reaches[node]:
            reaches[tree.parent[node]] = True
    return reaches


def region_search_space(tree: Hierarchy, obj: GraspObject, heuristic: object, kind: str,
                        region: ContactRegion | None, alpha: float | None = None,
                        quality_cache: QualityCache | None = None) -> SearchSpace:
    """The search space of planning on ``tree`` (built by :func:`restrict_hierarchy`) for ``region``.

    ``quality_cache`` keeps the top-level quality table between plans (:class:`SearchSpace`).
    """
    if region is None or region.fingers == "all":
        return SearchSpace.for_object(tree, obj, heuristic, kind, alpha=alpha, quality_cache=quality_cache)
    return RegionSearchSpace(tree, obj.center_mass, obj.torque_scale, heuristic, kind, region, alpha=alpha,
                             quality_cache=quality_cache)


def judged_in_region(realisation: Realisation, positions: np.ndarray, region: ContactRegion) -> Realisation:
    """``realisation``, made invalid (``outside_region``) when its contacts (3, 3) miss the region."""
    if region.satisfied(region.contains(positions)[None])[0]:
        return realisation
    return dataclasses.replace(realisation, valid=False, reason=FailureReason.OUTSIDE_REGION)


__all__ = ["FINGER_CHOICES", "MIN_REGION_POINTS", "ContactRegion", "RegionSearchSpace", "parse_numbers",
           "region_points", "region_search_space", "judged_in_region", "restrict_hierarchy"]
