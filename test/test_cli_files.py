"""`lirl world/demos/fit/evd`: the file round trip and every bad-file case, via the real CLI;
and how the CLI ends when a reader closes its stdout early."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

LIRL = [sys.executable, "-m", "lirl_ros"]
REPO = Path(__file__).resolve().parents[1]


def run(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*LIRL, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def world_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("files") / "world.npz"
    result = run(
        "world", "objectworld", "--size", "10", "--colors", "2", "--seed", "0", "--out", path
    )
    assert result.returncode == 0, result.stderr
    return path


@pytest.fixture(scope="module")
def demos_file(world_file: Path) -> Path:
    path = world_file.parent / "demos.npz"
    result = run(
        "demos",
        "--world",
        world_file,
        "--count",
        "40",
        "--length",
        "8",
        "--negative-fraction",
        "0.3",
        "--seed",
        "1",
        "--out",
        path,
    )
    assert result.returncode == 0, result.stderr
    return path


def test_round_trip_world_demos_fit_evd(world_file: Path, demos_file: Path, tmp_path: Path) -> None:
    demos = np.load(demos_file)
    assert demos["lengths"].sum() == demos["states"].size == 40 * 8
    assert np.sum(demos["proficiency"] == -1.0) == 12
    for algorithm in ("maxent", "lirl", "gpirl"):
        reward = tmp_path / f"{algorithm}.npy"
        options = ["--option", 'scheme="single"'] if algorithm != "maxent" else []
        fitted = run(
            "fit",
            "--world",
            world_file,
            "--demos",
            demos_file,
            "--algorithm",
            algorithm,
            *options,
            "--out",
            reward,
            "--json",
        )
        assert fitted.returncode == 0, fitted.stderr
        summary = json.loads(fitted.stdout)
        assert summary["demonstrations_used"] == (28 if algorithm != "lirl" else 40)
        scored = run("evd", "--world", world_file, "--reward", reward, "--json")
        assert scored.returncode == 0, scored.stderr
        evd = json.loads(scored.stdout)["evd"]
        assert np.isclose(evd, summary["evd"])
    truth = tmp_path / "truth.npy"
    np.save(truth, np.load(world_file)["true_reward"])
    assert abs(float(run("evd", "--world", world_file, "--reward", truth).stdout)) < 1e-9
    plain = run(
        "fit",
        "--world",
        world_file,
        "--demos",
        demos_file,
        "--algorithm",
        "gpirl",
        "--option",
        'scheme="single"',
        "--out",
        tmp_path / "g.npy",
    )
    assert "proficiency 1 only" in plain.stdout
    misspelt = run(
        "fit", "--world", world_file, "--demos", demos_file, "--option", "restart=0",
        "--out", tmp_path / "x.npy",
    )
    assert misspelt.returncode != 0 and "no option 'restart'" in misspelt.stderr
    assert not (tmp_path / "x.npy").exists()


def corrupt_world(world_file: Path, target: Path, **changes) -> Path:
    arrays = dict(np.load(world_file))
    for name, value in changes.items():
        if value is None:
            del arrays[name]
        else:
            arrays[name] = value
    np.savez(target, **arrays)
    return target


def world_cases(world_file: Path) -> dict[str, tuple[dict, str]]:
    arrays = np.load(world_file)
    probabilities = arrays["transition_probabilities"].copy()
    probabilities[3, 1, 0] += 0.2
    successors = arrays["transition_successors"].copy()
    successors[2, 2, 2] = 10_000
    features = arrays["features"].copy()
    features[5, 0] = np.nan
    return {
        "missing": ({"features": None}, "missing array(s) features"),
        "shape": (
            {"transition_probabilities": probabilities[:, :, :3]},
            "transition_probabilities has shape",
        ),
        "sum": ({"transition_probabilities": probabilities}, "state 3, action 1"),
        "range": (
            {"transition_successors": successors},
            "transition_successors has indices outside",
        ),
        "nan": ({"features": features}, "features contains NaN"),
        "features_rows": ({"features": features[:5]}, "features must have shape"),
        "discount": ({"discount": np.array(1.5)}, "discount must be"),
    }


@pytest.mark.parametrize(
    "case", ["missing", "shape", "sum", "range", "nan", "features_rows", "discount"]
)
def test_bad_world_files_name_the_array(
    case: str, world_file: Path, demos_file: Path, tmp_path: Path
) -> None:
    changes, message = world_cases(world_file)[case]
    bad = corrupt_world(world_file, tmp_path / "bad.npz", **changes)
    result = run(
        "fit",
        "--world",
        bad,
        "--demos",
        demos_file,
        "--algorithm",
        "maxent",
        "--out",
        tmp_path / "r.npy",
    )
    assert result.returncode == 2
    assert message in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def demo_cases(demos_file: Path) -> dict[str, tuple[dict, str]]:
    arrays = dict(np.load(demos_file))
    states = arrays["states"].copy()
    states[4] = 500
    actions = arrays["actions"].copy()
    actions[0] = 7
    proficiency = arrays["proficiency"].copy()
    proficiency[1] = 1.5
    nan_proficiency = arrays["proficiency"].copy()
    nan_proficiency[0] = np.nan
    return {
        "missing": ({"lengths": None}, "missing array(s) lengths"),
        "state_range": ({"states": states}, "states has indices outside"),
        "action_range": ({"actions": actions}, "actions has indices outside"),
        "proficiency_range": ({"proficiency": proficiency}, "proficiency must lie in [-1, 1]"),
        "proficiency_nan": ({"proficiency": nan_proficiency}, "proficiency contains NaN"),
        "lengths_sum": ({"lengths": arrays["lengths"] + 1}, "lengths sum to"),
        "unequal": ({"actions": arrays["actions"][:-3]}, "differ"),
        "count": ({"proficiency": arrays["proficiency"][:-1]}, "one per demonstration"),
    }


@pytest.mark.parametrize(
    "case",
    [
        "missing",
        "state_range",
        "action_range",
        "proficiency_range",
        "proficiency_nan",
        "lengths_sum",
        "unequal",
        "count",
    ],
)
def test_bad_demo_files_name_the_array(
    case: str, world_file: Path, demos_file: Path, tmp_path: Path
) -> None:
    changes, message = demo_cases(demos_file)[case]
    bad = corrupt_world(demos_file, tmp_path / "bad_demos.npz", **changes)
    result = run(
        "fit",
        "--world",
        world_file,
        "--demos",
        bad,
        "--algorithm",
        "maxent",
        "--out",
        tmp_path / "r.npy",
    )
    assert result.returncode == 2
    assert message in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def test_bad_reward_and_unreadable_files(world_file: Path, tmp_path: Path) -> None:
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros(7))
    result = run("evd", "--world", world_file, "--reward", wrong)
    assert result.returncode == 2 and "reward must have shape (100,)" in result.stderr
    nan = tmp_path / "nan.npy"
    np.save(nan, np.full(100, np.nan))
    assert "NaN" in run("evd", "--world", world_file, "--reward", nan).stderr
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip archive")
    result = run("evd", "--world", garbage, "--reward", wrong)
    assert result.returncode == 2 and "cannot read as .npz" in result.stderr
    single_array = tmp_path / "single.npz"
    with single_array.open("wb") as handle:
        np.save(handle, np.zeros(3))  # an .npy payload under an .npz name
    result = run("evd", "--world", single_array, "--reward", wrong)
    assert result.returncode == 2 and "not an .npz archive" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr
    missing = run("evd", "--world", tmp_path / "nope.npz", "--reward", wrong)
    assert missing.returncode == 2 and "no such file" in missing.stderr
    no_truth = corrupt_world(world_file, tmp_path / "no_truth.npz", true_reward=None)
    result = run("evd", "--world", no_truth, "--reward", wrong)
    assert result.returncode == 2 and "true_reward" in result.stderr


def test_a_stdout_closed_early_ends_quietly_with_the_sigpipe_status() -> None:
    """`lirl bag info BAG | head -3`: the reader has gone when lirl writes (here before it
    starts, so the write always fails). No BrokenPipeError traceback, nothing on stderr, and
    the status a shell gives a process ended by SIGPIPE."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        result = subprocess.run([*LIRL, "bag", "info", str(REPO / "bags" / "sample_session")],
                                stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write_end)
    assert result.stderr == ""
    assert result.returncode == 128 + signal.SIGPIPE
