"""test/core runs without ROS: `pytest test/core` is the quick loop with no ROS at all.

A test module under test/core whose import loads rclpy or a ROS message package fails to
collect, and a test that loads one fails, naming what it loaded. Checked from what is in
sys.modules before and after, so it holds in the full suite too (test/core runs first there).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator

import pytest

#: Top-level ROS packages the core and its tests never need (rclpy and the message packages).
ROS_PACKAGES = ("rclpy", "rcl_interfaces", "rosidl_runtime_py", "lirl_interfaces", "nav_msgs",
                "std_msgs", "geometry_msgs", "builtin_interfaces", "rosgraph_msgs",
                "visualization_msgs")


def _loaded() -> set[str]:
    return {name for name in ROS_PACKAGES if name in sys.modules}


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector: pytest.Collector) -> Iterator[None]:
    """Collecting a module imports it: fail its collection if that loaded ROS."""
    before = _loaded()
    report = yield
    if isinstance(collector, pytest.Module) and report.passed and (new := _loaded() - before):
        report.outcome = "failed"
        report.longrepr = (f"importing {collector.nodeid} loaded {', '.join(sorted(new))}: "
                           "test/core runs without ROS")
    return report


@pytest.fixture(autouse=True)
def _without_ros() -> Iterator[None]:
    """Fail the test that loaded ROS (an import inside it, or in what it calls)."""
    before = _loaded()
    yield
    if new := _loaded() - before:
        pytest.fail(f"this test loaded {', '.join(sorted(new))}: test/core runs without ROS",
                    pytrace=False)
