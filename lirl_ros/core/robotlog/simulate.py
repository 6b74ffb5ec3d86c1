"""A simulated robot that drives goal to goal and logs what a real one logs.

For benches, tests and the driver's robot-log mode: the robot plans each drive on a hidden cost
(core.engine.routes; a proficiency-l driver routes on sin(pi l / 2) times the hidden reward, so
a bad driver heads for what a good one avoids), drives it at a steady speed, waits at its goal,
and logs like a robot under Nav2: odometry in ``odom`` at ``odom_rate`` with the ``odom ->
base_footprint`` transform, the localiser's drifting ``map -> odom`` at ``tf_rate``, an
amcl-like pose with covariance in ``map`` at ``amcl_rate``, and the goal of each drive. Time is
log time in seconds from ``start``; every draw comes from the generator given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lirl_ros.core.engine.demos import Demonstration, proficiency_reward_scale
from lirl_ros.core.worlds.mapworld import MapWorld
from lirl_ros.core.worlds.validation import routes_on

__all__ = ["LoggedPose", "LoggedTransform", "RobotLog", "RobotLogger", "drive_routes",
           "driven_demonstrations", "route_demonstrations"]


@dataclass(frozen=True)
class LoggedPose:
    """A pose as a message carries it: stamp, frame, x, y, yaw, position variance (m^2)."""

    stamp: float
    frame_id: str
    x: float
    y: float
    yaw: float
    variance: float = 0.0


@dataclass(frozen=True)
class LoggedTransform:
    stamp: float
    parent: str
    child: str
    x: float
    y: float
    yaw: float
    static: bool = False


@dataclass
class RobotLog:
    """What one robot logged, each list in stamp order."""

    odometry: list[LoggedPose] = field(default_factory=list)
    localiser: list[LoggedPose] = field(default_factory=list)
    goals: list[LoggedPose] = field(default_factory=list)
    transforms: list[LoggedTransform] = field(default_factory=list)
    routes: list[np.ndarray] = field(default_factory=list)  # the cells each drive planned


def drive_routes(world: MapWorld, proficiency: float, count: int, rng: np.random.Generator,
                 min_distance: float = 1.0, *, reward: np.ndarray | None = None,
                 start: int | None = None) -> list[np.ndarray]:
    """`count` routes goal to goal (each starting where the last ended) under the hidden reward
    (`reward`, else the world's own) scaled for `proficiency`, as cells of the world, from
    `start` (a free cell; None: one drawn); goals are at least `min_distance` metres away (a
    robot is sent somewhere), unreachable ones are drawn again. A driver that received its
    map and truth as messages passes the truth; a robot that drives on passes where it is."""
    hidden = world.true_reward if reward is None else np.asarray(reward, dtype=np.float64)
    if hidden is None:
        raise ValueError("the world has no hidden reward to drive on")
    if hidden.shape != (world.n_states,):
        raise ValueError(f"the hidden reward has {hidden.size} values for {world.n_states} cells")
    graph = routes_on(world, proficiency_reward_scale(proficiency) * hidden)
    free = np.flatnonzero(~world.blocked)
    if start is not None and not (0 <= start < world.n_states and not world.blocked[start]):
        raise ValueError(f"start cell {start} is not a free cell of the world")
    here = int(rng.choice(free)) if start is None else int(start)
    routes: list[np.ndarray] = []
    for _ in range(20 * count):
        if len(routes) == count:
            break
        goal = int(rng.choice(free))
        ends = world.geometry.cell_centres([here, goal])
        if np.linalg.norm(ends[1] - ends[0]) < min_distance:
            continue
        (route,) = graph.routes([(here, goal)])
        if route is None:
            continue
        routes.append(route)
        here = goal
    return routes


def route_demonstrations(world: MapWorld, routes: list[np.ndarray],
                         proficiency: float) -> list[Demonstration]:
    """Routes of cells as demonstrations the way a driven Path becomes them (their cell
    centres through the path conversion, each piece heading for where it ends)."""
    demos: list[Demonstration] = []
    for cells in routes:
        conversion = world.path_to_demonstrations(world.geometry.cell_centres(cells))
        demos += conversion.with_proficiency(proficiency)
    return demos


def driven_demonstrations(world: MapWorld, good: int, rng: np.random.Generator
                          ) -> list[Demonstration]:
    """`good` expert drives goal to goal on the hidden reward and a third as many (at least
    one) on its inverse, as driven paths: the benches' and tests' two drivers."""
    return [demo for proficiency, count in ((1.0, good), (-1.0, max(1, good // 3)))
            for demo in route_demonstrations(world, drive_routes(world, proficiency, count, rng),
                                             proficiency)]


@dataclass(frozen=True)
class RobotLogger:
    """How the robot drives and logs (speeds m/s, rates Hz, noise m and rad, times s)."""

    speed: float = 0.5
    wait: float = 3.0
    odom_rate: float = 20.0
    tf_rate: float = 10.0
    amcl_rate: float = 2.0
    amcl_std: float = 0.03
    drift_per_second: float = 0.01
    yaw_drift_per_second: float = 0.002
    start: float = 1_000.0
    prefix: str = ""  # a namespace's frame prefix ("robot1/"), as multi-robot setups name them

    def log(self, world: MapWorld, routes: list[np.ndarray], rng: np.random.Generator) -> RobotLog:
        """The log of driving `routes` one after another, waiting `wait` s at each goal."""
        track_t, track_xy, departures = self._track(world, routes)
        log = RobotLog(routes=list(routes))
        drift = self._drift(track_t, rng)
        odom, base = f"{self.prefix}odom", f"{self.prefix}base_footprint"
        log.transforms.append(LoggedTransform(self.start, base, f"{self.prefix}base_link",
                                              0.0, 0.0, 0.0, static=True))
        yaw = _headings(track_xy)
        for t, (x, y), heading, (dx, dy, dyaw) in zip(track_t, track_xy, yaw, drift):
            # odom pose = inverse(map -> odom) applied to the map pose
            c, s = math.cos(-dyaw), math.sin(-dyaw)
            ox, oy = c * (x - dx) - s * (y - dy), s * (x - dx) + c * (y - dy)
            pose = (float(t), float(ox), float(oy), float(heading - dyaw))
            log.odometry.append(LoggedPose(pose[0], odom, *pose[1:]))
            log.transforms.append(LoggedTransform(pose[0], odom, base, *pose[1:]))
        step_tf = max(1, round(self.odom_rate / self.tf_rate))
        for i in range(0, len(track_t), step_tf):
            dx, dy, dyaw = drift[i]
            log.transforms.append(LoggedTransform(float(track_t[i]), "map", odom, float(dx),
                                                  float(dy), float(dyaw)))
        step_amcl = max(1, round(self.odom_rate / self.amcl_rate))
        for i in range(0, len(track_t), step_amcl):
            noise = rng.normal(0.0, self.amcl_std, 2)
            log.localiser.append(LoggedPose(float(track_t[i]), "map",
                                            float(track_xy[i, 0] + noise[0]),
                                            float(track_xy[i, 1] + noise[1]), float(yaw[i]),
                                            self.amcl_std**2))
        log.transforms.sort(key=lambda item: (item.stamp, item.parent != "map"))
        # each drive's goal, sent just before the robot sets off
        log.goals = [LoggedPose(t - 0.5 / self.odom_rate, "map",
                                *map(float, world.geometry.cell_centres(route[-1:])[0]), 0.0)
                     for t, route in zip(departures, routes)]
        return log

    def _track(self, world: MapWorld, routes: list[np.ndarray]
               ) -> tuple[np.ndarray, np.ndarray, list[float]]:
        """Stamps and map positions at odom_rate along the routes, waiting at every goal, and
        when each drive set off."""
        dt, times, points, departures = 1.0 / self.odom_rate, [], [], []
        t = self.start
        for route in routes:
            centres = world.geometry.cell_centres(route)
            seg = np.linalg.norm(np.diff(centres, axis=0), axis=1)
            along = np.concatenate([[0.0], np.cumsum(seg)])
            n = max(2, int(along[-1] / self.speed / dt))
            s = np.linspace(0.0, along[-1], n)
            xy = np.column_stack([np.interp(s, along, centres[:, 0]),
                                  np.interp(s, along, centres[:, 1])])
            stay = np.repeat(xy[-1:], int(self.wait / dt), axis=0)
            departures.append(t)
            for block in (xy, stay):
                times.append(t + dt * np.arange(len(block)))  # noqa: B023 - t is read at once
                points.append(block)
                t += dt * len(block)
        return np.concatenate(times), np.concatenate(points), departures

    def _drift(self, stamps: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """map -> odom (x, y, yaw) as a random walk: odometry's slow drift the localiser fixes."""
        dt = np.diff(stamps, prepend=stamps[0])[:, None]
        scale = np.array([self.drift_per_second, self.drift_per_second, self.yaw_drift_per_second])
        steps = rng.normal(0.0, 1.0, (len(stamps), 3)) * scale * np.sqrt(np.maximum(dt, 0.0))
        return np.cumsum(steps, axis=0)


def _headings(xy: np.ndarray) -> np.ndarray:
    """The direction of travel at each point (the last one kept while standing)."""
    step = np.diff(xy, axis=0, append=xy[-1:])
    heading = np.arctan2(step[:, 1], step[:, 0])
    moving = np.hypot(step[:, 0], step[:, 1]) > 1e-12
    index = np.where(moving, np.arange(len(xy)), 0)
    np.maximum.accumulate(index, out=index)
    return heading[index]
