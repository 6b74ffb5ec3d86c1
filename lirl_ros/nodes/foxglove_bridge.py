"""foxglove_bridge: serves the package's topics to the Foxglove app over a loopback WebSocket.

A live view without RViz: the Foxglove app connects to ``ws://127.0.0.1:PORT`` (Open connection
-> Foxglove WebSocket) and draws the map, the reward map, the paths and the markers natively.
Built on the foxglove-sdk package. Its WebSocket server accepts only the subprotocol
``foxglove.sdk.v1`` (and ``foxglove.sdk.v1.1`` in the pinned 0.30.3); a client that offers only
the older name ``foxglove.websocket.v1`` gets HTTP 400, and start_server has no option to accept
it. So the current Foxglove app connects (as it does to the official SDK-based foxglove_bridge),
while releases that know only ``foxglove.websocket.v1`` (older Foxglove Studio and Lichtblick
releases) cannot. The node is named ``lirl_foxglove_bridge`` so that it never takes the name of
the official ``foxglove_bridge`` node beside it.

Channels: each topic becomes one channel (message encoding "cdr", a "ros2msg" schema: the
concatenated .msg definition as rosbag2 stores it, payloads the raw CDR bytes of rclpy raw
subscriptions, never decoded) when its first message arrives, so a client sees only topics with
data (an objectworld session advertises no map channels, a map session no objectworld ones).
That first message reaches no client then (none can subscribe to a channel not yet
advertised) unless the topic is latched: a latched topic's last message is sent on subscribing.

Services (capability "services"): the learner's ``~/refit``, ``~/save`` and ``~/reset`` are
offered to the app (its Service Call panel) under their ROS names, e.g. ``/learner/refit``,
once they appear in the ROS graph with their expected types (std_srvs/srv/Trigger,
lirl_interfaces/srv/SaveReward). A call's CDR request is forwarded through an rclpy client and
the learner's CDR response comes back; a learner that is gone, does not answer within
service_timeout, or a request that does not decode is answered with a service call failure
that says so, and so is a call beyond MAX_CALLS_IN_FLIGHT calls already waiting.

Parameters (read-only):
  port (int, 8765; 0 = any free port, see FoxgloveBridge.port): the WebSocket port.
  host (string, "127.0.0.1"): a loopback address; anything else is refused.
  topics (string[], DEFAULT_TOPICS): the topics to serve. Relative names resolve in the node's
      namespace; a name ending in "/" serves the topic of that name and every topic under
      it (drives, drives/good) as they appear in the ROS graph. The package's own topics are
      subscribed at once with their known type and QoS; other names when they show up (type
      and QoS from their publishers).
  discovery_period (double, 0.5 s): how often to look for topics and services not yet served.
  learner (string, "learner"): the node whose services are offered, resolved in the bridge's
      namespace ('' = offer none).
  service_timeout (double, 120 s): how long a forwarded call may wait for the learner's
      answer (a refit answers when its fit is done).

Latching: the SDK does not latch, so a client subscribing after the world was published would
never see it. For latched topics (the package's TRANSIENT_LOCAL ones, and any topic whose
publishers are all TRANSIENT_LOCAL) the bridge keeps the last message and logs it again, with
its original log time, whenever a client subscribes to the channel. The SDK's Python Client
exposes no sink id to address one client, so clients already subscribed receive that message
a second time: harmless for state topics (the same world, drawn again).
"""

from __future__ import annotations

import functools
import ipaddress
import re
import threading
import time
from collections.abc import Sequence
from typing import Any

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import (
    Capability,
    MessageSchema,
    Service,
    ServiceRequest,
    ServiceSchema,
)
from lirl_interfaces.srv import SaveReward
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_srvs.srv import Trigger

from lirl_ros.bags.typestore import definition_and_hash, installed_dirs
from lirl_ros.nodes.params import declare
from lirl_ros.nodes.recorder import KNOWN_TOPICS, message_class
from lirl_ros.nodes.runner import run_node
from lirl_ros.nodes.topics import (
    COSTMAP_TOPIC,
    MAP_LAYER_PREFIX,
    MAP_TOPIC,
    MAP_TRUE_REWARD_TOPIC,
    MARKERS_TOPIC,
    PATH_TOPIC,
    REWARD_MAP_TOPIC,
    REWARD_TOPIC,
    STATUS_TOPIC,
    TRUE_REWARD_TOPIC,
    WORLD_TOPIC,
)

__all__ = ["DEFAULT_PORT", "DEFAULT_TOPICS", "LEARNER_SERVICES", "MAX_CALLS_IN_FLIGHT", "NODE_NAME",
           "FoxgloveBridge", "loopback_host", "main", "service_definitions"]

DEFAULT_PORT = 8765
#: Not "foxglove_bridge": that is the official ROS bridge's node name.
NODE_NAME = "lirl_foxglove_bridge"
#: The viewer and state topics of both worlds; names ending in "/" are prefixes.
DEFAULT_TOPICS = [
    WORLD_TOPIC,
    MARKERS_TOPIC,
    TRUE_REWARD_TOPIC,
    REWARD_TOPIC,
    REWARD_MAP_TOPIC,
    COSTMAP_TOPIC,
    STATUS_TOPIC,
    PATH_TOPIC,
    MAP_TOPIC,
    MAP_TRUE_REWARD_TOPIC,  # the map simulator's truth, as TRUE_REWARD_TOPIC is objectworld's
    MAP_LAYER_PREFIX,
    "drives/",  # nodes.driver.DRIVES_TOPIC and its per-driver names (drives/good)
]
#: The learner's services offered to the app: name under the learner -> (type, class).
LEARNER_SERVICES: dict[str, tuple[str, Any]] = {
    "refit": ("std_srvs/srv/Trigger", Trigger),
    "save": ("lirl_interfaces/srv/SaveReward", SaveReward),
    "reset": ("std_srvs/srv/Trigger", Trigger),
}
#: How long a call waits for the learner's service to show before it is answered "not there".
SERVICE_WAIT = 1.0
#: Calls that may wait for the learner at once (each holds an SDK thread up to service_timeout);
#: one more is answered with a failure at once.
MAX_CALLS_IN_FLIGHT = 8
#: Requests and answers travel as CDR, as the topics do (the SDK refuses a call in another).
_SERVICE_ENCODING = "cdr"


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


def service_definitions(srv_type: str) -> tuple[str, str]:
    """The request and response definitions (ros2msg) of 'pkg/srv/Name', from its installed
    .srv file (the venv's share/, then AMENT_PREFIX_PATH), as the official bridge sends them:
    the app encodes a request from one and decodes the answer with the other. LookupError if
    no .srv file is found."""
    package, _, name = srv_type.split("/")
    candidates = [directory / f"{name}.srv" for directory in installed_dirs(package, "srv")]
    for path in candidates:
        if path.is_file():
            parts = re.split(r"^---[ \t]*$", path.read_text(encoding="utf-8"), maxsplit=1,
                             flags=re.MULTILINE)
            if len(parts) == 2:
                return parts[0].strip("\n"), parts[1].strip("\n")
    raise LookupError(f"no .srv file for {srv_type} in {', '.join(str(c) for c in candidates)}")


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
    """Raw subscriptions to foxglove Channels, and the learner's services, on a loopback
    WebSocket server."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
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
                                   "topics and services not yet served", low=0.01, high=60.0,
                                   read_only=True)
        learner = declare(self, "learner", "learner", "the node whose ~/refit, ~/save and "
                          "~/reset are offered to the app ('' = none)", read_only=True)
        self.service_timeout = float(declare(
            self, "service_timeout", 120.0, "seconds a forwarded service call waits for the "
            "learner's answer", low=0.1, high=86400.0, read_only=True))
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
        self._schemas: dict[str, Schema] = {}  # topic -> its schema, for its channel
        self._channels: dict[str, Channel] = {}  # made on each topic's first message
        self._topic_of: dict[int, str] = {}  # foxglove channel id -> topic
        self._latched: set[str] = set()
        self._last: dict[str, tuple[bytes, int]] = {}  # latched topic -> (CDR, log time)
        self._raw_subs: dict[str, Any] = {}
        self.message_counts: dict[str, int] = {}
        self._wanted_services = self._learner_services(str(learner))
        self._service_clients: dict[str, tuple[Any, Any]] = {}  # name -> (client, srv class)
        self.offered_services: list[str] = []
        self._waiting: set[threading.Event] = set()  # calls waiting for the learner

        # A context of its own: channels of other bridges (or sinks) in the process stay apart.
        self._fox_context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name=f"lirl_ros {self.get_name()}", host=self.host, port=int(port),
                capabilities=[Capability.Services], server_listener=_Listener(self),
                context=self._fox_context)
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
            + (f"; services {', '.join(self._wanted_services)} once they appear"
               if self._wanted_services else "")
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
        """One raw subscription, its channel made on the first message; False (logged) if the
        type is unavailable."""
        try:
            cls = message_class(msgtype)
            definition, _ = definition_and_hash(msgtype)
        except Exception as error:  # noqa: BLE001 - import, parse or unknown-type errors alike
            self.get_logger().error(f"cannot serve {topic}: type {msgtype} unavailable ({error})")
            self._raw_subs[topic] = None  # do not try again
            return False
        with self._lock:
            self._schemas[topic] = Schema(name=msgtype, encoding="ros2msg",
                                          data=definition.encode())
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
        """Serve listed topics (and topics under listed prefixes) that have publishers now,
        and offer the learner's services that have appeared."""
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
        if len(self._service_clients) < len(self._wanted_services):
            self._offer_services()

    # ----------------------------------------------------------------------- messages
    def _on_message(self, topic: str, data: bytes) -> None:
        """Log one message, advertising its channel first if it is the topic's first; keep it
        if the topic is latched (under the lock, so a client's subscription never gets an older
        message after a newer one)."""
        stamp = time.time_ns()
        with self._lock:
            if self._closed:
                return
            channel = self._channels.get(topic)
            if channel is None:
                channel = Channel(topic, message_encoding="cdr", context=self._fox_context,
                                  schema=self._schemas[topic])
                self._channels[topic] = channel
                self._topic_of[channel.id()] = topic
            self.message_counts[topic] = self.message_counts.get(topic, 0) + 1
            if topic in self._latched:
                self._last[topic] = (data, stamp)
            channel.log(data, log_time=stamp)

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

    # ----------------------------------------------------------------------- services
    def _learner_services(self, learner: str) -> dict[str, tuple[str, Any, ServiceSchema]]:
        """The learner's services to offer: resolved name -> (type, class, schema for the
        app); none when `learner` is '' or a service's .srv definition is not installed."""
        if not learner:
            return {}
        wanted = {}
        for suffix, (srv_type, cls) in LEARNER_SERVICES.items():
            try:
                name = self.resolve_service_name(f"{learner.rstrip('/')}/{suffix}")
            except Exception as error:  # noqa: BLE001 - rclpy raises its own name errors
                raise ValueError(f"learner {learner!r} is no valid node name: {error}") from error
            try:
                request, response = service_definitions(srv_type)
            except LookupError as error:
                self.get_logger().error(f"cannot offer {name}: {error}")
                continue
            wanted[name] = (srv_type, cls, ServiceSchema(
                srv_type,
                request=MessageSchema(encoding=_SERVICE_ENCODING, schema=Schema(
                    name=f"{srv_type}_Request", encoding="ros2msg", data=request.encode())),
                response=MessageSchema(encoding=_SERVICE_ENCODING, schema=Schema(
                    name=f"{srv_type}_Response", encoding="ros2msg", data=response.encode()))))
        return wanted

    def _offer_services(self) -> None:
        """Offer each wanted service once the ROS graph has it with its type (kept offered if
        the learner goes: a call then says it is not there, and a restarted learner is found)."""
        present = dict(self.get_service_names_and_types())
        for name, (srv_type, cls, schema) in list(self._wanted_services.items()):
            # a name the graph lists may have clients only: wait for a server
            if (name in self._service_clients or srv_type not in present.get(name, [])
                    or not self.count_services(name)):
                continue
            client = self.create_client(cls, name)
            self._service_clients[name] = (client, cls)  # before the first call can come
            try:
                self._server.add_services([Service(
                    name, schema=schema, handler=functools.partial(self._forward, name))])
            except Exception as error:  # noqa: BLE001 - the SDK raises its own error types
                self.get_logger().error(f"cannot offer {name} to the app: {error}")
                self._wanted_services.pop(name)  # not again
                del self._service_clients[name]
                self.destroy_client(client)
                continue
            self.offered_services.append(name)
            self.get_logger().info(f"offering {name} ({srv_type}) to the app")

    def _forward(self, name: str, request: ServiceRequest) -> bytes:
        """One call from the app, in an SDK thread: the CDR request to the learner's service,
        its CDR response back. An exception is what the app is told (a service call failure
        with its message)."""
        client, cls = self._service_clients[name]
        ros_request = self._decode_request(name, cls, request.payload)
        done = threading.Event()
        with self._lock:
            if self._closed:
                raise RuntimeError("the bridge is shutting down")
            if len(self._waiting) >= MAX_CALLS_IN_FLIGHT:
                raise RuntimeError(f"{MAX_CALLS_IN_FLIGHT} calls are waiting for the learner "
                                   "already; call again when one is answered")
            self._waiting.add(done)
        try:
            if not client.wait_for_service(timeout_sec=SERVICE_WAIT):
                raise RuntimeError(f"{name} is not available: is the learner running?")
            future = client.call_async(ros_request)
            future.add_done_callback(lambda _: done.set())
            deadline = time.monotonic() + self.service_timeout
            while not future.done() and not self._closed and time.monotonic() < deadline:
                done.wait(min(0.1, max(0.0, deadline - time.monotonic())))
        finally:
            with self._lock:
                self._waiting.discard(done)
        if not future.done():
            client.remove_pending_request(future)
            if self._closed:
                raise RuntimeError("the bridge is shutting down")
            raise RuntimeError(f"no answer from {name} within {self.service_timeout:g} s")
        if (error := future.exception()) is not None:
            raise RuntimeError(f"{name} failed: {error}")
        return serialize_message(future.result())

    @staticmethod
    def _decode_request(name: str, cls: Any, payload: bytes) -> Any:
        """The ROS request from its CDR; a request without fields (Trigger) needs none, so
        whatever an app sends for it (an encapsulation header, or nothing) is accepted."""
        if not cls.Request.get_fields_and_field_types():
            return cls.Request()
        try:
            return deserialize_message(bytes(payload), cls.Request)
        except Exception as error:  # noqa: BLE001 - rclpy raises RMWError and others
            raise ValueError(f"the request for {name} is no CDR {cls.__name__} request "
                             f"({len(payload)} bytes): {error}") from error

    # ----------------------------------------------------------------------- shutdown
    def close(self) -> None:
        """Stop the server, close the channels and wake waiting calls; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            channels = list(self._channels.values())
            waiting = list(self._waiting)
        for done in waiting:
            done.set()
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
