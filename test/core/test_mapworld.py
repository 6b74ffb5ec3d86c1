"""MapWorld: the motion model, features and id, poses to cells and demonstrations (cases worked
by hand), simulated driver poses, generated maps, and LIRL learning a map's hidden reward."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from lirl_ros.core import DemonstrationCounts, World, fit, sample_demonstrations
from lirl_ros.core.engine.evd import evd
from lirl_ros.core.robotlog.simulate import drive_routes, route_demonstrations
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.mapworld import (
    MapWorld,
    layer_from_occupancy,
    positions_to_cells,
)
from lirl_ros.core.worlds.world import GridGeometry, check_world, start_distribution


def small_world(**options) -> MapWorld:
    """5 x 4 cells of 0.5 m at (1, 2); cell (2, 1) = state 7 occupied, state 13 unknown.

    y=3  15 16 17 18 19
    y=2  10 11 12 ?? 14
    y=1   5  6 ##  8  9
    y=0   0  1  2  3  4
    """
    occupancy = np.zeros(20, dtype=np.int64)
    occupancy[7], occupancy[13] = 100, -1
    layers = {"grass": np.linspace(0.0, 1.0, 20), "slope": np.where(np.arange(20) < 3, np.nan, 0.5)}
    return MapWorld(GridGeometry(5, 4, 0.5, (1.0, 2.0, 0.0)), occupancy, layers, **options)


def test_protocol_features_and_id():
    world = small_world()
    assert isinstance(world, World)
    check_world(world)
    assert world.blocked.tolist() == [s in (7, 13) for s in range(20)]
    assert world.feature_names == (
        "grass", "slope", "slope unknown", "obstacle clearance (m)",
        *(f"obstacle clearance < {k / 10:g} m" for k in range(1, 11)),
    )
    features = world.feature_matrix
    assert features.shape == (20, 14)
    assert features[0, 1] == 0.0 and features[0, 2] == 1.0 and features[5, 1] == 0.5
    # State 6 is next to 7: half a cell (0.25 m) from its edge; state 0 touches the map's
    # edge: a quarter metre too. State 11, diagonal to 7, is 0.25 m from its corner on each axis.
    assert features[6, 3] == pytest.approx(0.25) and features[0, 3] == pytest.approx(0.25)
    assert features[7, 3] == 0.0 and features[7, 4] == 1.0 and features[6, 4] == 0.0
    assert features[6, 5] == 0.0 and features[6, 6] == 1.0  # < 0.2 m no, < 0.3 m yes
    assert features[11, 3] == pytest.approx(math.hypot(0.25, 0.25))
    assert features[12, 3] == pytest.approx(0.25)  # below 13 (unknown = blocked), above 7
    free = small_world(unknown_is_free=True)
    assert not free.blocked[13] and free.blocked[7]
    assert free.world_id != world.world_id
    assert small_world().world_id == world.world_id
    assert world.world_id.startswith("map5x4-")
    assert small_world(distance_bins=3).feature_matrix.shape == (20, 7)
    assert small_world(world_id="mine").world_id == "mine"
    # Only an occupancy of at least the threshold blocks.
    assert not small_world(occupied_threshold=101).blocked[7]


def test_world_id_is_the_same_in_another_process():
    code = ("from lirl_ros.core.worlds.mapgen import generate_map; "
            "print(generate_map(30, 20, 5, 'terrain').world_id)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == generate_map(30, 20, 5, "terrain").world_id


def test_motion_model():
    world = small_world(determinism=0.6)
    mdp = world.mdp
    assert np.allclose(mdp.probabilities.sum(axis=2), 1.0)
    # State 6 (x=1, y=1): stay 6, y+1 11, x+1 blocked (7) -> 6, y-1 1, x-1 5.
    assert mdp.successors[6, 0].tolist() == [6, 11, 6, 1, 5]
    assert mdp.probabilities[6, 2].tolist() == pytest.approx([0.1, 0.1, 0.6, 0.1, 0.1])
    # State 19 (corner): y+1 and x+1 leave the map.
    assert mdp.successors[19, 0].tolist() == [19, 19, 19, 14, 18]
    free = ~world.blocked
    transition = mdp.transition.toarray().reshape(20, 5, 20)
    assert transition[free][:, :, world.blocked].max() == 0.0  # never entered from a free cell
    for s in (7, 13):  # absorbing
        assert transition[s, :, s] == pytest.approx(np.ones(5))


@pytest.mark.parametrize(
    ("occupancy", "layers", "message"),
    [
        (np.zeros(19), None, "occupancy must have 20 cells"),
        (np.full(20, 101), None, "occupancy must lie in -1..100"),
        (np.full(20, 0.5), None, "whole numbers"),
        (np.full(20, 100), None, "every one of the 20 cells is blocked"),
        (np.full(20, -1), None, "every one"),
        (np.zeros(20), {"a": np.zeros(3)}, "layer 'a' must be 20 numbers"),
        (np.zeros(20), {"a": np.full(20, np.inf)}, "infinite"),
        (np.zeros(20), {"": np.zeros(20)}, "non-empty"),
    ],
)
def test_bad_inputs(occupancy, layers, message):
    with pytest.raises(ValueError, match=message):
        MapWorld(GridGeometry(5, 4), occupancy, layers)


def test_bad_parameters_and_geometry():
    with pytest.raises(ValueError, match="origin"):
        GridGeometry(5, 4, 1.0, (math.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match="geometry must be a GridGeometry"):
        MapWorld((5, 4), np.zeros(20))
    for options, message in [({"determinism": 1.5}, "determinism"),
                             ({"discount": 1.0}, "discount"),
                             ({"occupied_threshold": 0}, "occupied_threshold"),
                             ({"distance_bins": -1}, "distance_bins"),
                             ({"true_reward": np.zeros(3)}, "true_reward")]:
        with pytest.raises(ValueError, match=message):
            small_world(**options)


def test_layer_from_occupancy():
    values = layer_from_occupancy(np.array([0, 50, 100, -1], dtype=np.int8))
    assert values[:3].tolist() == [0.0, 0.5, 1.0] and np.isnan(values[3])
    with pytest.raises(ValueError):
        layer_from_occupancy(np.array([101]))


def test_positions_to_cells_with_a_rotated_origin():
    # Origin at (10, 20) turned 90 degrees: the grid's x axis points along the map's +y, its
    # y axis along -x. Cell (i, j) centre = (10 - (j + 0.5), 20 + (i + 0.5)) at 1 m cells.
    geometry = GridGeometry(4, 3, 1.0, (10.0, 20.0, math.pi / 2))
    xy = np.array([[9.5, 20.5], [9.5, 23.5], [7.5, 20.5], [10.5, 20.5], [9.5, 24.5]])
    assert positions_to_cells(geometry, xy).tolist() == [0, 3, 8, -1, -1]
    assert np.allclose(geometry.cell_centres([0, 3, 8]), xy[:3])


def test_a_pose_on_a_cell_border_belongs_to_the_cell_above_it():
    geometry = GridGeometry(4, 4, 0.5, (1.0, 2.0, 0.0))
    # x = 1.5 is the border between columns 0 and 1; y = 3.0 between rows 1 and 2 (floor).
    xy = np.array([[1.5, 2.2], [1.2, 3.0], [1.5, 3.0], [1.0, 2.0], [3.0, 2.2], [2.999, 2.2]])
    assert positions_to_cells(geometry, xy).tolist() == [1, 8, 9, 0, -1, 3]
    # After a rotation floating point must not move a border pose: (0.3 * k) at 0.1 m.
    rotated = GridGeometry(10, 10, 0.1, (0.0, 0.0, math.pi / 6))
    centres = rotated.cell_centres([0])
    corner = np.array([[0.3 * math.cos(math.pi / 6), 0.3 * math.sin(math.pi / 6)]])
    assert positions_to_cells(rotated, centres).tolist() == [0]
    assert positions_to_cells(rotated, corner).tolist() == [3]


def test_merges_and_unit_moves():
    world = small_world()
    # Cell centres of 0 (1.25, 2.25), 1 (1.75, 2.25), 6 (1.75, 2.75), with repeats.
    xy = np.array([[1.2, 2.2], [1.3, 2.3], [1.7, 2.2], [1.8, 2.3], [1.7, 2.8], [1.7, 3.3]])
    result = world.path_to_demonstrations(xy)
    assert result.cuts == {}
    assert result.cells.tolist() == [0, 0, 1, 1, 6, 11]
    (states, actions), = result.demonstrations
    assert states.tolist() == [0, 1, 6] and actions.tolist() == [2, 1, 1]  # last cell dropped
    demos = result.with_proficiency(0.5)
    assert demos[0].proficiency == 0.5 and result.n_pairs == 3


def test_a_diagonal_jump_is_filled_with_unit_moves():
    geometry = GridGeometry(6, 6)
    world = MapWorld(geometry, np.zeros(36))
    # From (0.5, 0.5) to (3.5, 2.5): the line crosses x=1 (t=1/6), y=1 (t=1/4), x=2 (t=1/2),
    # y=2 (t=3/4), x=3 (t=5/6): cells (0,0) (1,0) (1,1) (2,1) (2,2) (3,2).
    result = world.path_to_demonstrations(np.array([[0.5, 0.5], [3.5, 2.5], [3.5, 3.5]]))
    (states, actions), = result.demonstrations
    assert states.tolist() == [0, 1, 7, 8, 14, 15] and actions.tolist() == [2, 1, 2, 1, 2, 1]
    # Exactly through a corner: (0.5, 0.5) -> (2.5, 2.5) crosses x=1 and y=1 at once; x first.
    (states, actions), = world.path_to_demonstrations(np.array([[0.5, 0.5], [2.5, 2.5]])) \
        .demonstrations
    assert states.tolist() == [0, 1, 7, 8] and actions.tolist() == [2, 1, 2, 1]
    # Going left and down.
    (states, actions), = world.path_to_demonstrations(np.array([[2.5, 2.5], [0.2, 0.5]])) \
        .demonstrations
    assert actions.tolist() == [4, 3, 4, 3] and states.tolist() == [14, 13, 7, 6]
    assert world.path_to_demonstrations(
        np.array([[0.5, 0.5], [5.5, 0.5]]), max_jump=3
    ).cuts == {"jump too long": 1, "too short": 2}


def test_cuts_off_the_map_in_obstacles_and_non_finite():
    world = small_world()
    centres = world.geometry.cell_centres
    row0 = centres([0, 1, 2, 3, 4])
    # 0 1 2 | off the map x2 | 4 3 ... ; then NaN; then 8 9 14 (9 -> 14 fine).
    xy = np.vstack([row0[:3], [[-5.0, 0.0], [100.0, 3.0]], centres([4, 3]), [[np.nan, 1.0]],
                    centres([8, 9, 14])])
    result = world.path_to_demonstrations(xy, min_steps=1)
    assert result.cuts == {"non-finite pose": 1, "off the map": 1}
    assert [s.tolist() for s, _ in result.demonstrations] == [[0, 1], [4], [8, 9]]
    assert [a.tolist() for _, a in result.demonstrations] == [[2, 2], [4], [2, 1]]
    # A pose in an obstacle (7) and a fill-in through one (6 -> 8 crosses 7).
    result = world.path_to_demonstrations(centres([5, 6, 7, 8, 9]), min_steps=1)
    assert result.cuts == {"in a blocked cell": 1}
    assert [s.tolist() for s, _ in result.demonstrations] == [[5], [8]]
    result = world.path_to_demonstrations(centres([0, 5, 6, 8, 9, 4]), min_steps=2)
    assert result.cuts == {"fill-in crosses a blocked cell": 1}
    assert [s.tolist() for s, _ in result.demonstrations] == [[0, 5], [8, 9]]
    # Pieces shorter than min_steps pairs are counted, not kept.
    result = world.path_to_demonstrations(centres([0, 1, 7, 9, 14]), min_steps=2)
    assert result.demonstrations == [] and result.cuts == {"in a blocked cell": 1,
                                                           "too short": 2}


def test_empty_and_degenerate_paths():
    world = small_world()
    empty = world.path_to_demonstrations(np.zeros((0, 2)))
    assert empty.demonstrations == [] and empty.cuts == {} and empty.cells.size == 0
    still = world.path_to_demonstrations(world.geometry.cell_centres([0, 0, 0]))
    assert still.demonstrations == [] and still.cuts == {"too short": 1}
    with pytest.raises(ValueError, match="positions must be"):
        world.path_to_demonstrations(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="min_steps"):
        world.path_to_demonstrations(np.zeros((3, 2)), min_steps=0)


def test_simulated_poses_come_back_as_the_same_moves():
    """Its speed: bench/bench_ingest.py --paths."""
    world = generate_map(40, 40, 3, "terrain")
    rng = np.random.default_rng(0)
    demos = sample_demonstrations(world.mdp, world.true_reward, 400, 250, 1.0, rng,
                                  start=start_distribution(world))
    states = np.concatenate([d.states for d in demos])
    poses = world.states_to_poses(states, rng)
    assert poses.shape[1] == 3 and len(poses) > 10**5 * 0.9
    assert np.all(np.isfinite(poses))
    result = world.path_to_demonstrations(poses, min_steps=1)
    # Demonstrations join end to start here, so a jump between two of them is filled in (or
    # cut); everywhere else the moves are the sampled ones with stays dropped.
    moved = states[np.concatenate([[True], np.diff(states) != 0])]
    recovered = np.concatenate([s for s, _ in result.demonstrations])
    assert len(recovered) >= 0.95 * (len(moved) - 1)
    # Every action is the unit move between consecutive states of its demonstration.
    for s, a in result.demonstrations[:50]:
        nxt = np.append(s[1:], -1)
        step = world.mdp.successors[s, a, a]
        assert np.all((step == nxt)[:-1])


def test_states_to_poses_by_hand():
    geometry = GridGeometry(5, 1, 2.0, (0.0, 0.0, 0.0))
    poses = MapWorld(geometry, np.zeros(5)).states_to_poses([0, 1, 2, 3], 0, noise=0.0,
                                                             repeat=0.0, skip=0.0)
    assert poses[:, :2].tolist() == [[1.0, 1.0], [3.0, 1.0], [5.0, 1.0], [7.0, 1.0]]
    assert np.allclose(poses[:, 2], 0.0)
    up = MapWorld(GridGeometry(1, 3), np.zeros(3)).states_to_poses([0, 1, 1, 2], 0, noise=0.4)
    assert np.allclose(up[:-1, 2], np.arctan2(np.diff(up[:, 1]), np.diff(up[:, 0])))
    assert up[-1, 2] == up[-2, 2]  # the last pose keeps the heading before it
    with pytest.raises(ValueError, match="noise"):
        MapWorld(geometry, np.zeros(5)).states_to_poses([0], 0, noise=0.5)


@pytest.mark.parametrize("kind", ["rooms", "terrain"])
def test_generated_maps(kind):
    world = generate_map(48, 32, 7, kind)
    again = generate_map(48, 32, 7, kind)
    assert world.world_id == again.world_id
    assert np.array_equal(world.true_reward, again.true_reward)
    assert generate_map(48, 32, 8, kind).world_id != world.world_id
    check_world(world)
    truth = world.true_reward
    assert truth.min() >= -10.0 and truth.max() <= 5.0
    free = ~world.blocked
    assert 0.05 < world.blocked.mean() < 0.4
    assert truth[free].max() == 5.0 and truth[free].min() < -5.0
    assert {"roughness", "preferred_lane"} <= set(world.feature_names)
    assert world.geometry.resolution == 0.1
    with pytest.raises(ValueError):
        generate_map(48, 32, 7, "caves")


def test_a_200_by_200_map_builds_with_a_sparse_layout():
    """Build time is measured in bench/bench_engine.py (docs/maps.md, 'Build time')."""
    world = generate_map(200, 200, 0, "rooms")
    again = MapWorld(world.geometry, world.occupancy, world.layers)
    assert again.n_states == 40_000 and again.world_id == world.world_id
    layout = again.mdp._system
    np.testing.assert_array_equal(np.sort(layout.order), np.arange(40_000))
    uniform = np.full((40_000, again.mdp.n_actions), 1.0 / again.mdp.n_actions)
    assert np.all(np.isfinite(again.mdp.occupancy(uniform, np.full(40_000, 1 / 40_000))))


def test_goal_directed_fits_never_build_the_wandering_models_solver_layout():
    """The occupancy solver's layout is most of a large MDP's build (docs/maps.md, 'Build
    time'): built on first use, so a goal-conditioned fit, which never solves it, never pays."""
    world = generate_map(40, 30, 2, "terrain")
    rng = np.random.default_rng(0)
    demos = route_demonstrations(world, drive_routes(world, 1.0, 4, rng), 1.0)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, world.mdp.n_actions,
                                                     world.mdp.discount)
    for algorithm, options in (("lirl", {"scheme": "single"}), ("maxent", {})):
        result = fit(algorithm, world.mdp, world.feature_matrix, counts, **options)
        assert np.all(np.isfinite(result.reward))
    assert world.mdp._layout is None
    uniform = np.full((world.n_states, world.mdp.n_actions), 1.0 / world.mdp.n_actions)
    occupancy = world.mdp.occupancy(uniform, np.full(world.n_states, 1.0 / world.n_states))
    assert np.all(np.isfinite(occupancy)) and world.mdp._layout is not None
    assert world.mdp._system is world.mdp._layout  # built once


def test_lirl_learns_a_generated_map():
    world = generate_map(24, 24, 0, "rooms")
    start = start_distribution(world)
    demos = sample_demonstrations(world.mdp, world.true_reward, 64, 12, 1.0, 1, start=start)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, 5, world.mdp.discount)
    result = fit("lirl", world.mdp, world.feature_matrix, counts, scheme="single")
    learned = evd(world.mdp, world.true_reward, result.reward, start=start)
    zero = evd(world.mdp, world.true_reward, np.zeros(world.n_states), start=start)
    assert learned < 0.2 * zero, (learned, zero)


def test_a_fill_in_over_max_steps_is_refused_before_any_cell_is_built(monkeypatch):
    import tracemalloc

    from lirl_ros.core.worlds import mapworld

    geometry = GridGeometry(400, 400)
    blocked = np.zeros(geometry.n_cells, dtype=bool)
    corners = np.array([[0.5, 0.5], [399.5, 399.5]])
    xy = np.tile(corners, (6_300, 1))  # 12,599 jumps of 798 moves: about 10^7 fill-in cells
    within = mapworld.convert_path(geometry, blocked, xy[:3], max_steps=20_000)
    unbounded = mapworld.convert_path(geometry, blocked, xy[:3])  # the same below the limit
    assert within.too_long == 0 and within.cuts == unbounded.cuts
    assert np.array_equal(within.cells, unbounded.cells)
    for (s, a), (s0, a0) in zip(within.demonstrations, unbounded.demonstrations, strict=True):
        assert np.array_equal(s, s0) and np.array_equal(a, a0)

    def never(*args, **kwargs):
        raise AssertionError("the fill-in was built before the limit was checked")

    monkeypatch.setattr(mapworld, "_supercover", never)
    tracemalloc.start()
    try:
        refused = mapworld.convert_path(geometry, blocked, xy, max_steps=20_000)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20_000_000, peak  # the supercover alone would take gigabytes
    assert refused.demonstrations == [] and refused.cuts == {}
    assert refused.too_long == 12_599 * 798


def test_map_cell_features_are_built_once_per_world_and_read_only() -> None:
    """A learner draws each refit's cost map per map cell on the same world: the map cells'
    features (a distance transform over the whole map) are built once, not per publish."""
    from lirl_ros.core.worlds.mapworld import map_cell_features, pooled_map_world
    from lirl_ros.core.worlds.zones import zoned_map

    fine = zoned_map(24, 16, 1, "terrain", resolution=0.05)
    pooled = pooled_map_world(fine.geometry, fine.occupancy, fine.layers, 0.2)
    first = map_cell_features(pooled)
    assert first is not None and map_cell_features(pooled) is first
    assert not first.feature_matrix.flags.writeable
    other = pooled_map_world(fine.geometry, fine.occupancy, fine.layers, 0.2)
    again = map_cell_features(other)
    assert again is not first
    np.testing.assert_array_equal(again.feature_matrix, first.feature_matrix)


def test_an_8_connected_map_moves_diagonally_but_never_cuts_a_wall_corner():
    world = small_world(determinism=0.6, moves=8)
    mdp = world.mdp
    assert mdp.n_actions == 9 and mdp.step_lengths.tolist() == pytest.approx(
        [0, 1, 1, 1, 1, *[math.sqrt(2)] * 4])
    assert np.allclose(mdp.probabilities.sum(axis=2), 1.0)
    intended = mdp.successors[np.arange(20)[:, None], np.arange(9), np.arange(9)]
    # State 6 (x=1, y=1) beside the wall at 7: (+1, +1) -> 12 passes 7's corner, refused;
    # (+1, -1) -> 2 too; (-1, -1) -> 0 and (-1, +1) -> 10 are open.
    assert intended[6].tolist() == [6, 11, 6, 1, 5, 6, 6, 0, 10]
    assert mdp.probabilities[6, 5, 5] == pytest.approx(0.6)
    assert mdp.probabilities[6, 5, 0] == pytest.approx(0.05)
    # State 0 (corner of the map): only (+1, +1) -> 6 of the diagonals.
    assert intended[0].tolist() == [0, 5, 1, 0, 0, 6, 0, 0, 0]
    free = ~world.blocked
    transition = mdp.transition.toarray().reshape(20, 9, 20)
    assert transition[free][:, :, world.blocked].max() == 0.0
    assert world.world_id != small_world(determinism=0.6).world_id  # another MDP
    with pytest.raises(ValueError, match="moves must be 4 or 8"):
        small_world(moves=6)


def test_an_8_connected_map_takes_a_drive_s_corners_as_diagonal_moves():
    geometry = GridGeometry(6, 6)
    world = MapWorld(geometry, np.zeros(36), moves=8)
    # Exactly through corners (0.5, 0.5) -> (3.5, 3.5): cells 0 1 7 8 14 15 21 by the
    # supercover, three diagonal moves.
    corners = np.array([[0.5, 0.5], [3.5, 3.5]])
    (states, actions), = world.path_to_demonstrations(corners).demonstrations
    assert states.tolist() == [0, 7, 14] and actions.tolist() == [5, 5, 5]
    # A staircase of unit moves (cells 0 1 7 8 14 15) becomes every other corner diagonal.
    (states, actions), = world.path_to_demonstrations(np.array([[0.5, 0.5], [3.5, 2.5]])) \
        .demonstrations
    assert states.tolist() == [0, 7, 14] and actions.tolist() == [5, 5, 2]
    # A wall at 13 = (1, 2): 7 -> 14 would pass its corner, so 7 -> 8 stays a unit move.
    occupancy = np.zeros(36)
    occupancy[13] = 100
    walled = MapWorld(geometry, occupancy, moves=8)
    (states, actions), = walled.path_to_demonstrations(corners).demonstrations
    assert states.tolist() == [0, 7, 8, 15] and actions.tolist() == [5, 2, 5, 1]
    for s, a in zip(states, actions):
        assert walled.mdp.successors[s, a, a] != s  # every move is one the MDP makes
