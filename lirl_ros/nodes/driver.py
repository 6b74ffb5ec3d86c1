"""driver: a simulated robot driver of a known proficiency on a map world, logging its drives.

Parameters:
  proficiency (double, 1.0, in [-1, 1]): 1 a good driver, -1 one that optimises the inverted
      reward, 0 random.
  rate (double, 2.0 drives/s), length (int, 40 steps per drive), count (int, 0 = unlimited,
      per map), seed (int, 0), id (string, "" = the node's name).
  noise (double, 0.25 cells): uniform offset of each pose from its cell centre, per axis.
  step_period (double, 0.2 s): the drive's time per step; pose stamps follow it.
  mode ("path" | "path_demonstration" | "robot_log"): "path" publishes each drive as
      nav_msgs/Path on `drives` (remap it per driver; a learner gives that topic a
      proficiency); "path_demonstration" publishes lirl_interfaces/PathDemonstration on
      path_demonstrations (carrying proficiency, demonstrator_id and sequence); "robot_log"
      drives goal to goal and publishes what a robot publishes (below).
  speed (0.5 m/s), wait (3.0 s at each goal), frame_prefix ("", e.g. "robot1/": its odom and
      base frames' prefix): the robot of robot_log mode, read-only.
  layers (string[], map_layers/roughness, map_layers/preferred_lane): the map's layer topics,
      in the simulator's order (they define the world, as the learner's feature_topics do).
  determinism (0.7), discount (0.9), occupied_threshold (65), moves (4): the motion model,
      read-only; they must match the simulator's for the true reward's world_id to match.
  follow_requests (bool, false): take a learner's DemonstrationRequests (demonstration_requests,
      latched): the next drives start at the requested cells in turn; in path_demonstration
      mode each names the request_id it answers (a nav_msgs/Path has no field for it).
Subscribes map, the layers and map_sim/true_reward (latched). Publishes the drives (RELIABLE
KeepLast(1000)) and every drive again on ~/path (nav_msgs/Path, for viewers) in both path modes.

In robot_log mode the driver is a robot under Nav2 (core.robotlog.simulate): it routes goal to
goal on sin(pi l / 2) times the hidden reward, drives each route at `speed`, waits `wait` s at
its goal, and publishes in real time, `rate` odometry messages a second: nav_msgs/Odometry on
odom with the odom -> base_footprint transform and the localiser's drifting map -> odom on tf
(at half the rate), an amcl-like PoseWithCovarianceStamped on amcl_pose (a tenth), a
PoseStamped goal per drive on goal_pose and the static base_footprint -> base_link on
tf_static (latched), every stamp the log's seconds mapped onto the node's clock; ~/path shows
each route as it sets off. A drive counts (`count`) once the robot has waited at its goal.

The model is the paper's: sample_demonstrations on the received true reward (a proficiency-l
driver follows the soft-optimal policy of sin(pi l / 2) r, one soft-Bellman solve per map and
proficiency), starting on free cells; MapWorld.states_to_poses turns each state sequence into
a log with sub-cell noise, irregular spacing and yaw, stamped from the publish time, one
step_period per step. A new map (or seed) restarts the sequence: the same map and seed always
give the same drives.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from lirl_interfaces.msg import DemonstrationRequest as DemonstrationRequestMsg
from lirl_interfaces.msg import PathDemonstration, RewardGrid
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.parameter import Parameter
from rclpy.time import Time as RclpyTime
from tf2_msgs.msg import TFMessage

from lirl_ros.core import Demonstration, sample_demonstrations
from lirl_ros.core.engine.demos import demonstrator_policy
from lirl_ros.core.io.messages import reward_from_msg
from lirl_ros.core.online.follower import RequestFollower
from lirl_ros.core.robotlog.playback import Due, LogPlayback
from lirl_ros.core.robotlog.simulate import RobotLogger, drive_routes
from lirl_ros.core.worlds.mapinput import Assembly, MapAssembler, MapSpec
from lirl_ros.core.worlds.mapworld import MapWorld, positions_to_cells
from lirl_ros.core.worlds.world import start_distribution
from lirl_ros.nodes import convert, qos
from lirl_ros.nodes.map_sim import LAYER_TOPICS
from lirl_ros.nodes.pacing import Paced
from lirl_ros.nodes.params import declare, declare_demonstrator, declare_settings, value
from lirl_ros.nodes.runner import preset, run_node
from lirl_ros.nodes.topics import (
    GOAL_TOPIC,
    LOCALISER_TOPIC,
    MAP_TOPIC,
    MAP_TRUE_REWARD_TOPIC,
    ODOMETRY_TOPIC,
    PATH_DEMONSTRATIONS_TOPIC,
    REQUESTS_TOPIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
)

__all__ = ["DRIVES_TOPIC", "Driver", "main", "main_bad", "main_good", "pose_steps"]

#: Where a driver in "path" mode publishes (relative; remap per driver, e.g. drives:=drives/good).
DRIVES_TOPIC = "drives"
VIEWER_TOPIC = "~/path"
MODES = ("path", "path_demonstration", "robot_log")
#: robot_log mode: the odometry rate (`rate`) over the tf rate and over the localiser's.
TF_EVERY, LOCALISER_EVERY = 2, 10
#: The map settings a driver declares (as the learner does, from MapSpec): its motion model.
MOTION_SETTINGS = ("determinism", "discount", "occupied_threshold", "moves")
#: Drives sampled per batch (the policy is solved once per map and proficiency).
BLOCK = 32
LOG_THROTTLE = 5.0


def pose_steps(states: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The step of the state sequence each logged pose belongs to (non-decreasing).

    states_to_poses keeps the order, repeats a pose within its cell and skips some middle
    cells, so walking forward to the next step in the pose's cell recovers each pose's step.
    """
    steps = np.empty(len(cells), dtype=np.int64)
    step = 0
    for i, cell in enumerate(cells):
        if states[step] != cell:
            later = np.flatnonzero(states[step + 1:] == cell)
            step = step + 1 + int(later[0]) if later.size else step
        steps[i] = step
    return steps


def pose_stamps_ns(steps: np.ndarray, start_ns: int, step_period: float) -> np.ndarray:
    """Stamps from start_ns: each step's poses spread evenly over that step's time."""
    period_ns = int(round(step_period * 1e9))
    _, first, counts = np.unique(steps, return_index=True, return_counts=True)
    within = np.arange(len(steps)) - np.repeat(first, counts)
    share = np.repeat(counts, counts)
    return start_ns + steps * period_ns + (within * period_ns) // share


class Driver(Paced):
    """Publishes `rate` drives a second on the current map until `count` are out."""

    def __init__(
        self, node_name: str = "driver", default_proficiency: float = 1.0, **kwargs: Any
    ) -> None:
        super().__init__(node_name, **kwargs)
        mode = declare(self, "mode", "path", "'path': nav_msgs/Path on drives; "
                       "'path_demonstration': PathDemonstration on path_demonstrations; "
                       "'robot_log': odom, amcl_pose, goal_pose, tf and tf_static as a robot",
                       read_only=True)
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        robot = mode == "robot_log"
        declare_demonstrator(self, default_proficiency, item="drive", per="map",
                             rate=20.0 if robot else 2.0, length=40, min_length=2,
                             rate_meaning="odometry messages per second (robot_log)"
                             if robot else "")
        declare(self, "noise", 0.25, "pose offset from the cell centre, cells per axis",
                low=0.0, high=0.49)
        declare(self, "step_period", 0.2, "seconds of drive time per step (pose stamps)",
                low=1e-6, high=3600.0)
        declare(self, "speed", 0.5, "m/s along a route (robot_log)", low=1e-3, high=100.0,
                read_only=True)
        declare(self, "wait", 3.0, "seconds standing at each goal (robot_log)", low=0.0,
                high=3600.0, read_only=True)
        declare(self, "frame_prefix", "", "prefix of the robot's odom and base frames, e.g. "
                "'robot1/' (robot_log)", read_only=True)
        layers = declare(self, "layers", list(LAYER_TOPICS), "the map's layer topics, in the "
                         "simulator's order", read_only=True)
        declare(self, "follow_requests", False, "start at the cells a learner's "
                "DemonstrationRequest asks for")
        layers = [str(t) for t in layers if str(t)]
        if len(set(layers)) != len(layers):
            raise ValueError(f"layers has a topic twice: {layers}")
        self.mode = str(mode)
        # the motion model's settings are the simulator's and the learner's (MapSpec)
        spec = declare_settings(self, MapSpec, only=MOTION_SETTINGS,
                                given={"feature_topics": tuple(layers)})
        self._assembler = MapAssembler(spec)

        self.world: MapWorld | None = None  # the map's world, once its true reward is here
        self.world_id = ""
        self.frame_id = "map"
        self._truths: dict[str, np.ndarray] = {}  # world_id -> true reward, latest few
        self._assembled: tuple[MapWorld, str] | None = None  # built, perhaps without truth
        self._truth = np.zeros(0)
        self._start = np.zeros(0)
        self.published = 0  # on the current map
        self.maps = 0  # maps driven on so far
        self._rng = np.random.default_rng(0)
        self._buffer: deque[Demonstration] = deque()
        self._cached_policy: tuple[tuple[str, float], np.ndarray] | None = None
        # World changes against ticks (callbacks may run in parallel).
        self._lock = self._pace_lock = threading.Lock()

        self._playback = LogPlayback()
        self._anchor: tuple[int, float] | None = None  # (clock ns, log s) mapped together
        self._planned = 0  # drives planned on the current map
        self._next_start: tuple[int | None, float] = (None, 0.0)  # (cell, log s) of the next
        if self.mode == "robot_log":
            self._robot_pubs = {
                "odometry": self.create_publisher(Odometry, ODOMETRY_TOPIC, qos.ROBOT_STREAM),
                "localiser": self.create_publisher(PoseWithCovarianceStamped, LOCALISER_TOPIC,
                                                   qos.ROBOT_STREAM),
                "goals": self.create_publisher(PoseStamped, GOAL_TOPIC, qos.ROBOT_STREAM),
                "transforms": self.create_publisher(TFMessage, TF_TOPIC, qos.TF),
                "static": self.create_publisher(TFMessage, TF_STATIC_TOPIC, qos.LATCHED)}
        elif self.mode == "path":
            self._drive_pub = self.create_publisher(Path, DRIVES_TOPIC,
                                                    qos.DEMONSTRATIONS_PUBLISHER)
        else:
            self._drive_pub = self.create_publisher(
                PathDemonstration, PATH_DEMONSTRATIONS_TOPIC, qos.DEMONSTRATIONS_PUBLISHER)
        self._viewer_pub = self.create_publisher(Path, VIEWER_TOPIC, qos.VIEWER)
        self.create_subscription(OccupancyGrid, MAP_TOPIC,
                                 lambda msg: self._on_assembly(self._assembler.map(msg)),
                                 qos.LATCHED)
        for layer in layers:
            self.create_subscription(
                OccupancyGrid, layer,
                lambda msg, name=layer: self._on_assembly(self._assembler.layer(name, msg)),
                qos.LATCHED)
        self.create_subscription(RewardGrid, MAP_TRUE_REWARD_TOPIC, self._on_truth,
                                 qos.LATCHED)
        self.requests = RequestFollower()
        self._request_id = ""  # the request the drive being published answers
        self.create_subscription(DemonstrationRequestMsg, REQUESTS_TOPIC, self._on_request,
                                 qos.LATCHED)
        self._make_timer()
        self.add_post_set_parameters_callback(self._apply)

    # ------------------------------------------------------------------ parameters
    @property
    def demonstrator_id(self) -> str:
        return str(value(self, "id")) or self.get_name()

    @property
    def ready(self) -> bool:
        """True once a map and its true reward are here (drives can be sampled)."""
        return self.world is not None

    @property
    def finished(self) -> bool:
        """True once `count` drives went out on the current map (never if count is 0)."""
        count = int(value(self, "count"))
        return count > 0 and self.published >= count

    def _apply(self, parameters: list[Parameter]) -> None:
        names = {p.name for p in parameters}
        if "rate" in names:
            self._make_timer()
        with self._lock:
            if "seed" in names:
                self._restart()
            elif names & {"proficiency", "length"}:
                self._buffer.clear()  # sampled with the old values

    # ------------------------------------------------------------------------ inputs
    def _on_assembly(self, assembly: Assembly) -> None:
        if assembly.problem:
            self.get_logger().error(f"ignoring unusable map input: {assembly.problem}",
                                    throttle_duration_sec=LOG_THROTTLE)
        elif assembly.world is not None:
            with self._lock:
                self._assembled = (assembly.world, assembly.frame_id or "map")
                self._match()

    def _on_truth(self, msg: RewardGrid) -> None:
        try:
            received = reward_from_msg(msg)
        except (ValueError, TypeError) as error:
            self.get_logger().error(f"ignoring unusable true reward: {error}",
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        if not np.all(np.isfinite(received.reward)):
            self.get_logger().error("ignoring a true reward with non-finite values")
            return
        with self._lock:
            self._truths[received.world_id] = received.reward
            while len(self._truths) > 4:  # a truth waits for its map; old ones go
                self._truths.pop(next(iter(self._truths)))
            self._match()

    def _match(self) -> None:
        """Drive on the assembled map once its true reward is here (caller holds the lock).

        Until then nothing is driven, not even the previous map: the learners have moved on.
        """
        if self._assembled is None:
            return
        world, frame_id = self._assembled
        if self.world is not None and (world.world_id, frame_id) == (self.world_id,
                                                                     self.frame_id):
            return
        self.world = None
        truth = self._truths.get(world.world_id)
        if truth is None:
            self.get_logger().info(
                f"map {world.world_id}: waiting for its true reward (a simulator with other "
                "determinism, discount or layers gives another world)",
                throttle_duration_sec=LOG_THROTTLE)
            return
        if truth.shape != (world.n_states,):
            self.get_logger().error(f"true reward of {world.world_id} has {truth.size} values "
                                    f"for {world.n_states} cells; ignored")
            return
        self._truth = truth
        self.world, self.world_id, self.frame_id = world, world.world_id, frame_id
        self._start = start_distribution(world)
        self.maps += 1
        self._restart()
        self.get_logger().info(
            f"map {world.world_id}: driving at proficiency "
            f"{float(value(self, 'proficiency')):g}")

    def _on_request(self, msg: DemonstrationRequestMsg) -> None:
        world = self.world
        problem = self.requests.receive(msg, self.world_id,
                                        None if world is None else world.n_states)
        if problem:
            self.get_logger().warning(f"ignoring demonstration request: {problem}",
                                      throttle_duration_sec=LOG_THROTTLE)

    # ---------------------------------------------------------------------- sampling
    def _restart(self) -> None:
        self._rng = np.random.default_rng(int(value(self, "seed")))
        self._buffer.clear()
        self.published = 0
        self._playback, self._anchor, self._planned = LogPlayback(), None, 0
        self._next_start = (None, 0.0)

    def start(self) -> None:
        """Resume; a robot's log goes on from where it stopped (its clock re-anchored)."""
        with self._lock:
            self._anchor = None
        super().start()

    def _policy(self, proficiency: float) -> np.ndarray:
        """The soft policy for this map and proficiency, solved once and kept."""
        key = (self.world_id, proficiency)
        if self._cached_policy is None or self._cached_policy[0] != key:
            policy = demonstrator_policy(self.world.mdp, self._truth, proficiency)
            self._cached_policy = (key, policy)
        return self._cached_policy[1]

    def _next(self) -> Demonstration:
        if not self._buffer:
            count = int(value(self, "count"))
            block = BLOCK if count == 0 else max(1, min(BLOCK, count - self.published))
            proficiency = float(value(self, "proficiency"))
            self._buffer.extend(sample_demonstrations(
                self.world.mdp, self._truth, block, int(value(self, "length")), proficiency,
                self._rng, start=self._start, policy=self._policy(proficiency),
            ))
        return self._buffer.popleft()

    def drive(self, stamp: Time) -> Path:
        """The next drive as a stamped nav_msgs/Path in the map's frame (from a requested
        start with follow_requests and a request for this map)."""
        world = self.world
        answer = (self.requests.next_start(self.world_id, world.n_states)
                  if value(self, "follow_requests") else None)
        self._request_id = ""
        if answer is None or world.blocked is not None and world.blocked[answer[1]]:
            demo = self._next()
        else:
            self._request_id, cell = answer
            proficiency = float(value(self, "proficiency"))
            start = np.zeros(world.n_states)
            start[cell] = 1.0
            demo = sample_demonstrations(
                world.mdp, self._truth, 1, int(value(self, "length")), proficiency, self._rng,
                start=start, policy=self._policy(proficiency))[0]
        poses = world.states_to_poses(demo.states, self._rng, noise=float(value(self, "noise")))
        steps = pose_steps(demo.states, positions_to_cells(world.geometry, poses[:, :2]))
        start_ns = RclpyTime.from_msg(stamp).nanoseconds
        stamps = pose_stamps_ns(steps, start_ns, float(value(self, "step_period")))
        return convert.poses_to_path(poses, stamps, self.frame_id, stamp)

    def _tick(self) -> None:
        with self._lock:
            if self._stopped or self.world is None or self.finished:
                return
            if self.mode == "robot_log":
                self._play()
            else:
                self._publish_next()

    # -------------------------------------------------------------------- robot_log
    def _plan(self) -> None:
        """The log of the next drives (a block of them, goal to goal from where the robot
        stands), queued after what is queued."""
        count = int(value(self, "count"))
        block = BLOCK if count == 0 else min(BLOCK, count - self._planned)
        if block <= 0:
            return
        cell, start = self._next_start
        routes = drive_routes(self.world, float(value(self, "proficiency")), block, self._rng,
                              reward=self._truth, start=cell)
        if not routes:
            self.get_logger().warning("no goal reachable far enough away: not driving",
                                      throttle_duration_sec=LOG_THROTTLE)
            return
        rate = float(value(self, "rate"))
        logger = RobotLogger(speed=float(value(self, "speed")), wait=float(value(self, "wait")),
                             odom_rate=rate, tf_rate=rate / TF_EVERY,
                             amcl_rate=rate / LOCALISER_EVERY, start=start,
                             prefix=str(value(self, "frame_prefix")))
        self._playback.extend(logger.log(self.world, routes, self._rng))
        self._planned += len(routes)
        self._next_start = (int(routes[-1][-1]), self._playback.end + 1.0 / rate)

    def _play(self) -> None:
        """Publish what the robot's log has due by now: its seconds mapped onto the clock."""
        if self._playback.drives_left <= 1:
            self._plan()
        now = self.get_clock().now().nanoseconds
        if self._anchor is None:
            if not np.isfinite(self._playback.next_stamp):
                return
            self._anchor = (now, self._playback.next_stamp)
        due = self._playback.due(self._anchor[1] + (now - self._anchor[0]) * 1e-9)
        self._publish_due(due)
        self.published += due.drives
        if due.drives and self.finished:
            self.get_logger().info(f"drove all {self.published} drives")

    def _stamp(self, seconds: float) -> Time:
        ns = self._anchor[0] + round((seconds - self._anchor[1]) * 1e9)
        return Time(sec=ns // 10**9, nanosec=ns % 10**9)

    def _publish_due(self, due: Due) -> None:
        pubs, child = self._robot_pubs, f"{value(self, 'frame_prefix')}base_footprint"
        for kind in ("static", "transforms"):
            if items := getattr(due, kind):
                pubs[kind].publish(convert.tf_msg(items, [self._stamp(t.stamp) for t in items]))
        for pose in due.odometry:
            pubs["odometry"].publish(convert.odometry_msg(pose, child, self._stamp(pose.stamp)))
        for pose in due.localiser:
            pubs["localiser"].publish(convert.localiser_msg(pose, self._stamp(pose.stamp)))
        for goal, route in zip(due.goals, due.routes):
            stamp = self._stamp(goal.stamp)
            pubs["goals"].publish(convert.goal_msg(goal, stamp))
            self._viewer_pub.publish(convert.path_msg(route, self.world.geometry, stamp,
                                                      self.frame_id))

    def _publish_next(self) -> None:
        stamp = self.get_clock().now().to_msg()
        path = self.drive(stamp)
        if self.mode == "path":
            self._drive_pub.publish(path)
        else:
            self._drive_pub.publish(PathDemonstration(
                header=convert.header(stamp, self.frame_id),
                demonstrator_id=self.demonstrator_id, sequence=self.published,
                proficiency=float(value(self, "proficiency")), path=path,
                request_id=self._request_id))
        self._viewer_pub.publish(path)
        self.published += 1
        if self.finished:
            self.get_logger().info(f"published all {self.published} drives")


def main(args: list[str] | None = None) -> int:
    return run_node(Driver, args)


#: The good (proficiency 1) and the bad driver (-1, optimises -r), unless overridden.
main_good = preset(Driver, "good_driver", 1.0)
main_bad = preset(Driver, "bad_driver", -1.0)
