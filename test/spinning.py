"""Spinning an executor until something happened, for the tests that talk DDS (loopback only;
the nodes use test/conftest.py's rclpy_context)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from contextlib import contextmanager
from typing import Any

__all__ = ["publish_until_received", "spin_until", "unique_topic"]


def unique_topic(name: str) -> str:
    """A topic no other test process uses."""
    return f"/lirl_test_{os.getpid()}_{time.monotonic_ns()}/{name}"


def spin_until(executor: Any, done: Callable[[], Any], timeout: float = 15.0,
               tick: Callable[[], None] | None = None) -> bool:
    """Spin until `done()` is true or `timeout` seconds passed, calling `tick` between spins."""
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        if tick is not None:
            tick()
        executor.spin_once(timeout_sec=0.05)
    return bool(done())


@contextmanager
def publish_until_received(context: Any, message: Any, qos: Any, name: str):
    """A talker publishing `message` every 0.1 s until a listener on a fresh topic has a copy;
    yields (received messages, topic, listener node) with both nodes still up."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    topic = unique_topic(name)
    received: list[Any] = []
    talker = rclpy.create_node(f"lirl_test_{name}_talker", context=context)
    listener = rclpy.create_node(f"lirl_test_{name}_listener", context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        publisher = talker.create_publisher(type(message), topic, qos)
        listener.create_subscription(type(message), topic, received.append, qos)
        executor.add_node(talker)
        executor.add_node(listener)
        last = [0.0]

        def tick() -> None:  # publish until discovery has matched the two ends
            if time.monotonic() - last[0] > 0.1:
                publisher.publish(message)
                last[0] = time.monotonic()

        assert spin_until(executor, lambda: received, tick=tick), "nothing received"
        yield received, topic, listener
    finally:
        executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()
