"""Shared pytest fixtures: ROS isolation for tests that talk DDS.

Every test run keeps ROS traffic on loopback and off other people's domains:

* At import this module sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and gives the
  pytest process a ROS domain of its own in ``ROS_DOMAIN_ID`` (for code that calls
  ``rclpy.init()`` without a ``domain_id``, and for subprocesses).

Fixtures (function scope):

``ros_domain_id`` -> int
    A ROS domain id no other running test (in this or any other pytest process using this
    conftest on the machine) holds, in 1..101. It is also set as ``ROS_DOMAIN_ID`` in
    ``os.environ`` for the duration of the test, so subprocesses started by the test and
    ``rclpy.init()`` without ``domain_id`` use it too.

``rclpy_context`` -> rclpy.context.Context
    A fresh rclpy Context initialised with ``domain_id=ros_domain_id``; shut down
    (``rclpy.try_shutdown``) after the test. Pass it as ``context=`` to every node and
    executor the test creates::

        from rclpy.executors import SingleThreadedExecutor

        def test_talk(rclpy_context):
            node = rclpy.create_node("talker", context=rclpy_context)
            executor = SingleThreadedExecutor(context=rclpy_context)
            executor.add_node(node)
            ...
            node.destroy_node()   # optional: the context's shutdown cleans up too

Use unique topic names in tests anyway; it costs nothing.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

import lirl_ros  # noqa: F401  (first: limits BLAS threads before numpy loads)

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

# Domain ids handed out. 0 (the default) is left to everything else; above 101, the DDS ports
# of a domain (7400 + 250 * id + ...) reach Linux's ephemeral port range (32768+).
DOMAIN_MIN, DOMAIN_MAX = 1, 101
_LOCK_DIR = Path(tempfile.gettempdir()) / "lirl_ros-test-domains"
_next_offset = os.getpid()


def _claim_domain() -> tuple[int, int]:
    """Claim a free domain id machine-wide; return (domain_id, fd holding its lock)."""
    global _next_offset
    if not _LOCK_DIR.is_dir():
        _LOCK_DIR.mkdir(exist_ok=True)
        with contextlib.suppress(OSError):
            _LOCK_DIR.chmod(0o1777)  # shared by every user's test runs, like /tmp
    span = DOMAIN_MAX - DOMAIN_MIN + 1
    for _ in range(span):
        domain_id = DOMAIN_MIN + _next_offset % span
        _next_offset += 1  # the next claim starts further on: no reuse in quick succession
        try:
            fd = os.open(_LOCK_DIR / f"{domain_id}.lock", os.O_RDONLY | os.O_CREAT, 0o666)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return domain_id, fd
    raise RuntimeError(f"all ROS domain ids {DOMAIN_MIN}..{DOMAIN_MAX} are in use by tests")


def _release_domain(fd: int) -> None:
    with contextlib.suppress(OSError):
        os.close(fd)  # closing drops the flock


# The process-wide default domain, held for the whole pytest session.
_SESSION_DOMAIN, _SESSION_FD = _claim_domain()
os.environ["ROS_DOMAIN_ID"] = str(_SESSION_DOMAIN)


@pytest.fixture
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A ROS domain id unique to this test; also exported as ROS_DOMAIN_ID during it."""
    domain_id, fd = _claim_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    try:
        yield domain_id
    finally:
        _release_domain(fd)


@pytest.fixture
def rclpy_context(ros_domain_id: int):
    """An initialised rclpy Context on this test's own domain; shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
