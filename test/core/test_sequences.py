"""SeenSequences against a plain set: the same membership for any order of insertion."""

from __future__ import annotations

import numpy as np

from lirl_ros.core.online.sequences import SeenSequences


def test_runs_answer_as_a_set_does_in_any_order():
    rng = np.random.default_rng(0)
    seen, plain = SeenSequences(), set()
    for _ in range(3000):
        key = (str(rng.integers(3)), int(rng.integers(200)))
        assert (key in seen) == (key in plain)
        seen.add(key)
        plain.add(key)
    for who in "012":
        for sequence in range(-2, 205):
            assert ((who, sequence) in seen) == ((who, sequence) in plain)
    assert ("9", 0) not in seen


def test_an_ordered_stream_is_one_run_per_demonstrator():
    seen = SeenSequences()
    for sequence in range(10_000):
        seen.add(("alice", sequence))
        seen.add(("bob", 9_999 - sequence))
    assert seen.runs() == 2 and ("alice", 5000) in seen and ("alice", 10_000) not in seen
