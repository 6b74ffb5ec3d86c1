"""What a learner saves: its reward, variance and world as files the `lirl` commands read.

A directory with reward.npy (row-major, y * width + x; `lirl evd --reward`), variance.npy
(when the model has one), world.npz (a WORLD.npz: `lirl evd --world`, `lirl export --world`),
model.npz (the fitted model with the names and ranges of the features it was trained on:
`lirl fit --init` continues from it, `lirl apply` applies it to another world) and summary.json
(how the last refit went). The learner node's ~/save service writes it, only under its
save_root: a path from a client is a request, and one that resolves outside the root (an
absolute path elsewhere, "..", a symlink out) is refused before anything is made. Offline
replay's --out writes model.npz too.
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lirl_ros.core.algorithms.lirl import LIRLModel
from lirl_ros.core.algorithms.results import FitResult, LinearRewardModel
from lirl_ros.core.algorithms.transfer import feature_ranges
from lirl_ros.core.io import files as lio
from lirl_ros.core.worlds.features import duplicate_names

if TYPE_CHECKING:
    from lirl_ros.core.online.learner import OnlineLearner

__all__ = ["SavedModel", "load_fit", "load_model", "save_directory", "save_fit", "save_learner"]

#: The arrays of each model kind model.npz can hold (what rebuilds it exactly).
_LIRL_FIELDS = ("inducing_states", "inducing_features", "inducing_leverage", "u", "theta")
#: Every array a model.npz may hold; anything else in it is never decompressed.
_MODEL_ARRAYS = ("kind", "algorithm", "reward", *_LIRL_FIELDS, "position_noise",
                 "inducing_multiplicity", "weights", "bias", "feature_names", "feature_ranges",
                 "free_reward")
#: |log hyperparameter| above this overflows exp() into infinity (beta, length scales).
_MAX_LOG_HYPERPARAMETER = 700.0


@dataclass(frozen=True)
class SavedModel:
    """A model.npz: the fit, and the features it was trained on (names with their units,
    each column's [low, high] over the training cells), so that it applies to another world
    by name (core.algorithms.transfer); names are None in files saved before they were kept."""

    fit: FitResult
    feature_names: tuple[str, ...] | None = None
    feature_ranges: np.ndarray | None = None


def save_fit(result: FitResult, path: Path, world: Any = None) -> bool:
    """Write a fit's reward and model as model.npz (for `lirl fit --init` and `lirl apply`),
    with the names and ranges of `world`'s features where given; False when the model is of
    a kind that is not saved (per-state rewards of MMP, BIRL, ...)."""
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
    if result.free_reward is not None:
        arrays["free_reward"] = np.array(float(result.free_reward))
    if world is not None:
        arrays["feature_names"] = np.array(world.feature_names, dtype=str)
        arrays["feature_ranges"] = feature_ranges(world)
    np.savez(path, **arrays)
    return True


def load_fit(path: str | Path) -> FitResult:
    """The FitResult a model.npz holds (reward, model, algorithm): a warm start for fit(...,
    init=); FileFormatError (naming the file) when it is not one."""
    return load_model(path).fit


def load_model(path: str | Path) -> SavedModel:
    """A model.npz (or the directory holding one) checked array by array: shapes that agree,
    finite numbers, the dtypes each array must have, no pickled objects (never loaded), unique
    feature names; FileFormatError naming the file and the array otherwise."""
    path = Path(path)
    if path.is_dir():
        path = path / "model.npz"
    arrays = _read_model(path)
    try:
        kind, algorithm = _text(path, arrays, "kind"), _text(path, arrays, "algorithm")
        reward = _numbers(path, arrays, "reward", 1)
        if kind == "lirl":
            model: Any = _lirl_model(path, arrays)
            n_features = model.inducing_features.shape[1]
        elif kind == "linear":
            weights = _numbers(path, arrays, "weights", 1)
            model = LinearRewardModel(weights, float(_numbers(path, arrays, "bias", 0)))
            n_features = weights.shape[0]
        else:
            raise lio.FileFormatError(f"{path}: unknown model kind {kind[:100]!r}")
    except KeyError as error:
        raise lio.FileFormatError(f"{path}: missing array {error}") from error
    except (ValueError, np.linalg.LinAlgError) as error:
        if isinstance(error, lio.FileFormatError):
            raise
        raise lio.FileFormatError(f"{path}: unusable model ({error})") from error
    names, ranges = _trained_on(path, arrays, n_features)
    free = float(_numbers(path, arrays, "free_reward", 0)) if "free_reward" in arrays else None
    return SavedModel(FitResult(reward=reward, algorithm=algorithm, model=model,
                                free_reward=free), names, ranges)


def _read_model(path: Path) -> dict[str, np.ndarray]:
    """The model arrays of an .npz, headers checked before anything is decompressed."""
    if not path.is_file():
        raise lio.FileFormatError(f"{path}: no such model file")
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        why = "pickled data, never loaded" if "pickle" in str(error) else str(error)
        raise lio.FileFormatError(f"{path}: not a model file ({why})") from error
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise lio.FileFormatError(f"{path}: not a model file (a single .npy array, not .npz)")
    try:
        with data:
            headers = lio.npz_headers(path, data.zip)
            for name, (_, dtype) in headers.items():
                if name in _MODEL_ARRAYS and dtype.kind in "SU" and (
                        dtype.itemsize > lio.MAX_STRING_BYTES):
                    raise lio.FileFormatError(f"{path}: {name} holds strings of "
                                              f"{dtype.itemsize} bytes")
            return {name: data[name] for name in data.files if name in _MODEL_ARRAYS}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, MemoryError) as error:
        if isinstance(error, lio.FileFormatError):
            raise
        raise lio.FileFormatError(f"{path}: not a model file ({error})") from error


def _text(path: Path, arrays: dict[str, np.ndarray], name: str) -> str:
    value = arrays[name]
    if value.dtype.kind != "U" or value.ndim != 0:
        raise lio.FileFormatError(f"{path}: {name} must be one string, has dtype {value.dtype}, "
                                  f"shape {value.shape}")
    return str(value)


def _numbers(path: Path, arrays: dict[str, np.ndarray], name: str, ndim: int,
             shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Array `name` as finite float64 of `ndim` dimensions (and `shape`, where given)."""
    value = arrays[name]
    if value.dtype.kind not in "iuf":
        raise lio.FileFormatError(f"{path}: {name} must be numbers, has dtype {value.dtype}")
    if value.ndim != ndim or (shape is not None and value.shape != shape):
        want = shape if shape is not None else f"{ndim} dimension(s)"
        raise lio.FileFormatError(f"{path}: {name} has shape {value.shape}, expected {want}")
    value = value.astype(np.float64)
    if not np.all(np.isfinite(value)):
        raise lio.FileFormatError(f"{path}: {name} contains NaN or infinite values")
    return value


def _lirl_model(path: Path, arrays: dict[str, np.ndarray]) -> LIRLModel:
    """The leveraged GP of a model file, every array's shape checked against the others."""
    features = _numbers(path, arrays, "inducing_features", 2)
    m, n_features = features.shape
    if m == 0 or n_features == 0:
        raise lio.FileFormatError(f"{path}: inducing_features has shape {features.shape}, "
                                  "no inducing inputs or no features")
    states = _numbers(path, arrays, "inducing_states", 1, (m,))
    if np.any(states != np.round(states)) or np.any(states < 0):
        raise lio.FileFormatError(f"{path}: inducing_states must be whole numbers >= 0")
    leverage = _numbers(path, arrays, "inducing_leverage", 1, (m,))
    if np.any(np.abs(leverage) > 1):
        raise lio.FileFormatError(f"{path}: inducing_leverage must lie in [-1, 1]")
    u = _numbers(path, arrays, "u", 1, (m,))
    theta = _numbers(path, arrays, "theta", 1)
    if theta.shape not in ((n_features + 1,), (n_features + 2,)):  # + log c: a constant part
        raise lio.FileFormatError(f"{path}: theta has shape {theta.shape}, expected "
                                  f"({n_features + 1},) or ({n_features + 2},) with a level")
    if np.any(np.abs(theta) > _MAX_LOG_HYPERPARAMETER):
        raise lio.FileFormatError(f"{path}: theta (log hyperparameters) beyond "
                                  f"+-{_MAX_LOG_HYPERPARAMETER:g} overflows")
    noise = float(_numbers(path, arrays, "position_noise", 0))
    if noise < 0:
        raise lio.FileFormatError(f"{path}: position_noise must be >= 0")
    multiplicity = None
    if "inducing_multiplicity" in arrays:  # absent: one state each
        multiplicity = _numbers(path, arrays, "inducing_multiplicity", 1, (m,))
    return LIRLModel(states.astype(np.int64), features, leverage, u, theta,
                     position_noise=noise, inducing_multiplicity=multiplicity)


def _trained_on(path: Path, arrays: dict[str, np.ndarray], n_features: int
                ) -> tuple[tuple[str, ...] | None, np.ndarray | None]:
    """The feature names and ranges a model file records (None where it records none)."""
    names = ranges = None
    if "feature_names" in arrays:
        raw = arrays["feature_names"]
        if raw.dtype.kind != "U" or raw.shape != (n_features,):
            raise lio.FileFormatError(f"{path}: feature_names must be {n_features} strings (one "
                                      f"per feature), has dtype {raw.dtype}, shape {raw.shape}")
        names = tuple(str(v) for v in raw)
        twice = duplicate_names(names)
        if twice:
            raise lio.FileFormatError(f"{path}: feature_names has {twice[0][:100]!r} more than "
                                      "once")
    if "feature_ranges" in arrays:
        ranges = _numbers(path, arrays, "feature_ranges", 2, (n_features, 2))
        if np.any(ranges[:, 0] > ranges[:, 1]):
            raise lio.FileFormatError(f"{path}: feature_ranges has a low above its high")
    return names, ranges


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
    model_world = world if state.fitted_on is None else state.fitted_on  # a union's model
    if last_fit is not None and save_fit(last_fit, directory / "model.npz", model_world):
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
