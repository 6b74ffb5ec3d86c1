"""Conversions between lirl_interfaces / nav_msgs messages and the core's types. No math.

Arrays travel as ``array.array`` built from raw bytes and come back through ``np.frombuffer``:
the generated setters otherwise range-check every element in Python, which dominates the cost
of a small message.
"""

from __future__ import annotations

import array
import hashlib
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from lirl_interfaces.msg import Demonstration as DemonstrationMsg
from lirl_interfaces.msg import ObjectPlacement, RewardGrid
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
from nav_msgs.msg import OccupancyGrid, Path
from std_msgs.msg import Header

from lirl_ros.core import ObjectWorld

__all__ = [
    "FEATURE_KINDS",
    "demonstration_from_msg",
    "demonstration_to_msg",
    "header",
    "occupancy_grid",
    "path_msg",
    "reward_from_msg",
    "reward_to_msg",
    "world_from_msg",
    "world_id",
    "world_to_msg",
]

FEATURE_KINDS = ("binary", "continuous")
#: ObjectWorld.seed is None for hand-made worlds; the message's int64 seed then carries this.
NO_SEED = -1


def header(stamp: Time | None = None, frame_id: str = "map") -> Header:
    return Header(stamp=stamp if stamp is not None else Time(), frame_id=frame_id)


def _int32(values: np.ndarray | Sequence[int]) -> array.array:
    out = array.array("i")
    out.frombytes(np.ascontiguousarray(values, dtype=np.int32).tobytes())
    return out


def _float32(values: np.ndarray | Sequence[float]) -> array.array:
    out = array.array("f")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float32).tobytes())
    return out


def _int_view(values: object) -> np.ndarray:
    """A message's int32[] as a numpy array without a Python-level loop."""
    if isinstance(values, array.array):
        return np.frombuffer(values, dtype=np.int32) if len(values) else np.zeros(0, np.int32)
    return np.asarray(values)


# ---------------------------------------------------------------------------------- worlds
def world_id(
    size: int,
    n_colors: int,
    seed: int | None,
    determinism: float,
    discount: float,
    feature_kind: str,
    objects: np.ndarray,
) -> str:
    """A deterministic name for a world: its parameters, readable, plus a hash of everything.

    Two processes that build the same world agree on its id without talking to each other,
    and any change of an object or parameter changes the hash.
    """
    objects = np.ascontiguousarray(np.asarray(objects, dtype="<i8").reshape(-1, 4))
    seed_value = NO_SEED if seed is None else int(seed)
    digest = hashlib.sha256()
    digest.update(
        f"{int(size)}|{int(n_colors)}|{seed_value}|{float(determinism)!r}|"
        f"{float(discount)!r}|{feature_kind}|".encode()
    )
    digest.update(objects.tobytes())
    return f"ow{int(size)}c{int(n_colors)}s{seed_value}-{digest.hexdigest()[:12]}"


def core_world_id(world: ObjectWorld, feature_kind: str) -> str:
    return world_id(
        world.size, world.n_colors, world.seed, world.determinism, world.discount,
        feature_kind, world.objects,
    )


def world_to_msg(
    world: ObjectWorld, feature_kind: str = "binary", stamp: Time | None = None,
    frame_id: str = "map",
) -> ObjectWorldMsg:
    """The message that lets any node rebuild exactly this world (MDP, features, truth)."""
    if feature_kind not in FEATURE_KINDS:
        raise ValueError(f"feature_kind must be one of {FEATURE_KINDS}, got {feature_kind!r}")
    objects = [
        ObjectPlacement(x=int(x), y=int(y), inner_color=int(i), outer_color=int(o))
        for x, y, i, o in world.objects
    ]
    return ObjectWorldMsg(
        header=header(stamp, frame_id),
        world_id=core_world_id(world, feature_kind),
        width=world.size,
        height=world.size,
        n_colors=world.n_colors,
        determinism=float(world.determinism),
        discount=float(world.discount),
        seed=NO_SEED if world.seed is None else int(world.seed),
        feature_kind=feature_kind,
        objects=objects,
    )


def world_from_msg(msg: ObjectWorldMsg) -> tuple[ObjectWorld, str, str]:
    """(world, feature_kind, world_id) from a message; ValueError says what is wrong with it.

    An empty world_id is filled in with the deterministic one.
    """
    if msg.width != msg.height:
        raise ValueError(f"objectworlds are square, got {msg.width}x{msg.height}")
    if msg.feature_kind not in FEATURE_KINDS:
        raise ValueError(f"feature_kind must be one of {FEATURE_KINDS}, got {msg.feature_kind!r}")
    if not 0.0 <= msg.discount < 1.0:
        raise ValueError(f"discount must lie in [0, 1), got {msg.discount}")
    rows = [(o.x, o.y, o.inner_color, o.outer_color) for o in msg.objects]
    objects = np.array(rows, dtype=np.int64).reshape(len(rows), 4)
    seed = None if msg.seed == NO_SEED else int(msg.seed)
    world = ObjectWorld(int(msg.width), int(msg.n_colors), objects, float(msg.determinism),
                        float(msg.discount), seed)
    return world, msg.feature_kind, msg.world_id or core_world_id(world, msg.feature_kind)


# --------------------------------------------------------------------------------- rewards
def reward_to_msg(
    reward: np.ndarray,
    size: int,
    world_id: str,
    source: str,
    variance: np.ndarray | None = None,
    n_demonstrations: int = 0,
    stamp: Time | None = None,
    frame_id: str = "map",
) -> RewardGrid:
    """A RewardGrid for a size x size world (row-major, index y * size + x)."""
    reward = np.asarray(reward, dtype=np.float64).ravel()
    if reward.shape != (size * size,):
        raise ValueError(f"reward has {reward.size} values, the world {size * size}")
    return RewardGrid(
        header=header(stamp, frame_id),
        world_id=world_id,
        source=source,
        width=size,
        height=size,
        data=_float32(reward),
        variance=_float32([] if variance is None else np.asarray(variance).ravel()),
        n_demonstrations=int(n_demonstrations),
    )


def reward_from_msg(msg: RewardGrid) -> np.ndarray:
    """The reward as float64 (S,); ValueError if the sizes disagree."""
    data = np.array(msg.data, dtype=np.float64)
    if data.shape != (msg.width * msg.height,):
        raise ValueError(f"reward grid has {data.size} values for {msg.width}x{msg.height}")
    return data


def occupancy_grid(
    reward: np.ndarray,
    size: int,
    stamp: Time | None = None,
    frame_id: str = "map",
    resolution: float = 1.0,
) -> OccupancyGrid:
    """The reward scaled linearly to 0..99 (min..max) for map viewers; a flat reward is 50.

    One cell per state, origin at (0, 0), so cell (x, y) is the state y * size + x, matching
    the row-major layout OccupancyGrid uses.
    """
    reward = np.asarray(reward, dtype=np.float64).ravel()
    low, high = float(reward.min()), float(reward.max())
    if high > low:
        scaled = np.rint(99.0 * (reward - low) / (high - low))
    else:
        scaled = np.full(reward.shape, 50.0)
    grid = OccupancyGrid(header=header(stamp, frame_id))
    grid.info.map_load_time = grid.header.stamp
    grid.info.resolution = float(resolution)
    grid.info.width = size
    grid.info.height = size
    grid.info.origin.orientation.w = 1.0
    data = array.array("b")
    data.frombytes(scaled.astype(np.int8).tobytes())
    grid.data = data
    return grid


# -------------------------------------------------------------------------- demonstrations
def demonstration_to_msg(
    states: np.ndarray,
    actions: np.ndarray,
    proficiency: float,
    world_id: str,
    demonstrator_id: str,
    sequence: int,
    stamp: Time | None = None,
    frame_id: str = "map",
) -> DemonstrationMsg:
    return DemonstrationMsg(
        header=header(stamp, frame_id),
        demonstrator_id=demonstrator_id,
        world_id=world_id,
        sequence=int(sequence),
        proficiency=float(proficiency),
        states=_int32(states),
        actions=_int32(actions),
    )


def demonstration_from_msg(msg: DemonstrationMsg) -> tuple[np.ndarray, np.ndarray, float, str]:
    """(states, actions, proficiency, world_id), unvalidated: OnlineLearner.add judges them."""
    return _int_view(msg.states), _int_view(msg.actions), float(msg.proficiency), msg.world_id


def path_msg(
    states: np.ndarray, size: int, stamp: Time | None = None, frame_id: str = "map",
    resolution: float = 1.0,
) -> Path:
    """A demonstration's states as a nav_msgs/Path through the cell centres (for viewers)."""
    states = np.asarray(states, dtype=np.int64)
    path = Path(header=header(stamp, frame_id))
    for state in states:
        pose = PoseStamped(header=path.header)
        pose.pose.position.x = (float(state % size) + 0.5) * resolution
        pose.pose.position.y = (float(state // size) + 0.5) * resolution
        pose.pose.orientation.w = 1.0
        path.poses.append(pose)
    return path
