"""objectworld_sim: publishes an objectworld and its true reward, latched; new world on change.

Parameters (all validated; a rejected set says why):
  size (int, 16), colors (int, 2), determinism (double, 0.7), discount (double, 0.9),
  seed (int, 0), feature_kind ("binary" | "continuous"), frame_id (string, "map").
Publishes /objectworld/world (lirl_interfaces/ObjectWorld) and /objectworld/true_reward
(lirl_interfaces/RewardGrid, source "true"), both KeepLast(1) RELIABLE TRANSIENT_LOCAL.
"""

from __future__ import annotations

from typing import Any

from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
from lirl_interfaces.msg import RewardGrid
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from lirl_ros.core import ObjectWorld
from lirl_ros.nodes import convert, qos
from lirl_ros.nodes.runner import run_node

__all__ = ["ObjectWorldSim", "main"]

MAX_SIZE = 128
#: Parameters that define the world; frame_id only relabels it.
WORLD_PARAMETERS = ("size", "colors", "determinism", "discount", "seed", "feature_kind")


def _int_range(low: int, high: int) -> list[IntegerRange]:
    return [IntegerRange(from_value=low, to_value=high, step=1)]


def _float_range(low: float, high: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=low, to_value=high, step=0.0)]


class ObjectWorldSim(Node):
    """Generates the world from its parameters with ObjectWorld.generate and latches it."""

    def __init__(self, node_name: str = "objectworld_sim", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter("size", 16, ParameterDescriptor(
            description="grid side n (n x n states)", integer_range=_int_range(2, MAX_SIZE)))
        self.declare_parameter("colors", 2, ParameterDescriptor(
            description="number of object colours C (features: 2C distances)",
            integer_range=_int_range(2, 16)))
        self.declare_parameter("determinism", 0.7, ParameterDescriptor(
            description="probability that the intended move happens",
            floating_point_range=_float_range(0.0, 1.0)))
        self.declare_parameter("discount", 0.9, ParameterDescriptor(
            description="discount factor gamma, in [0, 1)",
            floating_point_range=_float_range(0.0, 1.0)))
        self.declare_parameter("seed", 0, ParameterDescriptor(
            description="random seed of the object placement (>= 0)",
            integer_range=_int_range(0, 2**31 - 1)))
        self.declare_parameter("feature_kind", "binary", ParameterDescriptor(
            description="features learners use: 'binary' (distance indicators) or 'continuous'"))
        self.declare_parameter("frame_id", "map", ParameterDescriptor(
            description="frame of the published grid (one unit per cell)"))

        self._world_pub = self.create_publisher(ObjectWorldMsg, qos.WORLD_TOPIC, qos.LATCHED)
        self._truth_pub = self.create_publisher(RewardGrid, qos.TRUE_REWARD_TOPIC, qos.LATCHED)
        self.world: ObjectWorld | None = None
        self.feature_kind = "binary"
        self.world_id = ""
        self.worlds_published = 0

        values = {name: self.get_parameter(name).value for name in WORLD_PARAMETERS}
        self._pending = self._build(values)  # a bad override raises: the node does not start
        self._publish_pending()
        # Registered after declaring: rclpy also calls post-set callbacks on declaration.
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)

    def _build(self, values: dict[str, Any]) -> tuple[ObjectWorld, str]:
        """The world for these parameter values; ValueError says why they are unusable."""
        if values["feature_kind"] not in convert.FEATURE_KINDS:
            raise ValueError(
                f"feature_kind must be one of {', '.join(convert.FEATURE_KINDS)}, "
                f"got {values['feature_kind']!r}"
            )
        if not values["discount"] < 1.0:
            raise ValueError(f"discount must be below 1, got {values['discount']}")
        world = ObjectWorld.generate(
            int(values["size"]), int(values["colors"]), int(values["seed"]),
            float(values["determinism"]), float(values["discount"]),
        )
        return world, str(values["feature_kind"])

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        """Build the would-be world now, so a bad combination is refused with the reason."""
        changed = {p.name: p.value for p in parameters if p.name in WORLD_PARAMETERS}
        if not changed:
            return SetParametersResult(successful=True)
        values = {name: self.get_parameter(name).value for name in WORLD_PARAMETERS}
        values.update(changed)
        try:
            self._pending = self._build(values)
        except (ValueError, TypeError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, parameters: list[Parameter]) -> None:
        if any(p.name in WORLD_PARAMETERS or p.name == "frame_id" for p in parameters):
            # _validate (the only on-set callback) built the world from exactly these values.
            self._publish_pending()

    def _publish_pending(self) -> None:
        world, feature_kind = self._pending
        stamp = self.get_clock().now().to_msg()
        frame_id = str(self.get_parameter("frame_id").value)
        msg = convert.world_to_msg(world, feature_kind, stamp, frame_id)
        truth = convert.reward_to_msg(
            world.true_reward, world.size, msg.world_id, "true", stamp=stamp, frame_id=frame_id
        )
        self.world, self.feature_kind, self.world_id = world, feature_kind, msg.world_id
        self._world_pub.publish(msg)
        self._truth_pub.publish(truth)
        self.worlds_published += 1
        self.get_logger().info(
            f"world {msg.world_id}: {world.size}x{world.size}, {len(world.objects)} objects, "
            f"{feature_kind} features"
        )


def main(args: list[str] | None = None) -> int:
    return run_node(ObjectWorldSim, args)
