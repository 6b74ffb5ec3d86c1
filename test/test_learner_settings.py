"""The learner's settings exist once (core.online.config.LearnerConfig): each is a learner node
parameter, a `lirl replay --offline` flag and a `lirl session` option that reaches the learner;
the node checks runtime changes as it checks start-up values; docs/architecture.md's table is
the generated one; and a live learner node and the offline replay of its recording, given the
same non-default settings, learn the same reward bit for bit."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_interfaces.msg import Demonstration as DemonstrationMsg  # noqa: E402
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg  # noqa: E402
from lirl_interfaces.msg import RewardGrid  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from test_nodes_helpers import Spinner, wait_for  # noqa: E402

from lirl_ros import cli  # noqa: E402
from lirl_ros.commands import bags as bag_commands  # noqa: E402
from lirl_ros.commands import session as session_command  # noqa: E402
from lirl_ros.core import ObjectWorld, sample_demonstrations  # noqa: E402
from lirl_ros.core.config import declared, flag_of, flat_settings  # noqa: E402
from lirl_ros.core.online.config import LearnerConfig, learner_config  # noqa: E402
from lirl_ros.nodes import convert, qos  # noqa: E402
from lirl_ros.nodes.learner import Learner  # noqa: E402
from lirl_ros.nodes.learner_settings import LearnerNodeSettings, parameter_tables  # noqa: E402
from lirl_ros.nodes.recorder import Recorder  # noqa: E402
from lirl_ros.nodes.topics import (  # noqa: E402
    DEMONSTRATIONS_TOPIC,
    TRUE_REWARD_TOPIC,
    WORLD_TOPIC,
    absolute,
)
from lirl_ros.runs.replay_offline import OfflineOptions, replay_offline  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"
SETTINGS = list(flat_settings(LearnerConfig))
#: Non-default values a generic rule cannot pick (a text must still make a valid config).
OTHER_TEXT = {"algorithm": "maxent", "options": "scheme=single", "world_policy": "first"}
#: Whole-number settings whose valid values are a set, not a range.
OTHER_NUMBER = {"moves": 8}


def other_value(name: str, item: Any) -> Any:
    """A valid value of a setting other than its default."""
    spec, default = declared(item).spec, item.default
    if name in OTHER_NUMBER:
        return OTHER_NUMBER[name]
    if spec.kind == "bool":
        return not default
    if spec.kind == "choice":
        return next(c for c in spec.choices if c != default)
    if spec.kind == "strings":
        return ("layers/a", "layers/b")
    if spec.kind == "int":
        return default + 1 if default + 1 <= spec.high else default - 1
    if spec.kind == "float":
        return (default + spec.high) / 2 if math.isfinite(spec.high) else default + 1.0
    return OTHER_TEXT[name]


def argv_of(name: str, item: Any, value: Any) -> list[str]:
    """The command-line words that set one setting."""
    flag = flag_of(name, item)
    if name == "options":
        return [arg for pair in str(value).split() for arg in (flag, pair)]
    if isinstance(value, bool):
        return [flag if value else "--no-" + flag[2:]]
    if isinstance(value, tuple):
        return [flag, *map(str, value)]
    return [flag, str(value)]


def subcommand(name: str) -> argparse.ArgumentParser:
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def replay_config(argv: list[str]) -> LearnerConfig:
    args = subcommand("replay").parse_args(["bag", "--offline", *argv])
    return bag_commands._offline_options(args).learner


def session_config(argv: list[str], tmp_path: Path) -> LearnerConfig:
    args = subcommand("session").parse_args(["--no-record", "--out", str(tmp_path), *argv])
    return session_command._config(args).learner_config()


# ------------------------------------------------------------------ every surface, every setting
@pytest.mark.parametrize(("name", "item"), SETTINGS, ids=[name for name, _ in SETTINGS])
def test_every_learner_setting_is_a_replay_flag_and_a_session_option(name, item, tmp_path):
    value = other_value(name, item)
    argv = argv_of(name, item, value)
    companion = {"feature_topics": ["--world", "map"],  # layers are the map world's
                 "select": ["--holdout", "0.2"]}  # a judge needs something held out
    argv = [*argv, *companion.get(name, [])]
    replayed = replay_config(argv)
    assert replayed.flat()[name] == value, (argv, replayed)
    assert session_config(argv, tmp_path).flat()[name] == value, argv
    also = {"world_source", "holdout"} if name == "select" else {"world_source"}
    others = {n: v for n, v in replayed.flat().items() if n != name and n not in also}
    assert others == {n: v for n, v in replay_config([]).flat().items()
                      if n != name and n not in also}  # the flag set only its setting


def test_world_policy_all_reaches_replay_and_session(tmp_path):
    """A value the generic test does not pick (it sets world_policy first)."""
    for config in (replay_config(["--world-policy", "all"]),
                   session_config(["--world-policy", "all"], tmp_path)):
        assert config.world_policy == "all"


def test_replay_and_session_refuse_a_bad_learner_setting_by_its_flag(tmp_path, capsys):
    for argv in (["replay", "bag", "--offline", "--min-demonstrations", "0"],
                 ["session", "--no-record", "--out", str(tmp_path), "--min-demonstrations",
                  "0"]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("lirl: error:") and "min_demonstrations must be 1 <=" in err, err
    assert cli.main(["replay", "bag", "--offline", "--cold-refits-until", "-1"]) == 2
    assert "--cold-refits-until: cold_refits_until must be" in capsys.readouterr().err


def test_every_learner_setting_is_a_node_parameter_with_its_description_and_range(
    rclpy_context,
):
    learner = Learner(context=rclpy_context)
    for name, item in [*SETTINGS, *flat_settings(LearnerNodeSettings)]:
        what = declared(item)
        assert learner.has_parameter(name), name
        descriptor = learner.describe_parameter(name)
        assert descriptor.description == what.description
        assert descriptor.read_only == (not what.live), name
        if what.spec.kind == "int" and math.isfinite(what.spec.high):
            span = descriptor.integer_range[0]
            assert (span.from_value, span.to_value) == (what.spec.low, what.spec.high), name
    assert learner.describe_parameter("feature_topics").type == ParameterType.PARAMETER_STRING_ARRAY
    assert learner.config == LearnerConfig()
    own = learner.settings.flat()
    assert math.isnan(own.pop("request_proficiency"))  # NaN: equal to nothing, itself neither
    defaults = LearnerNodeSettings().flat()
    del defaults["request_proficiency"]
    assert own == defaults
    learner.destroy_node()


@pytest.mark.parametrize(("name", "item"), SETTINGS, ids=[name for name, _ in SETTINGS])
def test_every_learner_parameter_reaches_the_learner_core(name, item, rclpy_context):
    value = other_value(name, item)
    companion = {"holdout": 0.2} if name == "select" else {}  # a judge needs a holdout
    learner = Learner(context=rclpy_context, parameter_overrides=[
        Parameter(name, value=list(value) if isinstance(value, tuple) else value),
        *(Parameter(n, value=v) for n, v in companion.items())])
    assert learner.core.config.flat()[name] == value
    assert learner.core.config == learner_config(**{name: value, **companion})
    learner.destroy_node()


def test_a_bad_parameter_is_a_start_up_error_and_a_runtime_change_is_checked_alike(
    rclpy_context,
):
    for overrides, reason in (
        ([Parameter("path_topics", value=["a", "b"]),
          Parameter("path_proficiencies", value=[1.0])], "path_proficiencies needs one value"),
        ([Parameter("world_policy", value="")], "world_policy must be a non-empty string"),
        ([Parameter("feature_topics", value=["a", "a"])], "feature_topics has a topic twice"),
        ([Parameter("options", value="restarts=-1")], "restarts must be"),
        ([Parameter("select", value="held_out")], "select=held_out needs holdout > 0"),
    ):
        with pytest.raises(ValueError, match=reason):
            Learner(context=rclpy_context, parameter_overrides=overrides)
    learner = Learner(context=rclpy_context)
    refused = {
        "reward_map_range": [5.0, 1.0],  # beyond any ROS range: the dataclass's own check
        "request_proficiency": 3.0,  # a range with NaN allowed, checked by the dataclass
        "min_demonstrations": 0,  # rclpy's range
        "warm_start": False,  # read-only
    }
    for name, value in refused.items():
        result = learner.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and result.reason, name
    assert learner.settings.reward_map_range == (-10.0, 5.0)
    results = learner.set_parameters([Parameter("refit_every_n", value=5),
                                      Parameter("request_proficiency", value=0.5)])
    assert all(r.successful for r in results), results
    assert learner.settings.request_proficiency == 0.5
    assert learner.core.config.refit.refit_every_n == learner.config.refit.refit_every_n == 5
    learner.destroy_node()


def test_the_docs_parameter_table_is_the_generated_one():
    text = DOCS.read_text(encoding="utf-8")
    begin = "<!-- learner parameters: generated, do not edit by hand -->\n"
    end = "<!-- end of learner parameters -->"
    assert text[text.index(begin) + len(begin):text.index(end)] == parameter_tables(), (
        "docs/architecture.md's learner parameters differ from parameter_tables(): paste its "
        "output between the markers")
    for name, _ in [*SETTINGS, *flat_settings(LearnerNodeSettings)]:
        assert f"| `{name}` |" in text


# -------------------------------------------------------------------- live and offline agree
#: The live run's settings, none at its default but the algorithm, world source and policy:
#: refits every 4 demonstrations (no early ones) but none before 6, cold again once the
#: demonstrations grew by half until 8 were fitted cold (cold at 6 and 10, warm at 14 and 17),
#: labels on a 0.25 grid, at most 3 groups, at most 10 steps.
LIVE = {"options": "scheme=single", "seed": 3, "refit_period": 0.0, "refit_every_n": 4,
        "early_refits": False, "cold_refit_growth": 1.5, "cold_refits_until": 8,
        "min_demonstrations": 6, "proficiency_resolution": 0.25, "max_proficiency_groups": 3,
        "max_demonstration_length": 10, "max_world_size": 64, "max_map_cells": 1000,
        "algorithm": "lirl", "warm_start": True}


#: Labels on the 0.25 grid: 1.0, -1.0, 0.5 and -0.75, a group too many (max_proficiency_groups).
LABELS = ([0.9, -1.0, 0.6, 1.0, -0.8, 0.9, -1.0, 0.55, 1.0, 0.9] * 3)[:22]


def stream(world: ObjectWorld) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """22 demonstrations: every seventh too long (14 steps), two in a fourth group."""
    rng = np.random.default_rng(11)
    out = []
    for i, label in enumerate(LABELS):
        length = 14 if i % 7 == 6 else 8
        demo = sample_demonstrations(world.mdp, world.true_reward, 1, length, math.copysign(
            1.0, label), rng)[0]
        out.append((demo.states, demo.actions, label))
    return out


def settled(learner: Learner, sent: int) -> bool:
    """Every demonstration sent was judged and no refit is running or due."""
    state = learner.core.state()
    return (state.n_demonstrations + state.rejected_total == sent and not learner.fitting
            and not learner.core.refit_wanted())


def test_a_live_run_and_its_offline_replay_with_the_same_settings_learn_the_same_reward(
    rclpy_context, tmp_path,
):
    world = ObjectWorld.generate(8, 2, 4)
    learner = Learner(context=rclpy_context, parameter_overrides=[
        Parameter(name, value=value) for name, value in LIVE.items()])
    bag = tmp_path / "live"
    recorder = Recorder(context=rclpy_context, parameter_overrides=[
        Parameter("output", value=str(bag)), Parameter("flush_interval", value=0.0),
        Parameter("fsync", value=False), Parameter("discovery_period", value=0.05),
        Parameter("topics", value=[WORLD_TOPIC, TRUE_REWARD_TOPIC, DEMONSTRATIONS_TOPIC])])
    probe = rclpy.create_node("probe", context=rclpy_context)
    world_msg = convert.world_to_msg(world)
    world_pub = probe.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
    truth_pub = probe.create_publisher(RewardGrid, TRUE_REWARD_TOPIC, qos.LATCHED)
    demo_pub = probe.create_publisher(DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                                      qos.DEMONSTRATIONS_PUBLISHER)
    with Spinner(rclpy_context, learner, recorder, probe, threads=3):
        world_pub.publish(world_msg)
        truth_pub.publish(convert.reward_to_msg(world.true_reward, world.geometry,
                                                world_msg.world_id, "true"))
        assert wait_for(lambda: learner.core.state().true_reward_given
                        and len(recorder.bag.counts) == 2
                        and demo_pub.get_subscription_count() >= 2, 20.0), recorder.bag.counts
        demos = stream(world)
        for sequence, (states, actions, label) in enumerate(demos):
            demo_pub.publish(convert.demonstration_to_msg(
                states, actions, label, world_msg.world_id, "probe", sequence))
            # One at a time, each refit done before the next: the live refits come at the
            # counts the refit policy names, as offline (a live fit racing more arrivals
            # would fit on whatever had come).
            assert wait_for(lambda n=sequence + 1: settled(learner, n), 60.0)
        assert learner.wait_for_refit(learner.request_refit(), 60.0)  # the end, as offline's
        assert wait_for(lambda: recorder.bag.counts.get(absolute(DEMONSTRATIONS_TOPIC))
                        == len(demos), 10.0)
    recorder.close()
    live = learner.core.state()
    reports = [r.n_demonstrations for r in live.history]
    assert live.rejected == {"too long": 3, "too many proficiency groups": 2}
    assert dict(zip(live.proficiencies, live.counts)) == {1.0: 9, -1.0: 4, 0.5: 4}
    # none before 6, then every 4 (no early ones), and the final one on the 17th
    assert reports == [6, 10, 14, 17] and all(r.ok for r in live.history)
    assert live.last_fit.info["warm_start"]  # 8 were fitted cold: warm from then on

    replayed = replay_offline(bag, OfflineOptions(learner=learner.config))
    assert [r.demonstrations for r in replayed.rows] == reports
    assert replayed.reward.tobytes() == live.reward.tobytes()  # bit for bit
    assert replayed.rejected == live.rejected
    # The command line gives the same: one flag per setting of the live run.
    out = tmp_path / "replay"
    argv = ["replay", str(bag), "--offline", "--no-plot", "--no-progress", "--out", str(out)]
    for name, item in SETTINGS:
        if name in LIVE:
            argv += argv_of(name, item, learner.config.flat()[name])
    assert cli.main(argv) == 0
    assert np.load(out / "reward.npy").tobytes() == live.reward.tobytes()
    # And the settings matter: the node's defaults, or any one of these back at its default,
    # learn something else from the same bag (early_refits cannot here: its refits at 1, 2 and
    # 4 are all below min_demonstrations; the seed neither: a single-run fit draws nothing).
    defaults = replay_offline(bag, OfflineOptions(learner=learner_config(
        options=LIVE["options"], seed=LIVE["seed"], refit_period=0.0)))
    assert not np.array_equal(defaults.reward, live.reward)
    assert defaults.rejected_total == 0 and defaults.accepted == len(demos)
    for name in ("refit_every_n", "cold_refit_growth", "cold_refits_until", "min_demonstrations",
                 "proficiency_resolution", "max_proficiency_groups", "max_demonstration_length"):
        default = dict(SETTINGS)[name].default
        other = replay_offline(bag, OfflineOptions(learner=learner.config.replace(
            **{name: default})))
        assert not np.array_equal(other.reward, live.reward), name
    learner.destroy_node()
