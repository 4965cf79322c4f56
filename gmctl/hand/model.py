"""The Schunk SDH: joint order, names, limits and fingertip names.

One joint order everywhere (memory files, forest outputs, JSON):
(knuckle, finger1 proximal, finger1 distal, thumb proximal, thumb distal,
finger2 proximal, finger2 distal). Units: radians. Numbers from
``shared/reference/sdh-hand.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gmctl.errors import InputError
from gmctl.tolerances import JOINT_LIMIT_TOL

JOINT_NAMES = (
    "knuckle",
    "finger1_proximal",
    "finger1_distal",
    "thumb_proximal",
    "thumb_distal",
    "finger2_proximal",
    "finger2_distal",
)
N_JOINTS = len(JOINT_NAMES)

#: Lower and upper joint limits (rad), shape (7,).
LOWER = np.array([0.0] + [-np.pi / 2] * 6)
UPPER = np.array([np.pi / 2] + [np.pi / 2] * 6)

#: Fingertip order of every (N, 3, ...) fingertip array.
FINGERTIP_NAMES = ("finger1", "thumb", "finger2")
N_FINGERTIPS = len(FINGERTIP_NAMES)

#: Slack on the joint limits when validating user input (rad): values printed with many digits
#: of pi/2 must still pass.
LIMIT_TOL = JOINT_LIMIT_TOL


def validate_joints(values: Any) -> np.ndarray:
    """Check one joint vector given by a user and return it as floats.

    Parameters
    ----------
    values : sequence or array_like of 7 numbers
        Joint angles (rad) in the order of ``JOINT_NAMES``.

    Returns
    -------
    np.ndarray, shape (7,), float
        The angles; values within ``LIMIT_TOL`` outside a limit are clipped onto it.

    Raises
    ------
    gmctl.errors.InputError
        Wrong number of values, a value that is not a finite number, or one outside its
        joint's limits; the message names the joint and its limits.
    """
    if isinstance(values, (str, bytes)):
        raise InputError(f"a joint vector must be {N_JOINTS} numbers ({', '.join(JOINT_NAMES)}), got a string")
    try:
        items = list(np.asarray(values, dtype=object).reshape(-1)) if np.ndim(values) else [values]
    except (TypeError, ValueError):
        raise InputError(f"a joint vector must be {N_JOINTS} numbers ({', '.join(JOINT_NAMES)})") from None
    if np.ndim(values) > 1 and np.shape(values) != (N_JOINTS,):
        raise InputError(f"a joint vector must have shape ({N_JOINTS},), got {np.shape(values)}")
    if len(items) != N_JOINTS:
        raise InputError(f"a joint vector needs {N_JOINTS} values ({', '.join(JOINT_NAMES)}), "
                         f"got {len(items)}")
    out = np.empty(N_JOINTS)
    for index, (name, item) in enumerate(zip(JOINT_NAMES, items, strict=True)):
        number = _as_number(item)
        if number is None or not np.isfinite(number):
            shown = repr(item) if number is None else repr(number)
            raise InputError(f"joint {name} = {shown} is not a finite number; give an angle in radians")
        lower, upper = LOWER[index], UPPER[index]
        if number < lower - LIMIT_TOL or number > upper + LIMIT_TOL:
            limit = float(lower if number < lower else upper)
            # 1.5708 looks like pi/2 at 4 decimals: say where the limit really is
            exact = f" (the limit is {limit!r})" if f"{number:.4f}" == f"{limit:.4f}" else ""
            raise InputError(f"joint {name} = {number!r} is outside its limits "
                             f"[{lower:.4f}, {upper:.4f}] rad{exact}")
        out[index] = min(max(number, lower), upper)
    return out


def _as_number(item: Any) -> float | None:
    """A float for an int/float (or numeric string), None for anything else (bools are not angles)."""
    if isinstance(item, (bool, np.bool_)):
        return None
    if isinstance(item, (int, float, np.integer, np.floating)):
        return float(item)
    if isinstance(item, str):
        try:
            return float(item.strip())
        except ValueError:
            return None
    return None
