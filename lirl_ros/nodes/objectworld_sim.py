"""objectworld_sim: publishes an objectworld and its true reward, latched; new world on change.

Parameters (all validated; a rejected set says why):
  size (int, 16), colors (int, 2), determinism (double, 0.7), discount (double, 0.9),
  seed (int, 0), feature_kind ("binary" | "continuous"), frame_id (string, "map").
Publishes objectworld/world (lirl_interfaces/ObjectWorld), objectworld/true_reward
(lirl_interfaces/RewardGrid, source "true") and objectworld/markers (visualization_msgs/
MarkerArray: the objects, for RViz and Foxglove), all KeepLast(1) RELIABLE TRANSIENT_LOCAL.
"""

from __future__ import annotations

from typing import Any

from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
from lirl_interfaces.msg import RewardGrid
from visualization_msgs.msg import MarkerArray

from lirl_ros.core import ObjectWorld
from lirl_ros.core.worlds.limits import MAX_OBJECTWORLD_COLORS, MAX_OBJECTWORLD_SIDE
from lirl_ros.nodes import convert, qos
from lirl_ros.nodes.params import INT32_MAX, declare
from lirl_ros.nodes.runner import run_node
from lirl_ros.nodes.simulator import WorldSimulator
from lirl_ros.nodes.topics import MARKERS_TOPIC, TRUE_REWARD_TOPIC, WORLD_TOPIC

__all__ = ["ObjectWorldSim", "main"]

#: Parameters that define the world; frame_id only relabels it.
WORLD_PARAMETERS = ("size", "colors", "determinism", "discount", "seed", "feature_kind")


class ObjectWorldSim(WorldSimulator):
    """Generates the world from its parameters with ObjectWorld.generate and latches it."""

    world_parameters = WORLD_PARAMETERS

    def __init__(self, node_name: str = "objectworld_sim", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        declare(self, "size", 16, "grid side n (n x n states)", low=2,
                high=MAX_OBJECTWORLD_SIDE)
        declare(self, "colors", 2, "number of object colours C (features: 2C distances)",
                low=2, high=MAX_OBJECTWORLD_COLORS)
        declare(self, "determinism", 0.7, "probability that the intended move happens",
                low=0.0, high=1.0)
        declare(self, "discount", 0.9, "discount factor gamma, in [0, 1)", low=0.0, high=1.0)
        declare(self, "seed", 0, "random seed of the object placement (>= 0)",
                low=0, high=INT32_MAX)
        declare(self, "feature_kind", "binary",
                "features learners use: 'binary' (distance indicators) or 'continuous'")
        declare(self, "frame_id", "map", "frame of the published grid (one unit per cell)")

        self._world_pub = self.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
        self._truth_pub = self.create_publisher(RewardGrid, TRUE_REWARD_TOPIC, qos.LATCHED)
        self._markers_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, qos.LATCHED)
        self.world: ObjectWorld | None = None
        self.world_id = ""
        self.worlds_published = 0

        self.start_publishing()

    def _build(self, values: dict[str, Any]) -> ObjectWorld:
        """The world for these parameter values; ValueError says why they are unusable."""
        if not values["discount"] < 1.0:
            raise ValueError(f"discount must be below 1, got {values['discount']}")
        return ObjectWorld.generate(
            int(values["size"]), int(values["colors"]), int(values["seed"]),
            float(values["determinism"]), float(values["discount"]),
            str(values["feature_kind"]),
        )

    def _publish_pending(self) -> None:
        world = self._pending
        stamp = self.get_clock().now().to_msg()
        frame_id = str(self.get_parameter("frame_id").value)
        msg = convert.world_to_msg(world, stamp, frame_id)
        truth = convert.reward_to_msg(
            world.true_reward, world.geometry, msg.world_id, "true", stamp=stamp,
            frame_id=frame_id,
        )
        self.world, self.world_id = world, msg.world_id
        self._world_pub.publish(msg)
        self._truth_pub.publish(truth)
        self._markers_pub.publish(convert.object_markers(world, stamp, frame_id))
        self.worlds_published += 1
        self.get_logger().info(
            f"world {msg.world_id}: {world.size}x{world.size}, {len(world.objects)} objects, "
            f"{world.feature_kind} features"
        )


def main(args: list[str] | None = None) -> int:
    return run_node(ObjectWorldSim, args)
