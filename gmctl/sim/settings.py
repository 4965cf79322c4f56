"""Settings of execution and of the physics check, and their defaults, in a module that imports no
simulator (so that ``gmctl execute --help`` shows them without loading pybullet).

:class:`PhysicsSettings` replaces the long keyword list :func:`gmctl.sim.physics.physics_check`
passed down to its world and its loop; :class:`ExecutionSettings` (which holds a
``PhysicsSettings``) the eleven keywords :func:`gmctl.sim.execute.execute_grasp` took.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from gmctl.defaults import GRASP_EDGES as DEFAULT_EDGES
from gmctl.defaults import GRASP_MU as DEFAULT_MU
from gmctl.errors import InputError
from gmctl.tolerances import NORMAL_MIN_NORM

if TYPE_CHECKING:   # sim.lift loads the simulator's helpers; the settings stay light
    from gmctl.sim.lift import LiftSettings

# ------------------------------------------------------------------ execution
#: Joint angle (rad) by which every finger's proximal and distal joints open before closing.
DEFAULT_OPEN_BY = 0.15
#: Largest joint step (rad) while opening and closing a finger.
DEFAULT_STEP = 0.02
#: Smallest Q1 accepted as a stable grasp. Q1 of a good three-finger grasp of the built-in
#: objects is 0.05-0.3 (mu = 1, torques over the torque scale); 0.01 rejects grasps that are in
#: force closure only by a hair (e.g. two fingertips nearly opposite and the third on an edge).
DEFAULT_MIN_QUALITY = 0.01

# ------------------------------------------------------------------ physics
#: Object density (kg/m^3) and the smallest mass (kg) of a simulated object (BURG's 50 g).
DEFAULT_DENSITY = 500.0
DEFAULT_MIN_MASS = 0.05
#: The load is ``load_factor`` x mass x g.
DEFAULT_LOAD_FACTOR = 1.0
#: Joint angle (rad) by which the proximal and distal targets lie beyond the reached angles.
DEFAULT_SQUEEZE = 0.05
#: Largest motor torque (N m) of every joint (the SDH's finger joints give about 2 N m).
DEFAULT_FINGER_TORQUE = 2.0
#: Seconds of squeezing before the load, and of load in each direction.
DEFAULT_SETTLE_S = 0.25
DEFAULT_DURATION_S = 0.5
#: A grasp moves the object less than this (m) and turns it less than this (rad) under load.
DEFAULT_MAX_DISPLACEMENT = 0.02
DEFAULT_MAX_ROTATION = 0.5
#: The load directions, in order, and their names.
DIRECTIONS = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]])
DIRECTION_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


def load_directions(directions: Any) -> tuple[np.ndarray, tuple[str, ...]]:
    """Load directions (k, 3) unit and their names, from an int k <= 6 or an array (k, 3)."""
    if isinstance(directions, (int, np.integer)) and not isinstance(directions, bool):
        if not 1 <= directions <= len(DIRECTIONS):
            raise InputError(f"directions must be 1 to 6 (the first of +x -x +y -y +z -z), got {directions}")
        return DIRECTIONS[:directions].copy(), DIRECTION_NAMES[:directions]
    try:
        array = np.asarray(directions, dtype=float)
    except (TypeError, ValueError):
        raise InputError("directions must be a count 1-6 or an array of 3-vectors") from None
    if array.ndim != 2 or array.shape[1] != 3 or len(array) == 0 or not np.all(np.isfinite(array)):
        raise InputError(f"directions must be a count 1-6 or a (k, 3) array, got shape {array.shape}")
    length = np.linalg.norm(array, axis=1)
    if np.any(length < NORMAL_MIN_NORM):
        raise InputError("directions must not contain a zero vector")
    array = array / length[:, None]
    return array, tuple(np.array2string(row, precision=3, separator=",") for row in array)


def positive(name: str, value: float, allow_zero: bool = False) -> float:
    """``value`` as a float, refused (``InputError`` naming ``name``) unless finite and > 0 (>= 0)."""
    value = float(value)
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise InputError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} number, got {value}")
    return value


_Settings = TypeVar("_Settings")


def _with_changes(settings: _Settings, what: str, changes: dict[str, Any]) -> _Settings:
    """``dataclasses.replace(settings, **changes)``, refusing names the settings do not have."""
    if not changes:   # the common call, once per executed grasp
        return settings
    known = {f.name for f in dataclasses.fields(settings)}  # type: ignore[arg-type]
    unknown = sorted(set(changes) - known)
    if unknown:
        raise InputError(f"unknown {what} option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    return dataclasses.replace(settings, **changes)  # type: ignore[type-var]


@dataclass(frozen=True)
class PhysicsSettings:
    """The dynamic check of :func:`gmctl.sim.physics.physics_check`.

    Attributes
    ----------
    directions : int or array_like (k, 3)
        The first k of +x, -x, +y, -y, +z, -z (6: all), or k direction vectors.
    duration_s : float
        Seconds of load in each direction (> 0).
    settle_s : float
        Seconds of squeezing before the load (>= 0).
    load_factor : float
        The pull as a multiple of the object's weight (>= 0).
    squeeze : float
        Joint angle (rad) the proximal and distal targets lie beyond the reached joints (>= 0).
    finger_torque : float
        Largest motor torque of every joint (N m, > 0).
    density, min_mass : float
        Object density (kg/m^3, > 0) and smallest mass (kg, >= 0).
    mu : float
        Friction coefficient of every hand-object contact (>= 0).
    max_displacement, max_rotation : float
        Thresholds (m, rad, > 0) of a stable grasp.
    """

    directions: Any = 6
    duration_s: float = DEFAULT_DURATION_S
    settle_s: float = DEFAULT_SETTLE_S
    load_factor: float = DEFAULT_LOAD_FACTOR
    squeeze: float = DEFAULT_SQUEEZE
    finger_torque: float = DEFAULT_FINGER_TORQUE
    density: float = DEFAULT_DENSITY
    min_mass: float = DEFAULT_MIN_MASS
    mu: float = DEFAULT_MU
    max_displacement: float = DEFAULT_MAX_DISPLACEMENT
    max_rotation: float = DEFAULT_MAX_ROTATION

    def with_(self, **changes: Any) -> PhysicsSettings:
        """A copy with some fields changed; an unknown name is an ``InputError`` listing the known ones."""
        return _with_changes(self, "physics", changes)

    def validated(self) -> PhysicsSettings:
        """The settings with numbers as floats; ``InputError`` naming the first bad one."""
        load_directions(self.directions)
        return dataclasses.replace(
            self,
            duration_s=positive("duration_s", self.duration_s),
            settle_s=positive("settle_s", self.settle_s, allow_zero=True),
            load_factor=positive("load_factor", self.load_factor, allow_zero=True),
            squeeze=positive("squeeze", self.squeeze, allow_zero=True),
            finger_torque=positive("finger_torque", self.finger_torque),
            density=positive("density", self.density),
            min_mass=positive("min_mass", self.min_mass, allow_zero=True),
            mu=positive("mu", self.mu, allow_zero=True),
            max_displacement=positive("max_displacement", self.max_displacement),
            max_rotation=positive("max_rotation", self.max_rotation))


@dataclass(frozen=True)
class ExecutionSettings:
    """How :func:`gmctl.sim.execute.execute_grasp` opens, closes and judges a grasp.

    Attributes
    ----------
    open_by : float
        Opening (rad) of each finger's proximal and distal joints before closing, >= 0.
    step : float
        Largest joint step (rad) while opening and closing, > 0.
    min_quality : float
        Smallest Q1 of a success, >= 0.
    mu, edges : float, int
        Friction coefficient and friction-cone edges of Q1 (gmctl's defaults).
    physics : bool
        Also run the dynamic check (free space) or the lift test (on a table) when every
        analytic check passed; a drop fails the grasp with ``physics_drop``. Off by default
        (0.1-0.3 s a grasp, against a few ms for the analytic check).
    physics_settings : PhysicsSettings or None
        The dynamic check's settings; None: ``PhysicsSettings(mu=mu)`` (this ``mu``).
    lift : LiftSettings or None
        The lift test's settings; None: ``LiftSettings(mu=mu)``.
    """

    open_by: float = DEFAULT_OPEN_BY
    step: float = DEFAULT_STEP
    min_quality: float = DEFAULT_MIN_QUALITY
    mu: float = DEFAULT_MU
    edges: int = DEFAULT_EDGES
    physics: bool = False
    physics_settings: PhysicsSettings | None = None
    lift: LiftSettings | None = None

    def with_(self, **changes: Any) -> ExecutionSettings:
        """A copy with some fields changed; an unknown name is an ``InputError`` listing the known ones."""
        return _with_changes(self, "execution", changes)

    def validated(self) -> ExecutionSettings:
        """The settings unchanged; ``InputError`` naming the first bad number."""
        if not (np.isfinite(self.open_by) and self.open_by >= 0):
            raise InputError(f"open_by must be a finite angle >= 0 rad, got {self.open_by}")
        if not (np.isfinite(self.step) and self.step > 0):
            raise InputError(f"step must be a positive angle in rad, got {self.step}")
        if not (np.isfinite(self.min_quality) and self.min_quality >= 0):
            raise InputError(f"min_quality must be a number >= 0, got {self.min_quality}")
        return self

    def physics_or_default(self) -> PhysicsSettings:
        """``physics_settings``, or ``PhysicsSettings(mu=mu)`` when None."""
        return self.physics_settings if self.physics_settings is not None else PhysicsSettings(mu=self.mu)


__all__ = ["DEFAULT_DENSITY", "DEFAULT_DURATION_S", "DEFAULT_FINGER_TORQUE", "DEFAULT_LOAD_FACTOR",
           "DEFAULT_MAX_DISPLACEMENT", "DEFAULT_MAX_ROTATION", "DEFAULT_MIN_MASS", "DEFAULT_MIN_QUALITY",
           "DEFAULT_OPEN_BY", "DEFAULT_SETTLE_S", "DEFAULT_SQUEEZE", "DEFAULT_STEP", "DIRECTIONS",
           "DIRECTION_NAMES", "ExecutionSettings", "PhysicsSettings", "load_directions", "positive"]
