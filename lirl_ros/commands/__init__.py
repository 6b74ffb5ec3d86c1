"""Subcommands of the `lirl` command, one module each, each with ``register(subparsers)``."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


class CommandError(Exception):
    """A user-facing failure: printed as 'lirl: error: ...' with exit status 2, no traceback."""


def fit_options(pairs: list[str], algorithm: str) -> dict[str, Any]:
    """--option KEY=VALUE pairs for an algorithm, checked against its own options."""
    from lirl_ros.core.algorithms.registry import parse_options

    try:
        return parse_options(pairs, algorithm)
    except ValueError as error:
        raise CommandError(f"--option: {error}") from error


def check_output_file(path: Path, option: str = "--out") -> None:
    """Refuse, before any work, a file output whose directory is missing or not writable
    (instead of a traceback after a long job)."""
    path = Path(path)
    if path.is_dir():
        raise CommandError(f"{option} {path}: is a directory")
    parent = path.parent
    if not parent.is_dir():
        raise CommandError(f"{option} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CommandError(f"{option} {path}: directory {parent} is not writable")


def check_output_dir(path: Path, option: str = "--out") -> None:
    """Refuse, before any work, an output directory that cannot be made or written: the path
    or its nearest existing ancestor is not a writable directory."""
    path = Path(path)
    existing = next((p for p in (path, *path.parents) if p.exists()), Path("."))
    if not existing.is_dir():
        what = "" if existing == path else f" ({existing} is a file)"
        raise CommandError(f"{option} {path}: not a directory{what}")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise CommandError(f"{option} {path}: {existing} is not writable")


def write_error(path: Path, error: OSError, option: str = "--out") -> CommandError:
    """The one-line error of a write that failed anyway (disk full, removed meanwhile)."""
    return CommandError(f"{option} {path}: cannot write ({error.strerror or error})")
