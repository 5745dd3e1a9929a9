"""The learners of Figure 4.2 on the modular gridworld (thesis section 4.1).

A :class:`GridLearning` holds the world (grid, objects, true rewards and discounts), the
expert (greedy or softmax, eq. 2.3) and the learners' settings: modular IRL (eq. 2.5,
L-BFGS; discounts fixed at the truth or free), Bayesian IRL (PolicyWalk,
:mod:`pmirl.bayesian_irl`) and Maximum Causal Entropy IRL (:mod:`pmirl.gridworld.mce_irl`).
The functions draw a layout, the expert's state-action samples and fit each learner,
returning its Q on every state (to compare by :func:`pmirl.metrics.policy_agreement`) with its
timings.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from pmirl._checks import check_choice
from pmirl.bayesian_irl import BayesianIRL, PolicyWalkSettings, check_walk
from pmirl.features import Demonstrations
from pmirl.fitting import fit
from pmirl.gridworld.layout import EXPERT_POLICIES, GridLayout, grid_features, random_layout
from pmirl.gridworld.mce_irl import MaxCausalEntropyIRL
from pmirl.mdp import TabularMDP, gridworld_mdp
from pmirl.metrics import best_action_sets, greedy_actions
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective

EXPERT_TIES = ("random", "lowest")


def figure_walk() -> PolicyWalkSettings:
    """Figure 4.2's PolicyWalk: 20,000 steps, 5,000 burn-in, confidence 20 (see the experiment)."""
    return PolicyWalkSettings(n_steps=20_000, burn_in=5_000, alpha=20.0)


@dataclass
class GridLearning:
    """The world, the expert and the learners of a gridworld learning curve.

    Attributes:
        size: grid side (the thesis's code: 10, i.e. 100 states).
        n_objects: objects per module (thesis: 4).
        rewards: true module rewards (one per module; thesis: 4 modules).
        discounts: true module discounts (our choice; the thesis does not list them).
        moves: 4 or 8 grid moves (distance metric: the move set's shortest path).
        expert: ``"greedy"`` (default) or ``"softmax"`` (eq. 2.3 with ``expert_eta``).
        expert_eta: the softmax expert's confidence.
        expert_ties: the greedy expert's ties: ``"random"`` (default) or ``"lowest"``.
        modular_reward_bound: modular fits bound each reward in ``[-b, b]`` (eta fixed at 1).
        modular_free_starts: L-BFGS starts of the free-discount fit (non-concave).
        modular_fixed_starts: L-BFGS starts of the fixed-discount fit (concave: 1 suffices).
        birl_gamma: discount of Bayesian IRL's MDP.
        birl_walk: Bayesian IRL's sampler (:class:`pmirl.bayesian_irl.PolicyWalkSettings`: chain
            length, burn-in, thinning, reward grid step and bound, the expert confidence it
            assumes, Laplace prior scale); a dict of its fields is accepted.
        mce_gamma: discount of MCE IRL's MDP (the same dynamics as Bayesian IRL's).
        mce_l2: precision of MCE IRL's Gaussian prior on the state rewards.
    """

    size: int = 10
    n_objects: int = 4
    rewards: tuple[float, ...] = (1.0, 2.0, -1.0, -2.0)
    discounts: tuple[float, ...] = (0.9, 0.8, 0.7, 0.6)
    moves: int = 4
    expert: str = "greedy"
    expert_eta: float = 5.0
    expert_ties: str = "random"
    modular_reward_bound: float = 1000.0
    modular_free_starts: int = 4
    modular_fixed_starts: int = 1
    birl_gamma: float = 0.9
    birl_walk: PolicyWalkSettings = field(default_factory=figure_walk)
    mce_gamma: float = 0.9
    mce_l2: float = 0.1

    def __post_init__(self) -> None:
        self.rewards = tuple(float(r) for r in self.rewards)
        self.discounts = tuple(float(g) for g in self.discounts)
        if len(self.rewards) != len(self.discounts) or not self.rewards:
            raise ValueError(
                f"{self._name}: need one discount per reward, got {len(self.rewards)} rewards and "
                f"{len(self.discounts)} discounts"
            )
        if not all(0.0 <= g <= 1.0 for g in self.discounts):
            raise ValueError(f"{self._name}: discounts must lie in [0, 1], got {self.discounts}")
        if self.n_modules * self.n_objects > self.size**2:
            raise ValueError(
                f"{self._name}: {self.n_modules} x {self.n_objects} objects do not fit on a "
                f"{self.size}x{self.size} grid"
            )
        check_choice("expert", self.expert, EXPERT_POLICIES, self._name)
        check_choice("expert_ties", self.expert_ties, EXPERT_TIES, self._name)
        if not self.expert_eta > 0:
            raise ValueError(f"{self._name}: expert_eta must be positive, got {self.expert_eta}")
        if not self.modular_reward_bound > 0:
            raise ValueError(
                f"{self._name}: modular_reward_bound must be positive, "
                f"got {self.modular_reward_bound}"
            )
        if self.modular_free_starts < 1 or self.modular_fixed_starts < 1:
            raise ValueError(f"{self._name}: the L-BFGS start counts must be >= 1")
        if not 0.0 <= self.birl_gamma < 1.0:
            raise ValueError(f"{self._name}: birl_gamma must lie in [0, 1), got {self.birl_gamma}")
        if not 0.0 <= self.mce_gamma < 1.0 or not self.mce_l2 > 0:
            raise ValueError(
                f"{self._name}: need 0 <= mce_gamma < 1 and mce_l2 > 0, got {self.mce_gamma}, "
                f"{self.mce_l2}"
            )
        if isinstance(self.birl_walk, dict):
            self.birl_walk = PolicyWalkSettings(**self.birl_walk)
        try:
            check_walk(self.birl_walk, "birl_walk.")
        except ValueError as err:
            raise ValueError(f"{self._name}: {err}") from None

    @property
    def _name(self) -> str:
        return type(self).__name__  # errors name the caller's class (e.g. an experiment Config)

    @property
    def n_modules(self) -> int:
        return len(self.rewards)

    @property
    def n_states(self) -> int:
        return self.size * self.size

    def birl(self, seed: int) -> BayesianIRL:
        """The Bayesian IRL estimator of the ``birl_walk`` settings."""
        return BayesianIRL(**asdict(self.birl_walk), random_state=seed)


def derived_seed(*keys: int) -> int:
    """A 32-bit seed determined by ``keys`` (e.g. repetition seed and sample size).

    Keyed by value rather than by position, so adding a sample size does not move the others.
    """
    return int(np.random.SeedSequence([int(k) for k in keys]).generate_state(1)[0])


def make_layout(world: GridLearning, seed: int) -> GridLayout:
    """The repetition's random layout: ``n_objects`` objects per module at distinct cells."""
    return random_layout(world.size, world.n_modules, world.n_objects, seed, world.moves)


def truth_model(world: GridLearning, layout: GridLayout) -> tuple[ModularModel, np.ndarray]:
    """The expert's modular model (eta = ``expert_eta``) and its true ``theta``."""
    model = ModularModel(tuple(Module(n) for n in layout.module_names), eta=world.expert_eta)
    return model, model.pack(world.rewards, world.discounts)


def expert_samples(
    world: GridLearning, layout: GridLayout, n_samples: int, seed: int
) -> Demonstrations:
    """``n_samples`` expert state-action pairs at states drawn uniformly with replacement.

    Greedy expert: an optimal action of the true modular Q (eq. 2.1, 2.2); ties broken uniformly
    at random (``expert_ties="random"``) or to the lowest index. Softmax expert: an action
    sampled from eq. 2.3 with ``expert_eta``. ``groups["state"]`` holds the state ids.
    """
    if n_samples < 1:
        raise ValueError(f"the number of samples must be >= 1, got {n_samples}")
    rng = np.random.default_rng(seed)
    states = rng.integers(0, layout.n_states, size=int(n_samples))
    features = grid_features(layout, states)
    model, theta = truth_model(world, layout)
    if world.expert == "softmax":
        p = model.policy(theta, features)
        u = rng.random(states.size)
        actions = np.minimum((p.cumsum(axis=1) < u[:, None]).sum(axis=1), p.shape[1] - 1)
    elif world.expert_ties == "lowest":
        actions = greedy_actions(model.q_values(theta, features))
    else:
        best = best_action_sets(model.q_values(theta, features))
        # uniform among the optimal actions: argmax of random keys on the optimal set
        actions = np.where(best, rng.random(best.shape), -1.0).argmax(axis=1)
    return Demonstrations(features, actions.astype(np.int64), {"state": states})


def modular_model(world: GridLearning, layout: GridLayout, free_discounts: bool) -> ModularModel:
    """The learner: eta = 1, rewards in ``[-b, b]``, discounts fixed at the truth or free."""
    bound = (-world.modular_reward_bound, world.modular_reward_bound)
    modules = tuple(
        Module(name, reward_bounds=bound, fixed_discount=None if free_discounts else gamma)
        for name, gamma in zip(layout.module_names, world.discounts, strict=True)
    )
    return ModularModel(modules)


def fit_modular(
    world: GridLearning,
    layout: GridLayout,
    demos: Demonstrations,
    free_discounts: bool,
    seed: int = 0,
) -> dict:
    """Fit modular IRL (eq. 2.5, L-BFGS) and return its Q on all states plus timings.

    Returns:
        ``{"q": [S, A], "params": dict, "compile_time_s", "fit_time_s", "wall_time_s"}``.
    """
    start = time.perf_counter()
    model = modular_model(world, layout, free_discounts)
    objective = Objective(model, demos)
    centre = model.bounds.mean(axis=1)
    objective.value_and_grad(centre)  # compile the gradient and the batch function once
    objective.batch(centre[None])
    compiled = time.perf_counter()
    starts = world.modular_free_starts if free_discounts else world.modular_fixed_starts
    result = fit(
        model, demos, method="lbfgs", objective=objective, random_state=seed, n_starts=starts
    )
    q = model.q_values(result.params, grid_features(layout))
    end = time.perf_counter()
    return {
        "q": q,
        "params": result.parameters,
        "compile_time_s": compiled - start,
        "fit_time_s": end - compiled,
        "wall_time_s": end - start,
    }


def birl_mdp(world: GridLearning) -> TabularMDP:
    """Bayesian IRL's MDP: the gridworld's dynamics, discount ``birl_gamma`` (reward ignored)."""
    return gridworld_mdp(world.size, world.moves, gamma=world.birl_gamma)


def fit_birl(world: GridLearning, mdp: TabularMDP, demos: Demonstrations, seed: int) -> dict:
    """Run PolicyWalk on the samples; Q of the posterior-mean reward's optimal policy.

    Returns:
        ``{"q": [S, A], "acceptance_rate", "wall_time_s", ...}``.
    """
    start = time.perf_counter()
    birl = world.birl(seed).fit(mdp, demos.groups["state"], demos.actions)
    q = birl.q_values_("mean")
    wall = time.perf_counter() - start
    return {
        "q": q,
        "acceptance_rate": float(birl.acceptance_rate_),
        "n_policy_solves": int(birl.result_.n_policy_solves),
        "chain_time_s": float(birl.result_.wall_time),
        "compile_time_s": 0.0,
        "fit_time_s": wall,
        "wall_time_s": wall,
    }


def fit_mce(world: GridLearning, demos: Demonstrations) -> dict:
    """Tabular MCE IRL (:mod:`pmirl.gridworld.mce_irl`) on the gridworld's dynamics with
    discount ``mce_gamma``; its soft Q on every state.

    Returns:
        ``{"q": [S, A], "log_likelihood", "lbfgs_iterations", "wall_time_s", ...}``.
    """
    start = time.perf_counter()
    mdp = gridworld_mdp(world.size, world.moves, gamma=world.mce_gamma)
    mce = MaxCausalEntropyIRL(l2=world.mce_l2).fit(mdp, demos.groups["state"], demos.actions)
    wall = time.perf_counter() - start
    return {
        "q": mce.q_values_,
        "log_likelihood": mce.log_likelihood_,
        "lbfgs_iterations": mce.n_iterations_,
        "converged": mce.converged_,
        "compile_time_s": 0.0,
        "fit_time_s": wall,
        "wall_time_s": wall,
    }


def first_reaching(sizes, means, threshold: float) -> int | None:
    """The smallest sample size whose mean agreement is ``>= threshold`` (None if none is)."""
    hits = [int(n) for n, m in sorted(zip(sizes, means, strict=True)) if m >= threshold - 1e-12]
    return hits[0] if hits else None
