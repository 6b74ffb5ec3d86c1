"""What a learner saves: its reward, variance and world as files the `lirl` commands read.

A directory with reward.npy (row-major, y * width + x; `lirl evd --reward`), variance.npy
(when the model has one), world.npz (a WORLD.npz: `lirl evd --world`, `lirl export --world`),
model.npz (the fitted model: `lirl fit --init` continues from it) and summary.json (how the
last refit went). The learner node's ~/save service writes it, only under its save_root: a
path from a client is a request, and one that resolves outside the root (an absolute path
elsewhere, "..", a symlink out) is refused before anything is made.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lirl_ros.core.algorithms.lirl import LIRLModel
from lirl_ros.core.algorithms.results import FitResult, LinearRewardModel
from lirl_ros.core.io import files as lio

if TYPE_CHECKING:
    from lirl_ros.core.online.learner import OnlineLearner

__all__ = ["load_fit", "save_directory", "save_fit", "save_learner"]

#: The arrays of each model kind model.npz can hold (what rebuilds it exactly).
_LIRL_FIELDS = ("inducing_states", "inducing_features", "inducing_leverage", "u", "theta")


def save_fit(result: FitResult, path: Path) -> bool:
    """Write a fit's reward and model as model.npz (for `lirl fit --init`); False when the
    model is of a kind that is not saved (per-state rewards of MMP, BIRL, ...)."""
    arrays: dict[str, np.ndarray] = {"algorithm": np.array(result.algorithm),
                                     "reward": np.asarray(result.reward, dtype=np.float64)}
    model = result.model
    if isinstance(model, LIRLModel):
        arrays["kind"] = np.array("lirl")
        arrays.update({name: np.asarray(getattr(model, name)) for name in _LIRL_FIELDS})
        arrays["position_noise"] = np.array(model.position_noise)
        if model.inducing_multiplicity is not None:
            arrays["inducing_multiplicity"] = np.asarray(model.inducing_multiplicity)
    elif isinstance(model, LinearRewardModel):
        arrays.update(kind=np.array("linear"), weights=np.asarray(model.weights),
                      bias=np.array(model.bias))
    else:
        return False
    np.savez(path, **arrays)
    return True


def load_fit(path: str | Path) -> FitResult:
    """The FitResult a model.npz holds (reward, model, algorithm): a warm start for fit(...,
    init=); FileFormatError (naming the file) when it is not one."""
    path = Path(path)
    if path.is_dir():
        path = path / "model.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, ValueError) as error:
        raise lio.FileFormatError(f"{path}: not a model file ({error})") from error
    try:
        kind, algorithm = str(arrays["kind"]), str(arrays["algorithm"])
        reward = np.asarray(arrays["reward"], dtype=np.float64)
        if kind == "lirl":
            multiplicity = arrays.get("inducing_multiplicity")  # absent: one state each
            model: Any = LIRLModel(*(np.asarray(arrays[name]) for name in _LIRL_FIELDS),
                                   position_noise=float(arrays["position_noise"]),
                                   inducing_multiplicity=None if multiplicity is None
                                   else np.asarray(multiplicity, dtype=np.float64))
        elif kind == "linear":
            model = LinearRewardModel(np.asarray(arrays["weights"], dtype=np.float64),
                                      float(arrays["bias"]))
        else:
            raise lio.FileFormatError(f"{path}: unknown model kind {kind!r}")
    except KeyError as error:
        raise lio.FileFormatError(f"{path}: missing array {error}") from error
    except (ValueError, np.linalg.LinAlgError) as error:
        raise lio.FileFormatError(f"{path}: unusable model ({error})") from error
    return FitResult(reward=reward, algorithm=algorithm, model=model)


def _finite(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else value


def save_directory(path: str | Path, root: str | Path) -> Path:
    """Where `path` lands under `root`: a relative path is taken from the root, and the result
    is resolved (symlinks, "..") before it is checked, so nothing outside the root (nor the
    root itself) is ever written; ValueError otherwise."""
    if not str(path):
        raise ValueError("give a directory to save into")
    root = Path(root).resolve()
    directory = (root / path).resolve()
    if directory == root or not directory.is_relative_to(root):
        raise ValueError(f"{str(path)[:200]!r} resolves to {str(directory)[:200]}, not inside "
                         f"save_root {root}; nothing written")
    return directory


def save_learner(learner: OnlineLearner, path: str | Path,
                 root: str | Path | None = None) -> list[Path]:
    """Write the learner's current reward into a new (or empty) directory, with `root` only
    inside it (save_directory); ValueError when there is nothing to save, the path leaves the
    root or the directory holds files already."""
    if not str(path):
        raise ValueError("give a directory to save into")
    directory = Path(path) if root is None else save_directory(path, root)
    if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
        raise ValueError(f"{directory} exists and is not an empty directory; nothing written")
    state = learner.state()  # one consistent copy: a refit may finish meanwhile
    world, reward, variance, last_fit = state.world, state.reward, state.variance, state.last_fit
    if world is None or reward is None:
        raise ValueError("no reward yet: the learner has not fitted")
    last = state.last_good
    directory.mkdir(parents=True, exist_ok=True)
    written = [directory / "reward.npy"]
    np.save(written[0], np.asarray(reward, dtype=np.float64))
    if variance is not None:
        written.append(directory / "variance.npy")
        np.save(written[-1], np.asarray(variance, dtype=np.float64))
    written.append(directory / "world.npz")
    lio.save_world(written[-1], lio.world_arrays(world))
    if last_fit is not None and save_fit(last_fit, directory / "model.npz"):
        written.append(directory / "model.npz")
    proficiencies, counts = state.proficiencies, state.counts
    summary = {
        "world_id": state.world_id,
        "frame_id": state.frame_id,
        "algorithm": learner.config.algorithm,
        "options": dict(learner.config.fit_options),
        "demonstrations": int(counts.sum()),
        "demonstrations_by_proficiency": {f"{p:g}": int(n) for p, n in zip(proficiencies,
                                                                            counts)},
        "rejected": dict(state.rejected),
        "last_refit": None if last is None else {
            "demonstrations": last.n_demonstrations, "seconds": last.seconds,
            "iterations": last.iterations, "objective": _finite(last.objective),
            "evd": _finite(last.evd), "converged": last.converged,
        },
    }
    written.append(directory / "summary.json")
    written[-1].write_text(json.dumps(summary, indent=2, default=str) + "\n", encoding="utf-8")
    return written
