"""rosbags messages of the lirl_interfaces types from plain fields, to write bags without rclpy.

Tests and benches build the package's messages here and write them with BagWriter; decoding is
no business of the bag layer (decoded messages are read by attribute, see core/io/messages.py and
nodes/convert.py). Stamps are nanoseconds; arrays take anything np.asarray does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .typestore import (
    DEMONSTRATION,
    OBJECT_PLACEMENT,
    OBJECT_WORLD,
    REWARD_GRID,
    get_lirl_typestore,
    new_message,
)

__all__ = ["demonstration_message", "map_meta_data", "object_world_message", "reward_grid_message"]


def _header(stamp_ns: int, frame_id: str) -> object:
    store = get_lirl_typestore()
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    time = store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    return store.types["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)


def demonstration_message(
    *,
    demonstrator_id: str,
    world_id: str,
    sequence: int,
    proficiency: float,
    states: Sequence[int] | np.ndarray,
    actions: Sequence[int] | np.ndarray,
    stamp_ns: int = 0,
    frame_id: str = "",
    request_id: str = "",
) -> object:
    """A lirl_interfaces/msg/Demonstration (states and actions int32 on the wire); request_id
    names the demonstration request it answers, if any."""
    return new_message(
        DEMONSTRATION,
        header=_header(stamp_ns, frame_id),
        demonstrator_id=demonstrator_id,
        world_id=world_id,
        sequence=int(sequence),
        proficiency=float(proficiency),
        states=np.asarray(states, dtype=np.int32),
        actions=np.asarray(actions, dtype=np.int32),
        request_id=request_id,
    )


def object_world_message(
    *,
    world_id: str,
    width: int,
    height: int,
    n_colors: int,
    determinism: float,
    discount: float,
    seed: int,
    feature_kind: str,
    objects: Sequence[Sequence[int]] | np.ndarray = (),
    stamp_ns: int = 0,
    frame_id: str = "map",
) -> object:
    """A lirl_interfaces/msg/ObjectWorld; objects are rows of x, y, inner, outer colour."""
    placement = get_lirl_typestore().types[OBJECT_PLACEMENT]
    placed = [
        placement(x=int(x), y=int(y), inner_color=int(i), outer_color=int(o))
        for x, y, i, o in np.asarray(objects, dtype=np.int64).reshape(-1, 4)
    ]
    return new_message(
        OBJECT_WORLD,
        header=_header(stamp_ns, frame_id),
        world_id=world_id,
        width=int(width),
        height=int(height),
        n_colors=int(n_colors),
        determinism=float(determinism),
        discount=float(discount),
        seed=int(seed),
        feature_kind=feature_kind,
        objects=placed,
    )


def reward_grid_message(
    *,
    world_id: str,
    source: str,
    width: int,
    height: int,
    data: Sequence[float] | np.ndarray,
    variance: Sequence[float] | np.ndarray = (),
    n_demonstrations: int = 0,
    stamp_ns: int = 0,
    frame_id: str = "map",
    resolution: float = 1.0,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> object:
    """A lirl_interfaces/msg/RewardGrid, row-major (index y * width + x), float32 on the wire,
    on a grid of `resolution` m cells whose corner lies at `origin` (x, y, yaw)."""
    return new_message(
        REWARD_GRID,
        header=_header(stamp_ns, frame_id),
        world_id=world_id,
        source=source,
        width=int(width),
        height=int(height),
        data=np.asarray(data, dtype=np.float32),
        variance=np.asarray(variance, dtype=np.float32),
        n_demonstrations=int(n_demonstrations),
        info=map_meta_data(width, height, resolution, origin, stamp_ns),
    )


def map_meta_data(
    width: int, height: int, resolution: float = 1.0,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0), stamp_ns: int = 0,
) -> object:
    """A nav_msgs/msg/MapMetaData: the grid's size, cell size and origin pose (yaw about z)."""
    types = get_lirl_typestore().types
    x, y, yaw = (float(v) for v in origin)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    pose = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=types["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)),
    )
    return types["nav_msgs/msg/MapMetaData"](
        map_load_time=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
        resolution=float(resolution), width=int(width), height=int(height), origin=pose,
    )
