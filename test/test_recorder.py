"""Recorder node: late-joined latched topics, clean stop on SIGTERM, SIGKILL + repair.

The recorder runs as its own process (console script, or python -m); a publisher in the test
process feeds it over DDS on the test's domain, loopback only (conftest).
"""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from lirl_interfaces.msg import Demonstration as DemonstrationMsg
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
from rclpy.node import Node

from lirl_ros.bags import BagReader, UnfinishedBagError
from lirl_ros.bags.layout import mcap_is_finished
from lirl_ros.cli import main as lirl
from lirl_ros.core import ObjectWorld
from lirl_ros.nodes import convert, qos, topics

#: The package topics as they resolve in the root namespace (what bags hold).
DEMONSTRATIONS_TOPIC = topics.absolute(topics.DEMONSTRATIONS_TOPIC)
WORLD_TOPIC = topics.absolute(topics.WORLD_TOPIC)

BIN = Path(sys.executable).parent
TOPICS = [WORLD_TOPIC, DEMONSTRATIONS_TOPIC]


def make_demo(i: int, world_id: str) -> DemonstrationMsg:
    """Deterministic demonstration number i: what the test publishes and later expects back."""
    k = np.arange(8)
    return convert.demonstration_to_msg(
        (i * 7 + k) % 64, (i + k) % 5, 1.0 if i % 3 else -1.0, world_id,
        "expert" if i % 3 else "inverted", i,
    )


class Feeder:
    """A node publishing a latched world and a stream of numbered demonstrations."""

    def __init__(self, context: object) -> None:
        self.node = Node("feeder", context=context)
        self.world = ObjectWorld.generate(8, 2, 3)
        self.world_msg = convert.world_to_msg(self.world)
        self.world_id = self.world_msg.world_id
        self.world_pub = self.node.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
        self.demo_pub = self.node.create_publisher(
            DemonstrationMsg, DEMONSTRATIONS_TOPIC, qos.DEMONSTRATIONS_PUBLISHER
        )
        self.sent = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def publish_world(self) -> None:
        self.world_pub.publish(self.world_msg)

    def publish(self, n: int) -> None:
        for _ in range(n):
            self.demo_pub.publish(make_demo(self.sent, self.world_id))
            self.sent += 1

    def start_stream(self, period: float = 0.004) -> None:
        def loop() -> None:
            while not self._stop.is_set():
                self.publish(1)
                time.sleep(period)

        self._thread = threading.Thread(target=loop, daemon=True)
        self._thread.start()

    def stop_stream(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)


def start_recorder(out: Path, flush_interval: float, module: bool = False) -> subprocess.Popen:
    command = ([sys.executable, "-m", "lirl_ros.nodes.recorder"] if module
               else [str(BIN / "recorder")])
    command += [
        "--ros-args", "-p", f"output:={out}", "-p", f"flush_interval:={flush_interval}",
        "-p", f"topics:=[{','.join(TOPICS)}]", "--log-level", "recorder:=debug",
    ]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ))


class Lines:
    """The child's output lines, read in a thread (readline would block the test)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.queue: queue.Queue[str | None] = queue.Queue()
        self.seen: list[str] = []

        def pump() -> None:
            for line in proc.stdout:
                self.queue.put(line)
            self.queue.put(None)

        threading.Thread(target=pump, daemon=True).start()

    def next(self, timeout: float) -> str | None:
        line = self.queue.get(timeout=timeout)
        if line is not None:
            self.seen.append(line)
        return line

    def wait_for(self, pattern: str, timeout: float = 30.0) -> re.Match:
        deadline = time.monotonic() + timeout
        while True:
            line = self.next(max(0.01, deadline - time.monotonic()))
            assert line is not None, "recorder exited early:\n" + "".join(self.seen)
            if match := re.search(pattern, line):
                return match


def assert_demo_fields(got: object, i: int, world_id: str) -> None:
    """A decoded Demonstration equals, field by field, number i as the test published it."""
    want = make_demo(i, world_id)
    assert (got.demonstrator_id, got.world_id, got.sequence, got.proficiency) == (
        want.demonstrator_id, want.world_id, want.sequence, want.proficiency)
    np.testing.assert_array_equal(np.asarray(got.states), np.asarray(want.states))
    np.testing.assert_array_equal(np.asarray(got.actions), np.asarray(want.actions))


def check_recovered(messages: list, feeder: Feeder, flushed: int) -> list:
    """Every message up to the last flush, the stream as a gap-free run with equal fields."""
    assert len(messages) >= flushed
    worlds = [m.msg for m in messages if m.topic == WORLD_TOPIC]
    assert len(worlds) == 1  # published before the recorder started: latched, so still there
    world = worlds[0]
    objects = [(o.x, o.y, o.inner_color, o.outer_color) for o in world.objects]
    assert world.world_id == feeder.world_id
    np.testing.assert_array_equal(np.array(objects, dtype=np.int64).reshape(-1, 4),
                                  feeder.world.objects)
    demos = [m.msg for m in messages if m.topic == DEMONSTRATIONS_TOPIC]
    assert 0 < len(demos) <= feeder.sent
    first = int(demos[0].sequence)  # the stream starts before the recorder has matched it
    for i, msg in enumerate(demos):
        assert_demo_fields(msg, first + i, feeder.world_id)
    stamps = [m.timestamp_ns for m in messages]
    assert stamps == sorted(stamps)
    return demos


@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_stop_mid_session(rclpy_context, tmp_path, capsys, how):
    """SIGTERM finalises the bag; after SIGKILL, repair gives back every flushed message."""
    feeder = Feeder(rclpy_context)
    feeder.publish_world()  # before the recorder exists
    out = tmp_path / how
    proc = start_recorder(out, flush_interval=0.2, module=how == "SIGTERM")
    lines = Lines(proc)
    flushed: list[int] = []
    try:
        lines.wait_for(r"recording .* to ")
        feeder.start_stream()  # ~250 demonstrations a second
        started = time.monotonic()
        while len(flushed) < 4 or time.monotonic() - started < 1.0:
            flushed.append(int(lines.wait_for(r"flushed (\d+) messages").group(1)))
        time.sleep(0.1)  # land between two flushes, with messages pending
        before = max(flushed)
        proc.send_signal(getattr(signal, how))
        proc.wait(timeout=30)
    finally:
        feeder.stop_stream()
        if proc.poll() is None:
            proc.kill()
    while (line := lines.next(5)) is not None:
        if m := re.search(r"flushed (\d+) messages", line):
            flushed.append(int(m.group(1)))  # printed before the stop, read after it
    output = "".join(lines.seen)
    assert "Traceback" not in output, output
    last_flush = max(flushed)  # for SIGTERM, the final flush of close()
    assert flushed == sorted(flushed) and before > 20
    mcap = out / f"{how}.mcap"

    if how == "SIGTERM":
        assert proc.returncode == 0 and "closed" in output
        assert mcap_is_finished(mcap) and (out / "metadata.yaml").is_file()
        assert not (out / ".recording.lock").exists()
    else:
        assert proc.returncode == -signal.SIGKILL
        assert not (out / "metadata.yaml").exists() and not mcap_is_finished(mcap)
        with pytest.raises(UnfinishedBagError):
            BagReader(out).open()
        assert lirl(["bag", "repair", str(out)]) == 0
        report = capsys.readouterr().out
        assert "recovered" in report and "unrepaired-" in report

    with BagReader(out) as reader:
        world_qos = reader.offered_qos(WORLD_TOPIC)
        demo_qos = reader.offered_qos(DEMONSTRATIONS_TOPIC)
        messages = list(reader.messages())
    assert world_qos.latched and world_qos.depth == 1 and world_qos.reliability == "reliable"
    assert not demo_qos.latched and demo_qos.depth == 1000
    demos = check_recovered(messages, feeder, last_flush)
    with capsys.disabled():
        print(f"\n{how}: published {feeder.sent} demonstrations, last flush before the signal "
              f"{before} messages, bag holds {len(messages)} ({len(demos)} demonstrations, "
              f"sequences {demos[0].sequence}..{demos[-1].sequence})")

    assert lirl(["bag", "info", str(out)]) == 0
    info = capsys.readouterr().out
    assert f"Count: {len(demos)}" in info and "transient_local" in info


@pytest.mark.parametrize("action", ["info", "repair"])
def test_bag_commands_on_bad_paths(tmp_path, capsys, action):
    assert lirl(["bag", action, str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert "no such file or directory" in err and "Traceback" not in err
    (tmp_path / "notes.txt").write_text("hello")
    assert lirl(["bag", action, str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "lirl: error:" in err and "Traceback" not in err
