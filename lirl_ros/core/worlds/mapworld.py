"""A World built from an occupancy grid and feature layers of one geometry (docs/maps.md).

State s = y * width + x, nav_msgs/OccupancyGrid's order. Motion is objectworld's: actions stay,
y+1, x+1, y-1, x-1; the intended outcome with probability ``determinism``, each other action's
outcome with (1 - determinism) / 4; a move off the map or into a blocked cell stays, and a
blocked cell is absorbing. Features: each layer's value (with an "unknown" indicator where the
layer has NaN), the clearance from the cell's centre to the nearest blocked cell's edge in
metres and [clearance < k * 0.1 m] for k = 1..distance_bins: metric, so that a reward learned
at one resolution means the same at another (core.worlds.features). Driven paths become
demonstrations with ``path_to_demonstrations``.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import weakref
from collections.abc import Mapping
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from lirl_ros.core.engine.demos import END_GOAL, Demonstration
from lirl_ros.core.engine.mdp import MDP
from lirl_ros.core.worlds.features import (
    CLEARANCE,
    clearance_bins,
    duplicate_names,
    unknown_indicator,
)
from lirl_ros.core.worlds.objectworld import ACTION_OFFSETS
from lirl_ros.core.worlds.pooling import MapCells, Pooling
from lirl_ros.core.worlds.world import GridGeometry

__all__ = [
    "CUT_REASONS",
    "DEFAULT_DISTANCE_BINS",
    "DEFAULT_MOVES",
    "MapCellFeatures",
    "MapWorld",
    "PathConversion",
    "blocked_cells",
    "layer_from_occupancy",
    "local_cells",
    "map_cell_features",
    "pooled_map_world",
    "positions_to_cells",
    "states_to_poses",
]

DEFAULT_DISTANCE_BINS = 10
#: A map world's grid moves when none are given: 4 or 8 (docs/maps.md, 'Diagonal moves').
DEFAULT_MOVES = 4
#: A pose within this many cells of a cell border counts as on it (floating point after the
#: origin's rotation must not move a pose that lies exactly on a border).
BORDER_TOLERANCE = 1e-9
#: Why a path was cut, in the order PathConversion.cuts lists them.
CUT_REASONS = (
    "non-finite pose",
    "off the map",
    "in a blocked cell",
    "fill-in crosses a blocked cell",
    "jump too long",
    "too short",
)
#: The diagonal moves of an 8-connected map, actions 5..8 after objectworld's five.
DIAGONAL_OFFSETS = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=np.int64)
#: The action of a step (dx, dy), indexed [dx + 1, dy + 1] (diagonals used only where the map
#: has them; a stay is action 0).
_ACTION_OF_STEP = np.zeros((3, 3), dtype=np.int64)
_ACTION_OF_STEP[tuple((np.vstack([ACTION_OFFSETS, DIAGONAL_OFFSETS]) + 1).T)] = np.arange(9)


def layer_from_occupancy(values: np.ndarray) -> np.ndarray:
    """An OccupancyGrid-style int8 layer as feature values: v / 100, unknown (-1) as NaN."""
    values = np.asarray(values)
    if values.dtype.kind not in "iu":
        raise ValueError(f"occupancy-style layer values must be integers, got {values.dtype}")
    values = values.astype(np.int64).ravel()
    if values.size and (values.min() < -1 or values.max() > 100):
        raise ValueError("occupancy-style layer values must lie in -1..100")
    return np.where(values < 0, np.nan, values / 100.0)


def local_cells(geometry: GridGeometry, xy: np.ndarray) -> np.ndarray:
    """(N, 2) map-frame positions in the grid frame, in cells (continuous; cell (i, j) spans
    [i, i+1) x [j, j+1))."""
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] < 2:
        raise ValueError(f"positions must be (N, 2) (or (N, 3) poses), got {xy.shape}")
    x0, y0, yaw = geometry.origin
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = xy[:, 0] - x0, xy[:, 1] - y0
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy]) / geometry.resolution


def positions_to_cells(geometry: GridGeometry, xy: np.ndarray) -> np.ndarray:
    """The state of each map-frame position, -1 where it is off the map or not finite.

    Floor convention: a pose on a border belongs to the cell above/right of it (x = k * res
    is in column k), so the map's own far edges (x = width * res) are off the map.
    """
    return _cells(geometry, local_cells(geometry, xy))[0]


def _cells(geometry: GridGeometry, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States (-1 off the map / non-finite) and (N, 2) integer cell coordinates."""
    finite = np.all(np.isfinite(local), axis=1)
    index = np.zeros(local.shape, dtype=np.int64)
    index[finite] = np.floor(local[finite] + BORDER_TOLERANCE).astype(np.int64)
    inside = (
        finite
        & (index[:, 0] >= 0) & (index[:, 0] < geometry.width)
        & (index[:, 1] >= 0) & (index[:, 1] < geometry.height)
    )
    states = np.where(inside, index[:, 1] * geometry.width + index[:, 0], -1)
    return states, index


@dataclass(frozen=True)
class PathConversion:
    """A driven path as demonstrations: every (state, action) pair is an observed unit move.

    ``demonstrations`` holds (states, actions) per usable segment (the segment's last cell is
    not a state: its move was never seen); ``cuts`` counts each reason a path was cut
    (CUT_REASONS); ``cells`` is each pose's state, -1 where the pose was unusable.
    ``too_long`` is the path's steps, fill-in included, where they passed ``max_steps``: then
    nothing was filled in or cut (no demonstrations, no cuts); 0 for a converted path.
    """

    demonstrations: list[tuple[np.ndarray, np.ndarray]]
    cuts: dict[str, int]
    cells: np.ndarray
    too_long: int = 0

    @property
    def n_pairs(self) -> int:
        return sum(len(states) for states, _ in self.demonstrations)

    def with_proficiency(self, proficiency: float) -> list[Demonstration]:
        """The segments as core demonstrations of one demonstrator, each heading for where it
        ends (a drive stops where it was going: core.engine.goals)."""
        return [Demonstration(s, a, proficiency, goal=END_GOAL) for s, a in self.demonstrations]


@dataclass(frozen=True, eq=False)
class MapWorld:
    """An occupancy grid (int (S,) in -1..100, -1 unknown) and named layers (float (S,), NaN
    unknown) as a World; see the module docstring. world_id is map_world_id's unless given."""

    geometry: GridGeometry
    occupancy: np.ndarray
    layers: Mapping[str, np.ndarray] | None = None
    _: KW_ONLY
    determinism: float = 0.7
    discount: float = 0.9
    occupied_threshold: int = 65
    unknown_is_free: bool = False
    distance_bins: int = DEFAULT_DISTANCE_BINS
    #: 4: unit moves along the axes (objectworld's); 8: diagonal moves too, sqrt 2 long, as a
    #: grid planner routes (docs/maps.md, 'Diagonal moves').
    moves: int = DEFAULT_MOVES
    true_reward: np.ndarray | None = None
    world_id: str = ""
    #: Where the cells came from when they pool a finer map (pooled_map_world); None: the map's.
    map_cells: MapCells | None = None
    blocked: np.ndarray = field(init=False, repr=False)
    mdp: MDP = field(init=False, repr=False)
    feature_matrix: np.ndarray = field(init=False, repr=False)
    feature_names: tuple[str, ...] = field(init=False, repr=False)
    obstacle_distance: np.ndarray = field(init=False, repr=False)  # (S,) in cells

    def __post_init__(self) -> None:
        geometry = self.geometry
        if not isinstance(geometry, GridGeometry):
            raise ValueError(f"geometry must be a GridGeometry, got {type(geometry).__name__}")
        n = geometry.n_cells
        occupancy = _occupancy(self.occupancy, geometry)
        layers = {
            _layer_name(name): _layer(name, values, geometry)
            for name, values in (self.layers or {}).items()
        }
        if not 0.0 <= self.determinism <= 1.0:
            raise ValueError(f"determinism must lie in [0, 1], got {self.determinism}")
        if not 0.0 <= self.discount < 1.0:
            raise ValueError(f"discount must lie in [0, 1), got {self.discount}")
        if int(self.occupied_threshold) != self.occupied_threshold or not (
            1 <= self.occupied_threshold <= 101
        ):
            raise ValueError(
                f"occupied_threshold must be an integer in 1..101, got {self.occupied_threshold}"
            )
        if self.moves not in (4, 8):
            raise ValueError(f"moves must be 4 or 8, got {self.moves!r}")
        if int(self.distance_bins) != self.distance_bins or self.distance_bins < 0:
            raise ValueError(f"distance_bins must be a whole number >= 0, got {self.distance_bins}")
        blocked = blocked_cells(occupancy, self.occupied_threshold, self.unknown_is_free)
        if blocked.all():
            raise ValueError(f"every one of the {n} cells is blocked")
        truth = self.true_reward
        if truth is not None:
            truth = np.array(truth, dtype=np.float64)
            if truth.shape != (n,) or not np.all(np.isfinite(truth)):
                raise ValueError(f"true_reward must be ({n},) finite values, got {truth.shape}")
            truth.flags.writeable = False
        for array in (occupancy, blocked, *layers.values()):
            array.flags.writeable = False
        set_ = object.__setattr__
        set_(self, "occupancy", occupancy)
        set_(self, "layers", layers)
        set_(self, "true_reward", truth)
        set_(self, "blocked", blocked)
        set_(self, "occupied_threshold", int(self.occupied_threshold))
        set_(self, "distance_bins", int(self.distance_bins))
        set_(self, "unknown_is_free", bool(self.unknown_is_free))
        if self.map_cells is not None and self.map_cells.pooling.cells != geometry:
            raise ValueError("map_cells' learning grid is not this world's geometry")
        set_(self, "mdp", map_mdp(geometry.width, geometry.height, blocked,
                                  self.determinism, self.discount, self.moves))
        distance = obstacle_distance(geometry.width, geometry.height, blocked)
        set_(self, "obstacle_distance", distance)
        features, names = _features(layers, obstacle_clearance(geometry, blocked),
                                    self.distance_bins)
        features.flags.writeable = False
        set_(self, "feature_matrix", features)
        set_(self, "feature_names", names)
        if not self.world_id:
            set_(self, "world_id", map_world_id(self))

    @property
    def n_states(self) -> int:
        return self.geometry.n_cells

    @property
    def free(self) -> np.ndarray:
        return ~self.blocked

    def path_to_demonstrations(
        self, xy: np.ndarray, *, min_steps: int = 2, max_jump: int | None = None,
        max_steps: int | None = None,
    ) -> PathConversion:
        """Map-frame positions ((N, 2), or (N, 3) poses whose yaw is ignored) as demonstrations.

        Poses in one cell merge; a jump to a cell further than one unit move is filled in
        with the cells the straight line between the two positions passes through (4-connected
        supercover, ties to the x move first), each a unit move. A non-finite pose, one off the
        map, one in a blocked cell, a fill-in through a blocked cell or (max_jump) a jump of
        more than max_jump unit moves cuts the path; segments with fewer than min_steps
        (state, action) pairs are dropped as "too short". A path of more than max_steps unit
        moves, fill-in included, counted from its positions, is not converted (``too_long``).
        """
        return convert_path(self.geometry, self.blocked, xy, min_steps=min_steps,
                            max_jump=max_jump, max_steps=max_steps, moves=self.moves)

    def states_to_poses(
        self, states: np.ndarray, rng: np.random.Generator | int | None = None,
        noise: float = 0.25, repeat: float = 0.3, skip: float = 0.2,
    ) -> np.ndarray:
        """A simulated driver's (N, 3) x, y, yaw poses along a state sequence (states_to_poses)."""
        return states_to_poses(self.geometry, states, rng, noise, repeat, skip)


def blocked_cells(occupancy: np.ndarray, occupied_threshold: int,
                  unknown_is_free: bool) -> np.ndarray:
    """The one rule for blocked cells: occupied at or above the threshold, or unknown (-1)
    unless unknown counts as free."""
    occupancy = np.asarray(occupancy)
    blocked = occupancy >= occupied_threshold
    if not unknown_is_free:
        blocked |= occupancy < 0
    return blocked


def pooled_map_world(geometry: GridGeometry, occupancy: np.ndarray,
                     layers: Mapping[str, np.ndarray] | None, cell_size: float | None,
                     **options: Any) -> MapWorld:
    """A MapWorld on learning cells of `cell_size` metres pooled from a map (the rule:
    core.worlds.pooling); at the map's own resolution (or None) the map's own MapWorld.
    Options go to MapWorld; a truth must be given per learning cell."""
    pooling = Pooling.for_cell_size(geometry, cell_size)
    if pooling.factor == 1:
        return MapWorld(geometry, occupancy, layers, **options)
    threshold = int(options.get("occupied_threshold", 65))
    fine = _occupancy(occupancy, geometry)
    map_blocked = blocked_cells(fine, threshold, bool(options.get("unknown_is_free", False)))
    map_layers = {_layer_name(name): _layer(_layer_name(name), values, geometry)
                  for name, values in (layers or {}).items()}
    pooled_layers = {name: pooling.layer(values) for name, values in map_layers.items()}
    return MapWorld(pooling.cells, pooling.occupancy(fine, threshold), pooled_layers,
                    map_cells=MapCells(pooling, map_blocked, map_layers), **options)


@dataclass(frozen=True)
class MapCellFeatures:
    """A pooled world's features on the map's own cells, by the same rule as its learning
    cells' (a World's feature view: what a model learned on the learning cells is applied to,
    core.algorithms.transfer)."""

    feature_matrix: np.ndarray
    feature_names: tuple[str, ...]
    blocked: np.ndarray


#: The last world's map-cell features (weakly held world, features): a learner publishes
#: each refit's cost map on the same world, and one map's features are kept, not every map's.
_LAST_MAP_CELL_FEATURES: list[tuple[Any, MapCellFeatures]] = []


def map_cell_features(world: Any) -> MapCellFeatures | None:
    """The features of a world pooled from a map (a MapWorld, or one loaded from its
    WORLD.npz) on that map's cells; None for a world on the map's own cells (its features are
    those) or one whose map layers were not kept. The worlds are immutable, so the last
    world's (read-only) features are reused while it lives."""
    cells = getattr(world, "map_cells", None)
    if cells is None or cells.pooling.factor == 1 or cells.map_layers is None:
        return None
    for ref, cached in _LAST_MAP_CELL_FEATURES:
        if ref() is world:
            return cached
    names = set(world.feature_names)
    bins = sum(name in names for _, name in clearance_bins(len(names)))
    clearance = obstacle_clearance(cells.pooling.map, cells.map_blocked)
    features, names = _features(dict(cells.map_layers), clearance, bins)
    features.flags.writeable = False
    found = MapCellFeatures(features, names, cells.map_blocked)
    with contextlib.suppress(TypeError):  # a world that takes no weak reference: not kept
        _LAST_MAP_CELL_FEATURES[:] = [(weakref.ref(world), found)]
    return found


def _occupancy(values: np.ndarray, geometry: GridGeometry) -> np.ndarray:
    array = np.asarray(values)
    if array.size != geometry.n_cells or array.ndim not in (1, 2) or (
        array.ndim == 2 and array.shape != (geometry.height, geometry.width)
    ):
        raise ValueError(
            f"occupancy must have {geometry.n_cells} cells ({geometry.width}x{geometry.height}), "
            f"got shape {array.shape}"
        )
    if array.dtype.kind == "f":
        if not np.all(np.isfinite(array)) or np.any(array != np.round(array)):
            raise ValueError("occupancy must hold whole numbers in -1..100")
    elif array.dtype.kind not in "iu":
        raise ValueError(f"occupancy must be integers in -1..100, got dtype {array.dtype}")
    array = array.astype(np.int16).ravel()
    if array.min() < -1 or array.max() > 100:
        raise ValueError(
            f"occupancy must lie in -1..100, got values {int(array.min())}..{int(array.max())}"
        )
    return array


def _layer_name(name: object) -> str:
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"layer names must be non-empty strings, got {name!r}")
    return name


def _layer(name: str, values: np.ndarray, geometry: GridGeometry) -> np.ndarray:
    array = np.asarray(values)
    if array.dtype.kind not in "iuf" or array.size != geometry.n_cells or array.ndim not in (1, 2):
        raise ValueError(
            f"layer {name!r} must be {geometry.n_cells} numbers "
            f"({geometry.width}x{geometry.height}), got shape {array.shape}, dtype {array.dtype}"
        )
    array = np.array(array, dtype=np.float64).ravel()
    if np.any(np.isinf(array)):
        raise ValueError(f"layer {name!r} has infinite values (use NaN for unknown)")
    return array


def map_mdp(
    width: int, height: int, blocked: np.ndarray, determinism: float, discount: float,
    moves: int = DEFAULT_MOVES,
) -> MDP:
    """The grid MDP of the module docstring, vectorised over cells (no S x S array)."""
    offsets = action_offsets(moves)
    n_states, n_actions = width * height, len(offsets)
    states = np.arange(n_states)
    x, y = states % width, states // width

    def target_of(dx: int, dy: int) -> np.ndarray:
        nx, ny = x + dx, y + dy
        inside = (nx >= 0) & (nx < width) & (ny >= 0) & (ny < height)
        target = np.where(inside, ny * width + nx, states)
        return np.where(blocked[target], states, target)

    outcome = np.empty((n_states, n_actions), dtype=np.int64)
    for a, (dx, dy) in enumerate(offsets):  # five or nine actions, not cells
        outcome[:, a] = target_of(dx, dy)
        if dx and dy:  # no corner cut: both cells beside a diagonal move are free
            beside = (target_of(dx, 0) != states) & (target_of(0, dy) != states)
            outcome[:, a] = np.where(beside, outcome[:, a], states)
    outcome[blocked] = states[blocked, None]  # absorbing
    # Successor k of (s, a) is the outcome of action k; the intended one carries determinism.
    successors = np.broadcast_to(outcome[:, None, :], (n_states, n_actions, n_actions))
    probability = np.full((n_actions, n_actions), (1.0 - determinism) / (n_actions - 1))
    np.fill_diagonal(probability, determinism)
    probabilities = np.broadcast_to(probability, (n_states, n_actions, n_actions))
    lengths = None if moves == 4 else np.hypot(offsets[:, 0], offsets[:, 1])
    return MDP(successors, probabilities, discount, lengths)


def action_offsets(moves: int) -> np.ndarray:
    """The (dx, dy) of each action: objectworld's five (stay and the four unit moves), then
    with moves=8 the diagonals (+1, +1), (+1, -1), (-1, -1), (-1, +1)."""
    if moves == 4:
        return ACTION_OFFSETS
    if moves == 8:
        return np.vstack([ACTION_OFFSETS, DIAGONAL_OFFSETS])
    raise ValueError(f"moves must be 4 or 8, got {moves!r}")


def obstacle_distance(width: int, height: int, blocked: np.ndarray) -> np.ndarray:
    """Euclidean distance in cells from each cell centre to the nearest blocked cell's; the
    outside of the map counts as blocked (a move off the map is refused like one into a wall)."""
    padded = np.zeros((height + 2, width + 2), dtype=bool)
    padded[1:-1, 1:-1] = ~blocked.reshape(height, width)
    return ndimage.distance_transform_edt(padded)[1:-1, 1:-1].ravel()


def obstacle_clearance(geometry: GridGeometry, blocked: np.ndarray) -> np.ndarray:
    """Metres from each cell's centre to the nearest blocked cell's square (0 on a blocked
    cell; the outside of the map counts as blocked): the nearest blocked centre's offset less
    half a cell on each axis, so that a point's clearance is about the same at any resolution
    (centre to centre it would grow by half a cell with the cell)."""
    width, height = geometry.width, geometry.height
    padded = np.zeros((height + 2, width + 2), dtype=bool)
    padded[1:-1, 1:-1] = ~blocked.reshape(height, width)
    _, (rows, cols) = ndimage.distance_transform_edt(padded, return_indices=True)
    ys, xs = np.mgrid[1 : height + 1, 1 : width + 1]
    dy = np.maximum(np.abs(rows[1:-1, 1:-1] - ys) - 0.5, 0.0)
    dx = np.maximum(np.abs(cols[1:-1, 1:-1] - xs) - 0.5, 0.0)
    clearance = np.hypot(dx, dy).ravel() * geometry.resolution
    return np.where(blocked, 0.0, clearance)


def _features(
    layers: dict[str, np.ndarray], clearance: np.ndarray, bins: int
) -> tuple[np.ndarray, tuple[str, ...]]:
    columns: list[np.ndarray] = []
    names: list[str] = []
    for name, values in layers.items():
        unknown = np.isnan(values)
        columns.append(np.where(unknown, 0.0, values))
        names.append(name)
        if unknown.any():
            columns.append(unknown.astype(np.float64))
            names.append(unknown_indicator(name))
    columns.append(clearance)
    names.append(CLEARANCE)
    for threshold, name in clearance_bins(bins):
        columns.append((clearance < threshold).astype(np.float64))
        names.append(name)
    twice = duplicate_names(names)
    if twice:  # a layer named like another's indicator or like a clearance feature
        raise ValueError(f"feature name {twice[0]!r} would name two columns; rename the layer")
    return np.column_stack(columns), tuple(names)


def map_world_id(world: MapWorld) -> str:
    """'map<W>x<H>-' plus a hash of geometry, occupancy, layers and the MDP/feature parameters.

    Deterministic across processes; the true reward is not part of it, so a learner that
    rebuilds the world from the map alone agrees on the id with the simulator that holds the
    truth. Layers count by content and order, not by name: the same layers published under
    other topic names are the same problem.
    """
    g = world.geometry
    digest = hashlib.sha256()
    digest.update(
        f"{g.width}|{g.height}|{float(g.resolution)!r}|"
        f"{'|'.join(repr(float(v)) for v in g.origin)}|{float(world.determinism)!r}|"
        f"{float(world.discount)!r}|{world.occupied_threshold}|{world.unknown_is_free}|"
        f"{world.distance_bins}|".encode()
    )
    digest.update(np.ascontiguousarray(world.occupancy, dtype="<i2").tobytes())
    for values in world.layers.values():
        digest.update(b"|layer|")
        canonical = np.where(np.isnan(values), np.nan, values)  # one NaN bit pattern
        digest.update(np.ascontiguousarray(canonical, dtype="<f8").tobytes())
    if world.map_cells is not None:  # pooled: two maps pooling alike are still two problems
        m = world.map_cells.pooling.map
        digest.update(f"|pooled|{m.width}|{m.height}|{float(m.resolution)!r}|".encode())
        digest.update(np.packbits(world.map_cells.map_blocked).tobytes())
    if world.moves != 4:  # another MDP (4-connected ids are what they were)
        digest.update(f"|moves|{world.moves}|".encode())
    return f"map{g.width}x{g.height}-{digest.hexdigest()[:12]}"


def convert_path(
    geometry: GridGeometry, blocked: np.ndarray, xy: np.ndarray, *,
    min_steps: int = 2, max_jump: int | None = None, max_steps: int | None = None,
    moves: int = DEFAULT_MOVES,
) -> PathConversion:
    """MapWorld.path_to_demonstrations for any geometry and blocked mask (vectorised)."""
    action_offsets(moves)  # 4 or 8
    if min_steps < 1:
        raise ValueError(f"min_steps must be at least 1, got {min_steps}")
    xy = np.asarray(xy, dtype=np.float64)
    if xy.size == 0:
        return PathConversion([], {}, np.zeros(0, dtype=np.int64))
    local = local_cells(geometry, xy)
    cells, index = _cells(geometry, local)
    n = len(cells)
    finite = np.all(np.isfinite(local), axis=1)
    usable = cells >= 0
    usable[usable] = ~blocked[cells[usable]]
    reason = np.full(n, -1)  # index into CUT_REASONS of each unusable pose
    reason[~usable] = 2
    reason[(cells < 0) & finite] = 1
    reason[~finite] = 0
    cuts: dict[str, int] = {}
    # A run of consecutive unusable poses with one reason is one cut.
    starts_run = (reason >= 0) & np.concatenate([[True], reason[1:] != reason[:-1]])
    for code in np.unique(reason[starts_run]):
        cuts[CUT_REASONS[code]] = int(np.sum(reason[starts_run] == code))
    cells = np.where(usable, cells, -1)

    # Links between consecutive usable poses; a link into pose i from pose i - 1.
    link = np.zeros(n, dtype=bool)
    link[1:] = usable[1:] & usable[:-1]
    step = np.zeros((n, 2), dtype=np.int64)
    step[1:] = index[1:] - index[:-1]
    step_moves = np.abs(step).sum(axis=1)
    fill = link & (step_moves > 1)
    breaks = ~link & usable  # a usable pose that starts a new segment
    if max_jump is not None:
        too_long = fill & (step_moves > max_jump)
        if too_long.any():
            cuts[CUT_REASONS[4]] = int(too_long.sum())
        breaks |= too_long
        fill &= ~too_long
    # The fill-in's size is known from the positions: bound it before any cell is built.
    steps = int(step_moves[link & ~breaks].sum())
    if max_steps is not None and steps > max_steps:
        return PathConversion([], {}, cells, too_long=steps)
    fill_cells, fill_pose, fill_order = _supercover(
        local, index, np.flatnonzero(fill), geometry.width
    )
    crossing = np.zeros(n, dtype=bool)
    if fill_cells.size:
        crossing[np.unique(fill_pose[blocked[fill_cells]])] = True
        if crossing.any():
            cuts[CUT_REASONS[3]] = int(crossing.sum())
        keep = ~crossing[fill_pose]
        fill_cells, fill_pose, fill_order = fill_cells[keep], fill_pose[keep], fill_order[keep]
    breaks |= crossing
    # Emitted cells in path order: each pose that starts a segment or makes a unit move
    # emits its own cell; a filled jump emits its in-between cells, then the pose's.
    own = breaks | (link & (step_moves >= 1) & ~crossing)
    pose = np.concatenate([np.flatnonzero(own), fill_pose])
    order = np.concatenate([np.full(int(own.sum()), np.iinfo(np.int64).max), fill_order])
    emitted = np.concatenate([cells[own], fill_cells])
    sort = np.lexsort((order, pose))
    pose, emitted = pose[sort], emitted[sort]
    segment = np.cumsum(breaks)[pose]
    boundaries = np.flatnonzero(np.diff(segment)) + 1
    demonstrations: list[tuple[np.ndarray, np.ndarray]] = []
    too_short = 0
    width = geometry.width
    for part in np.split(emitted, boundaries):
        if moves == 8:
            part = diagonal_shortcuts(part, width, blocked)
        if len(part) - 1 < min_steps:
            too_short += 1
            continue
        dx = np.diff(part % width)
        dy = np.diff(part // width)
        actions = _ACTION_OF_STEP[dx + 1, dy + 1]
        demonstrations.append((part[:-1].astype(np.int64), actions.astype(np.int64)))
    if too_short:
        cuts[CUT_REASONS[5]] = too_short
    cuts = {r: cuts[r] for r in CUT_REASONS if r in cuts}
    return PathConversion(demonstrations, cuts, cells)


def diagonal_shortcuts(cells: np.ndarray, width: int, blocked: np.ndarray) -> np.ndarray:
    """A 4-connected cell path with each corner (a unit move, then one at right angles) taken
    as the one diagonal move an 8-connected map has, where the other cell beside it is free
    too (no corner of a wall cut); along a staircase every other corner, from the first."""
    cells = np.asarray(cells, dtype=np.int64)
    if len(cells) < 3:
        return cells
    x, y = cells % width, cells // width
    before, after = cells[:-2], cells[2:]
    corner = (np.abs(x[2:] - x[:-2]) == 1) & (np.abs(y[2:] - y[:-2]) == 1)
    # The other cell beside the diagonal: the first cell moved by the second move.
    other = before + (after - cells[1:-1])
    corner &= ~blocked[np.where(corner, other, 0)]
    if not corner.any():
        return cells
    # In a run of consecutive corners, taking one uses the next one's first move: every other.
    run_start = corner & ~np.concatenate([[False], corner[:-1]])
    run_id = np.cumsum(run_start)
    first_of_run = np.flatnonzero(run_start)
    rank = np.arange(len(corner)) - first_of_run[np.maximum(run_id - 1, 0)]
    take = corner & (rank % 2 == 0)
    keep = np.ones(len(cells), bool)
    keep[1:-1] = ~take
    return cells[keep]


def _supercover(
    local: np.ndarray, index: np.ndarray, poses: np.ndarray, width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The in-between cells of each jump into pose i (from pose i - 1), vectorised.

    Each grid line the segment between the two positions crosses is one unit move; the moves
    in order of where they happen along the segment (a corner crossing: the x move first)
    give a 4-connected path. Returns the cells (the last of each jump excluded: it is pose i's
    own), the pose each belongs to and its rank along the jump.
    """
    if poses.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    start, end = index[poses - 1], index[poses]
    u0, u1 = local[poses - 1], local[poses]
    pose_list, axis_list, t_list = [], [], []
    for axis in (0, 1):
        delta = end[:, axis] - start[:, axis]
        count = np.abs(delta)
        owner = np.repeat(np.arange(len(poses)), count)
        k = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count) + 1
        sign = np.sign(delta)[owner]
        boundary = start[owner, axis] + np.where(sign > 0, k, 1 - k)  # the grid line crossed
        span = (u1 - u0)[owner, axis]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(span != 0, (boundary - u0[owner, axis]) / span, 0.5)
        pose_list.append(owner)
        axis_list.append(np.full(len(owner), axis))
        t_list.append(np.clip(t, 0.0, 1.0))
    owner = np.concatenate(pose_list)
    axis = np.concatenate(axis_list)
    t = np.concatenate(t_list)
    sort = np.lexsort((axis, t, owner))
    owner, axis = owner[sort], axis[sort]
    delta = end - start
    unit = np.zeros((len(owner), 2), dtype=np.int64)
    unit[np.arange(len(owner)), axis] = np.sign(delta[owner, axis])
    total = np.cumsum(unit, axis=0)
    counts = np.bincount(owner, minlength=len(poses))
    first = np.cumsum(counts) - counts
    before = np.vstack([np.zeros((1, 2), dtype=np.int64), total])[first]  # sum before group
    position = start[owner] + total - before[owner]
    rank = np.arange(len(owner)) - first[owner]
    last = rank == counts[owner] - 1
    keep = ~last
    cells = position[keep, 1] * width + position[keep, 0]
    return cells, poses[owner[keep]], rank[keep]


def states_to_poses(
    geometry: GridGeometry,
    states: np.ndarray,
    rng: np.random.Generator | int | None = None,
    noise: float = 0.25,
    repeat: float = 0.3,
    skip: float = 0.2,
) -> np.ndarray:
    """(N, 3) map-frame x, y, yaw poses a simulated driver would log along a state sequence.

    Each kept state gives one pose (two with probability ``repeat``) at its cell centre plus a
    uniform offset of up to ``noise`` cells per axis (< 0.5: it stays in its cell); the middle
    cell of a straight run is skipped with probability ``skip`` (the conversion's fill-in
    recovers it exactly). Repeated states (stays) give poses in one cell. Yaw points along the
    motion to the next pose (the last pose keeps the one before).
    """
    if not 0.0 <= noise < 0.5:
        raise ValueError(f"noise must lie in [0, 0.5) cells, got {noise}")
    if not (0.0 <= repeat <= 1.0 and 0.0 <= skip <= 1.0):
        raise ValueError("repeat and skip must be probabilities")
    rng = np.random.default_rng(rng)
    states = np.asarray(states, dtype=np.int64).ravel()
    if states.size == 0:
        return np.zeros((0, 3))
    if states.min() < 0 or states.max() >= geometry.n_cells:
        raise ValueError(f"states must lie in [0, {geometry.n_cells})")
    x, y = states % geometry.width, states // geometry.width
    keep = np.ones(len(states), dtype=bool)
    if len(states) > 2:
        before = np.column_stack([x[1:-1] - x[:-2], y[1:-1] - y[:-2]])
        after = np.column_stack([x[2:] - x[1:-1], y[2:] - y[1:-1]])
        straight = np.all(before == after, axis=1) & (np.abs(before).sum(axis=1) == 1)
        keep[1:-1] = ~(straight & (rng.random(len(straight)) < skip))
        # Never two skips in a row: the fill-in of a two-cell gap is still exact on a straight
        # line, but a driver's log rarely misses that much.
        skipped = ~keep
        skipped[1:] &= ~skipped[:-1]
        keep = ~skipped
    kept = np.flatnonzero(keep)
    copies = 1 + (rng.random(len(kept)) < repeat)
    chosen = np.repeat(kept, copies)
    offsets = rng.uniform(-noise, noise, size=(len(chosen), 2))
    local = np.column_stack([x[chosen] + 0.5, y[chosen] + 0.5]) + offsets
    local *= geometry.resolution
    x0, y0, yaw0 = geometry.origin
    c, s = math.cos(yaw0), math.sin(yaw0)
    px = x0 + c * local[:, 0] - s * local[:, 1]
    py = y0 + s * local[:, 0] + c * local[:, 1]
    yaw = np.full(len(chosen), yaw0)
    if len(chosen) > 1:
        heading = np.arctan2(np.diff(py), np.diff(px))
        moving = (np.abs(np.diff(px)) + np.abs(np.diff(py))) > 0
        yaw[:-1] = np.where(moving, heading, np.nan)
        yaw[-1] = np.nan
        # Hold the last heading where the driver did not move (and at the end).
        valid = ~np.isnan(yaw)
        last = np.maximum.accumulate(np.where(valid, np.arange(len(yaw)), -1))
        yaw = np.where(last >= 0, yaw[np.maximum(last, 0)], yaw0)
    return np.column_stack([px, py, yaw])
