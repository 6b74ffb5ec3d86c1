"""WORLD.npz / DEMOS.npz / REWARD.npy files: any tabular IRL problem, validated on load.

WORLD.npz: transition_successors int (S, A, K), transition_probabilities float (S, A, K) with
rows summing to 1, discount float, features float (S, F), true_reward float (S,) (evd only).
DEMOS.npz: states int (T,), actions int (T,), lengths int (N,), proficiency float (N,);
demonstration i is the i-th slice of states/actions by lengths.

Every problem raises FileFormatError naming the file, the array and what is wrong.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .demos import Demonstration, pack_demonstrations, unpack_demonstrations
from .mdp import MDP
from .objectworld import ObjectWorld
from .world import World

__all__ = [
    "FileFormatError",
    "TabularProblem",
    "load_world",
    "save_world",
    "load_demonstrations",
    "save_demonstrations",
    "load_reward",
    "world_arrays",
]

WORLD_ARRAYS = ("transition_successors", "transition_probabilities", "discount", "features")
DEMO_ARRAYS = ("states", "actions", "lengths", "proficiency")


class FileFormatError(ValueError):
    """A WORLD, DEMOS or REWARD file that cannot be used, with the array and the reason."""


@dataclass(frozen=True)
class TabularProblem:
    """An MDP with state features and, optionally, the true reward."""

    mdp: MDP
    features: np.ndarray
    true_reward: np.ndarray | None = None


def _open_npz(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        raise FileFormatError(f"{path}: no such file")
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise FileFormatError(f"{path}: cannot read as .npz ({error})") from error
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise FileFormatError(f"{path}: not an .npz archive (a single .npy array?)")
    try:
        with data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise FileFormatError(f"{path}: cannot read as .npz ({error})") from error


def _require(arrays: dict[str, np.ndarray], names: tuple[str, ...], path: Path) -> None:
    missing = [name for name in names if name not in arrays]
    if missing:
        raise FileFormatError(f"{path}: missing array(s) {', '.join(missing)}")


def _integer(path: Path, name: str, array: np.ndarray, ndim: int) -> np.ndarray:
    if array.ndim != ndim:
        raise FileFormatError(
            f"{path}: {name} must have {ndim} dimension(s), has shape {array.shape}"
        )
    if array.dtype.kind not in "iu":
        if (
            array.dtype.kind == "f"
            and np.all(np.isfinite(array))
            and np.all(array == np.round(array))
        ):
            return array.astype(np.int64)
        raise FileFormatError(f"{path}: {name} must hold integers, has dtype {array.dtype}")
    return array.astype(np.int64)


def _finite(path: Path, name: str, array: np.ndarray) -> np.ndarray:
    if array.dtype.kind not in "iuf":
        raise FileFormatError(f"{path}: {name} must be numeric, has dtype {array.dtype}")
    array = array.astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise FileFormatError(f"{path}: {name} contains NaN or infinite values")
    return array


def load_world(path: str | Path, need_true_reward: bool = False) -> TabularProblem:
    """Load and check a WORLD.npz."""
    path = Path(path)
    arrays = _open_npz(path)
    _require(arrays, WORLD_ARRAYS + (("true_reward",) if need_true_reward else ()), path)
    successors = _integer(path, "transition_successors", arrays["transition_successors"], 3)
    probabilities = _finite(path, "transition_probabilities", arrays["transition_probabilities"])
    if probabilities.shape != successors.shape:
        raise FileFormatError(
            f"{path}: transition_probabilities has shape {probabilities.shape}, "
            f"transition_successors {successors.shape}; they must be equal (S, A, K)"
        )
    n_states = successors.shape[0]
    if n_states == 0 or successors.shape[1] == 0:
        raise FileFormatError(f"{path}: transition_successors has no states or no actions")
    if successors.min() < 0 or successors.max() >= n_states:
        raise FileFormatError(f"{path}: transition_successors has indices outside [0, {n_states})")
    if probabilities.min() < 0:
        raise FileFormatError(f"{path}: transition_probabilities has negative entries")
    sums = probabilities.sum(axis=2)
    if not np.allclose(sums, 1.0, atol=1e-6):
        s, a = np.unravel_index(np.argmax(np.abs(sums - 1.0)), sums.shape)
        raise FileFormatError(
            f"{path}: transition_probabilities must sum to 1 over successors; "
            f"state {s}, action {a} sums to {sums[s, a]:.6g}"
        )
    discount = _finite(path, "discount", np.asarray(arrays["discount"]))
    if discount.size != 1 or not 0.0 <= float(discount.ravel()[0]) < 1.0:
        raise FileFormatError(f"{path}: discount must be one number in [0, 1)")
    features = _finite(path, "features", arrays["features"])
    if features.ndim != 2 or features.shape[0] != n_states:
        raise FileFormatError(
            f"{path}: features must have shape ({n_states}, F), has {features.shape}"
        )
    true_reward = None
    if "true_reward" in arrays:
        true_reward = _finite(path, "true_reward", arrays["true_reward"])
        if true_reward.shape != (n_states,):
            raise FileFormatError(
                f"{path}: true_reward must have shape ({n_states},), has {true_reward.shape}"
            )
    mdp = MDP(successors, probabilities, float(discount.ravel()[0]))
    return TabularProblem(mdp, features, true_reward)


def world_arrays(world: World, feature_kind: str | None = None) -> dict[str, np.ndarray]:
    """The WORLD.npz arrays of any World (an objectworld's objects too, for plots); an
    objectworld's features of `feature_kind` when given, else the world's own."""
    if feature_kind is not None and isinstance(world, ObjectWorld):
        world = world.with_features(feature_kind)
    geometry = world.geometry
    arrays = {
        "transition_successors": world.mdp.successors,
        "transition_probabilities": world.mdp.probabilities,
        "discount": np.array(world.mdp.discount),
        "features": world.feature_matrix,
        "feature_names": np.array(world.feature_names, dtype=str),
        "width": np.array(geometry.width),
        "height": np.array(geometry.height),
        "resolution": np.array(geometry.resolution),
        "origin": np.array(geometry.origin, dtype=np.float64),
    }
    if world.true_reward is not None:
        arrays["true_reward"] = world.true_reward
    if world.blocked is not None:
        arrays["blocked"] = world.blocked
    if isinstance(world, ObjectWorld):
        arrays["grid_size"] = np.array(world.size)
        arrays["objects"] = world.objects
    return arrays


def save_world(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    np.savez_compressed(path, **arrays)


def load_demonstrations(path: str | Path, mdp: MDP | None = None) -> list[Demonstration]:
    """Load and check a DEMOS.npz (against an MDP's sizes when given)."""
    path = Path(path)
    arrays = _open_npz(path)
    _require(arrays, DEMO_ARRAYS, path)
    states = _integer(path, "states", arrays["states"], 1)
    actions = _integer(path, "actions", arrays["actions"], 1)
    lengths = _integer(path, "lengths", arrays["lengths"], 1)
    proficiency = _finite(path, "proficiency", arrays["proficiency"])
    if proficiency.shape != lengths.shape:
        raise FileFormatError(
            f"{path}: proficiency has {proficiency.size} entries, lengths {lengths.size}; "
            "one per demonstration"
        )
    if states.shape != actions.shape:
        raise FileFormatError(f"{path}: states ({states.size}) and actions ({actions.size}) differ")
    if lengths.size and lengths.min() <= 0:
        raise FileFormatError(f"{path}: lengths must be positive")
    if int(lengths.sum()) != states.size:
        raise FileFormatError(
            f"{path}: lengths sum to {int(lengths.sum())} but states has {states.size} entries"
        )
    if proficiency.size and (proficiency.min() < -1.0 or proficiency.max() > 1.0):
        raise FileFormatError(f"{path}: proficiency must lie in [-1, 1]")
    if mdp is not None and states.size:
        if states.min() < 0 or states.max() >= mdp.n_states:
            raise FileFormatError(f"{path}: states has indices outside [0, {mdp.n_states})")
        if actions.min() < 0 or actions.max() >= mdp.n_actions:
            raise FileFormatError(f"{path}: actions has indices outside [0, {mdp.n_actions})")
    return unpack_demonstrations(states, actions, lengths, proficiency)


def save_demonstrations(path: str | Path, demos: list[Demonstration]) -> None:
    np.savez_compressed(path, **pack_demonstrations(demos))


def load_reward(path: str | Path, n_states: int) -> np.ndarray:
    """Load and check a REWARD.npy of shape (S,)."""
    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: no such file")
    try:
        reward = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise FileFormatError(f"{path}: cannot read as .npy ({error})") from error
    if not isinstance(reward, np.ndarray):
        raise FileFormatError(f"{path}: not a single .npy array")
    reward = _finite(path, "reward", reward)
    if reward.shape != (n_states,):
        raise FileFormatError(f"{path}: reward must have shape ({n_states},), has {reward.shape}")
    return reward
