"""The embedded session: simulator, expert and inverted demonstrators and the learner in one
process, on one MultiThreadedExecutor, talking over real DDS on loopback.

``SessionConfig(world="map")`` runs the map pipeline instead: map_sim (a generated map with a
hidden true reward), a good driver (proficiency 1, nav_msgs/Path on drives/good, a path topic
of the learner's), a bad driver (proficiency -1, PathDemonstration on path_demonstrations) and
the learner with world_source=map. With ``robot_log=True`` (a map session) the drivers log like
robots instead (the driver's robot_log mode): each in a namespace of its own (``good``, ``bad``)
with its frames prefixed alike (``good/odom``, ``good/base_footprint``) on the one shared /tf
and /tf_static, and the learner follows good/odom at +1 (through TF) and bad/amcl_pose at -1.

    with Session(SessionConfig(demos=80, record=Path("out/bag"))) as session:
        session.add_node(MyViewer(context=session.context))   # optional extra nodes
        result = session.run(progress)
    write_outputs(result, out_dir)

With ``record`` the session records itself (a Recorder node); with ``foxglove_port`` it serves
its topics to the Foxglove app (a FoxgloveBridge node, ``session.foxglove``, on loopback). Extra nodes (a viewer bridge)
must be created with ``session.context`` and added before ``run()``; the session spins them
with its own nodes and destroys them at the end. ``Session.topics()`` lists the topics the
session's nodes use.
"""

from __future__ import annotations

import os
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rclpy
import rclpy.logging
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from lirl_interfaces.msg import Demonstration as DemonstrationMsg
from lirl_interfaces.msg import LearnerStatus, PathDemonstration
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from lirl_ros.core import GridGeometry, ObjectWorld, World, evd
from lirl_ros.core.algorithms.registry import takes_option
from lirl_ros.core.algorithms.results import free_reward
from lirl_ros.core.io.messages import (
    demonstration_from_msg,
    path_demonstration_from_msg,
    path_from_msg,
)
from lirl_ros.core.online.config import LearnerConfig, learner_config
from lirl_ros.core.online.learner import RefitReport
from lirl_ros.core.worlds import validation
from lirl_ros.core.worlds.limits import MAX_MAP_SIDE, MAX_OBJECTWORLD_SIDE, MIN_MAP_SIDE
from lirl_ros.core.worlds.mapgen import MAP_KINDS
from lirl_ros.core.worlds.mapworld import positions_to_cells
from lirl_ros.core.worlds.world import start_distribution
from lirl_ros.nodes import qos
from lirl_ros.nodes.demonstrator import Demonstrator
from lirl_ros.nodes.driver import DRIVES_TOPIC, Driver
from lirl_ros.nodes.learner import Learner
from lirl_ros.nodes.map_sim import LAYER_TOPICS, MapSim
from lirl_ros.nodes.objectworld_sim import ObjectWorldSim
from lirl_ros.nodes.params import parameter_overrides
from lirl_ros.nodes.recorder import DEFAULT_TOPICS as RECORDED_TOPICS
from lirl_ros.nodes.recorder import Recorder
from lirl_ros.nodes.runner import spin_until_shutdown
from lirl_ros.nodes.topics import (
    COSTMAP_TOPIC,
    DEMONSTRATIONS_TOPIC,
    GOAL_TOPIC,
    LOCALISER_TOPIC,
    MAP_TOPIC,
    MAP_TRUE_REWARD_TOPIC,
    ODOMETRY_TOPIC,
    PATH_DEMONSTRATIONS_TOPIC,
    PATH_TOPIC,
    REQUESTS_TOPIC,
    REWARD_MAP_TOPIC,
    REWARD_TOPIC,
    STATUS_TOPIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TRUE_REWARD_TOPIC,
    WORLD_TOPIC,
)
from lirl_ros.runs.outputs import write_json

if TYPE_CHECKING:
    from lirl_ros.nodes.foxglove_bridge import FoxgloveBridge

__all__ = [
    "Session",
    "SessionConfig",
    "SessionMonitor",
    "SessionResult",
    "write_outputs",
]

NODE_NAMES = ("objectworld_sim", "expert_demonstrator", "inverted_demonstrator",
              "mislabelled_demonstrator", "learner",
              "session_monitor", "map_sim", "good_driver", "bad_driver", "good.good_driver",
              "bad.bad_driver")
WORLDS = ("objectworld", "map")
#: The good driver's Path topic in a map session (a path topic of the learner's, at +1).
GOOD_DRIVES_TOPIC = f"{DRIVES_TOPIC}/good"
#: A map session's defaults where they differ from the objectworld session's (SessionConfig's
#: own defaults): 32x32 rooms, 60 drives of 40 steps, LIRL refitting every 10 drives.
MAP_DEFAULTS: dict[str, Any] = {"size": 32, "demos": 60, "length": 40, "rate": 6.0,
                                "refit_every_n": 10, "refit_period": 0.0}
#: A robot-log session's robots: namespace (their topics, and their frames' prefix), the pose
#: topic the learner follows and its proficiency (the good one's odometry goes through TF).
ROBOTS = (("good", ODOMETRY_TOPIC, 1.0), ("bad", LOCALISER_TOPIC, -1.0))
#: How the robots drive in a robot-log session: odometry per second, m/s, seconds at a goal
#: (longer than the learner's stop_seconds, so each drive ends where it stops).
ROBOT_RATE, ROBOT_SPEED, ROBOT_WAIT = 50.0, 3.0, 1.5
#: A robot-log session's defaults over MAP_DEFAULTS: its drives, and map cells of 25 cm (the
#: localiser's 3 cm noise would often break a stop within a 10 cm cell).
ROBOT_LOG_DEFAULTS: dict[str, Any] = {"demos": 20, "resolution": 0.25}
#: Seconds for a robot's last messages to arrive before the drives under way are handed over.
ROBOT_SETTLE = 0.5
#: Seconds the learner may take to receive the world over DDS.
WORLD_TIMEOUT = 30.0
#: Seconds to wait for demonstrations already published when the session stops.
IN_FLIGHT_TIMEOUT = 5.0
#: Demonstrations kept for drawing (a long --duration session keeps the latest ones).
MAX_DRAWN = 2000


@dataclass
class SessionConfig:
    """What a session runs; the defaults finish in well under a minute on two cores."""

    demos: int | None = 80  # stop after this many accepted demonstrations (None: no limit)
    duration: float | None = None  # stop after this many seconds (None: no limit)
    size: int = 16
    colors: int = 2
    seed: int = 0
    negative_fraction: float = 0.25
    rate: float = 8.0  # demonstrations per second, both demonstrators together
    expert_rate: float | None = None  # overrides rate * (1 - negative_fraction)
    inverted_rate: float | None = None  # overrides rate * negative_fraction
    length: int = 8
    algorithm: str = "lirl"
    options: str = ""
    refit_every_n: int = 8
    refit_period: float = 2.0
    feature_kind: str = "binary"
    domain_id: int = 0
    final_refit_timeout: float = 300.0
    quiet_nodes: bool = True  # node logs at WARN, so they do not break the status line
    record: Path | None = None  # record the session's topics into this new bag directory
    world: str = "objectworld"  # or "map": map_sim and drivers (MAP_DEFAULTS, map_defaults())
    map_kind: str = "rooms"  # generated map kind (world "map")
    resolution: float = 0.1  # metres per map cell (world "map")
    estimate_proficiency: bool = False  # LIRL learns each demonstrator's proficiency
    mislabelled: int = 0  # demonstrations of a third demonstrator: proficiency -1, labelled +1
    foxglove_port: int | None = None  # serve the topics to the Foxglove app (0: a free port)
    active: bool = False  # the learner requests starts, the demonstrators follow
    robot_log: bool = False  # (world "map") the drivers log like robots: odom, amcl_pose, tf
    requests_per_refit: int = 4  # start cells per request (with active)
    #: Any other learner setting by its flat name (LearnerConfig: cold_refits_until,
    #: min_demonstrations, the input limits, ...), over those the fields above give.
    learner: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def map_defaults(cls, **values: Any) -> SessionConfig:
        """A map session: MAP_DEFAULTS, then `values` on top."""
        return cls(**{"world": "map", **MAP_DEFAULTS, **values})

    @classmethod
    def robot_log_defaults(cls, **values: Any) -> SessionConfig:
        """A robot-log map session: MAP_DEFAULTS, ROBOT_LOG_DEFAULTS, then `values` on top."""
        return cls.map_defaults(**{"robot_log": True, **ROBOT_LOG_DEFAULTS, **values})

    @property
    def is_map(self) -> bool:
        return self.world == "map"

    def learner_options(self) -> str:
        """The learner's options parameter: --option pairs, estimate_proficiency if asked; a
        map session's path-mode drivers walk as the paper's demonstrator does (no destination),
        so its learner is told so unless --option says otherwise (robot-log drivers go goal to
        goal: the drives' own default)."""
        pairs = [self.options] if self.options else []
        if self.estimate_proficiency:
            pairs.append("estimate_proficiency=true")
        if (self.is_map and not self.robot_log and "demonstrator_model" not in self.options
                and takes_option(self.algorithm, "demonstrator_model")):
            pairs.append("demonstrator_model=wandering")
        return " ".join(pairs)

    def learner_config(self) -> LearnerConfig:
        """The learner's settings: algorithm, options, seed, refit triggers and world source
        from the fields above (a map session's layers), then `learner` (ValueError if bad)."""
        given: dict[str, Any] = {
            "algorithm": self.algorithm, "options": self.learner_options(), "seed": self.seed,
            "refit_every_n": self.refit_every_n, "refit_period": float(self.refit_period),
            "world_source": self.world}
        if self.is_map:
            given["feature_topics"] = LAYER_TOPICS
        return learner_config(**{**given, **self.learner})

    def pose_topics(self) -> dict[str, float]:
        """A robot-log session's pose topics (as the learner in the root namespace names
        them) and their proficiencies; empty otherwise."""
        if not self.robot_log:
            return {}
        return {f"{ns}/{topic}": p for ns, topic, p in ROBOTS}

    def validate(self) -> None:
        """ValueError with the reason when the configuration cannot run."""
        if self.demos is None and self.duration is None:
            raise ValueError("give a demonstration count or a duration (or both)")
        if self.demos is not None and self.demos <= 0:
            raise ValueError(f"--demos must be positive, got {self.demos}")
        if self.duration is not None and not self.duration > 0:
            raise ValueError(f"--duration must be positive, got {self.duration}")
        if not 0.0 <= self.negative_fraction <= 1.0:
            raise ValueError(f"--negative-fraction must lie in [0, 1], got {self.negative_fraction}")
        for name in ("rate", "expert_rate", "inverted_rate"):
            value = getattr(self, name)
            if value is not None and not value >= 0:
                raise ValueError(f"--{name.replace('_', '-')} must not be negative, got {value}")
        if self.expert_count_rate()[1] + self.inverted_count_rate()[1] <= 0:
            raise ValueError("no demonstrator has a positive rate")
        if self.world not in WORLDS:
            raise ValueError(f"--world must be one of {list(WORLDS)}, got {self.world!r}")
        if self.robot_log and (not self.is_map or self.active):
            raise ValueError("--robot-log drives on a map (--world map), without --active")
        if self.is_map:
            if not MIN_MAP_SIDE <= self.size <= MAX_MAP_SIDE:
                raise ValueError(f"--size of a map must lie in {MIN_MAP_SIDE}..{MAX_MAP_SIDE}, "
                                 f"got {self.size}")
            if self.map_kind not in MAP_KINDS:
                raise ValueError(f"--map-kind must be one of {list(MAP_KINDS)}, "
                                 f"got {self.map_kind!r}")
            if self.length < 2:
                raise ValueError(f"--length of a drive must be at least 2, got {self.length}")
            if not self.resolution > 0:
                raise ValueError(f"the map resolution must be positive, got {self.resolution}")
        elif not 2 <= self.size <= MAX_OBJECTWORLD_SIDE:
            raise ValueError(f"--size must lie in 2..{MAX_OBJECTWORLD_SIDE}, got {self.size}")
        if not 0 <= self.seed < 2**31 - 2:
            raise ValueError(f"--seed must lie in 0..{2**31 - 3}, got {self.seed}")
        if self.length <= 0 or self.colors < 2:
            raise ValueError("--length must be positive and --colors at least 2")
        if self.refit_every_n < 0 or self.refit_period < 0:
            raise ValueError("--refit-every and --refit-period must not be negative")
        if self.foxglove_port is not None and not 0 <= self.foxglove_port <= 65535:
            raise ValueError(f"--foxglove port must lie in 0..65535, got {self.foxglove_port}")
        if not 0 <= self.domain_id <= 232:
            raise ValueError(f"--domain-id must lie in 0..232, got {self.domain_id}")
        self.learner_config()  # the learner's own checks, before any node starts

    def _split(self) -> tuple[int, int]:
        if self.demos is None:
            return 0, 0
        negatives = int(round(self.negative_fraction * self.demos))
        return self.demos - negatives, negatives

    def expert_count_rate(self) -> tuple[int, float]:
        """(count, rate) of the expert; count 0 means unlimited."""
        rate = self.expert_rate if self.expert_rate is not None else (
            self.rate * (1.0 - self.negative_fraction))
        count = self._split()[0]
        return count, 0.0 if self.demos is not None and count == 0 else rate

    def inverted_count_rate(self) -> tuple[int, float]:
        rate = self.inverted_rate if self.inverted_rate is not None else (
            self.rate * self.negative_fraction)
        count = self._split()[1]
        return count, 0.0 if self.demos is not None and count == 0 else rate


@dataclass
class SessionResult:
    """Everything a session learned, for plots and the summary."""

    config: SessionConfig
    world: World  # an ObjectWorld, or the learner's MapWorld in a map session
    world_id: str
    true_reward: np.ndarray
    reward: np.ndarray | None
    reports: list[RefitReport]
    demonstrations: list[tuple[np.ndarray, float]]
    by_proficiency: dict[float, int]
    rejected: int
    zero_reward_evd: float
    seconds: float
    interrupted: bool = False
    extra: dict[str, Any] = field(default_factory=dict)
    free_reward: float | None = None  # the last good fit's: free space on its cost map

    @property
    def final(self) -> RefitReport | None:
        good = [r for r in self.reports if r.ok]
        return good[-1] if good else None

    @property
    def n_demonstrations(self) -> int:
        return int(sum(self.by_proficiency.values()))


class SessionMonitor(Node):
    """Watches the session over DDS like any outside tool: status and demonstrations.

    With ``path_topics`` (topic -> proficiency) it watches drives instead: those Path topics
    and PathDemonstrations, kept as map-frame positions (drawn_on puts them on a grid); with
    ``robot_topics`` (a localiser's pose topic -> its proficiency and its robot's goal topic)
    the robots' tracks in the map frame, one drive from each goal to the next.
    """

    def __init__(
        self, node_name: str = "session_monitor", path_topics: dict[str, float] | None = None,
        robot_topics: dict[str, tuple[float, str]] | None = None, **kwargs: Any,
    ) -> None:
        super().__init__(node_name, **kwargs)
        self.status: LearnerStatus | None = None
        self.demonstrations: deque[tuple[np.ndarray, float, str]] = deque(maxlen=MAX_DRAWN)
        self.drives: deque[tuple[np.ndarray, float]] = deque(maxlen=MAX_DRAWN)
        self.answers: Counter[str] = Counter()  # request id -> demonstrations answering it
        self._lock = threading.Lock()
        self.create_subscription(LearnerStatus, STATUS_TOPIC, self._on_status, qos.STATUS)
        self._tracks: dict[str, tuple[list[tuple[float, float]], float]] = {}
        for topic, (proficiency, goals) in (robot_topics or {}).items():
            self._tracks[topic] = ([], proficiency)
            self.create_subscription(PoseWithCovarianceStamped, topic,
                                     lambda msg, t=topic: self._on_track(t, msg),
                                     qos.POSE_SUBSCRIBER)
            self.create_subscription(PoseStamped, goals, lambda _, t=topic: self._end_track(t),
                                     qos.POSE_SUBSCRIBER)
        if robot_topics is not None:
            return
        if path_topics is None:
            self.create_subscription(
                DemonstrationMsg, DEMONSTRATIONS_TOPIC, self._on_demonstration,
                qos.DEMONSTRATIONS_SUBSCRIBER,
            )
            return
        for topic, proficiency in path_topics.items():
            self.create_subscription(
                PathMsg, topic,
                lambda msg, p=proficiency: self._on_drive(path_from_msg(msg).xy, p),
                qos.DEMONSTRATIONS_SUBSCRIBER)
        self.create_subscription(PathDemonstration, PATH_DEMONSTRATIONS_TOPIC,
                                 self._on_path_demonstration, qos.DEMONSTRATIONS_SUBSCRIBER)

    def _on_status(self, msg: LearnerStatus) -> None:
        self.status = msg

    def _on_demonstration(self, msg: DemonstrationMsg) -> None:
        received = demonstration_from_msg(msg)
        with self._lock:
            if received.request_id:
                self.answers[received.request_id] += 1
            self.demonstrations.append(
                (received.states.astype(np.int64), received.proficiency, received.world_id)
            )

    def drawn(self, world_id: str) -> list[tuple[np.ndarray, float]]:
        with self._lock:
            return [(s, p) for s, p, w in self.demonstrations if w == world_id]

    def _on_path_demonstration(self, msg: PathDemonstration) -> None:
        path, proficiency, _, _ = path_demonstration_from_msg(msg)
        if request_id := str(getattr(msg, "request_id", "")):
            with self._lock:
                self.answers[request_id] += 1
        self._on_drive(path.xy, proficiency)

    def _on_drive(self, xy: np.ndarray, proficiency: float) -> None:
        with self._lock:
            self.drives.append((np.asarray(xy, dtype=np.float64), float(proficiency)))

    def _on_track(self, topic: str, msg: PoseWithCovarianceStamped) -> None:
        with self._lock:
            self._tracks[topic][0].append((msg.pose.pose.position.x, msg.pose.pose.position.y))

    def _end_track(self, topic: str) -> None:
        """A robot's new goal: its track so far is one drive."""
        with self._lock:
            track, proficiency = self._tracks[topic]
            if track:
                self.drives.append((np.asarray(track, dtype=np.float64), proficiency))
            self._tracks[topic] = ([], proficiency)

    def drawn_on(self, geometry: GridGeometry) -> list[tuple[np.ndarray, float]]:
        """The drives as cell sequences on `geometry` (for plots): off-map poses dropped,
        consecutive poses in one cell merged."""
        with self._lock:
            drives = [*self.drives, *((np.asarray(track, dtype=np.float64), p)
                                      for track, p in self._tracks.values() if track)]
        drawn = []
        for xy, proficiency in drives:
            cells = positions_to_cells(geometry, xy)
            cells = cells[cells >= 0]
            if cells.size:
                keep = np.concatenate([[True], cells[1:] != cells[:-1]])
                drawn.append((cells[keep], proficiency))
        return drawn


ProgressCallback = Callable[["Session", LearnerStatus | None, str], None]


class Session:
    """Builds the nodes in a context of its own; run() spins them until the stop condition."""

    def __init__(self, config: SessionConfig) -> None:
        config.validate()
        self.config = config
        # Discovery must stay on this machine; rcl reads this at init, so set it first.
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = Context()
        # Our own SIGINT handling: Ctrl-C is a KeyboardInterrupt in run(), which ends cleanly.
        rclpy.init(context=self.context, domain_id=config.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._closed = False
        self.extra_nodes: list[Node] = []
        try:
            self._build_nodes()
        except BaseException:
            self.close()
            raise

    def _build_nodes(self) -> None:
        c = self.config
        ctx = self.context
        if c.quiet_nodes:  # before construction: the nodes log as they start
            for name in NODE_NAMES:
                rclpy.logging.set_logger_level(name, LoggingSeverity.WARN)
        if c.is_map:
            self._build_map_nodes()
        else:
            self._build_objectworld_nodes()
        if c.record is not None:
            if c.quiet_nodes:
                rclpy.logging.set_logger_level("recorder", LoggingSeverity.WARN)
            overrides = [Parameter("output", value=str(c.record))]
            if c.is_map:  # the objectworld session records the recorder's DEFAULT_TOPICS
                overrides.append(Parameter("topics", value=self.topics()))
            elif c.active:  # and the learner's requests
                overrides.append(Parameter("topics", value=[*RECORDED_TOPICS,
                                                            REQUESTS_TOPIC]))
            try:
                self.add_node(Recorder(context=ctx, parameter_overrides=overrides))
            except (ValueError, OSError) as error:  # it exists already, or cannot be made
                raise ValueError(f"--record: {error}") from error
        self.foxglove: FoxgloveBridge | None = None
        if c.foxglove_port is not None:
            # only here: foxglove-sdk is needed for a Foxglove view, not for a session
            from lirl_ros.nodes.foxglove_bridge import DEFAULT_TOPICS as FOXGLOVE_TOPICS
            from lirl_ros.nodes.foxglove_bridge import NODE_NAME as FOXGLOVE_NODE
            from lirl_ros.nodes.foxglove_bridge import FoxgloveBridge

            if c.quiet_nodes:
                rclpy.logging.set_logger_level(FOXGLOVE_NODE, LoggingSeverity.WARN)
            # the drivers' own paths besides drives/ (viewers draw those, not PathDemonstration)
            topics = FOXGLOVE_TOPICS + (["good_driver/path", "bad_driver/path"] if c.is_map else [])
            if c.robot_log:  # a robot's view: its tf, odometry, localiser pose and routes
                topics = FOXGLOVE_TOPICS + [TF_TOPIC, TF_STATIC_TOPIC, *(
                    f"{ns}/{t}" for ns, _, _ in ROBOTS
                    for t in (ODOMETRY_TOPIC, LOCALISER_TOPIC, f"{ns}_driver/path"))]
            try:
                self.foxglove = self.add_node(FoxgloveBridge(context=ctx, parameter_overrides=[
                    Parameter("port", value=c.foxglove_port), Parameter("topics", value=topics)]))
            except ValueError as error:  # the port is taken
                raise ValueError(f"--foxglove: {error}") from error

    def _build_objectworld_nodes(self) -> None:
        c = self.config
        ctx = self.context
        self.sim = ObjectWorldSim(context=ctx, parameter_overrides=[
            Parameter("size", value=c.size), Parameter("colors", value=c.colors),
            Parameter("seed", value=c.seed), Parameter("feature_kind", value=c.feature_kind),
        ])
        self.demonstrators: list[Demonstrator] = []
        # (name, proficiency, (count, rate), seed, the label its messages claim)
        plan = [
            ("expert_demonstrator", 1.0, c.expert_count_rate(), c.seed + 1, ""),
            ("inverted_demonstrator", -1.0, c.inverted_count_rate(), c.seed + 2, ""),
        ]
        if c.mislabelled:  # optimises the inverted reward, claims to be an expert
            plan.append(("mislabelled_demonstrator", -1.0,
                         (c.mislabelled, max(1.0, c.rate * c.negative_fraction)), c.seed + 3,
                         "1.0"))
        for name, proficiency, (count, rate), seed, label in plan:
            if rate > 0:
                demonstrator = Demonstrator(name, proficiency, context=ctx, parameter_overrides=[
                    Parameter("rate", value=float(rate)), Parameter("count", value=count),
                    Parameter("length", value=c.length), Parameter("seed", value=seed),
                    Parameter("label", value=label),
                    Parameter("follow_requests", value=c.active),
                ])
                demonstrator.stop()  # run() starts them once the learner has the world
                self.demonstrators.append(demonstrator)
        self.learner = Learner(context=ctx, parameter_overrides=[
            *parameter_overrides(c.learner_config()),
            Parameter("active_requests", value=c.active),
            Parameter("requests_per_refit", value=c.requests_per_refit),
        ])
        self.monitor = SessionMonitor(context=ctx)

    def _build_map_nodes(self) -> None:
        """map_sim, the good and the bad driver (paths, or robots with robot_log) and the
        learner on the map (its layers as features, following the drivers' drives)."""
        c = self.config
        ctx = self.context
        self.sim = MapSim(context=ctx, parameter_overrides=[
            Parameter("width", value=c.size), Parameter("height", value=c.size),
            Parameter("kind", value=c.map_kind), Parameter("seed", value=c.seed),
            Parameter("resolution", value=float(c.resolution)),
        ])
        self.demonstrators: list[Demonstrator | Driver] = []
        if c.robot_log:
            self.demonstrators.extend(self._robot_drivers())
            poses = c.pose_topics()
            inputs = [Parameter("pose_topics", value=list(poses)),
                      Parameter("pose_proficiencies", value=list(poses.values())),
                      # a goal ends every stream's drive: each robot's drives end at its stops
                      Parameter("goal_topic", value="")]
            self.monitor = SessionMonitor(context=ctx, robot_topics={
                f"{ns}/{LOCALISER_TOPIC}": (p, f"{ns}/{GOAL_TOPIC}") for ns, _, p in ROBOTS})
        else:
            self.demonstrators.extend(self._path_drivers())
            inputs = [Parameter("path_topics", value=[GOOD_DRIVES_TOPIC]),
                      Parameter("path_proficiencies", value=[1.0])]
            self.monitor = SessionMonitor(context=ctx, path_topics={GOOD_DRIVES_TOPIC: 1.0})
        self.learner = Learner(context=ctx, parameter_overrides=[
            *parameter_overrides(c.learner_config()), *inputs,
            Parameter("active_requests", value=c.active),
            Parameter("requests_per_refit", value=c.requests_per_refit),
        ])

    def _path_drivers(self) -> list[Driver]:
        """A good driver on a Path topic, a bad one on path_demonstrations, both stopped."""
        c = self.config
        drivers = []
        for name, proficiency, (count, rate), seed, mode in (
            # active: the good driver's drives name the request they answer (PathDemonstration)
            ("good_driver", 1.0, c.expert_count_rate(), c.seed + 1,
             "path_demonstration" if c.active else "path"),
            ("bad_driver", -1.0, c.inverted_count_rate(), c.seed + 2, "path_demonstration"),
        ):
            if rate > 0:
                remap = ["--ros-args", "-r", f"{DRIVES_TOPIC}:={GOOD_DRIVES_TOPIC}"]
                driver = Driver(name, proficiency, context=self.context,
                                cli_args=remap if mode == "path" else None,
                                parameter_overrides=[
                                    Parameter("rate", value=float(rate)),
                                    Parameter("count", value=count),
                                    Parameter("length", value=c.length),
                                    Parameter("seed", value=seed),
                                    Parameter("mode", value=mode),
                                    Parameter("follow_requests", value=c.active)])
                driver.stop()  # run() starts them once the learner has the map
                drivers.append(driver)
        return drivers

    def _robot_drivers(self) -> list[Driver]:
        """The good and the bad robot, stopped: each in its namespace with its frames
        prefixed by it, on the root namespace's map and the one shared tf and tf_static."""
        c = self.config
        shared = (MAP_TOPIC, *LAYER_TOPICS, MAP_TRUE_REWARD_TOPIC, TF_TOPIC, TF_STATIC_TOPIC)
        remaps = ["--ros-args", *(arg for topic in shared for arg in ("-r", f"{topic}:=/{topic}"))]
        drivers = []
        for (ns, _, proficiency), name, (count, rate), seed in zip(
                ROBOTS, ("good_driver", "bad_driver"),
                (c.expert_count_rate(), c.inverted_count_rate()), (c.seed + 1, c.seed + 2)):
            if rate > 0:  # a robot drives at its own pace (ROBOT_*): the rate only says whether
                driver = Driver(name, proficiency, context=self.context, namespace=ns,
                                cli_args=remaps, parameter_overrides=[
                                    Parameter("mode", value="robot_log"),
                                    Parameter("rate", value=ROBOT_RATE),
                                    Parameter("speed", value=ROBOT_SPEED),
                                    Parameter("wait", value=ROBOT_WAIT),
                                    Parameter("count", value=count),
                                    Parameter("seed", value=seed),
                                    Parameter("frame_prefix", value=f"{ns}/")])
                driver.stop()
                drivers.append(driver)
        return drivers

    @property
    def nodes(self) -> list[Node]:
        """The session's own nodes, then the extra ones."""
        return [self.sim, *self.demonstrators, self.learner, self.monitor, *self.extra_nodes]

    def add_node(self, node: Node) -> Node:
        """Spin another node (made with ``context=session.context``) with the session's."""
        if node.context is not self.context:
            raise ValueError("extra nodes must be created with context=session.context")
        self.extra_nodes.append(node)
        return node

    def topics(self) -> list[str]:
        """The topics the session's nodes publish (what it records, relative names)."""
        if self.config.robot_log:
            robots = [f"{ns}/{topic}" for ns, _, _ in ROBOTS
                      for topic in (ODOMETRY_TOPIC, LOCALISER_TOPIC, GOAL_TOPIC)]
            return [MAP_TOPIC, *LAYER_TOPICS, MAP_TRUE_REWARD_TOPIC, TF_TOPIC, TF_STATIC_TOPIC,
                    *robots, REWARD_TOPIC, REWARD_MAP_TOPIC, COSTMAP_TOPIC, STATUS_TOPIC]
        if self.config.is_map:
            return [MAP_TOPIC, *LAYER_TOPICS, MAP_TRUE_REWARD_TOPIC, GOOD_DRIVES_TOPIC,
                    PATH_DEMONSTRATIONS_TOPIC, REWARD_TOPIC, REWARD_MAP_TOPIC, COSTMAP_TOPIC,
                    STATUS_TOPIC, *([REQUESTS_TOPIC] if self.config.active else [])]
        return [WORLD_TOPIC, TRUE_REWARD_TOPIC, DEMONSTRATIONS_TOPIC, PATH_TOPIC,
                REWARD_TOPIC, REWARD_MAP_TOPIC, STATUS_TOPIC]

    # ------------------------------------------------------------------------ running
    def _should_stop(self, started: float) -> tuple[bool, str]:
        c = self.config
        if c.duration is not None and time.monotonic() - started >= c.duration:
            return True, f"{c.duration:g} s elapsed"
        if c.demos is not None and c.is_map:
            # Drives, not demonstrations: a drive cut by an obstacle is several of those.
            if all(d.finished for d in self.demonstrators):
                if self._all_sent_at is None:
                    self._all_sent_at = time.monotonic()
                if (self._arrived() >= sum(d.published for d in self.demonstrators)
                        or time.monotonic() - self._all_sent_at > IN_FLIGHT_TIMEOUT):
                    return True, f"{c.demos} drives sent"
        elif c.demos is not None:
            if self.learner.core.state().n_demonstrations >= c.demos + c.mislabelled:
                return True, f"{c.demos} demonstrations received"
            if all(d.finished for d in self.demonstrators):
                # Every demonstration is out; allow delivery, then stop (reliable QoS: no loss).
                if self._all_sent_at is None:
                    self._all_sent_at = time.monotonic()
                elif time.monotonic() - self._all_sent_at > IN_FLIGHT_TIMEOUT:
                    return True, "demonstrators finished"
        return False, ""

    def _arrived(self) -> int:
        """What the learner has taken in: each message is at least one demonstration or one
        rejection (a drive may be cut into several pieces); of a robot's log, the drives it
        cut (one too short to learn among them)."""
        state = self.learner.core.state()
        if self.config.robot_log:
            return sum(n for reason, n in state.robot_log.items()
                       if reason.startswith("cut: ") and reason != "cut: no motion")
        return state.n_demonstrations + state.rejected_total

    def _ready(self) -> bool:
        """The learner (and, on a map, every driver: it needs the true reward) has the world."""
        if self.learner.core.state().world_id != self.sim.world_id:
            return False
        return not self.config.is_map or all(
            d.world_id == self.sim.world_id and d.ready for d in self.demonstrators)

    def run(self, progress: ProgressCallback | None = None, tick: float = 0.25) -> SessionResult:
        """Spin until --demos or --duration, refit once more on everything, collect results."""
        if self._closed:
            raise RuntimeError("session already closed")
        report = progress or (lambda session, status, phase: None)
        executor = MultiThreadedExecutor(context=self.context)
        for node in self.nodes:
            executor.add_node(node)
        spinner = threading.Thread(target=spin_until_shutdown, args=(executor,),
                                   name="session-executor", daemon=True)
        started = time.monotonic()
        self._all_sent_at: float | None = None
        interrupted = False
        spinner.start()
        try:
            try:
                # Demonstrations sent before the learner has the world would only be rejected.
                while not self._ready():
                    if time.monotonic() - started > WORLD_TIMEOUT:
                        raise RuntimeError("the learner never received the world")
                    report(self, self.monitor.status, "waiting for the world")
                    time.sleep(min(tick, 0.05))
                for demonstrator in self.demonstrators:
                    demonstrator.start()
                started = time.monotonic()
                while True:
                    stop, why = self._should_stop(started)
                    if stop:
                        break
                    report(self, self.monitor.status, "streaming")
                    time.sleep(tick)
                for demonstrator in self.demonstrators:
                    demonstrator.stop()
                # Let what is already published arrive (reliable: it does), then fit on it all.
                sent = sum(d.published for d in self.demonstrators)
                deadline = time.monotonic() + IN_FLIGHT_TIMEOUT
                while self._arrived() < sent and time.monotonic() < deadline:
                    time.sleep(0.01)
                if self.config.robot_log:  # the end of the robots' logs
                    time.sleep(ROBOT_SETTLE)
                    self.learner.finish_drives()
                report(self, self.monitor.status, f"stopping ({why}); final refit")
                ticket = self.learner.request_refit()
                deadline = time.monotonic() + self.config.final_refit_timeout
                while not self.learner.wait_for_refit(ticket, tick):
                    if time.monotonic() > deadline:
                        break
                    report(self, self.monitor.status, "final refit")
                # The final status reaches the monitor over DDS shortly after the fit.
                time.sleep(min(tick, 0.2))
                report(self, self.learner.status(), "done")
            except KeyboardInterrupt:
                interrupted = True
                for demonstrator in self.demonstrators:
                    demonstrator.stop()
            return self._result(time.monotonic() - started, interrupted)
        finally:
            executor.shutdown()
            spinner.join(5.0)
            self.close()

    def _result(self, seconds: float, interrupted: bool) -> SessionResult:
        state = self.learner.core.state()
        world = state.world if state.world is not None else self.sim.world
        world_id = state.world_id or self.sim.world_id
        if state.true_reward is not None:
            truth = state.true_reward
        elif world.true_reward is not None:
            truth = world.true_reward
        else:  # a map the learner rebuilt, its truth never delivered: the simulator's
            truth = self.sim.world.true_reward
        extra: dict[str, Any] = {}
        if self.config.active:
            extra["requests"] = [
                {"request_id": rid, "policy": plan.policy, "cells": [int(c) for c in plan.cells],
                 "scores": [float(s) for s in plan.scores], "seconds": seconds,
                 "answered": int(self.monitor.answers.get(rid, 0))}
                for rid, plan, seconds in self.learner.requests]
        if estimates := state.proficiency_estimates():
            extra["proficiency_estimates"] = estimates
        start = None
        if self.config.is_map:
            start = start_distribution(world)  # EVD from the free cells, as the learner's
            extra.update({
                "drives": {d.get_name(): int(d.published) for d in self.demonstrators},
                "path_cuts": dict(state.path_cuts),
                **({"robot_log": dict(state.robot_log)} if self.config.robot_log else {}),
            })
        return SessionResult(
            config=self.config,
            world=world,
            world_id=world_id,
            true_reward=np.asarray(truth, dtype=np.float64),
            reward=None if state.reward is None else np.asarray(state.reward, dtype=np.float64),
            reports=list(state.history),
            demonstrations=(self.monitor.drawn_on(world.geometry) if self.config.is_map
                            else self.monitor.drawn(world_id)),
            by_proficiency={float(p): int(n) for p, n in zip(state.proficiencies, state.counts)},
            rejected=state.rejected_total,
            zero_reward_evd=float(evd(world.mdp, truth, np.zeros(world.n_states), start=start)),
            seconds=seconds,
            interrupted=interrupted,
            extra=extra,
            free_reward=free_reward(state.last_fit),
        )

    def close(self) -> None:
        """Destroy every node (the learner's worker stops) and shut the context down."""
        if self._closed:
            return
        self._closed = True
        nodes = [*self.extra_nodes]  # then ours; some are missing if __init__ failed half-way
        for attribute in ("monitor", "learner", "sim"):
            node = getattr(self, attribute, None)
            if node is not None:
                nodes.append(node)
        nodes.extend(getattr(self, "demonstrators", []))
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------------------ outputs
def summary(result: SessionResult) -> dict[str, Any]:
    """A JSON-ready summary of a session."""
    final = result.final
    world = result.world
    if isinstance(world, ObjectWorld):
        described: dict[str, Any] = {"size": world.size, "objects": int(len(world.objects))}
    else:
        g = world.geometry
        described = {
            "world": "map", "map_kind": result.config.map_kind, "width": g.width,
            "height": g.height, "resolution": g.resolution,
            "blocked_cells": int(np.sum(world.blocked)) if world.blocked is not None else 0,
            **result.extra, **route_figures(result),
        }
    return {
        "world_id": result.world_id,
        **described,
        "demonstrations": result.n_demonstrations,
        "demonstrations_by_proficiency": {f"{p:g}": n for p, n in result.by_proficiency.items()},
        "rejected": result.rejected,
        "proficiency_estimates": result.extra.get("proficiency_estimates", {}),
        **({"requests": result.extra["requests"]} if "requests" in result.extra else {}),
        "refits": sum(1 for r in result.reports if r.ok),
        "final_evd": None if final is None else final.evd,
        "final_evd_soft": None if final is None else final.evd_soft,
        "final_fit_demonstrations": None if final is None else final.n_demonstrations,
        "final_fit_seconds": None if final is None else final.seconds,
        "zero_reward_evd": result.zero_reward_evd,
        "wall_seconds": result.seconds,
        "interrupted": result.interrupted,
        "history": [
            {"demonstrations": r.n_demonstrations, "evd": r.evd, "seconds": r.seconds,
             "iterations": r.iterations, "ok": r.ok, "message": r.message, "start": r.start,
             "held_out_nll": r.held_out_nll}
            for r in result.reports
        ],
        "config": asdict(result.config),
    }


#: New start/goal pairs a map session's cost map is routed between (route_figures).
ROUTE_PAIRS = 30


def route_figures(result: SessionResult) -> dict[str, float]:
    """A map session's learned cost map (free space from the fit's free_reward) judged as a
    planner uses it, on the hidden truth:
    the regret ratio of routes between ROUTE_PAIRS new pairs (1 is optimal), and a shortest
    path's (every cell alike) for scale; none without a reward or a truth."""
    world, truth = result.world, result.true_reward
    if result.reward is None or truth is None or getattr(world, "blocked", None) is None:
        return {}
    hidden = validation.routes_on(world, truth)
    pairs = validation.random_pairs(world, ROUTE_PAIRS, np.random.default_rng(result.config.seed),
                                    hidden, min_distance=4 * world.geometry.resolution)
    if not pairs:
        return {}
    flat = np.zeros(world.n_states)
    return {"route_regret": validation.route_regret(world, result.reward, hidden, pairs,
                                                    result.free_reward)[0],
            "shortest_path_regret": validation.route_regret(world, flat, hidden, pairs)[0]}


def write_outputs(result: SessionResult, out_dir: Path) -> dict[str, Path]:
    """reward.png (learned beside true, with objects or blocked cells, and the demonstrations
    or drives), evd.png, summary.json."""
    from lirl_ros.runs import plots  # matplotlib loads only when a session writes its figures

    out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    final = result.final
    learned = result.reward if result.reward is not None else np.zeros(result.world.n_states)
    evd_text = "no fit" if final is None else f"EVD {final.evd:.3g} after {final.n_demonstrations} demos"
    figure = plots.plot_reward_comparison(
        learned, result.true_reward, result.world, result.demonstrations,
        title=f"{result.config.algorithm} on {result.world_id}: {evd_text}",
        learned_title=f"learned reward ({result.config.algorithm})",
        requested=sorted({c for r in result.extra.get("requests", []) for c in r["cells"]}),
    )
    written["reward"] = plots.save(figure, out_dir / "reward.png")
    good = [r for r in result.reports if r.ok]
    g = result.world.geometry
    if result.config.is_map:
        title = f"EVD against drives ({g.width}x{g.height} {result.config.map_kind} map)"
    else:
        title = f"EVD against demonstrations ({g.width}x{g.height} objectworld)"
    figure = plots.plot_evd_curve(
        [r.n_demonstrations for r in good], [r.evd for r in good], result.zero_reward_evd,
        label=result.config.algorithm, title=title,
        xlabel="drives (demonstrations)" if result.config.is_map else "demonstrations",
    )
    written["evd"] = plots.save(figure, out_dir / "evd.png")
    written["summary"] = write_json(summary(result), out_dir / "summary.json")
    return written
