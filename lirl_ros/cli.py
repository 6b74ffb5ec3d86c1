"""The `lirl` command: world, demos, fit, evd, session, replay, bag, bench, plot.

Each subcommand lives in lirl_ros/commands/<name>.py with ``register(subparsers)``; this module
only assembles them, so a command's imports (rclpy, matplotlib) load only when it runs.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from collections.abc import Sequence

from lirl_ros.commands import CommandError

__all__ = ["CommandError", "build_parser", "main"]

#: Modules under lirl_ros.commands that contribute subcommands, in help order.
COMMAND_MODULES = ["files", "apply", "bench", "bags", "session"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lirl",
        description="Inverse reinforcement learning with leveraged Gaussian processes (LIRL).",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"lirl_ros.commands.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; a reader that closes stdout early (``lirl ... | head``) ends it quietly.

    Python ignores SIGPIPE, so a write to a closed pipe raises BrokenPipeError wherever it
    happens (a command's print, argparse's help, the final flush). As the Python docs advise,
    stdout then goes to devnull (the interpreter's own flush at exit would fail again) and the
    status is the shell's for a process ended by SIGPIPE, 128 + 13.
    """
    try:
        try:
            return _run(argv)
        finally:
            sys.stdout.flush()  # here, not at exit: a closed pipe shows as BrokenPipeError now
    except BrokenPipeError:
        _stdout_to_devnull()
        return 128 + signal.SIGPIPE


def _run(argv: Sequence[str] | None) -> int:
    """Parse and dispatch; a CommandError is one line on stderr and status 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except CommandError as error:
        print(f"lirl: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lirl: interrupted", file=sys.stderr)
        return 130


def _stdout_to_devnull() -> None:
    """Point stdout's descriptor at devnull so that nothing left in its buffer fails again."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # replaced (tests capture it): nothing to do
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
    finally:
        os.close(devnull)


if __name__ == "__main__":
    sys.exit(main())
