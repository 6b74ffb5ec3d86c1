"""Map messages in, a MapWorld out: the one assembly every map consumer uses (learner, driver).

A map world is defined by several messages that arrive in any order: the map
(nav_msgs/OccupancyGrid) and one OccupancyGrid per feature layer, of the map's geometry
(layer value = cell value / 100, unknown = NaN). A MapAssembler keeps the latest of each and
builds the world once all are there and agree; a new map (other geometry or content) or layer
gives a new world (its world_id hashes everything).
"""

from __future__ import annotations

import hashlib
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from lirl_ros.core.config import INT32_MAX, Settings, setting
from lirl_ros.core.io import messages
from lirl_ros.core.worlds.limits import MAX_GRID_CELLS
from lirl_ros.core.worlds.mapworld import (
    DEFAULT_MOVES,
    MapWorld,
    layer_from_occupancy,
    pooled_map_world,
)
from lirl_ros.core.worlds.pooling import learning_pooling
from lirl_ros.core.worlds.world import GridGeometry

__all__ = ["Assembly", "MapAssembler", "MapSpec", "layer_name", "layer_to_grid", "quantised"]


def layer_to_grid(values: np.ndarray) -> np.ndarray:
    """A layer's values in [0, 1] as OccupancyGrid cells (0..100, NaN -> -1 unknown)."""
    values = np.asarray(values, dtype=np.float64)
    cells = np.rint(np.clip(np.nan_to_num(values, nan=0.0), 0.0, 1.0) * 100.0)
    return np.where(np.isnan(values), -1, cells).astype(np.int8)


def quantised(world: MapWorld) -> MapWorld:
    """The world a receiver of its map and layer messages rebuilds (layers at 1/100 steps,
    the resolution as MapMetaData's float32 carries it): a publisher uses it so its world_id,
    features and truth are what learners see."""
    layers = {name: layer_from_occupancy(layer_to_grid(values))
              for name, values in (world.layers or {}).items()}
    g = world.geometry
    geometry = GridGeometry(g.width, g.height, float(np.float32(g.resolution)), g.origin)
    return MapWorld(geometry, np.asarray(world.occupancy, dtype=np.int64), layers,
                    determinism=world.determinism, discount=world.discount,
                    occupied_threshold=world.occupied_threshold,
                    unknown_is_free=world.unknown_is_free, distance_bins=world.distance_bins,
                    moves=world.moves, true_reward=world.true_reward)


def layer_name(topic: str, topics: tuple[str, ...] = ()) -> str:
    """A layer's feature name from its topic: the last part ('map_layers/roughness' ->
    'roughness'), or the whole topic where two layers' last parts agree."""
    short = topic.rstrip("/").rsplit("/", 1)[-1] or topic
    clashes = [t for t in topics if t.rstrip("/").rsplit("/", 1)[-1] == short]
    return topic if len(clashes) > 1 else short


@dataclass(frozen=True)
class MapSpec(Settings):
    """How map messages become a MapWorld: the feature layers to wait for (by topic) and the
    pinned motion model's parameters (docs/maps.md); the learner's map settings."""

    feature_topics: tuple[str, ...] = setting(
        (), "nav_msgs/OccupancyGrid feature layers of the map's geometry (value / 100)",
        kind="strings")
    determinism: float = setting(0.7, "probability of the intended move", low=0.0, high=1.0)
    discount: float = setting(0.9, "discount factor, below 1", low=0.0, high=0.999999)
    occupied_threshold: int = setting(65, "occupancy from which a cell is blocked", low=0,
                                      high=101)
    unknown_is_free: bool = setting(False, "unknown (-1) cells are free")
    moves: int = setting(DEFAULT_MOVES, "the grid's moves: 4 (along the axes) or 8 (diagonals too, "
                         "sqrt 2 long, as a grid planner routes)", low=4, high=8)
    min_path_steps: int = setting(2, "shorter pieces of a cut path are dropped", low=1,
                                  high=INT32_MAX)
    cell_size: float = setting(
        0.0, "learning cell side in metres, a whole multiple of the map's resolution (0 = the "
        "map's own cells); the cost map still comes back in the map's geometry", low=0.0,
        high=1e3)
    predict_map_cells: bool = setting(
        True, "with learning cells coarser than the map, the cost map gives each map cell the "
        "model's reward at that cell's own features (false: its learning cell's value)")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.moves not in (4, 8):
            raise ValueError(f"moves must be 4 or 8, got {self.moves}")
        if len(set(self.feature_topics)) != len(self.feature_topics):
            raise ValueError(f"feature_topics has a topic twice: {list(self.feature_topics)}")

    def world(self, grid: messages.ReceivedGrid, layers: dict[str, messages.ReceivedGrid],
              true_reward: np.ndarray | None = None) -> MapWorld:
        """The MapWorld of a map and its layers, on learning cells of cell_size (ValueError
        if they do not make one)."""
        return pooled_map_world(
            grid.geometry, grid.values.astype(np.int64),
            {layer_name(name, self.feature_topics): layer_from_occupancy(layers[name].values)
             for name in self.feature_topics}, self.cell_size or None,
            determinism=self.determinism, discount=self.discount,
            occupied_threshold=self.occupied_threshold, unknown_is_free=self.unknown_is_free,
            moves=self.moves, true_reward=true_reward,
        )

    def decode_limit(self, max_cells: int) -> int:
        """The most map cells decoded for a learner of `max_cells` learning cells: with
        coarser learning cells the map itself may be larger (up to the receivers' limit)."""
        return max(max_cells, MAX_GRID_CELLS) if self.cell_size else max_cells


@dataclass(frozen=True)
class Assembly:
    """What one map or layer message did: built a world (``world``, with the map's frame),
    is waiting for the rest (neither set), or was refused (``problem``)."""

    world: MapWorld | None = None
    frame_id: str = ""
    problem: str = ""


class MapAssembler:
    """Keeps the latest map and layers; thread-safe (callbacks may run in parallel)."""

    def __init__(self, spec: MapSpec, max_cells: int = MAX_GRID_CELLS) -> None:
        self.spec = spec
        self.max_cells = max_cells
        self._lock = threading.Lock()
        self._map: messages.ReceivedGrid | None = None
        self._layers: dict[str, messages.ReceivedGrid] = {}
        #: The last world built and the digest of what it was built from: a map or layer
        #: republished unchanged (latched topics, a map_server's periodic send) reuses it.
        self._built: tuple[bytes, Assembly] | None = None

    def map(self, msg: Any) -> Assembly:
        return self._receive(None, msg)

    def layer(self, name: str, msg: Any) -> Assembly:
        return self._receive(name, msg)

    def _receive(self, name: str | None, msg: Any) -> Assembly:
        what = "map" if name is None else f"layer {name!r}"
        topics = self.spec.feature_topics
        if name is not None and name not in topics:
            return Assembly(problem=f"{what}: not one of the layers {list(topics)}")
        try:
            grid = messages.grid_from_msg(msg, self.spec.decode_limit(self.max_cells))
        except (ValueError, TypeError, AttributeError, MemoryError) as error:
            return Assembly(problem=f"{what}: {error}")
        with self._lock:
            # The latest of each is kept whatever its geometry: a layer of a new size may come
            # before its new map (topics are not ordered with each other).
            if name is None:
                self._map = grid
            else:
                self._layers[name] = grid
            base, layers = self._map, dict(self._layers)
        if name is not None and base is not None and grid.geometry != base.geometry:
            have, want = grid.geometry, base.geometry
            return Assembly(problem=(
                f"{what}: {have.width}x{have.height} at {have.resolution} m, the map is "
                f"{want.width}x{want.height} at {want.resolution} m (kept until a map of its "
                "geometry comes)"))
        if base is None or set(layers) != set(topics):
            return Assembly()
        if any(layer.geometry != base.geometry for layer in layers.values()):
            return Assembly()  # a layer of the old geometry: wait for its update
        if any(layers[n].frame_id and layers[n].frame_id != base.frame_id for n in layers):
            frames = {n: layers[n].frame_id for n in layers}
            return Assembly(problem=f"layers in frames {frames}, the map in {base.frame_id!r}")
        key = _digest(base, [layers[n] for n in topics])
        with self._lock:
            built = self._built
        if built is not None and built[0] == key:
            return built[1]
        try:
            assembly = Assembly(self._world(base, layers), base.frame_id)
        except (ValueError, MemoryError) as error:
            return Assembly(problem=f"map: {error}")
        with self._lock:
            self._built = (key, assembly)
        return assembly


    def _world(self, base: messages.ReceivedGrid,
               layers: dict[str, messages.ReceivedGrid]) -> MapWorld:
        """The spec's world, its learning cells within max_cells (checked before building)."""
        learning_pooling(base.geometry, self.spec.cell_size or None, self.max_cells)
        return self.spec.world(base, layers)


def _digest(base: messages.ReceivedGrid, layers: list[messages.ReceivedGrid]) -> bytes:
    """What a MapWorld is built from, as one digest: geometry, frame and every cell value."""
    digest = hashlib.blake2b(digest_size=16)
    for grid in (base, *layers):
        digest.update(repr((grid.geometry, grid.frame_id, grid.values.dtype.str,
                            grid.values.shape)).encode())
        digest.update(np.ascontiguousarray(grid.values).tobytes())
    return digest.digest()
