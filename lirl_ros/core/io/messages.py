"""Messages in, core types out: the one set of converters the learner node and offline replay use.

They read attributes only, so they take rclpy messages (arrays are array.array) and
rosbags-decoded ones (numpy arrays) alike, and nothing here imports ROS. They check the form of
a message (ValueError says what is wrong); whether its content fits the learner's problem
(indices in range, the right world) is OnlineLearner's judgement. Builders of messages live with
the nodes (lirl_ros.nodes.convert).
"""

from __future__ import annotations

import array
import math
from typing import Any, NamedTuple

import numpy as np

from lirl_ros.core.worlds.limits import (
    MAX_GRID_CELLS,
    MAX_OBJECTWORLD_COLORS,
    MAX_OBJECTWORLD_SIDE,
)
from lirl_ros.core.worlds.objectworld import FEATURE_KINDS, NO_SEED, ObjectWorld
from lirl_ros.core.worlds.world import GridGeometry

__all__ = [
    "MAX_ID_LENGTH",
    "MAX_PATH_POSES",
    "ReceivedDemonstration",
    "ReceivedGrid",
    "ReceivedPath",
    "ReceivedRequest",
    "ReceivedReward",
    "demonstration_from_msg",
    "geometry_from_info",
    "grid_from_msg",
    "int_array",
    "path_demonstration_from_msg",
    "path_from_msg",
    "request_from_msg",
    "reward_from_msg",
    "text_field",
    "world_from_msg",
]

#: Most poses one path may have (a day-long drive at 10 Hz is under 10^6).
MAX_PATH_POSES = 1_000_000
#: Most characters of any id, kind or frame a message carries (demonstrator, world and request
#: ids, frame ids, feature kinds): a longer one refuses the message, never truncated, since two
#: senders cut to one id would merge; so nothing a sender controls is kept or logged unbounded.
MAX_ID_LENGTH = 256


def text_field(value: Any, name: str) -> str:
    """A message's string field, checked against MAX_ID_LENGTH before anything copies it;
    ValueError ("demonstrator_id longer than 256 characters") for a longer one."""
    if len(value) > MAX_ID_LENGTH:
        raise ValueError(f"{name} longer than {MAX_ID_LENGTH} characters")
    return str(value)


class ReceivedDemonstration(NamedTuple):
    """A Demonstration message's content, unvalidated (OnlineLearner.add judges it)."""

    states: np.ndarray
    actions: np.ndarray
    proficiency: float
    world_id: str
    demonstrator_id: str
    sequence: int
    #: The DemonstrationRequest it answers ("" = none; a bag of older definitions has none).
    request_id: str = ""


class ReceivedRequest(NamedTuple):
    """A DemonstrationRequest's content: where a learner asks the next demonstrations to
    start (cells, best first), for which world, under which id."""

    world_id: str
    request_id: str
    cells: np.ndarray
    scores: np.ndarray
    proficiency: float


class ReceivedReward(NamedTuple):
    """A RewardGrid message's reward (float64, row-major) and the world it belongs to."""

    reward: np.ndarray
    world_id: str
    source: str


def int_array(values: Any) -> np.ndarray:
    """A message's int32[] as a numpy array; array.array (rclpy) without a Python loop."""
    if isinstance(values, array.array):
        return np.frombuffer(values, dtype=np.int32) if len(values) else np.zeros(0, np.int32)
    return np.asarray(values)


def world_from_msg(msg: Any, max_size: int = MAX_OBJECTWORLD_SIDE) -> ObjectWorld:
    """The ObjectWorld a lirl_interfaces/ObjectWorld message describes; ValueError if unusable
    (one larger than max_size a side, or with more than MAX_OBJECTWORLD_COLORS colours, whose
    features grow with them, is refused before anything is built).

    An empty world_id is filled in with the deterministic one (objectworld_id).
    """
    if msg.width != msg.height:
        raise ValueError(f"objectworlds are square, got {msg.width}x{msg.height}")
    if not 2 <= int(msg.width) <= max_size:
        raise ValueError(f"a {msg.width}x{msg.height} objectworld is outside this receiver's "
                         f"limit of 2..{max_size} a side")
    if not 2 <= int(msg.n_colors) <= MAX_OBJECTWORLD_COLORS:
        raise ValueError(f"an objectworld of {msg.n_colors} colours is outside this receiver's "
                         f"limit of 2..{MAX_OBJECTWORLD_COLORS}")
    if len(msg.objects) > int(msg.width) * int(msg.height):
        raise ValueError(f"{len(msg.objects)} objects do not fit {msg.width}x{msg.height} cells")
    world_id = text_field(msg.world_id, "world_id")
    feature_kind = text_field(msg.feature_kind, "feature_kind")
    if feature_kind not in FEATURE_KINDS:
        raise ValueError(f"feature_kind must be one of {FEATURE_KINDS}, got {feature_kind!r}")
    if not 0.0 <= msg.discount < 1.0:
        raise ValueError(f"discount must lie in [0, 1), got {msg.discount}")
    rows = [(o.x, o.y, o.inner_color, o.outer_color) for o in msg.objects]
    objects = np.array(rows, dtype=np.int64).reshape(len(rows), 4)
    seed = None if msg.seed == NO_SEED else int(msg.seed)
    return ObjectWorld(int(msg.width), int(msg.n_colors), objects, float(msg.determinism),
                       float(msg.discount), seed, feature_kind, world_id)


def reward_from_msg(msg: Any) -> ReceivedReward:
    """A RewardGrid's reward as float64 (S,); ValueError if the sizes disagree."""
    data = np.array(msg.data, dtype=np.float64)
    if data.shape != (msg.width * msg.height,):
        raise ValueError(f"reward grid has {data.size} values for {msg.width}x{msg.height}")
    return ReceivedReward(data, text_field(msg.world_id, "world_id"),
                          text_field(msg.source, "source"))


def demonstration_from_msg(msg: Any) -> ReceivedDemonstration:
    """A Demonstration message's fields as arrays and plain values, not yet validated."""
    return ReceivedDemonstration(
        int_array(msg.states), int_array(msg.actions), float(msg.proficiency),
        text_field(msg.world_id, "world_id"), text_field(msg.demonstrator_id, "demonstrator_id"),
        int(msg.sequence), text_field(getattr(msg, "request_id", ""), "request_id"),
    )


def request_from_msg(msg: Any) -> ReceivedRequest:
    """A DemonstrationRequest's fields; ValueError if cells and scores disagree in length."""
    cells = int_array(msg.start_cells).astype(np.int64)
    scores = np.asarray(msg.scores, dtype=np.float64)
    if scores.size and scores.shape != cells.shape:
        raise ValueError(f"{cells.size} start cells but {scores.size} scores")
    return ReceivedRequest(text_field(msg.world_id, "world_id"),
                           text_field(msg.request_id, "request_id"), cells, scores,
                           float(msg.proficiency))


class ReceivedGrid(NamedTuple):
    """A nav_msgs/OccupancyGrid's geometry, its cell values (int8, row-major) and frame."""

    geometry: GridGeometry
    values: np.ndarray
    frame_id: str


class ReceivedPath(NamedTuple):
    """A nav_msgs/Path's positions (N, 2) in its frame, and each pose's stamp (ns)."""

    frame_id: str
    xy: np.ndarray
    stamps_ns: np.ndarray


def _yaw(q: Any) -> float:
    """The rotation about z of a quaternion (the only one a 2-D map has)."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def geometry_from_info(info: Any, max_cells: int = MAX_GRID_CELLS) -> GridGeometry:
    """nav_msgs/MapMetaData to GridGeometry; ValueError for an unusable one (or one of more
    than max_cells cells)."""
    width, height = int(info.width), int(info.height)
    if width * height > max_cells:
        raise ValueError(f"a map of {width}x{height} cells is larger than this receiver's "
                         f"limit of {max_cells} cells")
    position = info.origin.position
    return GridGeometry(width, height, float(info.resolution),
                        (float(position.x), float(position.y), _yaw(info.origin.orientation)))


def grid_from_msg(msg: Any, max_cells: int = MAX_GRID_CELLS) -> ReceivedGrid:
    """A nav_msgs/OccupancyGrid (a map or a feature layer); ValueError if malformed or larger
    than max_cells."""
    geometry = geometry_from_info(msg.info, max_cells)
    data = msg.data
    if isinstance(data, array.array):
        values = np.frombuffer(data, dtype=np.int8) if len(data) else np.zeros(0, np.int8)
    elif isinstance(data, (bytes, bytearray, memoryview)):
        values = np.frombuffer(data, dtype=np.int8)
    else:  # checked before the cast, which would wrap 255 to -1
        values = np.asarray(data)
    if values.shape != (geometry.n_cells,):
        raise ValueError(
            f"occupancy grid has {values.size} cells for {geometry.width}x{geometry.height}"
        )
    if values.size and (values.min() < -1 or values.max() > 100):
        raise ValueError("occupancy values must lie in -1..100")
    return ReceivedGrid(geometry, values.astype(np.int8, copy=False),
                        text_field(msg.header.frame_id, "frame_id"))


def path_from_msg(msg: Any) -> ReceivedPath:
    """A nav_msgs/Path's positions and stamps; ValueError if a pose names another frame."""
    frame_id = text_field(msg.header.frame_id, "frame_id")
    poses = msg.poses
    if len(poses) > MAX_PATH_POSES:
        raise ValueError(f"path of {len(poses)} poses is longer than {MAX_PATH_POSES}")
    xy = np.empty((len(poses), 2))
    stamps = np.empty(len(poses), dtype=np.int64)
    for i, pose in enumerate(poses):
        frame = text_field(pose.header.frame_id, "frame_id")
        if frame and frame != frame_id:
            raise ValueError(f"pose {i} is in frame {frame!r}, the path in {frame_id!r}")
        xy[i] = float(pose.pose.position.x), float(pose.pose.position.y)
        stamp = pose.header.stamp
        stamps[i] = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ReceivedPath(frame_id, xy, stamps)


def path_demonstration_from_msg(msg: Any) -> tuple[ReceivedPath, float, str, int]:
    """A PathDemonstration: (path, proficiency, demonstrator_id, sequence), unvalidated."""
    who = text_field(msg.demonstrator_id, "demonstrator_id")
    return path_from_msg(msg.path), float(msg.proficiency), who, int(msg.sequence)
