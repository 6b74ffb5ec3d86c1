"""map_sim: publishes a generated map world (map, feature layers, hidden true reward), latched.

Parameters (all validated; a rejected set says why, and a change publishes a new map):
  width (int, 64), height (int, 64): cells; kind ("rooms" | "terrain"); seed (int, 0);
  resolution (double, 0.1 m per cell); determinism (double, 0.7); discount (double, 0.9);
  moves (int, 4: along the axes; 8: diagonals too); frame_id (string, "map").
Publishes, all KeepLast(1) RELIABLE TRANSIENT_LOCAL: map (nav_msgs/OccupancyGrid),
map_layers/<name> (nav_msgs/OccupancyGrid, layer value x 100, unknown -1) for each of the
generator's layers (roughness, preferred_lane), and map_sim/true_reward (RewardGrid, source
"true", for EVD only). Every name is relative: ``-r __ns:=/robot1`` moves them all.

The published world is quantised(generate_map(...)), the world a receiver of these messages
rebuilds, so its world_id (on the true reward) is the one every learner and driver computes.
"""

from __future__ import annotations

from typing import Any

from lirl_interfaces.msg import RewardGrid
from nav_msgs.msg import OccupancyGrid
from rclpy.publisher import Publisher

from lirl_ros.core.worlds.limits import MAX_MAP_SIDE, MIN_MAP_SIDE
from lirl_ros.core.worlds.mapgen import MAP_KINDS, generate_map
from lirl_ros.core.worlds.mapinput import layer_to_grid, quantised
from lirl_ros.core.worlds.mapworld import DEFAULT_MOVES, MapWorld
from lirl_ros.nodes import convert, qos
from lirl_ros.nodes.params import INT32_MAX, declare
from lirl_ros.nodes.runner import run_node
from lirl_ros.nodes.simulator import WorldSimulator
from lirl_ros.nodes.topics import MAP_LAYER_PREFIX, MAP_TOPIC, MAP_TRUE_REWARD_TOPIC

__all__ = ["LAYER_TOPICS", "MapSim", "main"]

#: Parameters that define the world; frame_id only relabels it.
WORLD_PARAMETERS = ("width", "height", "kind", "seed", "resolution", "determinism", "discount",
                    "moves")
#: The generator's layers as topics, in the generator's order (a learner's feature_topics).
LAYER_TOPICS = (MAP_LAYER_PREFIX + "roughness", MAP_LAYER_PREFIX + "preferred_lane")


class MapSim(WorldSimulator):
    """Generates the map world once per parameter set and latches its messages."""

    world_parameters = WORLD_PARAMETERS

    def __init__(self, node_name: str = "map_sim", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        declare(self, "width", 64, "map width in cells", low=MIN_MAP_SIDE,
                high=MAX_MAP_SIDE)
        declare(self, "height", 64, "map height in cells", low=MIN_MAP_SIDE,
                high=MAX_MAP_SIDE)
        declare(self, "kind", "rooms", f"generated map kind, one of {list(MAP_KINDS)}")
        declare(self, "seed", 0, "random seed of the map (>= 0)", low=0, high=INT32_MAX)
        declare(self, "resolution", 0.1, "metres per cell", low=1e-4, high=1e4)
        declare(self, "determinism", 0.7, "probability that the intended move happens",
                low=0.0, high=1.0)
        declare(self, "discount", 0.9, "discount factor gamma, in [0, 1)", low=0.0, high=1.0)
        declare(self, "moves", DEFAULT_MOVES, "grid moves: 4 (along the axes) or 8 (diagonals too); a "
                "learner's and a driver's moves setting must agree", low=4, high=8)
        declare(self, "frame_id", "map", "frame of the map and its layers")

        self._map_pub = self.create_publisher(OccupancyGrid, MAP_TOPIC, qos.LATCHED)
        self._truth_pub = self.create_publisher(RewardGrid, MAP_TRUE_REWARD_TOPIC,
                                                qos.LATCHED)
        self._layer_pubs: dict[str, Publisher] = {}
        self.world: MapWorld | None = None
        self.world_id = ""
        self.worlds_published = 0

        self.start_publishing()

    @staticmethod
    def _build(values: dict[str, Any]) -> MapWorld:
        """The published world for these parameter values; ValueError says why not."""
        if values["kind"] not in MAP_KINDS:
            raise ValueError(f"kind must be one of {list(MAP_KINDS)}, got {values['kind']!r}")
        if not values["discount"] < 1.0:
            raise ValueError(f"discount must be below 1, got {values['discount']}")
        return quantised(generate_map(
            int(values["width"]), int(values["height"]), int(values["seed"]),
            str(values["kind"]), float(values["resolution"]),
            determinism=float(values["determinism"]), discount=float(values["discount"]),
            moves=int(values["moves"]),
        ))

    def _layer_publisher(self, name: str) -> Publisher:
        if name not in self._layer_pubs:
            self._layer_pubs[name] = self.create_publisher(
                OccupancyGrid, MAP_LAYER_PREFIX + name, qos.LATCHED)
        return self._layer_pubs[name]

    def _publish_pending(self) -> None:
        """The map first, then its layers, then the truth: receivers take a layer of a new
        geometry once the map of that geometry is there."""
        world = self._pending
        stamp = self.get_clock().now().to_msg()
        frame_id = str(self.get_parameter("frame_id").value)
        geometry = world.geometry
        self.world, self.world_id = world, world.world_id
        self._map_pub.publish(convert.grid_to_msg(world.occupancy, geometry, stamp, frame_id))
        for name, values in world.layers.items():
            self._layer_publisher(name).publish(
                convert.grid_to_msg(layer_to_grid(values), geometry, stamp, frame_id))
        self._truth_pub.publish(convert.reward_to_msg(
            world.true_reward, geometry, world.world_id, "true", stamp=stamp, frame_id=frame_id))
        self.worlds_published += 1
        self.get_logger().info(
            f"map {world.world_id}: {geometry.width}x{geometry.height} at "
            f"{geometry.resolution:g} m, {int(world.blocked.sum())} cells blocked, layers "
            f"{list(world.layers)}"
        )


def main(args: list[str] | None = None) -> int:
    return run_node(MapSim, args)
