"""The full pipeline in one process over DDS: the EVD the learner publishes falls as
demonstrations arrive and ends far below that of a zero reward."""

from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_interfaces.msg import LearnerStatus  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from test_nodes_helpers import Collector, Spinner, wait_for  # noqa: E402

from lirl_ros.core import ObjectWorld, evd  # noqa: E402
from lirl_ros.nodes import qos  # noqa: E402
from lirl_ros.nodes.demonstrator import Demonstrator  # noqa: E402
from lirl_ros.nodes.learner import Learner  # noqa: E402
from lirl_ros.nodes.objectworld_sim import ObjectWorldSim  # noqa: E402
from lirl_ros.nodes.topics import STATUS_TOPIC  # noqa: E402

SIZE, SEED = 16, 0
EXPERT, INVERTED = 36, 12


def _params(**values) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def test_pipeline_evd_falls_as_demonstrations_arrive(rclpy_context):
    world = ObjectWorld.generate(SIZE, 2, SEED)
    zero_evd = evd(world.mdp, world.true_reward, np.zeros(world.n_states))
    ctx = rclpy_context
    nodes = [
        ObjectWorldSim(context=ctx, parameter_overrides=_params(size=SIZE, seed=SEED)),
        Demonstrator("expert", 1.0, context=ctx, parameter_overrides=_params(
            rate=12.0, count=EXPERT, seed=1)),
        Demonstrator("inverted", -1.0, context=ctx, parameter_overrides=_params(
            rate=4.0, count=INVERTED, seed=2)),
        # Refits from the second demonstration on, so the curve starts where little is known;
        # the cheap single-start scheme, with a cold refit whenever the data doubled.
        Learner(context=ctx, parameter_overrides=_params(
            options="scheme=single", cold_refit_growth=2.0, refit_every_n=2, refit_period=1.0,
            status_period=0.5)),
    ]
    learner = nodes[-1]
    demonstrators = nodes[1:3]
    for demonstrator in demonstrators:
        demonstrator.stop()  # started once the learner has the world, or it rejects the first
    probe = rclpy.create_node("probe", context=ctx)
    statuses = Collector(probe, LearnerStatus, STATUS_TOPIC, qos.STATUS)
    with Spinner(ctx, *nodes, probe, threads=2):
        assert wait_for(lambda: learner.core.state().world_id == nodes[0].world_id != "", 10.0)
        for demonstrator in demonstrators:
            demonstrator.start()
        assert wait_for(lambda: learner.core.state().n_demonstrations == EXPERT + INVERTED, 30.0), (
            learner.core.state().n_demonstrations, learner.core.state().rejected)
        assert learner.wait_for_refit(learner.request_refit(), 30.0)
        final = statuses.wait(
            5.0, lambda s: s.refits == learner.refits and s.demonstrations_total == 48)
        assert final is not None, statuses.last

    # One EVD per refit, in the order the fits finished.
    curve = {}
    for status in statuses.messages:
        if status.has_evd:
            curve.setdefault(status.refits, status.evd)
    evds = [curve[k] for k in sorted(curve)]
    fitted = [r.n_demonstrations for r in learner.reports if r.ok]
    assert len(evds) >= 3, (evds, fitted)
    assert fitted == sorted(fitted) and fitted[-1] == EXPERT + INVERTED
    assert dict(zip(final.proficiencies, final.demonstrations_per_proficiency)) == {
        1.0: EXPERT, -1.0: INVERTED}
    assert final.rejected_total == 0
    # Falls: the last fits beat the first, and the end is far below a zero reward's EVD.
    assert evds[-1] < evds[0], (evds, fitted)
    assert min(evds[-2:]) < 0.5 * max(evds[:2]), (evds, fitted)
    assert final.evd < 0.05 * zero_evd, (final.evd, zero_evd)
