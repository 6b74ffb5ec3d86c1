"""The world seam past the core: a corridor GridWorld goes through offline replay's loop and the
reward plot unchanged (no ROS; the core parts are in test/core/test_world_protocol.py)."""

from __future__ import annotations

import numpy as np
import pytest
from corridor import corridor, demonstration_messages

from lirl_ros.core import GridWorld


def test_replay_loop_and_reward_plot_take_any_world(tmp_path):
    pytest.importorskip("matplotlib")
    from lirl_ros.runs import plots
    from lirl_ros.runs.replay_offline import (
        OfflineOptions,
        OfflineResult,
        ReplayLoop,
        offline_config,
    )

    world = corridor()
    result = OfflineResult(tmp_path / "none")
    rows = []
    options = OfflineOptions(learner=offline_config(options={"scheme": "single"},
                                                    refit_every_n=8))
    loop = ReplayLoop(options, result, rows.append)
    assert loop.learner.set_world(world)
    for msg in demonstration_messages(world, 16, 1.0, seed=5):
        loop.receive("demonstration", msg)
    loop.finish_world()
    assert [r.demonstrations for r in rows] == [1, 2, 4, 8, 16] and all(r.ok for r in rows)
    assert result.world_id == "corridor-12" and result.reward.shape == (12,)
    assert result.by_proficiency == {1.0: 16}
    figure = plots.plot_reward_comparison(result.reward, world.true_reward, world,
                                          [(np.array([0, 1, 2]), 1.0)])
    path = plots.save(figure, tmp_path / "corridor.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = figure.axes[0].images[0].get_array()
    assert image.shape == (1, 12)  # drawn on the world's own grid, height x width
    # A world with blocked cells: they are drawn over, and EVD starts only from free cells.
    walled = GridWorld("walled", world.geometry, world.mdp, world.feature_matrix,
                       world.feature_names, world.true_reward, blocked=np.arange(12) < 2)
    figure = plots.plot_reward_comparison(result.reward, world.true_reward, walled)
    learned = figure.axes[0].images[0].get_array()
    assert learned.mask[0, :2].all() and not learned.mask[0, 2:].any()
    assert len(figure.axes[0].images) == 2  # the reward and the blocked overlay
