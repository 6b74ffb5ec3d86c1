"""foxglove_bridge: serves the package's topics to the Foxglove app over a loopback WebSocket.

A live view without RViz: the Foxglove app connects to ``ws://127.0.0.1:PORT`` (Open connection
-> Foxglove WebSocket) and draws the map, the reward map, the paths and the markers natively.
Built on the foxglove-sdk package (its WebSocket server speaks the Foxglove WebSocket protocol,
subprotocols foxglove.sdk.v1 and foxglove.websocket.v1); each topic is one channel with
message encoding "cdr" and a "ros2msg" schema (the concatenated .msg definition as rosbag2
stores it), and the payloads are the raw CDR bytes of rclpy raw subscriptions, never decoded.

Parameters (read-only):
  port (int, 8765; 0 = any free port, see FoxgloveBridge.port): the WebSocket port.
  host (string, "127.0.0.1"): a loopback address; anything else is refused.
  topics (string[], DEFAULT_TOPICS): the topics to serve. Relative names resolve in the node's
      namespace; a name ending in "/" serves the topic of that name and every topic under
      it (drives, drives/good) as they appear in the ROS graph. The package's own topics are subscribed at once with
      their known type and QoS; other names when they show up (type and QoS from their
      publishers).
  discovery_period (double, 0.5 s): how often to look for topics not yet served.

Latching: the SDK does not latch, so a client subscribing after the world was published would
never see it. For latched topics (the package's TRANSIENT_LOCAL ones, and any topic whose
publishers are all TRANSIENT_LOCAL) the bridge keeps the last message and logs it again, with
its original log time, whenever a client subscribes to the channel. The SDK's Python Client
exposes no sink id to address one client, so clients already subscribed receive that message
a second time: harmless for state topics (the same world, drawn again).
"""

from __future__ import annotations

import ipaddress
import threading
import time
from collections.abc import Sequence
from typing import Any

import foxglove
from foxglove import Channel, Schema
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from lirl_ros.bags.typestore import definition_and_hash
from lirl_ros.nodes.params import declare
from lirl_ros.nodes.recorder import KNOWN_TOPICS, message_class
from lirl_ros.nodes.runner import run_node
from lirl_ros.nodes.topics import (
    MAP_LAYER_PREFIX,
    MAP_TOPIC,
    MARKERS_TOPIC,
    PATH_TOPIC,
    REWARD_MAP_TOPIC,
    REWARD_TOPIC,
    STATUS_TOPIC,
    TRUE_REWARD_TOPIC,
    WORLD_TOPIC,
)

__all__ = ["DEFAULT_PORT", "DEFAULT_TOPICS", "FoxgloveBridge", "loopback_host", "main"]

DEFAULT_PORT = 8765
#: The viewer and state topics of both worlds; names ending in "/" are prefixes.
DEFAULT_TOPICS = [
    WORLD_TOPIC,
    MARKERS_TOPIC,
    TRUE_REWARD_TOPIC,
    REWARD_TOPIC,
    REWARD_MAP_TOPIC,
    STATUS_TOPIC,
    PATH_TOPIC,
    MAP_TOPIC,
    MAP_LAYER_PREFIX,
    "drives/",  # nodes.driver.DRIVES_TOPIC and its per-driver names (drives/good)
]


def loopback_host(host: str) -> str:
    """`host` if it is a loopback address ("localhost" means 127.0.0.1); else ValueError."""
    if host == "localhost":
        return "127.0.0.1"
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        address = None
    if address is None or not address.is_loopback:
        raise ValueError(f"host {host!r} is not a loopback address: the Foxglove bridge serves "
                         "on loopback only (127.0.0.1 or ::1)")
    return host


def _subscription_qos(latched: bool, reliable: bool = True) -> QoSProfile:
    """A viewer's side: the last message of a latched topic, a short queue otherwise."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1 if latched else 10,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class _Listener:
    """The SDK's ServerListener: re-sends latched messages when a client subscribes."""

    def __init__(self, bridge: FoxgloveBridge) -> None:
        self._bridge = bridge

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._bridge._on_client_subscribe(int(channel.id))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        return None


class FoxgloveBridge(Node):
    """Raw subscriptions to foxglove Channels on a loopback WebSocket server."""

    def __init__(self, node_name: str = "foxglove_bridge", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._server: Any = None  # until started: destroy_node must not touch it
        self._lock = threading.Lock()
        self._closed = False
        port = declare(self, "port", DEFAULT_PORT, "WebSocket port (0 = any free port)",
                       low=0, high=65535, read_only=True)
        host = declare(self, "host", "127.0.0.1", "address to serve on (loopback only)",
                       read_only=True)
        topics = declare(self, "topics", list(DEFAULT_TOPICS), "topics to serve; a name "
                         "ending in '/' serves every topic under it", read_only=True)
        discovery_period = declare(self, "discovery_period", 0.5, "seconds between looks for "
                                   "topics not yet served", low=0.01, high=60.0, read_only=True)
        self.host = loopback_host(str(host))
        names = [str(t) for t in topics if str(t)]
        if not names:
            raise ValueError("topics is empty: nothing to serve")
        self.prefixes = [self.resolve_topic_name(n.rstrip("/")) + "/" for n in names
                         if n.endswith("/")]
        self.topics = list(dict.fromkeys(self.resolve_topic_name(n) for n in names
                                         if not n.endswith("/")))
        self._known = {self.resolve_topic_name(name): known
                       for name, known in KNOWN_TOPICS.items()}
        self._channels: dict[str, Channel] = {}
        self._topic_of: dict[int, str] = {}  # foxglove channel id -> topic
        self._latched: set[str] = set()
        self._last: dict[str, tuple[bytes, int]] = {}  # latched topic -> (CDR, log time)
        self._raw_subs: dict[str, Any] = {}
        self.message_counts: dict[str, int] = {}

        # A context of its own: channels of other bridges (or sinks) in the process stay apart.
        self._fox_context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name="lirl_ros foxglove_bridge", host=self.host, port=int(port),
                server_listener=_Listener(self), context=self._fox_context)
        except Exception as error:  # noqa: BLE001 - the SDK raises its own error types
            raise ValueError(f"cannot serve on {self.host}:{port}: {error}") from error
        self.port = int(self._server.port)

        for topic in self.topics:
            if (known := self._known.get(topic)) is not None:
                latched = known.offered.durability == DurabilityPolicy.TRANSIENT_LOCAL
                self._serve(topic, known.msgtype, latched)
        self._discovery_timer = self.create_timer(float(discovery_period), self._discover)
        self._discover()
        self.get_logger().info(
            f"Foxglove WebSocket on ws://{self.url_host}:{self.port}: "
            f"{', '.join(self.topics + [p + '*' for p in self.prefixes])}"
        )

    @property
    def url_host(self) -> str:
        """The host as it goes into a ws:// URL (IPv6 in brackets)."""
        return f"[{self.host}]" if ":" in self.host else self.host

    @property
    def url(self) -> str:
        return f"ws://{self.url_host}:{self.port}"

    # ------------------------------------------------------------------ subscriptions
    def _serve(self, topic: str, msgtype: str, latched: bool, reliable: bool = True) -> bool:
        """One channel and one raw subscription; False (logged) if the type is unavailable."""
        try:
            cls = message_class(msgtype)
            definition, _ = definition_and_hash(msgtype)
        except Exception as error:  # noqa: BLE001 - import, parse or unknown-type errors alike
            self.get_logger().error(f"cannot serve {topic}: type {msgtype} unavailable ({error})")
            self._raw_subs[topic] = None  # do not try again
            return False
        channel = Channel(topic, message_encoding="cdr", context=self._fox_context,
                          schema=Schema(name=msgtype, encoding="ros2msg",
                                        data=definition.encode()))
        with self._lock:
            self._channels[topic] = channel
            self._topic_of[channel.id()] = topic
            if latched:
                self._latched.add(topic)

        def callback(data: bytes) -> None:
            self._on_message(topic, data)

        self._raw_subs[topic] = self.create_subscription(
            cls, topic, callback, _subscription_qos(latched, reliable), raw=True)
        return True

    def _wanted(self, topic: str) -> bool:
        return topic in self.topics or any(topic.startswith(p) or topic == p[:-1]
                                           for p in self.prefixes)

    def _discover(self) -> None:
        """Serve listed topics (and topics under listed prefixes) that have publishers now."""
        graph = self.get_topic_names_and_types()
        for topic, types in graph:
            if topic in self._raw_subs or not self._wanted(topic) or not types:
                continue
            if (known := self._known.get(topic)) is not None:
                latched = known.offered.durability == DurabilityPolicy.TRANSIENT_LOCAL
                self._serve(topic, known.msgtype, latched)
                continue
            publishers = [p.qos_profile for p in self.get_publishers_info_by_topic(topic)]
            if not publishers:
                continue  # only subscribers so far: wait for a publisher to learn its QoS
            latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
            reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
            if self._serve(topic, types[0], latched, reliable):
                self.get_logger().info(f"serving {topic} ({types[0]})")

    # ----------------------------------------------------------------------- messages
    def _on_message(self, topic: str, data: bytes) -> None:
        """Log one message; keep it if the topic is latched (under the lock, so a client's
        subscription never gets an older message after a newer one)."""
        stamp = time.time_ns()
        with self._lock:
            if self._closed:
                return
            self.message_counts[topic] = self.message_counts.get(topic, 0) + 1
            if topic in self._latched:
                self._last[topic] = (data, stamp)
            self._channels[topic].log(data, log_time=stamp)

    def _on_client_subscribe(self, channel_id: int) -> None:
        """A client subscribed (the SDK calls this after adding the subscription): log the
        latched topic's last message again."""
        with self._lock:
            if self._closed:
                return
            topic = self._topic_of.get(channel_id)
            last = self._last.get(topic) if topic is not None else None
            if last is not None:
                self._channels[topic].log(last[0], log_time=last[1])

    # ----------------------------------------------------------------------- shutdown
    def close(self) -> None:
        """Stop the server and close the channels; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            channels = list(self._channels.values())
        if self._server is not None:
            self._server.stop()
        for channel in channels:
            channel.close()

    def destroy_node(self) -> None:
        """Stop the server first: every exit path of run_node destroys the node."""
        self.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    return run_node(FoxgloveBridge, args)
