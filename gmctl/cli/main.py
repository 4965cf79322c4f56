"""The ``gmctl`` command: a click group whose subcommands load lazily.

Each subcommand lives in ``gmctl/cli/<name>.py`` and defines ``command``.
Every ``GmctlError`` becomes one line on stderr and its exit code; click's
usage errors become one line and exit 2; anything else is a bug (exit 70).
"""

from __future__ import annotations

import importlib
import logging
import sys
import warnings
from typing import Any

import click

from gmctl import __version__
from gmctl.cli.interrupt import interrupted, sticky_interrupts
from gmctl.errors import EXIT_INPUT, EXIT_INTERNAL, EXIT_USAGE, GmctlError

#: name -> one-line summary (shown by ``gmctl --help`` without importing the module)
SUBCOMMANDS = {
    "hand": "The Schunk SDH model: joints, forward kinematics, C_free samples.",
    "objects": "The built-in objects and user meshes.",
    "quality": "Ferrari-Canny Q1 and grasp code of a contact record.",
    "plan": "Plan fingertip grasps on an object (NDJSON on stdout).",
    "ik": "Multi-fingered inverse kinematics for given contacts.",
    "execute": "Try planned grasps and record the successes as experiences.",
    "dream": "Evolve the grasping manifold from pending experiences (cron).",
    "evolve": "The paper's protocol in one resumable command (plan, execute, dream; repeat).",
    "train": "Train R*, the heuristic that also predicts quality.",
    "report": "The generations and the evidence of P.1-P.4.",
    "store": "Verify the store and list its generations.",
    "experience": "Import experiences made elsewhere.",
    "render": "PNG pictures of grasps (object, hand, contacts), headless.",
    "export": "Grasps for a robot: ROS joint states, moveit_msgs/Grasp, CSV.",
}


class LazyGroup(click.Group):
    """A group that imports a subcommand's module only when it is used."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(SUBCOMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in SUBCOMMANDS:
            return None
        module = importlib.import_module(f"gmctl.cli.{name}")
        _add_quiet(module.command)
        return module.command

    def format_commands(self, ctx: click.Context, formatter: Any) -> None:
        rows = [(name, SUBCOMMANDS[name]) for name in SUBCOMMANDS]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


def _add_quiet(command: click.Command) -> None:
    """Give a command (and its subcommands) the shared ``-q/--quiet`` option, once."""
    from gmctl.cli.common import quiet_option

    if not any(p.name == "quiet" for p in command.params):
        command.params.append(quiet_option())
    for sub in getattr(command, "commands", {}).values():
        _add_quiet(sub)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gmctl")
@click.option("-q", "--quiet", is_flag=True, expose_value=False, is_eager=True,
              callback=lambda ctx, param, value: _quiet(value),
              help="No notes or progress on stderr (errors still shown).")
def cli() -> None:
    """Fingertip grasp planning for the Schunk SDH on an evolving grasping manifold.

    \b
    Example:
      gmctl plan --object box -n 40 | gmctl execute && gmctl dream

    \b
    Environment:
      GMCTL_STORE  the store folder (--store; default ./store)
      GMCTL_CACHE  a cache folder the stores share (object hierarchies, Q1 tables)
      GMCTL_DEBUG  1: the traceback of an internal error (exit 70)
    """


def _quiet(value: bool) -> bool:
    from gmctl.cli.common import QUIET

    QUIET["on"] = QUIET["on"] or bool(value)
    return value


def _input_problem(exc: BaseException) -> str:
    """One line on an OS-level, overflow, recursion or memory failure caused by the input."""
    if isinstance(exc, MemoryError):
        return "not enough memory for what was asked (a count or size too large)"
    if isinstance(exc, RecursionError):
        return "the input is nested too deeply"
    if isinstance(exc, OverflowError):
        return f"a number is too large ({' '.join(str(exc).split()) or 'overflow'})"
    name = getattr(exc, "filename", None)
    what = getattr(exc, "strerror", None) or type(exc).__name__
    shown = f"{str(name)[:80]}..." if name is not None and len(str(name)) > 80 else name
    return f"{what}: {shown}" if shown is not None else what


def _command_words(argv: list[str] | None) -> list:
    """The subcommand words of the command line (no options, no long values)."""
    words = list(sys.argv[1:] if argv is None else argv)
    return [w for w in words[:3] if not w.startswith("-") and len(w) < 40][:2]


class _NoteHandler(logging.Handler):
    """The library's warnings as notes on stderr (``gmctl: warning: ...``), silent with ``-q``."""

    def emit(self, record: logging.LogRecord) -> None:
        from gmctl.cli.common import info

        info(f"gmctl: warning: {record.getMessage()}")  # above a progress display, if one runs


def _log_warnings_to_stderr() -> None:
    """The application (not the library) configures logging: gmctl's warnings go to stderr."""
    logger = logging.getLogger("gmctl")
    if not any(isinstance(h, _NoteHandler) for h in logger.handlers):
        logger.addHandler(_NoteHandler(logging.WARNING))


#: click >= 8.2 raises this for a group typed alone (8.1 printed the help itself and exited 0).
_NO_ARGS_IS_HELP: Any = getattr(click.exceptions, "NoArgsIsHelpError", ())


def _exit_if_interrupted() -> None:
    """Exit 130 as for Ctrl-C when the error being handled followed one (a library's reaction to
    the ``KeyboardInterrupt``), instead of calling it a bug."""
    if interrupted():
        click.echo("gmctl: aborted", err=True)
        sys.exit(130)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    from gmctl.cli.common import QUIET, debug_enabled
    from gmctl.cli.streams import open_closed_streams

    open_closed_streams()  # before anything opens a file that could take descriptor 0, 1 or 2
    QUIET["on"] = False  # one run, one setting (tests run many in one process)
    _log_warnings_to_stderr()
    if not debug_enabled():
        # numpy's overflow and invalid-value warnings would print before our one-line error
        warnings.simplefilter("ignore", RuntimeWarning)
    try:
        # standalone_mode=False returns the code of ctx.exit(code) instead of exiting
        with sticky_interrupts():
            code = cli.main(args=argv, prog_name="gmctl", standalone_mode=False)
        if isinstance(code, int) and code:
            sys.exit(code)
    except GmctlError as exc:
        click.echo(f"gmctl: error: {exc}", err=True)
        sys.exit(exc.exit_code)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        click.echo("gmctl: aborted", err=True)
        sys.exit(130)
    except _NO_ARGS_IS_HELP as exc:
        # `gmctl` or `gmctl store` typed alone: its help (on stderr, exit 2, as click does), not
        # an error line that starts with the whole help text
        exc.show()
        sys.exit(EXIT_USAGE)
    except click.ClickException as exc:
        hint = ""
        ctx = getattr(exc, "ctx", None)
        if ctx is not None:
            hint = f" (see '{ctx.command_path} --help')"
        click.echo(f"gmctl: error: {exc.format_message()}{hint}", err=True)
        sys.exit(exc.exit_code if exc.exit_code else EXIT_USAGE)
    except BrokenPipeError:
        # the reader of stdout went away (e.g. `| head`): not an error of ours
        sys.stderr.close()
        sys.exit(0)
    except KeyboardInterrupt:
        click.echo("gmctl: interrupted", err=True)
        sys.exit(130)
    except (OSError, OverflowError, RecursionError, MemoryError) as exc:
        # what the user gave could not be handled (a path too long, a number beyond 64 bits, a
        # request too large for memory): their input, not a bug of ours
        _exit_if_interrupted()
        if debug_enabled():
            raise
        click.echo(f"gmctl: error: {_input_problem(exc)}; check the arguments and input files of "
                   f"'gmctl {' '.join(_command_words(argv))}'", err=True)
        sys.exit(EXIT_INPUT)
    except Exception as exc:  # noqa: BLE001 - last line of defence: one line, no traceback
        _exit_if_interrupted()
        if debug_enabled():
            raise
        click.echo(f"gmctl: internal error: {type(exc).__name__}: {exc} "
                   "(a bug; rerun with GMCTL_DEBUG=1 for the traceback)", err=True)
        sys.exit(EXIT_INTERNAL)
    return 0


if __name__ == "__main__":
    main()
