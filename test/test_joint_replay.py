"""`lirl replay BAG [BAG ...] --offline`: one fit over several maps (runs.replay_joint). Bags
written by rosbags' own writer, each with one map or several (map, two layers, truth, good and
bad drives as nav_msgs/Path): one model.npz, a cost map per world, the same map in two bags is
one world, and too many worlds or a DDS replay of several bags are one clear line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from map_drives import path_drives

pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402

from lirl_ros.bags import NAV_PATH, OCCUPANCY_GRID, REWARD_GRID  # noqa: E402
from lirl_ros.bags.typestore import definition_and_hash, get_lirl_typestore  # noqa: E402
from lirl_ros.cli import main as lirl  # noqa: E402
from lirl_ros.core.io import files as lio  # noqa: E402
from lirl_ros.core.worlds.limits import MAX_UNION_WORLDS  # noqa: E402
from lirl_ros.core.worlds.mapgen import generate_map  # noqa: E402
from lirl_ros.core.worlds.mapinput import layer_to_grid, quantised  # noqa: E402
from lirl_ros.core.worlds.mapworld import MapWorld  # noqa: E402
from lirl_ros.nodes import convert  # noqa: E402
from lirl_ros.runs.replay_offline import (  # noqa: E402
    OfflineOptions,
    OfflineReplayError,
    offline_config,
    replay_offline,
)

T0 = 1_700_000_000_000_000_000
LAYER_TOPICS = ("/terrain/roughness", "/terrain/lane")
TOPICS = {"/map": OCCUPANCY_GRID, LAYER_TOPICS[0]: OCCUPANCY_GRID,
          LAYER_TOPICS[1]: OCCUPANCY_GRID, "/truth": REWARD_GRID, "/drives/good": NAV_PATH,
          "/drives/bad": NAV_PATH}
REPLAY = ["--offline", "--world", "map", "--feature-topics", *LAYER_TOPICS, "--path-topic",
          "/drives/good=1.0", "--path-topic", "/drives/bad=-1.0", "--option", "scheme=single",
          "--no-plot"]


@pytest.fixture(scope="module")
def worlds():
    return [quantised(generate_map(16, 16, seed=s, kind="terrain", resolution=0.2))
            for s in (11, 12)]


def write_bag(path: Path, maps: list) -> Path:
    """One bag, the maps one after another: each map with its layers and truth, then its
    drives (good and bad interleaved)."""
    store = get_lirl_typestore()
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {}
    for topic, msgtype in TOPICS.items():
        msgdef, digest = definition_and_hash(msgtype, store)
        conns[topic] = writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=digest)
    stamp = T0
    for k, world in enumerate(maps):
        first = [("/map", convert.grid_to_msg(world.occupancy, world.geometry))]
        first += [(t, convert.grid_to_msg(layer_to_grid(world.layers[n]), world.geometry))
                  for t, n in zip(LAYER_TOPICS, ("roughness", "preferred_lane"))]
        first.append(("/truth", convert.reward_to_msg(world.true_reward, world.geometry,
                                                      world.world_id, "true")))
        messages = first + [("/drives/good", m) for m in path_drives(world, 24, 1.0, 2 * k + 1, stamp)]
        messages += [("/drives/bad", m) for m in path_drives(world, 8, -1.0, 2 * k + 2, stamp)]
        for topic, msg in messages:
            writer.write(conns[topic], stamp, serialize_message(msg))
            stamp += 10**6
    writer.close()
    return path


def _learned_world(world) -> MapWorld:
    """The world as the learner names its layers (a topic's last part)."""
    return MapWorld(world.geometry, world.occupancy, {"lane": world.layers["preferred_lane"],
                                                      "roughness": world.layers["roughness"]})


def test_two_bags_give_one_model_and_a_cost_map_each(tmp_path, worlds, capsys):
    bags = [write_bag(tmp_path / f"bag{k}", [w]) for k, w in enumerate(worlds)]
    out = tmp_path / "out"
    code = lirl(["replay", *map(str, bags), *REPLAY, "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "joint fit over 2 worlds" in captured.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] and summary["bags"] == [str(b) for b in bags]
    assert [w["world_id"] for w in summary["worlds"]] == [w.world_id for w in worlds]
    for entry, world, bag in zip(summary["worlds"], worlds, bags):
        assert entry["bags"] == [str(bag)] and entry["demonstrations"] >= 28, entry
        assert entry["evd"] < 0.5 * entry["zero_reward_evd"], entry
        directory = out / entry["directory"]
        reward = np.load(directory / "reward.npy")
        assert reward.shape == (world.n_states,) and np.all(np.isfinite(reward))
        assert (directory / "costmap.yaml").is_file() and (directory / "costmap.pgm").is_file()
        # the one model gives each world its part of the joint reward back (lirl apply)
        lio.save_world(tmp_path / "w.npz", lio.world_arrays(_learned_world(world)))
        applied = tmp_path / f"applied-{entry['directory']}"
        assert lirl(["apply", str(out / "model.npz"), "--world", str(tmp_path / "w.npz"),
                     "--out", str(applied)]) == 0
        np.testing.assert_allclose(np.load(applied / "reward.npy"), reward, rtol=1e-9,
                                   atol=1e-9)
    assert not (out / "world-3").exists()


def test_several_maps_in_one_bag_and_one_map_in_two(tmp_path, worlds, capsys):
    both = write_bag(tmp_path / "both", worlds)
    out = tmp_path / "joint"
    assert lirl(["replay", str(both), *REPLAY, "--joint", "--out", str(out)]) == 0
    joint = json.loads((out / "summary.json").read_text())
    assert [w["world_id"] for w in joint["worlds"]] == [w.world_id for w in worlds]
    single = write_bag(tmp_path / "one", worlds[:1])
    out = tmp_path / "twice"
    assert lirl(["replay", str(single), str(both), *REPLAY, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    first, second = summary["worlds"]
    assert first["bags"] == [str(single), str(both)] and second["bags"] == [str(both)]
    # the first map's drives of both bags together (the same drives twice), the second's once
    assert first["demonstrations"] == 2 * joint["worlds"][0]["demonstrations"], summary
    assert second["demonstrations"] == joint["worlds"][1]["demonstrations"], summary
    capsys.readouterr()


def test_too_many_worlds_and_dds_are_refused(tmp_path, worlds, capsys):
    both = write_bag(tmp_path / "both", worlds)
    with pytest.raises(OfflineReplayError, match="more than 1 worlds for a joint fit"):
        replay_offline(both, OfflineOptions(
            learner=offline_config(world_source="map", feature_topics=list(LAYER_TOPICS),
                                   refit_every_n=0),
            final_refit=False, path_topics={"/drives/good": 1.0}, map_topic="/map",
            keep_worlds=1))
    many = [str(both)] * (MAX_UNION_WORLDS + 1)
    assert lirl(["replay", *many, *REPLAY]) == 2
    assert f"{MAX_UNION_WORLDS + 1} bags, more than the {MAX_UNION_WORLDS}" in (
        capsys.readouterr().err)
    assert lirl(["replay", str(both), str(both)]) == 2
    assert "replay --offline only" in capsys.readouterr().err
    assert lirl(["replay", str(both), *REPLAY, "--joint", "--select", "held_out",
                 "--holdout", "0.2"]) == 2
    assert "a joint fit is one fit" in capsys.readouterr().err


def test_the_same_bag_twice_and_a_symlink_loop_are_one_line(tmp_path, worlds, capsys):
    """The same bag named twice (as itself, its .mcap or a link to it) would count its drives
    twice: refused before any replay, as a path that loops is."""
    bag = write_bag(tmp_path / "bag", worlds[:1])
    (tmp_path / "link").symlink_to(bag)
    mcap = next(bag.glob("*.mcap"))
    for again in (bag, tmp_path / "link", mcap):
        assert lirl(["replay", str(bag), str(again), *REPLAY, "--out",
                     str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err
        assert f"{again}: the same bag as {bag}" in err and err.count("\n") == 1, err
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    assert lirl(["replay", str(bag), str(tmp_path / "loop"), *REPLAY, "--out",
                 str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "loop") in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()


def test_a_joint_cost_map_per_map_cell_holds_features_within_the_trained_range(tmp_path):
    """As a single fit's: each map cell's features are held within what the union's learning
    cells showed (model.npz's feature_ranges), not left to the model beyond them."""
    from lirl_ros.core import DemonstrationCounts, fit, sample_demonstrations
    from lirl_ros.core.algorithms.transfer import feature_ranges, reward_on_map
    from lirl_ros.core.worlds import mapio
    from lirl_ros.core.worlds.mapworld import map_cell_features, pooled_map_world
    from lirl_ros.core.worlds.union import WorldUnion
    from lirl_ros.core.worlds.zones import zoned_map
    from lirl_ros.runs.replay_joint import JointResult, JointWorld, write_joint_outputs

    fine = zoned_map(60, 40, 1, "terrain", resolution=0.05)
    pooled = pooled_map_world(fine.geometry, fine.occupancy, fine.layers, 0.2)
    union = WorldUnion([pooled])
    rng = np.random.default_rng(0)
    walks = sample_demonstrations(union.mdp, rng.normal(size=union.n_states), 12, 10, 1.0, rng)
    counts = DemonstrationCounts.from_demonstrations(walks, union.n_states, 5,
                                                     union.mdp.discount)
    model = fit("maxent", union.mdp, union.feature_matrix, counts, seed=0)
    ranges = feature_ranges(union)
    assert (map_cell_features(pooled).feature_matrix[~fine.blocked] > ranges[:, 1]).any()
    result = JointResult(worlds=[JointWorld(pooled, pooled.world_id, ["bag"], counts.total,
                                            {}, reward=model.reward)], fit=model, union=union)
    write_joint_outputs(result, tmp_path / "out")
    written = mapio.read_map(tmp_path / "out" / "world-1" / "costmap.yaml").occupancy
    held = reward_on_map(pooled, model.reward, model, feature_names=union.feature_names,
                         trained_ranges=ranges)
    assert held.how == "predicted"
    expected = mapio.read_map(mapio.export_costmap(model.reward, pooled, tmp_path, "held",
                                                   held.reward, model.free_reward)).occupancy
    np.testing.assert_array_equal(written, expected)
