"""Builders of lirl_interfaces / nav_msgs messages from the core's types, for the nodes. No math.

Messages back to core types go through lirl_ros.core.io.messages (attribute access only, shared
with offline replay). Arrays travel as ``array.array`` built from raw bytes: the generated
setters otherwise range-check every element in Python, which dominates the cost of a small
message.
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import (
    Pose,
    PoseStamped,
    PoseWithCovarianceStamped,
    Quaternion,
    TransformStamped,
)
from lirl_interfaces.msg import Demonstration as DemonstrationMsg
from lirl_interfaces.msg import DemonstrationRequest as DemonstrationRequestMsg
from lirl_interfaces.msg import ObjectPlacement, RewardGrid
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
from nav_msgs.msg import MapMetaData, OccupancyGrid, Odometry, Path
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from lirl_ros.core import GridGeometry, ObjectWorld
from lirl_ros.core.robotlog.simulate import LoggedPose, LoggedTransform
from lirl_ros.core.worlds.objectworld import NO_SEED, object_colour

__all__ = [
    "demonstration_to_msg",
    "goal_msg",
    "grid_to_msg",
    "header",
    "localiser_msg",
    "object_markers",
    "occupancy_grid",
    "odometry_msg",
    "path_msg",
    "poses_to_path",
    "request_to_msg",
    "reward_to_msg",
    "tf_msg",
    "world_to_msg",
]

#: The yaw variance (rad^2) a simulated localiser reports beside its position variance.
YAW_VARIANCE = 0.01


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


# ---------------------------------------------------------------------------------- worlds
def world_to_msg(
    world: ObjectWorld, stamp: Time | None = None, frame_id: str = "map"
) -> ObjectWorldMsg:
    """The message that lets any node rebuild exactly this world (MDP, features, truth)."""
    objects = [
        ObjectPlacement(x=int(x), y=int(y), inner_color=int(i), outer_color=int(o))
        for x, y, i, o in world.objects
    ]
    return ObjectWorldMsg(
        header=header(stamp, frame_id),
        world_id=world.world_id,
        width=world.size,
        height=world.size,
        n_colors=world.n_colors,
        determinism=float(world.determinism),
        discount=float(world.discount),
        seed=NO_SEED if world.seed is None else int(world.seed),
        feature_kind=world.feature_kind,
        objects=objects,
    )


def object_markers(
    world: ObjectWorld, stamp: Time | None = None, frame_id: str = "map"
) -> MarkerArray:
    """The world's objects for viewers: a disc of the outer colour with a ball of the inner
    colour on it, at the cell centre; a DELETEALL first, so a new world replaces the old."""
    markers = MarkerArray()
    markers.markers.append(Marker(header=header(stamp, frame_id), action=Marker.DELETEALL))
    for i, (x, y, inner, outer) in enumerate(np.asarray(world.objects, dtype=np.int64)):
        for kind, colour, size, z, ns in ((Marker.CYLINDER, outer, 0.9, 0.05, "outer"),
                                          (Marker.SPHERE, inner, 0.5, 0.35, "inner")):
            marker = Marker(header=header(stamp, frame_id), ns=f"objects/{ns}", id=i,
                            type=kind, action=Marker.ADD)
            marker.pose.position.x, marker.pose.position.y = float(x) + 0.5, float(y) + 0.5
            marker.pose.position.z = z
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = size
            marker.scale.z = 0.1 if kind == Marker.CYLINDER else size
            rgb = object_colour(int(colour)).lstrip("#")
            marker.color.r, marker.color.g, marker.color.b = (
                int(rgb[k:k + 2], 16) / 255.0 for k in (0, 2, 4))
            marker.color.a = 1.0
            markers.markers.append(marker)
    return markers


# --------------------------------------------------------------------------------- rewards
def reward_to_msg(
    reward: np.ndarray,
    geometry: GridGeometry,
    world_id: str,
    source: str,
    variance: np.ndarray | None = None,
    n_demonstrations: int = 0,
    stamp: Time | None = None,
    frame_id: str = "map",
) -> RewardGrid:
    """A RewardGrid over the grid (row-major, index y * width + x)."""
    reward = np.asarray(reward, dtype=np.float64).ravel()
    if reward.shape != (geometry.n_cells,):
        raise ValueError(f"reward has {reward.size} values, the world {geometry.n_cells}")
    msg = RewardGrid(
        header=header(stamp, frame_id),
        world_id=world_id,
        source=source,
        width=geometry.width,
        height=geometry.height,
        data=_float32(reward),
        variance=_float32([] if variance is None else np.asarray(variance).ravel()),
        n_demonstrations=int(n_demonstrations),
    )
    _set_info(msg.info, geometry, msg.header.stamp)
    return msg


def _set_info(info: MapMetaData, geometry: GridGeometry, stamp: Time) -> None:
    """nav_msgs/MapMetaData of a grid: size, resolution, origin pose (yaw about z)."""
    info.map_load_time = stamp
    info.resolution = float(geometry.resolution)
    info.width = geometry.width
    info.height = geometry.height
    x0, y0, yaw = geometry.origin
    info.origin.position.x = float(x0)
    info.origin.position.y = float(y0)
    info.origin.orientation.z = math.sin(yaw / 2.0)
    info.origin.orientation.w = math.cos(yaw / 2.0)


def grid_to_msg(
    values: np.ndarray, geometry: GridGeometry, stamp: Time | None = None,
    frame_id: str = "map",
) -> OccupancyGrid:
    """A nav_msgs/OccupancyGrid of int8 cell values (-1 unknown, 0..100), row-major."""
    values = np.ascontiguousarray(values, dtype=np.int8).ravel()
    if values.shape != (geometry.n_cells,):
        raise ValueError(f"{values.size} cell values for a grid of {geometry.n_cells}")
    grid = OccupancyGrid(header=header(stamp, frame_id))
    _set_info(grid.info, geometry, grid.header.stamp)
    data = array.array("b")
    data.frombytes(values.tobytes())
    grid.data = data
    return grid


def poses_to_path(
    poses: np.ndarray, stamps_ns: np.ndarray | None = None, frame_id: str = "map",
    stamp: Time | None = None,
) -> Path:
    """(N, 2) positions or (N, 3) x, y, yaw poses as a nav_msgs/Path, each pose stamped."""
    poses = np.asarray(poses, dtype=np.float64)
    path = Path(header=header(stamp, frame_id))
    for i, pose in enumerate(poses):
        item = PoseStamped()
        item.header.frame_id = frame_id
        if stamps_ns is not None:
            item.header.stamp.sec, item.header.stamp.nanosec = divmod(int(stamps_ns[i]), 10**9)
        item.pose.position.x, item.pose.position.y = float(pose[0]), float(pose[1])
        yaw = float(pose[2]) if poses.shape[1] > 2 else 0.0
        item.pose.orientation.z, item.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        path.poses.append(item)
    return path


def occupancy_grid(
    reward: np.ndarray,
    geometry: GridGeometry,
    stamp: Time | None = None,
    frame_id: str = "map",
    *,
    low: float = -10.0,
    high: float = 5.0,
    blocked: np.ndarray | None = None,
) -> OccupancyGrid:
    """The reward on a fixed scale for map viewers: `low` -> 0, `high` -> 99, linear and
    clipped, so colours compare across refits; blocked cells are -1 (no reward there).

    One cell per state on the world's grid (resolution, origin), so cell (x, y) is the state
    y * width + x, matching the row-major layout OccupancyGrid uses.
    """
    if not low < high:
        raise ValueError(f"the reward scale needs low < high, got {low}, {high}")
    reward = np.asarray(reward, dtype=np.float64).ravel()
    scaled = np.clip(np.rint(99.0 * (reward - low) / (high - low)), 0.0, 99.0)
    if blocked is not None:
        scaled[np.asarray(blocked, dtype=bool)] = -1.0
    return grid_to_msg(scaled.astype(np.int8), geometry, stamp, frame_id)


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
    request_id: str = "",
) -> DemonstrationMsg:
    return DemonstrationMsg(
        header=header(stamp, frame_id),
        demonstrator_id=demonstrator_id,
        world_id=world_id,
        sequence=int(sequence),
        proficiency=float(proficiency),
        states=_int32(states),
        actions=_int32(actions),
        request_id=request_id,
    )


def request_to_msg(
    cells: np.ndarray,
    scores: np.ndarray,
    geometry: GridGeometry,
    world_id: str,
    request_id: str,
    policy: str,
    demonstrations: int = 0,
    proficiency: float = math.nan,
    stamp: Time | None = None,
    frame_id: str = "map",
) -> DemonstrationRequestMsg:
    """A DemonstrationRequest: start cells, their centres in the map frame and their scores."""
    poses = []
    for x, y in geometry.cell_centres(np.asarray(cells, dtype=np.int64)):
        pose = Pose()
        pose.position.x, pose.position.y = float(x), float(y)
        pose.orientation.w = 1.0
        poses.append(pose)
    return DemonstrationRequestMsg(
        header=header(stamp, frame_id), world_id=world_id, request_id=request_id,
        demonstrations=int(demonstrations), start_cells=_int32(cells), start_poses=poses,
        scores=[float(s) for s in scores], policy=policy, proficiency=float(proficiency),
    )


def path_msg(
    states: np.ndarray, geometry: GridGeometry, stamp: Time | None = None,
    frame_id: str = "map",
) -> Path:
    """A demonstration's states as a nav_msgs/Path through the cell centres (for viewers)."""
    path = Path(header=header(stamp, frame_id))
    for x, y in geometry.cell_centres(states):
        pose = PoseStamped(header=path.header)
        pose.pose.position.x = float(x)
        pose.pose.position.y = float(y)
        pose.pose.orientation.w = 1.0
        path.poses.append(pose)
    return path


# ------------------------------------------------------------------------ a robot's log
# (core.robotlog.simulate's LoggedPose / LoggedTransform as a robot publishes them; the
# rosbags side, for bags written without rclpy, is lirl_ros.bags.robotlog)
def _yaw(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def _pose(pose: LoggedPose) -> Pose:
    out = Pose(orientation=_yaw(pose.yaw))
    out.position.x, out.position.y = float(pose.x), float(pose.y)
    return out


def odometry_msg(pose: LoggedPose, child_frame: str, stamp: Time) -> Odometry:
    """nav_msgs/Odometry in the pose's frame (odom) of `child_frame` (base_footprint); no
    covariance or twist, which the learner does not read."""
    msg = Odometry(header=header(stamp, pose.frame_id), child_frame_id=child_frame)
    msg.pose.pose = _pose(pose)
    return msg


def localiser_msg(pose: LoggedPose, stamp: Time) -> PoseWithCovarianceStamped:
    """An amcl-like geometry_msgs/PoseWithCovarianceStamped: the pose's position variance on
    x and y, YAW_VARIANCE on yaw."""
    msg = PoseWithCovarianceStamped(header=header(stamp, pose.frame_id))
    msg.pose.pose = _pose(pose)
    covariance = np.zeros(36)
    covariance[0] = covariance[7] = pose.variance
    covariance[35] = YAW_VARIANCE
    msg.pose.covariance = covariance
    return msg


def goal_msg(pose: LoggedPose, stamp: Time) -> PoseStamped:
    """A goal as Nav2's goal_pose carries it (geometry_msgs/PoseStamped)."""
    return PoseStamped(header=header(stamp, pose.frame_id), pose=_pose(pose))


def tf_msg(transforms: Sequence[LoggedTransform], stamps: Sequence[Time]) -> TFMessage:
    """tf2_msgs/TFMessage of planar transforms, each with its own stamp."""
    items = []
    for item, stamp in zip(transforms, stamps, strict=True):
        out = TransformStamped(header=header(stamp, item.parent), child_frame_id=item.child)
        out.transform.translation.x, out.transform.translation.y = float(item.x), float(item.y)
        out.transform.rotation = _yaw(item.yaw)
        items.append(out)
    return TFMessage(transforms=items)
