"""A map session in a bag written by rosbags' own writer (a foreign bag: other topic names, no
QoS metadata): /map, two layers, good and bad drives as nav_msgs/Path, a truth. Replayed
offline (`lirl replay --offline --world map`) and over DDS into a map learner node."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from map_drives import path_drives

pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

import rclpy  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402

from lirl_ros.bags import NAV_PATH, OCCUPANCY_GRID, REWARD_GRID  # noqa: E402
from lirl_ros.bags.typestore import definition_and_hash, get_lirl_typestore  # noqa: E402
from lirl_ros.cli import main as lirl  # noqa: E402
from lirl_ros.core import evd  # noqa: E402
from lirl_ros.core.io import files as lio  # noqa: E402
from lirl_ros.core.worlds.mapgen import generate_map  # noqa: E402
from lirl_ros.core.worlds.mapinput import layer_to_grid, quantised  # noqa: E402
from lirl_ros.core.worlds.mapworld import MapWorld  # noqa: E402
from lirl_ros.core.worlds.world import start_distribution  # noqa: E402
from lirl_ros.nodes import convert  # noqa: E402
from lirl_ros.nodes.learner import Learner  # noqa: E402
from lirl_ros.nodes.replay import BagPlayer  # noqa: E402

T0 = 1_700_000_000_000_000_000
LAYER_TOPICS = ("/terrain/roughness", "/terrain/lane")


@pytest.fixture(scope="module")
def world():
    return quantised(generate_map(18, 18, seed=11, kind="terrain", resolution=0.2))


def drives(world, count: int, proficiency: float, seed: int) -> list:
    return path_drives(world, count, proficiency, seed, T0)


def write_foreign_bag(path: Path, world) -> Path:
    """rosbags' Writer, no QoS metadata: map, layers, truth, then interleaved drives."""
    store = get_lirl_typestore()
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {}
    topics = {"/map": OCCUPANCY_GRID, LAYER_TOPICS[0]: OCCUPANCY_GRID,
              LAYER_TOPICS[1]: OCCUPANCY_GRID, "/truth": REWARD_GRID,
              "/drives/good": NAV_PATH, "/drives/bad": NAV_PATH}
    for topic, msgtype in topics.items():
        msgdef, digest = definition_and_hash(msgtype, store)
        conns[topic] = writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=digest)
    layers = [world.layers["roughness"], world.layers["preferred_lane"]]
    first = [("/map", convert.grid_to_msg(world.occupancy, world.geometry))]
    first += [(t, convert.grid_to_msg(layer_to_grid(v), world.geometry))
              for t, v in zip(LAYER_TOPICS, layers)]
    first.append(("/truth", convert.reward_to_msg(world.true_reward, world.geometry,
                                                  world.world_id, "true")))
    stamp = T0
    for topic, msg in first:
        writer.write(conns[topic], stamp, serialize_message(msg))
        stamp += 1000
    good, bad = drives(world, 36, 1.0, seed=1), drives(world, 12, -1.0, seed=2)
    for i, msg in enumerate(good):
        writer.write(conns["/drives/good"], stamp, serialize_message(msg))
        stamp += 10**6
        if i % 3 == 0 and i // 3 < len(bad):
            writer.write(conns["/drives/bad"], stamp, serialize_message(bad[i // 3]))
            stamp += 10**6
    writer.close()
    return path


def test_foreign_map_bag_replays_offline_and_learns(tmp_path, world, capsys):
    bag = write_foreign_bag(tmp_path / "drives", world)
    out = tmp_path / "out"
    code = lirl(["replay", str(bag), "--offline", "--world", "map", "--map-topic", "/map",
                 "--feature-topics", *LAYER_TOPICS, "--path-topic", "/drives/good=1.0",
                 "--path-topic", "/drives/bad=-1.0", "--option", "scheme=single",
                 "--refit-every", "24", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["world_id"] == world.world_id
    assert summary["demonstrations_seen"] == 48 and summary["accepted"] >= 40
    assert summary["final_evd"] < 0.3 * summary["zero_reward_evd"], summary
    reward = np.load(out / "reward.npy")
    assert reward.shape == (world.n_states,) and np.all(np.isfinite(reward))
    assert np.load(out / "variance.npy").shape == (world.n_states,)
    for name in ("evd.png", "reward.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    # model.npz, with the features the learner named from the bag's layer topics ("lane"):
    # lirl apply gives the world the replay's reward back, its layers matched by name.
    learned = MapWorld(world.geometry, world.occupancy,
                       {"lane": world.layers["preferred_lane"],
                        "roughness": world.layers["roughness"]})
    lio.save_world(tmp_path / "learned.npz", lio.world_arrays(learned))
    assert lirl(["apply", str(out / "model.npz"), "--world", str(tmp_path / "learned.npz"),
                 "--out", str(tmp_path / "applied")]) == 0
    np.testing.assert_allclose(np.load(tmp_path / "applied" / "reward.npy"), reward,
                               rtol=1e-9, atol=1e-9)
    lio.save_world(tmp_path / "generated.npz", lio.world_arrays(world))  # "preferred_lane"
    assert lirl(["apply", str(out / "model.npz"), "--world", str(tmp_path / "generated.npz"),
                 "--out", str(tmp_path / "refused")]) == 2
    assert "lacks feature 'lane'" in capsys.readouterr().err
    # the same replay is deterministic, bit for bit
    again = tmp_path / "again"
    assert lirl(["replay", str(bag), "--offline", "--world", "map", "--feature-topics",
                 *LAYER_TOPICS, "--path-topic", "/drives/good=1.0", "--path-topic",
                 "/drives/bad=-1.0", "--option", "scheme=single", "--refit-every", "24",
                 "--no-plot", "--out", str(again)]) == 0
    assert np.load(again / "reward.npy").tobytes() == reward.tobytes()


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--feature-topics", "/nope"], "/nope is not in the bag"),
     (["--feature-topics", *LAYER_TOPICS, "--path-topic", "/map=1.0"], "holds nav_msgs/msg/Occ"),
     (["--feature-topics", *LAYER_TOPICS, "--path-topic", "/drives/good=3"], "TOPIC=PROFICIENCY"),
     (["--map-topic", "/truth"], "holds lirl_interfaces/msg/RewardGrid")],
)
def test_map_replay_names_what_is_wrong(tmp_path, world, capsys, extra, message):
    bag = write_foreign_bag(tmp_path / "drives", world)
    code = lirl(["replay", str(bag), "--offline", "--world", "map", *extra])
    err = capsys.readouterr().err
    assert code == 2 and message in err, err


def test_foreign_map_bag_over_dds_into_a_map_learner(tmp_path, world, rclpy_context):
    bag = write_foreign_bag(tmp_path / "drives", world)
    learner = Learner(context=rclpy_context, parameter_overrides=[
        Parameter("world_source", value="map"),
        Parameter("feature_topics", value=["terrain/roughness", "terrain/lane"]),
        Parameter("path_topics", value=["drives/good", "drives/bad"]),
        Parameter("path_proficiencies", value=[1.0, -1.0]),
        Parameter("true_reward_topic", value="truth"),
        Parameter("options", value="scheme=single"),
        Parameter("refit_every_n", value=0), Parameter("refit_period", value=0.0),
    ])
    player = BagPlayer(bag, rate=0.0, context=rclpy_context, wait_for_subscribers=10.0)
    executor = MultiThreadedExecutor(context=rclpy_context)
    executor.add_node(learner)
    spinner = __import__("threading").Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        report = player.play()
        assert report.published["/drives/good"] == 36
        deadline = time.monotonic() + 30
        while learner.core.state().n_demonstrations + learner.core.state().rejected_total < 40:
            assert time.monotonic() < deadline, (learner.core.state().n_demonstrations,
                                                 learner.core.state().rejected)
            time.sleep(0.05)
        state = learner.core.state()
        assert state.world_id == world.world_id and state.true_reward_given
        ticket = learner.request_refit()
        assert learner.wait_for_refit(ticket, 120)
        last = learner.last_report
        assert last is not None and last.ok, last
        zero = evd(world.mdp, world.true_reward, np.zeros(world.n_states),
                   start=start_distribution(world))
        assert last.evd < 0.3 * zero, (last.evd, zero)
        status = learner.status()
        assert status.has_evd and status.world_id == world.world_id
    finally:
        executor.shutdown()
        learner.destroy_node()
        rclpy.try_shutdown(context=rclpy_context)
