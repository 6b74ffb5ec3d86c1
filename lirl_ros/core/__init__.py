"""Pure numpy/scipy core of lirl_ros: MDP engine, objectworld, demonstrations, EVD, algorithms.

Nothing here imports rclpy; ``from lirl_ros.core import ...`` works in any Python.
"""

from lirl_ros.core.algorithms.registry import ALGORITHMS, fit, get_algorithm
from lirl_ros.core.algorithms.results import FitResult, LinearRewardModel
from lirl_ros.core.engine.demos import (
    Demonstration,
    DemonstrationCounts,
    pack_demonstrations,
    proficiency_reward_scale,
    sample_demonstrations,
    unpack_demonstrations,
    validate_demonstration,
)
from lirl_ros.core.engine.evd import EVDReference, EVDResult, evd, expected_value_difference
from lirl_ros.core.engine.likelihood import soft_log_likelihood
from lirl_ros.core.engine.mdp import MDP, HardSolution, SoftSolution
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.mapworld import MapWorld, PathConversion
from lirl_ros.core.worlds.objectworld import ObjectWorld
from lirl_ros.core.worlds.world import GridGeometry, GridWorld, World

__all__ = [
    "ALGORITHMS",
    "MDP",
    "Demonstration",
    "DemonstrationCounts",
    "EVDReference",
    "EVDResult",
    "FitResult",
    "GridGeometry",
    "GridWorld",
    "HardSolution",
    "LinearRewardModel",
    "MapWorld",
    "ObjectWorld",
    "PathConversion",
    "SoftSolution",
    "World",
    "evd",
    "expected_value_difference",
    "fit",
    "generate_map",
    "get_algorithm",
    "pack_demonstrations",
    "proficiency_reward_scale",
    "sample_demonstrations",
    "soft_log_likelihood",
    "unpack_demonstrations",
    "validate_demonstration",
]
