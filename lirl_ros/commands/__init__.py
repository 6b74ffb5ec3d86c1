"""Subcommands of the `lirl` command, one module each."""
