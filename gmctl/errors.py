"""Errors of the gmctl core and the exit codes the CLI maps them to.

The core never imports click: it raises these, and ``gmctl.cli`` turns each
into one line on stderr and its exit code (the table is in the README).
"""

EXIT_OK = 0
#: The command ran but its verdict is negative (damage found by ``store verify``,
#: no valid grasp found within the attempts).
EXIT_FAILURE = 1
#: Wrong use of the command line (unknown option, missing argument).
EXIT_USAGE = 2
#: Bad input: unreadable or malformed file, JSON, mesh, joint vector.
EXIT_INPUT = 3
#: The store is damaged, foreign or of an unknown schema version.
EXIT_STORE = 4
#: The store is locked by another process and the wait timed out.
EXIT_LOCKED = 5
#: Not enough data for the request (e.g. too few experiences to train R*).
EXIT_INSUFFICIENT = 6
#: A bug: an unexpected exception (set GMCTL_DEBUG=1 for the traceback).
EXIT_INTERNAL = 70


class GmctlError(Exception):
    """Base of every error gmctl reports to a user.

    The message is one line naming what was wrong and what to do.
    """

    exit_code = EXIT_FAILURE


class InputError(GmctlError, ValueError):
    """Input that cannot be used: file, JSON record, mesh, joint vector."""

    exit_code = EXIT_INPUT


class EmptyInputError(GmctlError):
    """The input holds no record at all (a broken upstream stage of a pipeline, an empty file)."""

    exit_code = EXIT_FAILURE


class StoreError(GmctlError):
    """A store file that is damaged, foreign or of an unknown schema version."""

    exit_code = EXIT_STORE


class LockedError(GmctlError):
    """The store's writer lock is held by another process."""

    exit_code = EXIT_LOCKED


class InsufficientDataError(GmctlError):
    """Too little data to do what was asked."""

    exit_code = EXIT_INSUFFICIENT


class NotFittedError(GmctlError, RuntimeError):
    """A learned model was asked to predict before ``fit`` (scikit-learn style)."""

    exit_code = EXIT_INTERNAL


class PlanningError(GmctlError):
    """No valid grasp was found within the allowed attempts."""

    exit_code = EXIT_FAILURE


class UsageError(GmctlError):
    """An option that cannot work with the input it meets (e.g. a contact region that misses the object)."""

    exit_code = EXIT_USAGE
