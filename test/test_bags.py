"""Bag layer: write/read round trips (rosbags and the mcap library), QoS, crash repair, bad bags."""

from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import QosDurability
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

from lirl_ros.bags import (
    DEMONSTRATION,
    NAV_PATH,
    OBJECT_WORLD,
    OCCUPANCY_GRID,
    REWARD_GRID,
    BagError,
    BagInUseError,
    BagNotFoundError,
    BagReader,
    BagWriter,
    NotABagError,
    TopicQos,
    UnfinishedBagError,
    bag_info,
    bag_state,
    demonstration_message,
    deserialize,
    get_lirl_typestore,
    new_message,
    object_world_message,
    read_bag,
    repair_bag,
    reward_grid_message,
    serialize,
)
from lirl_ros.bags.layout import LOCK_NAME, mcap_is_finished
from lirl_ros.bags.playback import open_for_replay
from lirl_ros.bags.typestore import LEARNER_STATUS, find_msg_dir
from lirl_ros.cli import main as lirl

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000  # a plausible epoch time in ns


def make_demo(i: int) -> dict:
    """Fields of deterministic demonstration number i (the SIGKILL child builds the same ones)."""
    k = np.arange(8)
    return {
        "demonstrator_id": "expert" if i % 2 == 0 else "inverted",
        "world_id": "world-0",
        "sequence": i,
        "proficiency": 1.0 if i % 2 == 0 else -1.0,
        "states": (i * 7 + k) % 1024,
        "actions": (i + k) % 5,
        "stamp_ns": T0 + (i + 1) * 1000,
    }


def demo_msg(i: int) -> object:
    """Demonstration number i as a rosbags message."""
    return demonstration_message(**make_demo(i))


def make_world() -> dict:
    objects = np.array([[1, 2, 1, 2], [30, 31, 2, 1], [0, 0, 1, 1]], dtype=np.int64)
    return {"world_id": "world-0", "width": 32, "height": 32, "n_colors": 2, "determinism": 0.7,
            "discount": 0.9, "seed": 7, "feature_kind": "binary", "objects": objects,
            "stamp_ns": T0}


def make_reward() -> dict:
    return {"world_id": "world-0", "source": "true", "width": 4, "height": 4,
            "data": np.linspace(-10.0, 5.0, 16), "variance": np.zeros(0), "n_demonstrations": 0,
            "stamp_ns": T0}


def stamp_of(msg: object) -> int:
    """A decoded message's header stamp in nanoseconds."""
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)


def objects_of(msg: object) -> np.ndarray:
    """A decoded ObjectWorld's objects as (N, 4) rows of x, y, inner, outer colour."""
    rows = [(o.x, o.y, o.inner_color, o.outer_color) for o in msg.objects]
    return np.array(rows, dtype=np.int64).reshape(len(rows), 4)


def assert_demo_equal(got: object, want: dict) -> None:
    """A decoded Demonstration message holds exactly the fields of ``want``."""
    assert got.demonstrator_id == want["demonstrator_id"]
    assert got.world_id == want["world_id"]
    assert got.sequence == want["sequence"]
    assert got.proficiency == want["proficiency"]
    assert stamp_of(got) == want["stamp_ns"]
    assert got.states.dtype == np.int32 and got.actions.dtype == np.int32  # int32[] on the wire
    np.testing.assert_array_equal(got.states, want["states"])
    np.testing.assert_array_equal(got.actions, want["actions"])


def snapshot(bag: Path) -> dict[str, bytes]:
    """Every file under a directory, by relative path: to show a bag was not modified."""
    return {str(p.relative_to(bag)): p.read_bytes() for p in sorted(bag.rglob("*")) if p.is_file()}


def write_session(path: Path, n_demos: int = 20, **kwargs: object) -> None:
    """A small recorded session: latched world and reward, a demonstration stream, viewers."""
    store = get_lirl_typestore()
    with BagWriter(path, **kwargs) as bag:
        bag.add_topic("/objectworld/world", OBJECT_WORLD, "latched")
        bag.add_topic("/objectworld/true_reward", REWARD_GRID, "latched")
        bag.add_topic("/demonstrations", DEMONSTRATION, "reliable")
        bag.add_topic("/demonstrations/path", NAV_PATH)
        bag.add_topic("/lirl/reward_map", OCCUPANCY_GRID, "latched")
        bag.write_message("/objectworld/world", T0, object_world_message(**make_world()))
        bag.write_message("/objectworld/true_reward", T0 + 1, reward_grid_message(**make_reward()))
        for i in range(n_demos):
            bag.write(
                "/demonstrations",
                make_demo(i)["stamp_ns"],
                serialize(demo_msg(i), DEMONSTRATION),
            )
        header = store.types["std_msgs/msg/Header"](
            stamp=store.types["builtin_interfaces/msg/Time"](sec=3, nanosec=4), frame_id="map"
        )
        pose = store.types["geometry_msgs/msg/PoseStamped"](
            header=header,
            pose=store.types["geometry_msgs/msg/Pose"](
                position=store.types["geometry_msgs/msg/Point"](x=1.5, y=2.5, z=0.0),
                orientation=store.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        )
        bag.write_message(
            "/demonstrations/path", T0 + 10**9, new_message(NAV_PATH, header=header, poses=[pose])
        )
        info = store.types["nav_msgs/msg/MapMetaData"](
            map_load_time=header.stamp,
            resolution=1.0,
            width=2,
            height=2,
            origin=pose.pose,
        )
        grid = new_message(
            OCCUPANCY_GRID, header=header, info=info, data=np.array([0, 50, 99, -1], dtype=np.int8)
        )
        bag.write_message("/lirl/reward_map", T0 + 2 * 10**9, grid)


def load_yaml(path: Path) -> dict:
    return YAML(typ="safe").load(path.read_text())["rosbag2_bagfile_information"]


# -- typestore ------------------------------------------------------------------------------------


def test_typestore_has_lirl_and_stock_types() -> None:
    store = get_lirl_typestore()
    assert find_msg_dir().is_dir()
    for name in (
        DEMONSTRATION,
        OBJECT_WORLD,
        REWARD_GRID,
        LEARNER_STATUS,
        NAV_PATH,
        OCCUPANCY_GRID,
    ):
        assert name in store.fielddefs, name
    # The nested ObjectPlacement resolves: an ObjectWorld with objects round-trips through CDR.
    raw = serialize(object_world_message(**make_world()), OBJECT_WORLD)
    assert isinstance(raw, bytes)
    world = deserialize(raw, OBJECT_WORLD)
    np.testing.assert_array_equal(objects_of(world), make_world()["objects"])
    assert objects_of(world).shape == (3, 4)
    assert (world.width, world.seed, world.feature_kind) == (32, 7, "binary")


def test_builders_round_trip_through_cdr() -> None:
    demo = deserialize(serialize(demo_msg(3), DEMONSTRATION), DEMONSTRATION)
    assert_demo_equal(demo, make_demo(3))
    assert demo.header.frame_id == ""
    grid = deserialize(serialize(reward_grid_message(**make_reward()), REWARD_GRID), REWARD_GRID)
    np.testing.assert_allclose(grid.data, make_reward()["data"])  # float32 on the wire
    assert grid.data.dtype == np.float32 and grid.variance.shape == (0,)
    assert (grid.world_id, grid.source, grid.width, grid.n_demonstrations) == ("world-0", "true",
                                                                              4, 0)
    assert stamp_of(grid) == T0 and grid.header.frame_id == "map"
    empty = object_world_message(world_id="w", width=2, height=2, n_colors=2, determinism=0.7,
                                 discount=0.9, seed=0, feature_kind="binary")
    assert objects_of(empty).shape == (0, 4)
    assert objects_of(deserialize(serialize(empty, OBJECT_WORLD), OBJECT_WORLD)).shape == (0, 4)


# -- round trips ----------------------------------------------------------------------------------


def test_round_trip_read_bag_anyreader_and_mcap(tmp_path: Path) -> None:
    path = tmp_path / "session"
    write_session(path, n_demos=20)
    want = [make_demo(i) for i in range(20)]

    # Ours (AnyReader underneath), in recorded order.
    got = list(read_bag(path))
    assert [m.topic for m in got][:2] == ["/objectworld/world", "/objectworld/true_reward"]
    demos = [m.msg for m in got if m.topic == "/demonstrations"]
    assert len(demos) == 20
    for g, w in zip(demos, want):
        assert_demo_equal(g, w)
    world = next(m.msg for m in got if m.topic == "/objectworld/world")
    np.testing.assert_array_equal(objects_of(world), make_world()["objects"])
    assert [m.timestamp_ns for m in got] == sorted(m.timestamp_ns for m in got)
    assert all(isinstance(m.raw, bytes) for m in got)

    # Plain rosbags AnyReader with no typestore: definitions come from the bag.
    with AnyReader([path]) as reader:
        plain = [
            (c.topic, reader.deserialize(raw, c.msgtype))
            for c, _, raw in reader.messages()
            if c.topic == "/demonstrations"
        ]
    assert [m.sequence for _, m in plain] == list(range(20))

    # The mcap library's ROS 2 decoder on the same file.
    with (path / "session.mcap").open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages())
        summary = reader.get_summary()
    assert summary is not None and summary.statistics.message_count == len(got)
    mdemos = [d for s, c, m, d in decoded if c.topic == "/demonstrations"]
    assert len(mdemos) == 20
    for m, w in zip(mdemos, want):
        assert m.demonstrator_id == w["demonstrator_id"] and m.world_id == w["world_id"]
        assert m.sequence == w["sequence"] and m.proficiency == w["proficiency"]
        assert list(m.states) == w["states"].tolist() and list(m.actions) == w["actions"].tolist()
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == w["stamp_ns"]
    mworld = next(d for s, c, m, d in decoded if c.topic == "/objectworld/world")
    rows = [[o.x, o.y, o.inner_color, o.outer_color] for o in mworld.objects]
    assert rows == make_world()["objects"].tolist()
    assert (mworld.determinism, mworld.discount, mworld.n_colors) == (0.7, 0.9, 2)
    mgrid = next(d for s, c, m, d in decoded if c.topic == "/lirl/reward_map")
    assert list(mgrid.data) == [0, 50, 99, -1]
    schemas = {s.name: s.encoding for s, c, m, d in decoded}
    assert schemas[DEMONSTRATION] == "ros2msg"
    assert {c.message_encoding for s, c, m, d in decoded} == {"cdr"}


def mcap_distros(mcap: Path) -> list[tuple[str, str]]:
    """(key, ros_distro) of each "rosbag2" metadata record the MCAP file's index lists, as
    rosbag2 reads them: ROS_DISTRO, or serialized_metadata's ros_distro."""
    with mcap.open("rb") as fh:
        records = [m for m in make_reader(fh).iter_metadata() if m.name == "rosbag2"]
    out = []
    for record in records:
        if "ROS_DISTRO" in record.metadata:
            out.append(("ROS_DISTRO", record.metadata["ROS_DISTRO"]))
        if "serialized_metadata" in record.metadata:
            inner = YAML(typ="safe").load(record.metadata["serialized_metadata"])
            out.append(("serialized_metadata", inner.get("ros_distro")))
    return out


def test_clean_close_gives_finished_bag(tmp_path: Path) -> None:
    path = tmp_path / "clean"
    write_session(path, n_demos=5)
    assert not (path / LOCK_NAME).exists()
    assert mcap_is_finished(path / "clean.mcap")
    assert bag_state(path).reason is None
    meta = load_yaml(path / "metadata.yaml")
    assert meta["ros_distro"] == "kilted" and bag_info(path).ros_distro == "kilted"
    # ...and in the MCAP file's own metadata record, where rosbag2 looks for a bare .mcap
    # (rosbags writes "rosbags" there)
    assert mcap_distros(path / "clean.mcap") == [("serialized_metadata", "kilted")]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["clean.mcap"]
    assert meta["message_count"] == 2 + 5 + 2
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    assert counts["/demonstrations"] == 5 and counts["/lirl/reward_map"] == 1
    assert meta["starting_time"]["nanoseconds_since_epoch"] == T0
    assert meta["duration"]["nanoseconds"] == 2 * 10**9
    with AnyReader([path]) as reader:
        assert reader.message_count == 9
        assert len(list(reader.messages())) == 9
    before = snapshot(path)
    info = bag_info(path)
    assert snapshot(path) == before and info.message_count == 9  # reading never rewrites
    assert info.topics["/demonstrations"].count == 5
    assert "Topic: /demonstrations" in str(info)



def test_bag_info_names_topics_recorded_with_another_definition_than_todays(capsys) -> None:
    """The old sample (recorded before RewardGrid gained `info`, LearnerStatus its estimates,
    Demonstration its request_id): `lirl bag info` lists those topics and what changed, since a
    live subscriber drops such messages silently; today's sample lists none."""
    old = REPO / "test" / "fixtures" / "old_sample_session"
    assert lirl(["bag", "info", str(old)]) == 0
    out = capsys.readouterr().out
    assert "Changed types:     4 topic(s) recorded with another definition than today's" in out
    lines = out.splitlines()
    for line in (f"  /objectworld/true_reward ({REWARD_GRID}): today's has info",
                 f"  /lirl/reward ({REWARD_GRID}): today's has info",
                 f"  /demonstrations ({DEMONSTRATION}): today's has request_id"):
        assert line in lines, out
    assert any(x.startswith(f"  /lirl/status ({LEARNER_STATUS}): today's has refit_start, ")
               for x in lines), out
    assert "/objectworld/world (" not in out  # ObjectWorld is unchanged
    assert lirl(["bag", "info", "--json", str(old)]) == 0
    topics = json.loads(capsys.readouterr().out)["topics"]
    assert topics["/objectworld/true_reward"]["changed_definition"] == "today's has info"
    assert topics["/objectworld/world"]["changed_definition"] == ""

    assert lirl(["bag", "info", str(REPO / "bags" / "sample_session")]) == 0
    out = capsys.readouterr().out
    assert "Changed types" not in out and "Topic: /objectworld/true_reward" in out


def test_latched_qos_kept_and_read_back(tmp_path: Path) -> None:
    path = tmp_path / "qos"
    explicit = {
        "history": "keep_last",
        "depth": 3,
        "reliability": "best_effort",
        "durability": "volatile",
    }
    with BagWriter(path) as bag:
        bag.add_topic("/objectworld/world", OBJECT_WORLD, "latched")
        bag.add_topic("/demonstrations", DEMONSTRATION, "reliable")
        bag.add_topic("/custom", DEMONSTRATION, explicit)
        bag.add_topic("/objectworld/world", OBJECT_WORLD, "latched")  # same again: no-op
        with pytest.raises(BagError):
            bag.add_topic("/objectworld/world", OBJECT_WORLD, "reliable")
        bag.write_message("/objectworld/world", T0, object_world_message(**make_world()))

    meta = load_yaml(path / "metadata.yaml")
    qos = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in meta["topics_with_message_count"]
    }
    (world,) = qos["/objectworld/world"]
    assert world["history"] == "keep_last" and world["depth"] == 1
    assert world["reliability"] == "reliable" and world["durability"] == "transient_local"
    assert qos["/demonstrations"][0]["durability"] == "volatile"
    assert qos["/custom"][0]["depth"] == 3 and qos["/custom"][0]["reliability"] == "best_effort"

    with AnyReader([path]) as reader:
        by_topic = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert by_topic["/objectworld/world"][0].durability == QosDurability.TRANSIENT_LOCAL
    assert by_topic["/objectworld/world"][0].depth == 1
    with (path / "qos.mcap").open("rb") as fh:
        summary = make_reader(fh).get_summary()
    channel = next(c for c in summary.channels.values() if c.topic == "/objectworld/world")
    assert "transient_local" in channel.metadata["offered_qos_profiles"]

    with BagReader(path) as reader:
        latched = reader.offered_qos("/objectworld/world")
        stream = reader.offered_qos("/demonstrations")
        assert reader.topics()["/objectworld/world"].qos[0].latched
        with pytest.raises(BagError, match="/nope"):
            reader.offered_qos("/nope")
    assert isinstance(latched, TopicQos) and latched.latched and latched.depth == 1
    assert latched.policy_values() == {
        "history": 1,
        "depth": 1,
        "reliability": 1,
        "durability": 1,
        "liveliness": 1,
    }
    assert stream is not None and not stream.latched and stream.depth == 10


def test_concurrent_writes_all_kept(tmp_path: Path) -> None:
    path = tmp_path / "threads"
    raws = [serialize(demo_msg(i), DEMONSTRATION) for i in range(400)]
    with BagWriter(path, flush_interval=0.01) as bag:
        bag.add_topic("/demonstrations", DEMONSTRATION)

        def worker(start: int) -> None:
            for i in range(start, 400, 4):
                bag.write("/demonstrations", T0 + i, raws[i])

        threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert bag.message_count == 400
    seqs = [m.msg.sequence for m in read_bag(path)]
    assert seqs == list(range(400))  # timestamp order == sequence order


def test_flush_makes_messages_recoverable_without_close(tmp_path: Path) -> None:
    """After flush() the file on disk alone (copied while still open) holds every message."""
    path = tmp_path / "open"
    bag = BagWriter(path, flush_interval=None).open()
    bag.add_topic("/demonstrations", DEMONSTRATION)
    for i in range(30):
        bag.write_message("/demonstrations", T0 + i, demo_msg(i))
    info = bag.flush()
    assert info.messages == 30 and bag.flushed_count == 30
    snapshot = tmp_path / "snapshot"
    snapshot.mkdir()
    shutil.copy(path / "open.mcap", snapshot / "open.mcap")
    bag.write_message("/demonstrations", T0 + 99, demo_msg(99))
    bag.close()
    assert not mcap_is_finished(snapshot / "open.mcap")
    report = repair_bag(snapshot)
    assert report.needed and report.messages == {"/demonstrations": 30}
    assert report.bytes_dropped == 0  # nothing cut: the file just has no footer
    got = [m.msg for m in read_bag(snapshot)]
    assert [d.sequence for d in got] == list(range(30))


# -- crash safety ---------------------------------------------------------------------------------

CHILD = r"""
import sys, time
sys.path.insert(0, {repo!r})
sys.path.insert(0, {testdir!r})
from test_bags import demo_msg, make_demo
from lirl_ros.bags import DEMONSTRATION, BagWriter

def on_flush(info):
    print(info.messages, flush=True)

bag = BagWriter({path!r}, flush_interval=0.2, on_flush=on_flush).open()
bag.add_topic("/objectworld/world", "lirl_interfaces/msg/ObjectWorld", "latched")
bag.add_topic("/demonstrations", DEMONSTRATION)
i = 0
while True:
    bag.write_message("/demonstrations", make_demo(i)["stamp_ns"], demo_msg(i))
    i += 1
    time.sleep(0.002)
"""


def test_sigkill_then_repair_recovers_every_flushed_message(tmp_path: Path) -> None:
    path = tmp_path / "killed"
    code = CHILD.format(repo=str(REPO), testdir=str(REPO / "test"), path=str(path))
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    lines: queue.Queue[str | None] = queue.Queue()

    def pump() -> None:  # readline blocks: read in a thread so a hung child cannot hang the test
        for line in proc.stdout:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    reported: list[int] = []
    try:
        started = None
        while True:
            try:
                line = lines.get(timeout=120)  # hang guard only, not a timing check
            except queue.Empty:
                pytest.fail("the writer process printed no flush for 120 s")
            if line is None:
                pytest.fail(f"the writer process exited early: {proc.stderr.read()}")
            reported.append(int(line))
            started = started or time.monotonic()
            if len(reported) >= 3 and time.monotonic() - started >= 1.5:
                break
        time.sleep(0.07)  # land the kill between flushes, mid-stream
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    while (line := lines.get(timeout=30)) is not None:
        reported.append(int(line))
    assert proc.returncode == -signal.SIGKILL
    assert "Traceback" not in err, err
    assert len(reported) >= 3 and reported == sorted(reported)
    flushed = reported[-1]
    assert flushed > 0

    mcap = path / "killed.mcap"
    original_size = mcap.stat().st_size
    assert not (path / "metadata.yaml").exists()  # rosbags writes it only on close
    assert not mcap_is_finished(mcap)
    with pytest.raises(UnfinishedBagError, match="lirl bag repair"):
        BagReader(path).open()

    report = repair_bag(path)
    assert report.needed and report.metadata == "missing"
    recovered = report.messages.get("/demonstrations", 0)
    assert recovered >= flushed
    assert 0 <= report.bytes_dropped < original_size
    assert (
        report.backup is not None
        and (report.backup / "killed.mcap").stat().st_size == original_size
    )
    assert not (path / LOCK_NAME).exists()
    assert mcap_is_finished(mcap) and bag_state(path).reason is None

    got = [m.msg for m in read_bag(path)]
    assert len(got) == recovered
    for i, demo in enumerate(got):  # a gap-free prefix of what the child wrote: no garbage
        assert_demo_equal(demo, make_demo(i))

    meta = load_yaml(path / "metadata.yaml")
    assert meta["message_count"] == recovered
    assert meta["starting_time"]["nanoseconds_since_epoch"] == T0 + 1000
    assert meta["duration"]["nanoseconds"] == (recovered - 1) * 1000
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics["/demonstrations"]["message_count"] == recovered
    world_qos = topics["/objectworld/world"]["topic_metadata"]["offered_qos_profiles"][0]
    assert world_qos["durability"] == "transient_local" and world_qos["depth"] == 1
    with mcap.open("rb") as fh:  # and the repaired file is valid for the mcap library too
        mdemos = [
            d
            for _, c, _, d in make_reader(
                fh, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages()
        ]
    assert [d.sequence for d in mdemos] == list(range(recovered))


# -- bad bags -------------------------------------------------------------------------------------


def test_missing_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope"
    with pytest.raises(BagNotFoundError, match="nope"):
        read_bag(missing)
    with pytest.raises(BagNotFoundError):
        repair_bag(missing)


def test_directory_with_random_file(tmp_path: Path) -> None:
    bag = tmp_path / "junk"
    bag.mkdir()
    (bag / "data.bin").write_bytes(os.urandom(256))
    with pytest.raises(NotABagError, match="no metadata.yaml and no .mcap"):
        read_bag(bag)
    with pytest.raises(NotABagError):
        read_bag(bag / "data.bin")


def test_garbage_mcap_file(tmp_path: Path) -> None:
    bag = tmp_path / "garbage"
    bag.mkdir()
    (bag / "garbage.mcap").write_bytes(b"not an mcap" + os.urandom(500))
    with pytest.raises(NotABagError, match="bad magic"):
        read_bag(bag)
    assert (bag / "garbage.mcap").stat().st_size == 511  # untouched


def test_mcap_truncated_in_the_middle(tmp_path: Path) -> None:
    path = tmp_path / "cut"
    with BagWriter(path, flush_interval=None) as bag:
        bag.add_topic("/demonstrations", DEMONSTRATION)
        for i in range(200):
            bag.write_message("/demonstrations", T0 + i * 1000, demo_msg(i))
            if i % 20 == 19:
                bag.flush()  # 10 chunks
    mcap = path / "cut.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])

    with pytest.raises(UnfinishedBagError, match="without footer"):
        read_bag(path)
    report = repair_bag(path)
    with BagReader(path) as reader:
        got = [m.msg for m in reader.messages()]
    assert report is not None and report.needed and report.metadata == "present but stale"
    assert 0 < len(got) < 200 and len(got) % 20 == 0  # whole chunks only
    for i, demo in enumerate(got):
        assert_demo_equal(demo, make_demo(i))
    assert report.bytes_dropped > 0 and report.recovered == len(got)
    assert (report.backup / "cut.mcap").read_bytes() == data[: len(data) // 2]
    assert (report.backup / "metadata.yaml").exists()
    assert load_yaml(path / "metadata.yaml")["message_count"] == len(got)


def test_repair_to_output_leaves_original(tmp_path: Path) -> None:
    path = tmp_path / "orig"
    write_session(path, n_demos=4)
    (path / "metadata.yaml").unlink()
    before = (path / "orig.mcap").read_bytes()
    out = tmp_path / "fixed"
    report = repair_bag(path, output=out)
    assert report.needed and report.metadata == "missing" and report.bytes_dropped == 0
    assert (path / "orig.mcap").read_bytes() == before and not (path / "metadata.yaml").exists()
    assert report.messages["/demonstrations"] == 4 and report.recovered == 8
    assert [m.topic for m in read_bag(out)].count("/demonstrations") == 4
    assert mcap_distros(out / "fixed.mcap") == [("serialized_metadata", "kilted")]
    with pytest.raises(BagError, match="exists already"):
        repair_bag(path, output=out)


def cut_bag(path: Path) -> bytes:
    """A 10-chunk bag whose MCAP lost its second half (recorder killed); the bytes kept."""
    with BagWriter(path, flush_interval=None) as bag:
        bag.add_topic("/demonstrations", DEMONSTRATION)
        for i in range(100):
            bag.write_message("/demonstrations", T0 + i * 1000, demo_msg(i))
            if i % 10 == 9:
                bag.flush()
    mcap = path / f"{path.name}.mcap"
    data = mcap.read_bytes()[: mcap.stat().st_size // 2]
    mcap.write_bytes(data)
    return data


@pytest.mark.parametrize("metadata", ["stale", "missing"])
def test_reader_refuses_unfinished_bag_and_leaves_it_as_it_was(tmp_path: Path, metadata) -> None:
    path = tmp_path / "cut"
    cut_bag(path)
    if metadata == "missing":
        (path / "metadata.yaml").unlink()
    before = snapshot(path)
    for read in (lambda: BagReader(path).open(), lambda: read_bag(path),
                 lambda: bag_info(path), lambda: read_bag(path / "cut.mcap")):
        with pytest.raises(UnfinishedBagError, match=r"run `lirl bag repair .*cut` first"):
            read()
        assert snapshot(path) == before  # byte for byte, and nothing added (no unrepaired-*/)
    state = bag_state(path)
    assert state.unfinished == ("cut.mcap",) and state.recorder is None and not state.not_mcap
    assert state.metadata_state == ("ok" if metadata == "stale" else "missing")


def test_reader_refuses_bag_being_recorded(tmp_path: Path) -> None:
    path = tmp_path / "live"
    bag = BagWriter(path, flush_interval=None).open()
    try:
        bag.add_topic("/demonstrations", DEMONSTRATION)
        bag.write_message("/demonstrations", T0, demo_msg(0))
        bag.flush()
        before = snapshot(path)
        assert bag_state(path).recorder == os.getpid()
        with pytest.raises(BagInUseError, match=f"still being recorded by process {os.getpid()}"):
            BagReader(path).open()
        with pytest.raises(BagInUseError), open_for_replay(path):
            pass
        assert snapshot(path) == before
    finally:
        bag.close()
    assert bag_state(path).recorder is None and [m.msg.sequence for m in read_bag(path)] == [0]


def test_open_for_replay_reads_a_repaired_copy_and_leaves_the_original(tmp_path: Path) -> None:
    path = tmp_path / "cut"
    kept = cut_bag(path)
    before = snapshot(path)
    with open_for_replay(path) as opened:
        assert opened.repair is not None and opened.path == path
        assert opened.reader.bag != path and opened.reader.bag.name == "cut"  # a copy elsewhere
        copy = opened.reader.bag
        got = [m.msg for m in opened.reader.messages()]
        assert "`lirl bag repair" in opened.note and str(opened.repair.recovered) in opened.note
    assert not copy.exists()  # the temporary copy is gone with the block
    assert 0 < len(got) < 100 and len(got) % 10 == 0 and opened.repair.recovered == len(got)
    for i, demo in enumerate(got):
        assert_demo_equal(demo, make_demo(i))
    assert snapshot(path) == before and (path / "cut.mcap").read_bytes() == kept
    with pytest.raises(UnfinishedBagError):  # still unfinished: the replay repaired nothing
        BagReader(path).open()

    finished = tmp_path / "finished"
    write_session(finished, n_demos=3)
    before = snapshot(finished)
    with open_for_replay(finished) as opened:
        assert opened.repair is None and opened.note == "" and opened.reader.bag == finished
        assert [m.topic for m in opened.reader.messages()].count("/demonstrations") == 3
    assert snapshot(finished) == before


def test_custom_type_known_only_at_write_time_decodes(tmp_path: Path) -> None:
    store = get_typestore(Stores.ROS2_KILTED)
    store.register(get_types_from_msg("string label\nfloat64[] values\n", "custom_msgs/msg/Blob"))
    path = tmp_path / "custom"
    with BagWriter(path, typestore=store) as bag:
        bag.add_topic("/blob", "custom_msgs/msg/Blob")
        blob = store.types["custom_msgs/msg/Blob"](label="hi", values=np.array([1.0, 2.5]))
        bag.write_message("/blob", T0, blob)
    assert "custom_msgs/msg/Blob" not in get_lirl_typestore().fielddefs
    (msg,) = list(read_bag(path))
    assert msg.msgtype == "custom_msgs/msg/Blob" and msg.msg.label == "hi"
    np.testing.assert_array_equal(msg.msg.values, [1.0, 2.5])


def test_broken_definitions_are_skipped_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "broken"
    with BagWriter(path) as bag:
        bag.add_topic("/demonstrations", DEMONSTRATION)
        bag.add_topic(
            "/garbled",
            "bad_msgs/msg/Garbled",
            msgdef="%% not a .msg file %%",
            type_hash="RIHS01_" + "1" * 64,
        )
        bag.add_topic(
            "/dangling",
            "bad_msgs/msg/Dangling",
            msgdef="bad_msgs/Missing thing\n",
            type_hash="RIHS01_" + "2" * 64,
        )
        for i in range(5):
            bag.write_message("/demonstrations", T0 + i, demo_msg(i))
            bag.write("/garbled", T0 + i, b"\x00\x01\x00\x00" + bytes(8))
        for i in range(2):
            bag.write("/dangling", T0 + 10 + i, b"\x00\x01\x00\x00")
    with pytest.raises(AnyReaderError):  # stock AnyReader gives up on the whole bag
        AnyReader([path]).open()
    with BagReader(path) as reader:
        topics = reader.topics()
        got = list(reader.messages())
        skipped = dict(reader.skipped)
        raw = list(reader.messages(decode=False))
    assert [m.msg.sequence for m in got] == list(range(5))
    assert skipped == {"/garbled": 5, "/dangling": 2}
    assert not topics["/garbled"].decodable and "Garbled" in topics["/garbled"].problem
    assert not topics["/dangling"].decodable and topics["/demonstrations"].decodable
    assert len(raw) == 12 and all(m.msg is None for m in raw)
    assert "SKIPPED" in str(bag_info(path))


def test_foreign_mcap_with_unsupported_schema_encoding(tmp_path: Path) -> None:
    """An MCAP from another writer (lz4 chunks, CRCs, a JSON channel), without metadata.yaml."""
    bag = tmp_path / "foreign"
    bag.mkdir()
    msgdef = get_lirl_typestore().generate_msgdef(DEMONSTRATION, ros_version=2)[0]
    with (bag / "foreign_0.mcap").open("wb") as fh:
        writer = McapWriter(fh, compression=CompressionType.LZ4, chunk_size=2048)
        writer.start(profile="ros2", library="test")
        sid = writer.register_schema(DEMONSTRATION, "ros2msg", msgdef.encode())
        jid = writer.register_schema("Note", "jsonschema", b'{"type": "object"}')
        demo_ch = writer.register_channel("/demonstrations", "cdr", sid)
        json_ch = writer.register_channel("/notes", "json", jid)
        for i in range(50):
            raw = serialize(demo_msg(i), DEMONSTRATION)
            writer.add_message(demo_ch, T0 + i * 1000, raw, T0 + i * 1000, i)
            writer.add_message(json_ch, T0 + i * 1000, b'{"i": %d}' % i, T0 + i * 1000, i)
        writer.finish()
    assert bag_state(bag).reason == "metadata.yaml missing"
    with pytest.raises(UnfinishedBagError, match="metadata.yaml missing"):
        BagReader(bag).open()
    report = repair_bag(bag)
    with BagReader(bag) as reader:
        got = [m.msg for m in reader.messages()]
        assert set(reader.topics()) == {"/demonstrations"}
    assert [d.sequence for d in got] == list(range(50))
    assert report is not None and report.dropped_messages == 50
    assert any("jsonschema" in w for w in report.warnings)
    assert report.bytes_dropped == 0 and (bag / "foreign_0.mcap").exists()


# -- agreement with the ROS toolchain (only where rosidl/rclpy output is installed) ---------------


def test_type_hashes_match_rosidl() -> None:
    """rosbags' RIHS01 must equal the hash rosidl generated (what rclpy and ros2 bag report)."""
    share = Path(sys.prefix) / "share" / "lirl_interfaces" / "msg"
    hashes = sorted(share.glob("*.json"))
    if not hashes:
        pytest.fail("lirl_interfaces is not installed in this environment (scripts/bootstrap.sh)")

    store = get_lirl_typestore()
    for path in hashes:
        name = f"lirl_interfaces/msg/{path.stem}"
        entries = json.loads(path.read_text())["type_hashes"]
        want = next(e["hash_string"] for e in entries if e["type_name"] == name)
        assert store.hash_rihs01(name) == want, name


def test_rclpy_cdr_round_trips_through_a_bag(tmp_path: Path) -> None:
    """Bytes from rclpy's serializer go in raw and decode equal; ours decode in rclpy."""
    serialization = pytest.importorskip("rclpy.serialization")
    msgs = pytest.importorskip("lirl_interfaces.msg")
    placement = msgs.ObjectPlacement(x=3, y=4, inner_color=1, outer_color=2)
    world = msgs.ObjectWorld(
        world_id="w",
        width=8,
        height=8,
        n_colors=2,
        determinism=0.7,
        discount=0.9,
        seed=5,
        feature_kind="continuous",
        objects=[placement],
    )
    demo = msgs.Demonstration(
        demonstrator_id="e",
        world_id="w",
        sequence=9,
        proficiency=-0.5,
        states=[1, 2, 3],
        actions=[4, 0, 1],
    )
    path = tmp_path / "rclpy"
    with BagWriter(path) as bag:
        bag.add_topic("/objectworld/world", OBJECT_WORLD, "latched")
        bag.add_topic("/demonstrations", DEMONSTRATION)
        bag.write("/objectworld/world", T0, serialization.serialize_message(world))
        bag.write("/demonstrations", T0 + 1, serialization.serialize_message(demo))
    got = {m.topic: m for m in read_bag(path)}
    w = got["/objectworld/world"].msg
    assert objects_of(w).tolist() == [[3, 4, 1, 2]] and w.feature_kind == "continuous"
    d = got["/demonstrations"].msg
    assert d.states.tolist() == [1, 2, 3] and d.proficiency == -0.5 and d.sequence == 9
    assert d.actions.tolist() == [4, 0, 1]
    # rclpy decodes what the replay would publish, and what our builders make.
    back = serialization.deserialize_message(got["/demonstrations"].raw, msgs.Demonstration)
    assert list(back.states) == [1, 2, 3] and back.demonstrator_id == "e"
    ours = serialize(demo_msg(2), DEMONSTRATION)
    again = serialization.deserialize_message(ours, msgs.Demonstration)
    assert list(again.states) == make_demo(2)["states"].tolist() and again.sequence == 2


def test_rclpy_qos_profiles_convert_both_ways(tmp_path: Path) -> None:
    qos = pytest.importorskip("rclpy.qos")
    offered = qos.QoSProfile(
        depth=1,
        reliability=qos.ReliabilityPolicy.RELIABLE,
        durability=qos.DurabilityPolicy.TRANSIENT_LOCAL,
    )
    path = tmp_path / "rclpy_qos"
    with BagWriter(path) as bag:
        bag.add_topic("/objectworld/world", OBJECT_WORLD, offered)  # as a recorder sees it
        bag.add_topic("/scan", DEMONSTRATION, [qos.qos_profile_sensor_data])
    with BagReader(path) as reader:
        latched = reader.offered_qos("/objectworld/world")
        sensor = reader.offered_qos("/scan")
    assert latched is not None and latched.latched and latched.depth == 1
    assert sensor is not None and sensor.reliability == "best_effort" and sensor.depth == 5
    replay = qos.QoSProfile(**latched.policy_values())
    assert replay.durability == qos.DurabilityPolicy.TRANSIENT_LOCAL
    assert replay.reliability == qos.ReliabilityPolicy.RELIABLE and replay.depth == 1


def test_a_huge_changed_definition_is_named_in_a_few_fields(tmp_path: Path) -> None:
    """A recorded definition with thousands of fields today's type lacks (garbage, or another
    tool's type of the same name): bag info names a few and counts the rest, never all."""
    extra = [f"float64 recorded_only_field_{i:05d}" for i in range(5000)]
    path = tmp_path / "huge"
    with BagWriter(path) as bag:
        bag.add_topic("/demonstrations", DEMONSTRATION, msgdef="\n".join(extra) + "\n",
                      type_hash="RIHS01_" + "3" * 64)
        bag.write("/demonstrations", T0, b"\x00\x01\x00\x00" + bytes(8))
    changed = bag_info(path).topics["/demonstrations"].changed
    assert changed.startswith("today's has ") and "recorded_only_field_00000" in changed
    assert changed.endswith("and 4992 more, today's not") and len(changed) < 2000, changed


def test_changed_definitions_are_computed_once_per_open(monkeypatch) -> None:
    """topics() and each replay's TodayTypes ask for them: the definitions are compared once."""
    import lirl_ros.bags.reader as reader_module

    calls = []
    compare = reader_module._field_changes
    monkeypatch.setattr(reader_module, "_field_changes",
                        lambda *args: calls.append(args) or compare(*args))
    with BagReader(REPO / "test" / "fixtures" / "old_sample_session") as reader:
        changed = reader.changed_definitions()
        reader.topics()
        with open_for_replay(reader.bag) as opened:
            opened.today_types("")
        assert reader.changed_definitions() == changed and len(changed) == 4
    assert len(calls) == 4 + 4  # this reader's topics, and the replay's own reader's
