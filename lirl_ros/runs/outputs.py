"""What every run writes the same way: numbers in status lines, JSON summaries. No ROS."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

__all__ = ["finite_or_none", "format_number", "write_json"]


def format_number(value: float | None, spec: str = ".4g") -> str:
    """A number for a status line or summary; '-' for none, NaN or infinity."""
    if value is None or not math.isfinite(value):
        return "-"
    return format(value, spec)


def finite_or_none(value: Any) -> Any:
    """The same structure with every non-finite float as None (JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [finite_or_none(v) for v in value]
    return value


def write_json(data: Any, path: Path) -> Path:
    """Strict JSON (non-finite numbers as null, paths as strings), indented."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(finite_or_none(data), indent=2, default=str) + "\n", encoding="utf-8")
    return path
