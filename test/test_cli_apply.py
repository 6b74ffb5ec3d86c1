"""`lirl apply MODEL.npz --world WORLD.npz --out DIR` via the real CLI: the training world gets
the fit's reward back, another world its reward, variance and cost map in its geometry; bad
models and worlds exit 2 with one line naming what is wrong."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lirl_ros.core.worlds import mapio

LIRL = [sys.executable, "-m", "lirl_ros"]


def run(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*LIRL, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A terrain map at 0.25 m, drives on it and a LIRL fit saved with --model."""
    d = tmp_path_factory.mktemp("apply")
    steps = [("world", "mapgen", "--kind", "terrain", "--width", "20", "--height", "20",
              "--seed", "2", "--resolution", "0.25", "--out", d / "world.npz"),
             ("demos", "--world", d / "world.npz", "--count", "32", "--length", "12",
              "--negative-fraction", "0.25", "--out", d / "demos.npz"),
             ("fit", "--world", d / "world.npz", "--demos", d / "demos.npz", "--option",
              "scheme=single", "--out", d / "reward.npy", "--model", d / "model.npz")]
    for step in steps:
        result = run(*step)
        assert result.returncode == 0, result.stderr
    return d


def test_apply_on_the_training_world_and_on_another(fitted: Path, tmp_path: Path):
    out = tmp_path / "same"
    result = run("apply", fitted / "model.npz", "--world", fitted / "world.npz", "--out", out)
    assert result.returncode == 0, result.stderr
    assert "lie far from every inducing point" in result.stdout
    np.testing.assert_allclose(np.load(out / "reward.npy"), np.load(fitted / "reward.npy"),
                               rtol=1e-12, atol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["algorithm"] == "lirl" and 0.0 <= summary["far_share"] <= 1.0
    assert list(summary["features"]) == list(np.load(fitted / "world.npz")["feature_names"])
    # the cost map's free space is the fit's: rewards at or above the model's free_reward
    with np.load(fitted / "model.npz") as data:
        free_reward = float(data["free_reward"])
    reward, blocked = np.load(out / "reward.npy"), np.load(fitted / "world.npz")["blocked"]
    costs = mapio.read_map(out / "costmap.yaml").occupancy
    assert np.array_equal(costs, mapio.cost_from_reward(reward, blocked, free_reward))
    assert not np.array_equal(costs, mapio.cost_from_reward(reward, blocked))  # not the best's
    exported = tmp_path / "exported"
    assert run("export", fitted / "reward.npy", "--world", fitted / "world.npz", "--out",
               exported, "--free-reward", repr(free_reward)).returncode == 0
    assert np.array_equal(mapio.read_map(exported / "lirl_cost.yaml").occupancy, costs)
    for bad in ("nan", "-inf"):
        refused = run("export", fitted / "reward.npy", "--world", fitted / "world.npz", "--out",
                      tmp_path / f"refused-{bad}", f"--free-reward={bad}")
        assert refused.returncode == 2 and "free_reward must be finite" in refused.stderr
    # Another map (rooms, 0.1 m, 30 x 24 cells): its own geometry, every feature found (its
    # roughness is known everywhere: no "roughness unknown" column, which is 0 there).
    other = tmp_path / "rooms.npz"
    assert run("world", "mapgen", "--kind", "rooms", "--width", "30", "--height", "24",
               "--out", other).returncode == 0
    moved = run("apply", fitted, "--world", other, "--out", tmp_path / "rooms")
    assert moved.returncode == 0, moved.stderr
    assert np.load(tmp_path / "rooms" / "variance.npy").shape == (30 * 24,)
    cost = mapio.read_map(tmp_path / "rooms" / "costmap.yaml")
    assert (cost.geometry.width, cost.geometry.height, cost.geometry.resolution) == (30, 24, 0.1)
    blocked = np.load(other)["blocked"]
    assert np.all(cost.occupancy[blocked] == 100) and cost.occupancy[~blocked].max() <= 99


def test_bad_models_and_worlds_exit_2(fitted: Path, tmp_path: Path):
    with np.load(fitted / "model.npz") as data:
        arrays = {name: data[name] for name in data.files}
    np.savez(tmp_path / "nan.npz", **{**arrays, "theta": np.full_like(arrays["theta"], np.nan)})
    np.savez(tmp_path / "short.npz", **{**arrays, "u": arrays["u"][:-1]})
    (tmp_path / "model.pkl").write_bytes(pickle.dumps({"theta": [1.0]}))
    assert run("world", "objectworld", "--size", "8", "--out",
               tmp_path / "objects.npz").returncode == 0
    world = fitted / "world.npz"
    with np.load(world) as data:
        twice = {name: data[name] for name in data.files}
    twice["feature_names"] = twice["feature_names"].copy()
    twice["feature_names"][2] = twice["feature_names"][0]
    np.savez(tmp_path / "twice.npz", **twice)
    cases = [
        (tmp_path / "nan.npz", world, "nan.npz: theta contains NaN"),
        (tmp_path / "short.npz", world, "short.npz: u has shape"),
        (tmp_path / "model.pkl", world, "model.pkl: not a model file (pickled data"),
        (tmp_path / "none.npz", world, "none.npz: no such model file"),
        (fitted / "model.npz", tmp_path / "objects.npz",
         "objects.npz lacks feature 'roughness' that"),
        (fitted / "model.npz", tmp_path / "twice.npz",
         "twice.npz has feature 'roughness' more than once"),
    ]
    for model, on, message in cases:
        result = run("apply", model, "--world", on, "--out", tmp_path / "out")
        assert result.returncode == 2, (model, result.stdout, result.stderr)
        assert message in result.stderr and "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1


def test_apply_on_a_pooled_world_predicts_or_draws_its_map_cells(fitted: Path, tmp_path: Path):
    """A world on 0.25 m learning cells pooled from a 5 cm map: by default each map cell's cost
    comes from the model at its own features; --map-cells drawn paints its learning cell's."""
    from lirl_ros.core.io import files as lio
    from lirl_ros.core.worlds.mapgen import generate_map
    from lirl_ros.core.worlds.mapworld import pooled_map_world

    fine = generate_map(100, 80, 5, "terrain", resolution=0.05)
    pooled = pooled_map_world(fine.geometry, fine.occupancy, fine.layers, 0.25)
    lio.save_world(tmp_path / "pooled.npz", lio.world_arrays(pooled))
    costs = {}
    for how in ("predicted", "drawn"):
        out = tmp_path / how
        args = ["apply", fitted, "--world", tmp_path / "pooled.npz", "--out", out]
        result = run(*args, *(["--map-cells", how] if how == "drawn" else []))
        assert result.returncode == 0, result.stderr
        assert json.loads((out / "summary.json").read_text())["cost_map_cells"] == how
        cost = mapio.read_map(out / "costmap.yaml")
        assert (cost.geometry.width, cost.geometry.height) == (100, 80)
        costs[how] = cost.occupancy
    assert np.array_equal(costs["predicted"] == 100, costs["drawn"] == 100)  # same walls
    assert not np.array_equal(costs["predicted"], costs["drawn"])
    # Drawn: every free map cell of one learning cell has that cell's cost (5 x 5 blocks).
    blocks = costs["drawn"].reshape(16, 5, 20, 5)
    free_blocks = (blocks < 100).all(axis=(1, 3))
    assert np.all(blocks.min(axis=(1, 3))[free_blocks] == blocks.max(axis=(1, 3))[free_blocks])
