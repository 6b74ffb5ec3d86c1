"""Subcommands of the `lirl` command, one module each, each with ``register(subparsers)``."""

from __future__ import annotations

from typing import Any


class CommandError(Exception):
    """A user-facing failure: printed as 'lirl: error: ...' with exit status 2, no traceback."""


def fit_options(pairs: list[str], algorithm: str) -> dict[str, Any]:
    """--option KEY=VALUE pairs for an algorithm, checked against its own options."""
    from lirl_ros.core.algorithms import parse_options

    try:
        return parse_options(pairs, algorithm)
    except ValueError as error:
        raise CommandError(f"--option: {error}") from error
