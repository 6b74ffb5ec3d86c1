"""A saved model applied to another world (core.algorithms.transfer, core.online.storage):
features matched by name in any order, missing features, other units and scales, colliding
names and hostile model files refused with one line, the GP's variance far from its inducing
points, and metric map features that mean the same at 0.25 m and at 0.125 m."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from lirl_ros.core import DemonstrationCounts, fit, sample_demonstrations
from lirl_ros.core.algorithms.lirl import LIRLModel
from lirl_ros.core.algorithms.results import FREE_QUANTILE, FitResult, free_reward_of
from lirl_ros.core.algorithms.transfer import FAR_VARIANCE, apply_model
from lirl_ros.core.engine.mdp import MDP
from lirl_ros.core.io import files as lio
from lirl_ros.core.online.storage import load_fit, load_model, save_fit
from lirl_ros.core.worlds.features import match_features, parse_feature_name
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.mapworld import MapWorld
from lirl_ros.core.worlds.world import GridGeometry, GridWorld, start_distribution


def _fitted(world, seed: int = 1) -> FitResult:
    rng = np.random.default_rng(seed)
    start = start_distribution(world)
    demos = sample_demonstrations(world.mdp, world.true_reward, 24, 16, 1.0, rng, start=start)
    demos += sample_demonstrations(world.mdp, world.true_reward, 8, 16, -1.0, rng, start=start)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, 5,
                                                     world.mdp.discount)
    return fit("lirl", world.mdp, world.feature_matrix, counts, seed=0, scheme="single")


@pytest.fixture(scope="module")
def rooms():
    return generate_map(16, 16, 3, "rooms")


@pytest.fixture(scope="module")
def saved(rooms, tmp_path_factory):
    result = _fitted(rooms)
    path = tmp_path_factory.mktemp("model") / "model.npz"
    assert save_fit(result, path, rooms)
    return result, path


def test_the_training_world_gets_the_fits_reward_and_variance(rooms, saved):
    result, path = saved
    model = load_model(path)
    assert model.feature_names == rooms.feature_names
    assert model.feature_ranges.shape == (len(rooms.feature_names), 2)
    applied = apply_model(model.fit, model.feature_names, model.feature_ranges, rooms)
    np.testing.assert_allclose(applied.reward, result.reward, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(applied.variance, result.variance, rtol=1e-12, atol=1e-12)
    assert applied.outside_range and max(applied.outside_range.values()) == 0.0
    assert 0.0 <= applied.far_share <= 1.0
    assert result.free_reward is not None and model.fit.free_reward == result.free_reward


def test_a_fit_calls_the_good_drivers_tenth_percentile_free_space(rooms, saved):
    """fit() sets free_reward from its counts: the FREE_QUANTILE of the reward over the good
    demonstrators' departures, whatever the bad ones did (they are not counted)."""
    result, _ = saved
    rng = np.random.default_rng(1)
    start = start_distribution(rooms)
    demos = sample_demonstrations(rooms.mdp, rooms.true_reward, 24, 16, 1.0, rng, start=start)
    counts = DemonstrationCounts.from_demonstrations(demos, rooms.n_states, 5, rooms.mdp.discount)
    departures = np.bincount(np.concatenate([d.states for d in demos]), minlength=rooms.n_states)
    assert np.array_equal(counts.good_departures, departures)
    steps = np.repeat(result.reward, departures)
    assert result.free_reward == np.quantile(steps, FREE_QUANTILE, method="inverted_cdf")
    assert free_reward_of(result.reward, np.zeros(rooms.n_states)) is None  # no good drive
    with pytest.raises(ValueError, match="shape"):
        free_reward_of(result.reward, departures[:-1])


def test_columns_in_another_order_give_the_same_reward(rooms, saved):
    result, path = saved
    model = load_model(path)
    order = np.random.default_rng(0).permutation(len(rooms.feature_names))
    shuffled = GridWorld("shuffled", rooms.geometry, rooms.mdp, rooms.feature_matrix[:, order],
                         tuple(rooms.feature_names[j] for j in order), blocked=rooms.blocked)
    applied = apply_model(model.fit, model.feature_names, model.feature_ranges, shuffled)
    np.testing.assert_allclose(applied.reward, result.reward, rtol=1e-12, atol=1e-12)
    assert np.array_equal(order[applied.columns], np.arange(len(order)))


def _renamed(world, names: tuple[str, ...], features: np.ndarray | None = None) -> GridWorld:
    return GridWorld("other", world.geometry, world.mdp,
                     world.feature_matrix if features is None else features, names,
                     blocked=world.blocked)


def test_a_missing_feature_another_unit_or_scale_is_named(rooms, saved):
    _, path = saved
    model = load_model(path)
    names = list(rooms.feature_names)

    def apply(world):
        return apply_model(model.fit, model.feature_names, model.feature_ranges, world,
                           model="model.npz", world_name="other.npz")

    lane = names.index("preferred_lane")
    with pytest.raises(ValueError, match="other.npz lacks feature 'preferred_lane' that "
                                         "model.npz needs"):
        apply(_renamed(rooms, tuple(names[:lane] + ["lane"] + names[lane + 1:])))
    clearance = names.index("obstacle clearance (m)")
    in_cells = names[:clearance] + ["obstacle clearance (cells)"] + names[clearance + 1:]
    with pytest.raises(ValueError, match=r"'obstacle clearance \(m\)' of model.npz is in m, "
                                         r"other.npz has 'obstacle clearance \(cells\)' in "
                                         "cells: a different unit"):
        apply(_renamed(rooms, tuple(in_cells)))
    percent = rooms.feature_matrix.copy()
    percent[:, names.index("roughness")] *= 100
    with pytest.raises(ValueError, match="'roughness' is a fraction in .0, 1. for the model, "
                                         r"other.npz has it in \[0, 100\]: a different scale"):
        apply(_renamed(rooms, rooms.feature_names, percent))
    with pytest.raises(ValueError, match="records no feature names"):
        apply_model(model.fit, None, None, rooms)


def test_a_layer_known_everywhere_needs_no_unknown_indicator(rooms):
    """Learned where roughness had unsurveyed cells (a "roughness unknown" column), a model
    applies to a map whose roughness is known everywhere (no such column): the indicator is 0
    there, not missing."""
    terrain = generate_map(16, 16, 4, "terrain")
    assert "roughness unknown" in terrain.feature_names
    assert "roughness unknown" not in rooms.feature_names
    result = _fitted(terrain)
    names = terrain.feature_names
    applied = apply_model(result, names, None, rooms)
    with_zeros = rooms.feature_matrix[:, [rooms.feature_names.index(n) if n in
                                          rooms.feature_names else 0 for n in names]].copy()
    with_zeros[:, names.index("roughness unknown")] = 0.0
    np.testing.assert_allclose(applied.reward, result.predict(with_zeros), rtol=1e-12)


def test_colliding_feature_names_are_refused(rooms, saved):
    _, path = saved
    model = load_model(path)
    names = list(rooms.feature_names)
    names[1] = names[0]
    with pytest.raises(ValueError, match="the world has feature 'roughness' more than once"):
        apply_model(model.fit, model.feature_names, model.feature_ranges,
                    _renamed(rooms, tuple(names)))
    # A map whose layers would name two columns alike: a layer named like another's unknown
    # indicator, or like a clearance feature.
    geometry, free = GridGeometry(4, 4, 0.5), np.zeros(16, dtype=int)
    half_known = np.where(np.arange(16) < 8, np.nan, 0.5)
    for layers in ({"a": half_known, "a unknown": np.zeros(16)},
                   {"obstacle clearance (m)": np.zeros(16)}):
        with pytest.raises(ValueError, match="would name two columns; rename the layer"):
            MapWorld(geometry, free, layers)


def test_feature_names_carry_their_units():
    assert parse_feature_name("obstacle clearance (m)").unit == "m"
    assert parse_feature_name("obstacle clearance < 0.3 m").unit == "m"
    assert parse_feature_name("obstacle < 3 cells").unit == "cells"
    for unitless in ("roughness", "roughness unknown", "outer 1 < 3", "distance to inner 2"):
        assert parse_feature_name(unitless).unit == ""
    world = generate_map(12, 12, 0, "terrain", resolution=0.05)
    assert {parse_feature_name(n).unit for n in world.feature_names} == {"", "m"}
    assert generate_map(12, 12, 0, "terrain", resolution=0.5).feature_names == \
        world.feature_names
    assert match_features(["b", "a"], ["a", "b", "c"]).tolist() == [1, 0]


def _hostile(path, tmp_path, name: str, **changes):
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    arrays.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del arrays[key]
    bad = tmp_path / name
    np.savez(bad, **arrays)
    return bad


@pytest.mark.parametrize(("change", "message"), [
    ({"u": np.zeros(3)}, r"u has shape \(3,\), expected"),
    ({"theta": np.full(14, np.nan)}, "theta contains NaN"),
    ({"theta": np.zeros(5)}, r"theta has shape \(5,\), expected \(14,\)"),
    ({"theta": np.full(14, 1e6)}, "overflows"),
    ({"inducing_states": np.arange(2)}, r"inducing_states has shape \(2,\), expected"),
    ({"inducing_leverage": None}, "missing array 'inducing_leverage'"),
    ({"inducing_states": np.array(["a"] * 10)}, "inducing_states must be numbers"),
    ({"kind": np.array("sorcery")}, "unknown model kind 'sorcery'"),
    ({"kind": np.array(3)}, "kind must be one string"),
    ({"feature_names": np.array(["a"] * 13)}, "feature_names has 'a' more than once"),
    ({"feature_names": np.array(["a", "b"])}, "feature_names must be 13 strings"),
    ({"feature_ranges": np.full((13, 2), np.inf)}, "feature_ranges contains NaN"),
    ({"position_noise": np.array(-1.0)}, "position_noise must be >= 0"),
    ({"free_reward": np.array(np.nan)}, "free_reward contains NaN"),
    ({"free_reward": np.zeros(2)}, r"free_reward has shape \(2,\), expected"),
])
def test_a_damaged_or_hostile_model_file_is_one_line_naming_it(saved, tmp_path, change,
                                                               message):
    _, path = saved
    bad = _hostile(path, tmp_path, "bad.npz", **change)
    with pytest.raises(lio.FileFormatError, match=message) as caught:
        load_model(bad)
    assert "bad.npz" in str(caught.value) and "\n" not in str(caught.value)


def test_pickles_are_never_loaded(saved, tmp_path):
    _, path = saved
    bad = _hostile(path, tmp_path, "object.npz", feature_names=np.array([object()] * 13,
                                                                        dtype=object))
    with pytest.raises(lio.FileFormatError, match="holds Python objects"):
        load_model(bad)
    pickled = tmp_path / "pickled.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(lio.FileFormatError, match="pickled data, never loaded"):
        load_fit(pickled)
    with zipfile.ZipFile(tmp_path / "junk.npz", "w") as archive:
        archive.writestr("u.npy", b"\x93NUMPY junk")
    with pytest.raises(lio.FileFormatError, match="junk.npz"):
        load_model(tmp_path / "junk.npz")
    with pytest.raises(lio.FileFormatError, match="no such model file"):
        load_model(tmp_path / "absent")


def test_far_from_every_inducing_point_is_counted():
    """One inducing input at the origin: a world half at it and half ten length scales away
    has half its cells far (variance near beta there)."""
    model = LIRLModel(np.array([0]), np.zeros((1, 1)), np.ones(1), np.array([2.0]),
                      np.array([np.log(4.0), 0.0]))
    features = np.where(np.arange(8) < 4, 0.0, 10.0)[:, None]
    stay = MDP(np.arange(8).reshape(8, 1, 1), np.ones((8, 1, 1)), 0.9)
    world = GridWorld("far", GridGeometry(8, 1), stay, features, ("x (m)",))
    applied = apply_model(FitResult(np.zeros(1), "lirl", model=model), ("x (m)",),
                          np.array([[0.0, 0.0]]), world)
    assert applied.far_share == 0.5
    assert np.all(applied.variance[4:] > FAR_VARIANCE * model.beta)
    assert applied.outside_range == {"x (m)": 0.5}
    assert "50.0% of the free cells lie far" in applied.summary()


def _finer(world: MapWorld, k: int = 2) -> MapWorld:
    """The same map drawn with k x k cells for each of the world's."""
    g = world.geometry

    def finer(values):
        return np.kron(np.asarray(values, float).reshape(g.height, g.width), np.ones((k, k)))

    return MapWorld(GridGeometry(g.width * k, g.height * k, g.resolution / k, g.origin),
                    finer(world.occupancy).astype(np.int64).ravel(),
                    {name: finer(v).ravel() for name, v in world.layers.items()})


def test_a_model_learned_at_25_cm_applies_at_12_5_cm(tmp_path):
    """Learned on a terrain map's 0.25 m cells, the model gives the same map drawn at 0.125 m
    the reward it learned there, cell by cell: its features are metric (clearance in metres,
    bins in metres). With the old cell-based bins ("obstacle < d cells") the 0.125 m map's
    bins meant half the distance, and this agreement fell to a correlation of 0.96 and a mean
    error of 3% of the reward's range (0.999 and 0.2% with metric features)."""
    coarse = generate_map(20, 20, 1, "terrain", resolution=0.25)
    fine = _finer(coarse)
    assert fine.feature_names == coarse.feature_names
    result = _fitted(coarse)
    assert save_fit(result, tmp_path / "model.npz", coarse)
    model = load_model(tmp_path / "model.npz")
    applied = apply_model(model.fit, model.feature_names, model.feature_ranges, fine)
    free = ~fine.blocked
    learned = np.kron(result.reward.reshape(20, 20), np.ones((2, 2))).ravel()[free]
    error = np.mean(np.abs(applied.reward[free] - learned)) / np.ptp(learned)
    assert np.corrcoef(applied.reward[free], learned)[0, 1] > 0.99
    assert error < 0.015, error


def test_a_pooled_worlds_cost_map_comes_back_per_map_cell_from_the_model(tmp_path) -> None:
    from lirl_ros.core.algorithms.transfer import feature_ranges, reward_on_map
    from lirl_ros.core.worlds import mapio
    from lirl_ros.core.worlds.mapworld import map_cell_features, pooled_map_world
    from lirl_ros.core.worlds.zones import zoned_map

    fine = zoned_map(60, 40, 1, "terrain", resolution=0.05)
    pooled = pooled_map_world(fine.geometry, fine.occupancy, fine.layers, 0.2)
    # The map cells' features are the map's own MapWorld's, by the same rule.
    features = map_cell_features(pooled)
    assert features is not None and features.feature_names == fine.feature_names
    np.testing.assert_array_equal(features.feature_matrix, fine.feature_matrix)
    rng = np.random.default_rng(0)
    walks = sample_demonstrations(pooled.mdp, rng.normal(size=pooled.n_states), 12, 10, 1.0, rng)
    counts = DemonstrationCounts.from_demonstrations(walks, pooled.n_states, 5,
                                                     pooled.mdp.discount)
    model = fit("maxent", pooled.mdp, pooled.feature_matrix, counts, seed=0)
    on_map = reward_on_map(pooled, model.reward, model)
    assert on_map.how == "predicted"
    # Each free map cell's features are held within what the learning cells showed (the 5 cm
    # cells beside a wall have a clearance no 20 cm cell has): the model says no more.
    ranges = feature_ranges(pooled)
    free = ~fine.blocked
    assert (fine.feature_matrix[free] > ranges[:, 1]).any()  # there is something to hold
    held = fine.feature_matrix.copy()
    held[free] = np.clip(held[free], ranges[:, 0], ranges[:, 1])
    np.testing.assert_allclose(on_map.reward, model.predict(held))
    assert np.array_equal(on_map.blocked, fine.blocked)
    drawn = reward_on_map(pooled, model.reward, model, predict=False)
    assert drawn.how == "drawn" and np.ptp(drawn.reward.reshape(40, 60)[:4, :4]) == 0.0
    assert reward_on_map(pooled, model.reward).how == "drawn"  # no model: its cells' values
    # The exported cost map is scaled over the map cells' rewards, the map's walls lethal.
    yaml = mapio.export_costmap(model.reward, pooled, tmp_path, "cost", on_map.reward)
    written = mapio.read_map(yaml)
    expected = np.where(fine.blocked, mapio.COST_LETHAL,
                        mapio.cost_from_reward(on_map.reward, fine.blocked))
    np.testing.assert_array_equal(written.occupancy, expected)
    # A WORLD.npz keeps the map layers: the same map-cell features after loading.
    lio.save_world(tmp_path / "world.npz", lio.world_arrays(pooled))
    loaded = lio.load_world(tmp_path / "world.npz")
    again = map_cell_features(loaded)
    assert again is not None and again.feature_names == fine.feature_names
    np.testing.assert_array_equal(again.feature_matrix, fine.feature_matrix)


def test_a_models_trained_range_is_over_the_free_cells_it_could_have_seen(tmp_path) -> None:
    from lirl_ros.core.algorithms.transfer import feature_ranges
    from lirl_ros.core.worlds.features import CLEARANCE
    from lirl_ros.core.worlds.zones import zoned_map

    world = zoned_map(40, 20, 0, "terrain", resolution=0.25)
    column = world.feature_names.index(CLEARANCE)
    assert world.feature_matrix[:, column].min() == 0.0  # blocked cells: no clearance
    ranges = feature_ranges(world)
    assert ranges[column, 0] >= 0.125  # a free cell's centre is half a cell from any wall
    model = FitResult(reward=np.zeros(world.n_states), algorithm="maxent",
                      model=fit("maxent", world.mdp, world.feature_matrix, DemonstrationCounts
                                .from_demonstrations(sample_demonstrations(
                                    world.mdp, world.true_reward, 4, 8, 1.0, 0),
                                    world.n_states, 5, world.mdp.discount), seed=0).model)
    assert save_fit(model, tmp_path / "model.npz", world)
    np.testing.assert_array_equal(load_model(tmp_path / "model.npz").feature_ranges, ranges)
