"""A robot's own log replayed offline: a foreign bag (rosbags' writer) with the map, two filter
masks, /tf, /tf_static, a good robot's /odom and a bad robot's /amcl_pose, learned on coarser
cells, with the cost map written back in the map's geometry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lirl_ros.bags.robotlog import LogTopics, write_robot_log_bag
from lirl_ros.cli import main as lirl
from lirl_ros.core.robotlog.simulate import RobotLogger, drive_routes
from lirl_ros.core.worlds import mapio
from lirl_ros.core.worlds.mapinput import layer_to_grid
from lirl_ros.core.worlds.zones import KEEPOUT_LAYER, SPEED_LAYER, zoned_map

MASKS = ("/keepout_filter_mask", "/speed_filter_mask")


@pytest.fixture(scope="module")
def world():
    return zoned_map(80, 60, seed=4, resolution=0.05)


@pytest.fixture(scope="module")
def bag(world, tmp_path_factory) -> Path:
    rng = np.random.default_rng(7)
    good = RobotLogger().log(world, drive_routes(world, 1.0, 14, rng), rng)
    bad = RobotLogger(start=1000.2).log(world, drive_routes(world, -1.0, 6, rng), rng)
    grids = {"/map": (world.occupancy, world.geometry),
             MASKS[0]: (layer_to_grid(world.layers[KEEPOUT_LAYER]), world.geometry),
             MASKS[1]: (layer_to_grid(world.layers[SPEED_LAYER]), world.geometry)}
    robots = [(good, LogTopics(odometry="/odom", goals="/goal_pose")),
              (bad, LogTopics(localiser="/amcl_pose", transforms=False))]
    return write_robot_log_bag(tmp_path_factory.mktemp("robot") / "log", grids, robots, 999.0)


def replay(bag: Path, out: Path, *extra: str) -> int:
    return lirl(["replay", str(bag), "--offline", "--world", "map", "--map-topic", "/map",
                 "--feature-topics", *MASKS, "--pose-topic", "/odom=1.0",
                 "--pose-topic", "/amcl_pose=-1.0", "--cell-size", "0.25", "--no-plot",
                 "--option", "scheme=single", "--out", str(out), *extra])


def test_a_robot_log_learns_on_coarse_cells_and_exports_in_the_maps_geometry(bag, world,
                                                                             tmp_path, capsys):
    assert replay(bag, tmp_path / "out") == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["by_proficiency"]["1"] >= 10 and summary["by_proficiency"]["-1"] >= 4
    assert summary["robot_log"]["cut: stop"] >= 15  # the robots wait at every goal
    reward = np.load(tmp_path / "out" / "reward.npy")
    assert reward.shape == (16 * 12,)  # 80 x 60 map cells pooled 5 x 5
    costmap = mapio.read_map(tmp_path / "out" / "costmap.yaml")
    assert (costmap.geometry.width, costmap.geometry.height) == (80, 60)
    assert costmap.geometry.resolution == pytest.approx(0.05)
    blocked = world.blocked
    assert np.all(costmap.occupancy[blocked] == 100) and np.all(costmap.occupancy[~blocked] < 100)
    keepout = world.layers[KEEPOUT_LAYER] > 0
    # where the good robot kept out and the bad one went, the cost is higher
    assert costmap.occupancy[keepout & ~blocked].mean() > costmap.occupancy[~keepout & ~blocked].mean()
    # free space from the fit's free_reward, which summary.json and model.npz both carry
    with np.load(tmp_path / "out" / "model.npz") as data:
        assert float(data["free_reward"]) == summary["free_reward"]
    assert f"r_free = {summary['free_reward']!r}" in (tmp_path / "out" / "costmap.yaml").read_text()
    again = tmp_path / "again"
    assert replay(bag, again) == 0
    assert np.load(again / "reward.npy").tobytes() == reward.tobytes()  # deterministic


def test_bad_pose_topics_are_refused_with_the_reason(bag, tmp_path, capsys):
    code = lirl(["replay", str(bag), "--offline", "--world", "map", "--feature-topics", *MASKS,
                 "--pose-topic", "/map=1.0", "--out", str(tmp_path / "a")])
    assert code == 2 and "pose topic /map holds nav_msgs/msg/OccupancyGrid" in capsys.readouterr().err
    code = lirl(["replay", str(bag), "--offline", "--world", "map", "--feature-topics", *MASKS,
                 "--pose-topic", "/odom=2", "--out", str(tmp_path / "b")])
    assert code == 2 and "--pose-topic expects TOPIC=PROFICIENCY" in capsys.readouterr().err
    code = lirl(["replay", str(bag), "--offline", "--world", "map", "--feature-topics", *MASKS,
                 "--pose-topic", "/odom=1", "--cell-size", "0.07", "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 2 and "whole multiple" in err, err


def test_lirl_evaluate_holds_drives_out_and_judges_the_cost_map_by_them(bag, tmp_path, capsys):
    out = tmp_path / "evaluated"
    code = lirl(["evaluate", str(bag), "--map-topic", "/map", "--feature-topics", *MASKS,
                 "--pose-topic", "/odom=1.0", "--pose-topic", "/amcl_pose=-1.0",
                 "--cell-size", "0.25", "--option", "scheme=single", "--holdout", "0.3",
                 "--out", str(out), "--no-progress"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary = json.loads((out / "summary.json").read_text())
    holdout = summary["holdout"]
    assert holdout["held_out"] >= 2 and holdout["route_judged"] >= 1, holdout
    assert 0.0 <= holdout["agreement"] <= 1.0 and holdout["length_ratio"] > 0.5
    assert np.isfinite(holdout["nll_per_step"]) and "regret_ratio" not in holdout  # no truth
    learned = sum(summary["by_proficiency"].values())
    replayed = tmp_path / "all"
    assert replay(bag, replayed) == 0
    everything = json.loads((replayed / "summary.json").read_text())
    assert learned < sum(everything["by_proficiency"].values())  # held out, not learned
    assert (out / "holdout.png").read_bytes()[:4] == b"\x89PNG"
    assert "held out" in captured.out and "within 1 cell" in captured.out
    assert lirl(["evaluate", str(bag), "--holdout", "0"]) == 2
    assert "--holdout must lie in (0, 1)" in capsys.readouterr().err
