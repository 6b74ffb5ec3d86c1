"""The test environment itself: what scripts/bootstrap.sh installs must be importable.

Several test modules skip (importorskip) without rclpy so that the pure core can be tested in
any Python; this test makes a venv without the ROS wheels or the message package fail loudly
instead of passing with those modules skipped.
"""

from __future__ import annotations

import importlib


def test_ros_wheels_and_interfaces_are_installed() -> None:
    for module in ("rclpy", "rclpy.serialization", "nav_msgs.msg", "lirl_interfaces.msg"):
        importlib.import_module(module)
    messages = importlib.import_module("lirl_interfaces.msg")
    for name in ("ObjectWorld", "ObjectPlacement", "RewardGrid", "LearnerStatus"):
        assert hasattr(messages, name), name
    message = messages.Demonstration(proficiency=-1.0, states=[1, 2], actions=[0, 3])
    assert list(message.states) == [1, 2] and message.proficiency == -1.0
