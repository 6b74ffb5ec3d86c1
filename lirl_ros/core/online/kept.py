"""The worlds ``world_policy: all`` learns across (docs/maps.md, "Learning from several maps").

The learner keeps every world it has seen, each with its own demonstrations, held-out drives
and part of the last reward, and fits their union (core.worlds.union.WorldUnion: one MDP whose
transitions never leave a world, features matched by name), as `lirl replay BAG [BAG ...]
--offline` does once for a whole recording. How many worlds, and how many states together, one
union may hold is WorldUnion's rule (MAX_UNION_WORLDS, MAX_UNION_STATES); a world that would pass
it, or that does not go with the first (another action set, discount or a missing feature), is
refused with WorldUnion's reason. Not thread-safe: OnlineLearner calls it under its lock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.online.holdout import Holdout
from lirl_ros.core.worlds.union import WorldUnion
from lirl_ros.core.worlds.world import World

__all__ = ["KeptWorlds", "WorldPart"]


@dataclass
class WorldPart:
    """One kept world: its frame, what was learned in it and its part of the last good fit."""

    world: World
    frame_id: str
    counts: DemonstrationCounts
    holdout: Holdout
    reward: np.ndarray | None = None
    variance: np.ndarray | None = None


class KeptWorlds:
    """The kept worlds in the order they came, and their union."""

    def __init__(self) -> None:
        self.parts: dict[str, WorldPart] = {}
        self.union: WorldUnion | None = None
        #: The union's counts and the worlds' totals they were merged at (demonstrations are
        #: only ever added within a problem, so equal totals are equal counts).
        self._merged: tuple[tuple[int, ...], DemonstrationCounts] | None = None
        self._checked: WorldUnion | None = None  # the union `refusal` built, for `join`

    def refusal(self, world: World) -> str | None:
        """Why `world` cannot join the kept ones (WorldUnion's reason), or None."""
        if world.world_id in self.parts:
            return None
        try:
            self._checked = WorldUnion([*(p.world for p in self.parts.values()), world])
        except ValueError as error:
            return str(error)
        return None

    def join(self, world: World, frame_id: str, holdout: Holdout) -> WorldPart:
        """A world into the union (checked with `refusal` first: its union is taken where the
        kept worlds are still those it was built of), with no demonstrations yet; a kept one
        is returned as it is."""
        if world.world_id not in self.parts:
            mdp = world.mdp
            counts = DemonstrationCounts(mdp.n_states, mdp.n_actions, mdp.discount)
            self.parts[world.world_id] = WorldPart(world, frame_id, counts, holdout)
            worlds = [p.world for p in self.parts.values()]
            checked, self._checked = self._checked, None
            same = checked is not None and len(checked.worlds) == len(worlds) and all(
                a is b for a, b in zip(checked.worlds, worlds))
            self.union = checked if same else WorldUnion(worlds)
        return self.parts[world.world_id]

    def clear(self) -> None:
        """No world kept (a reset: the learner joins its current world again)."""
        self.parts, self.union, self._merged = {}, None, None

    def index(self, world_id: str) -> int:
        """The place of a kept world in the union."""
        return list(self.parts).index(world_id)

    def counts(self) -> DemonstrationCounts:
        """Every kept world's demonstrations lifted into the union's states, merged (merged
        again only once a world took more or joined; shared: read it, never change it)."""
        totals = tuple(self.totals().values())
        if self._merged is None or self._merged[0] != totals:
            self._merged = (totals, self.union.counts([p.counts for p in self.parts.values()]))
        return self._merged[1]

    def levels(self) -> np.ndarray:
        """The proficiency groups of every kept world together (the union's groups)."""
        return self.groups()[0]

    def groups(self) -> tuple[np.ndarray, np.ndarray]:
        """The union's proficiency groups and their demonstrations, in the order its merged
        counts have them (first seen, world by world), without merging any counts: labels
        are on the gate's grid, so equal labels are one group (NaN one too)."""
        parts = [p.counts for p in self.parts.values()]
        if not parts:
            return np.zeros(0), np.zeros(0, np.int64)
        levels = np.concatenate([c.proficiencies for c in parts])
        numbers = np.concatenate([c.n_demonstrations for c in parts])
        unique, first, inverse = np.unique(levels, return_index=True, return_inverse=True)
        order = np.argsort(first)
        sums = np.bincount(inverse, weights=numbers, minlength=len(unique)).astype(np.int64)
        return unique[order], sums[order]

    def totals(self) -> dict[str, int]:
        """Demonstrations per kept world, in the order the worlds came."""
        return {world_id: p.counts.total for world_id, p in self.parts.items()}

    def fitted(self, union: WorldUnion, reward: np.ndarray, variance: np.ndarray | None) -> None:
        """A good fit on `union` (the kept worlds when it started): each world takes its part."""
        variances = union.split(variance) if variance is not None else [None] * len(union.worlds)
        for world, part_reward, part_variance in zip(union.worlds, union.split(reward),
                                                     variances):
            part = self.parts.get(world.world_id)
            if part is not None:
                part.reward, part.variance = part_reward, part_variance
