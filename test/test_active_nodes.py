"""Active requests over DDS (issue 16): the learner latches a DemonstrationRequest after each
refit, demonstrators with follow_requests start there and name the request they answer, and a
recorded active session replays offline to the same reward."""

from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_interfaces.msg import Demonstration as DemonstrationMsg  # noqa: E402
from lirl_interfaces.msg import DemonstrationRequest  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from test_nodes_helpers import Collector, Spinner, wait_for  # noqa: E402

from lirl_ros.bags import BagReader  # noqa: E402
from lirl_ros.nodes import qos  # noqa: E402
from lirl_ros.nodes.demonstrator import Demonstrator  # noqa: E402
from lirl_ros.nodes.learner import Learner  # noqa: E402
from lirl_ros.nodes.objectworld_sim import ObjectWorldSim  # noqa: E402
from lirl_ros.nodes.topics import (  # noqa: E402
    DEMONSTRATIONS_TOPIC,
    PATH_DEMONSTRATIONS_TOPIC,
    REQUESTS_TOPIC,
    absolute,
)
from lirl_ros.runs.replay_offline import (  # noqa: E402
    OfflineOptions,
    offline_config,
    replay_offline,
)
from lirl_ros.runs.session import Session, SessionConfig  # noqa: E402


def _params(**values) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def test_requests_are_latched_and_answered_by_the_demonstrator(rclpy_context):
    ctx = rclpy_context
    sim = ObjectWorldSim(context=ctx, parameter_overrides=_params(size=8, seed=2))
    demonstrator = Demonstrator("expert", 1.0, context=ctx, parameter_overrides=_params(
        rate=40.0, count=40, seed=1, follow_requests=True))
    learner = Learner(context=ctx, parameter_overrides=_params(
        options="scheme=single", refit_every_n=4, refit_period=0.0, active_requests=True,
        requests_per_refit=3))
    demonstrator.stop()
    probe = rclpy.create_node("probe", context=ctx)
    demos = Collector(probe, DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                      qos.DEMONSTRATIONS_SUBSCRIBER)
    with Spinner(ctx, sim, demonstrator, learner, probe, threads=2) as spinner:
        assert wait_for(lambda: learner.core.state().world_id == sim.world_id != "", 10.0)
        demonstrator.start()
        assert wait_for(lambda: len(demos) >= 40, 30.0), len(demos)
        assert wait_for(lambda: learner.requests, 10.0)
        # A late joiner still gets the latest request: the topic is latched.
        late = rclpy.create_node("late", context=ctx)
        spinner.add(late)
        requests = Collector(late, DemonstrationRequest, REQUESTS_TOPIC, qos.LATCHED)
        latest = requests.wait(5.0)
        assert latest is not None
    ids = [rid for rid, _, _ in learner.requests]
    assert latest.request_id in ids and latest.world_id == sim.world_id
    assert len(latest.start_cells) == 3 == len(latest.start_poses) == len(latest.scores)
    assert latest.policy == "visit" and latest.header.frame_id == "map"
    assert np.isnan(latest.proficiency)
    geometry = sim.world.geometry
    cells = np.asarray(latest.start_cells)
    centres = geometry.cell_centres(cells)
    got = np.array([[p.position.x, p.position.y] for p in latest.start_poses])
    np.testing.assert_allclose(got, centres)

    # Every answered demonstration starts at a cell of the request it names.
    plans = {rid: plan for rid, plan, _ in learner.requests}
    answered = [m for m in demos.messages if m.request_id]
    assert answered, "no demonstration answered a request"
    for msg in answered:
        assert msg.request_id in plans
        assert int(msg.states[0]) in set(plans[msg.request_id].cells.tolist())
    unanswered = [m for m in demos.messages if not m.request_id]
    assert all(m.sequence < answered[0].sequence for m in unanswered)  # only before the first
    # Requests cost little beside the fits they follow.
    fits = [r.seconds for r in learner.reports if r.ok]
    assert sum(s for _, _, s in learner.requests) < 0.5 * sum(fits) + 0.05


def test_a_recorded_active_session_replays_offline_to_the_same_reward(tmp_path, ros_domain_id):
    bag = tmp_path / "bag"
    # Every refit cold, so the final reward depends only on the demonstrations (not on when
    # the live refits happened): the offline final refit must give it bit for bit.
    config = SessionConfig(demos=40, size=8, seed=1, rate=20.0, options="scheme=single",
                           refit_every_n=8, refit_period=0.0, domain_id=ros_domain_id,
                           record=bag, active=True, requests_per_refit=4,
                           learner={"warm_start": False})
    session = Session(config)
    result = session.run()
    assert not result.interrupted and result.n_demonstrations == 40
    requests = result.extra["requests"]
    assert requests and all(len(r["cells"]) == 4 for r in requests)
    assert sum(r["answered"] for r in requests) > 0

    with BagReader(bag) as reader:
        topics = reader.topics()
        recorded = [m.msg for m in reader.messages([absolute(REQUESTS_TOPIC)])]
        demos = [m.msg for m in reader.messages([absolute(DEMONSTRATIONS_TOPIC)])]
    assert absolute(REQUESTS_TOPIC) in topics
    asked = {str(m.request_id): set(np.asarray(m.start_cells).tolist()) for m in recorded}
    assert {r["request_id"] for r in requests} == set(asked)
    answers = [d for d in demos if str(d.request_id)]
    assert answers
    for d in answers:  # the bag shows what was asked and what came
        assert int(np.asarray(d.states)[0]) in asked[str(d.request_id)]

    replayed = replay_offline(bag, OfflineOptions(learner=offline_config(
        options={"scheme": "single"}, seed=config.seed, warm_start=False, refit_every_n=0)))
    assert replayed.accepted == 40
    assert replayed.reward.tobytes() == result.reward.tobytes()


def test_the_map_driver_answers_requests_with_path_demonstrations(rclpy_context):
    """A driver with follow_requests starts its drives at a requested cell of its map and
    names the request; a request for another world is not followed."""
    from lirl_interfaces.msg import PathDemonstration

    from lirl_ros.core.worlds.mapworld import positions_to_cells
    from lirl_ros.nodes.driver import Driver
    from lirl_ros.nodes.map_sim import MapSim

    ctx = rclpy_context
    sim = MapSim(context=ctx, parameter_overrides=_params(width=16, height=16, seed=3))
    driver = Driver("good", 1.0, context=ctx, parameter_overrides=_params(
        rate=20.0, count=30, seed=1, follow_requests=True, mode="path_demonstration",
        noise=0.0))
    driver.stop()
    probe = rclpy.create_node("probe", context=ctx)
    requests = probe.create_publisher(DemonstrationRequest, REQUESTS_TOPIC, qos.LATCHED)
    drives = Collector(probe, PathDemonstration, PATH_DEMONSTRATIONS_TOPIC,
                       qos.DEMONSTRATIONS_SUBSCRIBER)
    world = sim.world
    free = np.flatnonzero(~world.blocked)
    cells = [int(free[5]), int(free[-5])]
    with Spinner(ctx, sim, driver, probe, threads=2):
        assert wait_for(lambda: driver.world_id == world.world_id, 15.0)
        stranger = DemonstrationRequest(world_id="another world", request_id="r0",
                                        start_cells=cells)
        requests.publish(stranger)
        request = DemonstrationRequest(world_id=world.world_id, request_id="r1",
                                       start_cells=cells)
        request.header.frame_id = "map"
        requests.publish(request)
        assert wait_for(lambda: driver.requests.request_id == "r1", 10.0)
        driver.start()
        assert wait_for(lambda: len(drives) >= 6, 20.0), len(drives)
    answered = [m for m in drives.messages if m.request_id == "r1"]
    assert answered and not any(m.request_id == "r0" for m in drives.messages)
    for msg in answered:
        first = msg.path.poses[0].pose.position
        cell = positions_to_cells(world.geometry, np.array([[first.x, first.y]]))[0]
        assert int(cell) in cells, (cell, cells)
