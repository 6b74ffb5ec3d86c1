"""core.worlds.limits: the builders and receivers of worlds refuse what the limits say, before
building anything (docs/architecture.md, "Input limits")."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from lirl_ros.core import generate_map
from lirl_ros.core.io import messages
from lirl_ros.core.worlds import limits


def world_message(size: int, colors: int = 2) -> SimpleNamespace:
    """An ObjectWorld message as any reader decodes it (attributes only)."""
    return SimpleNamespace(width=size, height=size, n_colors=colors, determinism=0.7,
                           discount=0.9, seed=0, feature_kind="binary", world_id="", objects=[],
                           header=SimpleNamespace(frame_id="map"))


def map_info(width: int, height: int) -> SimpleNamespace:
    origin = SimpleNamespace(position=SimpleNamespace(x=0.0, y=0.0),
                             orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0))
    return SimpleNamespace(width=width, height=height, resolution=0.1, origin=origin)


def test_the_limits_agree_with_each_other() -> None:
    assert 2 <= limits.MAX_OBJECTWORLD_SIDE <= limits.MAX_WORLD_FILE_OBJECTWORLD_SIDE
    assert limits.MIN_MAP_SIDE ** 2 <= limits.MAX_LEARNER_MAP_CELLS <= limits.MAX_GRID_CELLS
    assert limits.MAX_OBJECTWORLD_SIDE ** 2 <= limits.MAX_GRID_CELLS


def test_an_objectworld_message_past_the_side_or_colour_limit_is_refused() -> None:
    side, colors = limits.MAX_OBJECTWORLD_SIDE, limits.MAX_OBJECTWORLD_COLORS
    with pytest.raises(ValueError, match=f"limit of 2..{side} a side"):
        messages.world_from_msg(world_message(side + 1))
    # a billion colours would build a billion feature columns: refused from the header
    with pytest.raises(ValueError, match=f"limit of 2..{colors}"):
        messages.world_from_msg(world_message(8, colors=10**9))
    with pytest.raises(ValueError, match=f"limit of 2..{colors}"):
        messages.world_from_msg(world_message(8, colors=1))
    world = messages.world_from_msg(world_message(8, colors=colors))
    assert world.n_colors == colors
    assert messages.world_from_msg(world_message(side + 1), max_size=side + 1).size == side + 1


def test_a_map_past_the_grid_limit_is_refused_from_its_header() -> None:
    cells = limits.MAX_GRID_CELLS
    with pytest.raises(ValueError, match=f"limit of {cells} cells"):
        messages.geometry_from_info(map_info(cells + 1, 1))
    assert messages.geometry_from_info(map_info(cells, 1)).n_cells == cells


def test_generated_maps_stay_within_the_map_limits() -> None:
    low = limits.MIN_MAP_SIDE
    with pytest.raises(ValueError, match=f"at least {low}x{low}"):
        generate_map(low - 1, low, 0, "rooms")
    with pytest.raises(ValueError, match=f"{limits.MAX_GRID_CELLS} cells"):
        generate_map(limits.MAX_MAP_SIDE, limits.MAX_GRID_CELLS // limits.MAX_MAP_SIDE + 1, 0,
                     "terrain")
    assert generate_map(low, low, 0, "rooms").geometry.n_cells == low * low

