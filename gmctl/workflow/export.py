"""``gmctl export`` as a library call: grasp records read and checked, turned into robot messages.

Which records are kept (``valid_only``), the pre-grasp and the approach and retreat a robot
gets, and the messages or CSV rows of each grasp are decided here; the CLI writes the text.
"""

from __future__ import annotations

import io
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from gmctl.errors import EmptyInputError, InputError
from gmctl.sim.export import ExportSettings, RobotGrasp, joint_state_record, moveit_record, robot_grasp, write_csv
from gmctl.sim.settings import DEFAULT_OPEN_BY

#: What :func:`export_grasps` makes of each grasp.
FORMATS = ("jointstate", "moveit", "csv")
#: The smallest approach and retreat travel (m) a robot is asked for (or the desired one, when shorter).
MIN_TRAVEL = 0.05


def export_settings(open_by: float = DEFAULT_OPEN_BY, approach_distance: float = 0.10,
                    retreat_distance: float = 0.10, frame_id: str | None = None) -> ExportSettings:
    """The export's settings from the user's choices: the smallest travel is ``MIN_TRAVEL`` or,
    when the desired one is shorter, the desired one."""
    return ExportSettings(open_by=open_by, approach_distance=approach_distance,
                          approach_min_distance=min(MIN_TRAVEL, approach_distance),
                          retreat_distance=retreat_distance,
                          retreat_min_distance=min(MIN_TRAVEL, retreat_distance), frame_id=frame_id)


@dataclass(frozen=True)
class ExportResult:
    """The exported grasps: ``records`` (moveit, jointstate) or ``csv`` (its text, header first).

    Attributes
    ----------
    read : int
        Grasp records read.
    grasps : list of RobotGrasp
        Those exported (all, or the valid ones with ``valid_only``).
    records : list of dict
        ``gmctl.moveit_grasp/1`` or ``gmctl.jointstate/1`` records (empty for csv).
    csv : str or None
        The CSV text (None unless csv).
    """

    read: int
    grasps: list[RobotGrasp]
    records: list[dict] = field(default_factory=list)
    csv: str | None = None

    @property
    def left_out(self) -> int:
        """Records left out as invalid (``valid_only``)."""
        return self.read - len(self.grasps)


def read_robot_grasps(records: Iterable[tuple[int, Any]], settings: ExportSettings,
                      where: str = "the input") -> list[RobotGrasp]:
    """Every grasp or outcome record checked first, as robot grasps (``InputError``: ``line N: ...``;
    ``EmptyInputError`` for an input without records)."""
    grasps: list[RobotGrasp] = []
    for line, record in records:
        try:
            grasps.append(robot_grasp(record, settings, index=len(grasps)))
        except InputError as exc:
            raise InputError(f"line {line}: {exc}") from None
    if not grasps:
        raise EmptyInputError(f"no grasp records in {where}; pipe the output of gmctl plan or gmctl execute")
    return grasps


def export_grasps(records: Iterable[tuple[int, Any]], fmt: str, settings: ExportSettings,
                  valid_only: bool = False, where: str = "the input") -> ExportResult:
    """Read every record (all checked first), keep the valid ones if asked, and make the messages.

    Parameters
    ----------
    records : iterable of (line, record)
        ``gmctl.grasp/1`` or ``gmctl.outcome/1`` records.
    fmt : {"jointstate", "moveit", "csv"}
    settings : ExportSettings
        Pre-grasp opening, approach and retreat, frame (:func:`export_settings`).
    valid_only : bool
        Leave out grasps whose record says ``valid`` (or ``success``) false.
    where : str
        The input's name for the message of an empty input.

    Raises
    ------
    InputError
        An unknown format, a malformed record (``line N: ...``) or no records.
    """
    if fmt not in FORMATS:
        raise InputError(f"unknown export format {fmt!r}; use one of {', '.join(FORMATS)}")
    grasps = read_robot_grasps(records, settings, where)
    read = len(grasps)
    if valid_only:
        grasps = [grasp for grasp in grasps if grasp.valid is not False]
    if fmt == "csv":
        buffer = io.StringIO()
        write_csv(grasps, buffer, settings)
        return ExportResult(read, grasps, csv=buffer.getvalue())
    make = moveit_record if fmt == "moveit" else joint_state_record
    return ExportResult(read, grasps, records=[make(grasp, settings) for grasp in grasps])


__all__ = ["FORMATS", "MIN_TRAVEL", "ExportResult", "export_grasps", "export_settings", "read_robot_grasps"]
