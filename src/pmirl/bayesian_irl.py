"""Bayesian inverse reinforcement learning with PolicyWalk (Ramachandran & Amir, IJCAI 2007).

The non-modular baseline of thesis section 4.1.2 (Figure 4.2). The unknown reward is one number
per state, ``R[S]``, on the grid ``{-r_max, -r_max + delta, ..., r_max}``. The posterior is

    P(R | O) ∝ P(O | R) P(R),
    log P(O | R) = sum_i [alpha Q*(s_i, a_i; R) - logsumexp_b alpha Q*(s_i, b; R)],
    log P(R)     = -sum_s |R(s)| / prior_scale + const            (Laplacian prior: sparse rewards)

where ``O = {(s_i, a_i)}`` are the expert's state-action samples, ``alpha`` is the expert's
confidence and ``Q*`` is the optimal action value of reward ``R`` under the known dynamics and
discount (convention of :mod:`pmirl.mdp`, thesis 2.1.1).

PolicyWalk is Metropolis-Hastings on the reward grid. A proposal moves one uniformly chosen
state's reward by ``+delta`` or ``-delta`` (each with probability 1/2); a proposal leaving
``[-r_max, r_max]`` is rejected (the chain stays), which keeps the proposal symmetric, so the
acceptance probability is ``min(1, P(R'|O) / P(R|O))``. The trick of the paper is that ``Q*`` of
the proposal is cheap: evaluate the *current* optimal policy under the proposal; if that policy
is still greedy, its values are the proposal's ``Q*`` and nothing else is needed; otherwise run
policy iteration warm-started from it (typically one or two more evaluations). Here a policy
evaluation is a product with the cached inverse of ``I - gamma P_pi``, so a step in which the
policy stays optimal costs two small matrix-vector products.

Speed: on a 10 x 10 gridworld (100 states, 4 actions) a chain runs at roughly 0.05-0.1 s per
1000 steps with single-threaded BLAS. The matrices are tiny, so multi-threaded OpenBLAS only
adds contention: on a loaded machine it made chains 4-8 times slower. Run experiments with
``OPENBLAS_NUM_THREADS=1`` (or ``OMP_NUM_THREADS=1``) set before numpy is imported.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pmirl._threads import single_threaded_blas
from pmirl.mdp import TabularMDP, greedy_policy, policy_iteration
from pmirl.softmax import log_likelihood, logsumexp


def reward_grid(r_max: float, delta: float) -> np.ndarray:
    """The reward levels ``-r_max, -r_max + delta, ..., r_max`` (``2 r_max / delta`` steps).

    Args:
        r_max: bound on the absolute reward, ``> 0``.
        delta: grid step, ``> 0``, must divide ``2 r_max`` into a whole number of steps.

    Returns:
        ``[L]`` float64 levels, ``L = 2 r_max / delta + 1``.
    """
    if not (r_max > 0 and np.isfinite(r_max)):
        raise ValueError(f"r_max must be positive and finite, got {r_max}")
    if not (delta > 0 and np.isfinite(delta)):
        raise ValueError(f"delta must be positive and finite, got {delta}")
    n_steps = 2.0 * r_max / delta
    if abs(n_steps - round(n_steps)) > 1e-9 * max(1.0, n_steps):
        raise ValueError(
            f"delta={delta} does not divide [-r_max, r_max] = [{-r_max}, {r_max}] into whole "
            f"steps (2 * r_max / delta = {n_steps})"
        )
    return -r_max + delta * np.arange(int(round(n_steps)) + 1)


def laplace_log_prior(reward: np.ndarray, scale: float | None) -> float:
    """Independent Laplacian prior on each state's reward: ``-sum |R(s)| / scale`` (+ const).

    Args:
        reward: ``[S]`` (or ``[..., S]``) rewards.
        scale: Laplace scale ``b > 0``; ``None`` for a flat prior (returns 0).

    Returns:
        The log density up to the normalising constant ``-S log(2 b)``.
    """
    if scale is None:
        return 0.0
    if scale <= 0:
        raise ValueError(f"prior scale must be positive (or None for a flat prior), got {scale}")
    return float(-np.abs(reward).sum() / scale)


def boltzmann_log_likelihood(
    q: np.ndarray, states: np.ndarray, actions: np.ndarray, alpha: float
) -> float:
    """``sum_i [alpha Q(s_i, a_i) - logsumexp_b alpha Q(s_i, b)]`` (Ramachandran & Amir eq. 2).

    The same Boltzmann form as thesis eq. 2.3/2.5, with the same ``alpha`` in numerator and
    normaliser (a different temperature in the two would not be a likelihood).

    Args:
        q: ``[S, A]`` action values.
        states: ``[N]`` int expert states.
        actions: ``[N]`` int expert actions.
        alpha: confidence.

    Returns:
        The log likelihood of the samples.
    """
    return log_likelihood(np.asarray(q, dtype=np.float64)[states], actions, alpha)


def check_samples(states: np.ndarray, actions: np.ndarray, n_states: int, n_actions: int):
    states = np.asarray(states)
    actions = np.asarray(actions)
    if states.ndim != 1 or states.shape != actions.shape:
        raise ValueError(
            f"states and actions must be [N] arrays of equal length, got shapes "
            f"{states.shape} and {actions.shape}"
        )
    if len(states) and not (
        np.issubdtype(states.dtype, np.integer) and np.issubdtype(actions.dtype, np.integer)
    ):
        raise ValueError(
            f"states and actions must hold integer indices, got {states.dtype}, {actions.dtype}"
        )
    states = states.astype(np.int64)
    actions = actions.astype(np.int64)
    if len(states) and (states.min() < 0 or states.max() >= n_states):
        bad = int(np.flatnonzero((states < 0) | (states >= n_states))[0])
        raise ValueError(f"state {states[bad]} at sample {bad} is outside [0, {n_states - 1}]")
    if len(actions) and (actions.min() < 0 or actions.max() >= n_actions):
        bad = int(np.flatnonzero((actions < 0) | (actions >= n_actions))[0])
        raise ValueError(f"action {actions[bad]} at sample {bad} is outside [0, {n_actions - 1}]")
    return states, actions


@dataclass(frozen=True)
class PolicyWalkResult:
    """The output of :func:`policy_walk`.

    Attributes:
        samples: ``[n_samples, S]`` rewards kept after burn-in and thinning.
        reward_mean: ``[S]`` posterior mean estimate (mean of ``samples``; the paper's output).
        reward_map: ``[S]`` the reward with the highest log posterior among all rewards the
            chain evaluated (its states and its in-bounds proposals).
        log_posterior_map: log posterior (up to a constant) of ``reward_map``.
        log_posterior: ``[n_steps]`` log posterior of the chain's state after each step.
        acceptance_rate: accepted proposals / steps (out-of-bounds proposals count as rejected).
        n_policy_solves: proposals for which the current policy stopped being optimal, so policy
            iteration was run (warm-started from the current policy).
        n_evaluations: policy evaluations with a new policy (inverses of ``I - gamma P_pi``)
            computed, the initial solve included.
        n_steps: Metropolis-Hastings steps run.
        wall_time: seconds for the whole chain.
    """

    samples: np.ndarray
    reward_mean: np.ndarray
    reward_map: np.ndarray
    log_posterior_map: float
    log_posterior: np.ndarray
    acceptance_rate: float
    n_policy_solves: int
    n_evaluations: int
    n_steps: int
    wall_time: float


class _WarmSolver:
    """Optimal Q of state rewards under fixed dynamics, with a cached policy-evaluation inverse.

    The inverse of ``M_pi = I - gamma P_pi`` is carried along with the policy. When policy
    iteration changes the action at ``k`` states, only those rows of ``M_pi`` change, so the new
    inverse is a rank-``k`` Woodbury update of the old one (``O(k S^2)`` instead of ``O(S^3)``).
    An inverse is recomputed from scratch after ``refresh`` successive updates (or when ``k`` is
    large), so round-off cannot accumulate along the chain.
    """

    def __init__(self, mdp: TabularMDP, atol: float, refresh: int = 32):
        n_states, n_actions = mdp.n_states, mdp.n_actions
        discounted = mdp.gamma * mdp.continuation[:, None, None] * mdp.transitions
        self.discounted = discounted  # [S, A, S], gamma * P, zero at terminal states
        self.discounted_flat = discounted.reshape(n_states * n_actions, n_states)
        self.shape = (n_states, n_actions)
        self.rows = np.arange(n_states)
        self.identity = np.eye(n_states)
        self.atol = atol
        self.refresh = refresh
        self.max_rank = max(1, n_states // 8)
        self.n_evaluations = 0

    def inverse(self, policy: np.ndarray) -> tuple[np.ndarray, int]:
        """``(inv(I - gamma P_pi), 0)``: a fresh inverse and its number of updates."""
        self.n_evaluations += 1
        return np.linalg.inv(self.identity - self.discounted[self.rows, policy]), 0

    def update(self, inverse, old_policy: np.ndarray, new_policy: np.ndarray):
        """The inverse for ``new_policy`` from the one for ``old_policy`` (Woodbury identity)."""
        changed = np.flatnonzero(new_policy != old_policy)
        matrix, age = inverse
        if age >= self.refresh or len(changed) > self.max_rank:
            return self.inverse(new_policy)
        self.n_evaluations += 1
        # M_new = M + E_K D with D = rows K of (gamma P_old - gamma P_new).
        d = (
            self.discounted[changed, old_policy[changed]]
            - self.discounted[changed, new_policy[changed]]
        )
        columns = matrix[:, changed]  # M^-1 E_K, [S, k]
        d_inv = d @ matrix  # D M^-1, [k, S]
        core = np.eye(len(changed)) + d_inv[:, changed]  # I + D M^-1 E_K
        return matrix - columns @ np.linalg.solve(core, d_inv), age + 1

    def q(self, reward: np.ndarray, inverse) -> np.ndarray:
        values = inverse[0] @ reward
        return reward[:, None] + (self.discounted_flat @ values).reshape(self.shape)

    def is_greedy(self, q: np.ndarray, policy: np.ndarray) -> bool:
        return bool((q.max(axis=1) <= q[self.rows, policy] + self.atol).all())

    def solve(self, reward, policy, inverse):
        """Policy iteration from ``policy``: returns ``(q, policy, inverse)`` for ``reward``."""
        q = self.q(reward, inverse)
        for _ in range(10_000):
            improve = q.max(axis=1) > q[self.rows, policy] + self.atol
            if not improve.any():
                return q, policy, inverse
            new_policy = np.where(improve, np.argmax(q, axis=1), policy)
            inverse = self.update(inverse, policy, new_policy)
            policy = new_policy
            q = self.q(reward, inverse)
        raise RuntimeError("policy iteration did not converge in 10000 iterations")


def check_walk(settings: PolicyWalkSettings, prefix: str = "") -> None:
    """Refuse sampler settings that cannot run: a ValueError naming the field (``prefix``
    before each name, e.g. ``"birl_walk."`` for settings nested in a configuration)."""
    n_steps, burn_in, thinning = settings.n_steps, settings.burn_in, settings.thinning
    alpha, prior_scale = settings.alpha, settings.prior_scale
    if n_steps < 1 or burn_in < 0 or thinning < 1:
        raise ValueError(
            f"need {prefix}n_steps >= 1, {prefix}burn_in >= 0, {prefix}thinning >= 1; got "
            f"{n_steps}, {burn_in}, {thinning}"
        )
    if burn_in >= n_steps:
        raise ValueError(
            f"{prefix}burn_in={burn_in} leaves no samples from {prefix}n_steps={n_steps}"
        )
    if not (alpha >= 0 and np.isfinite(alpha)):
        raise ValueError(f"{prefix}alpha must be finite and non-negative, got {alpha}")
    if prior_scale is not None and not prior_scale > 0:
        raise ValueError(f"{prefix}prior_scale must be positive or None, got {prior_scale}")


def action_counts(states, actions, n_states: int, n_actions: int) -> np.ndarray:
    """``[S, A]`` how often each action was demonstrated in each state (samples checked by
    :func:`check_samples`)."""
    states, actions = check_samples(states, actions, n_states, n_actions)
    counts = np.zeros((n_states, n_actions))
    np.add.at(counts, (states, actions), 1.0)
    return counts


def _log_posterior(mdp: TabularMDP, states, actions, alpha: float, prior_scale):
    """``(reward, q) -> log posterior``: the Boltzmann likelihood of the observed states only
    (``counts[k, a]`` of action ``a`` at observed state ``k``) plus the Laplace prior."""
    counts_full = action_counts(states, actions, mdp.n_states, mdp.n_actions)
    observed = np.flatnonzero(counts_full.sum(axis=1))
    counts = counts_full[observed]
    visits = counts.sum(axis=1)
    inv_scale = 0.0 if prior_scale is None else 1.0 / prior_scale

    def log_posterior(reward: np.ndarray, q: np.ndarray) -> float:
        z = alpha * q[observed]
        lse = logsumexp(z, axis=1)
        return float((counts * z).sum() - visits @ lse - inv_scale * np.abs(reward).sum())

    return log_posterior


def _chain(mdp, levels, solver, log_posterior, rng, n_steps: int, keep: range) -> tuple:
    """The Metropolis-Hastings chain of PolicyWalk: kept level indices, the best posterior
    and its indices, the trace, the acceptances and the policy solves."""
    n_levels, n_states = len(levels), mdp.n_states
    index = rng.integers(n_levels, size=n_states)
    reward = levels[index]
    _, _, policy = policy_iteration(mdp.with_reward(reward), atol=solver.atol)
    inverse = solver.inverse(policy)
    current = log_posterior(reward, solver.q(reward, inverse))
    best, best_index = current, index.copy()
    pick = rng.integers(n_states, size=n_steps)
    step = 2 * rng.integers(2, size=n_steps) - 1
    log_u = np.log(rng.random(n_steps))
    kept = np.empty((len(keep), n_states), dtype=np.int64)
    trace = np.empty(n_steps)
    n_accepted = n_policy_solves = k = 0
    for t in range(n_steps):
        s, new_level = pick[t], index[pick[t]] + step[t]
        if 0 <= new_level < n_levels:
            proposal = reward.copy()
            proposal[s] = levels[new_level]
            q_new = solver.q(proposal, inverse)
            policy_new, inverse_new = policy, inverse
            if not solver.is_greedy(q_new, policy):
                n_policy_solves += 1
                q_new, policy_new, inverse_new = solver.solve(proposal, policy, inverse)
            candidate = log_posterior(proposal, q_new)
            if candidate > best:
                best, best_index = candidate, index.copy()
                best_index[s] = new_level
            if log_u[t] < candidate - current:
                index[s] = new_level
                reward, policy, inverse, current = proposal, policy_new, inverse_new, candidate
                n_accepted += 1
        trace[t] = current
        if k < len(keep) and t == keep[k]:
            kept[k] = index
            k += 1
    return kept, best, best_index, trace, n_accepted, n_policy_solves


@dataclass
class PolicyWalkSettings:
    """Settings of the PolicyWalk sampler (Ramachandran & Amir 2007, Fig. 3).

    Attributes:
        n_steps: Metropolis-Hastings steps (proposals).
        burn_in: steps discarded before samples are kept.
        thinning: keep every ``thinning``-th state after burn-in.
        delta: reward grid step and proposal size.
        r_max: rewards lie in ``[-r_max, r_max]``.
        alpha: expert confidence in the Boltzmann likelihood.
        prior_scale: Laplace prior scale; ``None`` for a flat prior on the grid.
    """

    n_steps: int = 2000
    burn_in: int = 500
    thinning: int = 1
    delta: float = 0.1
    r_max: float = 1.0
    alpha: float = 1.0
    prior_scale: float | None = 1.0


@single_threaded_blas
def policy_walk(
    mdp: TabularMDP,
    states: np.ndarray,
    actions: np.ndarray,
    settings: PolicyWalkSettings | None = None,
    *,
    seed: int | np.random.Generator | None = 0,
    **options,
) -> PolicyWalkResult:
    """Sample the Bayesian IRL reward posterior with PolicyWalk (Ramachandran & Amir 2007, Fig. 3).

    Args:
        mdp: the known dynamics, discount and terminal states; its ``reward`` is ignored.
        states: ``[N]`` int expert states.
        actions: ``[N]`` int expert actions.
        settings: the sampler's settings (None: ``PolicyWalkSettings(**options)``).
        seed: seed or numpy Generator; the initial reward is uniform on the grid.
        **options: fields of :class:`PolicyWalkSettings` (``n_steps=...``), without
            ``settings``.

    Returns:
        A :class:`PolicyWalkResult`.
    """
    if settings is None:
        settings = PolicyWalkSettings(**options)
    elif options:
        raise TypeError(f"policy_walk: give settings or {sorted(options)}, not both")
    n_steps, burn_in, r_max = settings.n_steps, settings.burn_in, settings.r_max
    check_walk(settings)
    levels = reward_grid(r_max, settings.delta)
    states, actions = check_samples(states, actions, mdp.n_states, mdp.n_actions)
    log_posterior = _log_posterior(mdp, states, actions, settings.alpha, settings.prior_scale)
    q_scale = max(1.0, r_max / (1.0 - mdp.gamma))
    solver = _WarmSolver(mdp, atol=1e-9 * q_scale)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    start = time.perf_counter()
    chain = _chain(
        mdp, levels, solver, log_posterior, rng, n_steps, range(burn_in, n_steps, settings.thinning)
    )
    kept, best, best_index, trace, n_accepted, n_policy_solves = chain
    samples = levels[kept]
    return PolicyWalkResult(
        samples=samples,
        reward_mean=samples.mean(axis=0),
        reward_map=levels[best_index],
        log_posterior_map=best,
        log_posterior=trace,
        acceptance_rate=n_accepted / n_steps,
        n_policy_solves=n_policy_solves,
        n_evaluations=solver.n_evaluations,
        n_steps=n_steps,
        wall_time=time.perf_counter() - start,
    )


def as_mdp(mdp: TabularMDP | tuple[np.ndarray, float]) -> TabularMDP:
    if isinstance(mdp, TabularMDP):
        return mdp
    try:
        transitions, gamma = mdp
    except (TypeError, ValueError):
        raise ValueError(
            "mdp must be a TabularMDP (its reward is ignored) or a (transitions, gamma) pair"
        ) from None
    transitions = np.asarray(transitions, dtype=np.float64)
    return TabularMDP(transitions, np.zeros(transitions.shape[0]), gamma)


@dataclass
class BayesianIRL(PolicyWalkSettings):
    """Bayesian IRL estimator (PolicyWalk sampler), scikit-learn style.

    Its fields are the sampler's (:class:`PolicyWalkSettings`) and ``random_state``; :meth:`fit`
    learns ``reward_mean_`` (posterior mean, the paper's estimate), ``reward_map_``,
    ``acceptance_rate_``, ``samples_``, ``result_`` (the full :class:`PolicyWalkResult`),
    ``mdp_`` (the dynamics with ``reward_mean_`` as reward) and ``optimal_policy_`` (greedy
    optimal policy of ``reward_mean_``, ties to the lowest action).

    Example::

        birl = BayesianIRL(n_steps=3000, burn_in=1000, alpha=5.0).fit(mdp, states, actions)
        policy_agreement(q_true, birl.q_values_())
    """

    random_state: int | None = 0

    def fit(
        self,
        mdp: TabularMDP | tuple[np.ndarray, float],
        states: np.ndarray,
        actions: np.ndarray,
    ) -> BayesianIRL:
        """Sample the reward posterior given expert ``(states[i], actions[i])`` samples.

        Args:
            mdp: a :class:`~pmirl.mdp.TabularMDP` (its reward is ignored) or a
                ``(transitions[S, A, S], gamma)`` pair.
            states: ``[N]`` int expert states.
            actions: ``[N]`` int expert actions.

        Returns:
            ``self``.
        """
        mdp = as_mdp(mdp)
        result = policy_walk(mdp, states, actions, self, seed=self.random_state)
        self.result_ = result
        self.samples_ = result.samples
        self.reward_mean_ = result.reward_mean
        self.reward_map_ = result.reward_map
        self.acceptance_rate_ = result.acceptance_rate
        self.mdp_ = mdp.with_reward(result.reward_mean)
        self._q_mean = policy_iteration(self.mdp_)[1]
        self.optimal_policy_ = greedy_policy(self._q_mean)
        return self

    def q_values_(self, reward: str = "mean") -> np.ndarray:
        """``[S, A]`` optimal action values of the posterior ``"mean"`` or ``"map"`` reward."""
        if not hasattr(self, "result_"):
            raise RuntimeError("BayesianIRL is not fitted: call fit() first")
        if reward == "mean":
            return self._q_mean.copy()
        if reward == "map":
            return policy_iteration(self.mdp_.with_reward(self.reward_map_))[1]
        raise ValueError(f"reward must be 'mean' or 'map', got {reward!r}")
