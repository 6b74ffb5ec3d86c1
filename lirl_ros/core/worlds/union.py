"""Several worlds learned as one: their disjoint union is one MDP, so every algorithm fits it.

A reward that is a function of features should be learned from every map a robot drove, not
one map at a time. The union of worlds 1..n is the MDP whose states are theirs side by side
(world i's state s is union state offsets[i] + s) and whose transitions never leave a world
(block-diagonal successors), with the worlds' feature rows stacked, their columns matched by
name (core.worlds.features.match_features: every world needs the first world's features) and
each world's demonstrations lifted by its offset. A soft-Bellman solve on the union is each
world's solve side by side, so the union's likelihood is the sum of the worlds' likelihoods
and its gradient theirs side by side (test/core/test_union.py checks both against the engine on
each world): the registry's ``fit`` learns one reward model from all the worlds, unchanged
(LIRL: one GP, one inducing set over the pooled feature rows, one set of hyperparameters), and
``split`` gives each world its part of the learned reward.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np

from lirl_ros.core.engine.demos import END_GOAL, Demonstration, DemonstrationCounts
from lirl_ros.core.engine.mdp import MDP
from lirl_ros.core.engine.split import BlockRunner, LocalBlocks, SplitLikelihood, splitting
from lirl_ros.core.worlds.features import indicator_layer, match_features, matched_columns
from lirl_ros.core.worlds.limits import MAX_UNION_STATES, MAX_UNION_WORLDS
from lirl_ros.core.worlds.world import World

__all__ = ["WorldUnion", "by_world", "union_feature_names"]


def _label(index: int, world: World) -> str:
    return f"world {index + 1} ({world.world_id})"


def _lengths(mdp: MDP) -> np.ndarray:
    """How far each action moves (unit moves where the MDP does not say)."""
    return np.ones(mdp.n_actions) if mdp.step_lengths is None else mdp.step_lengths


def union_feature_names(worlds: Sequence[World]) -> tuple[str, ...]:
    """The union's features: the first world's, then any layer's unknown indicator a later
    world has for a layer the first has (a world without it knows that layer everywhere: 0),
    so no world's unknown cells are dropped."""
    names = list(worlds[0].feature_names)
    for world in worlds[1:]:
        for name in world.feature_names:
            layer = indicator_layer(name)
            if layer and layer in names and name not in names:
                names.append(name)
    return tuple(names)


class WorldUnion:
    """The disjoint union of `worlds` (see the module docstring): ``mdp``, ``feature_matrix``,
    ``feature_names``, ``blocked`` and ``true_reward`` (where every world has one) of the
    union, ``offsets`` (n + 1: world i is union states offsets[i]..offsets[i + 1]).
    ValueError naming the world where they do not go together (actions, discount, a missing
    feature or another unit) or where there are too many worlds or states."""

    def __init__(self, worlds: Sequence[World]) -> None:
        worlds = tuple(worlds)
        if not worlds:
            raise ValueError("a union needs at least one world")
        if len(worlds) > MAX_UNION_WORLDS:
            raise ValueError(f"{len(worlds)} worlds, more than the {MAX_UNION_WORLDS} one "
                             "joint fit takes")
        sizes = np.array([w.n_states for w in worlds], dtype=np.int64)
        if sizes.sum() > MAX_UNION_STATES:
            raise ValueError(f"the worlds have {int(sizes.sum())} states together, more than "
                             f"the {MAX_UNION_STATES} one joint fit takes (coarser learning "
                             "cells, --cell-size, make fewer)")
        first = worlds[0].mdp
        for i, world in enumerate(worlds[1:], start=1):
            if world.mdp.n_actions != first.n_actions:
                raise ValueError(f"{_label(i, world)} has {world.mdp.n_actions} actions, "
                                 f"{_label(0, worlds[0])} {first.n_actions}: one MDP needs one "
                                 "action set")
            if not np.array_equal(_lengths(world.mdp), _lengths(first)):
                raise ValueError(f"{_label(i, world)} moves {_lengths(world.mdp)} cells per "
                                 f"action, {_label(0, worlds[0])} {_lengths(first)}: one MDP "
                                 "needs one action set")
            if world.mdp.discount != first.discount:
                raise ValueError(f"{_label(i, world)} has discount {world.mdp.discount:g}, "
                                 f"{_label(0, worlds[0])} {first.discount:g}: a joint fit "
                                 "needs one")
        self.worlds = worlds
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.feature_names = union_feature_names(worlds)
        self.columns = tuple(self._columns(i, w) for i, w in enumerate(worlds))
        self.feature_matrix = np.concatenate(
            [matched_columns(w.feature_matrix, c) for w, c in zip(worlds, self.columns)])
        self.blocked = np.concatenate(
            [np.zeros(w.n_states, bool) if w.blocked is None else np.asarray(w.blocked, bool)
             for w in worlds])
        truths = [w.true_reward for w in worlds]
        self.true_reward = (None if any(t is None for t in truths)
                            else np.concatenate([np.asarray(t, np.float64) for t in truths]))
        self.mdp = self._mdp()

    def _columns(self, index: int, world: World) -> np.ndarray:
        return match_features(self.feature_names, world.feature_names,
                              model=f"the joint fit (the features of {_label(0, self.worlds[0])})",
                              world=_label(index, world))

    def _mdp(self) -> MDP:
        """Block-diagonal successors: each world's own, moved by its offset, padded with
        zero-probability copies of a successor it has (no new entry in any pattern)."""
        n_actions, n_states = self.worlds[0].mdp.n_actions, int(self.offsets[-1])
        k = max(w.mdp.successors.shape[2] for w in self.worlds)
        successors = np.empty((n_states, n_actions, k), np.int64)
        probabilities = np.zeros((n_states, n_actions, k))
        for world, offset in zip(self.worlds, self.offsets):
            mdp, rows = world.mdp, slice(offset, offset + world.n_states)
            own = mdp.successors.shape[2]
            successors[rows, :, :own] = mdp.successors + offset
            successors[rows, :, own:] = mdp.successors[:, :, :1] + offset
            probabilities[rows, :, :own] = mdp.probabilities
        return MDP(successors, probabilities, self.worlds[0].mdp.discount,
                   self.worlds[0].mdp.step_lengths)

    @property
    def n_states(self) -> int:
        return int(self.offsets[-1])

    def states(self, index: int) -> slice:
        """World `index`'s states in the union."""
        return slice(int(self.offsets[index]), int(self.offsets[index + 1]))

    def split(self, values: np.ndarray) -> list[np.ndarray]:
        """Per-state values of the union (a reward, a variance) as each world's own (copies)."""
        values = np.asarray(values)
        if values.shape[:1] != (self.n_states,):
            raise ValueError(f"{values.shape[0] if values.ndim else 0} values for a union of "
                             f"{self.n_states} states")
        return [values[self.states(i)].copy() for i in range(len(self.worlds))]

    def lift(self, index: int, demonstration: Demonstration) -> Demonstration:
        """A demonstration of world `index` as one of the union (its states and goal moved)."""
        offset, goal = int(self.offsets[index]), demonstration.goal
        lifted = Demonstration(demonstration.states + offset, demonstration.actions, 0.0,
                               demonstration.demonstrator,
                               goal if goal is None or goal == END_GOAL else goal + offset)
        object.__setattr__(lifted, "proficiency", demonstration.proficiency)  # NaN stays NaN
        return lifted

    def counts(self, parts: Sequence[DemonstrationCounts]) -> DemonstrationCounts:
        """Each world's counts (in the worlds' order) lifted and merged into the union's: a
        proficiency label, or a demonstrator, is one group across every world."""
        if len(parts) != len(self.worlds):
            raise ValueError(f"{len(parts)} counts for {len(self.worlds)} worlds")
        mdp = self.mdp
        union = DemonstrationCounts(mdp.n_states, mdp.n_actions, mdp.discount)
        for i, part in enumerate(parts):
            if part.n_states != self.worlds[i].n_states:
                raise ValueError(f"counts of {part.n_states} states for "
                                 f"{_label(i, self.worlds[i])} of {self.worlds[i].n_states}")
            union.merge(part.lifted(int(self.offsets[i]), mdp.n_states))
        return union


@contextmanager
def by_world(union: WorldUnion, runner: BlockRunner | None = None) -> Iterator[SplitLikelihood]:
    """Within the block, fits on union.mdp evaluate their likelihood world by world through
    `runner` (None: LocalBlocks, in this process; runs.cluster's DaskBlocks on a cluster),
    the one way the live learner and offline replay fit several worlds (docs/results/joint:
    3-4x faster than the whole union, equal to rounding); its blocks are released on the way
    out."""
    split = SplitLikelihood(union.mdp, [w.mdp for w in union.worlds], union.offsets,
                            LocalBlocks() if runner is None else runner)
    try:
        with splitting(split):
            yield split
    finally:
        split.close()
