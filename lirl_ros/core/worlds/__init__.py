"""Worlds: the World protocol, objectworld, maps (files, messages, generated)."""
