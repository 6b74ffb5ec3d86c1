"""Driven paths on a map world as a robot's nav_msgs/Path messages: the map bag tests' drives
(test_map_replay.py, test_joint_replay.py)."""

from __future__ import annotations

import numpy as np

from lirl_ros.core import sample_demonstrations
from lirl_ros.core.worlds.world import start_distribution
from lirl_ros.nodes import convert


def path_drives(world, count: int, proficiency: float, seed: int, t0: int) -> list:
    """`count` sampled demonstrations of `proficiency` as Path messages, a second apart from
    `t0` (ns), their poses 0.1 s apart."""
    rng = np.random.default_rng(seed)
    demos = sample_demonstrations(world.mdp, world.true_reward, count, 30, proficiency, rng,
                                  start=start_distribution(world))
    return [convert.poses_to_path(world.states_to_poses(d.states, rng),
                                  t0 + i * 10**9 + np.arange(len(d.states) * 2) * 10**8)
            for i, d in enumerate(demos)]
