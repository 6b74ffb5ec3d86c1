"""foxglove_bridge against a real Foxglove WebSocket protocol client, on loopback only.

The client (the `websockets` package) speaks subprotocol foxglove.sdk.v1: it reads serverInfo,
advertise and advertiseServices (JSON text frames), subscribes by channel id, decodes the binary
MessageData frames (opcode 0x01, uint32 LE subscription id, uint64 LE log time, then the CDR
payload), which rclpy.serialization.deserialize_message turns back into the ROS message, and
calls services (ServiceCallRequest, opcode 0x02: uint32 LE service id, call id and encoding
length, the encoding, the CDR request; answered by ServiceCallResponse, opcode 0x03, the same
layout, or a serviceCallFailure text frame).
"""

from __future__ import annotations

import contextlib
import json
import os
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
InvalidStatus = pytest.importorskip("websockets.exceptions").InvalidStatus
ConnectionClosed = pytest.importorskip("websockets.exceptions").ConnectionClosed

import numpy as np  # noqa: E402
from lirl_interfaces.msg import Demonstration as DemonstrationMsg  # noqa: E402
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg  # noqa: E402
from lirl_interfaces.msg import RewardGrid  # noqa: E402
from lirl_interfaces.srv import SaveReward  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Path  # noqa: E402
from rclpy.callback_groups import ReentrantCallbackGroup  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rclpy.task import Future  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from test_nodes_helpers import Spinner, wait_for  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from lirl_ros import cli  # noqa: E402
from lirl_ros.bags.typestore import definition_and_hash  # noqa: E402
from lirl_ros.core import GridGeometry, ObjectWorld, sample_demonstrations  # noqa: E402
from lirl_ros.nodes import convert, qos  # noqa: E402
from lirl_ros.nodes.foxglove_bridge import (  # noqa: E402
    MAX_CALLS_IN_FLIGHT,
    FoxgloveBridge,
    loopback_host,
    main,
    service_definitions,
)
from lirl_ros.nodes.learner import Learner  # noqa: E402
from lirl_ros.nodes.objectworld_sim import ObjectWorldSim  # noqa: E402
from lirl_ros.nodes.topics import (  # noqa: E402
    DEMONSTRATIONS_TOPIC,
    MAP_TOPIC,
    MAP_TRUE_REWARD_TOPIC,
    PATH_TOPIC,
    REWARD_TOPIC,
    WORLD_TOPIC,
)
from lirl_ros.runs.session import Session, SessionConfig  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"
#: What clients that predate the SDK (older Foxglove Studio and Lichtblick releases) offer.
LEGACY_SUBPROTOCOL = "foxglove.websocket.v1"
MESSAGE_DATA = 0x01
SERVICE_CALL_REQUEST = 0x02
SERVICE_CALL_RESPONSE = 0x03


class FoxgloveClient:
    """A minimal Foxglove WebSocket protocol client: channels, subscriptions, messages."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        assert self.ws.subprotocol == SUBPROTOCOL
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[str, dict[str, Any]] = {}  # topic -> advertised channel
        self.topic_of: dict[int, str] = {}  # subscription id -> topic
        self.messages: list[tuple[str, int, bytes]] = []  # (topic, log time, CDR)
        self.services: dict[str, dict[str, Any]] = {}  # name -> advertised service
        self.answers: dict[int, tuple[str, Any]] = {}  # call id -> ("response", (encoding,
        # payload)) or ("failure", message)
        self._next_id = 1
        self._next_call = 1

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
                elif message["op"] == "advertiseServices":
                    self.services.update({s["name"]: s for s in message["services"]})
                elif message["op"] == "serviceCallFailure":
                    self.answers[message["callId"]] = ("failure", message["message"])
                continue
            if frame[0] == SERVICE_CALL_RESPONSE:
                _, call_id, length = struct.unpack_from("<III", frame, 1)
                encoding = bytes(frame[13:13 + length]).decode()
                self.answers[call_id] = ("response", (encoding, bytes(frame[13 + length:])))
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

    def call(self, name: str, payload: bytes, encoding: str = "cdr",
             timeout: float = 60.0) -> tuple[str, Any]:
        """Call an advertised service; ("response", (encoding, payload)) or ("failure", text)."""
        assert self.wait(lambda: name in self.services), f"service not advertised: {name}"
        call_id, self._next_call = self._next_call, self._next_call + 1
        header = struct.pack("<BIII", SERVICE_CALL_REQUEST, self.services[name]["id"], call_id,
                             len(encoding))
        self.ws.send(header + encoding.encode() + payload)
        assert self.wait(lambda: call_id in self.answers, timeout), f"{name}: no answer"
        return self.answers[call_id]

    def answer(self, name: str, request: Any, response_type: type) -> Any:
        """A ROS request through the app's path (CDR in, CDR out): the decoded response."""
        kind, value = self.call(name, serialize_message(request))
        assert kind == "response", f"{name} failed: {value}"
        encoding, payload = value
        assert encoding == "cdr"
        return deserialize_message(payload, response_type)



def _connect(stack: contextlib.ExitStack, url: str) -> FoxgloveClient:
    """A client connected to `url` until the stack closes."""
    return FoxgloveClient(stack.enter_context(
        websockets_client.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10)))


def _bridge(context: Any, *parameters: Parameter) -> FoxgloveBridge:
    """A bridge on a free loopback port that looks for new topics and services often."""
    return FoxgloveBridge(context=context, parameter_overrides=[
        Parameter("port", value=0), Parameter("discovery_period", value=0.1), *parameters])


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
    bridge = _bridge(rclpy_context)
    world = convert.world_to_msg(sim.world)
    try:
        with contextlib.ExitStack() as clients, Spinner(rclpy_context, sim, publisher, bridge, threads=3):
            rewards.publish(_reward(world, 1))
            assert wait_for(lambda: bridge.message_counts.get("/lirl/reward") == 1
                            and bridge.message_counts.get("/objectworld/world"), 10.0)

            first = _connect(clients, bridge.url)
            assert bridge.url.startswith("ws://127.0.0.1:")
            first.subscribe("/objectworld/world", "/lirl/reward")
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

            # live messages, latched or not; a topic's channel comes with its first message
            path = convert.path_msg(np.array([0, 1, 9]), GridGeometry(8, 8))
            paths.publish(path)
            first.subscribe("/demonstrations/path")
            rewards.publish(_reward(world, 2))

            def path_forwarded() -> bool:
                # a stream, as a live topic is: the server takes the subscription in its own
                # time, and a message published before that is not the client's
                paths.publish(path)
                return bool(first.received("/demonstrations/path", Path))

            assert first.wait(path_forwarded)
            assert first.wait(lambda: len(first.received("/lirl/reward", RewardGrid)) >= 2)
            poses = first.received("/demonstrations/path", Path)[-1].poses
            assert [(p.pose.position.x, p.pose.position.y) for p in poses] == [
                (0.5, 0.5), (1.5, 0.5), (1.5, 1.5)]
            assert first.received("/lirl/reward", RewardGrid)[-1].n_demonstrations == 2

            # a topic under a listed prefix is found in the graph (published to until then),
            # advertised with its first message
            assert first.wait(lambda: drives.publish(path) or "/drives/good" in first.channels)
            assert first.channels["/drives/good"]["schemaName"] == "nav_msgs/msg/Path"
            first.subscribe("/drives/good")
            assert first.wait(lambda: drives.publish(path) or first.received("/drives/good",
                                                                              Path))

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
    # stopped with the node: refused, or (a loaded machine, the listener still closing) reset
    # during the handshake; never served
    with pytest.raises((OSError, ConnectionClosed)), contextlib.ExitStack() as stack:
        _connect(stack, bridge.url)


def test_the_sdk_serves_foxglove_sdk_v1_and_refuses_foxglove_websocket_v1(rclpy_context):
    """What the docs claim, checked: the SDK picks foxglove.sdk.v1 among the offers and answers
    HTTP 400 to a client that offers only foxglove.websocket.v1 (it has no option for it)."""
    bridge = _bridge(rclpy_context)
    try:
        with websockets_client.connect(bridge.url, subprotocols=[LEGACY_SUBPROTOCOL, SUBPROTOCOL],
                                       open_timeout=10) as ws:
            assert ws.subprotocol == SUBPROTOCOL
        with pytest.raises(InvalidStatus) as refused, contextlib.ExitStack() as stack:
            stack.enter_context(websockets_client.connect(
                bridge.url, subprotocols=[LEGACY_SUBPROTOCOL], open_timeout=10))
        assert refused.value.response.status_code == 400
    finally:
        bridge.destroy_node()


def test_only_topics_with_data_are_advertised_and_services_are_offered(rclpy_context):
    """An objectworld session's client sees the objectworld's channels, not the map world's
    (they come with the first map, and the map simulator's true reward, a default topic too,
    with its own); the server offers the services capability; the node is not named like the
    official foxglove_bridge."""
    sim = ObjectWorldSim(context=rclpy_context, parameter_overrides=[
        Parameter("size", value=8), Parameter("seed", value=3)])
    publisher = rclpy.create_node("map_publisher", context=rclpy_context)
    maps = publisher.create_publisher(OccupancyGrid, MAP_TOPIC, qos.LATCHED)
    truths = publisher.create_publisher(RewardGrid, MAP_TRUE_REWARD_TOPIC, qos.LATCHED)
    bridge = _bridge(rclpy_context)
    objectworld = {"/objectworld/world", "/objectworld/markers", "/objectworld/true_reward"}
    try:
        with contextlib.ExitStack() as clients, Spinner(rclpy_context, sim, publisher, bridge,
                                                        threads=2):
            assert bridge.get_name() == "lirl_foxglove_bridge"
            assert wait_for(lambda: objectworld <= set(bridge.message_counts), 10.0)
            client = _connect(clients, bridge.url)
            assert client.wait(lambda: client.server_info and objectworld <= set(client.channels))
            client.pump(0.5)
            assert set(client.channels) == objectworld
            assert client.server_info["capabilities"] == ["services"]
            assert client.server_info["name"] == "lirl_ros lirl_foxglove_bridge"

            grid = OccupancyGrid()
            grid.header.frame_id = "map"
            grid.info.width, grid.info.height, grid.info.resolution = 2, 2, 1.0
            grid.data = [0, 100, 0, -1]
            maps.publish(grid)
            assert client.wait(lambda: "/map" in client.channels)
            assert client.channels["/map"]["schemaName"] == "nav_msgs/msg/OccupancyGrid"
            client.subscribe("/map")  # latched: sent on subscribing
            assert client.wait(lambda: client.received("/map", OccupancyGrid))
            assert list(client.received("/map", OccupancyGrid)[0].data) == [0, 100, 0, -1]
            assert set(client.channels) == objectworld | {"/map"}

            truths.publish(RewardGrid(source="true", width=2, height=2, data=[0.0, -1, 0, 0.5]))
            assert client.wait(lambda: "/map_sim/true_reward" in client.channels)
            truth = client.channels["/map_sim/true_reward"]
            assert truth["schemaName"] == "lirl_interfaces/msg/RewardGrid"
    finally:
        bridge.destroy_node()


def test_the_learners_services_through_the_websocket(rclpy_context, tmp_path):
    """~/refit, ~/save and ~/reset as the Foxglove app calls them (CDR in, CDR out), answered
    by a learner node over DDS."""
    world = ObjectWorld.generate(8, 2, 1)
    learner = Learner(context=rclpy_context, parameter_overrides=[
        Parameter("options", value="scheme=single"), Parameter("refit_every_n", value=0),
        Parameter("refit_period", value=0.0), Parameter("save_root", value=str(tmp_path))])
    probe = rclpy.create_node("probe", context=rclpy_context)
    world_pub = probe.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
    demo_pub = probe.create_publisher(DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                                      qos.DEMONSTRATIONS_PUBLISHER)
    bridge = _bridge(rclpy_context)
    services = {"/learner/refit", "/learner/save", "/learner/reset"}
    try:
        with contextlib.ExitStack() as clients, Spinner(rclpy_context, learner, probe, bridge,
                                                        threads=3):
            client = _connect(clients, bridge.url)
            assert client.wait(lambda: services <= set(client.services)), client.services
            refit, save = client.services["/learner/refit"], client.services["/learner/save"]
            assert refit["type"] == "std_srvs/srv/Trigger"
            assert refit["request"]["encoding"] == refit["response"]["encoding"] == "cdr"
            assert refit["response"]["schemaName"] == "std_srvs/srv/Trigger_Response"
            assert refit["response"]["schemaEncoding"] == "ros2msg"
            assert refit["response"]["schema"] == service_definitions(refit["type"])[1]
            assert refit["response"]["schema"].startswith("bool success")  # the .srv's text
            assert save["type"] == "lirl_interfaces/srv/SaveReward"
            assert save["request"]["schema"] == service_definitions(save["type"])[0]
            assert "string path" in save["request"]["schema"]

            answer = client.answer("/learner/refit", Trigger.Request(), Trigger.Response)
            assert not answer.success and "no world" in answer.message
            world_pub.publish(convert.world_to_msg(world))
            demos = sample_demonstrations(world.mdp, world.true_reward, 12, 8, 1.0, rng=3)
            for i, demo in enumerate(demos):
                demo_pub.publish(convert.demonstration_to_msg(demo.states, demo.actions, 1.0,
                                                              world.world_id, "probe", i))
            assert wait_for(lambda: learner.core.state().n_demonstrations == 12, 15.0)
            answer = client.answer("/learner/refit", Trigger.Request(), Trigger.Response)
            assert answer.success and "12 demonstrations" in answer.message, answer.message
            answer = client.answer("/learner/save", SaveReward.Request(path="viewed"),
                                   SaveReward.Response)
            assert answer.success, answer.message
            assert (tmp_path / "viewed" / "reward.npy").is_file()
            assert sorted(os.path.basename(f) for f in answer.files) == sorted(
                os.listdir(tmp_path / "viewed"))
            answer = client.answer("/learner/reset", Trigger.Request(), Trigger.Response)
            assert answer.success and "forgot 12" in answer.message
            assert learner.core.state().n_demonstrations == 0
    finally:
        bridge.destroy_node()
        learner.destroy_node()


def _silent_learner(context: Any) -> Any:
    """A node "fake" with a learner's three services whose ~/refit never answers (the others
    answer at once)."""
    fake = rclpy.create_node("fake", context=context)
    never = Future()

    async def hold(request: Any, response: Any) -> Any:
        await never  # never done: no answer
        return response

    # as the learner's: a waiting call holds no callback group (the others still answer)
    fake.create_service(Trigger, "~/refit", hold, callback_group=ReentrantCallbackGroup())
    fake.create_service(SaveReward, "~/save", lambda request, response: response)
    fake.create_service(Trigger, "~/reset", lambda request, response: response)
    return fake


def test_service_calls_fail_with_what_went_wrong(rclpy_context):
    """A learner that does not answer in time, a request that is no CDR, another encoding, and
    a learner that is gone: each call is answered with a failure saying so."""
    fake = _silent_learner(rclpy_context)
    bridge = _bridge(rclpy_context, Parameter("learner", value="fake"),
                     Parameter("service_timeout", value=1.0))
    try:
        with contextlib.ExitStack() as clients, Spinner(rclpy_context, fake, bridge,
                                                        threads=2) as spinner:
            client = _connect(clients, bridge.url)
            kind, message = client.call("/fake/refit", serialize_message(Trigger.Request()))
            assert kind == "failure" and "no answer from /fake/refit within 1 s" in message
            kind, message = client.call("/fake/save", b"\x00\x01\x00\x00\xff\xff\xff\xff")
            assert kind == "failure" and "no CDR SaveReward request" in message, message
            kind, message = client.call("/fake/save", b"{}", encoding="json")
            assert kind == "failure" and "encoding" in message, message
            assert client.answer("/fake/save", SaveReward.Request(path="x"),
                                 SaveReward.Response).files == []  # it answers, as it is
            spinner.executor.remove_node(fake)  # the learner goes away
            fake.destroy_node()
            # (the service name stays in the graph while the bridge's client is there)
            assert wait_for(lambda: bridge.count_services("/fake/reset") == 0, 10.0)
            kind, message = client.call("/fake/reset", serialize_message(Trigger.Request()))
            assert kind == "failure" and "/fake/reset is not available" in message, message
    finally:
        bridge.destroy_node()


def test_calls_beyond_the_in_flight_limit_fail_at_once(rclpy_context):
    """Many calls at once to a learner that does not answer: MAX_CALLS_IN_FLIGHT wait (each
    holds an SDK thread until service_timeout), the next is refused at once, saying why."""
    fake = _silent_learner(rclpy_context)
    bridge = _bridge(rclpy_context, Parameter("learner", value="fake"),
                     Parameter("service_timeout", value=4.0))
    try:
        with contextlib.ExitStack() as clients, Spinner(rclpy_context, fake, bridge, threads=2):
            client = _connect(clients, bridge.url)
            assert client.wait(lambda: "/fake/refit" in client.services)
            service = client.services["/fake/refit"]["id"]
            calls = range(100, 100 + MAX_CALLS_IN_FLIGHT + 1)
            for call_id in calls:
                client.ws.send(struct.pack("<BIII", SERVICE_CALL_REQUEST, service, call_id, 3)
                               + b"cdr" + serialize_message(Trigger.Request()))
            assert client.wait(lambda: client.answers, 3.0)  # before any call times out
            ((call_id, (kind, message)),) = client.answers.items()
            assert kind == "failure" and "calls are waiting for the learner" in message, message
            assert client.wait(lambda: len(client.answers) == len(calls), 30.0)
            assert sum("no answer from /fake/refit" in m for _, m in client.answers.values()) \
                == MAX_CALLS_IN_FLIGHT
    finally:
        bridge.destroy_node()
        fake.destroy_node()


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
