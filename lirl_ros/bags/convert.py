"""Plain structures from lirl_interfaces messages, for offline replay into the math.

The converters read attributes only, so they accept rosbags-decoded messages and rclpy
messages alike (rclpy arrays are array.array, rosbags' are numpy; both go through np.asarray).
The core package defines its own Demonstration later; these stay ROS- and core-free so that
neither layer imports the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .typestore import (
    DEMONSTRATION,
    OBJECT_PLACEMENT,
    OBJECT_WORLD,
    REWARD_GRID,
    get_lirl_typestore,
    new_message,
)


def stamp_ns(msg: object) -> int:
    """Header stamp of a message in nanoseconds."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _header(stamp: int, frame_id: str) -> object:
    store = get_lirl_typestore()
    sec, nanosec = divmod(int(stamp), 1_000_000_000)
    time = store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
    return store.types["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)


@dataclass(frozen=True)
class DemonstrationData:
    """One demonstration: states[t], actions[t] (int64) of one demonstrator."""

    demonstrator_id: str
    world_id: str
    sequence: int
    proficiency: float
    states: np.ndarray
    actions: np.ndarray
    stamp_ns: int = 0


@dataclass(frozen=True)
class ObjectWorldData:
    """An objectworld problem; objects is (N, 4) int64 rows of x, y, inner, outer colour."""

    world_id: str
    width: int
    height: int
    n_colors: int
    determinism: float
    discount: float
    seed: int
    feature_kind: str
    objects: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), dtype=np.int64))
    stamp_ns: int = 0


@dataclass(frozen=True)
class RewardGridData:
    """A reward over the grid, row-major (index y * width + x), as float64."""

    world_id: str
    source: str
    width: int
    height: int
    data: np.ndarray
    variance: np.ndarray
    n_demonstrations: int
    stamp_ns: int = 0


def demonstration_from_msg(msg: object) -> DemonstrationData:
    """lirl_interfaces/msg/Demonstration to DemonstrationData (no validation: learner's job)."""
    return DemonstrationData(
        demonstrator_id=str(msg.demonstrator_id),
        world_id=str(msg.world_id),
        sequence=int(msg.sequence),
        proficiency=float(msg.proficiency),
        states=np.asarray(msg.states, dtype=np.int64).copy(),
        actions=np.asarray(msg.actions, dtype=np.int64).copy(),
        stamp_ns=stamp_ns(msg),
    )


def object_world_from_msg(msg: object) -> ObjectWorldData:
    """lirl_interfaces/msg/ObjectWorld to ObjectWorldData."""
    rows = [(o.x, o.y, o.inner_color, o.outer_color) for o in msg.objects]
    objects = np.array(rows, dtype=np.int64).reshape(len(rows), 4)
    return ObjectWorldData(
        world_id=str(msg.world_id),
        width=int(msg.width),
        height=int(msg.height),
        n_colors=int(msg.n_colors),
        determinism=float(msg.determinism),
        discount=float(msg.discount),
        seed=int(msg.seed),
        feature_kind=str(msg.feature_kind),
        objects=objects,
        stamp_ns=stamp_ns(msg),
    )


def reward_grid_from_msg(msg: object) -> RewardGridData:
    """lirl_interfaces/msg/RewardGrid to RewardGridData."""
    return RewardGridData(
        world_id=str(msg.world_id),
        source=str(msg.source),
        width=int(msg.width),
        height=int(msg.height),
        data=np.asarray(msg.data, dtype=np.float64).copy(),
        variance=np.asarray(msg.variance, dtype=np.float64).copy(),
        n_demonstrations=int(msg.n_demonstrations),
        stamp_ns=stamp_ns(msg),
    )


def demonstration_to_msg(demo: DemonstrationData, frame_id: str = "") -> object:
    """DemonstrationData to a rosbags message (for writing bags offline, tests, benches)."""
    return new_message(
        DEMONSTRATION,
        header=_header(demo.stamp_ns, frame_id),
        demonstrator_id=demo.demonstrator_id,
        world_id=demo.world_id,
        sequence=int(demo.sequence),
        proficiency=float(demo.proficiency),
        states=np.asarray(demo.states, dtype=np.int32),
        actions=np.asarray(demo.actions, dtype=np.int32),
    )


def object_world_to_msg(world: ObjectWorldData, frame_id: str = "map") -> object:
    """ObjectWorldData to a rosbags message."""
    placement = get_lirl_typestore().types[OBJECT_PLACEMENT]
    objects = [
        placement(x=int(x), y=int(y), inner_color=int(i), outer_color=int(o))
        for x, y, i, o in np.asarray(world.objects, dtype=np.int64).reshape(-1, 4)
    ]
    return new_message(
        OBJECT_WORLD,
        header=_header(world.stamp_ns, frame_id),
        world_id=world.world_id,
        width=int(world.width),
        height=int(world.height),
        n_colors=int(world.n_colors),
        determinism=float(world.determinism),
        discount=float(world.discount),
        seed=int(world.seed),
        feature_kind=world.feature_kind,
        objects=objects,
    )


def reward_grid_to_msg(grid: RewardGridData, frame_id: str = "map") -> object:
    """RewardGridData to a rosbags message (float32 on the wire)."""
    return new_message(
        REWARD_GRID,
        header=_header(grid.stamp_ns, frame_id),
        world_id=grid.world_id,
        source=grid.source,
        width=int(grid.width),
        height=int(grid.height),
        data=np.asarray(grid.data, dtype=np.float32),
        variance=np.asarray(grid.variance, dtype=np.float32),
        n_demonstrations=int(grid.n_demonstrations),
    )
