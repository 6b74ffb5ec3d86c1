"""Learning cells coarser than the map: walls stay walls, layers average, costs come back."""

from __future__ import annotations

import numpy as np
import pytest

from lirl_ros.core.worlds.mapworld import MapWorld
from lirl_ros.core.worlds.pooling import Pooling
from lirl_ros.core.worlds.world import GridGeometry

FINE = GridGeometry(20, 10, 0.05, (-1.0, 2.0, 0.0))


def reachable(world: MapWorld, start: int) -> set[int]:
    """States reachable from `start` under the world's MDP (any action, any successor)."""
    successors = world.mdp.successors
    seen, frontier = {start}, [start]
    while frontier:
        s = frontier.pop()
        for a in range(successors.shape[1]):
            for t, p in zip(successors[s, a], world.mdp.probabilities[s, a]):
                if p > 0 and int(t) not in seen:
                    seen.add(int(t))
                    frontier.append(int(t))
    return seen


def test_cell_size_must_be_a_whole_multiple_of_the_resolution():
    assert Pooling.for_cell_size(FINE, 0.25).factor == 5
    assert Pooling.for_cell_size(FINE, None).factor == 1
    pooled = Pooling.for_cell_size(FINE, 0.15)
    cells = pooled.cells
    assert (cells.width, cells.height, cells.origin) == (7, 4, FINE.origin)  # ceil(20 / 3)
    assert cells.resolution == pytest.approx(0.15)
    with pytest.raises(ValueError, match="whole multiple.*try 0.1"):
        Pooling.for_cell_size(FINE, 0.12)
    with pytest.raises(ValueError, match="positive"):
        Pooling.for_cell_size(FINE, -0.25)


def test_a_wall_thinner_than_a_learning_cell_stays_a_wall():
    occupancy = np.zeros((10, 20), dtype=np.int16)
    occupancy[:, 7] = 100  # one map cell (5 cm) thick, across the whole map
    pooling = Pooling.for_cell_size(FINE, 0.25)
    coarse = pooling.occupancy(occupancy.ravel(), occupied_threshold=65).reshape(2, 4)
    assert (coarse[:, 1] == 100).all() and (coarse[:, [0, 2, 3]] == 0).all()
    world = MapWorld(pooling.cells, coarse.ravel())
    assert 2 not in reachable(world, 0)  # the left side cannot reach the right


def test_a_diagonal_wall_is_not_crossed_at_its_corners():
    fine = GridGeometry(20, 20, 0.05)
    occupancy = np.zeros((20, 20), dtype=np.int16)
    for i in range(20):
        occupancy[i, i] = 100  # a one-cell diagonal: blocks meet only at corners
    pooling = Pooling.for_cell_size(fine, 0.25)
    coarse = pooling.occupancy(occupancy.ravel(), 65)
    world = MapWorld(pooling.cells, coarse)
    below = {s for s in range(16) if s % 4 > s // 4}  # x > y: under the diagonal
    assert not reachable(world, 1) & ({s for s in range(16) if s % 4 < s // 4})
    assert reachable(world, 1) <= below | {1}


def test_unknown_majority_and_the_map_edge():
    occupancy = np.full((10, 20), -1, dtype=np.int16)
    occupancy[:, :12] = 0  # known free on the left 12 columns
    pooling = Pooling.for_cell_size(FINE, 0.25)
    coarse = pooling.occupancy(occupancy.ravel(), 65).reshape(2, 4)
    # blocks cover columns 0-4, 5-9, 10-14 (2 of 5 known: unknown), 15-19
    assert (coarse[:, :2] == 0).all() and (coarse[:, 2:] == -1).all()
    edge = Pooling.for_cell_size(GridGeometry(7, 3, 0.05), 0.25)  # the second block: 6 map cells
    assert edge.occupancy(np.zeros(21, dtype=np.int16), 65).tolist() == [0, 0]
    half = np.zeros((3, 7), dtype=np.int16)
    half[:2, 5:] = -1  # 4 of the second block's 6 map cells unknown
    assert edge.occupancy(half.ravel(), 65).tolist() == [0, -1]


def test_layers_average_known_cells_and_costs_come_back_in_the_map_geometry():
    pooling = Pooling.for_cell_size(FINE, 0.25)
    values = np.arange(200, dtype=float).reshape(10, 20)
    values[0, 0] = np.nan
    coarse = pooling.layer(values.ravel()).reshape(2, 4)
    block = values[:5, :5].ravel()
    assert coarse[0, 0] == pytest.approx(np.nanmean(block))
    assert coarse[1, 3] == pytest.approx(values[5:, 15:].mean())
    back = pooling.to_map(np.arange(8.0)).reshape(10, 20)
    assert back.shape == (FINE.height, FINE.width)
    assert back[0, 0] == 0 and back[4, 19] == 3 and back[5, 0] == 4 and back[9, 19] == 7
    with pytest.raises(ValueError, match="learning-cell values"):
        pooling.to_map(np.zeros(5))


def test_free_map_cells_of_blocked_learning_cells_take_the_nearest_free_value():
    pooling = Pooling.for_cell_size(GridGeometry(15, 5, 0.05), 0.25)  # 3 x 1 learning cells
    filled = pooling.fill_blocked(np.array([1.0, 100.0, 3.0]), np.array([False, True, False]))
    assert filled[1] in (1.0, 3.0) and filled[0] == 1.0 and filled[2] == 3.0
    assert pooling.fill_blocked(np.array([5.0, 6.0, 7.0]), np.zeros(3, bool)).tolist() == [5, 6, 7]


def test_a_pooled_world_file_keeps_its_map_and_refuses_one_that_does_not_pool(tmp_path):
    from lirl_ros.core.io import files as lio
    from lirl_ros.core.worlds.mapworld import pooled_map_world

    occupancy = np.zeros((10, 20), dtype=np.int16)
    occupancy[:, 7] = 100
    world = pooled_map_world(FINE, occupancy.ravel(), None, 0.25)
    arrays = lio.world_arrays(world)
    lio.save_world(tmp_path / "w.npz", arrays)
    loaded = lio.load_world(tmp_path / "w.npz")
    assert loaded.map_cells.pooling == world.map_cells.pooling
    assert np.array_equal(loaded.map_cells.map_blocked, occupancy.ravel() >= 65)
    assert pooled_map_world(FINE, occupancy.ravel(), None, 0.05).map_cells is None
    shifted = np.zeros((10, 20), dtype=np.int16)
    shifted[:, 8] = 100  # the same learning cells, another map under them
    twin = pooled_map_world(FINE, shifted.ravel(), None, 0.25)
    assert np.array_equal(twin.occupancy, world.occupancy) and twin.world_id != world.world_id
    for name, value, message in (("map_width", np.array(31), "pools onto"),
                                 ("map_blocked", np.zeros(7, bool), "map_blocked must be"),
                                 ("map_resolution", np.array(0.07), "whole multiple")):
        lio.save_world(tmp_path / "bad.npz", {**arrays, name: value})
        with pytest.raises(lio.FileFormatError, match=message):
            lio.load_world(tmp_path / "bad.npz")
    del arrays["map_height"]
    lio.save_world(tmp_path / "bad.npz", arrays)
    with pytest.raises(lio.FileFormatError, match="must come together"):
        lio.load_world(tmp_path / "bad.npz")


def test_the_pooled_cost_map_reads_back_as_nav2s_map_io_reads_scale_mode(tmp_path):
    """Nav2's map_io, written out here: occ = 1 - shade; occupied_thresh < occ -> 100,
    occ < free_thresh -> 0, else rint((occ - free) / (occupied - free) * 100); image row y is
    grid row height - 1 - y."""
    from lirl_ros.core.worlds.mapio import COST_LETHAL, export_costmap, read_pgm
    from lirl_ros.core.worlds.mapworld import pooled_map_world

    occupancy = np.zeros((10, 20), dtype=np.int16)
    occupancy[:, 7] = 100
    world = pooled_map_world(FINE, occupancy.ravel(), None, 0.25)
    reward = np.linspace(-3.0, 2.0, world.n_states)
    yaml_path = export_costmap(reward, world, tmp_path, "cost")
    text = yaml_path.read_text()
    occupied = float(text.split("occupied_thresh: ")[1].split()[0])
    free = float(text.split("free_thresh: ")[1].split()[0])
    pixels, maxval = read_pgm(tmp_path / "cost.pgm")
    occ = 1.0 - pixels.astype(float) / maxval
    cells = np.where(occupied < occ, 100, np.where(occ < free, 0,
                     np.rint((occ - free) / (occupied - free) * 100.0)))
    grid = cells[::-1].astype(int)  # image row 0 is the top of the map
    assert grid.shape == (FINE.height, FINE.width)
    assert np.all(grid[:, 7] == COST_LETHAL) and np.all(grid[:, [0, 6, 8, 19]] < COST_LETHAL)
    high, low = reward[~world.blocked].max(), reward[~world.blocked].min()
    pooled = np.rint(99 * (high - reward) / (high - low))  # scaled over free learning cells
    expected = pooled.reshape(2, 4)[np.arange(10)[:, None] // 5, np.arange(20)[None, :] // 5]
    free_cells = occupancy == 0
    blocked_learning = world.blocked.reshape(2, 4)[np.arange(10)[:, None] // 5,
                                                   np.arange(20)[None, :] // 5]
    keep = free_cells & ~blocked_learning
    assert np.array_equal(grid[keep], expected[keep])  # each map cell its learning cell's cost


def test_one_rule_bounds_the_learning_cells_of_files_and_messages():
    from lirl_ros.core.io import messages
    from lirl_ros.core.worlds.mapinput import MapAssembler, MapSpec
    from lirl_ros.core.worlds.pooling import learning_pooling

    assert learning_pooling(FINE, 0.1, 50).cells.n_cells == 50
    with pytest.raises(ValueError) as caught:
        learning_pooling(FINE, None, 50)
    rule = str(caught.value)
    assert rule == ("20x10 learning cells are more than 50; a larger cell_size (a multiple of "
                    "the map's 0.05 m, e.g. 0.1) learns on fewer cells")
    with pytest.raises(ValueError, match="more than 10; a larger --cell-size .* e.g. 0.25"):
        learning_pooling(FINE, 0.1, 10, "--cell-size")
    grid = messages.ReceivedGrid(FINE, np.zeros(FINE.n_cells, dtype=np.int8), "map")
    assembler = MapAssembler(MapSpec(), max_cells=50)
    with pytest.raises(ValueError) as caught:
        assembler._world(grid, {})
    assert str(caught.value) == rule  # the live learner's wording is the same rule's
