"""Pictures of grasps: the object, the SDH at a grasp's pose and joints, the contacts marked.

Rendering is headless: pybullet's TinyRenderer (``getCameraImage`` with ``ER_TINY_RENDERER``)
in DIRECT clients, so no display and no GPU are needed. Each view is rendered in two passes
with the same view and projection matrices:

1. the scene: the object (a visual mesh) and the hand (gmctl's URDF, ``gmctl/hand/sdh.urdf``);
2. the markers: one sphere per contact and a thin cylinder along its outward normal, in a
   client of their own, in the fingertip colours (finger1 red, thumb green, finger2 blue).

The markers are then laid over the scene: fully where they are in front of the scene or less
than :attr:`RenderSettings.xray_depth` behind it (a contact lies between a fingertip pad and
the surface, so a fingertip would otherwise hide its own marker), faded where they are farther
behind (a contact on the far side of the object). A caption band above the views names the
grasp: index, object, Q, epsilon and validity (or the execution's success and reason).

The camera of every view looks at the centre of the bounding box of the object and the hand,
from a direction fixed in the palm frame (so each view shows the grasp the same way whatever
the pose), the object's z axis up, and is pulled back until every corner of that box fits
with a margin.

Typical use::

    from gmctl.sim.render import GraspRenderer, RenderSettings, picture_from_record, write_png
    with GraspRenderer(RenderSettings(width=480, height=360, views=2)) as renderer:
        image = renderer.render(picture_from_record(record, obj)).image
    write_png(image, "grasp.png")

:func:`render_grid` draws many grasps (on any objects) into one contact sheet, for figures
such as the paper's Fig. 1.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike
from PIL import Image, ImageDraw, ImageFont

from gmctl.errors import InputError
from gmctl.files import write_atomic
from gmctl.hand import urdf_path
from gmctl.hand.kinematics import (
    BASE_RADIUS,
    LINK_RADIUS,
    PALM_BOX,
    base_axes,
    connect_pybullet,
    import_pybullet,
    link_segments,
    pybullet_joint_arrays,
    pybullet_load_flags,
)
from gmctl.hand.model import FINGERTIP_NAMES, N_JOINTS
from gmctl.objects.load import GraspObject
from gmctl.records.grasp import joints_and_pose
from gmctl.rotations import bullet_quaternion, pose_from_quaternion, quaternion_z_to
from gmctl.sim.support import Support, support_from_record
from gmctl.tolerances import NORMAL_MIN_NORM

#: RGB colours (0-1) of the hand, the object and the contact markers (finger1, thumb, finger2).
HAND_COLOUR = (0.50, 0.52, 0.56)
OBJECT_COLOUR = (0.93, 0.76, 0.45)
MARKER_COLOURS = ((0.90, 0.08, 0.08), (0.08, 0.70, 0.15), (0.10, 0.30, 0.95))
BACKGROUND_COLOUR = (1.0, 1.0, 1.0)
TABLE_COLOUR = (0.62, 0.74, 0.62)
#: Camera directions (from the target towards the camera) in the palm frame, one per view:
#: beside the fingers and a little behind the palm plane, then the opposite side, then from
#: beyond the object, facing the palm. z of the palm frame is the palm normal (towards the fingers), the thumb
#: sits at -x, finger1 at +y, finger2 at -y.
VIEW_DIRECTIONS = (
    (0.45, 1.0, -0.35),
    (0.45, -1.0, -0.35),
    (0.3, 0.35, 1.0),
)
MAX_VIEWS = len(VIEW_DIRECTIONS)
#: Labels of the segmentation images of :class:`Rendering` (0 background, then these).
LABEL_OBJECT = 1
LABEL_HAND = 2
LABEL_MARKER = (3, 4, 5)   # contact spheres of finger1, thumb, finger2
LABEL_NORMAL = (6, 7, 8)   # their normal lines
LABEL_TABLE = 9            # the support plane (--support-plane)
#: The table drawn under an object resting on it: a square slab (m), centred below the object.
TABLE_HALF_SIDE = 0.3
TABLE_THICKNESS = 0.004
#: Smallest cosine between a view direction and the table's normal: cameras stay above the table.
MIN_ELEVATION = 0.3
#: Where a body is put to take it out of the picture (m).
_AWAY = (1.0e3, 1.0e3, 1.0e3)


@dataclass(frozen=True)
class RenderSettings:
    """How grasp pictures look.

    Attributes
    ----------
    width, height : int
        Size of each view (pixels); a picture is ``views`` views side by side under a caption.
    views : int
        Number of views per grasp (1 to ``MAX_VIEWS``), directions ``VIEW_DIRECTIONS``.
    fov_deg : float
        Vertical field of view of the camera (degrees).
    margin : float
        Fraction of the picture left free around the bounding box of the object and the hand.
    marker_radius : float
        Radius of the contact spheres (m).
    normal_length : float or None
        Length of the normal lines (m); None: 0.35 of the object's largest extent, at least 2 cm.
    normal_radius : float
        Radius of the normal lines (m).
    xray_depth : float
        A marker this far (m) behind the scene's surface is still drawn in full (fingertip
        capsules are 28 mm thick); deeper ones are drawn faded.
    faded : float
        Opacity of a marker hidden deeper than ``xray_depth`` (0 to 1).
    caption : bool
        Draw the caption band.
    caption_height : int or None
        Height of the caption band (pixels); None: from the picture height (at least 22).
    shadow : bool
        TinyRenderer's shadows.
    """

    width: int = 480
    height: int = 360
    views: int = 2
    fov_deg: float = 35.0
    margin: float = 0.08
    marker_radius: float = 0.0055
    normal_length: float | None = None
    normal_radius: float = 0.0012
    xray_depth: float = 0.03
    faded: float = 0.45
    caption: bool = True
    caption_height: int | None = None
    shadow: bool = False

    def __post_init__(self):
        if not (16 <= int(self.width) <= 4096 and 16 <= int(self.height) <= 4096):
            raise InputError(f"picture size {self.width}x{self.height} is outside 16x16 to 4096x4096 pixels")
        if not 1 <= int(self.views) <= MAX_VIEWS:
            raise InputError(f"views must be 1 to {MAX_VIEWS}, got {self.views}")
        if not 5.0 <= float(self.fov_deg) <= 120.0:
            raise InputError(f"fov_deg must be within 5 and 120 degrees, got {self.fov_deg}")

    @property
    def band(self) -> int:
        """Height of the caption band (pixels), 0 without a caption."""
        if not self.caption:
            return 0
        if self.caption_height is not None:
            return int(self.caption_height)
        return max(22, int(round(self.height * 0.075)))


@dataclass
class GraspPicture:
    """What one picture shows: an object, and optionally the hand and its contacts.

    Attributes
    ----------
    obj : GraspObject
        The object (its mesh, object frame = world frame).
    joints : ndarray (7,) or None
        Hand configuration (rad, ``JOINT_NAMES`` order); None: the object alone.
    pose : ndarray (4, 4) or None
        Palm frame in the object frame.
    positions : ndarray (3, 3) or None
        Contact points (rows finger1, thumb, finger2), object frame; None: no markers.
    normals : ndarray (3, 3) or None
        Outward unit normals at the contacts.
    caption : str
        The caption's text (left part).
    status : str
        A short verdict shown at the caption's right ("valid", "failed: no_contact", ...).
    ok : bool or None
        Colours the verdict: True green, False red, None grey.
    support : Support or None
        The table the object rests on (drawn under it); None: free space.
    """

    obj: GraspObject
    joints: np.ndarray | None = None
    pose: np.ndarray | None = None
    positions: np.ndarray | None = None
    normals: np.ndarray | None = None
    caption: str = ""
    status: str = ""
    ok: bool | None = None
    support: Support | None = None


@dataclass
class View:
    """One rendered view and the camera that made it.

    Attributes
    ----------
    rgb : ndarray (H, W, 3) uint8
        The view with the markers laid over it.
    labels : ndarray (H, W) uint8
        What each pixel shows: 0 background, ``LABEL_OBJECT``, ``LABEL_HAND``, or
        ``LABEL_MARKER[i]`` for contact i's sphere and ``LABEL_NORMAL[i]`` for its normal line
        (where they are drawn in full, not faded).
    view_matrix, projection_matrix : tuple of 16 floats
        pybullet's (column-major) matrices of the camera.
    """

    rgb: np.ndarray
    labels: np.ndarray
    view_matrix: tuple
    projection_matrix: tuple

    def project(self, points: ArrayLike) -> np.ndarray:
        """Pixel coordinates (column, row) of world points, with this view's camera.

        Parameters
        ----------
        points : array_like (k, 3)

        Returns
        -------
        ndarray (k, 2) float
            Column and row (pixel centres at integer + 0.5; row 0 at the top).
        """
        return project_points(points, self.view_matrix, self.projection_matrix,
                              self.rgb.shape[1], self.rgb.shape[0])


@dataclass
class Rendering:
    """A picture of one grasp: the views side by side under the caption band.

    Attributes
    ----------
    image : ndarray (band + H, views * W, 3) uint8
    views : list of View
    band : int
        Height of the caption band above the views (pixels); view v's pixel (c, r) is the
        image's pixel (v * W + c, band + r).
    """

    image: np.ndarray
    views: list = field(default_factory=list)
    band: int = 0


def project_points(points: ArrayLike, view_matrix: Any, projection_matrix: Any, width: int, height: int) -> np.ndarray:
    """Project world points to pixel coordinates with pybullet camera matrices.

    Parameters
    ----------
    points : array_like (k, 3)
    view_matrix, projection_matrix : sequence of 16 floats
        Column-major, as ``computeViewMatrix`` / ``computeProjectionMatrixFOV`` return them.
    width, height : int
        Image size (pixels).

    Returns
    -------
    ndarray (k, 2)
        Column (x to the right) and row (y downwards) of each point.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    view = np.asarray(view_matrix, dtype=float).reshape(4, 4).T
    projection = np.asarray(projection_matrix, dtype=float).reshape(4, 4).T
    clip = (projection @ view @ np.c_[points, np.ones(len(points))].T).T
    ndc = clip[:, :2] / clip[:, 3:4]
    column = (ndc[:, 0] + 1.0) * 0.5 * width
    row = (1.0 - ndc[:, 1]) * 0.5 * height
    return np.c_[column, row]


# ------------------------------------------------------------------ records
def _triple(value: Any, name: str) -> np.ndarray | None:
    if value is None:
        return None
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be 3 rows of 3 numbers (finger1, thumb, finger2)") from None
    if array.shape != (3, 3) or not np.all(np.isfinite(array)):
        raise InputError(f"{name} must be 3 rows of 3 finite numbers (finger1, thumb, finger2), "
                         f"got shape {array.shape}")
    return array


def _number(record: dict, name: str) -> float | None:
    value = record.get(name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def picture_from_record(record: dict, obj: GraspObject, index: int | None = None) -> GraspPicture:
    """A :class:`GraspPicture` of a grasp record (``gmctl.grasp/1``) or an outcome (``gmctl.outcome/1``).

    Parameters
    ----------
    record : dict
        Needs ``joints`` (7 angles within the limits) and ``pose`` (4x4); ``positions`` and
        ``normals`` (3x3, or null in an outcome without contacts) give the markers.
    obj : GraspObject
        The object the grasp is on.
    index : int, optional
        Shown in the caption when the record has no ``index``.

    Returns
    -------
    GraspPicture

    Raises
    ------
    InputError
        An unknown schema or a missing or malformed field, named in the message.
    """
    schema, joints, pose = joints_and_pose(record)
    positions = _triple(record.get("positions"), "positions")
    normals = _triple(record.get("normals"), "normals")
    if (positions is None) != (normals is None):
        raise InputError("positions and normals must be given together (or both null)")
    if normals is not None:
        lengths = np.linalg.norm(normals, axis=1)
        if np.any(lengths < NORMAL_MIN_NORM):
            raise InputError("normals must not be zero vectors")
        normals = normals / lengths[:, None]
    shown = record.get("index", index)
    parts = [f"#{shown}" if isinstance(shown, int) and not isinstance(shown, bool) else "#?"]
    parts.append(getattr(obj, "name", "object"))
    quality = _number(record, "quality")
    parts.append("Q -" if quality is None else f"Q {quality:.3f}")
    if schema == "gmctl.grasp/1":
        error = _number(record, "error_after_m")
        parts.append("eps -" if error is None else f"eps {error * 1000:.1f} mm")
        valid = record.get("valid")
        if isinstance(valid, bool):
            status = "valid" if valid else f"invalid: {record.get('reason') or 'unknown'}"
            ok = valid
        else:
            status, ok = "", None
    else:
        success = record.get("success")
        ok = success if isinstance(success, bool) else None
        status = "success" if success is True else f"failed: {record.get('reason') or 'unknown'}"
    support = support_from_record(record, obj)
    if support is not None:
        parts.append(f"on a table (pose {support.pose_index})")
    return GraspPicture(obj=obj, joints=joints, pose=pose, positions=positions, normals=normals,
                        caption="  ".join(parts), status=status, ok=ok, support=support)


def object_picture(obj: GraspObject, support: Support | None = None) -> GraspPicture:
    """A :class:`GraspPicture` of an object alone (on a table with ``support``), with its name and extents."""
    extents = np.asarray(obj.mesh.extents, dtype=float) * 1000.0
    caption = f"{obj.name}  {extents[0]:.0f} x {extents[1]:.0f} x {extents[2]:.0f} mm"
    if support is not None:
        caption += f"  on a table (pose {support.pose_index} of {support.poses})"
    return GraspPicture(obj=obj, caption=caption, support=support)


# ----------------------------------------------------------------- renderer
def _linear_depth(buffer: Any, near: float, far: float) -> np.ndarray:
    """Distance along the view axis (m) of an OpenGL depth buffer in [0, 1]."""
    return far * near / (far - (far - near) * np.asarray(buffer, dtype=float))


class GraspRenderer:
    """Renders :class:`GraspPicture` s with pybullet's TinyRenderer (headless).

    Holds two pybullet DIRECT clients (the scene with the hand, and the markers) for as many
    pictures as wanted; use as a context manager or call :meth:`close`.

    Parameters
    ----------
    settings : RenderSettings
    """

    def __init__(self, settings: RenderSettings = RenderSettings()):
        self.settings = settings
        self._p = import_pybullet()
        self._scene: int | None = connect_pybullet()
        self._markers: int | None = None
        try:
            self._markers = connect_pybullet()
            self._build()
        except Exception:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc: Any):
        self.close()

    def close(self) -> None:
        """Disconnect the pybullet clients."""
        for client in (self._scene, self._markers):
            if client is not None:
                try:
                    self._p.disconnect(physicsClientId=client)
                except Exception:  # noqa: BLE001 - already gone
                    pass
        self._scene = self._markers = None

    # ------------------------------------------------------------ building
    def _build(self) -> None:
        p, cid = self._p, self._scene
        self.hand_id = p.loadURDF(str(urdf_path()), useFixedBase=True, flags=pybullet_load_flags(),
                                  physicsClientId=cid)
        self._hand_links = list(range(-1, p.getNumJoints(self.hand_id, physicsClientId=cid)))
        for link in self._hand_links:
            p.changeVisualShape(self.hand_id, link, rgbaColor=[*HAND_COLOUR, 1.0], physicsClientId=cid)
        dynamics = p.getDynamicsInfo(self.hand_id, -1, physicsClientId=cid)
        # pybullet places a base by its inertial frame, not by the URDF link frame
        self._base_inertial = pose_from_quaternion(dynamics[3], dynamics[4])
        self._hide_hand()
        self._object_ids: dict = {}       # mesh hash -> body id (one shown at a time)
        self._shown_object: Any = None
        self._marker_ids: list = []       # (sphere, normal line) per fingertip
        self._normal_length = None
        self._hulls: dict = {}            # mesh hash -> convex hull vertices (camera framing)
        self._table_id = None       # the support plane's slab, built when first needed

    def _hide_hand(self) -> None:
        self._p.resetBasePositionAndOrientation(self.hand_id, _AWAY, [0, 0, 0, 1], physicsClientId=self._scene)

    def _show_object(self, obj: GraspObject) -> None:
        p, cid = self._p, self._scene
        key = getattr(obj, "mesh_hash", None) or id(obj)
        if self._shown_object is not None and self._shown_object != key:
            p.resetBasePositionAndOrientation(self._object_ids[self._shown_object], _AWAY, [0, 0, 0, 1],
                                              physicsClientId=cid)
        if key not in self._object_ids:
            # smooth across gentle bends only: a box keeps its flat faces, a bottle looks round
            mesh = obj.mesh.smooth_shaded
            shape = p.createVisualShape(p.GEOM_MESH, vertices=np.asarray(mesh.vertices, float).tolist(),
                                        indices=np.asarray(mesh.faces, np.int64).reshape(-1).tolist(),
                                        normals=np.asarray(mesh.vertex_normals, float).tolist(),
                                        rgbaColor=[*OBJECT_COLOUR, 1.0], physicsClientId=cid)
            if shape < 0:
                raise InputError(f"pybullet could not build a visual shape of the mesh of {obj.name!r}")
            self._object_ids[key] = p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=shape,
                                                      basePosition=[0, 0, 0], physicsClientId=cid)
        p.resetBasePositionAndOrientation(self._object_ids[key], [0, 0, 0], [0, 0, 0, 1], physicsClientId=cid)
        self._shown_object = key

    def _set_hand(self, joints: np.ndarray, pose: np.ndarray) -> None:
        p, cid = self._p, self._scene
        indices, angles = pybullet_joint_arrays(joints)
        for index, angle in zip(indices, angles, strict=True):
            p.resetJointState(self.hand_id, int(index), float(angle), 0.0, physicsClientId=cid)
        base = pose @ self._base_inertial
        p.resetBasePositionAndOrientation(self.hand_id, base[:3, 3].tolist(),
                                          bullet_quaternion(base[:3, :3]), physicsClientId=cid)

    def _ensure_markers(self, length: Any) -> None:
        """The marker bodies, rebuilt when the normal length changes."""
        p, cid = self._p, self._markers
        if self._marker_ids and self._normal_length is not None and abs(self._normal_length - length) < 1e-9:
            return
        for sphere, line in self._marker_ids:
            p.removeBody(sphere, physicsClientId=cid)
            p.removeBody(line, physicsClientId=cid)
        radius, thin = self.settings.marker_radius, self.settings.normal_radius
        self._marker_ids = []
        for colour in MARKER_COLOURS:
            sphere_shape = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=[*colour, 1.0],
                                               physicsClientId=cid)
            # the line's shape is shifted so that its body frame sits at the contact
            line_shape = p.createVisualShape(p.GEOM_CYLINDER, radius=thin, length=length,
                                             visualFramePosition=[0, 0, length / 2], rgbaColor=[*colour, 1.0],
                                             physicsClientId=cid)
            sphere = p.createMultiBody(0.0, -1, sphere_shape, basePosition=_AWAY, physicsClientId=cid)
            line = p.createMultiBody(0.0, -1, line_shape, basePosition=_AWAY, physicsClientId=cid)
            self._marker_ids.append((sphere, line))
        self._normal_length = length

    def _set_markers(self, positions: np.ndarray | None, normals: np.ndarray | None) -> None:
        p, cid = self._p, self._markers
        for i, (sphere, line) in enumerate(self._marker_ids):
            if positions is None or normals is None:
                p.resetBasePositionAndOrientation(sphere, _AWAY, [0, 0, 0, 1], physicsClientId=cid)
                p.resetBasePositionAndOrientation(line, _AWAY, [0, 0, 0, 1], physicsClientId=cid)
                continue
            p.resetBasePositionAndOrientation(sphere, positions[i].tolist(), [0, 0, 0, 1], physicsClientId=cid)
            p.resetBasePositionAndOrientation(line, positions[i].tolist(), quaternion_z_to(normals[i]),
                                              physicsClientId=cid)

    # ------------------------------------------------------------- camera
    def _scene_points(self, picture: GraspPicture) -> tuple[np.ndarray, np.ndarray]:
        """What the camera must keep in the picture: points and the radius about each.

        The object's convex hull vertices, and from gmctl's kinematic model the palm box's
        corners, the finger capsules' axis ends and the finger bases' axis ends (with their
        radii), and the markers.

        Returns
        -------
        points : ndarray (k, 3)
            World (object frame) points.
        radii : ndarray (k,)
            Radius (m) of the sphere about each point that must fit too.
        """
        hull = self._hull_points(picture.obj)
        points, radii = [hull], [np.zeros(len(hull))]
        if picture.joints is not None and picture.pose is not None:
            lo, hi = PALM_BOX
            palm = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            links = link_segments(picture.joints).reshape(-1, 3)
            bases = base_axes(picture.joints).reshape(-1, 3)
            local = np.concatenate([palm, links, bases])
            points.append(local @ picture.pose[:3, :3].T + picture.pose[:3, 3])
            radii += [np.zeros(len(palm)), np.full(len(links), LINK_RADIUS), np.full(len(bases), BASE_RADIUS)]
        if picture.positions is not None and picture.normals is not None:
            ends = picture.positions + picture.normals * self._normal_length
            points += [picture.positions, ends]
            radii += [np.full(3, self.settings.marker_radius), np.full(3, self.settings.normal_radius)]
        return np.concatenate(points), np.concatenate(radii)

    def _hull_points(self, obj: GraspObject) -> np.ndarray:
        """Vertices of the object's convex hull (k, 3): what a camera must keep in the picture."""
        key = getattr(obj, "mesh_hash", None) or id(obj)
        if key not in self._hulls:
            try:
                self._hulls[key] = np.asarray(obj.mesh.convex_hull.vertices, dtype=float)
            except Exception:  # noqa: BLE001 - qhull fails on flat meshes: the vertices do
                self._hulls[key] = np.asarray(obj.mesh.vertices, dtype=float)
        return self._hulls[key]

    def camera(self, picture: GraspPicture, view: int, points: np.ndarray | None = None
               ) -> tuple[tuple[float, ...], tuple[float, ...], float, float]:
        """View and projection matrices for view ``view`` of a picture, framing what it shows.

        Returns
        -------
        view_matrix, projection_matrix : tuple of 16 floats
        near, far : float
            Clipping distances (m).
        """
        s = self.settings
        points, radii = self._scene_points(picture) if points is None else (points, np.zeros(len(points)))
        direction = np.asarray(VIEW_DIRECTIONS[view], dtype=float)
        # "up" is the object's z in free space, the table's normal when the object rests on one
        up = np.array([0.0, 0.0, 1.0]) if picture.support is None else np.asarray(picture.support.normal, float)
        if picture.pose is not None:
            direction = picture.pose[:3, :3] @ direction
        else:
            # the object alone: the first view of a grasp with the palm at the identity
            flat = np.array([direction[0], direction[1], 0.0])
            if picture.support is not None:
                flat = picture.support.table_in_object()[:3, :3] @ flat
            direction = flat + 0.45 * up
        direction /= np.linalg.norm(direction)
        if picture.support is not None and direction @ up < MIN_ELEVATION:
            # never from under the table: raise the camera above it
            direction = direction + (MIN_ELEVATION - direction @ up) * up
            direction /= np.linalg.norm(direction)
        if abs(np.dot(up, direction)) > 0.95:   # looking straight down: another axis is up
            up = np.array([0.0, 1.0, 0.0]) if abs(up[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        right = np.cross(-direction, up)
        right /= np.linalg.norm(right)
        true_up = np.cross(right, -direction)
        tan_v = math.tan(math.radians(s.fov_deg) / 2) * (1.0 - 2 * s.margin)
        tan_h = tan_v * s.width / s.height
        centre = (points.min(0) + points.max(0)) / 2
        for _ in range(3):
            offsets = points - centre
            u, v, w = offsets @ right, offsets @ true_up, offsets @ direction   # w: towards the camera
            distance = float(np.max(np.maximum((np.abs(u) + radii) / tan_h, (np.abs(v) + radii) / tan_v)
                                    + w + radii))
            distance = max(distance, 1e-3 + float(np.max(w + radii)))
            # centre the perspective image of the points: shift the target by the mean of the
            # extreme image coordinates (as seen from this distance), then refit the distance
            depth = distance - w
            x_lo, x_hi = np.min((u - radii) / depth), np.max((u + radii) / depth)
            y_lo, y_hi = np.min((v - radii) / depth), np.max((v + radii) / depth)
            centre = centre + right * (x_lo + x_hi) / 2 * distance + true_up * (y_lo + y_hi) / 2 * distance
        offsets = points - centre
        u, v, w = offsets @ right, offsets @ true_up, offsets @ direction
        distance = float(np.max(np.maximum((np.abs(u) + radii) / tan_h, (np.abs(v) + radii) / tan_v) + w + radii))
        distance = max(distance, 1e-3 + float(np.max(w + radii)))
        eye = centre + direction * distance
        span = float(np.linalg.norm(points.max(0) - points.min(0))) + 2 * float(np.max(radii))
        near = max(1e-3, distance - span)
        far = distance + span
        view_matrix = self._p.computeViewMatrix(eye.tolist(), centre.tolist(), true_up.tolist())
        projection = self._p.computeProjectionMatrixFOV(s.fov_deg, s.width / s.height, near, far)
        self._light = (direction + 0.8 * true_up + 0.4 * right).tolist()
        return view_matrix, projection, near, far

    # ------------------------------------------------------------ drawing
    def _image(self, client: Any, view_matrix: Any, projection: Any, lit: bool) -> Any:
        p, s = self._p, self.settings
        options = dict(renderer=p.ER_TINY_RENDERER, flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
                       shadow=int(s.shadow and lit), physicsClientId=client)
        if lit:
            # light from above the camera's shoulder, a generous ambient part so no face is black
            options.update(lightDirection=self._light, lightAmbientCoeff=0.55, lightDiffuseCoeff=0.55,
                           lightSpecularCoeff=0.08)
        else:
            # markers nearly flat: their colour must stay recognisable on every side
            options.update(lightAmbientCoeff=0.85, lightDiffuseCoeff=0.25, lightSpecularCoeff=0.0)
        width, height, rgb, depth, seg = p.getCameraImage(s.width, s.height, view_matrix, projection, **options)
        rgb = np.reshape(np.asarray(rgb, dtype=np.uint8), (height, width, 4))[:, :, :3]
        depth = np.reshape(np.asarray(depth, dtype=float), (height, width))
        seg = np.reshape(np.asarray(seg, dtype=np.int64), (height, width))
        return rgb.copy(), depth, seg

    def render_view(self, picture: GraspPicture, view: int = 0) -> View:
        """Render one view of a picture whose scene is set (:meth:`render` sets it, then calls this)."""
        view_matrix, projection, near, far = self.camera(picture, view)
        rgb, depth, seg = self._image(self._scene, view_matrix, projection, lit=True)
        body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
        labels = np.zeros(seg.shape, dtype=np.uint8)
        labels[body == self.hand_id] = LABEL_HAND
        table = self._table_id if self._table_id is not None else -2
        labels[(body >= 0) & (body != self.hand_id) & (body != table)] = LABEL_OBJECT
        labels[body == table] = LABEL_TABLE
        background = seg < 0
        rgb[background] = np.asarray(BACKGROUND_COLOUR) * 255
        if picture.positions is not None:
            marker_rgb, marker_depth, marker_seg = self._image(self._markers, view_matrix, projection, lit=False)
            scene_distance = np.where(background, np.inf, _linear_depth(depth, near, far))
            marker_distance = _linear_depth(marker_depth, near, far)
            in_front = marker_distance <= scene_distance + self.settings.xray_depth
            marker_body = np.where(marker_seg >= 0, marker_seg & ((1 << 24) - 1), -1)
            a = self.settings.faded
            for i, (sphere, line) in enumerate(self._marker_ids):
                for body, label in ((sphere, LABEL_MARKER[i]), (line, LABEL_NORMAL[i])):
                    mask = marker_body == body
                    full = mask & in_front
                    faded = mask & ~in_front
                    rgb[full] = marker_rgb[full]
                    rgb[faded] = (a * marker_rgb[faded] + (1 - a) * rgb[faded]).astype(np.uint8)
                    labels[full] = label
        return View(rgb=rgb, labels=labels, view_matrix=view_matrix, projection_matrix=projection)

    def _set_table(self, support: Support | None) -> None:
        """Place the table slab under the object (its top face on the support plane), or away."""
        p, cid = self._p, self._scene
        if support is None:
            if self._table_id is not None:
                p.resetBasePositionAndOrientation(self._table_id, _AWAY, [0, 0, 0, 1], physicsClientId=cid)
            return
        if self._table_id is None:
            shape = p.createVisualShape(p.GEOM_BOX, halfExtents=[TABLE_HALF_SIDE, TABLE_HALF_SIDE,
                                                                 TABLE_THICKNESS / 2],
                                        rgbaColor=[*TABLE_COLOUR, 1.0], physicsClientId=cid)
            self._table_id = p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=shape, basePosition=list(_AWAY),
                                               physicsClientId=cid)
        # the slab in the table frame (z up, z = 0 its surface): top face on the surface, centred
        # under the object's centre of mass; then into the object frame, where the scene is drawn
        centre = support.transform[:3, :3] @ np.asarray(self._current.center_mass, float) + support.transform[:3, 3]
        slab = np.eye(4)
        slab[:3, 3] = [centre[0], centre[1], -TABLE_THICKNESS / 2]
        placed = support.table_in_object() @ slab
        p.resetBasePositionAndOrientation(self._table_id, placed[:3, 3].tolist(),
                                          bullet_quaternion(placed[:3, :3]), physicsClientId=cid)

    def _prepare(self, picture: GraspPicture) -> None:
        self._current = picture.obj
        self._show_object(picture.obj)
        self._set_table(picture.support)
        if picture.joints is None or picture.pose is None:
            self._hide_hand()
        else:
            self._set_hand(np.asarray(picture.joints, float).reshape(N_JOINTS), np.asarray(picture.pose, float))
        length = self.settings.normal_length
        if length is None:
            length = max(0.02, 0.35 * float(np.max(picture.obj.mesh.extents)))
        self._ensure_markers(length)
        self._set_markers(picture.positions, picture.normals)

    def render(self, picture: GraspPicture) -> Rendering:
        """Render a picture: its views side by side under the caption band.

        Parameters
        ----------
        picture : GraspPicture

        Returns
        -------
        Rendering
            ``image`` (band + H, views * W, 3) uint8, the views and the band height.
        """
        self._prepare(picture)
        views = [self.render_view(picture, v) for v in range(self.settings.views)]
        band = self.settings.band
        image = np.full((band + self.settings.height, self.settings.width * len(views), 3), 255, np.uint8)
        for v, view in enumerate(views):
            image[band:, v * self.settings.width:(v + 1) * self.settings.width] = view.rgb
        # a hairline between views
        for v in range(1, len(views)):
            image[band:, v * self.settings.width] = 215
        if band:
            image = draw_caption(image, band, picture.caption, picture.status, picture.ok,
                                 legend=picture.positions is not None)
        return Rendering(image=image, views=views, band=band)


# ------------------------------------------------------------------ caption
def _font(size: int) -> Any:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:   # Pillow < 10.1 has one bitmap size only
        return ImageFont.load_default()


def _rgb255(colour: Any) -> tuple:
    return tuple(int(round(c * 255)) for c in colour)


def draw_caption(image: np.ndarray, band: int, text: str, status: str = "", ok: bool | None = None,
                 legend: bool = True) -> np.ndarray:
    """Write a caption into the top ``band`` rows of an image.

    Parameters
    ----------
    image : ndarray (H, W, 3) uint8
    band : int
        Height of the caption band (pixels).
    text : str
        Left part (index, object, Q, epsilon).
    status : str
        Verdict after the text, green when ``ok``, red when not ``ok``, grey when None.
    ok : bool or None
    legend : bool
        Show the marker colours (finger1, thumb, finger2) at the right.

    Returns
    -------
    ndarray (H, W, 3) uint8
    """
    canvas = Image.fromarray(image)
    draw = ImageDraw.Draw(canvas)
    draw.rectangle([0, 0, canvas.width, band - 1], fill=(245, 245, 245))
    draw.line([0, band - 1, canvas.width, band - 1], fill=(200, 200, 200))
    size = max(10, int(band * 0.62))
    font = _font(size)
    y = (band - size) // 2
    x: float = max(4, band // 3)
    draw.text((x, y), text, fill=(20, 20, 20), font=font)
    x += draw.textlength(text + "   ", font=font)
    if status:
        colour = (20, 130, 40) if ok else (190, 30, 30) if ok is False else (110, 110, 110)
        draw.text((x, y), status, fill=colour, font=font)
        x += draw.textlength(status + "   ", font=font)
    if legend:
        small = _font(max(9, int(size * 0.85)))
        items = list(zip(FINGERTIP_NAMES, MARKER_COLOURS, strict=True))
        widths = [draw.textlength(name, font=small) + size + 6 for name, _ in items]
        right = canvas.width - 6 - sum(widths)
        if right > x:   # only when it fits beside the text
            for (name, marker), width in zip(items, widths, strict=True):
                radius = size // 3
                cy = band // 2
                draw.ellipse([right, cy - radius, right + 2 * radius, cy + radius], fill=_rgb255(marker))
                draw.text((right + 2 * radius + 4, y + 1), name, fill=(60, 60, 60), font=small)
                right += width
    return np.asarray(canvas)


# --------------------------------------------------------------------- grid
def grid_columns(count: int, views: int, width: int, height: int) -> int:
    """Columns of a contact sheet of ``count`` pictures that make it about as wide as tall."""
    if count <= 1:
        return 1
    cell_aspect = views * width / max(height, 1)
    return int(max(1, min(count, round(math.sqrt(count / cell_aspect)))))


def render_grid(pictures: Sequence[GraspPicture], settings: RenderSettings = RenderSettings(views=1),
                columns: int | None = None, renderer: GraspRenderer | None = None) -> np.ndarray:
    """Render many grasps into one contact sheet (row-major, each cell a captioned picture).

    For figures such as the paper's Fig. 1: pictures may be on different objects.

    Parameters
    ----------
    pictures : sequence of GraspPicture
        E.g. ``[picture_from_record(r, load_object(r["object"]["name"])) for r in records]``.
    settings : RenderSettings
        Size and views of every cell.
    columns : int, optional
        Cells per row; default: :func:`grid_columns` (a roughly square sheet).
    renderer : GraspRenderer, optional
        Reused when given (its settings are used), else one is made and closed.

    Returns
    -------
    ndarray (rows * cell_height, columns * cell_width, 3) uint8
        Empty cells (the last row) are white.

    Raises
    ------
    InputError
        No pictures, or columns < 1.
    """
    pictures = list(pictures)
    if not pictures:
        raise InputError("no grasps to render: give at least one grasp record")
    own = renderer is None
    renderer = GraspRenderer(settings) if renderer is None else renderer
    settings = renderer.settings
    try:
        if columns is None:
            columns = grid_columns(len(pictures), settings.views, settings.width, settings.height + settings.band)
        if int(columns) < 1:
            raise InputError(f"columns must be >= 1, got {columns}")
        columns = min(int(columns), len(pictures))
        rows = -(-len(pictures) // columns)
        cell_h, cell_w = settings.band + settings.height, settings.views * settings.width
        gap = 4
        sheet = np.full((rows * cell_h + (rows - 1) * gap, columns * cell_w + (columns - 1) * gap, 3), 255,
                        np.uint8)
        for k, picture in enumerate(pictures):
            r, c = divmod(k, columns)
            top, left = r * (cell_h + gap), c * (cell_w + gap)
            sheet[top:top + cell_h, left:left + cell_w] = renderer.render(picture).image
        # gaps in light grey, so the cells read as cells
        for r in range(1, rows):
            sheet[r * (cell_h + gap) - gap:r * (cell_h + gap)] = 225
        for c in range(1, columns):
            sheet[:, c * (cell_w + gap) - gap:c * (cell_w + gap)] = 225
        return sheet
    finally:
        if own:
            renderer.close()


# ------------------------------------------------------------------ writing
def write_png(image: np.ndarray, path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Write an RGB image as a PNG, atomically (a temporary file in the same folder, renamed).

    Parameters
    ----------
    image : ndarray (H, W, 3) uint8
    path : str or Path
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        The file exists (and not ``overwrite``), or it cannot be written.
    """
    buffer = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buffer, format="PNG", optimize=True)
    return write_atomic(path, buffer.getvalue(), overwrite=overwrite)
