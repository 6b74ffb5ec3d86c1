"""learner: online reward learning from streamed demonstrations; a thin adapter over OnlineLearner.

Parameters:
  algorithm (string, "lirl"; any name in lirl_ros.core.ALGORITHMS), read-only.
  options (string, ""): algorithm options as KEY=VALUE pairs separated by spaces or commas,
      values parsed as JSON when they parse ("scheme=single restarts=3"), read-only.
  seed (int, 0), warm_start (bool, true): read-only.
  refit_period (double, 2.0 s): refit when this long has passed since the last fit and new
      demonstrations arrived; 0 disables.
  refit_every_n (int, 16): refit as soon as this many new demonstrations arrived; 0 disables.
      With both 0 the learner only counts (ingest tests, benches).
  early_refits (bool, true): also refit when the demonstrations reach 1, 2, 4, ... up to
      refit_every_n, so the first estimates come at once (OnlineLearner.count_due).
  cold_refit_growth (double, 2.0): refit cold (no warm start) whenever the demonstrations
      grew by this factor since the last cold fit, so that an early fit on one or two
      demonstrations never becomes the basin of all later ones; 0 = always warm after the first
      fit (OnlineLearner.cold_refit_growth).
  cold_refits_until (int, 16): no cold refit once this many demonstrations were fitted cold;
      later refits follow one posterior mode instead of jumping between the modes restarts
      find (0 = no limit; OnlineLearner.cold_refits_until, docs/lirl.md "A steadier live
      estimate").
  min_demonstrations (int, 1): no fit before this many accepted demonstrations.
  status_period (double, 1.0 s): how often lirl/status is published besides after each fit.
  shutdown_timeout (double, 10.0 s): how long destroy_node waits for a running fit.
  reward_map_range (double[2], [-10, 5]): the reward mapped to 0 and 99 in lirl/reward_map
      (clipped), fixed so that colours compare across refits.
  max_world_size (128), max_map_cells (250,000), max_demonstration_length (10,000 steps),
      proficiency_resolution (0.01: labels are rounded to it), max_proficiency_groups (16),
      world_policy ("latest" | "first" | a world id): input limits, read-only
      (docs/architecture.md, "Input limits").
  world_source ("objectworld" | "map"), read-only. For "map": map_topic ("map",
      nav_msgs/OccupancyGrid), feature_topics (string[]: OccupancyGrid layers of the map's
      geometry, value / 100), path_topics (string[], nav_msgs/Path) with path_proficiencies
      (double[], one per path topic), true_reward_topic ("map_sim/true_reward", for EVD;
      "" = none), occupied_threshold (65), unknown_is_free (false),
      determinism (0.7), discount (0.9), min_path_steps (2); PathDemonstration messages on
      path_demonstrations carry their own proficiency.
  active_requests (bool, false): after each refit, publish a DemonstrationRequest on
      demonstration_requests (latched): where the next demonstrations should start
      (lirl_ros.core.online.requests); requests_per_refit (int, 4) cells each, request_policy
      ("visit" | "start" | "random"), request_spread (int, 3: least Chebyshev distance
      between two requested cells), request_horizon (int, 0: discounted to infinity),
      request_proficiency (double, NaN = any; the policy scores with the expert's when NaN).
Every topic name is relative, so ``--ros-args -r __ns:=/robot1`` moves the learner with its
pipeline. Subscribes objectworld/world and objectworld/true_reward (latched) and
demonstrations (RELIABLE, KEEP_ALL), or the map inputs above. Publishes lirl/reward
(RewardGrid with the grid's geometry) and lirl/reward_map (nav_msgs/OccupancyGrid in the world's
frame and geometry, blocked cells -1), both latched, and lirl/status (LearnerStatus).
Services: ~/reset (std_srvs/Trigger: forget the demonstrations), ~/refit (std_srvs/Trigger:
refit now, answered when done), ~/save (lirl_interfaces/SaveReward: write reward, variance,
world and model into a new directory; `lirl fit --init DIR` continues from the model).

Validation, aggregation, warm starts and the keep-the-last-good-reward rule live in the core;
this node adds a worker thread so that fits never run in a callback (callbacks only fold a
demonstration into counts, O(length)), and so that demonstrations keep being counted while a
fit runs.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
from lirl_interfaces.msg import Demonstration as DemonstrationMsg
from lirl_interfaces.msg import DemonstrationRequest as DemonstrationRequestMsg
from lirl_interfaces.msg import LearnerStatus, PathDemonstration, RewardGrid
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
from lirl_interfaces.srv import SaveReward
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from lirl_ros.core.algorithms.registry import parse_options
from lirl_ros.core.online.learner import MapSpec, OnlineLearner, RefitReport
from lirl_ros.core.online.requests import POLICIES, RequestPlan, RequestPlanner
from lirl_ros.core.online.storage import save_learner
from lirl_ros.nodes import convert, qos
from lirl_ros.nodes.params import INT32_MAX, declare, value
from lirl_ros.nodes.runner import run_node
from lirl_ros.nodes.topics import (
    DEMONSTRATIONS_TOPIC,
    MAP_TOPIC,
    MAP_TRUE_REWARD_TOPIC,
    PATH_DEMONSTRATIONS_TOPIC,
    REQUESTS_TOPIC,
    REWARD_MAP_TOPIC,
    REWARD_TOPIC,
    STATUS_TOPIC,
    TRUE_REWARD_TOPIC,
    WORLD_TOPIC,
)

__all__ = ["Learner", "main"]

#: How often the worker looks at the clock when nothing wakes it.
WORKER_POLL = 0.1
#: Minimum seconds between two log lines about rejected input.
LOG_THROTTLE = 5.0
WORLD_SOURCES = ("objectworld", "map")


def _number(value: Any) -> float:
    """A float for a message field; NaN for none."""
    return math.nan if value is None else float(value)


def _reward_map_range(values: Any) -> tuple[float, float]:
    """(low, high) of reward_map's scale; ValueError unless two finite numbers, low < high."""
    span = [float(v) for v in values]
    if len(span) != 2 or not all(math.isfinite(v) for v in span) or not span[0] < span[1]:
        raise ValueError(f"reward_map_range must be [low, high] with low < high, got {span}")
    return span[0], span[1]


class Learner(Node):
    """Feeds an OnlineLearner from topics and publishes what its refits learn."""

    def __init__(self, node_name: str = "learner", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        algorithm = declare(self, "algorithm", "lirl", "IRL algorithm (registry name)",
                            read_only=True)
        options = declare(self, "options", "", "algorithm options, KEY=VALUE pairs, e.g. "
                          "'scheme=single max_inducing=256'", read_only=True)
        seed = declare(self, "seed", 0, "random seed of the fits", read_only=True)
        warm_start = declare(self, "warm_start", True, "start each refit from the last",
                             read_only=True)
        declare(self, "refit_period", 2.0, "seconds between refits while new demonstrations "
                "arrive (0 = off)", low=0.0, high=1e6)
        declare(self, "refit_every_n", 16, "refit after this many new demonstrations (0 = off)",
                low=0, high=INT32_MAX)
        declare(self, "cold_refit_growth", 2.0, "refit cold (the first fit's restarts, no warm "
                "start) whenever the demonstrations grew by this factor since the last cold fit "
                "(0 = never)", low=0.0, high=1e6)
        declare(self, "cold_refits_until", 16, "no cold refit once this many demonstrations "
                "were fitted cold (0 = no limit)", low=0, high=INT32_MAX)
        declare(self, "early_refits", True, "also refit at 1, 2, 4, ... demonstrations up to "
                "refit_every_n")
        declare(self, "min_demonstrations", 1, "no fit before this many accepted demonstrations",
                low=1, high=INT32_MAX)
        declare(self, "status_period", 1.0, "seconds between periodic lirl/status messages",
                low=0.01, high=3600.0)
        declare(self, "shutdown_timeout", 10.0, "seconds destroy_node waits for a running fit "
                "to finish", low=0.0, high=3600.0)
        declare(self, "reward_map_range", [-10.0, 5.0], "rewards drawn as 0 and 99 in "
                "reward_map (clipped)")
        declare(self, "active_requests", False, "after each refit, publish where the next "
                "demonstrations should start (demonstration_requests)")
        declare(self, "requests_per_refit", 4, "start cells per request", low=1, high=10_000)
        policy = declare(self, "request_policy", "visit", f"how starts are scored: one of "
                         f"{list(POLICIES)}", read_only=True)
        if policy not in POLICIES:
            raise ValueError(f"request_policy must be one of {POLICIES}, got {policy!r}")
        declare(self, "request_spread", 3, "least Chebyshev distance (cells) between two "
                "requested starts", low=1, high=INT32_MAX)
        declare(self, "request_horizon", 0, "steps the visit score looks ahead (0 = "
                "discounted to infinity)", low=0, high=100_000)
        declare(self, "request_proficiency", math.nan, "the proficiency requested (NaN = any)")
        source = declare(self, "world_source", "objectworld", "where the world comes from: "
                         "'objectworld' (ObjectWorld messages) or 'map' (OccupancyGrid map, "
                         "layers and Path drives)", read_only=True)
        if source not in WORLD_SOURCES:
            raise ValueError(f"world_source must be one of {WORLD_SOURCES}, got {source!r}")
        map_spec = self._declare_map_inputs() if source == "map" else None
        defaults = OnlineLearner
        limits = {
            "max_world_size": declare(self, "max_world_size", defaults.max_world_size,
                                      "largest objectworld side built", low=2,
                                      high=INT32_MAX, read_only=True),
            "max_map_cells": declare(self, "max_map_cells", defaults.max_map_cells,
                                     "largest map (cells) built", low=1, high=INT32_MAX,
                                     read_only=True),
            "max_demonstration_length": declare(
                self, "max_demonstration_length", defaults.max_demonstration_length,
                "longer demonstrations are rejected (steps)", low=1, high=INT32_MAX,
                read_only=True),
            "proficiency_resolution": declare(
                self, "proficiency_resolution", defaults.proficiency_resolution,
                "proficiency labels are rounded to this grid", low=1e-6, high=1.0,
                read_only=True),
            "max_proficiency_groups": declare(
                self, "max_proficiency_groups", defaults.max_proficiency_groups,
                "most proficiency groups per world (one solve each per evaluation)", low=1,
                high=201, read_only=True),
            "world_policy": declare(self, "world_policy", defaults.world_policy,
                                    "'latest' (a new world id is a new problem), 'first' "
                                    "(keep the first world) or a world id", read_only=True),
        }

        # ValueError for an unknown algorithm or option: run_node reports it, exit status 2.
        self.core = OnlineLearner(
            algorithm=str(algorithm), seed=int(seed), options=parse_options(str(options)),
            warm_start=bool(warm_start), map_spec=map_spec, **limits,
        )
        self._read_parameters()

        self.last_report: RefitReport | None = None
        self.last_good: RefitReport | None = None
        self.refits = 0  # successful refits published (consistent with last_good in status)

        # Worker state. _requested/_completed number explicit refit requests (request_refit).
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._done = threading.Condition()
        self._requested = 0
        self._completed = 0
        self._fitting = False
        self._last_fit_end = time.monotonic()
        self._publish_lock = threading.Lock()
        self._destroyed = False

        self._reward_pub = self.create_publisher(RewardGrid, REWARD_TOPIC, qos.LATCHED)
        self._map_pub = self.create_publisher(OccupancyGrid, REWARD_MAP_TOPIC, qos.LATCHED)
        self._status_pub = self.create_publisher(LearnerStatus, STATUS_TOPIC, qos.STATUS)
        self._request_pub = self.create_publisher(DemonstrationRequestMsg, REQUESTS_TOPIC,
                                                  qos.LATCHED)
        self.requests: list[tuple[str, RequestPlan, float]] = []  # (id, plan, seconds), world
        self._planner: RequestPlanner | None = None  # the worker's, for the current world
        if map_spec is None:
            self.create_subscription(ObjectWorldMsg, WORLD_TOPIC, self._on_world,
                                     qos.LATCHED)
            self.create_subscription(RewardGrid, TRUE_REWARD_TOPIC, self._on_truth,
                                     qos.LATCHED)
            self.create_subscription(DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                                     self._on_demonstration, qos.DEMONSTRATIONS_SUBSCRIBER)
        else:
            self._subscribe_map_inputs(map_spec)
        self.create_service(Trigger, "~/reset", self._on_reset)
        # Its own group: waiting for the fit must not hold up the inputs (multithreaded spin).
        self.create_service(Trigger, "~/refit", self._on_refit,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(SaveReward, "~/save", self._on_save)
        self._status_timer = self.create_timer(self._status_period, self.publish_status)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._on_parameters)

        self._worker = threading.Thread(target=self._work, name=f"{node_name}-refit", daemon=True)
        self._worker.start()
        # rclpy 9's Context shutdown destroys only every other node it tracks (it untracks
        # while iterating), so destroy_node alone cannot be relied on to stop the worker.
        self.context.on_shutdown(self._on_context_shutdown)
        self.get_logger().info(
            f"learner ready: {algorithm}, options {self.core.options or '{}'}, refit every "
            f"{self._refit_every_n or '-'} demos / {self._refit_period or '-'} s"
        )

    # ------------------------------------------------------------------ parameters
    def _declare_map_inputs(self) -> MapSpec:
        """The map world's parameters (read-only: they define the problem)."""
        declare(self, "map_topic", MAP_TOPIC, "nav_msgs/OccupancyGrid map (latched)",
                read_only=True)
        declare(self, "true_reward_topic", MAP_TRUE_REWARD_TOPIC, "RewardGrid of a known "
                "true reward, for EVD only ('' = none)", read_only=True)
        layers = declare(self, "feature_topics", [""], "nav_msgs/OccupancyGrid feature layers "
                         "of the map's geometry", read_only=True)
        paths = declare(self, "path_topics", [""], "nav_msgs/Path drive topics",
                        read_only=True)
        proficiencies = declare(self, "path_proficiencies", [1.0], "proficiency of each path "
                                "topic, in [-1, 1]", read_only=True)
        threshold = declare(self, "occupied_threshold", 65, "occupancy from which a cell is "
                            "blocked", low=0, high=101, read_only=True)
        unknown_free = declare(self, "unknown_is_free", False, "unknown (-1) cells are free",
                               read_only=True)
        determinism = declare(self, "determinism", 0.7, "probability of the intended move",
                              low=0.0, high=1.0, read_only=True)
        discount = declare(self, "discount", 0.9, "discount factor, below 1", low=0.0,
                           high=0.999999, read_only=True)
        min_steps = declare(self, "min_path_steps", 2, "shorter pieces of a cut path are "
                            "dropped", low=1, high=INT32_MAX, read_only=True)
        layers = [str(t) for t in layers if str(t)]
        paths = [str(t) for t in paths if str(t)]
        proficiencies = [float(p) for p in proficiencies][: len(paths)] if paths else []
        if len(proficiencies) != len(paths):
            raise ValueError(f"path_proficiencies needs one value per path topic "
                             f"({len(paths)}), got {len(proficiencies)}")
        if any(not -1.0 <= p <= 1.0 for p in proficiencies):
            raise ValueError(f"path_proficiencies must lie in [-1, 1], got {proficiencies}")
        if len(set(layers)) != len(layers):
            raise ValueError(f"feature_topics has a topic twice: {layers}")
        self._path_topics = dict(zip(paths, proficiencies))
        return MapSpec(tuple(layers), float(determinism), float(discount), int(threshold),
                       bool(unknown_free), int(min_steps))

    def _subscribe_map_inputs(self, spec: MapSpec) -> None:
        self.create_subscription(OccupancyGrid, str(value(self, "map_topic")),
                                 lambda msg: self._on_grid(None, msg), qos.LATCHED)
        if truth := str(value(self, "true_reward_topic")):
            self.create_subscription(RewardGrid, truth, self._on_truth, qos.LATCHED)
        for layer in spec.layers:
            self.create_subscription(OccupancyGrid, layer,
                                     lambda msg, name=layer: self._on_grid(name, msg),
                                     qos.LATCHED)
        for topic, proficiency in self._path_topics.items():
            self.create_subscription(
                Path, topic,
                lambda msg, t=topic, p=proficiency: self._on_input(
                    self.core.receive_path(msg, p, t), f"path on {t}"),
                qos.DEMONSTRATIONS_SUBSCRIBER)
        self.create_subscription(
            PathDemonstration, PATH_DEMONSTRATIONS_TOPIC,
            lambda msg: self._on_input(self.core.receive_path_demonstration(msg),
                                       f"drive {str(msg.demonstrator_id)[:64]}#{msg.sequence}"),
            qos.DEMONSTRATIONS_SUBSCRIBER)

    def _read_parameters(self) -> None:
        """Cache tunables in plain attributes: the worker thread reads them without rclpy."""
        self._refit_period = float(value(self, "refit_period"))
        self._refit_every_n = int(value(self, "refit_every_n"))
        self._min_demonstrations = int(value(self, "min_demonstrations"))
        self.core.cold_refit_growth = float(value(self, "cold_refit_growth"))
        self.core.cold_refits_until = int(value(self, "cold_refits_until"))
        self._early_refits = bool(value(self, "early_refits"))
        self._status_period = float(value(self, "status_period"))
        self._shutdown_timeout = float(value(self, "shutdown_timeout"))
        self._refit_timeout = 600.0  # how long ~/refit waits for its fit before answering
        low, high = _reward_map_range(value(self, "reward_map_range"))
        self._reward_map_range = (low, high)
        self._active = bool(value(self, "active_requests"))
        self._requests_per_refit = int(value(self, "requests_per_refit"))
        self._request_spread = int(value(self, "request_spread"))
        self._request_policy = str(value(self, "request_policy"))  # read-only: the worker's copy
        self._request_horizon = int(value(self, "request_horizon"))
        self._request_proficiency = float(value(self, "request_proficiency"))

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a runtime value the descriptors cannot express (a [low, high] pair)."""
        for parameter in parameters:
            if parameter.name == "reward_map_range":
                try:
                    _reward_map_range(parameter.value)
                except (ValueError, TypeError) as error:
                    return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _on_parameters(self, parameters: list[Parameter]) -> None:
        self._read_parameters()
        if any(p.name == "status_period" for p in parameters):
            self.destroy_timer(self._status_timer)
            self._status_timer = self.create_timer(self._status_period, self.publish_status)
        self._wake.set()

    # ---------------------------------------------------------------------- inputs
    def _on_world(self, msg: ObjectWorldMsg) -> None:
        self._world_update(self.core.receive_world(msg))

    def _on_grid(self, layer: str | None, msg: OccupancyGrid) -> None:
        if layer is None:
            self._world_update(self.core.receive_map(msg))
        else:
            self._world_update(self.core.receive_layer(layer, msg))

    def _world_update(self, update: Any) -> None:
        if update.problem:
            self.get_logger().error(f"ignoring unusable world input: {update.problem}")
            return
        if not update.new:
            return
        world = update.world
        self.last_report = self.last_good = None
        self.requests = []
        geometry = world.geometry
        self.get_logger().info(
            f"world {world.world_id}: {geometry.width}x{geometry.height}, learning with "
            f"{self.core.algorithm}"
        )
        self.publish_status()

    def _on_truth(self, msg: RewardGrid) -> None:
        problem = self.core.receive_true_reward(msg)
        if problem is not None:
            self.get_logger().warning(f"ignoring true reward: {problem}")

    def _on_demonstration(self, msg: DemonstrationMsg) -> None:
        self._on_input(self.core.receive_demonstration(msg),
                       f"demonstration {str(msg.demonstrator_id)[:64]}#{msg.sequence}")

    def _on_input(self, rejection: Any, what: str) -> None:
        """Log a refused input (throttled); wake the worker when enough new ones came."""
        if rejection is not None:
            self.get_logger().warning(
                f"rejected {what}: {rejection.reason[:300]} "
                f"({self.core.rejected_total} rejected so far)",
                throttle_duration_sec=LOG_THROTTLE,
            )
        elif self.core.count_due(self._refit_every_n, self._early_refits):
            self._wake.set()

    # -------------------------------------------------------------------- services
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        forgotten = self.core.reset()
        self.last_report = self.last_good = None
        response.success = self.core.world is not None
        response.message = (f"forgot {forgotten} demonstrations" if response.success
                            else "no world yet: nothing to forget")
        self.publish_status()
        return response

    def _on_refit(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Refit on everything received; answered when the fit is done (or refused)."""
        if self.core.world is None:
            response.success, response.message = False, "no world yet"
            return response
        if self.core.n_demonstrations < self._min_demonstrations:
            response.success = False
            response.message = (f"{self.core.n_demonstrations} demonstrations, fewer than "
                                f"min_demonstrations ({self._min_demonstrations})")
            return response
        ticket = self.request_refit()
        if not self.wait_for_refit(ticket, self._refit_timeout):
            response.success, response.message = False, "the refit is still running"
            return response
        report = self.last_report
        response.success = report is not None and report.ok
        response.message = "no refit ran" if report is None else (
            f"{report.message}: {report.n_demonstrations} demonstrations, "
            f"{report.seconds:.2f} s")
        return response

    def _on_save(self, request: SaveReward.Request, response: SaveReward.Response) -> Any:
        try:
            files = save_learner(self.core, request.path)
        except (ValueError, OSError) as error:
            response.success, response.message = False, str(error)
            return response
        response.success, response.files = True, [str(f) for f in files]
        response.message = f"wrote {len(files)} files to {request.path}"
        return response

    # ---------------------------------------------------------------------- refits
    @property
    def fitting(self) -> bool:
        return self._fitting

    @property
    def reports(self) -> list[RefitReport]:
        """Every refit of the current world, oldest first (the core's history)."""
        return list(self.core.history)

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

    def _can_fit(self) -> bool:
        return self.core.world is not None and (
            self.core.n_demonstrations >= self._min_demonstrations
        )

    def _due(self, requested: bool) -> bool:
        """Whether to refit now: a request with anything new, or a count or period trigger."""
        if not self._can_fit():
            return False
        new = self.core.accepted_since_fit
        if requested:
            return new > 0 or self.last_report is None
        if new == 0:
            return False
        if self.core.count_due(self._refit_every_n, self._early_refits):
            return True
        return (
            self._refit_period > 0 and time.monotonic() - self._last_fit_end >= self._refit_period
        )

    def _work(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(WORKER_POLL)
            self._wake.clear()
            if self._stop.is_set():
                break
            with self._done:
                ticket = self._requested
            if self._due(requested=ticket > self._completed):
                self._refit_once()
            # Served: a fit covered everything up to the ticket, or there is nothing to fit.
            if ticket > self._completed:
                with self._done:
                    self._completed = max(self._completed, ticket)
                    self._done.notify_all()

    def _refit_once(self) -> None:
        world_id = self.core.world_id
        self._fitting = True
        try:
            report = self.core.refit()
        except Exception as error:  # noqa: BLE001 - a broken option must not kill the worker
            report = RefitReport(
                False,
                f"fit raised {type(error).__name__}: {error}",
                self.core.n_demonstrations,
                0.0,
            )
        finally:
            self._fitting = False
            self._last_fit_end = time.monotonic()
        if self.core.world_id != world_id:
            return  # the world changed meanwhile: nothing here belongs to the new one
        self.last_report = report
        if report.ok:
            self.last_good = report
            self.refits += 1
            self._publish_reward(report)
            if self._active:
                self._publish_request(report)
        else:
            self.get_logger().warning(
                f"refit failed: {report.message}", throttle_duration_sec=LOG_THROTTLE
            )
        self.publish_status()

    # --------------------------------------------------------------------- outputs
    def _publish_reward(self, report: RefitReport) -> None:
        world, world_id, reward = self.core.world, self.core.world_id, self.core.reward
        if world is None or reward is None or not np.all(np.isfinite(reward)):
            return  # never publish a non-finite reward (the core keeps none, this is a guard)
        variance = self.core.variance
        if variance is not None and not np.all(np.isfinite(variance)):
            variance = None
        stamp = self.get_clock().now().to_msg()
        frame_id = self.core.frame_id or "map"
        grid = convert.reward_to_msg(
            reward,
            world.geometry,
            world_id,
            self.core.algorithm,
            variance,
            report.n_demonstrations,
            stamp,
            frame_id,
        )
        low, high = self._reward_map_range
        occupancy = convert.occupancy_grid(reward, world.geometry, stamp, frame_id,
                                           low=low, high=high, blocked=world.blocked)
        self._publish(self._reward_pub, grid)
        self._publish(self._map_pub, occupancy)

    def _publish_request(self, report: RefitReport) -> None:
        """Plan where the next demonstrations should start and publish it (latched)."""
        core = self.core
        world, world_id = core.world, core.world_id
        if world is None:
            return
        asked = self._request_proficiency
        began = time.perf_counter()
        if self._planner is None or self._planner.world is not world:
            self._planner = RequestPlanner(world)  # warm request solves within one world
        try:
            plan = self._planner.plan(
                core.reward, core.variance, self._requests_per_refit,
                self._request_policy, spread=self._request_spread,
                proficiency=1.0 if math.isnan(asked) else asked,
                horizon=self._request_horizon, seed=core.seed + len(self.requests),
            )
        except (ValueError, np.linalg.LinAlgError, ArithmeticError) as error:
            self.get_logger().warning(f"no demonstration request: {error}",
                                      throttle_duration_sec=LOG_THROTTLE)
            return
        seconds = time.perf_counter() - began
        if plan.note:
            self.get_logger().warning(f"request fell back to random: {plan.note}",
                                      throttle_duration_sec=LOG_THROTTLE)
        request_id = f"{world_id[:48]}#{len(self.requests) + 1}"
        self.requests.append((request_id, plan, seconds))
        msg = convert.request_to_msg(
            plan.cells, plan.scores, world.geometry, world_id, request_id, plan.policy,
            report.n_demonstrations, asked, self.get_clock().now().to_msg(),
            core.frame_id or "map")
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
        core = self.core
        proficiencies, counts = core.demonstrations_by_proficiency()
        n = min(len(proficiencies), len(counts))  # read without the core's lock: be defensive
        good, last = self.last_good, self.last_report
        if core.world is None:
            message = "waiting for a world"
            if core.n_pending:
                message += f" ({core.n_pending} demonstrations held)"
        elif last is None:
            message = f"waiting for demonstrations ({core.n_demonstrations} so far)"
            if self._fitting:
                message = "fitting"
        else:
            message = last.message
        evd = good.evd if good is not None else math.nan
        has_evd = good is not None and math.isfinite(evd) and core.true_reward_given
        msg = LearnerStatus(
            header=convert.header(self.get_clock().now().to_msg(), core.frame_id or "map"),
            world_id=core.world_id,
            algorithm=core.algorithm,
            demonstrations_total=core.n_demonstrations,
            proficiencies=[float(p) for p in proficiencies[:n]],
            demonstrations_per_proficiency=[int(c) for c in counts[:n]],
            rejected_total=core.rejected_total,
            last_rejection=core.last_rejection,
            refits=self.refits,
            has_evd=bool(has_evd),
            evd=float(evd) if has_evd else math.nan,
            evd_soft=float(good.evd_soft) if has_evd else math.nan,
            fit_seconds=float(good.seconds) if good is not None else math.nan,
            iterations=int(good.iterations) if good is not None else 0,
            objective=float(good.objective) if good is not None else math.nan,
            converged=bool(good.converged) if good is not None else False,
            message=message,
        )
        estimates = core.proficiency_estimates()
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
        if self._worker.is_alive() and self._worker is not threading.current_thread():
            self._worker.join(self._shutdown_timeout)
        return not self._worker.is_alive()

    def _on_context_shutdown(self) -> None:
        if not self.stop_worker():
            self.get_logger().warning("context shut down while a fit was still running")

    def destroy_node(self) -> None:
        """Stop the worker first, so it never publishes through a destroyed publisher."""
        if not self.stop_worker():
            self.get_logger().warning(
                f"a fit was still running after {self._shutdown_timeout:g} s; leaving it behind"
            )
        with self._publish_lock:
            already = self._destroyed
            self._destroyed = True
        if not already:
            super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(Learner, args, multithreaded=True)  # ~/refit waits beside the inputs
