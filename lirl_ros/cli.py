"""The `lirl` command: world, demos, fit, evd, session, replay, bag, bench, plot.

Each subcommand lives in lirl_ros/commands/<name>.py with ``register(subparsers)``; this module
only assembles them, so a command's imports (rclpy, matplotlib) load only when it runs.
"""

from __future__ import annotations

import argparse
import importlib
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


if __name__ == "__main__":
    sys.exit(main())
