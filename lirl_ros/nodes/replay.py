"""replay: publishes a recorded bag's topics over DDS in recorded order, as the recording had them.

Usage (console script, also `lirl replay BAG`):
  replay BAG [--rate R | --fast] [--topics T ...] [--clock] [--keep-alive] [--ros-args ...]

Messages go out as the recorded CDR bytes (no decode/encode), each topic with the QoS its
publishers offered when it was recorded: latched topics (TRANSIENT_LOCAL) are published latched
again, so a node started late still gets the world. Streams keep a deep KeepLast queue
(--queue-depth, default 1000) so an as-fast-as-possible replay does not outrun a reliable
KEEP_ALL subscriber such as the learner's. Before the first message the player waits (up to
--wait-for-subscribers seconds) until every replayed topic has a subscriber, and a latched
message is acknowledged before the next one goes out, so a subscriber gets the world before
the demonstrations that refer to it. With --clock, /clock (rosgraph_msgs/Clock) carries the
recorded time, for nodes running with use_sim_time. A message that today's type cannot decode
(a bag recorded before the type changed) is not published, since no subscriber could read it:
it is counted in the report and warned about once per topic (lirl_ros.bags.compat).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from lirl_ros.bags import OBJECT_WORLD, OCCUPANCY_GRID, REWARD_GRID, BagError, TopicQos
from lirl_ros.bags.playback import OpenedBag, Pacer, open_for_replay
from lirl_ros.nodes.recorder import KNOWN_TOPICS, message_class
from lirl_ros.nodes.replay_options import add_replay_arguments
from lirl_ros.nodes.runner import RosInitError, init_rclpy

#: Types whose topics are state, not a stream (worlds, maps and layers, reward grids): played
#: latched, as their publishers offer them, even from a bag without QoS metadata.
LATCHED_TYPES = frozenset({OBJECT_WORLD, OCCUPANCY_GRID, REWARD_GRID})

__all__ = ["BagPlayer", "ReplayReport", "add_replay_arguments", "main", "player_from_args"]

log = logging.getLogger(__name__)

CLOCK_TOPIC = "/clock"
#: Longest single sleep, so a stop request or Ctrl-C is seen promptly.
MAX_SLEEP = 0.05
#: Every CDR payload starts with a 4-byte encapsulation header; anything shorter is not a
#: message. Published, an empty payload silences the Fast DDS writer for everything after it.
MIN_PAYLOAD = 4
#: Shortest wait for acknowledgements that can tell loss from slowness: Fast DDS's reliable
#: writers announce their last samples in a heartbeat every 3 s, and subscribers acknowledge
#: them only then (docs/bags.md, "Damaged bags").
ACK_FLOOR = 3.5


@dataclass
class ReplayReport:
    """What a replay published, and what it could not."""

    bag: Path
    published: dict[str, int] = field(default_factory=dict)
    skipped_topics: dict[str, str] = field(default_factory=dict)  # topic -> why
    note: str = ""
    seconds: float = 0.0
    clock_messages: int = 0
    unmatched: list[str] = field(default_factory=list)  # topics nobody subscribed to in time
    unacknowledged: list[str] = field(default_factory=list)
    empty: dict[str, int] = field(default_factory=dict)  # topic -> payloads not published
    outdated: dict[str, int] = field(default_factory=dict)  # topic -> not decodable today
    outdated_why: dict[str, str] = field(default_factory=dict)  # topic -> the first one's why
    interrupted: bool = False

    @property
    def delivered(self) -> bool:
        """False when a reliable subscriber did not acknowledge everything that was sent."""
        return not self.unacknowledged

    @property
    def total(self) -> int:
        return sum(self.published.values())

    def __str__(self) -> str:
        lines = [f"replayed {self.total} messages from {self.bag} in {self.seconds:.2f} s"]
        lines += [f"  {t}: {n}" for t, n in sorted(self.published.items())]
        if self.clock_messages:
            lines.append(f"  {CLOCK_TOPIC}: {self.clock_messages} (recorded time)")
        lines += [f"  skipped {t}: {why}" for t, why in sorted(self.skipped_topics.items())]
        lines += [f"  skipped {n} empty payload(s) on {t} (shorter than a CDR header; never "
                  "published)" for t, n in sorted(self.empty.items())]
        lines += [f"  skipped {n} message(s) on {t}: today's type does not decode them "
                  f"(recorded before the type changed: {self.outdated_why[t]}); never published"
                  for t, n in sorted(self.outdated.items())]
        if self.unmatched:
            lines.append(f"  no subscriber in time on: {', '.join(self.unmatched)}")
        if self.unacknowledged:
            lines.append(f"  not acknowledged by every subscriber: {', '.join(self.unacknowledged)}")
        if self.interrupted:
            lines.append("  interrupted before the end")
        return "\n".join(lines)


def publisher_qos(
    recorded: TopicQos | None, queue_depth: int, latched_default: bool = False
) -> QoSProfile:
    """The recorded offered QoS; streams get at least queue_depth of KeepLast history.

    A bag without QoS for a topic (written by other tools) gets rclpy's reliable default, or
    the latched profile when latched_default (the package's latched topics, --latched).
    """
    if recorded is None:
        recorded = TopicQos(depth=1, durability="transient_local") if latched_default else (
            TopicQos())
    values = recorded.policy_values()
    profile = QoSProfile(**values)
    profile.history = HistoryPolicy.KEEP_LAST
    if recorded.latched:
        profile.depth = max(1, int(recorded.depth))
    else:
        profile.depth = max(int(recorded.depth), int(queue_depth), 1)
    return profile


class BagPlayer:
    """Publishes one bag through a node of its own; play() runs in the calling thread.

    Used by the `replay` executable and `lirl replay`, and by tests with their own context.
    Publishing needs no executor (DDS runs its own threads), so nothing here spins.
    """

    def __init__(
        self,
        bag: Path | str,
        *,
        rate: float = 1.0,
        topics: Sequence[str] | None = None,
        clock: bool = False,
        clock_hz: float = 50.0,
        wait_for_subscribers: float = 5.0,
        queue_depth: int = 1000,
        ack_timeout: float = 5.0,
        keep_alive: bool = False,
        remap: dict[str, str] | None = None,
        latched: Sequence[str] = (),
        context: Context | None = None,
        node_name: str = "replay",
        progress: bool = False,
    ) -> None:
        if rate < 0:
            raise ValueError(f"--rate must be >= 0 (0 = as fast as possible), got {rate}")
        if clock_hz <= 0:
            raise ValueError(f"--clock-hz must be > 0, got {clock_hz}")
        if queue_depth < 1 or ack_timeout < 0 or wait_for_subscribers < 0:
            raise ValueError("--queue-depth must be >= 1, --ack-timeout and "
                             "--wait-for-subscribers >= 0")
        self.bag = Path(bag)
        self.rate = float(rate)
        self.topics = list(topics) if topics else None
        self.clock = clock
        self.clock_hz = float(clock_hz)
        self.wait_for_subscribers = float(wait_for_subscribers)
        self.queue_depth = int(queue_depth)
        self.ack_timeout = float(ack_timeout)
        self.keep_alive = keep_alive
        self.remap = dict(remap or {})
        self.latched = set(latched)
        self.context = context
        self.node_name = node_name
        self.progress = progress
        self.stop_event = threading.Event()
        self.node: Node | None = None

    def stop(self) -> None:
        """Ask a running play() to stop after the current message (thread-safe)."""
        self.stop_event.set()

    # ------------------------------------------------------------------------ play
    def play(self) -> ReplayReport:
        """Publish the bag once (BagError for bags that cannot be read at all)."""
        with open_for_replay(self.bag) as opened:
            report = ReplayReport(self.bag, note=opened.note)
            node = Node(self.node_name, context=self.context)
            self.node = node
            try:
                self._play(opened, node, report)
            finally:
                self.node = None
                node.destroy_node()
        return report

    def _publishers(self, opened: OpenedBag, node: Node, report: ReplayReport) -> dict:
        reader = opened.reader
        summaries = reader.topics()
        if self.topics is not None:
            missing = sorted(set(self.topics) - set(summaries))
            if missing:
                raise BagError(
                    opened.path,
                    f"topics not in the bag: {', '.join(missing)} "
                    f"(it has {', '.join(summaries) or 'none'})",
                )
            summaries = {t: s for t, s in summaries.items() if t in self.topics}
        publishers: dict[str, Publisher] = {}
        known = {node.resolve_topic_name(name): k for name, k in KNOWN_TOPICS.items()}
        for topic, summary in summaries.items():
            try:
                cls = message_class(summary.msgtype)
            except (ImportError, AttributeError, ValueError) as error:
                report.skipped_topics[topic] = (
                    f"message type {summary.msgtype} is not installed here ({error}); "
                    f"{summary.count} messages not published"
                )
                continue
            name = self.remap.get(topic, topic)
            package = known.get(node.resolve_topic_name(name))
            latched = name in self.latched or summary.msgtype in LATCHED_TYPES or (
                package is not None
                and package.offered.durability == DurabilityPolicy.TRANSIENT_LOCAL)
            recorded = None if name in self.latched else reader.offered_qos(topic)
            profile = publisher_qos(recorded, self.queue_depth, latched)
            publishers[topic] = node.create_publisher(cls, name, profile)
            report.published[name] = 0
        return publishers

    def _wait_for_matches(self, publishers: dict[str, Publisher], report: ReplayReport) -> None:
        """Until each topic has a subscriber or the timeout passes (DDS discovery takes time)."""
        deadline = time.monotonic() + self.wait_for_subscribers
        while not self.stop_event.is_set():
            waiting = [p.topic_name for p in publishers.values() if p.get_subscription_count() == 0]
            if not waiting:
                return
            if time.monotonic() >= deadline:
                report.unmatched = sorted(waiting)
                return
            time.sleep(0.02)

    def _play(self, opened: OpenedBag, node: Node, report: ReplayReport) -> None:
        publishers = self._publishers(opened, node, report)
        clock_pub = None
        if self.clock:
            from rosgraph_msgs.msg import Clock

            # RELIABLE offers what both rclpy's best-effort time source and reliable
            # subscribers ask for.
            clock_pub = node.create_publisher(
                Clock, CLOCK_TOPIC,
                QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE),
            )
        if not publishers:
            return
        if self.wait_for_subscribers > 0:
            self._wait_for_matches(publishers, report)
        latched = {t for t, p in publishers.items() if p.qos_profile.durability
                   == DurabilityPolicy.TRANSIENT_LOCAL}
        pacer = Pacer(self.rate)
        bar = _progress_bar(self.progress, sum(s.count for t, s in opened.reader.topics().items()
                                               if t in publishers))
        started = time.monotonic()
        next_clock = 0.0
        today = opened.today_types("not published: no subscriber could read it")
        try:
            for message in opened.reader.messages(list(publishers), decode=False):
                if self.stop_event.is_set():
                    report.interrupted = True
                    break
                due = pacer.due(message.timestamp_ns)
                while (now := time.monotonic()) < due and not self.stop_event.is_set():
                    if clock_pub is not None and now >= next_clock:
                        virtual = min(pacer.virtual_ns(now), message.timestamp_ns)
                        clock_pub.publish(_clock_msg(virtual))
                        report.clock_messages += 1
                        next_clock = now + 1.0 / self.clock_hz
                    wake = due if clock_pub is None else min(due, next_clock)
                    time.sleep(max(0.0, min(MAX_SLEEP, wake - now)))
                if self.stop_event.is_set():
                    report.interrupted = True
                    break
                if clock_pub is not None:
                    clock_pub.publish(_clock_msg(message.timestamp_ns))
                    report.clock_messages += 1
                publisher = publishers[message.topic]
                if len(message.raw) < MIN_PAYLOAD:
                    report.empty[publisher.topic_name] = report.empty.get(
                        publisher.topic_name, 0) + 1
                    if bar is not None:
                        bar.update(1)
                    continue
                raw = today.today_bytes(message)
                if raw is None:  # a subscriber would drop it: counted and warned about instead
                    if bar is not None:
                        bar.update(1)
                    continue
                publisher.publish(raw)
                report.published[publisher.topic_name] += 1
                if message.topic in latched:  # delivered before what refers to it
                    publisher.wait_for_all_acked(Duration(seconds=min(1.0, self.ack_timeout)))
                if bar is not None:
                    bar.update(1)
        except KeyboardInterrupt:
            report.interrupted = True
        finally:
            if bar is not None:
                bar.close()
        report.seconds = time.monotonic() - started
        report.outdated = {publishers[t].topic_name: n for t, n in today.undecodable.items()}
        report.outdated_why = {publishers[t].topic_name: why for t, why in today.reasons.items()}
        for topic, n in opened.reader.skipped.items():
            report.skipped_topics.setdefault(topic, f"{n} messages unreadable")
        if not report.interrupted:
            self._finish(publishers, report)

    def _finish(self, publishers: dict[str, Publisher], report: ReplayReport) -> None:
        """Wait for reliable subscribers to acknowledge; optionally stay up for late joiners.

        --ack-timeout 0 does not wait (and claims nothing); shorter waits than ACK_FLOOR are
        raised to it, since below it a subscriber that got everything still looks behind.
        """
        wait = max(self.ack_timeout, ACK_FLOOR) if self.ack_timeout > 0 else 0.0
        deadline = time.monotonic() + wait
        try:
            for publisher in publishers.values():
                if publisher.qos_profile.reliability != ReliabilityPolicy.RELIABLE or not wait:
                    continue
                left = max(0.0, deadline - time.monotonic())
                if not publisher.wait_for_all_acked(Duration(seconds=left)):
                    report.unacknowledged.append(publisher.topic_name)
            if self.keep_alive:  # _finish runs only for a replay that was not interrupted
                log.info("replay finished; latched topics stay up until Ctrl-C")
                while not self.stop_event.wait(0.2):
                    pass
        except KeyboardInterrupt:
            pass  # Ctrl-C is how a keep-alive replay normally ends


def _clock_msg(stamp_ns: int) -> Any:
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Clock(clock=Time(sec=sec, nanosec=nanosec))


def _progress_bar(enabled: bool, total: int) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="msg", desc="replay", file=sys.stderr, leave=False,
                disable=None)


# ------------------------------------------------------------------------------ command line
def player_from_args(args: argparse.Namespace, context: Context | None = None) -> BagPlayer:
    return BagPlayer(
        args.bag,
        rate=0.0 if args.fast else args.rate,
        topics=args.topics,
        clock=args.clock,
        clock_hz=args.clock_hz,
        wait_for_subscribers=args.wait_for_subscribers,
        queue_depth=args.queue_depth,
        ack_timeout=args.ack_timeout,
        keep_alive=args.keep_alive,
        remap=parse_remaps(args.remap),
        latched=args.latched,
        context=context,
        progress=bool(args.progress),
    )


def parse_remaps(pairs: Sequence[str] | None) -> dict[str, str]:
    """['FROM:=TO', ...] to a dict; ValueError for anything else."""
    remap: dict[str, str] = {}
    for pair in pairs or []:
        source, sep, target = pair.partition(":=")
        if not sep or not source.startswith("/") or not target.startswith("/"):
            raise ValueError(f"--remap expects /FROM:=/TO, got {pair!r}")
        remap[source] = target
    return remap


@contextmanager
def stop_on_signals(player: BagPlayer) -> Iterator[None]:
    """SIGINT/SIGTERM ask the player to stop (then it ends cleanly), instead of rclpy's
    handlers, which would shut the context down under the publishers mid-publish."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def request_stop(signum: int, frame: object) -> None:
        player.stop()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def play_with_rclpy(player: BagPlayer, ros_args: Sequence[str] | None = None) -> ReplayReport:
    """rclpy.init (without its signal handlers), play, shut down; BagError for bad bags."""
    with init_rclpy(args=["replay", *(ros_args or [])],
                    signal_handler_options=SignalHandlerOptions.NO), stop_on_signals(player):
        return player.play()


def run_replay(
    args: argparse.Namespace, ros_args: Sequence[str] | None = None, prog: str = "replay"
) -> int:
    """Play the bag, print the report; 2 for unusable bags or options, 130 if interrupted,
    1 if a reliable subscriber did not acknowledge everything sent.

    Serves both `ros2 run lirl_ros replay` and `lirl replay` (prog names the error prefix).
    """
    try:
        player = player_from_args(args)
    except ValueError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
    try:
        report = play_with_rclpy(player, ros_args)
    except (BagError, RosInitError) as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
    if report.note:
        print(report.note, file=sys.stderr)
    print(report)
    if report.interrupted:
        return 130
    if not report.delivered:
        print(f"{prog}: error: subscribers on {', '.join(report.unacknowledged)} did not "
              "acknowledge every message sent", file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:
        at = argv.index("--ros-args")
        argv, ros_args = argv[:at], argv[at:]
    parser = argparse.ArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    add_replay_arguments(parser)
    return run_replay(parser.parse_args(argv), ros_args)


if __name__ == "__main__":
    sys.exit(main())
