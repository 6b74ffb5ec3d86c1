"""What a learner saves: its reward, variance and world as files the `lirl` commands read.

A directory with reward.npy (row-major, y * width + x; `lirl evd --reward`), variance.npy
(when the model has one), world.npz (a WORLD.npz: `lirl evd --world`, `lirl export --world`)
and summary.json (how the last refit went). The learner node's ~/save service writes it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import io as lio

if TYPE_CHECKING:
    from .online import OnlineLearner

__all__ = ["save_learner"]


def _finite(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else value


def save_learner(learner: OnlineLearner, path: str | Path) -> list[Path]:
    """Write the learner's current reward into a new (or empty) directory; ValueError when
    there is nothing to save or the directory holds files already."""
    directory = Path(path)
    if not str(path):
        raise ValueError("give a directory to save into")
    if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
        raise ValueError(f"{directory} exists and is not an empty directory; nothing written")
    world, reward, variance = learner.world, learner.reward, learner.variance
    if world is None or reward is None:
        raise ValueError("no reward yet: the learner has not fitted")
    history = list(learner.history)
    last = next((r for r in reversed(history) if r.ok), None)
    directory.mkdir(parents=True, exist_ok=True)
    written = [directory / "reward.npy"]
    np.save(written[0], np.asarray(reward, dtype=np.float64))
    if variance is not None:
        written.append(directory / "variance.npy")
        np.save(written[-1], np.asarray(variance, dtype=np.float64))
    written.append(directory / "world.npz")
    lio.save_world(written[-1], lio.world_arrays(world))
    proficiencies, counts = learner.demonstrations_by_proficiency()
    summary = {
        "world_id": learner.world_id,
        "frame_id": learner.frame_id,
        "algorithm": learner.algorithm,
        "options": learner.options,
        "demonstrations": int(learner.n_demonstrations),
        "demonstrations_by_proficiency": {f"{p:g}": int(n) for p, n in zip(proficiencies,
                                                                            counts)},
        "rejected": dict(learner.rejected),
        "last_refit": None if last is None else {
            "demonstrations": last.n_demonstrations, "seconds": last.seconds,
            "iterations": last.iterations, "objective": _finite(last.objective),
            "evd": _finite(last.evd), "converged": last.converged,
        },
    }
    written.append(directory / "summary.json")
    written[-1].write_text(json.dumps(summary, indent=2, default=str) + "\n", encoding="utf-8")
    return written
