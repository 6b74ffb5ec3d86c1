"""Subcommands of the `lirl` command, one module each, each with ``register(subparsers)``."""


class CommandError(Exception):
    """A user-facing failure: printed as 'lirl: error: ...' with exit status 2, no traceback."""
