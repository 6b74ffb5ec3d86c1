"""A corridor GridWorld and its demonstrations as messages: a world that is not an objectworld,
for the tests of the world seam (test/core/test_world_protocol.py, test/test_world.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from lirl_ros.core import MDP, GridGeometry, GridWorld, sample_demonstrations


def corridor(length: int = 12, goal: int = 9) -> GridWorld:
    """A 1 x length corridor: actions stay, right, left (walls keep you in place), a goal cell.

    Features: one-hot cell and distance to the goal, so the reward is learnable from them.
    """
    cells = np.arange(length)
    outcome = np.column_stack([cells, np.minimum(cells + 1, length - 1),
                               np.maximum(cells - 1, 0)])
    successors = np.broadcast_to(outcome[:, None, :], (length, 3, 3)).copy()
    probabilities = np.full((length, 3, 3), 0.05)
    probabilities[:, np.arange(3), np.arange(3)] = 0.9
    mdp = MDP(successors, probabilities, 0.9)
    distance = np.abs(cells - goal).astype(np.float64)
    features = np.column_stack([np.eye(length), distance / length])
    names = tuple(f"at {i}" for i in range(length)) + ("distance to goal",)
    truth = np.where(cells == goal, 5.0, -0.2 * distance)
    return GridWorld("corridor-12", GridGeometry(length, 1, 0.25, (1.0, 2.0, 0.0)), mdp,
                     features, names, truth)


def demonstration_messages(world: GridWorld, count: int, proficiency: float, seed: int) -> list:
    """Demonstration messages as any reader decodes them (attributes only)."""
    demos = sample_demonstrations(world.mdp, world.true_reward, count, 8, proficiency, seed)
    return [
        SimpleNamespace(states=d.states.astype(np.int32), actions=d.actions.astype(np.int32),
                        proficiency=proficiency, world_id=world.world_id,
                        demonstrator_id=f"corridor-driver-{seed}", sequence=i)
        for i, d in enumerate(demos)
    ]
