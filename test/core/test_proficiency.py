"""Estimated proficiencies (docs/lirl.md, 'Estimated proficiencies'): gradient, sign,
unlabelled demonstrations, files, and bit-identity of everything without the option."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from finite_differences import assert_gradient

from lirl_ros.core import DemonstrationCounts, ObjectWorld, fit, sample_demonstrations
from lirl_ros.core.algorithms.lirl import LIRLObjective, select_inducing_states
from lirl_ros.core.algorithms.lirl.proficiency import (
    SCREEN_FROM,
    EstimatedProficiencies,
    ProficiencyOptions,
    _GiveUp,
    _Screen,
    proficiency_of_scale,
)
from lirl_ros.core.algorithms.registry import fit_inputs, validate_algorithm
from lirl_ros.core.algorithms.results import FitInputs
from lirl_ros.core.engine.demos import Demonstration
from lirl_ros.core.io import files as lio


def demonstrator(world, count: int, true: float, label: float, ident, seed: int):
    """`count` demonstrations of a proficiency-`true` demonstrator labelled `label` (NaN: none)."""
    demos = sample_demonstrations(world.mdp, world.true_reward, count, 8, true, rng=seed)
    if math.isnan(label):
        return [Demonstration.unlabelled(d.states, d.actions, ident) for d in demos]
    return [Demonstration(d.states, d.actions, label, ident) for d in demos]


def counts_of(world, demos) -> DemonstrationCounts:
    return DemonstrationCounts.from_demonstrations(demos, world.n_states, 5, world.mdp.discount)


def estimating(world, features, counts, inducing, solver_tol: float, prior: float = 1.0):
    """The objective with each group's reward scale a parameter (estimate_proficiency)."""
    strategy = EstimatedProficiencies(counts, prior)
    return LIRLObjective(world.mdp, features, counts, inducing, 1.0, solver_tol,
                         proficiency=strategy)


@pytest.fixture(scope="module")
def world() -> ObjectWorld:
    return ObjectWorld.generate(10, 2, 7)


def mislabelled(world, count: int = 12, last_label: float = 1.0):
    """Three experts and one inverted demonstrator labelled `last_label`."""
    demos = []
    for i in range(3):
        demos += demonstrator(world, count, 1.0, 1.0, i, 10 + i)
    return demos + demonstrator(world, count, -1.0, last_label, 3, 20)


def test_gradient_matches_finite_differences(world) -> None:
    features = world.features("binary")
    counts = counts_of(world, mislabelled(world, 6, math.nan)).by_demonstrator()
    inducing = select_inducing_states(counts, features, np.random.default_rng(0))
    objective = estimating(world, features, counts, inducing, 1e-11, prior=2.0)
    rng = np.random.default_rng(1)
    x = objective.initial_params(rng.normal(size=len(inducing)))
    x[objective.n_base :] = [0.7, -0.3, 0.95, 0.1]
    _, gradient, _ = objective.evaluate(x)
    m, base = objective.n_inducing, objective.n_base
    assert_gradient(lambda p: objective.evaluate(p)[0], gradient, x, step=1e-5, rtol=1e-4,
                    coordinates=[0, 5, m, m + 3, *range(base, len(x))])
    # In l: d/dl = (pi/2) cos(pi l / 2) d/ds, against a difference in l itself.
    g, level = base + 1, float(proficiency_of_scale(x[base + 1]))

    def at_level(levels: np.ndarray) -> float:
        moved = x.copy()
        moved[g] = np.sin(0.5 * np.pi * levels[0])
        return objective.evaluate(moved)[0]

    in_level = 0.5 * np.pi * np.cos(0.5 * np.pi * level) * gradient[g]
    assert_gradient(at_level, [in_level], np.array([level]), step=1e-5, rtol=1e-4, atol=1e-12)


def test_a_wrong_label_is_corrected_and_the_sign_is_right(world) -> None:
    counts = counts_of(world, mislabelled(world))
    result = fit("lirl", world.mdp, world.features("binary"), counts, estimate_proficiency=True)
    estimates = result.info["proficiency_estimates"]
    assert set(estimates) == {"0", "1", "2", "3"}
    assert all(estimates[k]["estimated"] > 0.3 for k in "012"), estimates
    assert estimates["3"]["estimated"] < -0.5 and estimates["3"]["given"] == 1.0, estimates
    assert not result.info["proficiency_sign_flipped"]
    assert all(e["std"] is None or e["std"] > 0 for e in estimates.values())
    fixed = fit("lirl", world.mdp, world.features("binary"), counts)
    truth = world.true_reward
    assert np.corrcoef(result.reward, truth)[0, 1] > np.corrcoef(fixed.reward, truth)[0, 1]


def test_a_label_the_restarts_keep_is_flipped_by_objective(monkeypatch) -> None:
    """A world where every loose restart leaves the wrongly labelled demonstrator on its label
    (the code before flip_signs: stuck, estimate > 0); held at the other side for one loose
    run the reward refits, objective (6) is higher there, and the estimate comes out -1."""
    world = ObjectWorld.generate(10, 2, 11)
    demos = []
    for i in range(3):
        demos += demonstrator(world, 6, 1.0, 1.0, i, 50 + i)
    counts = counts_of(world, demos + demonstrator(world, 6, -1.0, 1.0, 3, 60))
    features = world.features("binary")
    new = fit("lirl", world.mdp, features, counts, estimate_proficiency=True)
    with monkeypatch.context() as patch:  # the fit without the flips
        patch.setattr(EstimatedProficiencies, "flip_signs",
                      lambda self, objective, run, x, v, n=None: (x, v, 0, []))
        old = fit("lirl", world.mdp, features, counts, estimate_proficiency=True)
    assert old.info["proficiency_estimates"]["3"]["estimated"] > 0.0
    assert old.info["proficiency_groups_flipped"] == []
    assert new.info["proficiency_groups_flipped"] == ["3"]
    assert new.info["proficiency_estimates"]["3"]["estimated"] < -0.5
    assert all(new.info["proficiency_estimates"][k]["estimated"] > 0.3 for k in "012")
    assert new.objective > old.objective + 1.0  # chosen by the objective, not the truth
    truth = world.true_reward
    assert np.corrcoef(new.reward, truth)[0, 1] > np.corrcoef(old.reward, truth)[0, 1]


def test_flip_signs_keeps_only_what_improves_the_objective(world) -> None:
    """flip_signs holds the tried group at the opposite bound during its run, frees it after,
    and keeps a run only where the (negated) objective is lower."""
    features = world.features("binary")
    counts = counts_of(world, mislabelled(world, 4)).by_demonstrator()
    inducing = select_inducing_states(counts, features, np.random.default_rng(0))
    objective = estimating(world, features, counts, inducing, 1e-6)
    x = objective.initial_params(np.zeros(len(inducing)))
    seen = []

    class Run:
        def __init__(self, x0, fun):
            self.x, self.fun, self.nit = x0, fun, 3

    def run(function, x0, bounds):
        held = [g for g, b in enumerate(bounds[objective.n_base :]) if b[0] == b[1]]
        seen.append((held, float(x0[objective.n_base + held[0]])))
        return Run(x0, -1.0 if held == [3] else 5.0)  # only group 3's other side is better

    params, value, iterations, flipped = objective.proficiency.flip_signs(objective, run, x, 0.0)
    assert seen == [([0], -1.0), ([1], -1.0), ([2], -1.0), ([3], -1.0)]
    assert flipped == ["3"] and value == -1.0 and iterations == 12
    assert params[objective.n_base + 3] == -1.0 and np.all(params[objective.n_base : -1] == 1.0)
    assert objective.bounds()[objective.n_base :] == [(-1.0, 1.0)] * 4


def test_groups_with_equal_scales_share_a_solve_and_match_the_separate_solves(world) -> None:
    """One soft-Bellman solve per distinct scale gives the objective and gradient of one solve
    per group (to the solver tolerance), with fewer solves."""
    features = world.features("binary")
    counts = counts_of(world, mislabelled(world, 5)).by_demonstrator()
    inducing = select_inducing_states(counts, features, np.random.default_rng(0))
    shared = estimating(world, features, counts, inducing, 1e-11)
    separate = estimating(world, features, counts, inducing, 1e-11)
    separate.proficiency.shared_solves = lambda params: None  # one solve per group
    solves = {"shared": 0, "separate": 0}
    for name, objective in (("shared", shared), ("separate", separate)):
        for solver in objective.solvers:
            original = solver.solve

            def counted(reward, original=original, name=name):
                solves[name] += 1
                return original(reward)

            solver.solve = counted
    x = shared.initial_params(np.random.default_rng(2).normal(size=len(inducing)))
    for scales in ([1.0, 1.0, 0.4, 1.0], [1.0, -1.0, 1.0, -1.0], [0.3, 0.3, 0.3, 0.3]):
        x[shared.n_base :] = scales
        value, gradient, _ = shared.evaluate(x)
        value_separate, gradient_separate, _ = separate.evaluate(x)
        assert value == pytest.approx(value_separate, rel=1e-9)
        np.testing.assert_allclose(gradient, gradient_separate, rtol=1e-6, atol=1e-7)
    assert (solves["shared"], solves["separate"]) == (2 + 2 + 1, 12)


def test_the_screen_gives_up_only_runs_that_cannot_win() -> None:
    """A held run is stopped once even twice its mean rate of improvement over the rest of
    its evaluations would leave it above the value to beat; a fast or close one goes on."""
    slow = _Screen(target=0.0, budget=11)
    with pytest.raises(_GiveUp):
        for value in (300.0, 290.0, 280.0, 270.0, 260.0):
            slow.see(value)
    assert len(slow.values) == SCREEN_FROM  # judged from the SCREEN_FROM-th evaluation
    for values in ((100.0, 90.0, 50.0, 30.0, 15.0, 14.0, 12.0, 9.0, 6.0, 1.0, -5.0),
                   (40.0, 60.0, 36.0, 34.0, 9.0, -19.0)):
        screen = _Screen(target=0.0, budget=11)
        for value in values:
            screen.see(value)  # no _GiveUp


def test_a_rejected_flip_run_leaves_the_solvers_as_they_were(world) -> None:
    """The runs after a rejected flip start from the best point, so the warm solvers are put
    back to their state there (values and factor), not left at the rejected run's end."""
    features = world.features("binary")
    counts = counts_of(world, mislabelled(world, 4)).by_demonstrator()
    inducing = select_inducing_states(counts, features, np.random.default_rng(0))
    objective = estimating(world, features, counts, inducing, 1e-6)
    x = objective.initial_params(np.zeros(len(inducing)))
    objective(x)
    before = [solver.v for solver in objective.solvers]

    class Run:
        def __init__(self, function, x0, bounds):
            function(x0)  # moves the solvers to the flipped reward
            self.x, self.fun, self.nit = x0, 5.0, 1

    objective.proficiency.flip_signs(objective, Run, x, 0.0)
    assert all(a is b for a, b in zip(before, [solver.v for solver in objective.solvers]))


def test_the_symmetric_solution_is_flipped_to_the_labels(world) -> None:
    """(u, s) -> (-u, -s) has the same likelihood: finish() keeps the one the labels prefer."""
    features = world.features("binary")
    counts = counts_of(world, mislabelled(world, 4)).by_demonstrator()
    inducing = select_inducing_states(counts, features, np.random.default_rng(0))
    for prior in (1.0, 0.0):
        objective = estimating(world, features, counts, inducing, 1e-8, prior)
        x = objective.initial_params(np.random.default_rng(2).normal(size=len(inducing)))
        x[objective.n_base :] = [-0.9, -0.8, -1.0, 0.9]  # mostly against the labels
        flipped_value, _, _ = objective.evaluate(x)
        params, value, info = objective.proficiency.finish(objective, x, flipped_value)
        assert info["proficiency_sign_flipped"]
        assert np.allclose(params[: objective.n_inducing], -x[: objective.n_inducing])
        assert value == pytest.approx(objective.evaluate(params)[0], rel=1e-9)
        assert value >= flipped_value


def test_unlabelled_demonstrations_need_the_option(world, tmp_path: Path) -> None:
    demos = mislabelled(world, 12, math.nan)
    counts = counts_of(world, demos)
    assert counts.unlabelled == 12
    with pytest.raises(ValueError, match="estimate_proficiency"):
        fit("lirl", world.mdp, world.features("binary"), counts)
    result = fit("lirl", world.mdp, world.features("binary"), counts, estimate_proficiency=True)
    estimates = result.info["proficiency_estimates"]
    assert estimates["3"]["given"] is None and estimates["3"]["estimated"] < -0.3, estimates
    # Files: NaN only with allow_unlabelled; the demonstrator ids round-trip.
    path = tmp_path / "demos.npz"
    lio.save_demonstrations(path, demos)
    with pytest.raises(lio.FileFormatError, match="estimate_proficiency=true"):
        lio.load_demonstrations(path, world.mdp)
    loaded = lio.load_demonstrations(path, world.mdp, allow_unlabelled=True)
    assert [d.demonstrator for d in loaded] == [d.demonstrator for d in demos]
    assert sum(not d.labelled for d in loaded) == 12


def test_without_the_option_nothing_changes_bit_for_bit(world) -> None:
    """Ids leave the label groups (hence every fixed-label fit) exactly as without them."""
    with_ids = mislabelled(world, 6, -1.0)
    plain = [Demonstration(d.states, d.actions, d.proficiency) for d in with_ids]
    a, b = counts_of(world, plain), counts_of(world, with_ids)
    for name in ("state_action", "discounted_visits", "start_counts", "proficiencies"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert np.array_equal(getattr(a, name), getattr(a.by_demonstrator(), name)), name
    assert b.by_demonstrator().demonstrators == [0, 1, 2, 3] and a.demonstrators == [None, None]
    features = world.features("binary")
    first = fit("lirl", world.mdp, features, a, restarts=2)
    second = fit("lirl", world.mdp, features, b, restarts=2)
    assert np.array_equal(first.reward, second.reward)
    assert "proficiency_estimates" not in second.info
    gpirl = fit("gpirl", world.mdp, features, b, restarts=2)
    assert gpirl.info["demonstrations_used"] == 18


def test_a_strong_prior_keeps_labels_and_without_ids_labels_are_groups(world) -> None:
    counts = counts_of(world, [Demonstration(d.states, d.actions, d.proficiency)
                               for d in mislabelled(world, 8, -1.0)])
    result = fit("lirl", world.mdp, world.features("binary"), counts, estimate_proficiency=True,
                 proficiency_prior=1e6, restarts=2)
    estimates = result.info["proficiency_estimates"]
    assert set(estimates) == {"label 1", "label -1"}
    assert estimates["label 1"]["estimated"] == pytest.approx(1.0, abs=0.05)
    assert estimates["label -1"]["estimated"] == pytest.approx(-1.0, abs=0.05)
    with pytest.raises(ValueError, match="proficiency_prior"):
        fit("lirl", world.mdp, world.features("binary"), counts, proficiency_prior=-1.0)


def test_lirl_fit_on_files_writes_the_summary(world, tmp_path: Path) -> None:
    world_file, demos_file = tmp_path / "world.npz", tmp_path / "demos.npz"
    lio.save_world(world_file, lio.world_arrays(world, "binary"))
    lio.save_demonstrations(demos_file, mislabelled(world, 8, math.nan))
    base = [sys.executable, "-m", "lirl_ros", "fit", "--world", str(world_file), "--demos",
            str(demos_file), "--out", str(tmp_path / "reward.npy"), "--option", "restarts=1"]
    refused = subprocess.run(base, capture_output=True, text=True)
    assert refused.returncode == 2 and "estimate_proficiency=true" in refused.stderr
    summary = tmp_path / "summary.json"
    done = subprocess.run(
        base + ["--option", "estimate_proficiency=true", "--summary", str(summary)],
        capture_output=True, text=True,
    )
    assert done.returncode == 0, done.stderr
    written = json.loads(summary.read_text())
    assert {"evd", "seconds", "iterations", "proficiency_estimates"} <= set(written)
    assert written["proficiency_estimates"]["3"]["given"] is None


def test_estimating_declares_its_inputs_and_needs_the_experts_leverage(world) -> None:
    """Callers ask the registry what a fit takes (fit_inputs), not its options; the one rule
    tying estimate_proficiency to inducing leverage +1 is refused where options are checked."""
    assert fit_inputs("lirl", {"estimate_proficiency": True}) == FitInputs(True, True)
    assert fit_inputs("lirl", {}) == FitInputs() == fit_inputs("gpirl", {})
    for refuse in (lambda: validate_algorithm("lirl", {"estimate_proficiency": True,
                                                       "inducing_leverage": 0.5}),
                   lambda: ProficiencyOptions(inducing_leverage=0.5, estimate_proficiency=True)):
        with pytest.raises(ValueError, match="estimate_proficiency needs inducing_leverage 1"):
            refuse()
    features = world.features("binary")
    counts = counts_of(world, mislabelled(world, 4)).by_demonstrator()
    inducing = select_inducing_states(counts, features, np.random.default_rng(0))
    objective = LIRLObjective(world.mdp, features, counts, inducing, 0.5,
                              proficiency=EstimatedProficiencies(counts))
    with pytest.raises(ValueError, match="inducing leverage 1"):
        objective.evaluate(objective.initial_params(np.zeros(len(inducing))))
