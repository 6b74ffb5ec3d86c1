"""Several bags (or several maps in one bag) learned as one: `lirl replay BAG [BAG ...] --offline`.

Each bag is replayed as offline replay replays it (runs.replay_offline: every input rule of the
learner), but without fits: it only collects each world and the demonstrations accepted in it.
A world is a map (its world id; the same map in two bags is one world, its demonstrations
together). Then one fit on the union of the worlds (core.worlds.union: one MDP whose
transitions never leave a world, so the likelihood sums over worlds, and one reward model of
the features: LIRL's one GP over the pooled feature rows), and each world gets its part of the
reward, its cost map in its own map's geometry and, where it has one, its EVD under its truth.
The fit's likelihood goes world by world (core.engine.split: each world's solves on its own
MDP, summed), in this process or, with `cluster` (a Dask scheduler's address), on that
cluster's workers while the reward model stays here (runs.cluster): the same fit either way.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lirl_ros.bags import BagError
from lirl_ros.bags.layout import resolve_bag_dir
from lirl_ros.core.algorithms.registry import fit
from lirl_ros.core.algorithms.results import FitResult, free_reward
from lirl_ros.core.algorithms.transfer import feature_ranges, reward_on_map
from lirl_ros.core.engine.evd import evd
from lirl_ros.core.engine.goals import demonstrator_options
from lirl_ros.core.online.storage import save_fit
from lirl_ros.core.worlds.limits import MAX_UNION_WORLDS
from lirl_ros.core.worlds.mapio import export_costmap
from lirl_ros.core.worlds.union import WorldUnion, by_world
from lirl_ros.core.worlds.validation import judge_held_out
from lirl_ros.core.worlds.world import start_distribution
from lirl_ros.runs.cluster import on_cluster
from lirl_ros.runs.outputs import format_number, write_json
from lirl_ros.runs.replay_offline import (
    KeptWorld,
    OfflineOptions,
    OfflineReplayError,
    OfflineResult,
    replay_offline,
)

__all__ = ["JointResult", "JointWorld", "replay_joint", "write_joint_outputs"]


@dataclass
class JointWorld:
    """One world of a joint fit: where it came from, what it taught and what it got back."""

    world: Any  # a World
    world_id: str
    bags: list[str]
    demonstrations: int
    by_proficiency: dict[float, int]
    reward: np.ndarray | None = None
    variance: np.ndarray | None = None
    evd: float = float("nan")
    zero_reward_evd: float = float("nan")
    holdout: Any = None  # HoldoutReport of its held-out drives, where it has some


@dataclass
class JointResult:
    """Every bag's replay (its refusals and counters), the worlds and the one fit on them."""

    replays: list[OfflineResult] = field(default_factory=list)
    worlds: list[JointWorld] = field(default_factory=list)
    fit: FitResult | None = None
    union: WorldUnion | None = None
    seconds: float = 0.0
    message: str = "ok"  # why the fit failed, where it did
    predict_map_cells: bool = True
    cluster: str | None = None  # the Dask scheduler the worlds' terms ran on, if any
    note: str = ""  # said beside the summary (a --cluster the algorithm could not use)

    @property
    def ok(self) -> bool:
        return self.fit is not None

    def summary(self) -> str:
        lines = [r.summary().splitlines()[0] for r in self.replays]
        states = sum(w.world.n_states for w in self.worlds)
        if not self.ok:
            lines.append(f"  joint fit over {len(self.worlds)} worlds failed: {self.message}")
            return "\n".join(lines)
        where = "" if self.cluster is None else f" on the Dask cluster at {self.cluster}"
        lines.append(f"  joint fit over {len(self.worlds)} worlds ({states} states, "
                     f"{sum(w.demonstrations for w in self.worlds)} demonstrations) in "
                     f"{self.seconds:.2f} s{where}")
        if self.note:
            lines.append(f"  {self.note}")
        for i, w in enumerate(self.worlds):
            evd_text = (f", EVD {format_number(w.evd)} (zero reward "
                        f"{format_number(w.zero_reward_evd)})" if np.isfinite(w.evd) else "")
            lines.append(f"  world {i + 1} {w.world_id} ({', '.join(w.bags)}): "
                         f"{w.demonstrations} demonstrations{evd_text}")
            if w.holdout is not None:
                lines.append(f"    {w.holdout.summary()}")
        return "\n".join(lines)


def replay_joint(bags: Sequence[Path | str], options: OfflineOptions | None = None, *,
                 progress: bool = False, cluster: str | None = None) -> JointResult:
    """Replay every bag, then one fit over all their worlds (see the module docstring).
    Raises BagError for a bag that cannot be read, OfflineReplayError when a bag has nothing
    to learn from, there are more than MAX_UNION_WORLDS worlds, or they do not go together
    (another action set or discount, a feature of the first world missing in another), and
    runs.cluster.ClusterError (before any bag is read) when `cluster` cannot be reached."""
    options = options or OfflineOptions()
    if len(bags) > MAX_UNION_WORLDS:
        raise OfflineReplayError(f"{len(bags)} bags, more than the {MAX_UNION_WORLDS} worlds "
                                 "one joint fit takes")
    _distinct(bags)
    client = None
    if cluster is not None:
        from lirl_ros.runs.cluster import connect

        client = connect(cluster)  # before the bags: an address that fails, fails at once
    try:
        return _replay_joint(bags, options, progress, client, cluster)
    finally:
        if client is not None:
            client.close()


def _replay_joint(bags: Sequence[Path | str], options: OfflineOptions, progress: bool,
                  client: Any, cluster: str | None) -> JointResult:
    collect = dataclasses.replace(
        options, final_refit=False, keep_worlds=MAX_UNION_WORLDS,
        learner=options.learner.replace(refit_every_n=0, refit_period=0.0))
    result = JointResult(predict_map_cells=options.learner.map.predict_map_cells,
                         cluster=cluster)
    kept: dict[str, tuple[KeptWorld, list[str]]] = {}
    for bag in bags:
        replay = replay_offline(bag, collect, progress=progress)
        result.replays.append(replay)
        if not replay.kept:
            raise OfflineReplayError(f"{replay.bag}: no demonstration was accepted in any world "
                                     f"({replay.rejected_total} rejected)")
        for world in replay.kept:
            _keep(kept, world, str(replay.bag))
        if len(kept) > MAX_UNION_WORLDS:
            raise OfflineReplayError(f"more than the {MAX_UNION_WORLDS} worlds one joint fit "
                                     f"takes (after {replay.bag})")
    try:
        result.union = WorldUnion([k.world for k, _ in kept.values()])
    except ValueError as error:
        raise OfflineReplayError(f"the worlds cannot be learned together: {error}") from error
    for k, names in kept.values():
        result.worlds.append(JointWorld(
            k.world, k.world.world_id, names, k.counts.total,
            {float(p): int(n) for p, n in zip(k.counts.proficiencies,
                                              k.counts.n_demonstrations)}))
    counts = result.union.counts([k.counts for k, _ in kept.values()])
    most = options.learner.limits.max_proficiency_groups
    if len(counts.proficiencies) > most:
        raise OfflineReplayError(f"the worlds have {len(counts.proficiencies)} proficiency "
                                 f"groups together, more than max_proficiency_groups ({most})")
    _fit(result, options, counts, client)
    if result.ok:
        _judge(result, [k for k, _ in kept.values()], options)
    return result


def _distinct(bags: Sequence[Path | str]) -> None:
    """Each bag once: the same bag twice (by another path, its .mcap, a link) would count its
    drives twice. BagError for a path that does not resolve (missing, a symlink loop)."""
    seen: dict[Path, Path | str] = {}
    for bag in bags:
        try:
            where = resolve_bag_dir(bag).resolve(strict=True)
        except (OSError, RuntimeError) as error:
            raise BagError(bag, f"cannot resolve ({error})") from error
        if where in seen:
            raise OfflineReplayError(f"{bag}: the same bag as {seen[where]}; each bag once "
                                     "(its drives would count twice)")
        seen[where] = bag


def _keep(kept: dict[str, tuple[KeptWorld, list[str]]], world: KeptWorld, bag: str) -> None:
    """A bag's world into the joint problem: the same map seen before takes its
    demonstrations (and held-out drives) together with the earlier ones."""
    key = world.world.world_id
    if key not in kept:
        kept[key] = (dataclasses.replace(world, counts=world.counts.copy()), [bag])
        return
    earlier, names = kept[key]
    earlier.counts.merge(world.counts)
    kept[key] = (dataclasses.replace(earlier, held_out=earlier.held_out + world.held_out,
                                     true_reward=(earlier.true_reward if earlier.true_reward
                                                  is not None else world.true_reward)),
                 names + ([bag] if bag not in names else []))


def _fit(result: JointResult, options: OfflineOptions, counts: Any, client: Any = None) -> None:
    """The one fit on the union, its likelihood world by world (core.worlds.union.by_world: here,
    or on the cluster of `client`, a distributed.Client, where given; the same arithmetic, so
    the same fit to rounding, and faster than solving the whole union: docs/results/joint); a
    fit that fails says why (as a failed refit does)."""
    config, union = options.learner, result.union
    started = time.perf_counter()
    try:
        with by_world(union) if client is None else on_cluster(union, client) as split:
            fitted = fit(config.algorithm, union.mdp, union.feature_matrix, counts,
                         seed=config.seed, **dict(config.fit_options))
        if client is not None and not split.built:  # the algorithm never asked for the worlds
            result.cluster = None
            result.note = (f"{config.algorithm} solves the whole union: only lirl, gpirl and "
                           "maxent go world by world, so the fit ran here, not on the cluster")
    except Exception as error:  # noqa: BLE001 - reported as a failed refit is, not a crash
        result.message = f"fit raised {type(error).__name__}: {error}"
        return
    finally:
        result.seconds = time.perf_counter() - started
    if not np.all(np.isfinite(fitted.reward)):
        result.message = "fit gave a non-finite reward"
        return
    result.fit = fitted
    variances = (union.split(fitted.variance) if fitted.variance is not None
                 else [None] * len(result.worlds))
    for world, reward, variance in zip(result.worlds, union.split(fitted.reward), variances):
        world.reward, world.variance = reward, variance


def _judge(result: JointResult, kept: list[KeptWorld], options: OfflineOptions) -> None:
    """Each world's EVD under its truth and its held-out drives' report, where it has them."""
    demonstrator = demonstrator_options(options.learner.fit_options)
    for world, k in zip(result.worlds, kept):
        if k.true_reward is not None:
            start = start_distribution(world.world)
            world.evd = float(evd(world.world.mdp, k.true_reward, world.reward, start=start))
            world.zero_reward_evd = float(evd(world.world.mdp, k.true_reward,
                                              np.zeros(world.world.n_states), start=start))
        if k.held_out:
            world.holdout = judge_held_out(world.world, world.reward, list(k.held_out),
                                           truth=k.true_reward, demonstrator=demonstrator,
                                           free_reward=free_reward(result.fit))


def write_joint_outputs(result: JointResult, out: Path) -> list[Path]:
    """DIR/model.npz (the one model, with the union's feature names and ranges: lirl apply),
    DIR/summary.json (the worlds, the fit) and per world DIR/world-<i>/ with reward.npy,
    variance.npy and, on a map, costmap.yaml + costmap.pgm in the map's own geometry. World
    directories are numbered in the order the worlds came: a world id is a sender's string."""
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if result.fit is not None and save_fit(result.fit, out / "model.npz", result.union):
        written.append(out / "model.npz")
    worlds = []
    # what the one model was trained on (model.npz's): each map cell is held within it
    trained = None if result.union is None else feature_ranges(result.union)
    for i, world in enumerate(result.worlds):
        directory = out / f"world-{i + 1}"
        entry: dict[str, Any] = {
            "directory": directory.name, "world_id": world.world_id, "bags": world.bags,
            "states": world.world.n_states, "demonstrations": world.demonstrations,
            "by_proficiency": {f"{p:g}": n for p, n in world.by_proficiency.items()},
            "evd": world.evd, "zero_reward_evd": world.zero_reward_evd}
        if world.reward is not None:
            written += _write_world(result, world, directory, entry, trained)
        if world.holdout is not None:
            entry["holdout"] = world.holdout.as_dict()
        worlds.append(entry)
    fitted = result.fit
    written.append(write_json({
        "bags": [str(r.bag) for r in result.replays], "ok": result.ok,
        "message": result.message, "algorithm": None if fitted is None else fitted.algorithm,
        "seconds": result.seconds, "cluster": result.cluster, "note": result.note,
        "iterations": None if fitted is None else fitted.iterations,
        "objective": None if fitted is None else fitted.objective,
        "converged": None if fitted is None else fitted.converged,
        "feature_names": [] if result.union is None else list(result.union.feature_names),
        "rejected": {str(r.bag): dict(r.rejected) for r in result.replays},
        "worlds": worlds,
    }, out / "summary.json"))
    return written


def _write_world(result: JointResult, world: JointWorld, directory: Path,
                 entry: dict[str, Any], trained: np.ndarray | None) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = [directory / "reward.npy"]
    np.save(written[-1], world.reward)
    if world.variance is not None:
        written.append(directory / "variance.npy")
        np.save(written[-1], world.variance)
    if getattr(world.world, "blocked", None) is not None:
        on_map = reward_on_map(world.world, world.reward, result.fit,
                               predict=result.predict_map_cells,
                               feature_names=result.union.feature_names,
                               trained_ranges=trained)
        entry["cost_map_cells"] = on_map.how
        written.append(export_costmap(world.reward, world.world, directory, "costmap",
                                      on_map.reward if on_map.how == "predicted" else None,
                                      free_reward(result.fit)))
        written.append(written[-1].with_suffix(".pgm"))
    return written
