"""The one main() every lirl_ros node shares: init, spin, and a clean exit however it ends.

A node process can end four ways: Ctrl-C (SIGINT) or SIGTERM, which rclpy's signal handlers
turn into a context shutdown (and, for SIGINT, a KeyboardInterrupt); rclpy.shutdown() from
elsewhere (ExternalShutdownException out of spin); or the executor being shut down (spin
returns). All of them exit 0 after the nodes are destroyed, so a node's destroy_node() is the
one place that stops its threads.
"""

from __future__ import annotations

import contextlib
import re
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

__all__ = [
    "RosInitError",
    "init_rclpy",
    "on_stop_signals",
    "preset",
    "run_node",
    "spin_until_shutdown",
]

#: The signals that ask a process to stop: Ctrl-C and kill's default.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class RosInitError(ValueError):
    """rclpy.init refused the process arguments (malformed --ros-args, a missing or garbage
    --params-file): one line saying which, instead of rcl's traceback."""


def init_rclpy(**kwargs: Any) -> Any:
    """rclpy.init(**kwargs) (its context manager), with rcl's argument errors as RosInitError
    (their source locations stripped: they name rcl's C files, not the user's mistake)."""
    try:
        return rclpy.init(**kwargs)
    except (_rclpy.RCLError, _rclpy.UnknownROSArgsError) as error:
        text = re.sub(r", at /\S+:\d+", "", str(error)).strip()
        text = text.removeprefix("failed to initialize rcl: ")
        raise RosInitError(f"bad ROS arguments: {text}") from error


@contextlib.contextmanager
def on_stop_signals(handler: Callable[[], None]) -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM call `handler` (then the old handlers return).

    For processes that must finish work before stopping (a recorder draining its readers, a
    replay between two publishes, a session writing its figures), instead of rclpy's handlers,
    which shut the context down at once. Installed explicitly, since a shell starts background
    jobs with SIGINT ignored. Off the main thread (where Python allows no handlers) it does
    nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, lambda signum, frame: handler()) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def spin_until_shutdown(executor: Executor) -> None:
    """Spin until the context or the executor shuts down; shutdown is not an error here.

    A signal can shut the context down while a callback runs (between two publishes of a
    demonstrator's tick): the rcl error or invalid handle that callback then meets is that
    shutdown too, and ends the spin like it.
    """
    try:
        executor.spin()
    except ExternalShutdownException:
        pass
    except (_rclpy.RCLError, _rclpy.InvalidHandle):
        if executor.context.ok():
            raise


def preset(
    factory: Callable[..., Node], node_name: str, proficiency: float
) -> Callable[[Sequence[str] | None], int]:
    """A console script's main for a node preset (an expert demonstrator, a bad driver, ...):
    the node under its own name with its proficiency, unless overridden by parameters."""

    def main(args: Sequence[str] | None = None) -> int:
        return run_node(lambda: factory(node_name, proficiency), args)

    main.__doc__ = f"{node_name}: proficiency {proficiency:+g} unless overridden."
    return main


def _executor(multithreaded: bool) -> Executor | None:
    """A new executor on the default context, or None where a stop signal has already shut
    that context down (none can be built on it; checked first, so none is half made)."""
    if not rclpy.ok():
        return None
    try:
        return MultiThreadedExecutor() if multithreaded else SingleThreadedExecutor()
    except _rclpy.RCLError:
        if rclpy.ok():
            raise
        return None  # the signal came between the check and the build


def run_node(
    factory: Callable[[], Node], args: Sequence[str] | None = None, multithreaded: bool = False
) -> int:
    """Run one node until shutdown; the exit status (0, or 2 for bad parameters).

    ``args`` are the process arguments (sys.argv when None): ``--ros-args -p name:=value``
    reaches the node's parameters as usual; arguments rcl cannot parse exit 2 with one line.
    """
    try:
        initialized = init_rclpy(args=list(args) if args is not None else None)
    except RosInitError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        with initialized:
            try:
                node = factory()
            except (ParameterException, ValueError) as error:
                print(f"error: {error}", file=sys.stderr)
                return 2
            executor = _executor(multithreaded)
            if executor is None:  # a stop signal while the node started: nothing to spin
                node.destroy_node()
                return 0
            executor.add_node(node)
            try:
                spin_until_shutdown(executor)
            finally:
                executor.shutdown()
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0
