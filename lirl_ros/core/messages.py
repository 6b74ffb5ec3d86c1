"""Messages in, core types out: the one set of converters the learner node and offline replay use.

They read attributes only, so they take rclpy messages (arrays are array.array) and
rosbags-decoded ones (numpy arrays) alike, and nothing here imports ROS. They check the form of
a message (ValueError says what is wrong); whether its content fits the learner's problem
(indices in range, the right world) is OnlineLearner's judgement. Builders of messages live with
the nodes (lirl_ros.nodes.convert).
"""

from __future__ import annotations

import array
from typing import Any, NamedTuple

import numpy as np

from .objectworld import FEATURE_KINDS, NO_SEED, ObjectWorld

__all__ = [
    "ReceivedDemonstration",
    "ReceivedReward",
    "demonstration_from_msg",
    "int_array",
    "reward_from_msg",
    "world_from_msg",
]


class ReceivedDemonstration(NamedTuple):
    """A Demonstration message's content, unvalidated (OnlineLearner.add judges it)."""

    states: np.ndarray
    actions: np.ndarray
    proficiency: float
    world_id: str
    demonstrator_id: str
    sequence: int


class ReceivedReward(NamedTuple):
    """A RewardGrid message's reward (float64, row-major) and the world it belongs to."""

    reward: np.ndarray
    world_id: str
    source: str


def int_array(values: Any) -> np.ndarray:
    """A message's int32[] as a numpy array; array.array (rclpy) without a Python loop."""
    if isinstance(values, array.array):
        return np.frombuffer(values, dtype=np.int32) if len(values) else np.zeros(0, np.int32)
    return np.asarray(values)


def world_from_msg(msg: Any) -> ObjectWorld:
    """The ObjectWorld a lirl_interfaces/ObjectWorld message describes; ValueError if unusable.

    An empty world_id is filled in with the deterministic one (objectworld_id).
    """
    if msg.width != msg.height:
        raise ValueError(f"objectworlds are square, got {msg.width}x{msg.height}")
    if msg.feature_kind not in FEATURE_KINDS:
        raise ValueError(f"feature_kind must be one of {FEATURE_KINDS}, got {msg.feature_kind!r}")
    if not 0.0 <= msg.discount < 1.0:
        raise ValueError(f"discount must lie in [0, 1), got {msg.discount}")
    rows = [(o.x, o.y, o.inner_color, o.outer_color) for o in msg.objects]
    objects = np.array(rows, dtype=np.int64).reshape(len(rows), 4)
    seed = None if msg.seed == NO_SEED else int(msg.seed)
    return ObjectWorld(int(msg.width), int(msg.n_colors), objects, float(msg.determinism),
                       float(msg.discount), seed, str(msg.feature_kind), str(msg.world_id))


def reward_from_msg(msg: Any) -> ReceivedReward:
    """A RewardGrid's reward as float64 (S,); ValueError if the sizes disagree."""
    data = np.array(msg.data, dtype=np.float64)
    if data.shape != (msg.width * msg.height,):
        raise ValueError(f"reward grid has {data.size} values for {msg.width}x{msg.height}")
    return ReceivedReward(data, str(msg.world_id), str(msg.source))


def demonstration_from_msg(msg: Any) -> ReceivedDemonstration:
    """A Demonstration message's fields as arrays and plain values, not yet validated."""
    return ReceivedDemonstration(
        int_array(msg.states), int_array(msg.actions), float(msg.proficiency),
        str(msg.world_id), str(msg.demonstrator_id), int(msg.sequence),
    )
