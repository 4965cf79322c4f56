"""The ``gmctl`` command: a click group whose subcommands load lazily.

Each subcommand lives in ``gmctl/cli/<name>.py`` and defines ``command``.
Every ``GmctlError`` becomes one line on stderr and its exit code; click's
usage errors become one line and exit 2; anything else is a bug (exit 70).
"""

from __future__ import annotations

import importlib
import sys

import click

from gmctl import __version__
from gmctl.errors import EXIT_INTERNAL, EXIT_USAGE, GmctlError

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
}


class LazyGroup(click.Group):
    """A group that imports a subcommand's module only when it is used."""

    def list_commands(self, ctx):
        return list(SUBCOMMANDS)

    def get_command(self, ctx, name):
        if name not in SUBCOMMANDS:
            return None
        module = importlib.import_module(f"gmctl.cli.{name}")
        return module.command

    def format_commands(self, ctx, formatter):
        rows = [(name, SUBCOMMANDS[name]) for name in SUBCOMMANDS]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gmctl")
def cli():
    """Fingertip grasp planning for the Schunk SDH on an evolving grasping manifold.

    \b
    Example:
      gmctl plan --object box -n 40 | gmctl execute && gmctl dream
    """


def main(argv=None) -> int:
    """Entry point of the console script; returns the exit code."""
    try:
        # standalone_mode=False returns the code of ctx.exit(code) instead of exiting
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
    except Exception as exc:  # noqa: BLE001 - last line of defence: one line, no traceback
        from gmctl.cli.common import debug_enabled

        if debug_enabled():
            raise
        click.echo(f"gmctl: internal error: {type(exc).__name__}: {exc} "
                   "(a bug; rerun with GMCTL_DEBUG=1 for the traceback)", err=True)
        sys.exit(EXIT_INTERNAL)
    return 0


if __name__ == "__main__":
    main()
