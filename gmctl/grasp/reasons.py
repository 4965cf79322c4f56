"""Why a grasp failed: the one list of failure reasons of planning, execution and physics.

A reason is a ``str`` enum member, so it compares equal to its documented string
(``FailureReason.NO_CONTACT == "no_contact"``) and prints as it; records carry the plain
string (:func:`reason_text`). Planning (``gmctl.grasp/1``) uses the realisation reasons plus
``no_force_closure`` and ``table_collision``; execution (``gmctl.outcome/1``) the
:data:`EXECUTION_REASONS`, in the order they are checked; the physics check names how the
object moved with a :class:`PhysicsReason` (the ``physics`` field of an outcome).
"""

from __future__ import annotations

from enum import Enum


class StrEnum(str, Enum):
    """A ``str`` enum that prints and formats as its value (``enum.StrEnum`` of Python 3.11 on;
    gmctl supports 3.10)."""

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return str(self.value).__format__(spec)


class FailureReason(StrEnum):
    """Why a planned grasp is not valid or an executed grasp failed (the ``reason`` of a record)."""

    #: realisation: the fingertips stay farther from the contacts than the tolerance
    ERROR_ABOVE_TOLERANCE = "error_above_tolerance"
    #: realisation and execution: the hand collides with itself
    SELF_COLLISION = "self_collision"
    #: realisation: a hand link other than a fingertip touches the object
    OBJECT_COLLISION = "object_collision"
    #: planning and execution: the contacts are not in force closure (Q1 = 0)
    NO_FORCE_CLOSURE = "no_force_closure"
    #: planning and execution with a support plane: the hand touches the table
    TABLE_COLLISION = "table_collision"
    #: planning with a contact region: the search ended without the contacts the region asks for
    OUTSIDE_REGION = "outside_region"
    #: execution: the record was not a valid plan, so it was not executed
    INVALID_PLAN = "invalid_plan"
    #: execution: the hand cannot be opened at the planned pose without touching the object
    CANNOT_OPEN = "cannot_open"
    #: execution: a link other than a fingertip touches the object while closing
    LINK_COLLISION = "link_collision"
    #: execution: not all three fingertips touch the object
    NO_CONTACT = "no_contact"
    #: execution: Q1 at the reached contacts is below the minimum quality
    LOW_QUALITY = "low_quality"
    #: execution with the dynamics check: the object moved out of the grasp
    PHYSICS_DROP = "physics_drop"


class PhysicsReason(StrEnum):
    """How the object left the grasp in the dynamics check (``physics.reason`` of an outcome)."""

    UNSTABLE_START = "unstable_start"
    DROPPED = "dropped"
    SLIPPED = "slipped"


#: Failures of the realisation of a grasp (``gmctl.planner.realise``), in the order of severity.
REALISATION_REASONS = (FailureReason.ERROR_ABOVE_TOLERANCE, FailureReason.SELF_COLLISION,
                       FailureReason.OBJECT_COLLISION)
#: Failures of a planned grasp (``gmctl.grasp/1``).
PLANNING_REASONS = (*REALISATION_REASONS, FailureReason.NO_FORCE_CLOSURE, FailureReason.TABLE_COLLISION,
                    FailureReason.OUTSIDE_REGION)
#: Failures of an execution (``gmctl.outcome/1``), in the order they are checked
#: (``physics_drop`` only with the dynamics check).
EXECUTION_REASONS = (FailureReason.INVALID_PLAN, FailureReason.CANNOT_OPEN, FailureReason.TABLE_COLLISION,
                     FailureReason.LINK_COLLISION, FailureReason.NO_CONTACT, FailureReason.SELF_COLLISION,
                     FailureReason.NO_FORCE_CLOSURE, FailureReason.LOW_QUALITY, FailureReason.PHYSICS_DROP)
#: Reasons a physics check fails, in the order they are checked.
PHYSICS_REASONS = tuple(PhysicsReason)


def reason_text(reason: str | None) -> str | None:
    """The plain string of a reason for a record (None stays None)."""
    return None if reason is None else str(reason)


__all__ = ["EXECUTION_REASONS", "FailureReason", "PHYSICS_REASONS", "PLANNING_REASONS", "PhysicsReason",
           "REALISATION_REASONS", "reason_text"]
