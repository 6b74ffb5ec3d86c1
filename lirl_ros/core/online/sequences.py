"""Which (demonstrator, sequence) pairs were received: the learner's duplicate check.

Demonstrators number their demonstrations 0, 1, 2, ...; a set of every pair grows with the
stream (test/test_nodes_load.py holds the learner's memory flat). Kept as disjoint runs of
sequences per demonstrator instead, memory grows with the gaps, not the count: one run per
demonstrator that sends in order.
"""

from __future__ import annotations

import bisect

__all__ = ["SeenSequences"]


class SeenSequences:
    """A set of (demonstrator, sequence) pairs stored as sorted half-open runs per
    demonstrator."""

    def __init__(self) -> None:
        self._runs: dict[str, tuple[list[int], list[int]]] = {}  # starts, ends (exclusive)

    def __contains__(self, key: tuple[str, int]) -> bool:
        who, sequence = key
        runs = self._runs.get(who)
        if runs is None:
            return False
        starts, ends = runs
        i = bisect.bisect_right(starts, sequence) - 1
        return i >= 0 and sequence < ends[i]

    def add(self, key: tuple[str, int]) -> None:
        who, sequence = key
        starts, ends = self._runs.setdefault(who, ([], []))
        i = bisect.bisect_right(starts, sequence) - 1
        if i >= 0 and sequence < ends[i]:
            return  # already in
        joins_left = i >= 0 and ends[i] == sequence
        joins_right = i + 1 < len(starts) and starts[i + 1] == sequence + 1
        if joins_left and joins_right:  # fills the gap between two runs
            ends[i] = ends[i + 1]
            del starts[i + 1], ends[i + 1]
        elif joins_left:
            ends[i] = sequence + 1
        elif joins_right:
            starts[i + 1] = sequence
        else:
            starts.insert(i + 1, sequence)
            ends.insert(i + 1, sequence + 1)

    def runs(self) -> int:
        """How many runs are stored (what the memory grows with)."""
        return sum(len(starts) for starts, _ in self._runs.values())
