"""The transform buffer against chains computed by hand, and what tf2 refuses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lirl_ros.core.robotlog.transforms import (
    CACHE_SECONDS,
    Transform,
    TransformBuffer,
    TransformUnavailable,
    frame_name,
)


def planar(x: float, y: float, yaw: float) -> Transform:
    """A transform in the plane, its quaternion written out by hand."""
    return Transform.checked((x, y, 0.0), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))


def test_a_map_odom_base_chain_is_the_hand_composition():
    buffer = TransformBuffer()
    assert buffer.add("map", "odom", 0.0, planar(1.0, 2.0, math.pi / 2), static=True) is None
    assert buffer.add("odom", "base_footprint", 5.0, planar(3.0, 0.0, 0.0)) is None
    found = buffer.lookup("map", "base_footprint", 5.0)
    # (3, 0) in odom, rotated a quarter turn: (0, 3), then shifted by (1, 2): (1, 5).
    np.testing.assert_allclose(found.translation, [1.0, 5.0, 0.0], atol=1e-12)
    assert found.yaw == pytest.approx(math.pi / 2)
    # The other way round maps the map's point back into the robot's frame.
    back = buffer.lookup("base_footprint", "map", 5.0)
    np.testing.assert_allclose(back.apply(found.translation), [0.0, 0.0, 0.0], atol=1e-12)


def test_two_branches_meet_at_their_common_ancestor():
    buffer = TransformBuffer()
    buffer.add("map", "odom", 0.0, planar(10.0, 0.0, 0.0), static=True)
    buffer.add("odom", "base", 1.0, planar(1.0, 0.0, 0.0))
    buffer.add("map", "dock", 0.0, planar(0.0, 4.0, math.pi), static=True)
    found = buffer.lookup("dock", "base", 1.0)
    # base at (11, 0) in map; dock at (0, 4) facing -x: (11, -4) relative, turned by pi.
    np.testing.assert_allclose(found.translation, [-11.0, 4.0, 0.0], atol=1e-12)


def test_time_is_interpolated_between_the_two_nearest_samples():
    buffer = TransformBuffer()
    buffer.add("odom", "base", 1.0, planar(0.0, 0.0, 0.0))
    buffer.add("odom", "base", 3.0, planar(4.0, 2.0, math.pi / 2))
    buffer.add("odom", "base", 2.0, planar(1.0, 1.0, math.pi / 4))  # arrives late, in order
    halfway = buffer.lookup("odom", "base", 2.5)
    np.testing.assert_allclose(halfway.translation, [2.5, 1.5, 0.0], atol=1e-12)
    assert halfway.yaw == pytest.approx(3 * math.pi / 8)  # slerp about z is linear in yaw
    assert buffer.lookup("odom", "base", 2.0).yaw == pytest.approx(math.pi / 4)


def test_no_extrapolation_and_the_future_is_pending():
    buffer = TransformBuffer()
    buffer.add("odom", "base", 1.0, planar(0.0, 0.0, 0.0))
    buffer.add("odom", "base", 2.0, planar(1.0, 0.0, 0.0))
    with pytest.raises(TransformUnavailable) as future:
        buffer.lookup("odom", "base", 2.5)
    assert future.value.pending
    with pytest.raises(TransformUnavailable) as past:
        buffer.lookup("odom", "base", 0.5)
    assert not past.value.pending
    assert buffer.lookup("odom", "base").translation[0] == 1.0  # None = the newest


def test_static_transforms_hold_at_every_time_and_old_samples_leave_the_cache():
    buffer = TransformBuffer()
    buffer.add("base", "laser", 0.0, planar(0.2, 0.0, 0.0), static=True)
    assert buffer.lookup("base", "laser", 1e6).translation[0] == pytest.approx(0.2)
    for stamp in range(30):
        buffer.add("odom", "base", float(stamp), planar(float(stamp), 0.0, 0.0))
    with pytest.raises(TransformUnavailable):
        buffer.lookup("odom", "base", 29.0 - CACHE_SECONDS - 1.0)
    refused = buffer.add("odom", "base", 29.0 - CACHE_SECONDS - 1.0, planar(0.0, 0.0, 0.0))
    assert refused is not None and "older than the cache" in refused


def test_leading_slashes_are_tf2s_and_prefixes_name_frames_of_their_own():
    assert frame_name("/map") == "map" and frame_name("robot1/odom") == "robot1/odom"
    buffer = TransformBuffer()
    buffer.add("/map", "/robot1/odom", 0.0, planar(1.0, 0.0, 0.0), static=True)
    buffer.add("map", "robot2/odom", 0.0, planar(2.0, 0.0, 0.0), static=True)
    assert buffer.lookup("map", "robot1/odom").translation[0] == 1.0
    assert buffer.lookup("/map", "robot2/odom").translation[0] == 2.0
    with pytest.raises(TransformUnavailable, match="unknown"):
        buffer.lookup("map", "odom")


def test_loops_missing_frames_and_bad_quaternions_are_refused():
    buffer = TransformBuffer()
    buffer.add("a", "b", 0.0, planar(1.0, 0.0, 0.0), static=True)
    buffer.add("b", "c", 0.0, planar(1.0, 0.0, 0.0), static=True)
    assert "loop" in buffer.add("c", "a", 0.0, planar(1.0, 0.0, 0.0), static=True)
    assert "itself" in buffer.add("a", "a", 0.0, planar(0.0, 0.0, 0.0))
    buffer.add("x", "y", 0.0, planar(0.0, 0.0, 0.0), static=True)
    with pytest.raises(TransformUnavailable, match="not connected"):
        buffer.lookup("a", "y")
    with pytest.raises(ValueError, match="not normalised"):
        Transform.checked((0, 0, 0), (0, 0, 0, 2))
    with pytest.raises(ValueError, match="NaN"):
        Transform.checked((math.nan, 0, 0), (0, 0, 0, 1))
    slightly = Transform.checked((0, 0, 0), (0, 0, 0, 1.004))  # within tf2's tolerance
    assert np.linalg.norm(slightly.rotation) == pytest.approx(1.0)


def test_a_frame_flood_is_bounded():
    buffer = TransformBuffer(max_frames=10)
    refusals = [buffer.add("map", f"f{i}", 0.0, planar(0, 0, 0), static=True) for i in range(20)]
    assert refusals[:9] == [None] * 9 and all("frames" in r for r in refusals[9:])
