"""Small terrain maps of other sizes and motion noise with goal-directed drives, and their
union: the joint-fit tests' shared problem (test_split, test_joint_cluster)."""

from __future__ import annotations

import numpy as np

from lirl_ros.core import DemonstrationCounts
from lirl_ros.core.robotlog.simulate import driven_demonstrations
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.union import WorldUnion

#: (width, height, seed, determinism) of each map.
MAPS = ((12, 10, 1, 0.9), (14, 9, 2, 0.6), (10, 10, 3, 0.8), (11, 12, 4, 0.7))


def joint_problem(n_worlds: int, drives: int) -> tuple[WorldUnion, DemonstrationCounts]:
    """The first n_worlds of MAPS, `drives` good drives each (and a third as many bad), as a
    union and its counts."""
    worlds = [generate_map(w, h, seed, "terrain", determinism=d)
              for w, h, seed, d in MAPS[:n_worlds]]
    parts = []
    for k, world in enumerate(worlds):
        demos = driven_demonstrations(world, drives, np.random.default_rng([k, 3]))
        mdp = world.mdp
        parts.append(DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions,
                                                             mdp.discount))
    union = WorldUnion(worlds)
    return union, union.counts(parts)
