"""Strings a sender controls (ids, kinds, frames) are bounded where messages are decoded: a
longer one is refused, and nothing of it is kept or grows the learner's memory."""

from __future__ import annotations

import dataclasses
import tracemalloc
from collections.abc import Iterator
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from lirl_ros.core import ObjectWorld, sample_demonstrations
from lirl_ros.core.io import messages
from lirl_ros.core.io.messages import MAX_ID_LENGTH
from lirl_ros.core.online.config import learner_config
from lirl_ros.core.online.learner import OnlineLearner

MEGABYTE = 1 << 20


def huge(i: int = 0) -> str:
    """A distinct 1 MB string (a fresh allocation each time, as each message's field is)."""
    return "x" * (MEGABYTE - 8) + f"{i:08d}"


def strings(value: Any, seen: set[int] | None = None) -> Iterator[str]:
    """Every str inside a record (dataclasses, mappings, sequences, sets)."""
    seen = set() if seen is None else seen
    if id(value) in seen:
        return
    seen.add(id(value))
    if isinstance(value, str):
        yield value
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for field in dataclasses.fields(value):
            if field.name != "world":
                yield from strings(getattr(value, field.name), seen)
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from strings(key, seen)
            yield from strings(item, seen)
    elif isinstance(value, list | tuple | set | frozenset):
        for item in value:
            yield from strings(item, seen)


def kept_strings(learner: OnlineLearner) -> list[str]:
    """What the learner keeps of its inputs: its state, the gate's records and duplicates."""
    gate = learner._gate
    return [*strings(learner.state()), *strings(gate.records()),
            *strings(dict(gate._seen._runs)), *strings(gate._demonstrators)]


def world_message(world_id: str = "", feature_kind: str = "binary") -> SimpleNamespace:
    return SimpleNamespace(width=8, height=8, n_colors=2, determinism=0.7, discount=0.9, seed=0,
                           feature_kind=feature_kind, world_id=world_id, objects=[],
                           header=SimpleNamespace(frame_id="map"))


def pose(x: float, y: float, frame_id: str = "") -> SimpleNamespace:
    return SimpleNamespace(header=SimpleNamespace(frame_id=frame_id, stamp=SimpleNamespace(
        sec=0, nanosec=0)), pose=SimpleNamespace(position=SimpleNamespace(x=x, y=y)))


def drive(who: str, sequence: int, xy: Any = ()) -> SimpleNamespace:
    path = SimpleNamespace(header=SimpleNamespace(frame_id="map"),
                           poses=[pose(float(x), float(y)) for x, y in xy])
    return SimpleNamespace(path=path, proficiency=1.0, demonstrator_id=who, sequence=sequence)


def grows(send: Any, count: int) -> int:
    """Bytes still allocated after `count` calls of send(i) (each with a fresh 1 MB string)."""
    send(-1)  # first-call caches
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for i in range(count):
            send(i)
        return tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()


def test_decoders_refuse_ids_and_kinds_longer_than_the_limit() -> None:
    long = "a" * (MAX_ID_LENGTH + 1)
    fine = "a" * MAX_ID_LENGTH
    assert messages.world_from_msg(world_message(world_id=fine)).world_id == fine
    cases = [
        ("world_id", lambda: messages.world_from_msg(world_message(world_id=long))),
        ("feature_kind", lambda: messages.world_from_msg(world_message(feature_kind=long))),
        ("demonstrator_id", lambda: messages.demonstration_from_msg(SimpleNamespace(
            states=[0], actions=[0], proficiency=1.0, world_id="w", demonstrator_id=long,
            sequence=0))),
        ("request_id", lambda: messages.demonstration_from_msg(SimpleNamespace(
            states=[0], actions=[0], proficiency=1.0, world_id="w", demonstrator_id="d",
            sequence=0, request_id=long))),
        ("demonstrator_id", lambda: messages.path_demonstration_from_msg(drive(long, 0))),
        ("frame_id", lambda: messages.path_from_msg(SimpleNamespace(
            header=SimpleNamespace(frame_id=long), poses=[]))),
        ("frame_id", lambda: messages.path_from_msg(SimpleNamespace(
            header=SimpleNamespace(frame_id="map"), poses=[pose(0.0, 0.0, long)]))),
        ("request_id", lambda: messages.request_from_msg(SimpleNamespace(
            world_id="w", request_id=long, start_cells=[], scores=[], proficiency=1.0))),
        ("world_id", lambda: messages.reward_from_msg(SimpleNamespace(
            data=[0.0], width=1, height=1, world_id=long, source="s"))),
    ]
    for field, decode in cases:
        with pytest.raises(ValueError, match=f"{field} longer than {MAX_ID_LENGTH} characters"):
            decode()


def test_megabyte_ids_of_drives_are_refused_and_nothing_of_them_is_kept() -> None:
    from lirl_ros.core.worlds.mapgen import generate_map

    world = generate_map(20, 20, seed=4, kind="rooms", resolution=0.5)
    demo = sample_demonstrations(world.mdp, world.true_reward, 1, 12, 1.0, rng=5)[0]
    xy = world.states_to_poses(demo.states, 1)[:, :2]
    learner = OnlineLearner(learner_config(algorithm="maxent"))
    learner.set_world(world)
    reasons: list[str] = []

    def send(i: int) -> None:  # an empty drive and a valid one, both from a 1 MB id
        for sequence, poses in ((2 * i, ()), (2 * i + 1, xy)):
            arrival = learner.receive("path_demonstration", drive(huge(i), sequence, poses))
            assert arrival.rejection is not None
            if len(reasons) < 2:
                reasons.append(arrival.rejection.reason)

    grown = grows(send, 200)
    assert grown < 4 * MEGABYTE, f"{grown / MEGABYTE:.0f} MB kept by 400 refused drives"
    assert all(f"demonstrator_id longer than {MAX_ID_LENGTH} characters" in r for r in reasons)
    assert max(map(len, kept_strings(learner))) <= MAX_ID_LENGTH + 200
    assert learner.state().n_demonstrations == 0


def test_megabyte_ids_and_kinds_of_demonstrations_and_worlds_are_refused_unkept() -> None:
    world = ObjectWorld.generate(8, 2, 1)
    learner = OnlineLearner(learner_config(algorithm="maxent"))
    learner.set_world(world)
    demo = sample_demonstrations(world.mdp, world.true_reward, 1, 8, 1.0, rng=3)[0]

    def send(i: int) -> None:
        msg = SimpleNamespace(states=np.asarray(demo.states, np.int32),
                              actions=np.asarray(demo.actions, np.int32), proficiency=1.0,
                              world_id=world.world_id, demonstrator_id=huge(i), sequence=i)
        assert learner.receive("demonstration", msg).rejection is not None
        assert learner.receive("world", world_message(feature_kind=huge(i))).problem
        assert learner.receive("world", world_message(world_id=huge(i))).problem

    grown = grows(send, 200)
    assert grown < 4 * MEGABYTE, f"{grown / MEGABYTE:.0f} MB kept by 600 refused messages"
    state = learner.state()
    assert state.n_demonstrations == 0 and state.world_id == world.world_id
    assert max(map(len, kept_strings(learner))) <= MAX_ID_LENGTH + 200
    assert f"feature_kind longer than {MAX_ID_LENGTH} characters" in state.unusable_worlds[-2]
