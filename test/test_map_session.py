"""`lirl session --world map`: map_sim, a good and a bad driver and the learner on the map,
end to end (exit status, summary, figures, the recorded bag, EVD), and its defaults."""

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
from lirl_ros.runs.session import MAP_DEFAULTS, Session, SessionConfig  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"
MAP_TOPICS = ["/map", "/map_layers/roughness", "/map_layers/preferred_lane",
              "/map_sim/true_reward", "/drives/good", "/path_demonstrations", "/lirl/reward",
              "/lirl/reward_map", "/lirl/status"]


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
    assert err.startswith("lirl: error:") and message in err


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
