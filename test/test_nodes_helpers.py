"""Helpers shared by the node tests (no tests here): spinning, waiting, collecting messages.

Every test gets its own Context on its own ROS domain (conftest's ``rclpy_context``); the
helpers take that context and never touch the default one.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.context import Context
from rclpy.executors import Executor, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from lirl_ros.nodes.runner import spin_until_shutdown


def wait_for(predicate: Callable[[], Any], timeout: float, interval: float = 0.02) -> Any:
    """Poll until predicate() is truthy (returned) or the timeout passes (its last value)."""
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(interval)
        value = predicate()
    return value


class Spinner:
    """An executor spinning the given nodes in a background thread, for a with-block."""

    def __init__(self, context: Context, *nodes: Node, threads: int = 1) -> None:
        self.executor: Executor = (
            SingleThreadedExecutor(context=context) if threads == 1
            else MultiThreadedExecutor(num_threads=threads, context=context)
        )
        for node in nodes:
            self.executor.add_node(node)
        self._thread = threading.Thread(target=spin_until_shutdown, args=(self.executor,),
                                        daemon=True)

    def add(self, node: Node) -> Node:
        self.executor.add_node(node)
        return node

    def __enter__(self) -> Spinner:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.executor.shutdown()
        self._thread.join(10.0)
        assert not self._thread.is_alive(), "executor thread did not stop"


class Collector:
    """Keeps every message a subscription receives (thread-safe)."""

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile) -> None:
        self._lock = threading.Lock()
        self._messages: list[Any] = []
        self.subscription = node.create_subscription(msg_type, topic, self._on_message, qos)

    def _on_message(self, msg: Any) -> None:
        with self._lock:
            self._messages.append(msg)

    @property
    def messages(self) -> list[Any]:
        with self._lock:
            return list(self._messages)

    @property
    def last(self) -> Any:
        with self._lock:
            return self._messages[-1] if self._messages else None

    def __len__(self) -> int:
        with self._lock:
            return len(self._messages)

    def wait(self, timeout: float, predicate: Callable[[Any], bool] = lambda m: True) -> Any:
        """The first message satisfying predicate, waiting up to timeout; None if none came."""
        def find() -> Any:
            for msg in self.messages:
                if predicate(msg):
                    return msg
            return None

        return wait_for(find, timeout)

    def wait_count(self, count: int, timeout: float) -> list[Any]:
        wait_for(lambda: len(self) >= count, timeout)
        return self.messages
