"""foxglove_bridge against a real Foxglove WebSocket protocol client, on loopback only.

The client (the `websockets` package) speaks subprotocol foxglove.sdk.v1: it reads serverInfo
and advertise (JSON text frames), subscribes by channel id, and decodes the binary MessageData
frames (opcode 0x01, uint32 LE subscription id, uint64 LE log time, then the CDR payload),
which rclpy.serialization.deserialize_message turns back into the ROS message.
"""

from __future__ import annotations

import contextlib
import json
import re
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")
pytest.importorskip("foxglove", reason="needs foxglove-sdk (scripts/bootstrap.sh)")
websockets_client = pytest.importorskip("websockets.sync.client",
                                        reason="needs websockets (scripts/bootstrap.sh)")

import numpy as np  # noqa: E402
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg  # noqa: E402
from lirl_interfaces.msg import RewardGrid  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Path  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from test_nodes_helpers import Spinner, wait_for  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from lirl_ros import cli  # noqa: E402
from lirl_ros.bags.typestore import definition_and_hash  # noqa: E402
from lirl_ros.core import GridGeometry  # noqa: E402
from lirl_ros.nodes import convert, qos  # noqa: E402
from lirl_ros.nodes.foxglove_bridge import FoxgloveBridge, loopback_host, main  # noqa: E402
from lirl_ros.nodes.objectworld_sim import ObjectWorldSim  # noqa: E402
from lirl_ros.nodes.topics import PATH_TOPIC, REWARD_TOPIC  # noqa: E402
from lirl_ros.runs.session import Session, SessionConfig  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01


class FoxgloveClient:
    """A minimal Foxglove WebSocket protocol client: channels, subscriptions, messages."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        assert self.ws.subprotocol == SUBPROTOCOL
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[str, dict[str, Any]] = {}  # topic -> advertised channel
        self.topic_of: dict[int, str] = {}  # subscription id -> topic
        self.messages: list[tuple[str, int, bytes]] = []  # (topic, log time, CDR)
        self._next_id = 1

    def pump(self, timeout: float) -> None:
        """Handle the frames that arrive within `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "serverInfo":
                    self.server_info = message
                elif message["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in message["channels"]})
                elif message["op"] == "unadvertise":
                    gone = set(message["channelIds"])
                    self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}
                continue
            assert frame[0] == MESSAGE_DATA, f"unexpected binary opcode {frame[0]}"
            subscription, log_time = struct.unpack_from("<IQ", frame, 1)
            self.messages.append((self.topic_of[subscription], log_time, bytes(frame[13:])))

    def wait(self, predicate: Callable[[], Any], timeout: float = 10.0) -> Any:
        deadline = time.monotonic() + timeout
        while not (value := predicate()) and time.monotonic() < deadline:
            self.pump(0.05)
        return value

    def subscribe(self, *topics: str) -> None:
        assert self.wait(lambda: all(t in self.channels for t in topics)), (
            f"not advertised: {set(topics) - set(self.channels)}")
        subscriptions = []
        for topic in topics:
            self.topic_of[self._next_id] = topic
            subscriptions.append({"id": self._next_id, "channelId": self.channels[topic]["id"]})
            self._next_id += 1
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def received(self, topic: str, msg_type: type) -> list[Any]:
        return [deserialize_message(data, msg_type) for t, _, data in self.messages if t == topic]



def _connect(stack: contextlib.ExitStack, url: str) -> FoxgloveClient:
    """A client connected to `url` until the stack closes."""
    return FoxgloveClient(stack.enter_context(
        websockets_client.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10)))


def _reward(world: Any, n: int) -> RewardGrid:
    geometry = GridGeometry(world.width, world.height)
    return convert.reward_to_msg(np.full(geometry.n_cells, float(n)), geometry, world.world_id,
                                 "learned", n_demonstrations=n)


def test_loopback_only():
    assert loopback_host("127.0.0.1") == "127.0.0.1"
    assert loopback_host("::1") == "::1"
    assert loopback_host("localhost") == "127.0.0.1"
    for host in ("0.0.0.0", "::", "192.168.1.2", "example.com", ""):
        with pytest.raises(ValueError, match="loopback"):
            loopback_host(host)


def test_a_non_loopback_host_exits_2(capsys, ros_domain_id):
    assert main(["foxglove_bridge", "--ros-args", "-p", "host:=0.0.0.0", "-p", "port:=0"]) == 2
    assert "not a loopback address" in capsys.readouterr().err


def test_bridge_serves_topics_and_latches_for_late_joiners(rclpy_context):
    sim = ObjectWorldSim(context=rclpy_context, parameter_overrides=[
        Parameter("size", value=8), Parameter("seed", value=3)])
    publisher = rclpy.create_node("fake_learner", context=rclpy_context)
    rewards = publisher.create_publisher(RewardGrid, REWARD_TOPIC, qos.LATCHED)
    paths = publisher.create_publisher(Path, PATH_TOPIC, qos.VIEWER)
    drives = publisher.create_publisher(Path, "drives/good", qos.VIEWER)  # a prefix's topic
    bridge = FoxgloveBridge(context=rclpy_context, parameter_overrides=[
        Parameter("port", value=0), Parameter("discovery_period", value=0.1)])
    world = convert.world_to_msg(sim.world)
    try:
        with contextlib.ExitStack() as clients, Spinner(rclpy_context, sim, publisher, bridge, threads=3):
            rewards.publish(_reward(world, 1))
            assert wait_for(lambda: bridge.message_counts.get("/lirl/reward") == 1
                            and bridge.message_counts.get("/objectworld/world"), 10.0)

            first = _connect(clients, bridge.url)
            assert bridge.url.startswith("ws://127.0.0.1:")
            first.subscribe("/objectworld/world", "/lirl/reward", "/demonstrations/path")
            assert first.server_info is not None
            channel = first.channels["/objectworld/world"]
            assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
            assert channel["schemaName"] == "lirl_interfaces/msg/ObjectWorld"
            assert channel["schema"] == definition_and_hash("lirl_interfaces/msg/ObjectWorld")[0]
            assert first.channels["/objectworld/markers"]["schemaName"] == (
                "visualization_msgs/msg/MarkerArray")
            # latched before the client came: the world and the reward arrive on subscribing
            assert first.wait(lambda: first.received("/objectworld/world", ObjectWorldMsg)
                              and first.received("/lirl/reward", RewardGrid))
            got = first.received("/objectworld/world", ObjectWorldMsg)[-1]
            assert got.world_id == sim.world_id and (got.width, got.seed) == (8, 3)
            assert [o.x for o in got.objects] == [o.x for o in world.objects]
            assert first.received("/lirl/reward", RewardGrid)[-1].n_demonstrations == 1

            # live messages, latched or not
            path = convert.path_msg(np.array([0, 1, 9]), GridGeometry(8, 8))
            paths.publish(path)
            rewards.publish(_reward(world, 2))
            assert first.wait(lambda: first.received("/demonstrations/path", Path)
                              and len(first.received("/lirl/reward", RewardGrid)) >= 2)
            poses = first.received("/demonstrations/path", Path)[-1].poses
            assert [(p.pose.position.x, p.pose.position.y) for p in poses] == [
                (0.5, 0.5), (1.5, 0.5), (1.5, 1.5)]
            assert first.received("/lirl/reward", RewardGrid)[-1].n_demonstrations == 2

            # a topic under a listed prefix is found in the graph and advertised
            assert first.wait(lambda: "/drives/good" in first.channels)
            assert first.channels["/drives/good"]["schemaName"] == "nav_msgs/msg/Path"
            first.subscribe("/drives/good")
            drives.publish(path)
            assert first.wait(lambda: first.received("/drives/good", Path))

            # a late joiner gets the latched world and the last reward, not the first one
            late = _connect(clients, bridge.url)
            late.subscribe("/objectworld/world", "/lirl/reward", "/demonstrations/path")
            assert late.wait(lambda: late.received("/objectworld/world", ObjectWorldMsg)
                             and late.received("/lirl/reward", RewardGrid))
            late.pump(0.5)
            assert late.received("/objectworld/world", ObjectWorldMsg)[0].world_id == sim.world_id
            assert [r.n_demonstrations for r in late.received("/lirl/reward", RewardGrid)] == [2]
            assert late.received("/demonstrations/path", Path) == []  # not latched: not re-sent
    finally:
        bridge.destroy_node()
    with pytest.raises(OSError), contextlib.ExitStack() as stack:  # stopped with the node
        _connect(stack, bridge.url)


def test_session_serves_its_topics_to_a_late_client(ros_domain_id):
    config = SessionConfig(size=8, demos=16, rate=40.0, options="scheme=single", refit_every_n=8,
                           domain_id=ros_domain_id, foxglove_port=0)
    with Session(config) as session, contextlib.ExitStack() as stack:
        assert session.foxglove is not None and session.foxglove in session.extra_nodes
        runner = threading.Thread(target=session.run, args=(lambda *a: None,), daemon=True)
        runner.start()
        # a client that comes while the session runs: the world was published before it
        assert wait_for(lambda: session.foxglove.message_counts.get("/objectworld/world"), 10.0)
        client = _connect(stack, session.foxglove.url)
        client.subscribe("/objectworld/world", "/objectworld/markers", "/lirl/reward_map")
        assert client.wait(lambda: client.received("/lirl/reward_map", OccupancyGrid), 60.0)
        runner.join(120.0)
        assert not runner.is_alive()
        world = client.received("/objectworld/world", ObjectWorldMsg)[0]
        assert world.world_id == session.sim.world_id
        assert client.received("/objectworld/markers", MarkerArray)[0].markers
        grid = client.received("/lirl/reward_map", OccupancyGrid)[-1]
        assert (grid.info.width, grid.info.height) == (8, 8)


def test_session_command_prints_where_to_connect(ros_domain_id, tmp_path, capsys):
    assert cli.main(["session", "--foxglove", "70000"]) == 2
    assert "--foxglove port must lie in 0..65535" in capsys.readouterr().err
    code = cli.main(["session", "--size", "8", "--demos", "8", "--rate", "40", "--option",
                     "scheme=single", "--domain-id", str(ros_domain_id), "--no-record",
                     "--out", str(tmp_path / "out"), "--foxglove", "0"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    line = next(x for x in captured.err.splitlines() if x.startswith("Foxglove:"))
    assert re.fullmatch(r"Foxglove: open ws://127\.0\.0\.1:\d+ in the Foxglove app "
                        r"\(Open connection -> Foxglove WebSocket\)", line), line
