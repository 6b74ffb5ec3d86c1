"""world_policy all (core.online.kept): the learner keeps every world it saw and refits on
their union, publishing the current world's part; a world past the union's cap is refused and
counted; 'latest' still starts over when the map changes."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from lirl_ros.core import ObjectWorld, sample_demonstrations
from lirl_ros.core.algorithms.registry import fit
from lirl_ros.core.online.config import learner_config
from lirl_ros.core.online.learner import OnlineLearner
from lirl_ros.core.online.storage import load_model, save_learner
from lirl_ros.core.worlds.limits import MAX_UNION_WORLDS
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.union import WorldUnion
from lirl_ros.core.worlds.world import start_distribution


def _path(xy: np.ndarray) -> SimpleNamespace:
    """A nav_msgs/Path as path_from_msg reads it (attributes only), in frame "map"."""
    def pose(x: float, y: float) -> SimpleNamespace:
        return SimpleNamespace(header=SimpleNamespace(frame_id="", stamp=SimpleNamespace(
            sec=0, nanosec=0)), pose=SimpleNamespace(position=SimpleNamespace(x=x, y=y)))

    return SimpleNamespace(header=SimpleNamespace(frame_id="map"),
                           poses=[pose(float(x), float(y)) for x, y in xy])


def _drives(world, count: int, seed: int) -> list[SimpleNamespace]:
    rng = np.random.default_rng(seed)
    demos = sample_demonstrations(world.mdp, world.true_reward, count, 12, 1.0, rng,
                                  start=start_distribution(world))
    return [_path(world.states_to_poses(d.states, rng)[:, :2]) for d in demos]


@pytest.fixture(scope="module")
def maps():
    worlds = [generate_map(12, 10, 1, "terrain"), generate_map(14, 9, 2, "terrain",
                                                                determinism=0.6)]
    return worlds, [_drives(w, 4, k) for k, w in enumerate(worlds)]


def _learn(policy: str, worlds, drives) -> tuple[OnlineLearner, list]:
    """Both maps in turn, each with its drives, then the first again; each map's counts."""
    learner = OnlineLearner(learner_config(algorithm="maxent", world_policy=policy,
                                           refit_every_n=0, cold_refit_growth=0.0))
    counts = []
    for world, paths in zip(worlds, drives):
        assert learner.set_world(world)
        for path in paths:
            assert learner.receive("path", path, proficiency=1.0).rejection is None
        counts.append(learner.demonstrations())
    return learner, counts


def test_world_policy_all_learns_across_the_maps_and_publishes_the_current_part(maps, tmp_path):
    worlds, drives = maps
    learner, (first, second) = _learn("all", worlds, drives)
    state = learner.state()
    assert first.total > 0 and second.total > 0
    assert dict(state.worlds) == {worlds[0].world_id: first.total,
                                  worlds[1].world_id: second.total}
    assert state.world_id == worlds[1].world_id
    assert state.n_demonstrations == first.total + second.total  # the first map's are kept
    refit = learner.refit()
    assert refit.report.ok and refit.report.n_demonstrations == first.total + second.total
    # the model is the union fit's, and the reward published is the current map's part
    union = WorldUnion(worlds)
    config = learner.config
    joint = fit(config.algorithm, union.mdp, union.feature_matrix,
                union.counts([first, second]), seed=config.seed, **dict(config.fit_options))
    parts = union.split(joint.reward)
    assert refit.world is worlds[1] and refit.reward.shape == (worlds[1].n_states,)
    np.testing.assert_allclose(refit.reward, parts[1], rtol=1e-9, atol=1e-12)
    assert refit.feature_names == union.feature_names
    saved = save_learner(learner, tmp_path / "saved")
    assert load_model(tmp_path / "saved" / "model.npz").feature_names == union.feature_names
    assert tmp_path / "saved" / "reward.npy" in saved
    np.testing.assert_array_equal(np.load(tmp_path / "saved" / "reward.npy"), refit.reward)
    # back on the first map: its part of the same fit, its demonstrations still there
    assert learner.set_world(worlds[0])
    back = learner.state()
    np.testing.assert_allclose(back.reward, parts[0], rtol=1e-9, atol=1e-12)
    assert back.n_demonstrations == first.total + second.total
    assert learner.demonstrations().total == first.total
    # a refit of the same worlds continues from the last; one after a world joined is cold
    assert learner.receive("path", drives[0][0], proficiency=1.0).rejection is None
    assert learner.refit().report.start == "warm"
    third = generate_map(10, 10, 3, "terrain")
    assert learner.set_world(third)
    assert learner.receive("path", _drives(third, 1, 7)[0], proficiency=1.0).rejection is None
    joined = learner.refit()
    assert joined.report.ok and joined.report.start == "cold"
    assert len(learner.state().worlds) == 3
    # a reset forgets every world but the current one
    total = learner.state().n_demonstrations
    assert total == first.total + second.total + 2
    assert learner.reset() == total
    assert dict(learner.state().worlds) == {third.world_id: 0}


@pytest.mark.parametrize("policy", ["all", "latest"])
def test_a_map_that_comes_back_during_a_fit_gets_its_part(maps, monkeypatch, policy):
    """With all, a fit started on the second map that ends after the first came back is the
    first map's part; with latest the problem changed and the fit is cancelled."""
    from lirl_ros.core.online import refit as refit_module

    worlds, drives = maps
    learner, (first, second) = _learn(policy, worlds, drives)
    inner = refit_module.fit

    def switching(*args, **kwargs):
        learner.set_world(worlds[0])
        return inner(*args, **kwargs)

    monkeypatch.setattr(refit_module, "fit", switching)
    refit = learner.refit()
    if policy == "latest":
        assert not refit.report.ok and "cancelled" in refit.report.message
        return
    union = WorldUnion(worlds)
    config = learner.config
    joint = fit(config.algorithm, union.mdp, union.feature_matrix,
                union.counts([first, second]), seed=config.seed, **dict(config.fit_options))
    assert refit.report.ok and refit.world is worlds[0] and refit.frame_id == "map"
    np.testing.assert_allclose(refit.reward, union.split(joint.reward)[0], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_array_equal(learner.state().reward, refit.reward)


def test_world_policy_latest_still_starts_over_when_the_map_changes(maps):
    worlds, drives = maps
    learner, (_, second) = _learn("latest", worlds, drives)
    state = learner.state()
    assert state.worlds == {} and state.n_demonstrations == second.total
    refit = learner.refit()
    assert refit.report.n_demonstrations == second.total and refit.feature_names is None


def test_a_world_past_the_union_cap_is_refused_and_counted() -> None:
    worlds = [ObjectWorld.generate(8, 2, seed) for seed in range(MAX_UNION_WORLDS + 1)]
    learner = OnlineLearner(learner_config(algorithm="maxent", world_policy="all"))
    for world in worlds[:-1]:
        assert learner.set_world(world)
        assert learner.add([0, 1], [2, 0], 1.0, world.world_id) is None
    assert not learner.set_world(worlds[-1])
    state = learner.state()
    assert state.rejected == {"unusable world": 1}, dict(state.rejected)
    assert f"more than the {MAX_UNION_WORLDS}" in state.last_rejection
    assert worlds[-1].world_id in state.last_rejection
    assert state.world_id == worlds[-2].world_id and len(state.worlds) == MAX_UNION_WORLDS
    assert state.n_demonstrations == MAX_UNION_WORLDS
    assert learner.set_world(worlds[0])  # a kept world comes back
    # a world that does not go with the first (a feature it lacks) is refused too, named
    other = OnlineLearner(learner_config(algorithm="maxent", world_policy="all"))
    assert other.set_world(ObjectWorld.generate(8, 3, 0))
    assert not other.set_world(worlds[0])
    assert other.state().rejected == {"unusable world": 1}
    assert worlds[0].world_id in other.state().last_rejection


def test_groups_and_duplicates_are_judged_over_every_kept_world() -> None:
    first, second = ObjectWorld.generate(8, 2, 0), ObjectWorld.generate(8, 2, 1)
    for policy, refused in (("all", True), ("latest", False)):
        learner = OnlineLearner(learner_config(algorithm="maxent", world_policy=policy,
                                               max_proficiency_groups=2))
        learner.set_world(first)
        assert learner.add([0, 1], [2, 0], 1.0, first.world_id, key=("d", 0)) is None
        assert learner.add([0, 1], [2, 0], -1.0, first.world_id) is None
        learner.set_world(second)
        group = learner.add([0, 1], [2, 0], 0.5, second.world_id)
        again = learner.add([0, 1], [2, 0], 1.0, second.world_id, key=("d", 0))
        assert (group is not None) == refused and (again is not None) == refused
        if refused:
            assert group.reason.startswith("too many proficiency groups")
            assert again.reason.startswith("duplicate")
            assert learner.state().rejected == {"too many proficiency groups": 1,
                                                "duplicate": 1}


def test_a_joining_world_builds_its_union_once(monkeypatch) -> None:
    """The union `refusal` checked a world with is the one `join` keeps, first world too."""
    from lirl_ros.core.online import kept

    built = []
    inner = kept.WorldUnion

    def counted(worlds):
        built.append(len(worlds))
        return inner(worlds)

    monkeypatch.setattr(kept, "WorldUnion", counted)
    learner = OnlineLearner(learner_config(algorithm="maxent", world_policy="all"))
    worlds = [ObjectWorld.generate(8, 2, seed) for seed in range(3)]
    for world in worlds:
        assert learner.set_world(world)
    assert built == [1, 2, 3]
    assert learner.set_world(worlds[0]) and built == [1, 2, 3]  # a kept world: no new union
    assert learner.reset() == 0 and built == [1, 2, 3, 1]  # only the current world stays


def test_the_state_gives_the_union_groups_of_the_merged_counts_without_merging(
    monkeypatch,
) -> None:
    worlds = [ObjectWorld.generate(8, 2, seed) for seed in range(3)]
    learner = OnlineLearner(learner_config(algorithm="lirl", world_policy="all", options={
        "estimate_proficiency": True, "scheme": "single"}))
    labels = ([0.5, float("nan"), 1.0], [1.0, -1.0, 1.0, 0.5], [float("nan"), -1.0])
    for world, given in zip(worlds, labels):
        assert learner.set_world(world)
        for label in given:
            assert learner.add([0, 1], [2, 0], label, world.world_id) is None
    def never(parts):
        raise AssertionError("state() merged the kept worlds' counts")

    union = learner._kept.union
    monkeypatch.setattr(union, "counts", never)
    state = learner.state()
    monkeypatch.undo()
    merged = union.counts([p.counts for p in learner._kept.parts.values()])
    np.testing.assert_array_equal(state.proficiencies, merged.proficiencies)  # NaN too
    np.testing.assert_array_equal(state.counts, merged.n_demonstrations)
    assert list(state.counts) == [2, 2, 3, 2] and state.n_demonstrations == 9
