"""Pure numpy/scipy core of lirl_ros: MDP engine, objectworld, demonstrations, EVD, algorithms.

Nothing here imports rclpy; ``from lirl_ros.core import ...`` works in any Python.
"""

from .algorithms import ALGORITHMS, fit, get_algorithm
from .demos import (
    Demonstration,
    DemonstrationCounts,
    pack_demonstrations,
    proficiency_reward_scale,
    sample_demonstrations,
    unpack_demonstrations,
    validate_demonstration,
)
from .evd import EVDReference, EVDResult, evd, expected_value_difference
from .likelihood import soft_log_likelihood
from .mapgen import generate_map
from .mapworld import MapWorld, PathConversion
from .mdp import MDP, HardSolution, SoftSolution
from .objectworld import ObjectWorld
from .results import FitResult, LinearRewardModel
from .world import GridGeometry, GridWorld, World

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
