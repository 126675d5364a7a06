"""Command-line interface: ``hystctl fit | synth | simulate | diagnose | report``.

:func:`main` is the console-script entry point.  Any
:class:`~hystctl.errors.HystctlError` becomes one line on stderr and exit code 2;
``--debug`` (anywhere on the command line) shows the traceback instead.
``--threads N`` (anywhere; default ``HYSTCTL_THREADS`` or 1) pins every BLAS and
OpenMP pool for the whole command (:mod:`hystctl.runtime`).  ``--help`` and
``--version`` import no numerics: each command module defers what it runs
(:func:`hystctl.cli.app.deferred`), and the threads are pinned when a command starts.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import traceback

import typer
from typer.exceptions import Abort, Exit, TyperException

from hystctl.cli import commands
from hystctl.cli.app import THREADS, app
from hystctl.errors import ConfigError, HystctlError, Stopped, one_line
from hystctl.runtime import requested_threads

__all__ = ["app", "main"]


def _threads_option(args: list[str]) -> tuple[list[str], str | None]:
    """``args`` without ``--threads N`` / ``--threads=N``, and the value given (or None)."""
    rest: list[str] = []
    value: str | None = None
    it = iter(args)
    for a in it:
        if a == "--threads":
            value = next(it, None)
            if value is None or value.startswith("-"):
                raise ConfigError("--threads needs a value: a positive number of threads, "
                                  "e.g. --threads 2")
        elif a.startswith("--threads="):
            value = a.split("=", 1)[1]
        else:
            rest.append(a)
    return rest, value


def _process_policy() -> None:
    """What every command's process does first: a file-size limit (``ulimit -f``) makes
    a write fail with ``EFBIG`` -- one line naming the file -- instead of killing the
    process with SIGXFSZ; and no file or folder it creates is group- or world-writable
    (0644 / 0755 less the umask, caches and worker processes included)."""
    if hasattr(signal, "SIGXFSZ") and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    os.umask(os.umask(0o022) | 0o022)


def _run(args: list[str], threads: str | None) -> int:
    """The command's exit code; the threads it asked for are pinned when it starts."""
    pinned = THREADS.set(requested_threads(threads))
    try:
        commands.load(args)
        command = typer.main.get_command(app)
        result = command.main(args=args, prog_name="hystctl", standalone_mode=False)
    finally:
        THREADS.reset(pinned)
    return int(result) if isinstance(result, int) else 0


def _on_hystctl_error(exc: HystctlError, debug: bool) -> int:
    """Bad input or a refused run: one line, exit code 2."""
    if debug:
        traceback.print_exc()
    sys.stderr.write(f"hystctl: error: {one_line(exc)}\n")
    return 2


def _on_stopped(exc: Stopped, debug: bool) -> int:
    """Stopped by a signal: what was kept, exit code 128 + the signal number."""
    name = signal.Signals(exc.signum).name
    sys.stderr.write(f"hystctl: stopped by {name}; the workers were ended and the runs "
                     "already finished are kept\n")
    return 128 + exc.signum


def _on_os_error(exc: OSError, debug: bool) -> int:
    """An input or output the command could not reach: one line, exit code 2."""
    if debug:
        traceback.print_exc()
    where = f"{exc.filename}: " if exc.filename else ""
    reason = exc.strerror or one_line(exc)
    sys.stderr.write(f"hystctl: error: {where}{reason}; check the path, the free space "
                     "and the permissions\n")
    return 2


def _on_exit(exc: Exit, debug: bool) -> int:
    """An explicit exit: its code."""
    return exc.exit_code


def _on_abort(exc: Abort, debug: bool) -> int:
    """Aborted (e.g. Ctrl-C at a prompt): exit code 130."""
    sys.stderr.write("hystctl: aborted\n")
    return 130


def _on_usage_error(exc: TyperException, debug: bool) -> int:
    """A usage error of the command line: click's message, exit code 2."""
    if debug:
        traceback.print_exc()
    if hasattr(exc, "show"):
        exc.show()
    else:
        sys.stderr.write(f"hystctl: error: {exc.format_message()}\n")
    return 2


def _on_internal_error(exc: Exception, debug: bool) -> int:
    """An internal error, not bad input: its type and message (or the traceback with
    ``--debug``), exit code 1."""
    if debug:
        traceback.print_exc()
    else:
        sys.stderr.write(
            f"hystctl: internal error: {type(exc).__name__}: {one_line(exc)} "
            "(rerun with --debug)\n"
        )
    return 1


#: Exception type -> its handler (message, exit code), the first that matches wins.
ERROR_HANDLERS = (
    (HystctlError, _on_hystctl_error),
    (Stopped, _on_stopped),
    (OSError, _on_os_error),
    (Exit, _on_exit),
    (Abort, _on_abort),
    (TyperException, _on_usage_error),
    (Exception, _on_internal_error),
)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return (and, as a console script, exit with) the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    args = [a for a in args if a != "--debug"]
    _process_policy()
    try:
        code = _run(*_threads_option(args))
    except (Exception, Stopped) as exc:
        code = next(handle(exc, debug) for kind, handle in ERROR_HANDLERS
                    if isinstance(exc, kind))
    if argv is None:
        sys.exit(code)
    return code
