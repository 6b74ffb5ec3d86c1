"""runs.active (`lirl bench active`): the request loop without DDS, on the learner's own core
path, and its summary (means and medians over worlds)."""

from __future__ import annotations

import numpy as np
import pytest

from lirl_ros.runs.active import (
    MIXED_SHARE,
    ActiveConfig,
    demonstrations_to_reach,
    make_world,
    median_curves,
    policy_options,
    run_loop,
    write_markdown,
)


def test_the_offline_loop_runs_the_learner_and_follows_its_requests():
    config = ActiveConfig(size=8, max_demos=8, refit_every=4, options={"scheme": "single"})
    world = make_world(config, 0)
    seen = []
    rows = run_loop(world, "visit", config, 0, on_demonstration=seen.append)
    assert [r["demonstrations"] for r in rows] == [4, 8] and len(seen) == 8
    assert all(r["ok"] and np.isfinite(r["evd"]) for r in rows)
    assert all(r["request_seconds"] >= 0 for r in rows)
    again = run_loop(world, "visit", config, 0)
    assert [r["evd"] for r in again] == [r["evd"] for r in rows]  # deterministic
    mixed = run_loop(world, "visit+random", config, 0)
    assert [r["policy"] for r in mixed] == ["visit+random"] * 2
    assert mixed[0]["evd"] == rows[0]["evd"]  # the first block is every policy's
    assert policy_options("visit+random") == ("visit", MIXED_SHARE) and MIXED_SHARE > 0
    assert policy_options("start") == ("start", 0.0)
    with pytest.raises(ValueError, match="bench policies"):
        policy_options("start+random")


def test_the_bench_summary_reports_means_and_medians(tmp_path):
    # Three worlds, one of them bad: the mean of "visit" never reaches random's at 8, the
    # median does at 4; both lines land in the markdown.
    rows = []
    for seed, (r4, r8, v4, v8) in enumerate([(1.0, 0.5, 0.4, 0.3), (1.0, 0.5, 0.4, 0.3),
                                              (1.0, 0.5, 9.0, 9.0)]):
        for policy, values in (("random", (r4, r8)), ("visit", (v4, v8))):
            for n, evd in zip((4, 8), values):
                rows.append({"world": "w", "seed": seed, "policy": policy, "demonstrations": n,
                             "evd": evd, "evd_soft": evd, "refit_seconds": 1.0,
                             "request_seconds": 0.01, "ok": True})
    medians = median_curves(rows)
    assert medians["visit"][4][0] == 0.4 and medians["random"][8][0] == 0.5
    assert demonstrations_to_reach(medians["visit"], 0.5) == 4
    text = write_markdown(rows, tmp_path / "a.md", ActiveConfig(), "bench", reference=8)
    assert "- visit reaches it at: never" in text
    assert "random 8, visit 4." in text
