"""Bayesian nonparametric feature construction for IRL (BNP-FIRL; Choi & Kim, IJCAI 2013).

The reward is linear in composite features, each a logical conjunction of (possibly negated)
binary atomic features:

    r(s) = sum_k w_k psi_k(s),   psi_k(s) = AND_{m : z_mk = 1} (phi_m(s) XOR u_mk).

Prior: the M x K membership matrix Z follows an Indian buffet process IBP(alpha) with the M
atomic features as customers and the composite features as dishes (so K is unbounded and
learned); negations u_mk ~ Bernoulli(1/2); weights w_k ~ N(0, sigma^2). Likelihood: the BIRL
Boltzmann likelihood of the positive demonstrations' (state, action) counts under
confidence * Q*(r) (``birl.BoltzmannLikelihood``, exact Q* by warm-started policy iteration).

MCMC, one sweep (atomic features in a random order drawn from ``seed``):

1. Gibbs on every z_mk of a composite feature that has other members, with the IBP
   conditional P(z_mk = 1 | rest) = m_{-m,k} / M times the likelihood. A flip that leaves
   psi_k unchanged on every state (common with nested distance thresholds) costs no solve.
2. For each atomic feature m, a Metropolis-Hastings move on its singleton composite features
   (members = {m} alone): replace them by k' new singletons, k' drawn from a geometric
   proposal q(k') = 2^-(k'+1) with negations and weights from their priors; the IBP's
   Poisson(alpha / M) conditional over k' and the proposal ratio enter the acceptance. This is
   how composite features are born and die.
3. MH flips of u_mk for members (the negations of non-members are redrawn from the prior).
4. ``weight_moves`` random-walk MH updates N(0, ``weight_step``^2) of every w_k.

Choices the paper leaves open, and ours: alpha = 1, sigma = 5, confidence = 1 (as BIRL);
the chain starts empty (r = 0) or from ``init``'s composite model; ``n_sweeps`` = 12 with
``burn_in`` = 4 (timings: docs/algorithms.md, 'Measured'). The reported reward is
the MAP state among the kept end-of-sweep samples (``estimate="map"``, default; the log
posterior includes the IBP's left-ordered-form probability) or the posterior mean reward over
them (``estimate="mean"``). The learned formulas transfer to other worlds through
``FitResult.predict`` (``CompositeRewardModel``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.special import gammaln

from lirl_ros.core.algorithms.birl import BoltzmannLikelihood
from lirl_ros.core.algorithms.results import FitResult, IRLProblem, irl_algorithm
from lirl_ros.core.config import Settings, setting
from lirl_ros.core.engine.planning import PolicySolution

__all__ = ["BNPFIRLOptions", "CompositeRewardModel", "fit", "ibp_log_prior"]


@dataclass
class CompositeRewardModel:
    """r = sum_k w_k AND_{m in column k} (phi_m XOR u_mk): the learned formulas and weights."""

    members: np.ndarray  # (M, K) bool
    negations: np.ndarray  # (M, K) bool
    weights: np.ndarray  # (K,)

    def composite(self, features: np.ndarray) -> np.ndarray:
        """(S, K) composite features of a binary atomic feature matrix."""
        atoms = np.asarray(features) > 0.5
        out = np.ones((atoms.shape[0], self.weights.size), dtype=bool)
        for k in range(self.weights.size):
            rows = np.flatnonzero(self.members[:, k])
            out[:, k] = np.all(atoms[:, rows] ^ self.negations[rows, k], axis=1)
        return out

    def predict(self, features: np.ndarray) -> np.ndarray:
        return self.composite(features).astype(np.float64) @ self.weights

    def formulas(self) -> list[str]:
        """Human-readable conjunctions, e.g. 'w=+2.31: f3 & !f40'."""
        text = []
        for k in range(self.weights.size):
            rows = np.flatnonzero(self.members[:, k])
            literals = [("!" if self.negations[m, k] else "") + f"f{m}" for m in rows]
            text.append(f"w={self.weights[k]:+.2f}: " + " & ".join(literals))
        return text


def ibp_log_prior(members: np.ndarray, alpha: float) -> float:
    """log P([Z]) of the IBP's left-ordered form (Griffiths & Ghahramani 2005), M rows."""
    n_rows, n_cols = members.shape
    harmonic = float(np.sum(1.0 / np.arange(1, n_rows + 1)))
    value = -alpha * harmonic
    if n_cols == 0:
        return value
    sizes = members.sum(axis=0)
    _, multiplicity = np.unique(members.T, axis=0, return_counts=True)
    value += n_cols * np.log(alpha) - float(np.sum(gammaln(multiplicity + 1)))
    value += float(np.sum(gammaln(n_rows - sizes + 1) + gammaln(sizes) - gammaln(n_rows + 1)))
    return value


class _Chain:
    """The sampler's state (Z, U, w, Psi, reward) with its likelihood and Q* solution."""

    def __init__(
        self,
        atoms: np.ndarray,
        likelihood: BoltzmannLikelihood,
        model: CompositeRewardModel,
    ) -> None:
        self.atoms = atoms
        self.likelihood = likelihood
        self.z = model.members.copy()
        self.u = model.negations.copy()
        self.w = model.weights.astype(np.float64).copy()
        self.psi = model.composite(atoms)
        self.reward = self.psi.astype(np.float64) @ self.w
        self.log_lik, self.solution = likelihood(self.reward, None)
        self.solves = 1

    @property
    def n_composite(self) -> int:
        return self.w.size

    def column(self, rows: np.ndarray, negations: np.ndarray) -> np.ndarray:
        return np.all(self.atoms[:, rows] ^ negations, axis=1)

    def evaluate(self, reward: np.ndarray) -> tuple[float, PolicySolution]:
        self.solves += 1
        return self.likelihood(reward, self.solution)

    def model(self) -> CompositeRewardModel:
        return CompositeRewardModel(self.z.copy(), self.u.copy(), self.w.copy())


def _gibbs_memberships(chain: _Chain, order: np.ndarray, rng: np.random.Generator) -> None:
    n_atoms = chain.atoms.shape[1]
    for m in order:
        for k in range(chain.n_composite):
            others = int(chain.z[:, k].sum()) - int(chain.z[m, k])
            if others == 0:
                continue  # a singleton: born and killed by the singleton move
            flipped = chain.z[:, k].copy()
            flipped[m] = not flipped[m]
            rows = np.flatnonzero(flipped)
            psi_new = chain.column(rows, chain.u[rows, k])
            log_prior_one = np.log(others / n_atoms)
            log_prior_zero = np.log1p(-others / n_atoms)
            if np.array_equal(psi_new, chain.psi[:, k]):
                new_lik, solution = chain.log_lik, None
            else:
                reward = chain.reward + chain.w[k] * (psi_new.astype(np.float64) - chain.psi[:, k])
                new_lik, solution = chain.evaluate(reward)
            lik_one, lik_zero = (new_lik, chain.log_lik) if flipped[m] else (chain.log_lik, new_lik)
            log_odds = log_prior_one + lik_one - log_prior_zero - lik_zero
            choose_one = rng.random() < 1.0 / (1.0 + np.exp(-np.clip(log_odds, -700, 700)))
            if choose_one == bool(flipped[m]):
                chain.z[m, k] = flipped[m]
                if solution is not None:
                    chain.reward = reward
                    chain.psi[:, k] = psi_new
                    chain.log_lik, chain.solution = new_lik, solution


def _singleton_moves(
    chain: _Chain, order: np.ndarray, rng: np.random.Generator, alpha: float, sigma: float
) -> None:
    n_atoms = chain.atoms.shape[1]
    rate = alpha / n_atoms
    for m in order:
        sizes = chain.z.sum(axis=0)
        singles = np.flatnonzero(chain.z[m] & (sizes == 1))
        k_new = int(rng.geometric(0.5)) - 1  # q(k) = 2^-(k+1), k = 0, 1, ...
        if k_new == 0 and singles.size == 0:
            continue
        new_u = rng.random(k_new) < 0.5
        new_w = rng.normal(0.0, sigma, size=k_new)
        keep = np.setdiff1d(np.arange(chain.n_composite), singles)
        new_psi = chain.atoms[:, [m]] ^ new_u[None, :]
        reward = chain.psi[:, keep].astype(np.float64) @ chain.w[keep] + new_psi @ new_w
        new_lik, solution = chain.evaluate(reward)
        k_old = singles.size
        # Target: Poisson(rate) over the count; proposal q(k) = 2^-(k+1); the new columns'
        # u and w are drawn from their priors, so their densities cancel.
        log_ratio = (
            new_lik
            - chain.log_lik
            + (k_new - k_old) * np.log(rate)
            - gammaln(k_new + 1)
            + gammaln(k_old + 1)
            + (k_new - k_old) * np.log(2.0)
        )
        if np.log(rng.random()) < log_ratio:
            z_new = np.zeros((n_atoms, k_new), dtype=bool)
            z_new[m] = True
            u_new = np.zeros((n_atoms, k_new), dtype=bool)
            u_new[m] = new_u
            u_new[np.arange(n_atoms) != m] = rng.random((n_atoms - 1, k_new)) < 0.5
            chain.z = np.hstack([chain.z[:, keep], z_new])
            chain.u = np.hstack([chain.u[:, keep], u_new])
            chain.w = np.concatenate([chain.w[keep], new_w])
            chain.psi = np.hstack([chain.psi[:, keep], new_psi])
            chain.reward, chain.log_lik, chain.solution = reward, new_lik, solution


def _negation_moves(chain: _Chain, rng: np.random.Generator) -> None:
    for k in range(chain.n_composite):
        outside = ~chain.z[:, k]
        chain.u[outside, k] = rng.random(int(outside.sum())) < 0.5
        rows = np.flatnonzero(chain.z[:, k])
        for m in rows:
            negations = chain.u[rows, k].copy()
            negations[rows == m] = ~negations[rows == m]
            psi_new = chain.column(rows, negations)
            if np.array_equal(psi_new, chain.psi[:, k]):
                chain.u[m, k] = ~chain.u[m, k]  # likelihood and prior unchanged: accept
                continue
            reward = chain.reward + chain.w[k] * (psi_new.astype(np.float64) - chain.psi[:, k])
            new_lik, solution = chain.evaluate(reward)
            if np.log(rng.random()) < new_lik - chain.log_lik:
                chain.u[m, k] = ~chain.u[m, k]
                chain.psi[:, k] = psi_new
                chain.reward, chain.log_lik, chain.solution = reward, new_lik, solution


def _weight_moves(
    chain: _Chain, rng: np.random.Generator, sigma: float, step: float, repeats: int
) -> None:
    for _ in range(repeats):
        for k in range(chain.n_composite):
            if not chain.psi[:, k].any():
                chain.w[k] = rng.normal(0.0, sigma)  # no state has it: the prior is exact
                continue
            proposed = chain.w[k] + step * rng.normal()
            reward = chain.reward + (proposed - chain.w[k]) * chain.psi[:, k]
            new_lik, solution = chain.evaluate(reward)
            log_prior = -0.5 * (proposed**2 - chain.w[k] ** 2) / sigma**2
            if np.log(rng.random()) < new_lik - chain.log_lik + log_prior:
                chain.w[k] = proposed
                chain.reward, chain.log_lik, chain.solution = reward, new_lik, solution


def _log_posterior(chain: _Chain, alpha: float, sigma: float) -> float:
    return (
        chain.log_lik
        + ibp_log_prior(chain.z, alpha)
        - float(chain.z.sum()) * np.log(2.0)
        - 0.5 * float(chain.w @ chain.w) / sigma**2
        - chain.n_composite * np.log(sigma * np.sqrt(2.0 * np.pi))
    )


#: Weights the greedy start tries for each singleton, as multiples of weight_scale.
GREEDY_WEIGHTS = (-1.0, -0.4, -0.2, 0.2, 0.4, 1.0)


def _greedy_start(
    chain: _Chain, rounds: int, alpha: float, sigma: float
) -> CompositeRewardModel | None:
    """A better first state than r = 0: up to `rounds` singletons (an atom or its negation
    with one of GREEDY_WEIGHTS), each the one that raises the log posterior most, while it
    rises. The empty chain's births are single random proposals, and on some seeds none of
    its 12 sweeps is accepted: it then returns the zero reward."""
    n_atoms = chain.atoms.shape[1]
    model = chain.model()
    value = _log_posterior(chain, alpha, sigma)
    for _ in range(rounds):
        best: tuple[float, int, bool, float] | None = None
        for m in range(n_atoms):
            for negated in (False, True):
                column = (chain.atoms[:, m] ^ negated).astype(np.float64)
                if not column.any() or column.all():
                    continue  # a constant: no reward difference between states
                for scale in GREEDY_WEIGHTS:
                    w = scale * sigma
                    log_lik, _ = chain.evaluate(chain.reward + w * column)
                    score = log_lik - 0.5 * w * w / sigma**2
                    if best is None or score > best[0]:
                        best = (score, m, negated, w)
        if best is None:
            break
        _, m, negated, w = best
        z = np.zeros((n_atoms, 1), dtype=bool)
        z[m] = True
        u = np.zeros((n_atoms, 1), dtype=bool)
        u[m] = negated
        candidate = CompositeRewardModel(
            np.hstack([model.members, z]), np.hstack([model.negations, u]),
            np.concatenate([model.weights, [w]]),
        )
        trial = _Chain(chain.atoms, chain.likelihood, candidate)
        chain.solves += trial.solves
        trial_value = _log_posterior(trial, alpha, sigma)
        if trial_value <= value:
            break
        model, value = candidate, trial_value
        chain.z, chain.u, chain.w = trial.z, trial.u, trial.w
        chain.psi, chain.reward = trial.psi, trial.reward
        chain.log_lik, chain.solution = trial.log_lik, trial.solution
    return model


@dataclass(frozen=True)
class BNPFIRLOptions(Settings):
    """BNP-FIRL's options (docs/algorithms.md, 'BNP-FIRL')."""

    OWNER: ClassVar[str] = "bnpfirl option"

    alpha: float = setting(
        1.0, "the Indian buffet process's concentration: larger expects more composite features",
        low=0.0, high=1e6, open_low=True)
    weight_scale: float = setting(
        5.0, "sigma of the weights' prior N(0, sigma^2)", low=0.0, high=1e6, open_low=True)
    confidence: float = setting(
        1.0, "alpha of the likelihood's Boltzmann policy exp(alpha Q*), as BIRL's", low=0.0,
        high=1e6, open_low=True)
    n_sweeps: int = setting(12, "MCMC sweeps, burn_in included", low=1, high=10_000)
    burn_in: int = setting(
        4, "sweeps discarded first; the reward comes from the end states of the rest", low=0,
        high=10_000)
    weight_step: float = setting(
        1.0, "standard deviation of the weights' random-walk proposals", low=0.0, high=1e6,
        open_low=True)
    weight_moves: int = setting(
        2, "random-walk MH passes over every weight per sweep", low=0, high=1_000)
    estimate: str = setting(
        "map", "the reported reward: map: the kept end-of-sweep sample with the highest log "
        "posterior; mean: the kept samples' mean reward", choices=("map", "mean"))
    greedy_features: int = setting(
        3, "at most this many singletons (an atom or its negation) the greedy start of a cold "
        "chain adds, each the one raising the log posterior most (0: start from r = 0)", low=0,
        high=20)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.burn_in < self.n_sweeps:  # burn_in must leave samples to keep
            raise ValueError(
                f"bnpfirl needs burn_in < n_sweeps, got {self.burn_in} and {self.n_sweeps}"
            )


@irl_algorithm("bnpfirl", settings=BNPFIRLOptions)
def fit(problem: IRLProblem, options: BNPFIRLOptions) -> FitResult:
    """BNP-FIRL on binary atomic features and the positive demonstrations."""
    alpha, weight_scale, confidence = options.alpha, options.weight_scale, options.confidence
    n_sweeps, burn_in, estimate = options.n_sweeps, options.burn_in, options.estimate
    features = problem.features
    if not np.all((features == 0.0) | (features == 1.0)):
        raise ValueError("BNP-FIRL composes binary atomic features; features must be 0/1")
    positive = problem.positive("BNP-FIRL")
    atoms = features > 0.5
    n_atoms = atoms.shape[1]
    likelihood = BoltzmannLikelihood(problem.mdp, positive.state_action.sum(axis=0), confidence)
    start_model = CompositeRewardModel(
        np.zeros((n_atoms, 0), dtype=bool), np.zeros((n_atoms, 0), dtype=bool), np.zeros(0)
    )
    model = None if problem.init is None else problem.init.model
    if isinstance(model, CompositeRewardModel) and model.members.shape[0] == n_atoms:
        start_model = model
    chain = _Chain(atoms, likelihood, start_model)
    if chain.n_composite == 0:  # not a warm start from features found before
        _greedy_start(chain, options.greedy_features, alpha, weight_scale)
    rng = np.random.default_rng(problem.seed)

    best_model, best_value, best_reward = None, -np.inf, chain.reward.copy()
    kept = []
    for sweep in range(n_sweeps):
        order = rng.permutation(n_atoms)
        _gibbs_memberships(chain, order, rng)
        _singleton_moves(chain, order, rng, alpha, weight_scale)
        _negation_moves(chain, rng)
        _weight_moves(chain, rng, weight_scale, options.weight_step, options.weight_moves)
        if sweep >= burn_in:
            kept.append(chain.reward.copy())
            value = _log_posterior(chain, alpha, weight_scale)
            if value > best_value:
                best_model, best_value, best_reward = chain.model(), value, chain.reward.copy()
    samples = np.array(kept)
    mean = samples.mean(axis=0)
    reward = best_reward if estimate == "map" else mean
    return problem.result(
        reward,
        iterations=n_sweeps,
        objective=best_value,
        converged=True,
        model=best_model if estimate == "map" else None,
        variance=samples.var(axis=0),
        info={
            "demonstrations_used": positive.total,
            "estimate": estimate,
            "n_composite": int(best_model.weights.size) if best_model is not None else 0,
            "formulas": best_model.formulas() if best_model is not None else [],
            "likelihood_solves": chain.solves,
            "seed": problem.seed,
        },
    )
