"""Issue 13, item 11: hostile or careless files, paths and ROS arguments end in one clean line
(exit 2), never a traceback, and nothing large is decompressed before its shape is checked."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from lirl_ros.cli import main as lirl
from lirl_ros.core.io import files as lio
from lirl_ros.core.worlds.limits import MAX_GRID_CELLS
from lirl_ros.core.worlds.objectworld import ObjectWorld

ENV = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def npy_header(shape: tuple[int, ...], descr: str = "<f8") -> bytes:
    """A version 1.0 .npy header declaring `shape`, without any data."""
    stream = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        stream, {"descr": descr, "fortran_order": False, "shape": shape}
    )
    return stream.getvalue()


def npy(array: np.ndarray) -> bytes:
    stream = io.BytesIO()
    np.save(stream, array)
    return stream.getvalue()


@pytest.fixture(scope="module")
def arrays() -> dict[str, np.ndarray]:
    return lio.world_arrays(ObjectWorld.generate(6, 2, seed=0), "binary")


def write_npz(path: Path, members: dict[str, bytes], deflate: bool = False) -> Path:
    method = zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", method) as archive:
        for name, data in members.items():
            archive.writestr(f"{name}.npy", data)
    return path


def cli(capsys: pytest.CaptureFixture, *args: object) -> tuple[int, str]:
    code = lirl([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, err


def test_reward_npy_declaring_2_to_the_40_elements_is_refused_by_its_header(tmp_path, arrays):
    reward = tmp_path / "reward.npy"
    reward.write_bytes(npy_header((2**40,)) + b"\0" * 800)
    with pytest.raises(lio.FileFormatError, match=r"reward must have shape \(36,\)"):
        lio.load_reward(reward, 36)
    reward.write_bytes(npy_header((36,)) + b"\0" * 8)  # the right shape, too few bytes
    with pytest.raises(lio.FileFormatError, match="declares shape"):
        lio.load_reward(reward, 36)


def test_world_member_declaring_2_to_the_40_elements(tmp_path, arrays):
    members = {name: npy(value) for name, value in arrays.items()}
    members["features"] = npy_header((2**40, 4)) + b"\0" * 64
    path = write_npz(tmp_path / "world.npz", members)
    with pytest.raises(lio.FileFormatError, match="declares shape"):
        lio.load_world(path)


def test_successors_without_successors_is_a_clean_error(tmp_path, arrays, capsys):
    changed = dict(arrays)
    n_states, n_actions, _ = arrays["transition_successors"].shape
    changed["transition_successors"] = np.zeros((n_states, n_actions, 0), dtype=np.int64)
    changed["transition_probabilities"] = np.zeros((n_states, n_actions, 0))
    path = tmp_path / "world.npz"
    np.savez(path, **changed)
    with pytest.raises(lio.FileFormatError, match="no states, actions or successors"):
        lio.load_world(path)
    reward = tmp_path / "r.npy"
    np.save(reward, np.zeros(n_states))
    code, err = cli(capsys, "evd", "--world", path, "--reward", reward)
    assert code == 2 and "no states, actions or successors" in err


def test_lengths_whose_sum_overflows_are_refused(tmp_path):
    lengths = np.full(20, 10, dtype=np.int64)
    lengths[:4] = 2**62  # four of them wrap int64 to 0: the sum "is" 160
    path = tmp_path / "demos.npz"
    np.savez(path, states=np.zeros(160, np.int64), actions=np.zeros(160, np.int64),
             lengths=lengths, proficiency=np.ones(20))
    with pytest.raises(lio.FileFormatError, match="lengths sum to 18446744073709551776"):
        lio.load_demonstrations(path)


def test_deflate_bomb_is_refused_or_skipped_before_it_is_decompressed(tmp_path, arrays):
    """A member that decompresses to 256 MB: one the world's shape forbids is refused by its
    header; one a WORLD does not use is never decompressed."""
    big = 8 * 2**22 * 4  # objects (2^22, 4) int64: 128 MiB of zeros
    members = {name: npy(value) for name, value in arrays.items()}
    bomb = npy_header((2**22, 4), "<i8") + bytes(big)
    path = write_npz(tmp_path / "bomb.npz", {**members, "objects": bomb}, deflate=True)
    assert path.stat().st_size < 2**20
    tracemalloc.start()
    try:
        with pytest.raises(lio.FileFormatError, match=r"objects has shape \(4194304, 4\)"):
            lio.load_world(path)
        path = write_npz(tmp_path / "junk.npz", {**members, "junk": bomb}, deflate=True)
        tracemalloc.reset_peak()
        world = lio.load_world(path)
        assert world.n_states == 36
        assert tracemalloc.get_traced_memory()[1] < 32 * 2**20
    finally:
        tracemalloc.stop()


def test_demos_bomb_is_refused_by_its_declared_shapes(tmp_path):
    bomb = npy_header((2**24,), "<i8") + bytes(8 * 2**24)
    path = write_npz(tmp_path / "demos.npz", {
        "states": bomb, "actions": npy(np.zeros(8, np.int64)),
        "lengths": npy(np.array([8])), "proficiency": npy(np.ones(1)),
    }, deflate=True)
    tracemalloc.start()
    try:
        with pytest.raises(lio.FileFormatError, match="states .* and actions .* differ"):
            lio.load_demonstrations(path)
        assert tracemalloc.get_traced_memory()[1] < 32 * 2**20  # 128 MiB never decompressed
    finally:
        tracemalloc.stop()


def test_huge_string_in_a_world_is_refused_by_its_header(tmp_path, arrays):
    members = {name: npy(value) for name, value in arrays.items()}
    members["world_id"] = npy_header((), "<U100000000") + bytes(400_000_000)
    path = write_npz(tmp_path / "world.npz", members, deflate=True)
    with pytest.raises(lio.FileFormatError, match="world_id holds strings"):
        lio.load_world(path)


# ------------------------------------------------------------------------- output paths
@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("hostile")
    world, demos = root / "world.npz", root / "demos.npz"
    assert lirl(["world", "objectworld", "--size", "6", "--out", str(world)]) == 0
    assert lirl(["demos", "--world", str(world), "--count", "8", "--out", str(demos)]) == 0
    return {"root": root, "world": world, "demos": demos}


@pytest.mark.parametrize("command", ["world", "mapgen", "demos", "fit", "export"])
def test_output_in_a_missing_directory_is_refused_before_the_work(files, capsys, command):
    missing = files["root"] / "missing" / "out.npz"
    args = {
        "world": ["world", "objectworld", "--size", "6", "--out", missing],
        "mapgen": ["world", "mapgen", "--width", "8", "--height", "8", "--out", missing],
        "demos": ["demos", "--world", files["world"], "--out", missing],
        "fit": ["fit", "--world", files["world"], "--demos", files["demos"], "--algorithm",
                "maxent", "--out", missing],
        "export": ["export", files["root"] / "r.npy", "--world", files["world"], "--out",
                   files["world"] / "maps"],
    }[command]
    code, err = cli(capsys, *args)
    assert code == 2, err
    assert err.startswith("lirl: error: --out") and err.count("\n") == 1, err
    assert not missing.exists()


def test_objectworld_size_is_bounded(files, capsys):
    code, err = cli(capsys, "world", "objectworld", "--size", "100000", "--out",
                    files["root"] / "big.npz")
    assert code == 2 and "--size must lie in 2..256" in err


def test_replay_and_session_outputs_are_checked_before_they_run(files, capsys):
    blocked = files["world"] / "sub"  # under a file: can never be made
    code, err = cli(capsys, "replay", files["root"], "--offline", "--out", blocked)
    assert code == 2 and f"--out {blocked}: not a directory" in err, err
    code, err = cli(capsys, "session", "--demos", "4", "--out", blocked)
    assert code == 2 and f"--out {blocked}: not a directory" in err, err
    code, err = cli(capsys, "session", "--demos", "4", "--out", files["root"] / "s",
                    "--record", blocked)
    assert code == 2 and f"--record {blocked}: not a directory" in err, err


# --------------------------------------------------------------------------- ROS arguments
def node(module: str, *ros_args: str) -> subprocess.CompletedProcess[str]:
    code = f"import sys; from lirl_ros.nodes.{module} import main; sys.exit(main())"
    return subprocess.run([sys.executable, "-c", code, "--ros-args", *ros_args],
                          capture_output=True, text=True, timeout=60, env=ENV)


@pytest.mark.parametrize("ros_args", [
    ["-p", "size"], ["-p", "options:="], ["--params-file", "/nonexistent/params.yaml"],
    ["--params-file", __file__],
])
def test_malformed_ros_args_exit_2_with_one_error_line(ros_args):
    result = node("objectworld_sim", *ros_args)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "bad ROS arguments" in errors[0], result.stderr


def test_recorder_and_replay_refuse_bad_ros_args_and_outputs(files):
    for result in (node("recorder", "-p", "size"), node("replay", "-p", "size")):
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    result = node("recorder", "-p", f"output:={files['world'] / 'bag'}")
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr


def test_generated_map_size_is_bounded(files, capsys):
    code, err = cli(capsys, "world", "mapgen", "--width", "100000", "--height", "100000",
                    "--out", files["root"] / "huge.npz")
    assert code == 2 and "larger than any receiver takes" in err


# ------------------------------------------------------------------------------ map files
def map_yaml(root: Path, image: object = "map.pgm", extra: str = "") -> Path:
    path = root / "map.yaml"
    path.write_text(f"image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                    f"occupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}")
    return path


def test_world_map_refuses_hostile_map_files_in_one_line(tmp_path, capsys):
    """Each refused from its stat or header: nothing blocks, nothing large is allocated."""

    def expired(signum, frame):
        raise TimeoutError("blocked on a file that is not regular")

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "map.pgm").write_bytes(b"P5\n20000 20000\n255\n" + bytes(64))
    laughs = "a: &a [x, x]\nb: &b [*a, *a, *a]\n"
    cases = {
        fifo: f"{fifo}: not a regular file",
        map_yaml(tmp_path, "/dev/zero").rename(tmp_path / "zero.yaml"):
            "/dev/zero: not a regular file",
        map_yaml(tmp_path, extra=laughs).rename(tmp_path / "laughs.yaml"):
            "anchors and aliases",
        map_yaml(tmp_path): f"more than {MAX_GRID_CELLS} pixels",
    }
    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(20)
    try:
        for path, message in cases.items():
            code, err = cli(capsys, "world", "map", "--map", path, "--out", tmp_path / "w.npz")
            assert code == 2 and err.count("\n") == 1 and message in err, err
            assert err.startswith("lirl: error: "), err
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert not (tmp_path / "w.npz").exists()


def test_world_map_too_large_for_the_learner_asks_for_a_larger_cell_size(tmp_path, capsys,
                                                                         monkeypatch):
    from lirl_ros.core.worlds import mapio

    monkeypatch.setattr(mapio, "MAX_LEARNER_MAP_CELLS", 100)
    mapio.write_pgm(tmp_path / "map.pgm", np.full((20, 20), 254, dtype=np.uint8))
    path, out = map_yaml(tmp_path), tmp_path / "w.npz"
    code, err = cli(capsys, "world", "map", "--map", path, "--out", out)
    assert code == 2 and err.count("\n") == 1, err
    assert (f"lirl: error: {path}: 20x20 learning cells are more than 100; a larger "
            "--cell-size (a multiple of the map's 0.05 m, e.g. 0.1)") in err, err
    code, err = cli(capsys, "world", "map", "--map", path, "--cell-size", "0.1", "--out", out)
    assert code == 0 and out.exists(), err
    native = tmp_path / "native.npz"  # or the map's own cells, with the limit raised
    code, err = cli(capsys, "world", "map", "--map", path, "--max-map-cells", "400",
                    "--out", native)
    assert code == 0 and lio.load_world(native).geometry.n_cells == 400, err
    code, err = cli(capsys, "world", "map", "--map", path, "--max-map-cells",
                    str(MAX_GRID_CELLS + 1), "--out", tmp_path / "never.npz")
    assert code == 2 and f"--max-map-cells must lie in 1..{MAX_GRID_CELLS}" in err, err


# ------------------------------------------------------------------- a world's map layers
def test_world_map_layers_that_are_not_the_worlds_layers_are_refused(tmp_path):
    """map_layer_names rebuild the map cells' features (core.worlds.mapworld); a name that is
    the world's clearance feature, another layer's unknown indicator, duplicated or no
    feature of the world is refused on load, not later when a cost map is drawn."""
    from lirl_ros.core.worlds.mapworld import map_cell_features, pooled_map_world
    from lirl_ros.core.worlds.zones import zoned_map

    fine = zoned_map(24, 16, 1, "terrain", resolution=0.05)
    pooled = pooled_map_world(fine.geometry, fine.occupancy, fine.layers, 0.2)
    arrays = lio.world_arrays(pooled)
    names, layers = list(arrays["map_layer_names"]), arrays["map_layers"]
    assert len(names) == 2
    path = tmp_path / "world.npz"
    cases = {
        "obstacle clearance (m)": "is not one of the world's layer features",
        "obstacle clearance < 0.1 m": "is not one of the world's layer features",
        f"{names[1]} unknown": "is not one of the world's layer features",
        "x" * 1000: "is not one of the world's layer features",
        names[1]: "must be distinct strings",
    }
    for name, message in cases.items():
        lio.save_world(path, {**arrays, "map_layer_names": np.array([name, names[1]])})
        with pytest.raises(lio.FileFormatError, match=message) as error:
            lio.load_world(path)
        assert len(str(error.value)) < 300
    for hostile in ({"map_layers": np.full_like(layers, np.inf)},
                    {"map_layers": layers[:1]},
                    {"map_layer_names": np.array(names[:1])}):
        lio.save_world(path, {**arrays, **hostile})
        with pytest.raises(lio.FileFormatError, match="map_layers must be"):
            lio.load_world(path)
    members = {name: npy(value) for name, value in arrays.items()}
    bombs = {"map_layers": (npy_header((2, 2**20)) + bytes(8 * 2**21), "map_layers has shape"),
             "map_layer_names": (npy_header((2,), "<U2000") + bytes(16_000),
                                 "map_layer_names holds strings")}
    tracemalloc.start()
    try:
        for name, (bomb, message) in bombs.items():
            write_npz(path, {**members, name: bomb}, deflate=True)
            with pytest.raises(lio.FileFormatError, match=message):
                lio.load_world(path)
        assert tracemalloc.get_traced_memory()[1] < 8 * 2**20  # never decompressed
    finally:
        tracemalloc.stop()
    lio.save_world(path, arrays)  # the world's own: its map cells' features come back
    assert map_cell_features(lio.load_world(path)).feature_names == fine.feature_names
