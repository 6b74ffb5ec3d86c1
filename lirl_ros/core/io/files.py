"""WORLD.npz / DEMOS.npz / REWARD.npy files: any tabular IRL problem, validated on load.

WORLD.npz: transition_successors int (S, A, K), transition_probabilities float (S, A, K) with
rows summing to 1, discount float, features float (S, F), true_reward float (S,) (evd only);
optional: width, height (the grid, width * height = S; without them a S x 1 strip, or an
objectworld's grid_size square), resolution, origin (3,) x, y, yaw, feature_names str (F,),
blocked bool (S,), world_id str, step_lengths float (A,) (how far each action moves: a map's
diagonal moves). A loaded world meets core.world.World.
DEMOS.npz: states int (T,), actions int (T,), lengths int (N,), proficiency float (N,) (NaN:
unlabelled, loaded only with allow_unlabelled); optional demonstrator int (N,), who gave each;
demonstration i is the i-th slice of states/actions by lengths.

Every problem raises FileFormatError naming the file, the array and what is wrong.
"""

from __future__ import annotations

import hashlib
import math
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lirl_ros.core.engine.demos import (
    END_GOAL,
    NO_GOAL_CODE,
    Demonstration,
    pack_demonstrations,
    unpack_demonstrations,
)
from lirl_ros.core.engine.mdp import MDP
from lirl_ros.core.worlds.features import CLEARANCE, clearance_bins, unknown_indicator
from lirl_ros.core.worlds.objectworld import ObjectWorld
from lirl_ros.core.worlds.pooling import MAX_FACTOR, MapCells, Pooling
from lirl_ros.core.worlds.world import GridGeometry, World, check_world

__all__ = [
    "FileFormatError",
    "TabularProblem",
    "load_world",
    "save_world",
    "load_demonstrations",
    "save_demonstrations",
    "load_reward",
    "npz_headers",
    "world_arrays",
]

WORLD_ARRAYS = ("transition_successors", "transition_probabilities", "discount", "features")
DEMO_ARRAYS = ("states", "actions", "lengths", "proficiency")
#: Optional DEMOS arrays: who gave each demonstration (to estimate each one's proficiency) and
#: where it was going (core.engine.goals; NO_GOAL_CODE for none, END_GOAL for where it ends).
DEMO_OPTIONAL = ("demonstrator", "goal")
#: The longest string (feature name, world id) a file may hold, in bytes (1024 characters).
MAX_STRING_BYTES = 4096


class FileFormatError(ValueError):
    """A WORLD, DEMOS or REWARD file that cannot be used, with the array and the reason."""


@dataclass(frozen=True, eq=False)
class TabularProblem:
    """An MDP with state features and, optionally, the true reward: a World (geometry None
    means a S x 1 strip; ``features`` is ``feature_matrix``)."""

    mdp: MDP
    features: np.ndarray
    true_reward: np.ndarray | None = None
    geometry: GridGeometry = field(default=None)  # type: ignore[assignment]
    feature_names: tuple[str, ...] = ()
    blocked: np.ndarray | None = None
    world_id: str = ""
    #: Where the cells came from when they pool a finer map (core.worlds.pooling).
    map_cells: MapCells | None = None

    def __post_init__(self) -> None:
        if self.geometry is None:
            object.__setattr__(self, "geometry", GridGeometry(self.mdp.n_states, 1))
        if not self.feature_names and np.ndim(self.features) == 2:
            names = tuple(f"feature {i}" for i in range(np.shape(self.features)[1]))
            object.__setattr__(self, "feature_names", names)
        object.__setattr__(self, "feature_names", tuple(self.feature_names))
        if not self.world_id:
            digest = hashlib.sha256(np.ascontiguousarray(self.features).tobytes())
            digest.update(np.ascontiguousarray(self.mdp.successors).tobytes())
            object.__setattr__(self, "world_id", f"tabular-{digest.hexdigest()[:12]}")
        check_world(self)

    @property
    def feature_matrix(self) -> np.ndarray:
        return self.features

    @property
    def n_states(self) -> int:
        return self.mdp.n_states


def _read_header(member: Any) -> tuple[tuple[int, ...], np.dtype, int]:
    """The declared shape and dtype of an open .npy stream, and where its data begins."""
    version = np.lib.format.read_magic(member)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(member)
    else:
        shape, _, dtype = np.lib.format.read_array_header_2_0(member)
    return tuple(int(n) for n in shape), dtype, member.tell()


def _declared_bytes(shape: tuple[int, ...], dtype: np.dtype) -> int:
    """Bytes the shape needs, in Python integers (no overflow for hostile headers)."""
    return math.prod(shape) * dtype.itemsize


def npz_headers(path: Path, archive: zipfile.ZipFile
                ) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Each member's declared shape and dtype, read from its .npy header alone; a declared
    size that the member's own (uncompressed) size cannot hold is refused before any load."""
    headers = {}
    for info in archive.infolist():
        if not info.filename.endswith(".npy"):
            continue
        name = info.filename[:-4]
        try:
            with archive.open(info) as member:
                shape, dtype, offset = _read_header(member)
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
            raise FileFormatError(f"{path}: array {name} has a bad header ({error})") from error
        if dtype.hasobject:
            raise FileFormatError(f"{path}: array {name} holds Python objects (not allowed)")
        declared = _declared_bytes(shape, dtype)
        if declared != info.file_size - offset:
            raise FileFormatError(
                f"{path}: array {name} declares shape {shape} ({declared} bytes) but holds "
                f"{info.file_size - offset} bytes"
            )
        headers[name] = (shape, dtype)
    return headers


#: WORLD arrays besides the big four, each a function of (S, F) to its expected shape (F is
#: S without features); true_reward and blocked must match, the others (checked by name after
#: loading) must not be larger. Anything else in a WORLD is never decompressed.
_WORLD_SHAPES: dict[str, Callable[[int, int], tuple[int, ...]]] = {
    "true_reward": lambda s, f: (s,),
    "blocked": lambda s, f: (s,),
    "discount": lambda s, f: (),
    "feature_names": lambda s, f: (f,),
    "width": lambda s, f: (),
    "height": lambda s, f: (),
    "grid_size": lambda s, f: (),
    "resolution": lambda s, f: (),
    "origin": lambda s, f: (3,),
    "world_id": lambda s, f: (),
    "objects": lambda s, f: (s, 4),
    # one length per action; a bound here, checked against the actions on loading
    "step_lengths": lambda s, f: (64,),
    # a world pooled from a finer map: that map's grid and blocked cells (checked on loading)
    "map_width": lambda s, f: (),
    "map_height": lambda s, f: (),
    "map_resolution": lambda s, f: (),
    "map_blocked": lambda s, f: (s * MAX_FACTOR**2,),
    # and its feature layers on the map's cells (at most one per feature column)
    "map_layer_names": lambda s, f: (f,),
    "map_layers": lambda s, f: (f, s * MAX_FACTOR**2),
}
_EXACT_SHAPES = ("true_reward", "blocked")


def _check_world_shapes(path: Path, shapes: dict[str, tuple[int, ...]]) -> None:
    """Every WORLD array's declared shape agrees with the world the transitions declare,
    checked before anything is decompressed (a deflate bomb is refused by its header)."""
    successors = shapes.get("transition_successors")
    if successors is None:
        return  # missing: _require names it
    if len(successors) != 3:
        raise FileFormatError(
            f"{path}: transition_successors must have 3 dimension(s), has shape {successors}"
        )
    if 0 in successors:
        raise FileFormatError(
            f"{path}: transition_successors has no states, actions or successors "
            f"(shape {successors})"
        )
    n_states = successors[0]
    if shapes.get("transition_probabilities", successors) != successors:
        raise FileFormatError(
            f"{path}: transition_probabilities has shape {shapes['transition_probabilities']}, "
            f"transition_successors {successors}; they must be equal (S, A, K)"
        )
    features = shapes.get("features")
    if features is not None and (len(features) != 2 or features[0] != n_states):
        raise FileFormatError(f"{path}: features must have shape ({n_states}, F), has {features}")
    n_features = features[1] if features is not None else n_states
    for name, expect in _WORLD_SHAPES.items():
        if name not in shapes:
            continue
        shape, expected = shapes[name], expect(n_states, n_features)
        if shape == expected or (
            name not in _EXACT_SHAPES and math.prod(shape) <= math.prod(expected)
        ):
            continue
        raise FileFormatError(f"{path}: {name} has shape {shape}, expected {expected}")


def _check_demo_shapes(path: Path, shapes: dict[str, tuple[int, ...]]) -> None:
    """The DEMOS arrays' declared shapes agree with each other, before any is decompressed."""
    for name in DEMO_ARRAYS:
        if name in shapes and len(shapes[name]) != 1:
            raise FileFormatError(
                f"{path}: {name} must have 1 dimension(s), has shape {shapes[name]}"
            )
    steps = {shapes[n][0] for n in ("states", "actions") if n in shapes}
    if len(steps) > 1:
        raise FileFormatError(
            f"{path}: states ({shapes['states'][0]}) and actions ({shapes['actions'][0]}) differ"
        )
    if {"lengths", "demonstrator"} <= set(shapes) and shapes["demonstrator"] != shapes["lengths"]:
        raise FileFormatError(
            f"{path}: demonstrator has shape {shapes['demonstrator']}, lengths "
            f"{shapes['lengths']}; one per demonstration"
        )
    if {"lengths", "proficiency"} <= set(shapes) and shapes["lengths"] != shapes["proficiency"]:
        raise FileFormatError(
            f"{path}: proficiency has {shapes['proficiency'][0]} entries, lengths "
            f"{shapes['lengths'][0]}; one per demonstration"
        )
    if steps and "lengths" in shapes and shapes["lengths"][0] > min(steps):
        raise FileFormatError(
            f"{path}: {shapes['lengths'][0]} demonstrations cannot share {min(steps)} steps"
        )


def _open_npz(path: Path, names: tuple[str, ...], world: bool = False) -> dict[str, np.ndarray]:
    """The arrays `names` of an .npz (others are never decompressed), their declared shapes
    checked first (against the world the transitions declare, for a WORLD)."""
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
            headers = npz_headers(path, data.zip)
            shapes = {n: shape for n, (shape, _) in headers.items()}
            for name, (_, dtype) in headers.items():
                if name in names and dtype.kind in "SU" and dtype.itemsize > MAX_STRING_BYTES:
                    raise FileFormatError(
                        f"{path}: {name} holds strings of {dtype.itemsize} bytes "
                        f"(at most {MAX_STRING_BYTES})"
                    )
            (_check_world_shapes if world else _check_demo_shapes)(path, shapes)
            return {name: data[name] for name in data.files if name in names}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, MemoryError) as error:
        if isinstance(error, FileFormatError):
            raise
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
    arrays = _open_npz(path, WORLD_ARRAYS + tuple(_WORLD_SHAPES), world=True)
    _require(arrays, WORLD_ARRAYS + (("true_reward",) if need_true_reward else ()), path)
    successors = _integer(path, "transition_successors", arrays["transition_successors"], 3)
    probabilities = _finite(path, "transition_probabilities", arrays["transition_probabilities"])
    if probabilities.shape != successors.shape:
        raise FileFormatError(
            f"{path}: transition_probabilities has shape {probabilities.shape}, "
            f"transition_successors {successors.shape}; they must be equal (S, A, K)"
        )
    n_states = successors.shape[0]
    if 0 in successors.shape:
        raise FileFormatError(
            f"{path}: transition_successors has no states, actions or successors "
            f"(shape {successors.shape})"
        )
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
    geometry = _geometry(path, arrays, n_states)
    names: tuple[str, ...] = ()
    if "feature_names" in arrays:
        raw = arrays["feature_names"]
        if raw.dtype.kind != "U" or raw.shape != (features.shape[1],):
            raise FileFormatError(
                f"{path}: feature_names must be {features.shape[1]} strings, has "
                f"shape {raw.shape}, dtype {raw.dtype}"
            )
        names = tuple(str(v) for v in raw)
    blocked = None
    if "blocked" in arrays:
        raw = arrays["blocked"]
        if raw.shape != (n_states,) or raw.dtype.kind not in "biu" or not np.isin(raw, (0, 1)).all():
            raise FileFormatError(f"{path}: blocked must be ({n_states},) booleans")
        blocked = raw.astype(bool)
        if blocked.all():
            raise FileFormatError(f"{path}: blocked leaves no free cell")
    world_id = ""
    if "world_id" in arrays:
        raw = arrays["world_id"]
        if raw.dtype.kind != "U" or raw.ndim != 0:
            raise FileFormatError(f"{path}: world_id must be one string")
        world_id = str(raw)
    lengths = None
    if "step_lengths" in arrays:
        lengths = _finite(path, "step_lengths", arrays["step_lengths"])
        if lengths.shape != (successors.shape[1],) or lengths.min(initial=0.0) < 0:
            raise FileFormatError(f"{path}: step_lengths must be {successors.shape[1]} lengths "
                                  f">= 0 (one per action), has shape {lengths.shape}")
    mdp = MDP(successors, probabilities, float(discount.ravel()[0]), lengths)
    return TabularProblem(mdp, features, true_reward, geometry, names, blocked, world_id,
                          _map_cells(path, arrays, geometry, names))


def _map_cells(path: Path, arrays: dict[str, np.ndarray], geometry: GridGeometry,
               feature_names: tuple[str, ...] = ()) -> MapCells | None:
    """The finer map a pooled world came from (map_width, map_height, map_resolution,
    map_blocked: all or none), checked to pool onto this world's grid."""
    names = ("map_width", "map_height", "map_resolution", "map_blocked")
    present = [name in arrays for name in names]
    if not any(present):
        return None
    if not all(present):
        raise FileFormatError(f"{path}: {', '.join(names)} must come together")
    width, height = (_scalar(path, arrays, n) for n in ("map_width", "map_height"))
    if width != int(width) or height != int(height):
        raise FileFormatError(f"{path}: map_width and map_height must be whole numbers")
    try:
        fine = GridGeometry(int(width), int(height), _scalar(path, arrays, "map_resolution"),
                            geometry.origin)
        pooling = Pooling.for_cell_size(fine, geometry.resolution)
    except ValueError as error:
        raise FileFormatError(f"{path}: {error}") from error
    if pooling.cells != geometry:
        raise FileFormatError(f"{path}: a {int(width)}x{int(height)} map pools onto "
                              f"{pooling.cells.width}x{pooling.cells.height} cells, not the "
                              f"world's {geometry.width}x{geometry.height}")
    raw = arrays["map_blocked"]
    if raw.shape != (fine.n_cells,) or raw.dtype.kind not in "biu" or not np.isin(raw, (0, 1)).all():
        raise FileFormatError(f"{path}: map_blocked must be ({fine.n_cells},) booleans")
    return MapCells(pooling, raw.astype(bool),
                    _map_layers(path, arrays, fine.n_cells, feature_names))


def _map_layers(path: Path, arrays: dict[str, np.ndarray], n_cells: int,
                feature_names: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    """The feature layers on the map's cells (map_layer_names, map_layers: both or none),
    each one of the world's layer features (not its clearance features nor another layer's
    unknown indicator: those are rebuilt from the map's cells, core.worlds.mapworld)."""
    if "map_layer_names" not in arrays and "map_layers" not in arrays:
        return None
    if "map_layer_names" not in arrays or "map_layers" not in arrays:
        raise FileFormatError(f"{path}: map_layer_names and map_layers must come together")
    names, values = arrays["map_layer_names"], arrays["map_layers"]
    if names.dtype.kind != "U" or names.ndim != 1 or len(set(names.tolist())) != len(names):
        raise FileFormatError(f"{path}: map_layer_names must be distinct strings")
    listed = names.tolist()
    derived = {CLEARANCE, *(name for _, name in clearance_bins(len(feature_names))),
               *(unknown_indicator(name) for name in listed)}
    stray = [name for name in listed if name not in feature_names or name in derived]
    if stray:
        raise FileFormatError(f"{path}: map_layer_names entry {stray[0][:80]!r} is not one of "
                              "the world's layer features")
    if values.shape != (len(names), n_cells) or values.dtype.kind != "f" or np.isinf(
            values).any():
        raise FileFormatError(f"{path}: map_layers must be ({len(names)}, {n_cells}) numbers "
                              "(NaN for unknown), one row per map_layer_names entry")
    return {str(name): values[i] for i, name in enumerate(names)}


def _scalar(path: Path, arrays: dict[str, np.ndarray], name: str) -> float:
    value = np.asarray(arrays[name])
    if value.size != 1 or value.dtype.kind not in "iuf" or not np.isfinite(value).all():
        raise FileFormatError(f"{path}: {name} must be one finite number")
    return float(value.ravel()[0])


def _geometry(path: Path, arrays: dict[str, np.ndarray], n_states: int) -> GridGeometry:
    """The grid of the optional width/height/resolution/origin arrays (a strip without)."""
    has = [name in arrays for name in ("width", "height")]
    if any(has) and not all(has):
        raise FileFormatError(f"{path}: width and height must come together")
    if all(has):
        width, height = (_scalar(path, arrays, n) for n in ("width", "height"))
    elif "grid_size" in arrays and _scalar(path, arrays, "grid_size") ** 2 == n_states:
        width = height = _scalar(path, arrays, "grid_size")
    else:
        width, height = float(n_states), 1.0
    if width != int(width) or height != int(height) or int(width) * int(height) != n_states:
        raise FileFormatError(
            f"{path}: width x height is {width:g} x {height:g}, the MDP has {n_states} states"
        )
    resolution = _scalar(path, arrays, "resolution") if "resolution" in arrays else 1.0
    origin = (0.0, 0.0, 0.0)
    if "origin" in arrays:
        raw = np.asarray(arrays["origin"])
        if raw.shape != (3,) or raw.dtype.kind not in "iuf" or not np.isfinite(raw).all():
            raise FileFormatError(f"{path}: origin must be 3 finite numbers (x, y, yaw)")
        origin = tuple(float(v) for v in raw)
    try:
        return GridGeometry(int(width), int(height), resolution, origin)
    except ValueError as error:
        raise FileFormatError(f"{path}: {error}") from error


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
    if world.mdp.step_lengths is not None:
        arrays["step_lengths"] = world.mdp.step_lengths
    if world.true_reward is not None:
        arrays["true_reward"] = world.true_reward
    if world.blocked is not None:
        arrays["blocked"] = world.blocked
    if world.world_id:
        arrays["world_id"] = np.array(world.world_id, dtype=str)
    cells = getattr(world, "map_cells", None)
    if cells is not None:
        arrays["map_width"] = np.array(cells.pooling.map.width)
        arrays["map_height"] = np.array(cells.pooling.map.height)
        arrays["map_resolution"] = np.array(cells.pooling.map.resolution)
        arrays["map_blocked"] = cells.map_blocked
        if cells.map_layers:  # the layers on the map's cells: its cost map per map cell
            arrays["map_layer_names"] = np.array(list(cells.map_layers), dtype=str)
            arrays["map_layers"] = np.stack(list(cells.map_layers.values()))
    if isinstance(world, ObjectWorld):
        arrays["grid_size"] = np.array(world.size)
        arrays["objects"] = world.objects
    return arrays


def save_world(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    np.savez_compressed(path, **arrays)


def load_demonstrations(
    path: str | Path, mdp: MDP | None = None, allow_unlabelled: bool = False
) -> list[Demonstration]:
    """Load and check a DEMOS.npz (against an MDP's sizes when given); NaN proficiencies
    (unlabelled) only with allow_unlabelled (LIRL's estimate_proficiency)."""
    path = Path(path)
    arrays = _open_npz(path, DEMO_ARRAYS + DEMO_OPTIONAL)
    _require(arrays, DEMO_ARRAYS, path)
    states = _integer(path, "states", arrays["states"], 1)
    actions = _integer(path, "actions", arrays["actions"], 1)
    lengths = _integer(path, "lengths", arrays["lengths"], 1)
    proficiency = _proficiency(path, arrays["proficiency"], allow_unlabelled)
    demonstrator = None
    if "demonstrator" in arrays:
        demonstrator = _integer(path, "demonstrator", arrays["demonstrator"], 1)
        if demonstrator.shape != lengths.shape:
            raise FileFormatError(
                f"{path}: demonstrator has {demonstrator.size} entries, lengths {lengths.size}; "
                "one per demonstration"
            )
    if proficiency.shape != lengths.shape:
        raise FileFormatError(
            f"{path}: proficiency has {proficiency.size} entries, lengths {lengths.size}; "
            "one per demonstration"
        )
    goal = _goals(path, arrays, lengths, mdp)
    if states.shape != actions.shape:
        raise FileFormatError(f"{path}: states ({states.size}) and actions ({actions.size}) differ")
    if lengths.size and lengths.min() <= 0:
        raise FileFormatError(f"{path}: lengths must be positive")
    total = sum(int(n) for n in lengths)  # Python integers: a sum that overflows int64 fails
    if total != states.size:
        raise FileFormatError(
            f"{path}: lengths sum to {total} but states has {states.size} entries"
        )
    labels = proficiency[~np.isnan(proficiency)]
    if labels.size and (labels.min() < -1.0 or labels.max() > 1.0):
        raise FileFormatError(f"{path}: proficiency must lie in [-1, 1]")
    if mdp is not None and states.size:
        if states.min() < 0 or states.max() >= mdp.n_states:
            raise FileFormatError(f"{path}: states has indices outside [0, {mdp.n_states})")
        if actions.min() < 0 or actions.max() >= mdp.n_actions:
            raise FileFormatError(f"{path}: actions has indices outside [0, {mdp.n_actions})")
    return unpack_demonstrations(states, actions, lengths, proficiency, demonstrator, goal)


def _goals(path: Path, arrays: dict[str, np.ndarray], lengths: np.ndarray,
           mdp: MDP | None) -> np.ndarray | None:
    """DEMOS.npz's optional goal per demonstration, checked (None when absent)."""
    if "goal" not in arrays:
        return None
    goal = _integer(path, "goal", arrays["goal"], 1)
    if goal.shape != lengths.shape:
        raise FileFormatError(f"{path}: goal has {goal.size} entries, lengths {lengths.size}; "
                              "one per demonstration")
    high = mdp.n_states if mdp is not None else np.iinfo(np.int64).max
    if goal.size and (goal.min() < NO_GOAL_CODE or goal.max() >= high):
        raise FileFormatError(f"{path}: goal must be a state index, {END_GOAL} (where the "
                              f"demonstration ends) or {NO_GOAL_CODE} (none)")
    return goal


def _proficiency(path: Path, raw: np.ndarray, allow_unlabelled: bool) -> np.ndarray:
    """The proficiency array: finite, or NaN (unlabelled) where allowed, never infinite."""
    if raw.dtype.kind not in "iuf":
        raise FileFormatError(f"{path}: proficiency must be numeric, has dtype {raw.dtype}")
    values = raw.astype(np.float64)
    if np.isinf(values).any():
        raise FileFormatError(f"{path}: proficiency contains infinite values")
    if np.isnan(values).any() and not allow_unlabelled:
        raise FileFormatError(
            f"{path}: proficiency contains NaN (unlabelled demonstrations): only lirl with "
            "--option estimate_proficiency=true can use them"
        )
    return values


def save_demonstrations(path: str | Path, demos: list[Demonstration]) -> None:
    np.savez_compressed(path, **pack_demonstrations(demos))


def load_reward(path: str | Path, n_states: int) -> np.ndarray:
    """Load and check a REWARD.npy of shape (S,)."""
    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: no such file")
    try:
        with path.open("rb") as stream:
            shape, dtype, offset = _read_header(stream)
    except (OSError, ValueError, EOFError) as error:
        raise FileFormatError(f"{path}: cannot read as .npy ({error})") from error
    if shape != (n_states,) or dtype.hasobject:
        raise FileFormatError(f"{path}: reward must have shape ({n_states},), has {shape}")
    declared, held = _declared_bytes(shape, dtype), path.stat().st_size - offset
    if declared != held:
        raise FileFormatError(
            f"{path}: reward declares shape {shape} ({declared} bytes) but holds {held} bytes"
        )
    try:
        reward = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise FileFormatError(f"{path}: cannot read as .npy ({error})") from error
    reward = _finite(path, "reward", reward)
    if reward.shape != (n_states,):
        raise FileFormatError(f"{path}: reward must have shape ({n_states},), has {reward.shape}")
    return reward
