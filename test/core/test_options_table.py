"""docs/algorithms.md's options table is the registry's, generated from each fit's declared
options (their specs and, where they are settings, their descriptions)."""

from __future__ import annotations

from pathlib import Path

from lirl_ros.core.algorithms.registry import options_table

DOC = Path(__file__).resolve().parents[2] / "docs" / "algorithms.md"
HEADER = "| algorithm | option |"


def documented_table(text: str) -> str:
    """The table in `text` whose header starts with HEADER: its lines up to the first that is
    not a table row."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(HEADER))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end]) + "\n"


def test_the_documented_options_table_is_the_generated_one() -> None:
    assert documented_table(DOC.read_text(encoding="utf-8")) == options_table(), (
        "docs/algorithms.md's options table differs from registry.options_table(); paste its "
        "output in place of the table"
    )
