"""learner: online reward learning from streamed demonstrations; a thin adapter over OnlineLearner.

Parameters: every setting of the learner (core.online.config.LearnerConfig: algorithm and
options, seed, the refit policy, input limits, world source and policy, a map's motion model)
and the node's own (nodes.learner_settings.LearnerNodeSettings: timers, the reward map's scale,
active requests, a map world's topics), declared from their fields with their descriptions and
ranges; docs/architecture.md, "Learner parameters", is their table (generated from the same
fields). Read-only unless a setting is live (the refit policy, timers, requests); a runtime
change is checked as a start-up value is.

Every topic name is relative, so ``--ros-args -r __ns:=/robot1`` moves the learner with its
pipeline. Subscribes objectworld/world and objectworld/true_reward (latched) and
demonstrations (RELIABLE, KEEP_ALL); with world_source map, map_topic, the feature_topics
(latched), the path_topics (nav_msgs/Path at their path_proficiencies), path_demonstrations
(PathDemonstration, each with its own proficiency) and true_reward_topic, and with pose_topics
a robot's own log: tf and tf_static (tf2_msgs/TFMessage, QoS as tf2_ros's listener), each pose
topic with the message type the ROS graph reports for it (polled until it shows; a topic of
another type, or of two, is refused, logged once and counted) and goal_topic; the drive under
way is handed over at shutdown. Publishes lirl/reward (RewardGrid on the learning grid) and
lirl/reward_map (nav_msgs/OccupancyGrid in the frame and geometry of the input map: a pooled
world's learning cells drawn back onto the map's cells, the map's blocked cells -1) and, on a
map, lirl/costmap (the cost map `lirl export` writes, as an OccupancyGrid a Nav2 static layer
reads: 0..99 free, 100 lethal), all latched, lirl/status (LearnerStatus) and, with
active_requests, demonstration_requests (latched: where the next demonstrations should start,
lirl_ros.core.online.requests). Services: ~/reset (std_srvs/Trigger: forget the
demonstrations), ~/refit (std_srvs/Trigger: refit now, answered when done), ~/save
(lirl_interfaces/SaveReward: write reward, variance, world and model into a new directory
under save_root, resolved once at start-up; a path resolving outside it is refused; `lirl fit
--init DIR` continues from the model).

Validation, aggregation, warm starts, when to refit and the keep-the-last-good-reward rule live
in the core; this node adds a worker thread so that fits never run in a callback (callbacks
only fold a demonstration into counts, O(length)), and so that demonstrations keep being
counted while a fit runs.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path as FilePath
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from lirl_interfaces.msg import Demonstration as DemonstrationMsg
from lirl_interfaces.msg import DemonstrationRequest as DemonstrationRequestMsg
from lirl_interfaces.msg import LearnerStatus, PathDemonstration, RewardGrid
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
from lirl_interfaces.srv import SaveReward
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage

from lirl_ros.core.algorithms.results import free_reward
from lirl_ros.core.algorithms.transfer import reward_on_map
from lirl_ros.core.io.poses import ODOMETRY, POSE, POSE_WITH_COVARIANCE
from lirl_ros.core.online.config import LearnerConfig
from lirl_ros.core.online.learner import OnlineLearner, Refit, RefitReport
from lirl_ros.core.online.requests import RequestPlan, RequestPlanner
from lirl_ros.core.online.state import Arrival
from lirl_ros.core.online.storage import save_learner
from lirl_ros.core.worlds.mapio import learned_costmap
from lirl_ros.core.worlds.pooling import map_cells_of
from lirl_ros.nodes import convert, qos
from lirl_ros.nodes.learner_settings import LearnerNodeSettings
from lirl_ros.nodes.params import declare_settings, updated_settings
from lirl_ros.nodes.runner import run_node
from lirl_ros.nodes.topics import (
    COSTMAP_TOPIC,
    DEMONSTRATIONS_TOPIC,
    PATH_DEMONSTRATIONS_TOPIC,
    REQUESTS_TOPIC,
    REWARD_MAP_TOPIC,
    REWARD_TOPIC,
    STATUS_TOPIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TRUE_REWARD_TOPIC,
    WORLD_TOPIC,
)

__all__ = ["Learner", "main"]

#: How often the worker looks at the clock when nothing wakes it.
WORKER_POLL = 0.1
#: Minimum seconds between two log lines about rejected input.
LOG_THROTTLE = 5.0
#: Most ~/refit calls waiting at once (also the depth of its request queue, so a burst up to
#: it is held, not dropped by DDS); one more is answered at once with a refusal.
MAX_REFIT_WAITING = 100
#: Seconds between looks at the graph for pose topics not subscribed yet.
TOPIC_POLL = 0.5
#: The message class of each pose topic type.
POSE_CLASSES = {ODOMETRY: Odometry, POSE_WITH_COVARIANCE: PoseWithCovarianceStamped,
                POSE: PoseStamped}
TF_TYPE = "tf2_msgs/msg/TFMessage"


def _number(value: Any) -> float:
    """A float for a message field; NaN for none."""
    return math.nan if value is None else float(value)


class Learner(Node):
    """Feeds an OnlineLearner from topics and publishes what its refits learn."""

    def __init__(self, node_name: str = "learner", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        # A bad value, algorithm or option is a ValueError: run_node reports it, exit status 2.
        self.config = declare_settings(self, LearnerConfig)
        self.settings = declare_settings(self, LearnerNodeSettings)
        self.core = OnlineLearner(self.config)
        #: ~/save writes only under this, fixed now: a later chdir or request cannot move it.
        self.save_root = FilePath(self.settings.save_root).resolve()

        self.last_report: RefitReport | None = None
        self.last_good: RefitReport | None = None
        self.refits = 0  # successful refits published (consistent with last_good in status)
        self.requests: list[tuple[str, RequestPlan, float]] = []  # (id, plan, seconds), world
        self._planner: RequestPlanner | None = None  # the worker's, for the current world

        # Worker state. _requested/_completed number explicit refit requests (request_refit).
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._done = threading.Condition()
        self._requested = 0
        self._completed = 0
        self._fitting = False
        self._refit_waiting: list[tuple[int, Future]] = []  # ~/refit calls: (ticket, answer)
        self._last_fit_end = time.monotonic()
        self._rejection_logged = -math.inf  # when a refusal was last logged (LOG_THROTTLE)
        self._publish_lock = threading.Lock()
        self._destroyed = False

        self._reward_pub = self.create_publisher(RewardGrid, REWARD_TOPIC, qos.LATCHED)
        self._map_pub = self.create_publisher(OccupancyGrid, REWARD_MAP_TOPIC, qos.LATCHED)
        self._costmap_pub = self.create_publisher(OccupancyGrid, COSTMAP_TOPIC, qos.LATCHED)
        self._status_pub = self.create_publisher(LearnerStatus, STATUS_TOPIC, qos.STATUS)
        self._request_pub = self.create_publisher(DemonstrationRequestMsg, REQUESTS_TOPIC,
                                                  qos.LATCHED)
        if self.config.is_map:
            self._subscribe_map_inputs()
        else:
            self._subscribe_world_inputs()
        self.create_service(Trigger, "~/reset", self._on_reset)
        # A coroutine awaiting the worker holds no executor thread: calls wait side by side,
        # up to MAX_REFIT_WAITING, and every one waiting when a refit ends shares its result.
        self.create_service(Trigger, "~/refit", self._on_refit,
                            qos_profile=QoSProfile(depth=MAX_REFIT_WAITING,
                                                   reliability=ReliabilityPolicy.RELIABLE),
                            callback_group=ReentrantCallbackGroup())
        self.create_service(SaveReward, "~/save", self._on_save)
        self._status_timer = self.create_timer(self.settings.status_period, self.publish_status)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._on_parameters)

        self._worker = threading.Thread(target=self._work, name=f"{node_name}-refit", daemon=True)
        self._worker.start()
        # rclpy 9's Context shutdown destroys only every other node it tracks (it untracks
        # while iterating), so destroy_node alone cannot be relied on to stop the worker.
        self.context.on_shutdown(self._on_context_shutdown)
        refit = self.config.refit
        self.get_logger().info(
            f"learner ready: {self.config.algorithm}, options {dict(self.core.options)}, refit "
            f"every {refit.refit_every_n or '-'} demos / {refit.refit_period or '-'} s"
        )

    # ------------------------------------------------------------------ parameters
    def _subscribe_world_inputs(self) -> None:
        self.create_subscription(ObjectWorldMsg, WORLD_TOPIC,
                                 lambda msg: self._receive("world", msg), qos.LATCHED)
        self.create_subscription(RewardGrid, TRUE_REWARD_TOPIC,
                                 lambda msg: self._receive("true_reward", msg), qos.LATCHED)
        self.create_subscription(
            DemonstrationMsg, DEMONSTRATIONS_TOPIC,
            lambda msg: self._receive("demonstration", msg, f"demonstration "
                                      f"{str(msg.demonstrator_id)[:64]}#{msg.sequence}"),
            qos.DEMONSTRATIONS_SUBSCRIBER)

    def _subscribe_map_inputs(self) -> None:
        """The map, its layers, its truth and the drives (world_source map)."""
        self.create_subscription(OccupancyGrid, self.settings.map_topic,
                                 lambda msg: self._receive("map", msg), qos.LATCHED)
        if truth := self.settings.true_reward_topic:
            self.create_subscription(RewardGrid, truth,
                                     lambda msg: self._receive("true_reward", msg), qos.LATCHED)
        for layer in self.config.map.feature_topics:
            self.create_subscription(
                OccupancyGrid, layer,
                lambda msg, name=layer: self._receive("layer", msg, source=name), qos.LATCHED)
        for topic, proficiency in self.settings.drives.items():
            self.create_subscription(
                Path, topic,
                lambda msg, t=topic, p=proficiency: self._receive(
                    "path", msg, f"path on {t}", source=t, proficiency=p),
                qos.DEMONSTRATIONS_SUBSCRIBER)
        self.create_subscription(
            PathDemonstration, PATH_DEMONSTRATIONS_TOPIC,
            lambda msg: self._receive("path_demonstration", msg, f"drive "
                                      f"{str(msg.demonstrator_id)[:64]}#{msg.sequence}"),
            qos.DEMONSTRATIONS_SUBSCRIBER)
        if self.settings.pose_topics:
            self._subscribe_robot_log()

    def _subscribe_robot_log(self) -> None:
        """tf, tf_static and the goals now; each pose topic once the graph shows its type."""
        for kind, topic, profile in (("transforms", TF_TOPIC, qos.TF),
                                     ("static_transforms", TF_STATIC_TOPIC, qos.TF_STATIC)):
            self.create_subscription(
                TFMessage, topic, lambda msg, k=kind, t=topic: self._receive(
                    k, msg, f"transforms on {t}", source=t, msgtype=TF_TYPE), profile)
        if goal := self.settings.goal_topic:
            goal = self.resolve_topic_name(goal)
            self.create_subscription(
                PoseStamped, goal, lambda msg: self._receive(
                    "goal", msg, f"goal on {goal}", source=goal, msgtype=POSE),
                qos.POSE_SUBSCRIBER)
        # full name -> proficiency; the source of its drives is the full name, as in a bag
        self._pose_waiting = {self.resolve_topic_name(t): p
                              for t, p in self.settings.poses.items()}
        self._pose_refused: dict[str, tuple[str, ...]] = {}  # topic -> the types refused
        self._pose_timer = self.create_timer(TOPIC_POLL, self._find_pose_topics)
        self._find_pose_topics()

    def _find_pose_topics(self) -> None:
        """Subscribe each waiting pose topic that the graph shows with exactly one pose type;
        the core refuses (and counts) any other, once per set of types seen."""
        graph = dict(self.get_topic_names_and_types())
        for topic, proficiency in list(self._pose_waiting.items()):
            types = tuple(sorted(graph.get(topic, ())))
            if not types or self._pose_refused.get(topic) == types:
                continue
            if problem := self.core.pose_topic(topic, types):
                self._pose_refused[topic] = types
                self.get_logger().error(f"not following pose topic {topic}: {problem}")
                continue
            msgtype = types[0]
            self.create_subscription(
                POSE_CLASSES[msgtype], topic,
                lambda msg, t=topic, p=proficiency, k=msgtype: self._receive(
                    "pose", msg, f"pose on {t}", source=t, proficiency=p, msgtype=k),
                qos.POSE_SUBSCRIBER)  # best effort: takes reliable and best-effort publishers
            del self._pose_waiting[topic]
            self.get_logger().info(f"following {topic} ({msgtype}) at proficiency "
                                   f"{proficiency:g}")
        if not self._pose_waiting:
            self._pose_timer.cancel()  # (destroying it from its own callback races the executor)

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a runtime value its setting refuses (every start-up check, not only the
        ranges rclpy knows)."""
        try:
            updated_settings(self.config, parameters)
            updated_settings(self.settings, parameters)
        except (ValueError, TypeError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _on_parameters(self, parameters: list[Parameter]) -> None:
        self.config = updated_settings(self.config, parameters)
        self.settings = updated_settings(self.settings, parameters)
        self.core.retune(self.config.refit)
        if any(p.name == "status_period" for p in parameters):
            self.destroy_timer(self._status_timer)
            self._status_timer = self.create_timer(self.settings.status_period,
                                                   self.publish_status)
        self._wake.set()

    # ---------------------------------------------------------------------- inputs
    def _receive(self, kind: str, msg: Any, what: str = "", *, source: str = "",
                 proficiency: float = math.nan, msgtype: str = "") -> None:
        """One message into the core: log what it refused (throttled), announce a new world,
        wake the worker when the refit policy asks for a refit."""
        arrival = self.core.receive(kind, msg, source=source, proficiency=proficiency,
                                    msgtype=msgtype)
        self._arrived(arrival, kind, what)

    def _arrived(self, arrival: Arrival, kind: str, what: str) -> None:
        """What the node does with an arrival: the logs, a new world, the worker's wake-up."""
        if arrival.problem and kind == "true_reward":
            self.get_logger().warning(f"ignoring true reward: {arrival.problem[:300]}",
                                      throttle_duration_sec=LOG_THROTTLE)
        elif arrival.problem:
            self.get_logger().error(f"ignoring unusable world input: {arrival.problem[:300]}",
                                    throttle_duration_sec=LOG_THROTTLE)
        if arrival.new and arrival.world is not None:
            self._new_world(arrival.world)
        now = time.monotonic()
        if arrival.rejection is not None and now - self._rejection_logged >= LOG_THROTTLE:
            # throttled here: the count needs core.state(), too dear to build per refusal
            self._rejection_logged = now
            self.get_logger().warning(
                f"rejected {what}: {arrival.rejection.reason[:300]} "
                f"({self.core.state().rejected_total} rejected so far)")
        if arrival.due:
            self._wake.set()

    def _new_world(self, world: Any) -> None:
        self.last_report = self.last_good = None
        self.requests = []
        geometry = world.geometry
        self.get_logger().info(
            f"world {world.world_id}: {geometry.width}x{geometry.height}, learning with "
            f"{self.config.algorithm}"
        )
        self.publish_status()

    # -------------------------------------------------------------------- services
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        forgotten = self.core.reset()
        self.last_report = self.last_good = None
        response.success = self.core.state().world is not None
        response.message = (f"forgot {forgotten} demonstrations" if response.success
                            else "no world yet: nothing to forget")
        self.publish_status()
        return response

    async def _on_refit(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Refit on everything received; answered when the fit is done (or refused). Calls
        that arrive together join one ticket, so a burst costs one or two refits."""
        state, least = self.core.state(), self.config.refit.min_demonstrations
        if state.world is None:
            response.success, response.message = False, "no world yet"
            return response
        if state.n_demonstrations < least:
            response.success = False
            response.message = (f"{state.n_demonstrations} demonstrations, fewer than "
                                f"min_demonstrations ({least})")
            return response
        answer: Future = Future(executor=self.executor)
        answer.add_done_callback(lambda _: None)  # its completion wakes the executor
        with self._done:
            if len(self._refit_waiting) >= MAX_REFIT_WAITING:
                response.success = False
                response.message = (f"{MAX_REFIT_WAITING} refit calls are waiting already: "
                                    "try again when they are answered")
                return response
            self._requested += 1
            self._refit_waiting.append((self._requested, answer))
        self._wake.set()
        if not await answer:
            response.success, response.message = False, "the learner is shutting down"
            return response
        report = self.last_report
        response.success = report is not None and report.ok
        response.message = "no refit ran" if report is None else (
            f"{report.message}: {report.n_demonstrations} demonstrations, "
            f"{report.seconds:.2f} s")
        return response

    def _on_save(self, request: SaveReward.Request, response: SaveReward.Response) -> Any:
        try:
            files = save_learner(self.core, request.path, root=self.save_root)
        except (ValueError, OSError) as error:
            response.success, response.message = False, str(error)
            return response
        response.success, response.files = True, [str(f) for f in files]
        response.message = f"wrote {len(files)} files to {files[0].parent}"
        return response

    # ---------------------------------------------------------------------- refits
    @property
    def fitting(self) -> bool:
        return self._fitting

    @property
    def reports(self) -> list[RefitReport]:
        """Every refit of the current world, oldest first (the core's history)."""
        return list(self.core.state().history)

    def request_refit(self) -> int:
        """Ask for a refit on everything received so far; returns a ticket for wait_for_refit."""
        with self._done:
            self._requested += 1
            ticket = self._requested
        self._wake.set()
        return ticket

    def wait_for_refit(self, ticket: int, timeout: float | None = None) -> bool:
        """Wait until the refit asked for with `ticket` (or a later one) has finished."""
        with self._done:
            return self._done.wait_for(
                lambda: self._completed >= ticket or self._stop.is_set(), timeout)

    def _work(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(WORKER_POLL)
            self._wake.clear()
            if self._stop.is_set():
                break
            with self._done:
                ticket = self._requested
            # The core's refit policy: a request with anything new, the count rule, the period.
            if self.core.refit_wanted(requested=ticket > self._completed,
                                      idle_seconds=time.monotonic() - self._last_fit_end):
                self._refit_once()
            # Served: a fit covered everything up to the ticket, or there is nothing to fit.
            if ticket > self._completed:
                with self._done:
                    self._completed = max(self._completed, ticket)
                    self._done.notify_all()
                    self._answer_refit_calls(self._completed, True)

    def _answer_refit_calls(self, up_to: float, result: bool) -> None:
        """Complete the waiting ~/refit calls of tickets up to `up_to` (under _done)."""
        waiting = self._refit_waiting
        self._refit_waiting = [(t, answer) for t, answer in waiting if t > up_to]
        for ticket, answer in waiting:
            if ticket <= up_to:
                answer.set_result(result)

    def _refit_once(self) -> None:
        world_id = self.core.state().world_id
        self._fitting = True
        try:
            refit = self.core.refit()
        except Exception as error:  # noqa: BLE001 - a broken option must not kill the worker
            refit = Refit(RefitReport(False, f"fit raised {type(error).__name__}: {error}",
                                      self.core.state().n_demonstrations, 0.0))
        finally:
            self._fitting = False
            self._last_fit_end = time.monotonic()
        if self.core.state().world_id != world_id:
            return  # the world changed meanwhile: nothing here belongs to the new one
        report = self.last_report = refit.report
        if report.ok:
            self.last_good = report
            self.refits += 1
            self._publish_reward(refit)
            if self.settings.active_requests:
                self._publish_request(refit)
        else:
            self.get_logger().warning(
                f"refit failed: {report.message}", throttle_duration_sec=LOG_THROTTLE
            )
        self.publish_status()

    # --------------------------------------------------------------------- outputs
    def _publish_reward(self, refit: Refit) -> None:
        world, reward, variance = refit.world, refit.reward, refit.variance
        if world is None or reward is None or not np.all(np.isfinite(reward)):
            return  # never publish a non-finite reward (the core keeps none, this is a guard)
        if variance is not None and not np.all(np.isfinite(variance)):
            variance = None
        stamp = self.get_clock().now().to_msg()
        frame_id = refit.frame_id or "map"
        grid = convert.reward_to_msg(
            reward,
            world.geometry,
            refit.world_id,
            self.config.algorithm,
            variance,
            refit.report.n_demonstrations,
            stamp,
            frame_id,
        )
        low, high = self.settings.reward_map_range
        # in the input map's geometry: a pooled world's reward on the map's own cells
        on_map = reward_on_map(world, reward, refit.fit,
                               predict=self.config.map.predict_map_cells,
                               feature_names=refit.feature_names,
                               trained_ranges=refit.feature_ranges)
        occupancy = convert.occupancy_grid(on_map.reward, map_cells_of(world).pooling.map,
                                           stamp, frame_id, low=low, high=high,
                                           blocked=on_map.blocked)
        self._publish(self._reward_pub, grid)
        self._publish(self._map_pub, occupancy)
        if world.blocked is not None:  # a map: its cost map, as lirl export writes it
            cost = learned_costmap(reward, world,
                                   on_map.reward if on_map.how == "predicted" else None,
                                   free_reward(refit.fit))
            self._publish(self._costmap_pub,
                          convert.grid_to_msg(cost.values, cost.geometry, stamp, frame_id))

    def _publish_request(self, refit: Refit) -> None:
        """Plan where the next demonstrations should start and publish it (latched)."""
        world, settings = refit.world, self.settings
        if world is None:
            return
        asked = settings.request_proficiency
        began = time.perf_counter()
        if self._planner is None or self._planner.world is not world:
            self._planner = RequestPlanner(world)  # warm request solves within one world
        try:
            plan = self._planner.plan(
                refit.reward, refit.variance, settings.requests_per_refit,
                settings.request_policy, spread=settings.request_spread,
                proficiency=1.0 if math.isnan(asked) else asked,
                horizon=settings.request_horizon, seed=self.config.seed + len(self.requests),
            )
        except (ValueError, np.linalg.LinAlgError, ArithmeticError) as error:
            self.get_logger().warning(f"no demonstration request: {error}",
                                      throttle_duration_sec=LOG_THROTTLE)
            return
        seconds = time.perf_counter() - began
        if plan.note:
            self.get_logger().warning(f"request fell back to random: {plan.note}",
                                      throttle_duration_sec=LOG_THROTTLE)
        request_id = f"{refit.world_id[:48]}#{len(self.requests) + 1}"
        self.requests.append((request_id, plan, seconds))
        msg = convert.request_to_msg(
            plan.cells, plan.scores, world.geometry, refit.world_id, request_id, plan.policy,
            refit.report.n_demonstrations, asked, self.get_clock().now().to_msg(),
            refit.frame_id or "map")
        self._publish(self._request_pub, msg)

    def _publish(self, publisher: Any, msg: Any) -> None:
        """Publish unless the node is being destroyed (the worker may outlive a fit)."""
        with self._publish_lock:
            if self._destroyed:
                return
            try:
                publisher.publish(msg)
            except Exception as error:  # noqa: BLE001 - shutdown races are not errors
                self.get_logger().debug(f"publish failed during shutdown: {error}")

    def status(self) -> LearnerStatus:
        """The current LearnerStatus (also what /lirl/status carries)."""
        state = self.core.state()
        good, last = self.last_good, self.last_report
        if state.world is None:
            message = "waiting for a world"
            if state.n_pending:
                message += f" ({state.n_pending} demonstrations held)"
        elif last is None:
            message = f"waiting for demonstrations ({state.n_demonstrations} so far)"
            if self._fitting:
                message = "fitting"
        else:
            message = last.message
        if state.worlds:  # world_policy all: every kept world, with its demonstrations
            message += f" | {len(state.worlds)} worlds: " + ", ".join(
                f"{world_id[:32]} {n}" for world_id, n in state.worlds.items())
        evd = good.evd if good is not None else math.nan
        has_evd = good is not None and math.isfinite(evd) and state.true_reward_given
        msg = LearnerStatus(
            header=convert.header(self.get_clock().now().to_msg(), state.frame_id or "map"),
            world_id=state.world_id,
            algorithm=self.config.algorithm,
            demonstrations_total=state.n_demonstrations,
            proficiencies=[float(p) for p in state.proficiencies],
            demonstrations_per_proficiency=[int(c) for c in state.counts],
            rejected_total=state.rejected_total,
            last_rejection=state.last_rejection,
            refits=self.refits,
            has_evd=bool(has_evd),
            evd=float(evd) if has_evd else math.nan,
            evd_soft=float(good.evd_soft) if has_evd else math.nan,
            fit_seconds=float(good.seconds) if good is not None else math.nan,
            iterations=int(good.iterations) if good is not None else 0,
            objective=float(good.objective) if good is not None else math.nan,
            converged=bool(good.converged) if good is not None else False,
            refit_start=good.start if good is not None else "",
            held_out_nll=float(good.held_out_nll) if good is not None else math.nan,
            message=message,
        )
        estimates = state.proficiency_estimates()
        msg.demonstrator_ids = [str(name)[:64] for name in estimates]
        msg.given_proficiencies = [_number(e.get("given")) for e in estimates.values()]
        msg.estimated_proficiencies = [_number(e.get("estimated")) for e in estimates.values()]
        msg.proficiency_std = [_number(e.get("std")) for e in estimates.values()]
        return msg

    def publish_status(self) -> None:
        self._publish(self._status_pub, self.status())

    # -------------------------------------------------------------------- shutdown
    def stop_worker(self) -> bool:
        """Stop the refit thread; False if a fit was still running after shutdown_timeout."""
        self._stop.set()
        self._wake.set()
        self.core.cancel()  # a running fit stops at its next backup
        with self._done:
            self._done.notify_all()
            self._answer_refit_calls(math.inf, False)
        if self._worker.is_alive() and self._worker is not threading.current_thread():
            self._worker.join(self.settings.shutdown_timeout)
        return not self._worker.is_alive()

    def _on_context_shutdown(self) -> None:
        if not self.stop_worker():
            self.get_logger().warning("context shut down while a fit was still running")

    def finish_drives(self) -> None:
        """The end of a robot's log (shutdown): the drives under way are learned, as offline
        replay learns them at the end of a bag."""
        before = self.core.state().n_demonstrations
        arrival = self.core.finish_drives()
        if added := self.core.state().n_demonstrations - before:
            self.get_logger().info(f"the drives under way were learned: {added} more "
                                   "demonstrations")
        self._arrived(arrival, "pose", "drive under way")

    def destroy_node(self) -> None:
        """Hand the drives under way over, then stop the worker first, so it never publishes
        through a destroyed publisher."""
        if self.config.is_map and self.settings.pose_topics and not self._destroyed:
            self.finish_drives()
        if not self.stop_worker():
            self.get_logger().warning(
                f"a fit was still running after {self.settings.shutdown_timeout:g} s; leaving it "
                "behind"
            )
        with self._publish_lock:
            already = self._destroyed
            self._destroyed = True
        if not already:
            super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(Learner, args, multithreaded=True)  # ~/refit waits beside the inputs
