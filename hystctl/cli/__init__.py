"""Command-line interface: ``hystctl fit | synth | simulate | diagnose | report``.

:func:`main` is the console-script entry point.  Any
:class:`~hystctl.errors.HystctlError` becomes one line on stderr and exit code 2;
``--debug`` (anywhere on the command line) shows the traceback instead.
``--threads N`` (anywhere; default ``HYSTCTL_THREADS`` or 1) pins every BLAS and
OpenMP pool for the whole command (:mod:`hystctl.runtime`).
"""

from __future__ import annotations

import sys
import traceback

import typer
from typer.exceptions import Abort, Exit, TyperException

from hystctl.cli import commands
from hystctl.cli.app import app
from hystctl.errors import HystctlError, one_line
from hystctl.runtime import pinned_threads, requested_threads

__all__ = ["app", "main"]


def _threads_option(args: list[str]) -> tuple[list[str], str | None]:
    """``args`` without ``--threads N`` / ``--threads=N``, and the value given (or None)."""
    rest: list[str] = []
    value: str | None = None
    it = iter(args)
    for a in it:
        if a == "--threads":
            value = next(it, "")
        elif a.startswith("--threads="):
            value = a.split("=", 1)[1]
        else:
            rest.append(a)
    return rest, value


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return (and, as a console script, exit with) the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    try:
        args, threads = _threads_option(args)
        commands.load(args)
        command = typer.main.get_command(app)
        with pinned_threads(requested_threads(threads)):
            result = command.main(args=args, prog_name="hystctl", standalone_mode=False)
        code = int(result) if isinstance(result, int) else 0
    except HystctlError as exc:
        if debug:
            traceback.print_exc()
        sys.stderr.write(f"hystctl: error: {one_line(exc)}\n")
        code = 2
    except Exit as exc:
        code = exc.exit_code
    except Abort:
        sys.stderr.write("hystctl: aborted\n")
        code = 130
    except TyperException as exc:
        if debug:
            traceback.print_exc()
        if hasattr(exc, "show"):
            exc.show()
        else:
            sys.stderr.write(f"hystctl: error: {exc.format_message()}\n")
        code = 2
    except Exception as exc:  # an internal error, not bad input
        if debug:
            traceback.print_exc()
        else:
            sys.stderr.write(
                f"hystctl: internal error: {type(exc).__name__}: {one_line(exc)} "
                "(rerun with --debug)\n"
            )
        code = 1
    if argv is None:
        sys.exit(code)
    return code
