"""demonstrator: streams demonstrations of a proficiency-l demonstrator in the received world.

Parameters:
  proficiency (double, 1.0, in [-1, 1]): 1 expert, -1 optimises the inverted reward, 0 random.
  rate (double, 5.0 Hz), length (int, 8 steps), count (int, 0 = unlimited, per world),
  seed (int, 0), id (string, "" = the node's name), label (string, "": the proficiency the
  messages claim; a number for a mislabelled demonstrator, "nan" for an unlabelled one),
  max_world_size (int, 128), follow_requests (bool, false).
Subscribes objectworld/world (latched) and, with follow_requests, demonstration_requests
(latched DemonstrationRequest): the next demonstrations start at the requested cells in turn,
each naming the request_id it answers, until the next request. Publishes demonstrations (lirl_interfaces/
Demonstration, RELIABLE KeepLast(1000)) and demonstrations/path (nav_msgs/Path).

Sampling is the core's sample_demonstrations on the received world's true reward, in blocks
(one soft-Bellman solve per block, not per demonstration). A new world, or a new seed,
restarts the sequence: the same world and seed always give the same demonstrations.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any

import numpy as np
from lirl_interfaces.msg import Demonstration as DemonstrationMsg
from lirl_interfaces.msg import DemonstrationRequest as DemonstrationRequestMsg
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

from lirl_ros.core import Demonstration, ObjectWorld, sample_demonstrations
from lirl_ros.core.engine.demos import demonstrator_policy
from lirl_ros.core.io.messages import world_from_msg
from lirl_ros.core.online.follower import RequestFollower
from lirl_ros.core.worlds.limits import MAX_OBJECTWORLD_SIDE
from lirl_ros.nodes import convert, qos
from lirl_ros.nodes.pacing import Paced
from lirl_ros.nodes.params import INT32_MAX, declare, declare_demonstrator, value
from lirl_ros.nodes.runner import preset, run_node
from lirl_ros.nodes.topics import DEMONSTRATIONS_TOPIC, PATH_TOPIC, REQUESTS_TOPIC, WORLD_TOPIC

#: Minimum seconds between two log lines about refused input (a flood logs a line now and then).
LOG_THROTTLE = 5.0

__all__ = ["Demonstrator", "main", "main_expert", "main_inverted"]

#: Demonstrations sampled per soft-Bellman solve.
BLOCK = 32


def parse_label(text: str) -> float | None:
    """The `label` parameter: None (the true proficiency), NaN (unlabelled) or a number in
    [-1, 1]; ValueError otherwise."""
    text = text.strip()
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"label must be '', 'nan' or a number in [-1, 1], got {text!r}") from None
    if not (math.isnan(value) or -1.0 <= value <= 1.0):
        raise ValueError(f"label must lie in [-1, 1] (or be 'nan'), got {value}")
    return value


class Demonstrator(Paced):
    """Publishes `rate` demonstrations a second until `count` (per world) are out."""

    def __init__(
        self, node_name: str = "demonstrator", default_proficiency: float = 1.0, **kwargs: Any
    ) -> None:
        super().__init__(node_name, **kwargs)
        declare_demonstrator(self, default_proficiency, item="demonstration", per="world",
                             rate=5.0, length=8)
        declare(self, "label", "", "the proficiency the messages claim: '' = the true one, a "
                "number in [-1, 1] (a mislabelled demonstrator), 'nan' = unlabelled")
        self._label = parse_label(str(self._param("label")))  # ValueError: the node won't start
        declare(self, "max_world_size", MAX_OBJECTWORLD_SIDE, "largest objectworld side built",
                low=2, high=INT32_MAX, read_only=True)
        declare(self, "follow_requests", False, "start at the cells a learner's "
                "DemonstrationRequest asks for")

        self.world: ObjectWorld | None = None
        self.world_id = ""
        self.frame_id = "map"
        self.published = 0  # in the current world
        self._rng = np.random.default_rng(0)
        self._buffer: deque[Demonstration] = deque()
        self._cached_policy: tuple[tuple[str, float], np.ndarray] | None = None
        self._tick_lock = self._pace_lock = threading.Lock()
        self._demo_pub = self.create_publisher(
            DemonstrationMsg, DEMONSTRATIONS_TOPIC, qos.DEMONSTRATIONS_PUBLISHER
        )
        self._path_pub = self.create_publisher(Path, PATH_TOPIC, qos.VIEWER)
        self.create_subscription(ObjectWorldMsg, WORLD_TOPIC, self._on_world, qos.LATCHED)
        self.requests = RequestFollower()
        self.create_subscription(DemonstrationRequestMsg, REQUESTS_TOPIC, self._on_request,
                                 qos.LATCHED)
        self._make_timer()
        self.add_on_set_parameters_callback(self._check)
        self.add_post_set_parameters_callback(self._apply)

    # ------------------------------------------------------------------ parameters
    def _param(self, name: str) -> Any:
        return value(self, name)

    @property
    def demonstrator_id(self) -> str:
        return str(self._param("id")) or self.get_name()

    @property
    def finished(self) -> bool:
        """True once `count` demonstrations went out in the current world (never if 0)."""
        count = int(self._param("count"))
        return count > 0 and self.published >= count

    def _check(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == "label":
                try:
                    parse_label(str(parameter.value))
                except ValueError as error:
                    return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, parameters: list[Parameter]) -> None:
        if any(p.name == "label" for p in parameters):
            self._label = parse_label(str(self._param("label")))
        names = {p.name for p in parameters}
        if "rate" in names:
            self._make_timer()
        if "seed" in names:
            self._restart()
        elif names & {"proficiency", "length"}:
            self._buffer.clear()  # already sampled with the old values

    # --------------------------------------------------------------------- sampling
    def _restart(self) -> None:
        self._rng = np.random.default_rng(int(self._param("seed")))
        self._buffer.clear()
        self.published = 0

    def _on_world(self, msg: ObjectWorldMsg) -> None:
        if msg.world_id == self.world_id and self.world is not None:
            return
        try:
            world = world_from_msg(msg, int(self._param("max_world_size")))
        except (ValueError, TypeError, MemoryError) as error:
            self.get_logger().error(f"ignoring unusable world {msg.world_id[:64]!r}: {error}",
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        self.world, self.world_id = world, world.world_id
        self.frame_id = msg.header.frame_id or "map"
        self._restart()
        self.get_logger().info(
            f"world {world.world_id}: sampling at proficiency {float(self._param('proficiency')):g}"
        )

    def _on_request(self, msg: DemonstrationRequestMsg) -> None:
        problem = self.requests.receive(msg, self.world_id, None if self.world is None
                                        else self.world.n_states)
        if problem:
            self.get_logger().warning(f"ignoring demonstration request: {problem}",
                                      throttle_duration_sec=LOG_THROTTLE)

    def _policy(self, proficiency: float) -> np.ndarray:
        """The soft policy for this world and proficiency, solved once and kept."""
        key = (self.world_id, proficiency)
        if self._cached_policy is None or self._cached_policy[0] != key:
            policy = demonstrator_policy(self.world.mdp, self.world.true_reward, proficiency)
            self._cached_policy = (key, policy)
        return self._cached_policy[1]

    def _next(self) -> Demonstration:
        if not self._buffer:
            count = int(self._param("count"))
            block = BLOCK if count == 0 else max(1, min(BLOCK, count - self.published))
            proficiency = float(self._param("proficiency"))
            self._buffer.extend(sample_demonstrations(
                self.world.mdp, self.world.true_reward, block, int(self._param("length")),
                proficiency, self._rng, policy=self._policy(proficiency),
            ))
        return self._buffer.popleft()

    def _tick(self) -> None:
        with self._tick_lock:
            if not self._stopped:
                self._publish_next()

    def _publish_next(self) -> None:
        if self.world is None or self.finished:
            return
        request_id = ""
        answer = (self.requests.next_start(self.world_id, self.world.n_states)
                  if self._param("follow_requests") else None)
        if answer is None:
            demo = self._next()
        else:
            request_id, cell = answer
            proficiency = float(self._param("proficiency"))
            start = np.zeros(self.world.n_states)
            start[cell] = 1.0
            demo = sample_demonstrations(
                self.world.mdp, self.world.true_reward, 1, int(self._param("length")),
                proficiency, self._rng, start=start, policy=self._policy(proficiency))[0]
        stamp = self.get_clock().now().to_msg()
        self._demo_pub.publish(convert.demonstration_to_msg(
            demo.states, demo.actions,
            demo.proficiency if self._label is None else self._label,
            self.world_id, self.demonstrator_id,
            self.published, stamp, self.frame_id, request_id,
        ))
        self._path_pub.publish(convert.path_msg(demo.states, self.world.geometry, stamp,
                                               self.frame_id))
        self.published += 1
        if self.finished:
            self.get_logger().info(f"published all {self.published} demonstrations")


def main(args: list[str] | None = None) -> int:
    return run_node(Demonstrator, args)


#: The expert (proficiency 1) and the inverted-reward demonstrator (-1), unless overridden.
main_expert = preset(Demonstrator, "expert_demonstrator", 1.0)
main_inverted = preset(Demonstrator, "inverted_demonstrator", -1.0)
