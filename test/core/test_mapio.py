"""map_server files: YAML + PGM read (trinary, scale, raw, negate, the row flip) and written,
layer images, the cost-map export round trip, WORLD.npz with geometry, and bad files."""

from __future__ import annotations

import math
import os
import signal
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from lirl_ros.core.io import files as lio
from lirl_ros.core.io.files import FileFormatError
from lirl_ros.core.worlds import mapio
from lirl_ros.core.worlds.limits import MAX_GRID_CELLS
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.mapworld import MapWorld
from lirl_ros.core.worlds.world import GridGeometry, World


def write_yaml(directory: Path, image: str = "map.pgm", **keys) -> Path:
    values = {"image": image, "mode": "trinary", "resolution": 0.05,
              "origin": "[-1.0, 2.0, 0.0]", "negate": 0, "occupied_thresh": 0.65,
              "free_thresh": 0.196, **keys}
    text = "".join(f"{k}: {v}\n" for k, v in values.items() if v is not None)
    path = directory / "map.yaml"
    path.write_text(text)
    return path


def test_pgm_read_write(tmp_path: Path):
    pixels = np.arange(12, dtype=np.uint8).reshape(3, 4) * 20
    mapio.write_pgm(tmp_path / "a.pgm", pixels, comment="two\nlines")
    read, maxval = mapio.read_pgm(tmp_path / "a.pgm")
    assert maxval == 255 and np.array_equal(read, pixels)
    (tmp_path / "b.pgm").write_text("P2\n# a comment\n2 2\n15\n0 15\n7 8\n")
    read, maxval = mapio.read_pgm(tmp_path / "b.pgm")
    assert maxval == 15 and read.tolist() == [[0, 15], [7, 8]]
    wide = b"P5 2 1 1000\n" + np.array([1000, 10], dtype=">u2").tobytes()
    (tmp_path / "c.pgm").write_bytes(wide)
    assert mapio.read_pgm(tmp_path / "c.pgm")[0].tolist() == [[1000, 10]]


def test_trinary_and_the_row_flip(tmp_path: Path):
    # Image 3 wide, 2 high. Top row (y = 1): black, white, grey; bottom row (y = 0): white x3.
    pixels = np.array([[0, 254, 205], [254, 254, 254]], dtype=np.uint8)
    mapio.write_pgm(tmp_path / "map.pgm", pixels)
    read = mapio.read_map(write_yaml(tmp_path))
    assert read.geometry == GridGeometry(3, 2, 0.05, (-1.0, 2.0, 0.0))
    # OccupancyGrid order: y = 0 first, so the black pixel (top left) is state 3.
    assert read.occupancy.tolist() == [0, 0, 0, 100, 0, -1]
    negated = mapio.read_map(write_yaml(tmp_path, negate=1))
    # negate: p = shade; 0 -> free, 254 -> occupied, 205 (0.80) -> occupied.
    assert negated.occupancy.tolist() == [100, 100, 100, 0, 100, 100]
    assert mapio.read_map(write_yaml(tmp_path, mode=None)).mode == "trinary"


def test_scale_and_raw(tmp_path: Path):
    # p = 1 - v/255: 255 -> 0 (free), 0 -> 1 (occupied), 153 -> 0.4, 102 -> 0.6.
    pixels = np.array([[255, 0, 153, 102]], dtype=np.uint8)
    mapio.write_pgm(tmp_path / "map.pgm", pixels)
    read = mapio.read_map(write_yaml(tmp_path, mode="scale", occupied_thresh=0.8,
                                     free_thresh=0.2))
    # In between: rint(100 (p - 0.2) / 0.6): 0.4 -> 33, 0.6 -> 67 (Nav2's rule).
    assert read.occupancy.tolist() == [0, 100, 33, 67]
    raw_pixels = np.array([[0, 37, 100, 101, 255]], dtype=np.uint8)
    mapio.write_pgm(tmp_path / "map.pgm", raw_pixels)
    raw = mapio.read_map(write_yaml(tmp_path, mode="raw"))
    assert raw.occupancy.tolist() == [0, 37, 100, -1, -1]


def test_png_through_pillow(tmp_path: Path):
    from PIL import Image

    rgba = np.zeros((2, 2, 4), dtype=np.uint8)
    rgba[..., :3] = [[[255, 255, 255], [0, 0, 0]], [[255, 255, 255], [255, 255, 255]]]
    rgba[..., 3] = 255
    rgba[1, 1, 3] = 0  # transparent: unknown in scale mode
    Image.fromarray(rgba, "RGBA").save(tmp_path / "map.png")
    read = mapio.read_map(write_yaml(tmp_path, image="map.png", mode="scale"))
    assert read.occupancy.tolist() == [0, -1, 0, 100]
    layer = mapio.read_layer(tmp_path / "map.png", read.geometry)
    assert layer[0] == 1.0 and np.isnan(layer[1]) and layer[3] == 0.0


def test_write_map_round_trips(tmp_path: Path):
    geometry = GridGeometry(4, 3, 0.25, (1.5, -2.0, 0.3))
    values = np.array([0, 100, -1, 50, 0, 0, 100, 100, -1, 10, 90, 0])
    trinary = mapio.read_map(mapio.write_map(tmp_path, "t", values, geometry))
    assert trinary.geometry == geometry
    assert trinary.occupancy.tolist() == [0, 100, -1, -1, 0, 0, 100, 100, -1, 0, 100, 0]
    raw = mapio.read_map(mapio.write_map(tmp_path, "r", values, geometry, mode="raw"))
    assert raw.occupancy.tolist() == values.tolist()
    every = np.arange(101)
    line = GridGeometry(101, 1)
    scale = mapio.read_map(mapio.write_map(tmp_path, "s", every, line, mode="scale"))
    assert scale.occupancy.tolist() == every.tolist()
    with pytest.raises(ValueError, match="unknown"):
        mapio.write_map(tmp_path, "s", values, geometry, mode="scale")


def test_export_costmap_round_trip(tmp_path: Path):
    world = generate_map(30, 20, 2, "terrain")
    reward = world.true_reward + np.random.default_rng(0).normal(0, 0.1, world.n_states)
    path = mapio.export_costmap(reward, world, tmp_path / "out", "cost")
    assert path == tmp_path / "out" / "cost.yaml"
    assert "r_free" in path.read_text() and (tmp_path / "out" / "cost.pgm").exists()
    read = mapio.read_map(path)
    assert read.geometry == world.geometry and read.mode == "scale"
    assert "lethal" in read.comment
    cost = read.occupancy
    assert np.array_equal(cost, mapio.cost_from_reward(reward, world.blocked))
    assert np.all(cost[world.blocked] == 100) and cost[~world.blocked].max() <= 99
    free = np.flatnonzero(~world.blocked)
    order = np.argsort(reward[free])
    assert np.all(np.diff(cost[free][order]) <= 0)  # more reward, never more cost
    assert cost[free][order[0]] == 99 and cost[free][order[-1]] == 0


def test_cost_map_free_space_from_a_free_reward(tmp_path: Path):
    """Rewards at or above the free reward cost 0; below it the scale runs to 99 at the least
    reward, as in the YAML's comment; None is the best reward (the old scale)."""
    world = generate_map(30, 20, 2, "terrain")
    reward = np.random.default_rng(1).normal(0, 1, world.n_states)
    free = ~world.blocked
    level = float(np.quantile(reward[free], 0.3))
    cost = mapio.cost_from_reward(reward, world.blocked, level)
    assert np.all(cost[free & (reward >= level)] == 0)
    low = reward[free].min()
    below = free & (reward < level)
    expected = np.rint(99 * (level - reward[below]) / (level - low))
    assert np.array_equal(cost[below], expected) and cost[free].max() == 99
    assert np.all(cost[world.blocked] == 100)
    assert np.array_equal(mapio.cost_from_reward(reward, world.blocked, None),
                          mapio.cost_from_reward(reward, world.blocked, reward[free].max()))
    assert np.array_equal(mapio.cost_from_reward(reward, world.blocked, 1e9),
                          mapio.cost_from_reward(reward, world.blocked))
    assert np.all(mapio.cost_from_reward(reward, world.blocked, low - 1.0)[free] == 0)
    with pytest.raises(ValueError, match="finite"):
        mapio.cost_from_reward(reward, world.blocked, float("nan"))
    path = mapio.export_costmap(reward, world, tmp_path, "cost", free_reward=level)
    assert np.array_equal(mapio.read_map(path).occupancy, cost)
    assert f"r_free = {level!r}" in path.read_text()


def test_load_map_world_with_layers(tmp_path: Path):
    pixels = np.full((4, 5), 254, dtype=np.uint8)
    pixels[0, 0] = 0  # top left: state 15
    mapio.write_pgm(tmp_path / "map.pgm", pixels)
    layer = np.zeros((4, 5), dtype=np.uint8)
    layer[3, 1] = 255  # bottom row: state 1
    mapio.write_pgm(tmp_path / "rough.pgm", layer)
    world = mapio.load_map_world(write_yaml(tmp_path), {"rough": tmp_path / "rough.pgm"},
                                 distance_bins=2)
    assert isinstance(world, MapWorld) and isinstance(world, World)
    assert np.flatnonzero(world.blocked).tolist() == [15]
    assert world.layers["rough"][1] == 1.0 and world.layers["rough"].sum() == 1.0
    assert world.feature_names == ("rough", "obstacle clearance (m)",
                                   "obstacle clearance < 0.1 m", "obstacle clearance < 0.2 m")
    mapio.write_pgm(tmp_path / "small.pgm", layer[:3])
    with pytest.raises(FileFormatError, match=r"small.pgm: layer image is 5x3 pixels, the map 5x4"):
        mapio.load_map_world(write_yaml(tmp_path), {"rough": tmp_path / "small.pgm"})


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing", "missing key(s) resolution"),
        ("mode", "mode must be one of"),
        ("origin", "origin must be [x, y, yaw]"),
        ("thresholds", "free_thresh <= occupied_thresh"),
        ("no_image", "no such image file"),
        ("magic", "not a PGM image"),
        ("truncated", "truncated image"),
        ("header", "PGM header"),
        ("yaml", "not valid YAML"),
        ("list", "must be a mapping"),
        ("blocked", "every one of the 4 cells is blocked"),
    ],
)
def test_bad_map_files(tmp_path: Path, case: str, message: str):
    mapio.write_pgm(tmp_path / "map.pgm", np.full((2, 2), 254, dtype=np.uint8))
    path = write_yaml(tmp_path)
    if case == "missing":
        path = write_yaml(tmp_path, resolution=None)
    elif case == "mode":
        path = write_yaml(tmp_path, mode="fancy")
    elif case == "origin":
        path = write_yaml(tmp_path, origin="[1, 2]")
    elif case == "thresholds":
        path = write_yaml(tmp_path, free_thresh=0.9)
    elif case == "no_image":
        path = write_yaml(tmp_path, image="nothing.pgm")
    elif case == "magic":
        (tmp_path / "map.pgm").write_bytes(b"P6\n2 2\n255\n" + bytes(12))
    elif case == "truncated":
        (tmp_path / "map.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes(3))
    elif case == "header":
        (tmp_path / "map.pgm").write_bytes(b"P5\n2 x\n")
    elif case == "yaml":
        path.write_text("image: [unclosed\n")
    elif case == "list":
        path.write_text("- a\n- b\n")
    elif case == "blocked":
        mapio.write_pgm(tmp_path / "map.pgm", np.zeros((2, 2), dtype=np.uint8))
    with pytest.raises(FileFormatError) as caught:
        mapio.load_map_world(path)
    assert message in str(caught.value)
    assert str(tmp_path) in str(caught.value)  # names the file


def test_world_file_keeps_the_map(tmp_path: Path):
    world = generate_map(20, 16, 4, "rooms", resolution=0.2)
    lio.save_world(tmp_path / "w.npz", lio.world_arrays(world))
    loaded = lio.load_world(tmp_path / "w.npz")
    assert isinstance(loaded, World)
    assert loaded.geometry == world.geometry and loaded.world_id == world.world_id
    assert loaded.feature_names == world.feature_names
    assert np.array_equal(loaded.blocked, world.blocked)
    assert np.array_equal(loaded.features, world.feature_matrix)
    assert np.array_equal(loaded.true_reward, world.true_reward)
    # Without the optional arrays: a S x 1 strip, every cell free, an id from the contents.
    arrays = {k: v for k, v in lio.world_arrays(world).items()
              if k not in ("width", "height", "resolution", "origin", "feature_names",
                           "blocked", "world_id")}
    lio.save_world(tmp_path / "plain.npz", arrays)
    plain = lio.load_world(tmp_path / "plain.npz")
    assert plain.geometry == GridGeometry(320, 1) and plain.blocked is None
    assert plain.world_id.startswith("tabular-") and plain.feature_names[0] == "feature 0"


def test_world_file_keeps_an_8_connected_map_s_move_lengths(tmp_path: Path):
    world = generate_map(20, 16, 4, "rooms", resolution=0.2, moves=8)
    lio.save_world(tmp_path / "w.npz", lio.world_arrays(world))
    loaded = lio.load_world(tmp_path / "w.npz")
    assert loaded.mdp.n_actions == 9 and loaded.world_id == world.world_id
    assert np.array_equal(loaded.mdp.step_lengths, world.mdp.step_lengths)
    for bad, message in ((np.ones(5), "step_lengths must be 9 lengths"),
                         (np.full(9, -1.0), "step_lengths must be 9 lengths >= 0"),
                         (np.full(9, np.nan), "step_lengths contains NaN"),
                         (np.ones(10**6), "step_lengths has shape")):
        arrays = lio.world_arrays(world)
        arrays["step_lengths"] = bad
        np.savez(tmp_path / "bad.npz", **arrays)
        with pytest.raises(FileFormatError, match=message):
            lio.load_world(tmp_path / "bad.npz")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"width": np.array(7)}, "width x height is 7 x 16"),
        ({"height": None}, "width and height must come together"),
        ({"origin": np.zeros(2)}, "origin must be 3 finite numbers"),
        ({"blocked": np.ones(320, dtype=bool)}, "blocked leaves no free cell"),
        ({"blocked": np.zeros(5, dtype=bool)}, "blocked has shape (5,), expected (320,)"),
        ({"feature_names": np.array(["a"])}, "feature_names must be"),
        ({"true_reward": np.zeros(3)}, "true_reward has shape (3,)"),
    ],
)
def test_bad_world_geometry_arrays(tmp_path: Path, change: dict, message: str):
    arrays = lio.world_arrays(generate_map(20, 16, 4, "rooms"))
    for name, value in change.items():
        if value is None:
            del arrays[name]
        else:
            arrays[name] = value
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(FileFormatError, match=message.replace("(", r"\(").replace(")", r"\)")):
        lio.load_world(tmp_path / "bad.npz")


def test_a_lying_npy_header_is_refused_before_loading(tmp_path: Path):
    arrays = lio.world_arrays(generate_map(20, 16, 4, "rooms"))
    np.savez(tmp_path / "w.npz", **arrays)
    # Rewrite the features member with a header that declares 10^12 rows.
    with zipfile.ZipFile(tmp_path / "w.npz") as source:
        members = {name: source.read(name) for name in source.namelist()}
    data = members["features.npy"]
    header = data[:data.index(b"\n") + 1]
    lie = header.replace(b"(320,", b"(1000000000000,")
    lie = lie[:-1].ljust(len(header) - 1) + b"\n"
    members["features.npy"] = lie + data[len(header):]
    with zipfile.ZipFile(tmp_path / "lie.npz", "w") as target:
        for name, content in members.items():
            target.writestr(name, content)
    with pytest.raises(FileFormatError, match="features declares shape"):
        lio.load_world(tmp_path / "lie.npz")


# ------------------------------------------------------------------ hostile map files


@pytest.fixture
def alarm():
    """Fail a test that blocks (a FIFO opened for reading) instead of hanging the suite."""

    def expired(signum, frame):
        raise TimeoutError("blocked: the file was opened or read although it is not regular")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(10)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


def png_header(width: int, height: int) -> bytes:
    """A PNG of only a signature, an IHDR claiming width x height (8-bit grey) and IEND."""

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body)))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b"")


def refused(path: Path, message: str, **options) -> str:
    with pytest.raises(FileFormatError) as caught:
        mapio.load_map_world(path, **options)
    text = str(caught.value)
    assert message in text, text
    return text


def test_a_yaml_with_anchors_and_aliases_is_refused(tmp_path: Path):
    mapio.write_pgm(tmp_path / "map.pgm", np.full((2, 2), 254, dtype=np.uint8))
    path = write_yaml(tmp_path)
    bomb = "".join(f"l{i + 1}: &l{i + 1} [{', '.join([f'*l{i}'] * 9)}]\n" for i in range(3))
    path.write_text(path.read_text() + "l0: &l0 [lol]\n" + bomb)
    text = refused(path, "anchors and aliases")
    assert text.startswith(str(path))


def test_a_yaml_larger_than_a_map_yaml_is_refused_unread(tmp_path: Path):
    mapio.write_pgm(tmp_path / "map.pgm", np.full((2, 2), 254, dtype=np.uint8))
    path = write_yaml(tmp_path)
    path.write_text(path.read_text() + "# padding\n" * 7000)  # 70 kB of comments
    refused(path, f"larger than {mapio.MAX_MAP_YAML_BYTES} bytes")


@pytest.mark.parametrize("value", ["[" * 5000 + "]" * 5000, "9" * 5000])
def test_a_deeply_nested_or_huge_yaml_value_names_the_file(tmp_path: Path, value: str):
    mapio.write_pgm(tmp_path / "map.pgm", np.full((2, 2), 254, dtype=np.uint8))
    path = write_yaml(tmp_path, resolution=value)
    refused(path, "not valid YAML")


@pytest.mark.parametrize("kind", ["fifo", "directory", "device", "proc"])
@pytest.mark.parametrize("role", ["yaml", "image"])
def test_only_regular_files_are_read(tmp_path: Path, alarm, kind: str, role: str):
    mapio.write_pgm(tmp_path / "map.pgm", np.full((2, 2), 254, dtype=np.uint8))
    special = {"fifo": tmp_path / "fifo", "directory": tmp_path / "dir",
               "device": Path("/dev/zero"), "proc": Path("/proc/self/mem")}[kind]
    if kind == "fifo":
        os.mkfifo(special)
    elif kind == "directory":
        special.mkdir()
    path = special if role == "yaml" else write_yaml(tmp_path, image=special)
    text = refused(path, "not a regular file" if kind != "proc" else str(special))
    assert str(special) in text


def test_a_pgm_header_claiming_a_huge_image_is_refused_before_decoding(tmp_path: Path):
    (tmp_path / "map.pgm").write_bytes(b"P5\n20000 20000\n255\n" + bytes(64))
    refused(write_yaml(tmp_path), f"more than {MAX_GRID_CELLS} pixels")
    (tmp_path / "map.pgm").write_bytes(b"P2\n20000 20000\n255\n" + b"0 " * 64)
    refused(write_yaml(tmp_path), f"more than {MAX_GRID_CELLS} pixels")


@pytest.mark.parametrize("side", [20_000, math.isqrt(MAX_GRID_CELLS) + 1])
def test_a_png_header_claiming_a_huge_image_is_refused_before_decoding(tmp_path: Path,
                                                                       side: int):
    (tmp_path / "map.png").write_bytes(png_header(side, side))
    refused(write_yaml(tmp_path, image="map.png"), f"more than {MAX_GRID_CELLS} pixels")


def test_an_image_file_larger_than_any_map_image_is_refused_unread(tmp_path: Path):
    with (tmp_path / "map.pgm").open("wb") as handle:
        handle.write(b"P5\n2 2\n255\n" + bytes(4))
        handle.truncate(mapio.MAX_MAP_IMAGE_BYTES + 1)  # sparse: nothing is written
    refused(write_yaml(tmp_path), f"larger than {mapio.MAX_MAP_IMAGE_BYTES} bytes")


def test_learning_cells_beyond_the_learners_limit_are_refused_with_a_cell_size(tmp_path: Path):
    mapio.write_pgm(tmp_path / "map.pgm", np.full((20, 30), 254, dtype=np.uint8))
    path = write_yaml(tmp_path)  # 0.05 m cells
    text = refused(path, "30x20 learning cells are more than 200", max_cells=200)
    assert "a larger cell_size (a multiple of the map's 0.05 m, e.g. 0.1)" in text
    text = refused(path, "--cell-size (a multiple", max_cells=200, cell_size_flag="--cell-size")
    world = mapio.load_map_world(path, cell_size=0.1, max_cells=200)
    assert world.n_states == 150
