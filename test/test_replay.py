"""Replay: offline into the learner core (deterministic) and over DDS into a learner; bags from
other tools; bad bags (clear errors or per-message counts, never a crash).

bags/sample_session (a recorded `lirl session`) is the fixture of the realistic cases, and
test/fixtures/old_sample_session (the same session recorded before message types changed) of a
bag older than today's types; small bags built here cover the damaged and foreign ones.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from lirl_interfaces.msg import LearnerStatus
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosbags.rosbag2 import StoragePlugin, Writer
from rosgraph_msgs.msg import Clock

from lirl_ros.bags import (
    DEMONSTRATION,
    OBJECT_WORLD,
    REWARD_GRID,
    BagReader,
    BagWriter,
    bag_info,
    get_lirl_typestore,
    read_bag,
)
from lirl_ros.bags.compat import decode_problem
from lirl_ros.bags.layout import LOCK_NAME
from lirl_ros.bags.typestore import definition_and_hash
from lirl_ros.cli import main as lirl
from lirl_ros.core import ObjectWorld, sample_demonstrations
from lirl_ros.core.online.config import learner_config
from lirl_ros.core.online.learner import OnlineLearner
from lirl_ros.nodes import convert, qos, topics
from lirl_ros.nodes.learner import Learner
from lirl_ros.nodes.replay import BagPlayer
from lirl_ros.runs.replay_offline import (
    OfflineOptions,
    offline_config,
    replay_offline,
    write_outputs,
)

#: The package topics as they resolve in the root namespace (what bags hold).
DEMONSTRATIONS_TOPIC = topics.absolute(topics.DEMONSTRATIONS_TOPIC)
STATUS_TOPIC = topics.absolute(topics.STATUS_TOPIC)
REWARD_TOPIC = topics.absolute(topics.REWARD_TOPIC)
TRUE_REWARD_TOPIC = topics.absolute(topics.TRUE_REWARD_TOPIC)
WORLD_TOPIC = topics.absolute(topics.WORLD_TOPIC)
REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "bags" / "sample_session"
#: The sample as first recorded, before RewardGrid gained `info` (bags/README.md).
OLD_SAMPLE = REPO / "test" / "fixtures" / "old_sample_session"
BIN = Path(sys.executable).parent
T0 = 1_700_000_000_000_000_000
INPUTS = [WORLD_TOPIC, TRUE_REWARD_TOPIC, DEMONSTRATIONS_TOPIC]


# ------------------------------------------------------------------------------------ helpers
def rosbags_msg(msg: object, msgtype: str) -> object:
    """An rclpy message as a rosbags one (through CDR), for writing with rosbags directly."""
    from rclpy.serialization import serialize_message

    return get_lirl_typestore().deserialize_cdr(serialize_message(msg), msgtype)


class Problem:
    """A small world, its messages and sampled demonstrations (what a bag built here holds)."""

    def __init__(self, size: int = 8, n_expert: int = 12, n_inverted: int = 4) -> None:
        self.world = ObjectWorld.generate(size, 2, 5)
        self.world_msg = convert.world_to_msg(self.world)
        self.world_id = self.world_msg.world_id
        self.truth_msg = convert.reward_to_msg(self.world.true_reward, self.world.geometry,
                                               self.world_id, "true")
        rng = np.random.default_rng(9)
        self.demos = [
            d for count, proficiency in ((n_expert, 1.0), (n_inverted, -1.0))
            for d in sample_demonstrations(self.world.mdp, self.world.true_reward, count, 8,
                                           proficiency, rng)
        ]
        order = rng.permutation(len(self.demos))
        self.demos = [self.demos[i] for i in order]

    def demo_msg(self, i: int, **override: object) -> object:
        demo = self.demos[i]
        fields = {"states": demo.states, "actions": demo.actions,
                  "proficiency": demo.proficiency, "world_id": self.world_id,
                  "demonstrator_id": "d", "sequence": i}
        fields.update(override)
        return convert.demonstration_to_msg(**fields)

    def write(self, path: Path, demo_msgs: list | None = None, **topics: str) -> Path:
        """A finished bag (our BagWriter): world, truth, then the demonstrations 1 ms apart."""
        from rclpy.serialization import serialize_message

        names = {"world": WORLD_TOPIC, "truth": TRUE_REWARD_TOPIC,
                 "demos": DEMONSTRATIONS_TOPIC, **topics}
        msgs = demo_msgs if demo_msgs is not None else [
            self.demo_msg(i) for i in range(len(self.demos))]
        with BagWriter(path, flush_interval=None, fsync=False) as bag:
            bag.add_topic(names["world"], OBJECT_WORLD, "latched")
            bag.add_topic(names["truth"], REWARD_GRID, "latched")
            bag.add_topic(names["demos"], DEMONSTRATION, "reliable")
            bag.write(names["world"], T0, serialize_message(self.world_msg))
            bag.write(names["truth"], T0 + 1, serialize_message(self.truth_msg))
            for i, msg in enumerate(msgs):
                bag.write(names["demos"], T0 + (i + 1) * 1_000_000, serialize_message(msg))
        return path

    def direct(self, options: dict | None = None) -> OnlineLearner:
        """A fresh OnlineLearner fed this problem's demonstrations in order, refitted once."""
        learner = OnlineLearner(learner_config(options=options or {}))
        learner.set_world(self.world)
        assert learner.receive("true_reward", self.truth_msg).problem == ""
        for demo in self.demos:
            assert learner.add(demo.states.astype(np.int32), demo.actions.astype(np.int32),
                               demo.proficiency, self.world_id) is None
        assert learner.refit().report.ok
        return learner


FAST = {"scheme": "single"}  # the tests' fits: one tight run instead of random restarts


def offline(path: Path, refit_every: int = 0, **options: object) -> object:
    return replay_offline(path, OfflineOptions(learner=offline_config(
        options=dict(FAST, **options), refit_every_n=refit_every)))


def run_cli(args: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str, str]:
    code = lirl(args)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


# ----------------------------------------------------------------------------- offline replay
def test_offline_replay_of_the_sample_is_deterministic(tmp_path, capsys):
    """Same bag, same options: the same reward bit for bit and the same EVD curve."""
    outs = []
    for run in ("a", "b"):
        code, text, _ = run_cli(["replay", str(SAMPLE), "--offline", "--refit-every", "40",
                                 "--out", str(tmp_path / run), "--no-progress"], capsys)
        assert code == 0, text
        outs.append(tmp_path / run)
    assert "80 demonstrations, 80 accepted (60 at +1, 20 at -1), 0 rejected" in text
    a, b = (np.load(o / "reward.npy") for o in outs)
    assert a.tobytes() == b.tobytes() and np.all(np.isfinite(a))
    rows = [[line.split(",") for line in (o / "evd.csv").read_text().splitlines()] for o in outs]
    assert rows[0][0][:4] == ["world_id", "demonstrations", "evd", "evd_soft"]
    # early refits at 1, 2, 4, ... up to 40, then 40 accepted after the last fit, and the end
    assert [r[1] for r in rows[0][1:]] == ["1", "2", "4", "8", "16", "32", "72", "80"]
    strip = [[r[:5] + r[6:] for r in table] for table in rows]  # all but fit_seconds
    assert strip[0] == strip[1]
    assert (outs[0] / "evd.png").stat().st_size > 1000


def test_offline_replay_equals_a_direct_fit_and_holds_early_demonstrations(tmp_path):
    problem = Problem()
    path = problem.write(tmp_path / "ours")
    result = offline(path)
    direct = problem.direct(FAST)
    assert result.accepted == len(problem.demos) and result.rejected_total == 0
    assert result.reward.tobytes() == direct.state().reward.tobytes()
    assert len(result.rows) == 1 and result.rows[0].evd == direct.state().history[-1].evd

    # A bag whose demonstrations precede the world: held back until the world arrives.
    from rclpy.serialization import serialize_message

    late = tmp_path / "late_world"
    with BagWriter(late, flush_interval=None, fsync=False) as bag:
        bag.add_topic(DEMONSTRATIONS_TOPIC, DEMONSTRATION)
        bag.add_topic(WORLD_TOPIC, OBJECT_WORLD, "latched")
        for i in range(len(problem.demos)):
            bag.write(DEMONSTRATIONS_TOPIC, T0 + i, serialize_message(problem.demo_msg(i)))
        bag.write(WORLD_TOPIC, T0 + 10**9, serialize_message(problem.world_msg))
    again = offline(late)
    assert again.accepted == len(problem.demos)
    assert again.reward.tobytes() == result.reward.tobytes()


def test_offline_refit_period_counts_on_the_bags_clock():
    """refit_period offline: a refit once that much recorded time passed with new
    demonstrations, as the live timer does (0, the offline default: by count alone)."""
    from lirl_ros.runs.replay_offline import OfflineResult, ReplayLoop

    problem = Problem(n_expert=10, n_inverted=0)

    def refits_at(**settings: object) -> list[int]:
        result = OfflineResult(Path("recorded"))
        options = OfflineOptions(learner=offline_config(options=FAST, **settings))
        loop = ReplayLoop(options, result, None)
        loop.receive("world", problem.world_msg, T0)
        for i in range(len(problem.demos)):  # one demonstration a second of recorded time
            loop.receive("demonstration", problem.demo_msg(i), T0 + (i + 1) * 10**9)
        loop.finish_world()
        return [row.demonstrations for row in result.rows]

    assert refits_at(refit_every_n=0, refit_period=2.0) == [2, 4, 6, 8, 10]
    assert refits_at(refit_every_n=0, refit_period=3.0) == [3, 6, 9, 10]  # and at the end
    assert refits_at(refit_every_n=0) == [10]


def test_bag_written_by_rosbags_writer_replays_the_same(tmp_path, rclpy_context):
    """Not our BagWriter: rosbags' Writer, other topic names, no QoS metadata, and a stamp on
    every message; offline it learns what a direct fit learns, over DDS a learner counts all."""
    problem = Problem()
    store = get_lirl_typestore()
    path = tmp_path / "foreign"
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {}
    for topic, msgtype in (("/sim/world", OBJECT_WORLD), ("/expert/demos", DEMONSTRATION)):
        msgdef, digest = definition_and_hash(msgtype, store)
        conns[topic] = writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=digest)
    writer.write(conns["/sim/world"], T0,
                 bytes(store.serialize_cdr(rosbags_msg(problem.world_msg, OBJECT_WORLD),
                                           OBJECT_WORLD)))
    for i in range(len(problem.demos)):
        msg = rosbags_msg(problem.demo_msg(i), DEMONSTRATION)
        writer.write(conns["/expert/demos"], T0 + (i + 1) * 10**6,
                     bytes(store.serialize_cdr(msg, DEMONSTRATION)))
    writer.close()

    result = offline(path)
    direct = OnlineLearner(learner_config(options=FAST))
    direct.set_world(problem.world)
    for d in problem.demos:
        direct.add(d.states.astype(np.int32), d.actions.astype(np.int32), d.proficiency,
                   problem.world_id)
    direct.refit()
    assert result.accepted == len(problem.demos)
    assert result.reward.tobytes() == direct.state().reward.tobytes()

    # Over DDS into a learner node, with the topics remapped to the learner's names.
    learner = Learner(context=rclpy_context, parameter_overrides=[
        Parameter("refit_every_n", value=0), Parameter("refit_period", value=0.0)])
    player = BagPlayer(path, rate=0.0, context=rclpy_context, wait_for_subscribers=10.0,
                       remap={"/sim/world": WORLD_TOPIC,
                              "/expert/demos": DEMONSTRATIONS_TOPIC})
    with spinning(rclpy_context, learner):
        report = player.play()
        assert wait_until(lambda: learner.core.state().n_demonstrations == len(problem.demos), 20)
    assert report.published == {WORLD_TOPIC: 1, DEMONSTRATIONS_TOPIC: len(problem.demos)}
    assert learner.core.state().rejected_total == 0 and not report.unmatched
    learner.destroy_node()


# ------------------------------------------------------------------------------- DDS replay
class spinning:  # noqa: N801 - used as a with-statement, like a function
    """Spin nodes in a background thread for the duration of a with-block."""

    def __init__(self, context: object, *nodes: Node) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self.thread = threading.Thread(target=self._spin, daemon=True)

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        with contextlib.suppress(ExternalShutdownException):
            self.executor.spin()

    def __enter__(self) -> spinning:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.executor.shutdown()
        self.thread.join(10)


def wait_until(predicate: object, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def test_dds_replay_of_the_sample_into_a_learner_process(rclpy_context, capsys):
    """The README's example: a `learner` process (its default refits) learns from `lirl replay
    --fast --topics ...` as from the live session, the true reward included, so its status
    reports an EVD (the sample recorded before RewardGrid gained `info` never gave one: the
    learner could not decode its true reward)."""
    expected = {}
    for m in read_bag(SAMPLE, [DEMONSTRATIONS_TOPIC]):
        expected[m.msg.proficiency] = expected.get(m.msg.proficiency, 0) + 1
    assert expected == {1.0: 60, -1.0: 20}  # the sample session (bags/README.md)
    learner = subprocess.Popen(
        [str(BIN / "learner"), "--ros-args", "-p", "status_period:=0.2"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    probe = Node("probe", context=rclpy_context)
    statuses: list[LearnerStatus] = []
    probe.create_subscription(LearnerStatus, STATUS_TOPIC, statuses.append, qos.STATUS)
    try:
        with spinning(rclpy_context, probe):
            assert wait_until(lambda: statuses, 30), "the learner never published a status"
            code, out, _ = run_cli(["replay", str(SAMPLE), "--fast", "--topics", *INPUTS,
                                    "--wait-for-subscribers", "20", "--ack-timeout", "1"],
                                   capsys)
            assert code == 0 and "no subscriber" not in out, out
            total = sum(expected.values())
            assert wait_until(lambda: statuses[-1].demonstrations_total == total
                              and statuses[-1].has_evd and statuses[-1].refits >= 2, 60), (
                statuses[-1])
        status = statuses[-1]
    finally:
        learner.terminate()
        learner.wait(30)
    assert f"{DEMONSTRATIONS_TOPIC}: {total}" in out and "skipped" not in out, out
    got = dict(zip(status.proficiencies, status.demonstrations_per_proficiency))
    assert got == expected and status.rejected_total == 0
    assert 0 <= status.evd < 1.0, status  # zero reward: 44.72 (bags/README.md)
    assert status.world_id == next(iter(read_bag(SAMPLE, [WORLD_TOPIC]))).msg.world_id
    assert learner.returncode == 0, learner.stderr.read()


def test_dds_replay_timing_clock_topics_and_latched_late_joiner(tmp_path, rclpy_context):
    """--rate 2 halves the recorded gaps; /clock carries recorded time; the world is latched."""
    problem = Problem(n_expert=5, n_inverted=0)
    path = tmp_path / "timed"
    from rclpy.serialization import serialize_message

    with BagWriter(path, flush_interval=None, fsync=False) as bag:
        bag.add_topic(WORLD_TOPIC, OBJECT_WORLD, "latched")
        bag.add_topic(DEMONSTRATIONS_TOPIC, DEMONSTRATION)
        bag.add_topic("/unknown", "foo_msgs/msg/Bar", msgdef="int32 x\n")
        bag.write(WORLD_TOPIC, T0, serialize_message(problem.world_msg))
        for i in range(5):  # 0.2 s apart: 0.8 s recorded, 0.4 s at rate 2
            bag.write(DEMONSTRATIONS_TOPIC, T0 + (i + 1) * 200_000_000,
                      serialize_message(problem.demo_msg(i)))
        bag.write("/unknown", T0 + 5 * 200_000_000, b"\x00\x01\x00\x00\x07\x00\x00\x00")

    probe = Node("probe", context=rclpy_context)
    arrivals: list[float] = []
    clocks: list[int] = []
    probe.create_subscription(
        type(problem.demo_msg(0)), DEMONSTRATIONS_TOPIC,
        lambda m: arrivals.append(time.monotonic()), qos.DEMONSTRATIONS_SUBSCRIBER)
    probe.create_subscription(ObjectWorldMsg, WORLD_TOPIC, lambda m: None, qos.LATCHED)
    probe.create_subscription(
        Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
        QoSProfile(depth=100))
    player = BagPlayer(path, rate=2.0, clock=True, context=rclpy_context, keep_alive=True,
                       wait_for_subscribers=10.0, ack_timeout=1.0)
    reports = []
    thread = threading.Thread(target=lambda: reports.append(player.play()), daemon=True)
    with spinning(rclpy_context, probe) as spin:
        thread.start()
        assert wait_until(lambda: len(arrivals) == 5, 20)
        # A subscriber that comes after the world went out still gets it: latched.
        late: list[ObjectWorldMsg] = []
        late_node = Node("late", context=rclpy_context)
        late_node.create_subscription(ObjectWorldMsg, WORLD_TOPIC, late.append, qos.LATCHED)
        spin.executor.add_node(late_node)
        assert wait_until(lambda: late, 10), "late subscriber did not get the latched world"
        player.stop()
        thread.join(10)
    report = reports[0]
    assert late[0].world_id == problem.world_id
    assert report.published == {WORLD_TOPIC: 1, DEMONSTRATIONS_TOPIC: 5}
    assert "/unknown" in report.skipped_topics and "foo_msgs/msg/Bar" in report.skipped_topics[
        "/unknown"]
    span = arrivals[-1] - arrivals[0]
    # Recorded 0.8 s apart at rate 2: 0.4 s; the upper bound stays below the unscaled 0.8 s.
    assert 0.6 * 0.4 < span < 0.7, span
    assert clocks == sorted(clocks) and clocks[0] >= T0 and clocks[-1] <= T0 + 10**9
    stamps = {T0 + (i + 1) * 200_000_000 for i in range(5)}
    assert stamps <= set(clocks)  # every message is preceded by its recorded time


# ---------------------------------------------------------------------------------- bad bags
@pytest.mark.parametrize("mode", [["--offline", "--no-progress"], ["--fast"]])
def test_unusable_bags_are_clear_errors(tmp_path, capsys, mode):
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "garbage.mcap").write_bytes(b"this is not an mcap file at all" * 10)
    text = tmp_path / "text"
    text.mkdir()
    (text / "README").write_text("no bag here")
    plain = tmp_path / "plain.txt"
    plain.write_text("hello")
    live = Problem().write(tmp_path / "live")
    (live / "metadata.yaml").unlink()  # looks unfinished...
    (live / LOCK_NAME).write_text(f'{{"pid": {os.getpid()}, "host": "{os.uname().nodename}"}}')
    cases = {
        tmp_path / "missing": "no such file or directory",
        garbage: "not an MCAP file",
        text: "not a bag",
        plain: "expected a rosbag2 bag directory",
        live: "still being recorded",
    }
    for path, message in cases.items():
        code, _, err = run_cli(["replay", str(path), *mode], capsys)
        assert code == 2, path
        assert err.startswith("lirl: error:") and message in err, err


def test_offline_needs_a_world_and_demonstrations(tmp_path, capsys):
    problem = Problem()
    from rclpy.serialization import serialize_message

    no_world = tmp_path / "no_world"
    with BagWriter(no_world, flush_interval=None, fsync=False) as bag:
        bag.add_topic(DEMONSTRATIONS_TOPIC, DEMONSTRATION)
        bag.write(DEMONSTRATIONS_TOPIC, T0, serialize_message(problem.demo_msg(0)))
    code, _, err = run_cli(["replay", str(no_world), "--offline"], capsys)
    assert code == 2 and "no lirl_interfaces/msg/ObjectWorld message" in err

    no_demos = problem.write(tmp_path / "no_demos", demo_msgs=[])
    code, _, err = run_cli(["replay", str(no_demos), "--offline"], capsys)
    assert code == 2 and "no lirl_interfaces/msg/Demonstration message" in err

    bad_world_msg = convert.world_to_msg(problem.world)
    bad_world_msg.feature_kind = "sparkly"
    bad = tmp_path / "bad_world"
    with BagWriter(bad, flush_interval=None, fsync=False) as bag:
        bag.add_topic(WORLD_TOPIC, OBJECT_WORLD, "latched")
        bag.add_topic(DEMONSTRATIONS_TOPIC, DEMONSTRATION)
        bag.write(WORLD_TOPIC, T0, serialize_message(bad_world_msg))
        bag.write(DEMONSTRATIONS_TOPIC, T0 + 1, serialize_message(problem.demo_msg(0)))
    code, _, err = run_cli(["replay", str(bad), "--offline"], capsys)
    assert code == 2 and "no usable" in err and "sparkly" in err

    code, _, err = run_cli(["replay", str(no_demos), "--offline", "--topics", "/nope"], capsys)
    assert code == 2 and "/nope" in err


def test_invalid_demonstrations_are_counted_and_the_rest_learned(tmp_path, capsys):
    problem = Problem()
    n = len(problem.demos)
    msgs = [problem.demo_msg(i) for i in range(n)]
    msgs += [
        problem.demo_msg(0, states=np.array([0, 1, 999]), actions=np.array([0, 1, 2])),
        problem.demo_msg(1, states=np.array([0, 1]), actions=np.array([0])),
        problem.demo_msg(2, actions=np.full(8, 7)),
        problem.demo_msg(3, proficiency=2.0),
        problem.demo_msg(4, world_id="another-world"),
    ]
    path = problem.write(tmp_path / "invalid", demo_msgs=msgs)
    result = offline(path)
    assert result.demonstrations_seen == n + 5 and result.accepted == n
    assert result.rejected == {"bad indices": 2, "length mismatch": 1, "bad proficiency": 1,
                               "world mismatch": 1}
    assert result.reward.tobytes() == offline(problem.write(tmp_path / "clean")).reward.tobytes()
    code, out, _ = run_cli(["replay", str(path), "--offline", "--refit-every", "0",
                            "--out", str(tmp_path / "o"), "--no-progress", "--no-plot"], capsys)
    assert code == 0 and f"{n} accepted" in out and "5 rejected" in out
    assert "rejected (bad indices): 2" in out


def test_truncated_bag_replays_its_complete_part_and_is_left_as_it_was(tmp_path, capsys):
    problem = Problem(n_expert=40, n_inverted=10)
    path = tmp_path / "cut"
    from rclpy.serialization import serialize_message

    bag = BagWriter(path, flush_interval=None, fsync=False).open()
    bag.add_topic(WORLD_TOPIC, OBJECT_WORLD, "latched")
    bag.add_topic(DEMONSTRATIONS_TOPIC, DEMONSTRATION)
    bag.write(WORLD_TOPIC, T0, serialize_message(problem.world_msg))
    sizes = []
    for i in range(50):
        bag.write(DEMONSTRATIONS_TOPIC, T0 + i + 1, serialize_message(problem.demo_msg(i)))
        if i in (19, 39):
            sizes.append(bag.flush().bytes)  # two complete chunks: 20 and 40 demonstrations in
    mcap = path / "cut.mcap"
    bag._writer = None  # drop the writer as a crash would: no summary, no metadata.yaml
    (path / LOCK_NAME).unlink()
    with mcap.open("r+b") as fh:
        fh.truncate((sizes[0] + sizes[1]) // 2)  # cut inside the second chunk
    before = sorted((p.name, p.stat().st_size) for p in path.iterdir())

    code, out, err = run_cli(["replay", str(path), "--offline", "--refit-every", "0",
                              "--out", str(tmp_path / "o"), "--no-progress", "--no-plot"],
                             capsys)
    assert code == 0 and "unfinished recording" in err and "lirl bag repair" in err
    assert "20 demonstrations, 20 accepted" in out
    assert sorted((p.name, p.stat().st_size) for p in path.iterdir()) == before  # untouched


def test_unknown_types_and_undecodable_topics_are_skipped(tmp_path, capsys):
    problem = Problem()
    path = tmp_path / "mixed"
    from rclpy.serialization import serialize_message

    with BagWriter(path, flush_interval=None, fsync=False) as bag:
        bag.add_topic(WORLD_TOPIC, OBJECT_WORLD, "latched")
        bag.add_topic(DEMONSTRATIONS_TOPIC, DEMONSTRATION)
        bag.add_topic("/odd", "foo_msgs/msg/Bar", msgdef="int32 x\n")
        bag.write(WORLD_TOPIC, T0, serialize_message(problem.world_msg))
        bag.write("/odd", T0 + 1, b"\x00\x01\x00\x00\x07\x00\x00\x00")
        for i in range(len(problem.demos)):
            bag.write(DEMONSTRATIONS_TOPIC, T0 + 2 + i, serialize_message(problem.demo_msg(i)))
        bag.write(DEMONSTRATIONS_TOPIC, T0 + 10**6, b"\x00\x01\x00\x00garbage")
    result = offline(path)
    assert result.ignored_topics == {"/odd": "foo_msgs/msg/Bar"}
    assert result.accepted == len(problem.demos)
    assert result.unreadable == {DEMONSTRATIONS_TOPIC: 1}
    code, out, _ = run_cli(["replay", str(path), "--offline", "--no-progress", "--no-plot",
                            "--out", str(tmp_path / "o")], capsys)
    assert code == 0 and f"unreadable messages on {DEMONSTRATIONS_TOPIC}: 1" in out


def test_dds_replay_options_are_checked(tmp_path, capsys):
    problem = Problem()
    path = problem.write(tmp_path / "ok")
    code, _, err = run_cli(["replay", str(path), "--rate", "-1"], capsys)
    assert code == 2 and "--rate" in err
    code, _, err = run_cli(["replay", str(path), "--fast", "--topics", "/nope"], capsys)
    assert code == 2 and "/nope" in err
    code, _, err = run_cli(["replay", str(path), "--offline", "--clock"], capsys)
    assert code == 2 and "--clock" in err
    code, _, err = run_cli(["replay", str(path), "--offline", "--option", "scheme"], capsys)
    assert code == 2 and "--option" in err and "KEY=VALUE" in err


def test_replay_console_script_runs(tmp_path):
    """`replay BAG` (the ros2-run executable) over DDS with nobody listening: exits 0."""
    path = Problem(n_expert=3, n_inverted=0).write(tmp_path / "tiny")
    done = subprocess.run(
        [str(BIN / "replay"), str(path), "--fast", "--wait-for-subscribers", "0",
         "--ack-timeout", "0"], capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    assert f"{DEMONSTRATIONS_TOPIC}: 3" in done.stdout
    bad = subprocess.run([str(BIN / "replay"), str(tmp_path / "nope")], capture_output=True,
                         text=True, timeout=60, env=dict(os.environ))
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


def test_sample_bag_is_small_complete_and_of_todays_types():
    """The sample is a recording of today's `lirl session`: the viewer topics, chunk CRCs,
    ros_distro kilted in metadata.yaml and in the MCAP's own metadata record, and every message
    decodes with today's types (what a live learner has)."""
    from test_bags import mcap_distros

    size = sum(p.stat().st_size for p in SAMPLE.iterdir())
    assert size < 5 * 2**20
    info = bag_info(SAMPLE)
    viewers = [topics.REWARD_MAP_TOPIC, topics.PATH_TOPIC, topics.MARKERS_TOPIC]
    assert set(INPUTS) | {topics.absolute(t) for t in viewers} <= set(info.topics)
    assert info.ros_distro == "kilted" and info.crc.startswith("all ") and not info.damage
    assert mcap_distros(SAMPLE / "sample_session.mcap") == [("serialized_metadata", "kilted")]
    with BagReader(SAMPLE) as reader:
        assert reader.changed_definitions() == {}
        problems = {m.topic: why for m in reader.messages(decode=False)
                    if (why := decode_problem(m.raw, m.msgtype))}
    assert problems == {}


def test_replays_of_a_bag_older_than_todays_types_warn_once_per_topic(
        tmp_path, rclpy_context, caplog):
    """test/fixtures/old_sample_session (the sample recorded before RewardGrid gained `info`
    and LearnerStatus its estimates): offline replay reads its true reward with the bag's own
    definition and says, once, that a live learner could not; DDS replay does not publish what
    no subscriber could decode, warns once per topic and counts each; its demonstrations (no
    request_id yet) go out upgraded."""
    caplog.set_level(logging.WARNING, logger="lirl_ros.bags.compat")
    result = replay_offline(OLD_SAMPLE, OfflineOptions(learner=offline_config(
        refit_every_n=0, options=FAST)))
    assert result.outdated == {TRUE_REWARD_TOPIC: 1} and result.accepted == 80
    assert result.rows and result.rows[-1].ok and result.rows[-1].evd < 1.0  # learned all the same
    warned = [r.getMessage() for r in caplog.records if r.name == "lirl_ros.bags.compat"]
    assert len(warned) == 1 and f"{TRUE_REWARD_TOPIC}: a recorded {REWARD_GRID} does not " \
        "decode with today's definition (recorded before the type changed: today's has info)" \
        in warned[0], warned
    assert f"messages today's type does not decode on {TRUE_REWARD_TOPIC}: 1" in result.summary()
    write_outputs(result, tmp_path / "out", "lirl", "old", plots=False)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["outdated"] == {TRUE_REWARD_TOPIC: 1}

    caplog.clear()
    report = BagPlayer(OLD_SAMPLE, rate=0.0, context=rclpy_context, wait_for_subscribers=0.0,
                       ack_timeout=0.0).play()
    assert report.outdated == {TRUE_REWARD_TOPIC: 1, REWARD_TOPIC: 10, STATUS_TOPIC: 21}
    assert report.published == {WORLD_TOPIC: 1, DEMONSTRATIONS_TOPIC: 80, TRUE_REWARD_TOPIC: 0,
                                REWARD_TOPIC: 0, STATUS_TOPIC: 0}
    warned = [r.getMessage() for r in caplog.records if r.name == "lirl_ros.bags.compat"]
    assert sorted(w.split(": ")[1] for w in warned) == sorted(report.outdated), warned
    assert all("not published: no subscriber could read it" in w for w in warned)
    assert (f"skipped 21 message(s) on {STATUS_TOPIC}: today's type does not decode them "
            "(recorded before the type changed: today's has refit_start") in str(report)


def test_dds_replay_skips_an_empty_payload_and_delivers_the_rest(tmp_path, rclpy_context):
    """A 0-byte payload, published, silences Fast DDS's writer towards another process for
    every later message (the learner counted 10 of 80): replay skips and counts it."""
    from rclpy.serialization import serialize_message

    problem = Problem(n_expert=30, n_inverted=10)
    n = len(problem.demos)
    msgs = [serialize_message(problem.demo_msg(i)) for i in range(n)]
    msgs[5] = b""
    path = tmp_path / "empty"
    with BagWriter(path, flush_interval=None, fsync=False) as bag:
        bag.add_topic(WORLD_TOPIC, OBJECT_WORLD, "latched")
        bag.add_topic(DEMONSTRATIONS_TOPIC, DEMONSTRATION, "reliable")
        bag.write(WORLD_TOPIC, T0, serialize_message(problem.world_msg))
        for i, raw in enumerate(msgs):
            bag.write(DEMONSTRATIONS_TOPIC, T0 + (i + 1) * 1_000, raw)
    learner = subprocess.Popen(
        [str(BIN / "learner"), "--ros-args", "-p", "refit_every_n:=0", "-p", "refit_period:=0.0",
         "-p", "status_period:=0.2"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    probe = Node("empty_probe", context=rclpy_context)
    statuses: list[LearnerStatus] = []
    probe.create_subscription(LearnerStatus, STATUS_TOPIC, statuses.append, qos.STATUS)
    try:
        with spinning(rclpy_context, probe):
            assert wait_until(lambda: statuses, 30), "the learner never published a status"
            player = BagPlayer(path, rate=0.0, context=rclpy_context, wait_for_subscribers=20.0,
                               ack_timeout=5.0, node_name="empty_replay")
            report = player.play()
            wait_until(lambda: statuses[-1].demonstrations_total == n - 1, 10)
        status = statuses[-1]
    finally:
        learner.terminate()
        learner.wait(30)
    assert status.demonstrations_total == n - 1, (status, str(report))
    assert report.empty == {DEMONSTRATIONS_TOPIC: 1}
    assert report.published[DEMONSTRATIONS_TOPIC] == n - 1
    assert report.delivered and "skipped 1 empty payload" in str(report)


def test_dds_replay_exits_1_when_subscribers_did_not_acknowledge(tmp_path, monkeypatch, capsys):
    import argparse

    from lirl_ros.nodes import replay as replay_node
    from lirl_ros.nodes.replay import ReplayReport
    from lirl_ros.nodes.replay_options import add_replay_arguments

    def fake_play(player, ros_args=None):
        return ReplayReport(player.bag, published={DEMONSTRATIONS_TOPIC: 80},
                            unacknowledged=[DEMONSTRATIONS_TOPIC])

    monkeypatch.setattr(replay_node, "play_with_rclpy", fake_play)
    parser = argparse.ArgumentParser()
    add_replay_arguments(parser)
    assert replay_node.run_replay(parser.parse_args([str(SAMPLE)])) == 1
    assert "did not acknowledge" in capsys.readouterr().err
    monkeypatch.setattr(replay_node, "play_with_rclpy", lambda p, r=None: ReplayReport(p.bag))
    assert replay_node.run_replay(parser.parse_args([str(SAMPLE)])) == 0


def test_building_the_lirl_parser_does_not_import_rclpy():
    code = ("import sys; from lirl_ros.cli import main\n"
            "try:\n    main(['replay', '--help'])\nexcept SystemExit:\n    pass\n"
            "print('rclpy' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ))
    assert done.stdout.strip().splitlines()[-1] == "False", done.stderr
