"""`lirl world map`, `lirl world mapgen`, `lirl export`, and fit/evd on a map WORLD.npz, via the
real CLI; bad inputs exit 2 with one line naming the file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lirl_ros.core.io import files as lio
from lirl_ros.core.worlds import mapio

LIRL = [sys.executable, "-m", "lirl_ros"]


def run(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*LIRL, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def map_world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("map") / "world.npz"
    result = run("world", "mapgen", "--kind", "rooms", "--width", "24", "--height", "20",
                 "--seed", "1", "--out", path)
    assert result.returncode == 0, result.stderr
    assert "24x20 map" in result.stdout and "true reward included" in result.stdout
    return path


def test_mapgen_fit_evd_export(map_world: Path, tmp_path: Path):
    world = lio.load_world(map_world, need_true_reward=True)
    assert world.geometry.width == 24 and world.blocked is not None
    demos = tmp_path / "demos.npz"
    result = run("demos", "--world", map_world, "--count", "48", "--length", "10",
                 "--out", demos)
    assert result.returncode == 0, result.stderr
    states = np.load(demos)["states"]
    starts = states[np.concatenate([[0], np.cumsum(np.load(demos)["lengths"])[:-1]])]
    assert not world.blocked[starts].any()  # demonstrations start on free cells
    reward = tmp_path / "reward.npy"
    fitted = run("fit", "--world", map_world, "--demos", demos, "--option", 'scheme="single"',
                 "--out", reward, "--json")
    assert fitted.returncode == 0, fitted.stderr
    summary = json.loads(fitted.stdout)
    scored = run("evd", "--world", map_world, "--reward", reward, "--json")
    assert scored.returncode == 0, scored.stderr
    assert np.isclose(json.loads(scored.stdout)["evd"], summary["evd"])
    zero = tmp_path / "zero.npy"
    np.save(zero, np.zeros(world.n_states))
    assert summary["evd"] < float(run("evd", "--world", map_world, "--reward", zero).stdout)
    exported = run("export", reward, "--world", map_world, "--out", tmp_path / "nav2",
                   "--name", "cost")
    assert exported.returncode == 0, exported.stderr
    read = mapio.read_map(tmp_path / "nav2" / "cost.yaml")
    assert read.geometry == world.geometry
    assert np.all(read.occupancy[world.blocked] == 100)


def test_world_map_from_files(tmp_path: Path):
    pixels = np.full((6, 8), 254, dtype=np.uint8)
    pixels[2:4, 3] = 0
    mapio.write_pgm(tmp_path / "map.pgm", pixels)
    (tmp_path / "map.yaml").write_text(
        "image: map.pgm\nmode: trinary\nresolution: 0.5\norigin: [1.0, -2.0, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    mapio.write_pgm(tmp_path / "rough.pgm", np.tile(np.arange(8, dtype=np.uint8) * 30, (6, 1)))
    out = tmp_path / "world.npz"
    result = run("world", "map", "--map", tmp_path / "map.yaml", "--layer",
                 f"roughness={tmp_path / 'rough.pgm'}", "--distance-bins", "3",
                 "--determinism", "0.8", "--out", out)
    assert result.returncode == 0, result.stderr
    world = lio.load_world(out)
    assert world.geometry.origin == (1.0, -2.0, 0.0) and world.geometry.resolution == 0.5
    assert int(world.blocked.sum()) == 2
    assert world.feature_names[0] == "roughness" and len(world.feature_names) == 5
    assert np.isclose(world.mdp.probabilities[0, 1, 1], 0.8)
    # No truth: fit works, evd and demos say what is missing.
    reward = tmp_path / "r.npy"
    np.save(reward, np.zeros(48))
    missing = run("evd", "--world", out, "--reward", reward)
    assert missing.returncode == 2 and "true_reward" in missing.stderr


def test_world_map_on_coarser_learning_cells_exports_in_the_maps_geometry(tmp_path: Path):
    pixels = np.full((40, 60), 254, dtype=np.uint8)  # 3 m x 2 m at 5 cm
    pixels[:30, 27] = 0  # a wall one map cell (5 cm) thick: grid rows 10-39, open below
    mapio.write_pgm(tmp_path / "map.pgm", pixels)
    (tmp_path / "map.yaml").write_text(
        "image: map.pgm\nmode: trinary\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    out = tmp_path / "world.npz"
    result = run("world", "map", "--map", tmp_path / "map.yaml", "--cell-size", "0.25",
                 "--out", out)
    assert result.returncode == 0, result.stderr
    world = lio.load_world(out)
    assert (world.geometry.width, world.geometry.height) == (12, 8)
    assert world.geometry.resolution == pytest.approx(0.25)
    wall = world.blocked.reshape(8, 12)[:, 5]  # map column 27 lies in learning column 5
    assert wall[2:].all() and not wall[:2].any()  # the thin wall stays a wall
    reward = tmp_path / "r.npy"
    np.save(reward, np.linspace(-1.0, 1.0, world.n_states))
    exported = run("export", reward, "--world", out, "--out", tmp_path / "nav2")
    assert exported.returncode == 0, exported.stderr
    read = mapio.read_map(tmp_path / "nav2" / "lirl_cost.yaml")
    assert read.geometry.width == 60 and read.geometry.height == 40
    assert read.geometry.resolution == 0.05 and read.geometry.origin == (-1.0, 2.0, 0.0)
    cost = read.occupancy.reshape(40, 60)
    assert (cost[10:, 27] == 100).all() and (cost[10:, 26] < 100).all()  # only the map's wall
    # each map cell carries its learning cell's cost: the first 5 x 5 block is one value
    assert len(np.unique(cost[:5, :5])) == 1 and cost[0, 0] != cost[0, 5]
    refused = run("world", "map", "--map", tmp_path / "map.yaml", "--cell-size", "0.12",
                  "--out", tmp_path / "bad.npz")
    assert refused.returncode == 2 and "whole multiple" in refused.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["world", "map", "--map", "{d}/nothing.yaml"], "nothing.yaml: no such file"),
        (["world", "map", "--map", "{d}/map.yaml", "--layer", "bad"], "expected NAME=IMAGE"),
        (["world", "map", "--map", "{d}/map.yaml", "--layer", "a={d}/none.pgm"],
         "none.pgm: no such image file"),
        (["world", "map", "--map", "{d}/broken.yaml"], "broken.yaml: missing key(s) origin"),
        (["world", "mapgen", "--width", "3"], "at least 8x8"),
        (["export", "{d}/short.npy", "--world", "{world}"], "reward must have shape"),
        (["export", "{d}/none.npy", "--world", "{world}"], "none.npy: no such file"),
    ],
)
def test_bad_inputs_exit_2(tmp_path: Path, map_world: Path, args: list[str], message: str):
    mapio.write_pgm(tmp_path / "map.pgm", np.full((2, 2), 254, dtype=np.uint8))
    (tmp_path / "map.yaml").write_text(
        "image: map.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.2\n"
    )
    (tmp_path / "broken.yaml").write_text("image: map.pgm\nresolution: 1\nnegate: 0\n"
                                          "occupied_thresh: 0.65\nfree_thresh: 0.2\n")
    np.save(tmp_path / "short.npy", np.zeros(3))
    filled = [a.format(d=tmp_path, world=map_world) for a in args]
    if filled[0] == "export":
        filled += ["--out", str(tmp_path / "out")]
    else:
        filled += ["--out", str(tmp_path / "w.npz")]
    result = run(*filled)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert message in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
