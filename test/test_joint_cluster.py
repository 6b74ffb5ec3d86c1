"""A joint fit's per-world likelihood terms on a Dask cluster (runs.cluster, `lirl replay
--offline --cluster`), on a LocalCluster the tests start (two worker processes; scheduler,
workers and their HTTP endpoints on 127.0.0.1): LIRL's and MaxEnt's objective and gradient
equal the local union's to rounding, blocks stay on the worker they were built on, a worker
killed between evaluations and a restarted cluster cost no evaluation its value, and the CLI
runs a joint replay of two maps on the cluster with the same fit as here, to rounding."""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed", reason="needs dask (scripts/bootstrap.sh)")

from joint_worlds import joint_problem  # noqa: E402

from lirl_ros.core.algorithms import maxent  # noqa: E402
from lirl_ros.core.algorithms.lirl import LIRLObjective  # noqa: E402
from lirl_ros.core.engine.goals import DemonstratorOptions, goal_likelihood_for  # noqa: E402
from lirl_ros.core.engine.likelihood import pseudo_start  # noqa: E402
from lirl_ros.core.engine.mdp import WarmSoftSolver  # noqa: E402
from lirl_ros.core.worlds.mapgen import generate_map  # noqa: E402
from lirl_ros.core.worlds.union import WorldUnion  # noqa: E402
from lirl_ros.runs import cluster as dask_terms  # noqa: E402
from lirl_ros.runs import table2  # noqa: E402

TIGHT = 1e-12  # soft solves to rounding: the union and its worlds stop at one fixed point


@pytest.fixture(scope="module")
def scheduler():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        yield cluster


@pytest.fixture()
def client(scheduler):
    client = dask_terms.connect(scheduler.scheduler_address)
    yield client
    client.close()


@pytest.fixture(scope="module")
def problem():
    """Four small terrain maps of other sizes and motion noise, their drives, their union."""
    return joint_problem(4, 5)


def _objective(union: WorldUnion, counts, model: str) -> LIRLObjective:
    return LIRLObjective(union.mdp, union.feature_matrix, counts,
                         np.arange(0, union.n_states, 7), solver_tol=TIGHT,
                         demonstrator=DemonstratorOptions(demonstrator_model=model))


def _assert_same(got: tuple, expected: tuple) -> None:
    assert got[0] == pytest.approx(expected[0], rel=1e-10)
    scale = np.abs(expected[1]).max()
    np.testing.assert_allclose(got[1], expected[1], rtol=1e-10, atol=1e-10 * scale)


@pytest.mark.parametrize("model", ["auto", "wandering"])
def test_lirl_on_the_cluster_is_the_local_objective(problem, client, model):
    union, counts = problem
    here = _objective(union, counts, model)
    with dask_terms.on_cluster(union, client) as split:
        there = _objective(union, counts, model)
        assert there.blocks is not None
        (placed,) = split.runner.placed.values()
        assert len(set(placed.workers)) == 2  # the worlds spread over both workers
        rng = np.random.default_rng(5)
        for _ in range(3):  # later evaluations start warm, on the workers that hold them
            params = here.initial_params(rng.uniform(-1.0, 1.0, here.n_inducing))
            _assert_same(there.evaluate(params)[:2], here.evaluate(params)[:2])
        held = client.who_has(placed.futures)
        assert [held[f.key] for f in placed.futures] == [(w,) for w in placed.workers]
    assert all(f.cancelled() for f in placed.futures)  # released on the way out


@pytest.mark.parametrize("model", ["auto", "wandering"])
def test_maxent_on_the_cluster_is_the_local_objective(problem, client, model):
    union, counts = problem
    positive = counts.subset(lambda level: level > 0)
    state_action = positive.state_action.sum(axis=0)
    mdp, design = union.mdp, np.column_stack([union.feature_matrix, np.ones(union.n_states)])
    goals = goal_likelihood_for(mdp, positive, DemonstratorOptions(demonstrator_model=model),
                                merge=True)
    params = np.random.default_rng(2).normal(scale=0.3, size=design.shape[1])
    expected = maxent.objective(params, mdp, design, state_action,
                                solver=WarmSoftSolver(mdp, TIGHT),
                                start=pseudo_start(mdp, state_action), goals=goals)
    with dask_terms.on_cluster(union, client) as split:
        terms = split.terms(state_action[None],
                            None if goals is None else [np.concatenate(positive.routes)])
        got = maxent.objective(params, mdp, design, state_action,
                               solver=WarmSoftSolver(mdp, TIGHT), split=terms)
    _assert_same(got, expected)


def test_a_lost_worker_is_recomputed(problem, scheduler, client):
    union, counts = problem
    here = _objective(union, counts, "wandering")
    rng = np.random.default_rng(8)
    points = [here.initial_params(rng.uniform(-1.0, 1.0, here.n_inducing)) for _ in range(3)]
    with dask_terms.on_cluster(union, client) as split:
        there = _objective(union, counts, "wandering")
        _assert_same(there.evaluate(points[0])[:2], here.evaluate(points[0])[:2])
        (placed,) = split.runner.placed.values()
        victim = placed.workers[0]
        lost = [k for k, w in enumerate(placed.workers) if w == victim]
        pid = client.run(os.getpid, workers=[victim])[victim]
        os.kill(pid, signal.SIGKILL)  # killed, not retired: what it held is gone with it
        _assert_same(there.evaluate(points[1])[:2], here.evaluate(points[1])[:2])
        held = client.who_has(placed.futures)
        assert all(victim not in held[placed.futures[k].key] for k in lost)
        # every block lost at once (a restarted cluster cancels every future): built again
        # here from the specs this process keeps
        client.restart()
        _assert_same(there.evaluate(points[2])[:2], here.evaluate(points[2])[:2])
        assert placed.rebuilt == len(union.worlds)


def test_an_unreachable_scheduler_and_one_without_workers_are_named(monkeypatch):
    monkeypatch.setattr(table2, "CLUSTER_TIMEOUT", 1.0)
    with pytest.raises(table2.ClusterError, match="cannot reach .* at tcp://127.0.0.1:9"):
        dask_terms.connect("tcp://127.0.0.1:9")
    with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp", host="127.0.0.1",
                                  dashboard_address="127.0.0.1:0") as empty:
        address = empty.scheduler_address
        with pytest.raises(table2.ClusterError, match=f"at {address} has no worker"):
            dask_terms.connect(address)


def test_the_joint_replay_runs_on_the_cluster(tmp_path: Path, scheduler, capsys):
    pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")
    from test_joint_replay import REPLAY, write_bag

    from lirl_ros.cli import main as lirl
    from lirl_ros.core.worlds.mapinput import quantised

    worlds = [quantised(generate_map(16, 16, seed=s, kind="terrain", resolution=0.2))
              for s in (11, 12)]
    bags = [write_bag(tmp_path / f"bag{k}", [w]) for k, w in enumerate(worlds)]
    address = scheduler.scheduler_address
    runs = {}
    for name, extra in (("here", []), ("there", ["--cluster", address])):
        out = tmp_path / name
        code = lirl(["replay", *map(str, bags), *REPLAY, "--no-progress", "--out", str(out),
                     *extra])
        captured = capsys.readouterr()
        assert code == 0, captured.err
        runs[name] = json.loads((out / "summary.json").read_text())
        runs[name]["rewards"] = [np.load(out / f"world-{k + 1}" / "reward.npy") for k in (0, 1)]
        runs[name]["out"] = captured.out
    assert f"on the Dask cluster at {address}" in runs["there"]["out"]
    assert runs["there"]["cluster"] == address and runs["here"]["cluster"] is None
    # here the fit goes world by world too: the same arithmetic, the same fit to rounding
    assert runs["there"]["objective"] == pytest.approx(runs["here"]["objective"], rel=1e-12)
    for mine, theirs in zip(runs["there"]["rewards"], runs["here"]["rewards"]):
        np.testing.assert_allclose(mine, theirs, rtol=1e-10, atol=1e-10 * np.abs(theirs).max())
    for entry in runs["there"]["worlds"]:
        assert entry["evd"] < 0.5 * entry["zero_reward_evd"], entry
    # an algorithm that solves the whole union says so instead of claiming the cluster
    out = tmp_path / "al"
    assert lirl(["replay", *map(str, bags), *REPLAY[:-3], "--no-plot", "--algorithm", "al",
                 "--no-progress", "--out", str(out), "--cluster", address]) == 0
    said = capsys.readouterr().out
    assert "al solves the whole union" in said and "on the Dask cluster" not in said
    assert json.loads((out / "summary.json").read_text())["cluster"] is None


def test_the_cli_names_an_unreachable_cluster_and_refuses_what_is_no_joint_fit(tmp_path, capsys, monkeypatch):
    pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")
    from test_joint_replay import REPLAY, write_bag

    from lirl_ros.cli import main as lirl

    monkeypatch.setattr(table2, "CLUSTER_TIMEOUT", 1.0)
    world = generate_map(12, 12, seed=3, kind="terrain", resolution=0.2)
    bags = [write_bag(tmp_path / f"bag{k}", [world]) for k in (0, 1)]
    code = lirl(["replay", *map(str, bags), *REPLAY, "--out", str(tmp_path / "o"),
                 "--cluster", "tcp://127.0.0.1:9"])
    assert code == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
    assert not (tmp_path / "o" / "summary.json").exists()
    code = lirl(["replay", str(bags[0]), *REPLAY, "--out", str(tmp_path / "one"),
                 "--cluster", "tcp://127.0.0.1:9"])
    assert code == 2
    assert "give several bags or --joint" in capsys.readouterr().err
    assert lirl(["replay", str(bags[0]), "--cluster", "tcp://127.0.0.1:9"]) == 2  # over DDS
    assert "replay --offline only" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    assert lirl(["replay", *map(str, bags), *REPLAY, "--out", str(tmp_path / "o"),
                 "--cluster", "tcp://127.0.0.1:9"]) == 2
    assert "pip install dask distributed" in capsys.readouterr().err
