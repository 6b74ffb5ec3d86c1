"""Round trip: record a live session in-process, replay it offline, learn the same reward.

The session (simulator, expert and inverted demonstrators, learner, recorder and a spy that
keeps every demonstration it sees, all on the session's one executor, over DDS on loopback)
runs with refits off while streaming (refit_every_n = 0, refit_period = 0), so the live learner
fits exactly once, cold, on everything, at the end. Offline replay with --refit-every 0 fits
exactly once, cold, at the end too: an identical schedule, so rewards must agree bit for bit.
(With refits while streaming, the live warm-start chain depends on when each refit happened to
run; the offline chain does not, so only a final cold fit is comparable.)

Counts are per proficiency level, accumulated in each demonstrator's publishing order, which
DDS keeps per writer; levels are ordered by first arrival, so the inverted demonstrator is
made slower to start (its first demonstration comes 3 expert periods later).
"""

from __future__ import annotations

import threading

import numpy as np
from lirl_interfaces.msg import Demonstration as DemonstrationMsg
from rclpy.node import Node
from rclpy.parameter import Parameter

from lirl_ros.bags import BagReader
from lirl_ros.core.online.config import learner_config
from lirl_ros.core.online.learner import OnlineLearner
from lirl_ros.nodes import qos
from lirl_ros.nodes.recorder import Recorder
from lirl_ros.nodes.topics import (
    DEMONSTRATIONS_TOPIC,
    MARKERS_TOPIC,
    PATH_TOPIC,
    REWARD_MAP_TOPIC,
    TRUE_REWARD_TOPIC,
    WORLD_TOPIC,
    absolute,
)
from lirl_ros.runs.replay_offline import OfflineOptions, offline_config, replay_offline
from lirl_ros.runs.session import Session, SessionConfig


def fields(msg: object) -> tuple:
    """A Demonstration's scalar fields and header stamp (ns), rclpy- or rosbags-decoded."""
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return (str(msg.demonstrator_id), str(msg.world_id), int(msg.sequence),
            float(msg.proficiency), stamp)


class Spy(Node):
    """Every demonstration on the wire, in arrival order (KEEP_ALL: none dropped)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("spy", **kwargs)
        self.lock = threading.Lock()
        self.demos: list[DemonstrationMsg] = []
        self.create_subscription(DemonstrationMsg, DEMONSTRATIONS_TOPIC, self._on_demo,
                                 qos.DEMONSTRATIONS_SUBSCRIBER)

    def _on_demo(self, msg: DemonstrationMsg) -> None:
        with self.lock:
            self.demos.append(msg)


def key(demo: object) -> tuple[str, int]:
    return str(demo.demonstrator_id), int(demo.sequence)


def test_record_live_session_then_replay_offline_gives_the_same(tmp_path, ros_domain_id):
    options = "scheme=single"
    config = SessionConfig(
        demos=40, size=8, seed=3, negative_fraction=0.25, expert_rate=100.0, inverted_rate=30.0,
        refit_every_n=0, refit_period=0.0, options=options, domain_id=ros_domain_id,
    )
    bag = tmp_path / "session"
    session = Session(config)
    recorder = session.add_node(Recorder(context=session.context, parameter_overrides=[
        Parameter("output", value=str(bag)), Parameter("flush_interval", value=0.5)]))
    spy = session.add_node(Spy(context=session.context))
    result = session.run()
    live = session.learner.core

    # The live learner: every demonstration, one cold fit at the end.
    assert not result.interrupted and result.n_demonstrations == 40 and result.rejected == 0
    assert len(result.reports) == 1 and result.reports[0].ok
    assert result.reports[0].n_demonstrations == 40
    assert recorder.bag.flushed_count == recorder.bag.message_count  # closed: all on disk

    # Same demonstrations: what went over the wire is what the bag holds, fields equal.
    with BagReader(bag) as reader:
        topics = reader.topics()
        recorded = [m.msg for m in reader.messages([absolute(DEMONSTRATIONS_TOPIC)])]
        world_msg = next(m.msg for m in reader.messages([absolute(WORLD_TOPIC)]))
        assert reader.offered_qos(absolute(WORLD_TOPIC)).latched
    assert topics[absolute(DEMONSTRATIONS_TOPIC)].count == 40
    assert topics[absolute(WORLD_TOPIC)].count == 1 and topics[absolute(TRUE_REWARD_TOPIC)].count == 1
    wire = {key(m): m for m in spy.demos}
    assert len(wire) == 40 and sorted(wire) == sorted(key(m) for m in recorded)
    for msg in recorded:
        got, want = msg, wire[key(msg)]
        assert fields(got) == fields(want)
        np.testing.assert_array_equal(np.asarray(got.states), np.asarray(want.states))
        np.testing.assert_array_equal(np.asarray(got.actions), np.asarray(want.actions))
    for who in ("expert_demonstrator", "inverted_demonstrator"):  # per-writer order kept
        order = [int(m.sequence) for m in recorded if m.demonstrator_id == who]
        assert order == list(range(len(order))) and len(order) > 0, who
    assert len(recorded) == 40

    # Offline replay: the same counts and, with the same (single, final) refit, the same reward.
    replayed = replay_offline(bag, OfflineOptions(learner=offline_config(
        options={"scheme": "single"}, seed=config.seed, refit_every_n=0)))
    counts, live_counts = replayed.learner.demonstrations(), live.demonstrations()
    assert replayed.world_id == live.state().world_id and replayed.accepted == 40
    np.testing.assert_array_equal(counts.proficiencies, live_counts.proficiencies)
    for name in ("state_action", "discounted_visits", "start_counts", "n_demonstrations"):
        assert getattr(counts, name).tobytes() == getattr(live_counts, name).tobytes(), name
    assert replayed.reward.tobytes() == result.reward.tobytes()
    assert len(replayed.rows) == 1 and replayed.rows[0].evd == result.reports[0].evd

    # And a fresh OnlineLearner fed the live demonstrations in their arrival order agrees.
    fresh = OnlineLearner(learner_config(options={"scheme": "single"}, seed=config.seed))
    assert fresh.receive("world", world_msg).new
    for msg in spy.demos:
        assert fresh.receive("demonstration", msg).rejection is None
    assert fresh.refit().report.ok
    assert fresh.state().reward.tobytes() == result.reward.tobytes()


def test_session_command_records_by_default_and_replays(ros_domain_id, tmp_path, capsys):
    """`lirl session` records into OUT/bag unless --no-record; the bag replays offline."""
    from lirl_ros import cli

    common = ["session", "--size", "8", "--demos", "12", "--rate", "60", "--option",
              "scheme=single", "--domain-id", str(ros_domain_id)]
    assert cli.main([*common, "--out", str(tmp_path / "a")]) == 0
    assert "recording to" in capsys.readouterr().err
    # viewer-ready: the topics RViz and Foxglove draw natively are in it, and its distro
    with BagReader(tmp_path / "a" / "bag") as reader:
        recorded = reader.topics()
        distro = reader.info().ros_distro
    for topic in (REWARD_MAP_TOPIC, PATH_TOPIC, MARKERS_TOPIC):
        assert recorded[absolute(topic)].count >= 1, (topic, sorted(recorded))
    assert recorded[absolute(MARKERS_TOPIC)].msgtype == "visualization_msgs/msg/MarkerArray"
    assert distro == "kilted"
    assert cli.main(["replay", str(tmp_path / "a" / "bag"), "--offline", "--refit-every", "0",
                     "--no-progress", "--no-plot", "--out", str(tmp_path / "r")]) == 0
    assert "12 demonstrations, 12 accepted (9 at +1, 3 at -1), 0 rejected" in (
        capsys.readouterr().out)
    assert cli.main([*common, "--out", str(tmp_path / "b"), "--no-record"]) == 0
    assert not (tmp_path / "b" / "bag").exists()
    (tmp_path / "taken").mkdir()
    assert cli.main([*common, "--out", str(tmp_path / "c"), "--record",
                     str(tmp_path / "taken")]) == 2
    assert "exists already" in capsys.readouterr().err
