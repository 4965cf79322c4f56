"""The built-in objects of the paper, built from primitives as single watertight meshes.

Every object is one closed, consistently wound shell (no boolean unions: trimesh's
boolean engine needs manifold3d, which is not a dependency), in metres. The object
frame has its **origin at the centre of mass** (of the solid, uniform density) and the
long axis of upright objects along +z. Meshes are deterministic (the same vertices on
every call), built lazily on first use and cached per process; :func:`builtin_mesh`
hands out copies so a caller cannot change the cache.

Objects of the simulated evaluation (paper Fig. 5, 7, 8): rivella, box, pen, jug, ball,
key, rivella_big, disk; the real-robot set (paper Table II): glue, crayola, toblerone,
cheezit. Their dimensions are in :data:`SPECS` and ``gmctl objects``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import trimesh


@dataclass(frozen=True)
class ObjectSpec:
    """One built-in object: how to build it and what it is."""

    name: str
    description: str
    dimensions_m: dict = field(hash=False)
    build: Callable[[], trimesh.Trimesh] = field(hash=False, repr=False)


# ------------------------------------------------------------------ helpers
def _triangulate_polygon(polygon: np.ndarray) -> np.ndarray:
    """Ear-clipping triangulation of a simple counter-clockwise polygon.

    Parameters
    ----------
    polygon : (n, 2) float
        Vertices of a simple polygon, counter-clockwise, not closed (first != last).

    Returns
    -------
    (n - 2, 3) int
        Triangles (indices into ``polygon``), counter-clockwise.
    """
    remaining = list(range(len(polygon)))
    triangles: list[tuple[int, ...]] = []

    def cross(o: Any, a: Any, b: Any) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    while len(remaining) > 3:
        for position in range(len(remaining)):
            i_prev = remaining[position - 1]
            i_here = remaining[position]
            i_next = remaining[(position + 1) % len(remaining)]
            a, b, c = polygon[i_prev], polygon[i_here], polygon[i_next]
            if cross(a, b, c) <= 1e-15:  # reflex or flat corner: not an ear
                continue
            others = [polygon[k] for k in remaining if k not in (i_prev, i_here, i_next)]
            if any(cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0 for p in others):
                continue
            triangles.append((i_prev, i_here, i_next))
            remaining.pop(position)
            break
        else:  # pragma: no cover - only for a non-simple polygon, which we never pass
            raise ValueError("polygon is not simple")
    triangles.append(tuple(remaining))
    return np.array(triangles, dtype=np.int64)


def _extrude(polygon: Any, height: float) -> trimesh.Trimesh:
    """Extrude a simple counter-clockwise polygon (n, 2) along +z into a closed prism."""
    polygon = np.asarray(polygon, dtype=np.float64)
    n = len(polygon)
    caps = _triangulate_polygon(polygon)
    vertices = np.vstack([np.column_stack([polygon, np.zeros(n)]),
                          np.column_stack([polygon, np.full(n, height)])])
    here = np.arange(n)
    after = (here + 1) % n
    sides = np.vstack([np.column_stack([here, after, after + n]),
                       np.column_stack([here, after + n, here + n])])
    faces = np.vstack([caps[:, ::-1], caps + n, sides])  # bottom faces -z, top +z, sides outward
    return trimesh.Trimesh(vertices, faces, process=True)


def _centred(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Move a watertight mesh so that its centre of mass is at the origin."""
    mesh.apply_translation(-mesh.center_mass)
    return mesh


# ------------------------------------------------------------------ builders
#: Rivella bottle profile (radius, height) in metres, bottom to top.
RIVELLA_PROFILE = np.array([
    [0.0, 0.0], [0.029, 0.0], [0.0325, 0.004], [0.0325, 0.105],
    [0.0315, 0.118], [0.028, 0.13], [0.022, 0.142], [0.0165, 0.153], [0.0135, 0.162],
    [0.0130, 0.188], [0.0150, 0.190], [0.0150, 0.196], [0.0140, 0.200], [0.0, 0.200],
])


def _rivella() -> trimesh.Trimesh:
    return _centred(trimesh.creation.revolve(RIVELLA_PROFILE, sections=64))


def _rivella_big() -> trimesh.Trimesh:
    mesh = _rivella()
    mesh.apply_scale(4.0)
    return mesh


def _box() -> trimesh.Trimesh:
    return trimesh.creation.box(extents=(0.05, 0.09, 0.14))


def _pen() -> trimesh.Trimesh:
    # trimesh's capsule height is the cylinder part: total length = height + 2 radius
    return _centred(trimesh.creation.capsule(height=0.14 - 0.012, radius=0.006, count=[24, 24]))


def _ball() -> trimesh.Trimesh:
    return _centred(trimesh.creation.icosphere(subdivisions=3, radius=0.035))


def _cylinder(radius: float, height: float, sections: int) -> trimesh.Trimesh:
    return _centred(trimesh.creation.cylinder(radius=radius, height=height, sections=sections))


#: Key outline (x, y) in metres, counter-clockwise: blade with three teeth, round bow.
def _key_outline() -> np.ndarray:
    bow_radius, bow_x, blade_half = 0.0125, 0.0125, 0.004
    join = np.arcsin(blade_half / bow_radius)
    join_x = bow_x + bow_radius * np.cos(join)
    blade = [[join_x, -blade_half]]
    for tooth_x in (0.030, 0.037, 0.044):  # teeth hang below the blade
        blade += [[tooth_x, -blade_half], [tooth_x + 0.002, -0.0075], [tooth_x + 0.004, -blade_half]]
    blade += [[0.050, -blade_half], [0.050, 0.002], [0.048, blade_half], [join_x, blade_half]]
    # include the extreme angles so that the bow spans exactly 2 x bow_radius
    angles = np.union1d(np.linspace(join, 2 * np.pi - join, 40)[1:-1], np.pi * np.array([0.5, 1.0, 1.5]))
    bow = np.column_stack([bow_x + bow_radius * np.cos(angles), bow_radius * np.sin(angles)])
    return np.vstack([np.array(blade), bow])


def _key() -> trimesh.Trimesh:
    return _centred(_extrude(_key_outline(), 0.003))


def _toblerone() -> trimesh.Trimesh:
    side = 0.035
    triangle = np.array([[0.0, 0.0], [side, 0.0], [side / 2, side * np.sqrt(3) / 2]])
    return _centred(_extrude(triangle, 0.20))


# ---- the jug: a revolved body and a handle tube stitched into two holes of the body
JUG_RADIUS = 0.05
JUG_HEIGHT = 0.16
#: heights (above the base) of the centres of the handle's lower and upper roots
JUG_HANDLE_ROOTS = (0.035, 0.125)
#: how far the handle's centre line bulges out of the body (m)
JUG_HANDLE_REACH = 0.035
#: handle cross-section: width (tangential) and thickness (m)
JUG_HANDLE_WIDTH = 0.0195
JUG_HANDLE_THICKNESS = 0.012


def _jug() -> trimesh.Trimesh:
    """A jug body with a handle, as one watertight genus-1 shell without booleans.

    The body is a grid of rings (64 around, rows at chosen heights). At each root of the
    handle a 4 x 2 patch of body quads is left out; the handle is a tube swept along a
    half ellipse whose first and last cross-sections *are* the boundaries of those two
    holes, so every edge is shared by exactly two faces.
    """
    sections = 64
    half_t = JUG_HANDLE_THICKNESS / 2
    low, high = JUG_HANDLE_ROOTS
    ring_z = np.array([0.0, 0.006, 0.018, low - half_t, low, low + half_t, 0.055, 0.07, 0.085, 0.1,
                       high - half_t, high, high + half_t, 0.142, 0.154, JUG_HEIGHT])
    ring_r = np.full(len(ring_z), JUG_RADIUS)
    ring_r[0], ring_r[-1] = 0.046, 0.047  # bevelled base and rim
    theta = 2 * np.pi * np.arange(sections) / sections
    n_rings = len(ring_z)
    ring_vertices = np.stack([ring_r[:, None] * np.cos(theta), ring_r[:, None] * np.sin(theta),
                              np.repeat(ring_z[:, None], sections, axis=1)], axis=-1).reshape(-1, 3)
    bottom_index, top_index = n_rings * sections, n_rings * sections + 1
    vertices: list = [ring_vertices, [[0.0, 0.0, 0.0], [0.0, 0.0, JUG_HEIGHT]]]

    def vid(ring: Any, column: Any) -> int:
        return ring * sections + column % sections

    # holes: 4 columns wide around theta = pi (the -x side), 2 rows high
    first_column = sections // 2 - 2
    lower_ring, upper_ring = 3, 10
    hole_quads = {(r, c) for base in (lower_ring, upper_ring) for r in (base, base + 1)
                  for c in range(first_column, first_column + 4)}
    faces = []
    for ring in range(n_rings - 1):
        for column in range(sections):
            if (ring, column) in hole_quads:
                continue
            a, b = vid(ring, column), vid(ring, column + 1)
            c, d = vid(ring + 1, column + 1), vid(ring + 1, column)
            faces += [(a, b, c), (a, c, d)]  # counter-clockwise seen from outside
    for column in range(sections):
        faces.append((bottom_index, vid(0, column + 1), vid(0, column)))
        faces.append((top_index, vid(n_rings - 1, column), vid(n_rings - 1, column + 1)))

    # hole boundary as (ring offset 0..2, column) in cyclic order, 12 vertices
    cycle = ([(0, first_column + k) for k in range(4)] + [(k, first_column + 4) for k in range(2)]
             + [(2, first_column + 4 - k) for k in range(4)] + [(2 - k, first_column) for k in range(2)])
    lower_ids = [vid(lower_ring + dr, c) for dr, c in cycle]
    # the tube's cross-section frame turns over along the arc: row offset dr maps to 2 - dr
    upper_ids = [vid(upper_ring + 2 - dr, c) for dr, c in cycle]
    lower_points = ring_vertices[lower_ids]
    # cross-section coordinates: u across the width (y), v across the thickness (z at the root)
    u = lower_points[:, 1] / np.abs(lower_points[:, 1]).max()
    v = (lower_points[:, 2] - low) / half_t

    n_stations = 24
    s = np.linspace(0.0, 1.0, n_stations + 1)[1:-1]
    centre_z, half_span = (low + high) / 2, (high - low) / 2
    path = np.column_stack([-JUG_RADIUS - JUG_HANDLE_REACH * np.sin(np.pi * s), np.zeros_like(s),
                            centre_z - half_span * np.cos(np.pi * s)])
    tangent = np.column_stack([-JUG_HANDLE_REACH * np.cos(np.pi * s), np.zeros_like(s),
                               half_span * np.sin(np.pi * s)])
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    across = np.array([0.0, 1.0, 0.0])
    normal = np.cross(across, tangent)  # +z at the lower root, -z at the upper one
    # round the rectangular section towards an ellipse away from the roots
    angle = np.arctan2(v, u)
    blend = np.sin(np.pi * s)[:, None] ** 0.5
    u_s = (1 - blend) * u + blend * np.cos(angle)
    v_s = (1 - blend) * v + blend * np.sin(angle)
    half_w = JUG_HANDLE_WIDTH / 2
    tube_points = (path[:, None, :] + (u_s * half_w)[..., None] * across
                   + (v_s * half_t)[..., None] * normal[:, None, :])
    first_tube = bottom_index + 2
    tube_ids = first_tube + np.arange(tube_points.shape[0] * 12).reshape(-1, 12)
    vertices.append(tube_points.reshape(-1, 3))
    stations = [np.array(lower_ids)] + list(tube_ids) + [np.array(upper_ids)]
    tube_faces = []
    for here, after in zip(stations[:-1], stations[1:], strict=True):
        for m in range(12):
            a, b = here[m], here[(m + 1) % 12]
            c, d = after[(m + 1) % 12], after[m]
            tube_faces += [(a, b, c), (a, c, d)]
    points = np.vstack(vertices)
    tube = np.array(tube_faces)
    # orient the tube outward: the middle station's faces must face away from the centre line
    middle = len(tube) // 2
    triangle = points[tube[middle]]
    face_normal = np.cross(triangle[1] - triangle[0], triangle[2] - triangle[0])
    if np.dot(face_normal, triangle.mean(axis=0) - path[len(path) // 2]) < 0:
        tube = tube[:, ::-1]
    mesh = trimesh.Trimesh(points, np.vstack([np.array(faces), tube]), process=True)
    return _centred(mesh)


SPECS: dict[str, ObjectSpec] = {spec.name: spec for spec in [
    ObjectSpec("rivella", "Rivella bottle: revolved profile with shoulder, neck and lip (solid, 0.49 l)",
               {"diameter": 0.065, "height": 0.20, "neck_diameter": 0.026}, _rivella),
    ObjectSpec("box", "rectangular box", {"x": 0.05, "y": 0.09, "z": 0.14}, _box),
    ObjectSpec("pen", "pen: a capsule along z", {"diameter": 0.012, "length": 0.14}, _pen),
    ObjectSpec("jug", "jug: solid revolved body with a handle tube on the -x side (one genus-1 shell)",
               {"body_diameter": 0.10, "height": 0.16, "handle_reach": 0.041,
                "handle_width": JUG_HANDLE_WIDTH, "handle_thickness": JUG_HANDLE_THICKNESS}, _jug),
    ObjectSpec("ball", "ball: icosphere (1280 faces)", {"diameter": 0.07}, _ball),
    ObjectSpec("key", "flat key lying in the xy plane: round bow (no hole) and a blade with three teeth",
               {"length": 0.05, "width": 0.025, "thickness": 0.003}, _key),
    ObjectSpec("rivella_big", "the rivella bottle scaled by 4.0 (paper Fig. 8): needs a wide-open hand",
               {"diameter": 0.26, "height": 0.80, "neck_diameter": 0.104}, _rivella_big),
    ObjectSpec("disk", "large flat disk (paper Fig. 8): needs the knuckle opened far",
               {"diameter": 0.25, "thickness": 0.02}, lambda: _cylinder(0.125, 0.02, 96)),
    ObjectSpec("glue", "glue stick: a cylinder", {"diameter": 0.03, "height": 0.10},
               lambda: _cylinder(0.015, 0.10, 48)),
    ObjectSpec("crayola", "crayon box lying flat", {"x": 0.09, "y": 0.12, "z": 0.02},
               lambda: trimesh.creation.box(extents=(0.09, 0.12, 0.02))),
    ObjectSpec("toblerone", "Toblerone: equilateral triangular prism standing on an end",
               {"side": 0.035, "length": 0.20}, _toblerone),
    ObjectSpec("cheezit", "Cheez-It box standing upright", {"x": 0.06, "y": 0.16, "z": 0.22},
               lambda: trimesh.creation.box(extents=(0.06, 0.16, 0.22))),
]}


def builtin_names() -> list[str]:
    """Names of the built-in objects, in catalogue order."""
    return list(SPECS)


@functools.lru_cache(maxsize=None)
def _cached_mesh(name: str) -> trimesh.Trimesh:
    mesh = SPECS[name].build()
    return mesh


def builtin_mesh(name: str) -> trimesh.Trimesh:
    """A copy of the cached mesh of a built-in object (metres, centre of mass at the origin).

    Raises
    ------
    KeyError
        If ``name`` is not a built-in object (``load_object`` turns this into an InputError).
    """
    if name not in SPECS:
        raise KeyError(name)
    cached = _cached_mesh(name)
    return trimesh.Trimesh(np.array(cached.vertices), np.array(cached.faces), process=False)


def catalogue() -> list[dict]:
    """The built-in objects.

    Returns
    -------
    list of dict
        One per object, in catalogue order: ``name``, ``description``, ``dimensions_m``
        (named nominal dimensions, metres) and ``extents_m`` (3,) list, the axis-aligned
        extents of the mesh as built.
    """
    return [{"name": spec.name, "description": spec.description,
             "dimensions_m": dict(spec.dimensions_m),
             "extents_m": [float(e) for e in _cached_mesh(spec.name).extents]}
            for spec in SPECS.values()]
