"""The learner's services from a client over DDS: ~/refit, ~/save (files `lirl evd` reads),
~/reset; and a namespaced learner keeps to its namespace."""

from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_interfaces.msg import Demonstration as DemonstrationMsg  # noqa: E402
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg  # noqa: E402
from lirl_interfaces.srv import SaveReward  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from test_nodes_helpers import Spinner, wait_for  # noqa: E402

from lirl_ros.cli import main as lirl  # noqa: E402
from lirl_ros.core import ObjectWorld, sample_demonstrations  # noqa: E402
from lirl_ros.nodes import convert, qos  # noqa: E402
from lirl_ros.nodes.learner import Learner  # noqa: E402
from lirl_ros.nodes.topics import DEMONSTRATIONS_TOPIC, WORLD_TOPIC  # noqa: E402


def call(node, client, request, timeout: float = 60.0):
    assert client.wait_for_service(timeout_sec=10.0), f"{client.srv_name} never appeared"
    future = client.call_async(request)
    assert wait_for(future.done, timeout), f"{client.srv_name} did not answer"
    return future.result()


def publish_problem(node, world: ObjectWorld, count: int) -> None:
    world_pub = node.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
    demo_pub = node.create_publisher(DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                                     qos.DEMONSTRATIONS_PUBLISHER)
    world_pub.publish(convert.world_to_msg(world))
    demos = sample_demonstrations(world.mdp, world.true_reward, count, 8, 1.0, rng=3)
    for i, demo in enumerate(demos):
        demo_pub.publish(convert.demonstration_to_msg(demo.states, demo.actions, 1.0,
                                                      world.world_id, "probe", i))


def test_refit_save_and_reset_from_a_client(rclpy_context, tmp_path, capsys):
    world = ObjectWorld.generate(8, 2, 1)
    learner = Learner(context=rclpy_context, parameter_overrides=[
        Parameter("options", value="scheme=single"), Parameter("refit_every_n", value=0),
        Parameter("refit_period", value=0.0), Parameter("save_root", value=str(tmp_path))])
    probe = rclpy.create_node("probe", context=rclpy_context)
    refit = probe.create_client(Trigger, "/learner/refit")
    save = probe.create_client(SaveReward, "/learner/save")
    reset = probe.create_client(Trigger, "/learner/reset")
    with Spinner(rclpy_context, learner, probe, threads=3):
        answer = call(probe, refit, Trigger.Request())
        assert not answer.success and "no world" in answer.message
        answer = call(probe, save, SaveReward.Request(path=str(tmp_path / "early")))
        assert not answer.success and "no reward yet" in answer.message
        publish_problem(probe, world, 12)
        assert wait_for(lambda: learner.core.state().n_demonstrations == 12, 15.0)
        answer = call(probe, refit, Trigger.Request())
        assert answer.success, answer.message
        assert "12 demonstrations" in answer.message and learner.last_report.ok
        learned_evd = learner.last_report.evd
        for path in ("/etc/lirl-saved", "../escaped", str(tmp_path.parent / "beside")):
            answer = call(probe, save, SaveReward.Request(path=path))  # outside save_root
            assert not answer.success and "not inside save_root" in answer.message, answer.message
        assert not (tmp_path.parent / "escaped").exists()
        assert not (tmp_path.parent / "beside").exists()
        out = tmp_path / "saved"
        answer = call(probe, save, SaveReward.Request(path="saved"))  # relative: under the root
        assert answer.success, answer.message
        assert str(out) in answer.message
        assert {p.rsplit("/", 1)[-1] for p in answer.files} == {
            "reward.npy", "variance.npy", "world.npz", "model.npz", "summary.json"}
        np.testing.assert_array_equal(np.load(out / "reward.npy"), learner.core.state().reward)
        answer = call(probe, save, SaveReward.Request(path=str(out)))  # never overwrites
        assert not answer.success and "not an empty directory" in answer.message
        answer = call(probe, reset, Trigger.Request())
        assert answer.success and "forgot 12" in answer.message
        assert learner.core.state().n_demonstrations == 0 and learner.core.state().reward is None
    capsys.readouterr()
    # what ~/save wrote is what `lirl evd` reads
    assert lirl(["evd", "--world", str(out / "world.npz"), "--reward",
                 str(out / "reward.npy")]) == 0
    assert float(capsys.readouterr().out) == pytest.approx(learned_evd, abs=1e-9)


def test_save_root_defaults_to_out_saved_resolved_at_start_up(rclpy_context, tmp_path,
                                                              monkeypatch):
    monkeypatch.chdir(tmp_path)
    learner = Learner(context=rclpy_context)
    monkeypatch.chdir("/")  # a later change of directory moves nothing
    assert learner.save_root == tmp_path.resolve() / "out" / "saved"
    learner.destroy_node()


def test_a_namespaced_learner_hears_only_its_namespace(rclpy_context):
    world = ObjectWorld.generate(8, 2, 2)
    here = Learner(context=rclpy_context, namespace="/robot1", parameter_overrides=[
        Parameter("refit_every_n", value=0), Parameter("refit_period", value=0.0)])
    probe = rclpy.create_node("probe", context=rclpy_context, namespace="/robot2")
    with Spinner(rclpy_context, here, probe, threads=2):
        publish_problem(probe, world, 5)  # into /robot2: not for /robot1's learner
        elsewhere = rclpy.create_node("probe1", context=rclpy_context, namespace="/robot1")
        assert not wait_for(lambda: here.core.state().world is not None, 2.0)
        publish_problem(elsewhere, world, 4)
        assert wait_for(lambda: here.core.state().n_demonstrations == 4, 15.0)
        names = dict(here.get_topic_names_and_types())
        assert "/robot1/lirl/status" in names and "/robot1/demonstrations" in names
        services = {name for name, _ in here.get_service_names_and_types()}
        assert {"/robot1/learner/refit", "/robot1/learner/save",
                "/robot1/learner/reset"} <= services


def test_a_saved_fit_warm_starts_lirl_fit(tmp_path, capsys):
    """What ~/save writes (model.npz) continues in `lirl fit --init`, checked for fit."""
    from lirl_ros.core import DemonstrationCounts, fit
    from lirl_ros.core.io import files as lio
    from lirl_ros.core.online.config import learner_config
    from lirl_ros.core.online.learner import OnlineLearner
    from lirl_ros.core.online.storage import load_fit, load_model, save_learner

    world = ObjectWorld.generate(8, 2, 1)
    learner = OnlineLearner(learner_config(options={"scheme": "single"}))
    learner.set_world(world)
    demos = sample_demonstrations(world.mdp, world.true_reward, 16, 8, 1.0, rng=3)
    for demo in demos:
        learner.add(demo.states, demo.actions, 1.0, world.world_id)
    assert learner.refit().report.ok
    files = save_learner(learner, tmp_path / "saved")
    assert tmp_path / "saved" / "model.npz" in files
    init = load_fit(tmp_path / "saved")
    assert load_model(tmp_path / "saved").feature_names == world.feature_names  # lirl apply
    np.testing.assert_array_equal(init.model.predict(world.feature_matrix), learner.state().reward)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, 5, 0.9)
    warm = fit("lirl", world.mdp, world.feature_matrix, counts, init=init, scheme="single")
    assert warm.info["warm_start"]
    lio.save_demonstrations(tmp_path / "demos.npz", demos)
    args = ["fit", "--world", str(tmp_path / "saved" / "world.npz"), "--demos",
            str(tmp_path / "demos.npz")]
    assert lirl([*args, "--option", "scheme=single", "--init", str(tmp_path / "saved"),
                 "--out", str(tmp_path / "r.npy")]) == 0
    assert lirl([*args, "--algorithm", "maxent", "--init", str(tmp_path / "saved"),
                 "--out", str(tmp_path / "m.npy")]) == 2
    assert "cannot start maxent" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_bytes(b"not a model")
    assert lirl([*args, "--init", str(tmp_path / "junk.npz"), "--out", str(tmp_path / "j.npy")]) == 2
    assert "not a model file" in capsys.readouterr().err


def test_a_burst_of_refit_calls_is_answered_every_one(rclpy_context, capsys):
    """50 concurrent ~/refit calls: each gets an answer (the waiting ones share a refit)."""
    world = ObjectWorld.generate(8, 2, 1)
    learner = Learner(context=rclpy_context, parameter_overrides=[
        Parameter("options", value="scheme=single"), Parameter("refit_every_n", value=0),
        Parameter("refit_period", value=0.0)])
    probe = rclpy.create_node("burst", context=rclpy_context)
    # the client's own response queue must hold the burst's answers too
    refit = probe.create_client(Trigger, "/learner/refit", qos_profile=QoSProfile(depth=100))
    with Spinner(rclpy_context, learner, probe, threads=4):
        publish_problem(probe, world, 12)
        assert wait_for(lambda: learner.core.state().n_demonstrations == 12, 15.0)
        assert refit.wait_for_service(timeout_sec=10.0)
        futures = [refit.call_async(Trigger.Request()) for _ in range(50)]
        assert wait_for(lambda: all(f.done() for f in futures), 60.0), (
            f"{sum(not f.done() for f in futures)} of 50 refit calls never answered")
        answers = [f.result() for f in futures]
        assert all(a.success for a in answers), {a.message for a in answers}
        assert learner.refits < 50  # coalesced: far fewer refits than calls
    capsys.readouterr()


def test_refit_calls_still_waiting_at_shutdown_are_answered(rclpy_context):
    """A ~/refit call whose refit never came is answered (False: shutting down), not left."""
    from rclpy.task import Future

    learner = Learner(context=rclpy_context)
    waiting, later = Future(), Future()
    with learner._done:  # a ticket no refit served yet, as a call waiting for its refit
        learner._refit_waiting += [(learner._requested + 1, waiting),
                                   (learner._requested + 2, later)]
    assert learner.stop_worker()
    assert waiting.done() and waiting.result() is False and later.result() is False
    assert learner._refit_waiting == []
    learner.destroy_node()
