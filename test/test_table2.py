"""`lirl bench table2`'s sweep: runs land in the CSV, a rerun skips them, table and plot follow."""

from __future__ import annotations

from pathlib import Path

import pytest

from lirl_ros.runs import table2


def test_parse_rows() -> None:
    rows = table2.parse_rows(["lirl:0.3", "gpirl", "sal"])
    assert [row.key for row in rows] == ["lirl:0.3", "gpirl", "sal:0.3"]
    assert rows[0].label == "LIRL (30%)" and rows[0].split(20) == (14, 6)
    assert rows[1].split(20) == (20, 0)  # positive-only methods get N positives
    with pytest.raises(ValueError):
        table2.parse_rows(["gpirl:0.3"])


def test_sweep_is_resumable_and_summarised(tmp_path: Path) -> None:
    csv_path = tmp_path / "table2.csv"
    rows = table2.parse_rows(["maxent", "sal:0.5"])
    first = table2.run_sweep(rows, [10], [0], csv_path, workers=1)
    assert {(r["row"], r["sample_size"], r["seed"]) for r in first} == {
        ("maxent", 10, 0),
        ("sal:0.5", 10, 0),
    }
    sal = next(r for r in first if r["row"] == "sal:0.5")
    assert (sal["positives"], sal["negatives"]) == (5, 5)
    assert all(r["evd"] > 0 for r in first)
    assert table2.run_sweep(rows, [10], [0], csv_path, workers=1) == []  # nothing left to do
    records = table2.read_results(csv_path)
    assert len(records) == 2
    text = table2.write_markdown(records, tmp_path / "table2.md")
    assert "| MaxEnt | " in text and "(18.33)" in text and "(32.49)" in text
    table2.plot_figure3(records, tmp_path / "figure3.png")
    assert (tmp_path / "figure3.png").stat().st_size > 1000


def test_cli_runs_held_out_worlds(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """--first-seed picks the worlds (e.g. ones held out of the published table)."""
    from lirl_ros.cli import main as lirl

    args = ["bench", "table2", "--rows", "maxent", "--sizes", "10", "--runs", "1"]
    assert lirl([*args, "--first-seed", "3", "--workers", "1", "--out", str(tmp_path)]) == 0
    assert [int(r["seed"]) for r in table2.read_results(tmp_path / "table2.csv")] == [3]
    assert "1 runs for these rows" in capsys.readouterr().out
    assert lirl([*args, "--first-seed", "-1", "--out", str(tmp_path)]) == 2
    assert "--first-seed must be non-negative" in capsys.readouterr().err
