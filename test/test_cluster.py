"""`lirl bench table2 --cluster`: the sweep on a Dask distributed cluster the test starts itself
(two worker processes; scheduler, workers and their HTTP endpoints on 127.0.0.1): the same CSV, the
same numbers as here, and a rerun skips what is done."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from lirl_ros.cli import main as lirl
from lirl_ros.runs import table2

ARGS = ["bench", "table2", "--rows", "gpirl", "--sizes", "10", "--runs", "2"]


@pytest.fixture(scope="module")
def scheduler_address() -> str:
    distributed = pytest.importorskip("distributed", reason="needs dask (scripts/bootstrap.sh)")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        yield address


def test_sweep_on_a_cluster_is_resumable(scheduler_address: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture) -> None:
    out = ["--out", str(tmp_path), "--cluster", scheduler_address]
    assert lirl([*ARGS, *out]) == 0
    captured = capsys.readouterr()
    assert "2 runs for these rows" in captured.out
    assert "2/2" in captured.err  # the same progress bar
    records = table2.read_results(tmp_path / "table2.csv")
    assert sorted((r["row"], int(r["sample_size"]), int(r["seed"])) for r in records) == [
        ("gpirl", 10, 0), ("gpirl", 10, 1)]
    # the cluster ran the very job this process runs: the same fit, the same EVD
    here = table2.run_one(table2.Row("gpirl"), 10, 0, max(table2.SAMPLE_SIZES), {})
    seed0 = next(r for r in records if int(r["seed"]) == 0)
    assert float(seed0["evd"]) == pytest.approx(here["evd"], rel=1e-9)
    assert (tmp_path / "table2.md").is_file() and (tmp_path / "figure3.png").is_file()

    # resume: a rerun finds both runs in the CSV and submits nothing
    before = (tmp_path / "table2.csv").read_text()
    assert lirl([*ARGS, *out]) == 0
    assert "2 runs for these rows" in capsys.readouterr().out
    assert (tmp_path / "table2.csv").read_text() == before
    # one more world: only that one runs
    assert lirl([*ARGS[:-1], "3", *out]) == 0
    seeds = [int(r["seed"]) for r in table2.read_results(tmp_path / "table2.csv")]
    assert sorted(seeds) == [0, 1, 2] and seeds[:2] != [2, 2]


def test_completed_yields_every_job_on_each_engine(scheduler_address: str) -> None:
    jobs = [(table2.Row("maxent"), 10, seed, 10, {"maxent": {"max_iterations": 5}}) for seed in (0, 1)]
    results = {}
    for engine in ({"workers": 1}, {"workers": 2}, {"cluster": scheduler_address}):
        records = list(table2.completed(table2._job, jobs, **engine))
        results[str(engine)] = sorted((r["seed"], r["evd"]) for r in records)
    assert len({str(v) for v in results.values()}) == 1, results


def test_an_unreachable_scheduler_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("distributed", reason="needs dask (scripts/bootstrap.sh)")
    monkeypatch.setattr(table2, "CLUSTER_TIMEOUT", 1.0)
    code = lirl([*ARGS, "--out", str(tmp_path), "--cluster", "tcp://127.0.0.1:9"])
    assert code == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err


def test_without_dask_the_command_says_what_to_install(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    code = lirl([*ARGS, "--out", str(tmp_path), "--cluster", "tcp://127.0.0.1:8786"])
    assert code == 2
    assert "pip install dask distributed" in capsys.readouterr().err
    assert not (tmp_path / "table2.csv").exists()  # refused before any work
