"""The learner's core (no ROS): when a refit continues from the last fit and when it starts afresh."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from lirl_ros.core import ObjectWorld, sample_demonstrations
from lirl_ros.core.online import gate
from lirl_ros.core.online.config import RefitPolicy, learner_config
from lirl_ros.core.online.learner import OnlineLearner
from lirl_ros.core.online.refit import RefitSchedule, count_due, warm_start_allowed

COLD_RULE = RefitPolicy()  # cold_refit_growth 2, cold_refits_until 16


def stream(world: ObjectWorld) -> list:
    """Three experts, then one inverted-reward demonstrator, as the default session sends them."""
    positives = sample_demonstrations(world.mdp, world.true_reward, 60, 8, 1.0, rng=1)
    negatives = sample_demonstrations(world.mdp, world.true_reward, 20, 8, -1.0, rng=2)
    return [d for i in range(20) for d in (*positives[3 * i : 3 * i + 3], negatives[i])]


def feed(learner: OnlineLearner, demonstrations: list) -> None:
    world_id = learner.state().world_id
    for demo in demonstrations:
        assert learner.add(demo.states, demo.actions, demo.proficiency, world_id) is None


def warm(learner: OnlineLearner) -> bool:
    return learner.state().last_fit.info["warm_start"]


def test_a_refit_after_the_data_doubled_since_the_last_cold_fit_starts_afresh() -> None:
    world = ObjectWorld.generate(16, 2, 0)
    demos = stream(world)
    learner = OnlineLearner(learner_config(algorithm="lirl"))
    learner.set_world(world)
    feed(learner, demos[:1])
    first = learner.refit().report
    assert first.ok and first.evd > 10.0  # one demonstration: a poor reward
    feed(learner, demos[1:9])
    assert not warm_start_allowed(COLD_RULE, 9, learner.state().last_cold_demonstrations)
    second = learner.refit().report
    assert not warm(learner)  # 9 >= 2 x 1: restarts, not the old basin
    assert second.evd < 1.0 and learner.state().last_cold_demonstrations == 9
    feed(learner, demos[9:17])
    assert warm_start_allowed(COLD_RULE, 17, learner.state().last_cold_demonstrations)
    third = learner.refit().report
    assert warm(learner) and third.evd < 1.0
    assert learner.state().last_cold_demonstrations == 9  # a warm fit leaves the cold one's
    feed(learner, demos[17:18])
    assert not warm_start_allowed(COLD_RULE, 18, learner.state().last_cold_demonstrations)
    # Frequent refits still go cold at each doubling: from 9, at 18 (not at 10, 11, ...).
    assert warm_start_allowed(COLD_RULE, 10, 9) and warm_start_allowed(COLD_RULE, 17, 9)
    # Without the rule (0) the 9-demonstration refit continues from the 1-demonstration fit.
    unlimited = OnlineLearner(learner_config(algorithm="lirl", cold_refit_growth=0.0))
    unlimited.set_world(world)
    feed(unlimited, demos[:1])
    unlimited.refit()
    feed(unlimited, demos[1:9])
    unlimited.refit()
    assert warm(unlimited)
    np.testing.assert_array_equal(learner.state().history[0].evd,
                                  unlimited.state().history[0].evd)


def test_no_cold_refit_once_cold_refits_until_demonstrations_were_fitted_cold() -> None:
    assert not warm_start_allowed(COLD_RULE, 18, 9)  # 9 < 16: still cold at a doubling
    assert warm_start_allowed(COLD_RULE, 36, 18) and warm_start_allowed(COLD_RULE, 10**6, 16)
    assert not warm_start_allowed(RefitPolicy(cold_refits_until=0), 36, 18)
    with pytest.raises(ValueError, match="cold_refits_until"):
        learner_config(algorithm="lirl", cold_refits_until=-1)
    # In a stream: cold at 1, 2, 4, 8, 16 (each doubling), then warm however much more comes;
    # the learner's own refit policy says when (refit_every_n 8, early refits).
    world = ObjectWorld.generate(8, 2, 0)
    demos = stream(world)
    learner = OnlineLearner(learner_config(algorithm="lirl", refit_every_n=8))
    learner.set_world(world)
    colds = []
    for demo in demos[:40]:
        feed(learner, [demo])
        if learner.refit_wanted():
            learner.refit()
            if not warm(learner):
                colds.append(learner.state().n_demonstrations)
    assert colds == [1, 2, 4, 8, 16]
    assert [r.n_demonstrations for r in learner.state().history] == [1, 2, 4, 8, 16, 24, 32, 40]


def test_refits_are_due_every_n_and_early_at_powers_of_two() -> None:
    def due_at(policy: RefitPolicy, arrivals: int = 20) -> list[int]:
        schedule, out = RefitSchedule(policy), []
        for total in range(1, arrivals + 1):
            schedule.accepted()
            if schedule.ask(total):
                out.append(total)
                schedule.started()  # as a refit does, without fitting
        return out

    assert due_at(RefitPolicy(refit_every_n=8)) == [1, 2, 4, 8, 16]
    assert due_at(RefitPolicy(refit_every_n=8, early_refits=False)) == [8, 16]
    assert due_at(RefitPolicy(refit_every_n=0)) == []  # 0 = no count trigger at all
    assert not count_due(RefitPolicy(refit_every_n=0), 5, 5)
    # min_demonstrations holds every refit back, and the count rule picks up from there
    assert due_at(RefitPolicy(refit_every_n=8, min_demonstrations=3)) == [4, 8, 16]
    assert due_at(RefitPolicy(refit_every_n=3, early_refits=False, min_demonstrations=5)) == [
        5, 8, 11, 14, 17, 20]


def test_the_refit_decision_asked_for_a_request_or_by_the_clock() -> None:
    schedule = RefitSchedule(RefitPolicy(refit_every_n=0, refit_period=2.0,
                                         min_demonstrations=2))
    assert not schedule.wanted(0, requested=True, fitted=False, idle_seconds=9.0)
    schedule.accepted()
    assert not schedule.wanted(1, requested=True, fitted=False, idle_seconds=9.0)  # below 2
    schedule.accepted()
    assert schedule.wanted(2, requested=True, fitted=True, idle_seconds=0.0)
    assert not schedule.wanted(2, requested=False, fitted=True, idle_seconds=1.9)
    assert schedule.wanted(2, requested=False, fitted=True, idle_seconds=2.0)  # the period
    schedule.started()
    assert not schedule.wanted(2, requested=False, fitted=True, idle_seconds=9.0)  # nothing new
    assert not schedule.wanted(2, requested=True, fitted=True, idle_seconds=9.0)
    assert schedule.wanted(2, requested=True, fitted=False, idle_seconds=0.0)  # none fitted yet


def test_inputs_held_before_any_world_are_bounded_by_size_too() -> None:
    """A few huge demonstrations before any world cannot fill memory: the held values are
    bounded (MAX_PENDING_VALUES) besides their count, and the refusal is counted."""
    learner = OnlineLearner(learner_config(algorithm="lirl"))
    half = gate.MAX_PENDING_VALUES // 4  # states and actions: half the budget per message
    big = demo_message(np.zeros(half, np.int32), np.zeros(half, np.int32), sequence=0)
    assert learner.receive("demonstration", big).held
    again = demo_message(np.zeros(half, np.int32), np.zeros(half, np.int32), sequence=1)
    assert learner.receive("demonstration", again).held
    arrival = learner.receive("demonstration", demo_message([0, 1], [0], sequence=2))
    assert not arrival.held and "held values" in arrival.rejection.reason
    state = learner.state()
    assert state.n_pending == 2 and state.rejected["no world"] == 1


# ------------------------------------------------------------------ hostile or careless input
def world_message(size: int, world_id: str = "") -> SimpleNamespace:
    """An ObjectWorld message as any reader decodes it (attributes only)."""
    return SimpleNamespace(width=size, height=size, n_colors=2, determinism=0.7, discount=0.9,
                           seed=0, feature_kind="binary", world_id=world_id, objects=[],
                           header=SimpleNamespace(frame_id="map"))


def demo_message(states, actions, proficiency=1.0, world_id="", who="d", sequence=0):
    return SimpleNamespace(states=np.asarray(states, np.int32),
                           actions=np.asarray(actions, np.int32), proficiency=proficiency,
                           world_id=world_id, demonstrator_id=who, sequence=sequence)


def test_a_huge_world_is_refused_before_anything_is_built() -> None:
    learner = OnlineLearner(learner_config(algorithm="maxent"))
    update = learner.receive("world", world_message(100_000))
    assert update.world is None and "limit of 2..128" in update.problem
    state = learner.state()
    assert state.world is None and state.unusable_worlds
    huge_map = SimpleNamespace(
        header=SimpleNamespace(frame_id="map"), data=b"",
        info=SimpleNamespace(width=100_000, height=100_000, resolution=0.1,
                             origin=SimpleNamespace(position=SimpleNamespace(x=0.0, y=0.0),
                                                    orientation=SimpleNamespace(
                                                        x=0.0, y=0.0, z=0.0, w=1.0))))
    mapped = OnlineLearner(learner_config(algorithm="maxent", world_source="map"))
    assert "limit of 250000 cells" in mapped.receive("map", huge_map).problem
    # the learner still takes a world it can hold
    assert learner.receive("world", world_message(8)).new


def test_proficiencies_are_grouped_and_their_number_bounded() -> None:
    world = ObjectWorld.generate(8, 2, 0)
    learner = OnlineLearner(learner_config(algorithm="maxent", max_proficiency_groups=4))
    learner.set_world(world)
    rng = np.random.default_rng(0)
    for i, level in enumerate(rng.uniform(-1, 1, 3000)):
        learner.receive("demonstration", demo_message([0], [1], float(level), world.world_id,
                                                      sequence=i))
    state = learner.state()
    assert len(state.proficiencies) == 4  # a refit solves at most 4 groups
    assert state.rejected["too many proficiency groups"] == 3000 - state.n_demonstrations
    # labels closer than the resolution are one group
    grouped = OnlineLearner(learner_config(algorithm="maxent"))
    grouped.set_world(world)
    for level in (0.501, 0.499, 0.5, 1.0, -1.0):
        assert grouped.add([0], [1], level, world.world_id) is None
    assert sorted(grouped.state().proficiencies) == [-1.0, 0.5, 1.0]
    # a coarser grid (proficiency_resolution) makes fewer groups of the same labels
    coarse = OnlineLearner(learner_config(algorithm="maxent", proficiency_resolution=0.5))
    coarse.set_world(world)
    for level in (0.8, 0.6, 0.3, -0.9):
        assert coarse.add([0], [1], level, world.world_id) is None
    assert sorted(coarse.state().proficiencies) == [-1.0, 0.5, 1.0]


def test_too_long_and_duplicate_demonstrations_are_rejected_and_counted() -> None:
    world = ObjectWorld.generate(8, 2, 0)
    learner = OnlineLearner(learner_config(algorithm="maxent"))
    learner.set_world(world)
    long = np.zeros(1_000_000, dtype=np.int32)
    arrival = learner.receive("demonstration", demo_message(long, long, 1.0, world.world_id))
    assert "too long" in arrival.rejection.reason
    for _ in range(50):
        learner.receive("demonstration", demo_message([0, 1], [2, 0], 1.0, world.world_id,
                                                      who="alice", sequence=7))
    state = learner.state()
    assert state.n_demonstrations == 1 and state.rejected["duplicate"] == 49
    big_id = "w" * 1_000_000
    reason = learner.receive("demonstration",
                             demo_message([0], [1], 1.0, big_id)).rejection.reason
    assert len(reason) < 300 and len(learner.state().last_rejection) < 300


def test_world_policy_first_keeps_the_first_world() -> None:
    first, second = ObjectWorld.generate(8, 2, 0), ObjectWorld.generate(8, 2, 1)
    learner = OnlineLearner(learner_config(algorithm="maxent", world_policy="first"))
    assert learner.set_world(first)
    learner.add([0, 1], [2, 0], 1.0, first.world_id)
    assert not learner.set_world(second)  # a second simulator does not take over
    state = learner.state()
    assert state.world_id == first.world_id and state.n_demonstrations == 1
    assert state.ignored_worlds[second.world_id] == 1
    named = OnlineLearner(learner_config(algorithm="maxent", world_policy=second.world_id))
    assert not named.set_world(first) and named.set_world(second)
    with pytest.raises(ValueError, match="max_proficiency_groups"):
        learner_config(algorithm="maxent", max_proficiency_groups=0)


def test_a_running_fit_stops_when_the_world_changes_and_on_cancel() -> None:
    import threading
    import time

    world = ObjectWorld.generate(32, 2, 0)
    learner = OnlineLearner(learner_config(algorithm="lirl"))  # full restarts: seconds of work
    learner.set_world(world)
    for demo in sample_demonstrations(world.mdp, world.true_reward, 120, 8, 1.0, rng=1):
        learner.add(demo.states, demo.actions, 1.0, world.world_id)
    refits = []
    fit = threading.Thread(target=lambda: refits.append(learner.refit()))
    fit.start()
    time.sleep(0.3)
    changed = time.monotonic()
    other = ObjectWorld.generate(32, 2, 1)
    learner.set_world(other)
    fit.join(10.0)
    assert not fit.is_alive() and time.monotonic() - changed < 2.0
    assert not refits[0].report.ok and "cancelled" in refits[0].report.message
    assert refits[0].world_id == world.world_id  # the refit names the world it was of
    assert learner.state().reward is None  # nothing of the old world leaks into the new one
    assert learner.state().history == ()  # nor its report into the new world's history
    # cancel() stops a fit of the current world; the learner then fits as usual
    for demo in sample_demonstrations(other.mdp, other.true_reward, 60, 8, 1.0, rng=2):
        learner.add(demo.states, demo.actions, 1.0, other.world_id)
    fit = threading.Thread(target=lambda: refits.append(learner.refit()))
    fit.start()
    time.sleep(0.3)
    learner.cancel()
    fit.join(10.0)
    assert not fit.is_alive() and "cancelled" in refits[1].report.message
    quick = OnlineLearner(learner_config(algorithm="maxent"))
    quick.set_world(world)
    quick.add([0, 1], [2, 0], 1.0, world.world_id)
    refit = quick.refit()
    assert refit.report.ok and refit.reward is quick.state().reward  # they travel together


def test_with_estimate_proficiency_labels_may_be_missing_and_demonstrators_are_bounded() -> None:
    world = ObjectWorld.generate(8, 2, 0)
    plain = OnlineLearner(learner_config(algorithm="lirl"))
    plain.set_world(world)
    unlabelled = demo_message([0, 1], [2, 0], float("nan"), world.world_id)
    assert "estimate_proficiency" in plain.receive("demonstration", unlabelled).rejection.reason
    learner = OnlineLearner(learner_config(
        algorithm="lirl", max_proficiency_groups=3,
        options={"estimate_proficiency": True, "scheme": "single"}))
    learner.set_world(world)
    demos = sample_demonstrations(world.mdp, world.true_reward, 12, 8, 1.0, rng=4)
    for i, demo in enumerate(demos):
        who = ("alice", "bob", "carol")[i % 3]
        label = float("nan") if who == "carol" else 1.0
        msg = demo_message(demo.states, demo.actions, label, world.world_id, who, i)
        assert learner.receive("demonstration", msg).rejection is None
    dave = demo_message([0, 1], [2, 0], 1.0, world.world_id, "dave", 99)
    assert "too many demonstrators" in learner.receive("demonstration", dave).rejection.reason
    report = learner.refit().report
    assert report.ok, report.message
    estimates = learner.state().proficiency_estimates()
    assert set(estimates) == {"alice", "bob", "carol"}
    assert estimates["carol"]["given"] is None and estimates["alice"]["given"] == 1.0


def test_occupancy_values_out_of_range_are_refused_before_any_cast() -> None:
    from lirl_ros.core.io import messages

    origin = SimpleNamespace(position=SimpleNamespace(x=0.0, y=0.0),
                             orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0))
    info = SimpleNamespace(width=2, height=1, resolution=1.0, origin=origin)
    with pytest.raises(ValueError, match="-1..100"):  # 255 and 356 would wrap to -1 and 100
        messages.grid_from_msg(SimpleNamespace(info=info, data=[255, 356],
                                               header=SimpleNamespace(frame_id="map")))


def _grid_message(width: int, height: int, data: bytes = b"") -> SimpleNamespace:
    """An OccupancyGrid as any reader decodes it (attributes only)."""
    origin = SimpleNamespace(position=SimpleNamespace(x=0.0, y=0.0),
                             orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0))
    info = SimpleNamespace(width=width, height=height, resolution=0.5, origin=origin)
    return SimpleNamespace(header=SimpleNamespace(frame_id="map"), data=data, info=info)


def test_refused_world_and_map_inputs_are_counted_once_each_with_their_class() -> None:
    learner = OnlineLearner(learner_config(algorithm="maxent"))
    assert learner.receive("world", world_message(100_000)).problem
    assert learner.receive("map", _grid_message(8, 8, bytes(64))).problem  # takes no map
    state = learner.state()
    assert state.rejected_total == 2, dict(state.rejected)
    assert state.rejected["unusable world"] == 1 and state.rejected["unusable map"] == 1
    assert state.last_rejection.startswith("unusable map: map: this learner takes no map")
    mapped = OnlineLearner(learner_config(algorithm="maxent", world_source="map",
                                          feature_topics=("roughness",)))
    assert mapped.receive("map", _grid_message(100_000, 100_000)).problem
    assert mapped.receive("layer", _grid_message(4, 4, bytes(16)), source="other").problem
    assert mapped.receive("map", _grid_message(8, 8, bytes(64))).world is None  # waiting
    kept = mapped.receive("layer", _grid_message(4, 4, bytes(16)), source="roughness")
    assert "kept until a map of its geometry" in kept.problem  # kept: not refused
    state = mapped.state()
    assert state.rejected == {"unusable map": 1, "unusable layer": 1}, dict(state.rejected)
    # what is remembered of them is bounded, however many come
    for _ in range(gate.MAX_UNUSABLE_KEPT + 5):
        learner.receive("world", world_message(100_000))
    state = learner.state()
    assert len(state.unusable_worlds) == gate.MAX_UNUSABLE_KEPT
    assert state.rejected["unusable world"] == gate.MAX_UNUSABLE_KEPT + 6


def test_a_refused_drive_counts_once_however_many_pieces_it_was_cut_into() -> None:
    from lirl_ros.core.worlds.mapgen import generate_map

    world = generate_map(20, 20, seed=4, kind="rooms", resolution=0.5)
    demos = sample_demonstrations(world.mdp, world.true_reward, 2, 12, 1.0, rng=5)

    def pose(x: float, y: float) -> SimpleNamespace:
        return SimpleNamespace(header=SimpleNamespace(frame_id="", stamp=SimpleNamespace(
            sec=0, nanosec=0)), pose=SimpleNamespace(position=SimpleNamespace(x=x, y=y)))

    xy = [*world.states_to_poses(demos[0].states, 1)[:, :2], (-1000.0, -1000.0),
          *world.states_to_poses(demos[1].states, 2)[:, :2]]  # off the map between: two pieces
    path = SimpleNamespace(header=SimpleNamespace(frame_id="map"),
                           poses=[pose(float(x), float(y)) for x, y in xy])
    assert len(world.path_to_demonstrations(np.array(xy), min_steps=2).demonstrations) >= 2
    learner = OnlineLearner(learner_config(algorithm="maxent"))
    learner.set_world(world)
    drive = SimpleNamespace(path=path, proficiency=float("nan"), demonstrator_id="r",
                            sequence=1)
    arrival = learner.receive("path_demonstration", drive)
    assert arrival.rejection is not None and "bad proficiency" in arrival.rejection.reason
    state = learner.state()
    assert state.rejected == {"bad proficiency": 1}, dict(state.rejected)
    assert state.n_demonstrations == 0
    good = SimpleNamespace(path=path, proficiency=1.0, demonstrator_id="r", sequence=2)
    assert learner.receive("path_demonstration", good).rejection is None
    assert learner.state().n_demonstrations >= 2 and learner.state().rejected_total == 1


def _path_message(xy) -> SimpleNamespace:
    """A nav_msgs/Path as path_from_msg reads it (attributes only)."""
    def pose(x: float, y: float) -> SimpleNamespace:
        return SimpleNamespace(header=SimpleNamespace(frame_id="", stamp=SimpleNamespace(
            sec=0, nanosec=0)), pose=SimpleNamespace(position=SimpleNamespace(x=x, y=y)))

    return SimpleNamespace(header=SimpleNamespace(frame_id="map"),
                           poses=[pose(float(x), float(y)) for x, y in xy])


def test_one_path_of_many_pieces_weighs_as_one_message() -> None:
    from lirl_ros.core.worlds.mapgen import generate_map

    world = generate_map(20, 20, seed=4, kind="rooms", resolution=0.5)
    demo = sample_demonstrations(world.mdp, world.true_reward, 1, 12, 1.0, rng=5)[0]
    walk = world.states_to_poses(demo.states, 1)[:, :2]
    piece_steps = world.path_to_demonstrations(walk).n_pairs
    pieces = 200  # walks separated by NaN poses
    xy = np.concatenate([np.vstack([walk, [(np.nan, np.nan)]])] * pieces)
    limit = piece_steps * pieces - 1  # each piece is short, together they pass the limit
    learner = OnlineLearner(learner_config(algorithm="maxent", max_demonstration_length=limit))
    learner.set_world(world)
    arrival = learner.receive("path", _path_message(xy), proficiency=1.0)
    assert arrival.rejection is not None and arrival.rejection.reason.startswith("too long")
    state = learner.state()
    assert state.rejected == {"too long": 1}, dict(state.rejected)
    assert state.n_demonstrations == 0
    # within the steps, more pieces than one message may be cut into: refused once too
    many = OnlineLearner(learner_config(algorithm="maxent"))
    many.set_world(world)
    arrival = many.receive("path", _path_message(xy), proficiency=1.0)
    assert arrival.rejection is not None, "a path of 200 pieces was learned"
    assert arrival.rejection.reason.startswith("too many pieces")
    assert many.state().rejected == {"too many pieces": 1} and many.state().n_demonstrations == 0
    # a few pieces within both limits are learned as before
    few = np.concatenate([np.vstack([walk, [(np.nan, np.nan)]])] * gate.MAX_PATH_PIECES)
    assert many.receive("path", _path_message(few), proficiency=1.0).rejection is None
    assert many.state().n_demonstrations == gate.MAX_PATH_PIECES


def test_a_path_whose_fill_in_passes_the_limit_is_refused_before_it_is_built(monkeypatch) -> None:
    from lirl_ros.core.worlds import mapworld
    from lirl_ros.core.worlds.mapgen import generate_map

    world = generate_map(20, 20, seed=4, kind="rooms", resolution=0.5)
    free = np.flatnonzero(~world.blocked)
    a, b = free[0], free[-1]
    corners = np.array([[a % 20 + 0.5, a // 20 + 0.5], [b % 20 + 0.5, b // 20 + 0.5]]) * 0.5

    def never(*args, **kwargs):
        raise AssertionError("the fill-in was built before the limit was checked")

    monkeypatch.setattr(mapworld, "_supercover", never)
    learner = OnlineLearner(learner_config(algorithm="maxent", max_demonstration_length=500))
    learner.set_world(world)
    arrival = learner.receive("path", _path_message(np.tile(corners, (100, 1))), proficiency=1.0)
    assert arrival.rejection is not None and arrival.rejection.reason.startswith("too long"), \
        arrival.rejection
    assert "fill-in" in arrival.rejection.reason
    assert learner.state().rejected == {"too long": 1}


def test_save_writes_only_inside_its_root(tmp_path) -> None:
    from lirl_ros.core.online.storage import save_learner

    world = ObjectWorld.generate(8, 2, 1)
    learner = OnlineLearner(learner_config(algorithm="maxent"))
    learner.set_world(world)
    for demo in sample_demonstrations(world.mdp, world.true_reward, 4, 8, 1.0, rng=3):
        learner.add(demo.states, demo.actions, 1.0, world.world_id)
    assert learner.refit().report.ok
    root, outside = tmp_path / "root", tmp_path / "outside"
    root.mkdir()
    outside.mkdir()
    (root / "link").symlink_to(outside, target_is_directory=True)
    for path in ("/etc/lirl-saved", str(outside / "x"), "../outside/y", "link/z", "a/../../w",
                 ".", ""):
        with pytest.raises(ValueError, match="save_root|give a directory"):
            save_learner(learner, path, root=root)
    assert not any(outside.iterdir()) and not (tmp_path / "w").exists()
    files = save_learner(learner, "runs/first", root=root)  # relative: under the root
    assert root / "runs" / "first" / "reward.npy" in files
    assert save_learner(learner, str(root / "second"), root=root)  # absolute inside: fine


def test_holdout_keeps_a_share_of_objectworld_demonstrations_out_the_same_each_run() -> None:
    world = ObjectWorld.generate(16, 2, 0)
    demos = stream(world)
    runs = []
    for _ in range(2):
        learner = OnlineLearner(learner_config(algorithm="lirl", holdout=0.25, seed=3))
        learner.set_world(world)
        feed(learner, demos)
        state = learner.state()
        runs.append(state)
        assert 0 < len(state.held_out) < len(demos)
        assert state.n_demonstrations + len(state.held_out) == len(demos)
    kept = [[h.demonstration.states.tolist() for h in s.held_out] for s in runs]
    assert kept[0] == kept[1]  # drawn from the seed and the demonstration's place
    with pytest.raises(ValueError, match="select=held_out needs holdout > 0"):
        learner_config(select="held_out")


def test_select_held_out_publishes_the_warm_or_cold_fit_whose_held_out_nll_is_lower() -> None:
    from lirl_ros.core.algorithms.registry import fit
    from lirl_ros.core.engine.goals import demonstrator_options
    from lirl_ros.core.worlds.validation import held_out_nll

    world = ObjectWorld.generate(16, 2, 0)
    demos = stream(world)
    config = learner_config(algorithm="lirl", holdout=0.25, select="held_out", seed=3)
    learner = OnlineLearner(config)
    learner.set_world(world)
    feed(learner, demos[:24])
    first = learner.refit().report
    assert first.ok and first.compared == 1 and first.start == "cold"  # nothing to warm from
    feed(learner, demos[24:])
    before = learner.state()
    counts = learner.demonstrations()
    report = learner.refit().report
    after = learner.state()
    held = list(after.held_out)
    assert report.ok and report.compared == 2 and report.start in ("warm", "cold")
    demonstrator = demonstrator_options(config.fit_options)
    published = held_out_nll(world, after.reward, held, demonstrator)
    assert report.held_out_nll == pytest.approx(published, rel=1e-12)
    # Both fits the refit compared, rerun from the same start: the published one is the likelier.
    warm_fit = fit("lirl", world.mdp, world.feature_matrix, counts, seed=3,
                   **config.fit_options, init=before.last_fit)
    cold_fit = fit("lirl", world.mdp, world.feature_matrix, counts, seed=3, **config.fit_options)
    nll = {name: held_out_nll(world, f.reward, held, demonstrator)
           for name, f in (("warm", warm_fit), ("cold", cold_fit))}
    assert report.held_out_nll == pytest.approx(min(nll.values()), rel=1e-9)
    assert report.held_out_nll == pytest.approx(nll[report.start], rel=1e-9)
    # Without select the one scheduled fit is published, and says how it started.
    plain = OnlineLearner(learner_config(algorithm="lirl", holdout=0.25, seed=3))
    plain.set_world(world)
    feed(plain, demos)
    report = plain.refit().report
    assert report.compared == 1 and report.start == "cold" and np.isnan(report.held_out_nll)


def test_held_out_demonstrations_stop_at_max_held_out_and_unlabelled_ones_are_learned(
    monkeypatch,
) -> None:
    from lirl_ros.core.online import holdout

    monkeypatch.setattr(holdout, "MAX_HELD_OUT", 5)
    world = ObjectWorld.generate(16, 2, 0)
    demos = stream(world)
    learner = OnlineLearner(learner_config(algorithm="lirl", holdout=0.9, seed=3, options={
        "estimate_proficiency": True, "scheme": "single"}))
    learner.set_world(world)
    feed(learner, demos)
    state = learner.state()
    assert len(state.held_out) == 5  # the cap, however many more were drawn
    assert state.n_demonstrations + len(state.held_out) == len(demos)  # the rest learned
    for demo in demos[:10]:  # unlabelled (NaN): always learned, a likelihood needs a label
        assert learner.add(demo.states, demo.actions, float("nan"), world.world_id) is None
    assert len(learner.state().held_out) == 5
    assert learner.state().n_demonstrations == state.n_demonstrations + 10
