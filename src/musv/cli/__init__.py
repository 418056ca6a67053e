"""Command line: ``musv run``, ``validate``, ``reproduce``, ``sensitivity``, and the rest.

The rest: ``sweep``, ``priority``, ``vessel-sim`` and ``live``. Thin: it parses
arguments, calls the library and prints. A user's mistake (a malformed
scenario, a missing file) is reported in one line naming the file and the
field, with exit status 2 and no traceback. SIGTERM (from ``timeout`` or a
batch scheduler) stops a command as Ctrl-C does, keeping what was done, with
exit status 143. A reader that leaves early (``musv run SCENARIO | head -1``)
ends no command with a traceback: the rest of standard output is dropped and
the status is 141 (128 + SIGPIPE, as a shell reports a command killed by it);
``run`` and ``reproduce`` print through :class:`Stdout`, so they still finish
writing their files first.

Each subcommand is one module of this package (:data:`COMMANDS`) with
``add_arguments(parser)`` and ``run(args) -> int``. Building the parser imports
every one of them, so they import only the standard library at the top; NumPy,
matplotlib, Numba, Dask and pymavlink are imported inside ``run``, when the
subcommand runs. ``musv --help`` and ``musv <command> --help`` thus answer at
once (``tests/test_cli_light.py`` keeps it so).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import warnings

from musv import __version__
from musv.exceptions import MusvError, MusvWarning

#: Subcommands: name -> (module of this package, one line of help), in the order ``--help`` lists them.
COMMANDS = {
    "run": ("musv.cli.run", "simulate one scenario file and write its run folder"),
    "validate": ("musv.cli.validate", "check a scenario file without running it"),
    "reproduce": ("musv.cli.reproduce", "reproduce the paper's Table 3 and figures"),
    "sensitivity": ("musv.cli.sensitivity", "rerun the paper's conditions with each "
                    "interpretation varied (the tables of docs/paper-reproduction.md)"),
    "sweep": ("musv.cli.sweep", "parameter grids and Monte-Carlo runs on Dask"),
    "priority": ("musv.cli.priority", "score every priority order of a scenario's behaviours"),
    "vessel-sim": ("musv.cli.vessel_sim",
                   "a Dolphin-I vessel behind a MAVLink endpoint, as ArduPilot Rover in GUIDED mode"),
    "live": ("musv.cli.live",
             "run a scenario's guidance on live boats over MAVLink (ArduPilot Rover, GUIDED mode)"),
}

#: Exit status when standard output was closed before the command was done with it: 128 + SIGPIPE.
BROKEN_PIPE = 141


def silence_stdout() -> None:
    """Point standard output at the null device (its reader has gone).

    At the file-descriptor level, so that the interpreter's last flush of what
    is still buffered goes nowhere instead of raising ``BrokenPipeError`` at exit.
    """
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (a test's capture): nothing to do
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
    finally:
        os.close(devnull)


class Stdout:
    """Lines for standard output that outlive its reader, as a ``print`` for a command's results.

    Each line is flushed at once (a reader such as ``head -1`` sees it when it
    is printed). Once the reader has gone the rest is dropped and
    :attr:`broken` is set: the command goes on with its work (a run folder is
    finished) and then exits with :data:`BROKEN_PIPE`.

    Attributes:
        quiet: print nothing (``--quiet``).
        broken: standard output was closed by its reader.
    """

    def __init__(self, quiet: bool = False) -> None:
        """Lines to standard output, or none at all when ``quiet``."""
        self.quiet = quiet
        self.broken = False

    def __call__(self, text: str = "") -> None:
        """Print one line (unless quiet, or the reader has gone)."""
        if self.quiet or self.broken:
            return
        try:
            print(text, flush=True)
        except BrokenPipeError:
            self.broken = True
            silence_stdout()

    def status(self, status: int) -> int:
        """The command's exit status ``status``, or :data:`BROKEN_PIPE` when its output was cut short.

        An interruption (130, 143) says more than a lost line and is kept.
        """
        return BROKEN_PIPE if self.broken and status not in (130, 128 + signal.SIGTERM) else status


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``musv``."""
    parser = argparse.ArgumentParser(
        prog="musv", description="Formation guidance of multiple USVs with NSB / ANSB.")
    parser.add_argument("--version", action="version", version=f"musv {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module_name, text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        command = sub.add_parser(name, help=text)
        module.add_arguments(command)
        command.set_defaults(func=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``musv`` command."""
    args = build_parser().parse_args(argv)

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
        label = "warning" if issubclass(category, MusvWarning) else category.__name__
        print(f"musv: {label}: {message}", file=sys.stderr)

    terminated: list[int] = []

    def terminate(signum: int, frame: object) -> None:
        # What Ctrl-C raises: the command stops where it is and keeps what was done.
        terminated.append(signum)
        raise KeyboardInterrupt

    # A signal handler can only be set from the main thread (a test may call main from another).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminate) if main_thread else None
    with warnings.catch_warnings():
        warnings.showwarning = show
        try:
            status = int(args.func(args))
        except MusvError as exc:
            print(f"musv: error: {exc}", file=sys.stderr)
            status = 2
        except BrokenPipeError:
            # Standard output's reader has gone (``| head``): not the user's mistake, nothing to say.
            silence_stdout()
            status = BROKEN_PIPE
        except KeyboardInterrupt:
            print(f"musv: {'terminated' if terminated else 'interrupted'}; results written so far are "
                  "kept", file=sys.stderr)
            status = 130
        finally:
            if main_thread:
                signal.signal(signal.SIGTERM, previous)
    try:
        # What is still buffered: flushed here, where a reader that has gone can be answered.
        sys.stdout.flush()
    except BrokenPipeError:
        silence_stdout()
        status = BROKEN_PIPE if status != 130 else status
    # 128 + SIGTERM for a stop by SIGTERM, as a shell reports it.
    return 128 + signal.SIGTERM if terminated and status == 130 else status
