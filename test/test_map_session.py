"""`lirl session --world map`: map_sim, a good and a bad driver and the learner on the map,
end to end (exit status, summary, figures, the recorded bag, EVD), and its defaults; with
--robot-log, the drivers as robots (odom, amcl_pose, goals, tf) and the learner cutting drives."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_ros import cli  # noqa: E402
from lirl_ros.bags import BagReader  # noqa: E402
from lirl_ros.commands import session as command  # noqa: E402
from lirl_ros.nodes.topics import PATH_DEMONSTRATIONS_TOPIC  # noqa: E402
from lirl_ros.runs.session import (  # noqa: E402
    MAP_DEFAULTS,
    ROBOT_LOG_DEFAULTS,
    Session,
    SessionConfig,
)

PNG = b"\x89PNG\r\n\x1a\n"
MAP_TOPICS = ["/map", "/map_layers/roughness", "/map_layers/preferred_lane",
              "/map_sim/true_reward", "/drives/good", "/path_demonstrations", "/lirl/reward",
              "/lirl/reward_map", "/lirl/costmap", "/lirl/status"]


def _config(argv: list[str]) -> SessionConfig:
    parser = argparse.ArgumentParser()
    command.register(parser.add_subparsers())
    args = parser.parse_args(["session", *argv])
    args.out = Path("unused")
    return command._config(args)


def test_map_defaults_and_the_unchanged_objectworld_defaults():
    config = _config(["--world", "map", "--no-record"])
    assert (config.world, config.map_kind, config.size, config.demos, config.length) == (
        "map", "rooms", 32, 60, 40)
    assert (config.refit_every_n, config.refit_period, config.rate) == (10, 0.0, 6.0)
    assert config == SessionConfig.map_defaults(record=None, domain_id=config.domain_id)
    for key, value in MAP_DEFAULTS.items():  # the command's copy is the session's
        assert command.MAP_DEFAULTS["refit_every" if key == "refit_every_n" else key] == value
    plain = _config(["--no-record"])
    assert plain == SessionConfig(record=None, domain_id=plain.domain_id)
    assert _config(["--world", "map", "--size", "12", "--map-kind", "terrain",
                    "--no-record"]).size == 12


@pytest.mark.parametrize(("argv", "message"), [
    (["--world", "map", "--size", "4"], "--size of a map"),
    (["--world", "map", "--length", "1"], "--length"),
])
def test_bad_map_session_arguments_exit_2(argv, message, capsys):
    assert cli.main(["session", *argv, "--no-record"]) == 2
    err = capsys.readouterr().err
    assert "lirl: error:" in err and message in err  # (gc noise of earlier executors may precede it)


def test_map_session_command_end_to_end(ros_domain_id, tmp_path, capsys):
    out = tmp_path / "map-session"
    code = cli.main(["session", "--world", "map", "--size", "16", "--demos", "20", "--rate",
                     "40", "--refit-every", "10", "--domain-id", str(ros_domain_id),
                     "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "session: 20 demonstrations (15 at +1, 5 at -1)" in captured.out
    for name in ("reward.png", "evd.png"):
        data = (out / name).read_bytes()
        assert data[:8] == PNG and len(data) > 5000, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["world"] == "map" and (summary["width"], summary["height"]) == (16, 16)
    assert summary["drives"] == {"good_driver": 15, "bad_driver": 5}
    assert summary["demonstrations"] == 20 and summary["rejected"] == 0
    assert summary["final_fit_demonstrations"] == 20
    assert summary["final_evd"] < 0.2 * summary["zero_reward_evd"], summary
    assert summary["world_id"].startswith("map16x16-")
    with BagReader(out / "bag") as reader:
        topics = reader.topics()
        assert set(MAP_TOPICS) <= set(topics), sorted(topics)
        assert topics["/drives/good"].count == 15
        assert topics["/path_demonstrations"].count == 5
        assert topics["/map"].count == 1 and topics["/map_sim/true_reward"].count == 1
        assert reader.offered_qos("/map").latched
        truth = next(m.msg for m in reader.messages(["/map_sim/true_reward"]))
        assert truth.world_id == summary["world_id"]


def test_map_session_draws_drives_on_the_learners_grid(ros_domain_id):
    config = SessionConfig.map_defaults(size=12, demos=8, rate=40.0, refit_every_n=0,
                                        options="scheme=single", domain_id=ros_domain_id,
                                        map_kind="terrain")
    with Session(config) as session:
        assert PATH_DEMONSTRATIONS_TOPIC in session.topics()
        assert [d.get_name() for d in session.demonstrators] == ["good_driver", "bad_driver"]
        result = session.run()
    assert not result.interrupted and result.n_demonstrations >= 8
    assert len(result.demonstrations) == 8
    assert {p for _, p in result.demonstrations} == {1.0, -1.0}
    blocked = result.world.blocked
    for states, _ in result.demonstrations:
        assert states.min() >= 0 and states.max() < 144 and not blocked[states].any()
        assert np.all(states[1:] != states[:-1])  # one entry per cell visit
    assert result.final is not None and np.isfinite(result.final.evd)


def test_robot_log_defaults_and_refusals(capsys):
    config = _config(["--world", "map", "--robot-log", "--no-record"])
    assert config == SessionConfig.robot_log_defaults(record=None, domain_id=config.domain_id)
    assert (config.robot_log, config.demos, config.resolution) == (True, 20, 0.25)
    assert command.ROBOT_LOG_DEFAULTS == ROBOT_LOG_DEFAULTS  # the command's copy
    assert config.pose_topics() == {"good/odom": 1.0, "bad/amcl_pose": -1.0}
    assert _config(["--world", "map", "--robot-log", "--duration", "5",
                    "--no-record"]).demos is None
    for argv in (["--robot-log"], ["--world", "map", "--robot-log", "--active"]):
        assert cli.main(["session", *argv, "--no-record"]) == 2
        assert "--robot-log drives on a map" in capsys.readouterr().err


def test_robot_log_session_command_end_to_end(ros_domain_id, tmp_path, capsys):
    out = tmp_path / "robot-log-session"
    # goal-to-goal drives teach less than the soft-optimal walks of a path session: on a map
    # this small, eight of them learn the reward on some maps only (this one: terrain, seed 2,
    # where the goal-conditioned model needs 16 drives to halve the EVD: counted, not timed,
    # so a loaded machine takes longer instead of learning from fewer)
    code = cli.main(["session", "--world", "map", "--robot-log", "--map-kind", "terrain",
                     "--seed", "2", "--size", "16", "--demos", "16", "--refit-every", "4",
                     "--domain-id", str(ros_domain_id), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "demos" in captured.err and "EVD" in captured.err  # the map session's status line
    for name in ("reward.png", "evd.png"):
        data = (out / name).read_bytes()
        assert data[:8] == PNG and len(data) > 5000, name
    summary = json.loads((out / "summary.json").read_text())
    drives = summary["drives"]
    assert set(drives) == {"good_driver", "bad_driver"} and min(drives.values()) >= 2, drives
    assert summary["robot_log"].get("cut: stop", 0) >= sum(drives.values()) - 1, summary
    assert summary["demonstrations_by_proficiency"].keys() == {"1", "-1"}
    assert summary["final_evd"] < 0.5 * summary["zero_reward_evd"], summary
    assert 1.0 <= summary["route_regret"] < 2.0 and summary["shortest_path_regret"] >= 1.0
    with BagReader(out / "bag") as reader:
        topics = reader.topics()
        for topic in ("/tf", "/tf_static", "/good/odom", "/good/amcl_pose", "/good/goal_pose",
                      "/bad/odom", "/bad/amcl_pose", "/bad/goal_pose", "/map",
                      "/lirl/reward_map", "/lirl/costmap"):
            assert topic in topics, sorted(topics)
        assert topics["/tf"].msgtype == "tf2_msgs/msg/TFMessage"
        assert topics["/good/odom"].msgtype == "nav_msgs/msg/Odometry"
        assert topics["/good/odom"].count > 100
        assert topics["/bad/goal_pose"].count >= drives["bad_driver"]
        frames = {item.child_frame_id for m in reader.messages(["/tf_static"])
                  for item in m.msg.transforms}
        assert frames == {"good/base_link", "bad/base_link"}
