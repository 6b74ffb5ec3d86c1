"""recorder: writes topics to a rosbag2/MCAP bag as serialized CDR, keeping each topic's QoS.

Parameters (read-only):
  topics (string[], the session's topics): what to record. The package's own topics are
      subscribed at once with their known type and QoS; any other name is subscribed when it
      shows up in the ROS graph (type and QoS taken from its publishers).
  output (string, "" = bags/session-<UTC time>): the bag directory to create; never
      overwritten.
  flush_interval (double, 1.0 s): pending messages are written out as complete MCAP chunks at
      least this often, so a SIGKILL loses at most this long (lirl bag repair recovers the rest).
  fsync (bool, true): also fsync each flush (survives power loss, not only a kill).
  discovery_period (double, 0.5 s): how often to look for listed topics not yet subscribed.

Subscriptions are raw (no deserialisation: the bytes go straight into the bag) and RELIABLE
KEEP_ALL, so a busy recorder slows writers down instead of dropping; latched topics are
subscribed TRANSIENT_LOCAL so the recorder also gets what was published before it started.
Each topic's offered QoS (from its publishers) goes into the bag metadata, which is how replay
knows to publish latched topics latched again. SIGINT/SIGTERM finalise the bag completely.
"""

from __future__ import annotations

import importlib
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription

from lirl_ros.bags import BagWriter, FlushInfo, TopicQos
from lirl_ros.nodes import qos
from lirl_ros.nodes.params import declare
from lirl_ros.nodes.runner import RosInitError, init_rclpy, on_stop_signals
from lirl_ros.nodes.topics import (
    DEMONSTRATIONS_TOPIC,
    MARKERS_TOPIC,
    PATH_TOPIC,
    REWARD_MAP_TOPIC,
    REWARD_TOPIC,
    STATUS_TOPIC,
    TRUE_REWARD_TOPIC,
    WORLD_TOPIC,
)

__all__ = [
    "DEFAULT_TOPICS",
    "KNOWN_TOPICS",
    "Recorder",
    "default_output",
    "main",
    "message_class",
]

#: What `recorder` and `lirl session --record` record unless told otherwise: the inputs and
#: what the learner learned, plus the viewer topics RViz and Foxglove draw natively (the reward
#: as a map, the demonstrations as paths, the objects as markers).
DEFAULT_TOPICS = [
    WORLD_TOPIC,
    TRUE_REWARD_TOPIC,
    DEMONSTRATIONS_TOPIC,
    REWARD_TOPIC,
    STATUS_TOPIC,
    REWARD_MAP_TOPIC,
    PATH_TOPIC,
    MARKERS_TOPIC,
]


#: The package topics with their types and offered QoS (nodes.qos.KNOWN_TOPICS).
KNOWN_TOPICS = qos.KNOWN_TOPICS


def message_class(msgtype: str) -> type:
    """The generated rclpy class of 'pkg/msg/Name'; ImportError/AttributeError if not installed."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def default_output(root: Path | str = "bags") -> Path:
    """bags/session-<UTC time>: a fresh name for each recording."""
    return Path(root) / time.strftime("session-%Y%m%d-%H%M%S", time.gmtime())


def subscription_qos(latched: bool, reliable: bool = True) -> QoSProfile:
    """KEEP_ALL, so a slow recorder never drops; TRANSIENT_LOCAL for latched topics."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        depth=1000,  # ignored with KEEP_ALL
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _offered(profile: QoSProfile, fallback: QoSProfile | None) -> TopicQos:
    """A publisher's offered QoS with what discovery leaves out (history, depth) filled in."""
    history, depth = profile.history, int(profile.depth)
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL) or depth <= 0:
        if fallback is not None and fallback.durability == profile.durability:
            history, depth = fallback.history, int(fallback.depth)
        else:
            latched = profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
            history, depth = HistoryPolicy.KEEP_LAST, 1 if latched else 10
    if history == HistoryPolicy.KEEP_ALL:
        history = HistoryPolicy.KEEP_LAST  # rosbag2 players replay with KeepLast(depth)
    return TopicQos(
        history=history.name.lower(),
        depth=depth,
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        liveliness="automatic",
    )


class Recorder(Node):
    """Raw subscriptions into a BagWriter; topics are added to the bag on their first message."""

    def __init__(self, node_name: str = "recorder", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._closed = True  # until the bag is open: destroy_node must not touch it
        self._raw_subs: dict[str, Subscription] = {}
        topics = declare(self, "topics", list(DEFAULT_TOPICS), "topics to record",
                         read_only=True)
        output = declare(self, "output", "", "bag directory to create ('' = "
                         "bags/session-<UTC time>)", read_only=True)
        flush_interval = declare(self, "flush_interval", 1.0, "seconds between flushes: the "
                                 "most a SIGKILL can lose (0 = only on close)", low=0.0,
                                 high=3600.0, read_only=True)
        fsync = declare(self, "fsync", True, "fsync every flush", read_only=True)
        discovery_period = declare(self, "discovery_period", 0.5, "seconds between looks for "
                                   "listed topics not yet subscribed", low=0.01, high=60.0,
                                   read_only=True)

        # Relative names resolve in this node's namespace; the bag holds the full names.
        topics = [self.resolve_topic_name(str(t)) for t in topics if str(t)]
        if not topics:
            raise ValueError("topics is empty: nothing to record")
        self.topics = list(dict.fromkeys(topics))
        self._known = {self.resolve_topic_name(name): known
                       for name, known in KNOWN_TOPICS.items()}
        output = str(output)
        self.output = Path(output) if output else default_output()
        if self.output.exists():
            raise ValueError(f"output {self.output} exists already; a bag is never overwritten")
        self.output.parent.mkdir(parents=True, exist_ok=True)
        flush_interval = float(flush_interval)

        self._lock = threading.Lock()
        self._added: set[str] = set()
        self._types: dict[str, str] = {}
        self._last_stamp = 0
        self.bag = BagWriter(
            self.output,
            flush_interval=flush_interval or None,
            fsync=bool(fsync),
            custom_data={"recorder": "lirl_ros.nodes.recorder", "topics": " ".join(self.topics)},
            on_flush=self._on_flush,
        ).open()
        self._closed = False

        for topic in self.topics:
            if (known := self._known.get(topic)) is not None:
                latched = known.offered.durability == DurabilityPolicy.TRANSIENT_LOCAL
                self._subscribe(topic, known.msgtype, subscription_qos(latched))
        self._discovery_timer = None
        if set(self.topics) - set(self._raw_subs):
            self._discovery_timer = self.create_timer(float(discovery_period), self._discover)
            self._discover()
        self.get_logger().info(
            f"recording {', '.join(self.topics)} to {self.output} "
            f"(flush every {flush_interval:g} s)"
        )

    # ------------------------------------------------------------------ subscriptions
    def _subscribe(self, topic: str, msgtype: str, profile: QoSProfile) -> bool:
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError, ValueError) as error:
            self.get_logger().error(f"cannot record {topic}: type {msgtype} unavailable ({error})")
            return False

        def callback(data: bytes) -> None:
            self._on_message(topic, data)

        self._types[topic] = msgtype
        self._raw_subs[topic] = self.create_subscription(
            cls, topic, callback, profile, raw=True
        )
        return True

    def _discover(self) -> None:
        """Subscribe to listed topics that appeared, with their publishers' type and QoS."""
        missing = [t for t in self.topics if t not in self._raw_subs]
        if not missing:
            if self._discovery_timer is not None:
                self.destroy_timer(self._discovery_timer)
                self._discovery_timer = None
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in missing:
            types = graph.get(topic)
            if not types:
                continue
            if len(types) > 1:
                self.get_logger().warning(f"{topic} has several types {types}; recording {types[0]}")
            publishers = [p.qos_profile for p in self.get_publishers_info_by_topic(topic)]
            if not publishers:
                continue  # only subscribers so far: wait for a publisher to learn its QoS
            latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
            reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
            if self._subscribe(topic, types[0], subscription_qos(latched, reliable)):
                self.get_logger().info(f"recording {topic} ({types[0]})")

    # ----------------------------------------------------------------------- messages
    def _offered_qos(self, topic: str) -> list[TopicQos]:
        """One profile per publisher now on the topic, as rosbag2 stores it."""
        known = self._known.get(topic)
        fallback = known.offered if known is not None else None
        try:
            infos = self.get_publishers_info_by_topic(topic)
        except Exception:  # noqa: BLE001 - the graph query failing must not lose the message
            infos = []
        profiles = [_offered(i.qos_profile, fallback) for i in infos]
        if not profiles and fallback is not None:
            profiles = [_offered(fallback, None)]
        return profiles

    def _on_message(self, topic: str, data: bytes) -> None:
        """Append one message, stamped with the time its callback ran (strictly increasing).

        Not the middleware's received_timestamp: Fast DDS stamps samples that arrive while a
        match completes out of delivery order, and the bag's order is its timestamps' order.
        """
        with self._lock:
            if self._closed:
                return
            stamp = self._last_stamp = max(time.time_ns(), self._last_stamp + 1)
            if topic not in self._added:
                self.bag.add_topic(topic, self._types[topic], self._offered_qos(topic))
                self._added.add(topic)
            self.bag.write(topic, stamp, data)

    def _on_flush(self, info: FlushInfo) -> None:
        """Runs in the bag's flush thread; the debug line lets tests see what is durable."""
        self.get_logger().debug(f"flushed {info.messages} messages ({info.bytes} bytes)")

    # ------------------------------------------------------------------ introspection
    @property
    def message_count(self) -> int:
        return self.bag.message_count

    # ----------------------------------------------------------------------- shutdown
    def drain(self) -> int:
        """Write what the subscriptions hold but no callback has taken yet; the count.

        A stop request can come while acknowledged messages still wait in the DDS reader
        queues; taking them here (needs a live context) makes a clean stop lose nothing.
        """
        drained = 0
        for topic, subscription in list(self._raw_subs.items()):
            while True:
                try:
                    with subscription.handle:
                        taken = subscription.handle.take_message(
                            subscription.msg_type, subscription.raw)
                except Exception:  # noqa: BLE001 - context gone or handle destroyed: done
                    break
                if taken is None:
                    break
                self._on_message(topic, taken[0])
                drained += 1
        return drained

    def close(self) -> None:
        """Drain the subscriptions, finalise the bag (footer, summary, metadata.yaml); idempotent."""
        if self._closed:
            return
        drained = self.drain() if self.context.ok() else 0
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self.bag.close()
        if drained:
            self.get_logger().debug(f"took {drained} queued messages at the stop")
        counts = ", ".join(f"{t} {n}" for t, n in sorted(self.bag.counts.items())) or "nothing"
        self.get_logger().info(f"closed {self.output}: {counts}")

    def destroy_node(self) -> None:
        """Close the bag first: every exit path of run_node destroys the node."""
        self.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Record until SIGINT/SIGTERM, then drain and finalise; 0, or 2 for bad parameters.

    Unlike run_node, the signals only set a flag: rclpy's own handlers would shut the context
    down first, and messages still queued in the readers could then no longer be taken.
    """
    stop = threading.Event()
    try:
        initialized = init_rclpy(args=list(args) if args is not None else None,
                                 signal_handler_options=SignalHandlerOptions.NO)
    except RosInitError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    with on_stop_signals(stop.set), initialized:
        context = rclpy.get_default_context()
        try:
            node = Recorder()
        except (ParameterException, ValueError, OSError) as error:  # OSError: output unusable
            print(f"error: {error}", file=sys.stderr)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            while not stop.is_set() and context.ok():
                executor.spin_once(timeout_sec=0.1)
        except (ExternalShutdownException, KeyboardInterrupt):
            pass
        finally:
            node.destroy_node()  # drains and closes the bag while the context lives
            executor.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
