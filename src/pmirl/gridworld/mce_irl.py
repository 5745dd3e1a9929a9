"""Tabular Maximum Causal Entropy IRL (Ziebart 2010), the non-modular peer of Figure 4.2.

The reward is linear in one-hot state features, ``R(s) = theta_s``; the expert is modelled by
the maximum causal entropy policy of that reward, the softmax of the *soft* Q (Ziebart's thesis,
eq. 6.5-6.6; the same reward convention as :mod:`pmirl.mdp`: collected in the state one is in),

    Q(s, a) = R(s) + gamma * c(s) * sum_s' P(s, a, s') V(s'),     V(s) = log sum_a exp Q(s, a),
    pi(a | s) = exp(Q(s, a) - V(s)),

with ``c(s) = 0`` at terminal states. MCE IRL maximises the causal log likelihood of the
demonstrated actions, ``L(theta) = sum_i log pi(a_i | s_i)``, here with a Gaussian prior
``-l2 / 2 * |theta|^2`` (a greedy expert is explained ever better by an ever larger reward
scale; the prior keeps the maximiser finite). Its gradient is the difference of feature
expectations (Ziebart 2010, eq. 9.4 for complete trajectories),

    dL / dtheta = gamma * Phi^T mu(D_expert - D_model),
    D_expert = sum_i c(s_i) P(s_i, a_i, .),
    D_model = sum_i c(s_i) sum_a pi(a | s_i) P(s_i, a, .),

where ``mu(y) = sum_t gamma^t y_t``, ``y_{t+1} = P_pi^T (c * y_t)``, is the expected discounted
state visitation starting from the distribution ``y`` (:func:`discounted_visitation`) and
``Phi = I`` for one-hot features: the states the expert's demonstrated steps lead to, and
everything visited after them under the model's policy, minus the same expectation when the
model picks the demonstrated steps' actions itself. Figure 4.2's demonstrations are independent
state-action pairs at uniformly drawn states, not trajectories; the causal likelihood of each
pair integrates its unobserved continuation under the model, which is what the visitation term
does (for a complete trajectory the terms telescope to Ziebart's empirical feature counts minus
expected ones).

Why not the ``imitation`` library's ``mce_irl``: docs/arbitration.md ("The MCE IRL peer").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from pmirl._jax import jax, jnp, require_x64
from pmirl.bayesian_irl import action_counts, as_mdp
from pmirl.mdp import TabularMDP


def soft_iterations(gamma: float, tol: float = 1e-12) -> int:
    """Soft value iterations for the error ``gamma ** n`` of the contraction to fall below
    ``tol`` (relative to the first iterate's; at least 1)."""
    if gamma <= 0.0:
        return 1
    return max(1, math.ceil(math.log(tol) / math.log(gamma)))


def soft_q(transitions, reward, gamma: float, continuation, n_iterations: int):
    """Soft Q ``[S, A]`` of a state reward ``[S]`` by soft value iteration (module docstring).

    ``continuation`` is ``[S]``, 0 at terminal states. Starts from ``V = 0``; the soft Bellman
    operator is a ``gamma``-contraction in the max norm, so ``n_iterations`` from
    :func:`soft_iterations` reach its fixed point to that tolerance. JAX, differentiable.
    """
    discounted = gamma * continuation[:, None]

    def backup(_, values):
        return jax.nn.logsumexp(reward[:, None] + discounted * (transitions @ values), axis=1)

    values = jax.lax.fori_loop(0, n_iterations, backup, jnp.zeros(reward.shape[0]))
    return reward[:, None] + discounted * (transitions @ values)


def discounted_visitation(transitions, policy, start, gamma: float, continuation):
    """Expected discounted state visitation ``mu = sum_t gamma^t y_t`` from ``y_0 = start``.

    ``y_{t+1}(s') = sum_{s, a} c(s) y_t(s) pi(a | s) P(s, a, s')`` (no continuation after a
    terminal state), so ``mu`` solves ``(I - gamma * P_pi^T diag(c)) mu = start`` (one linear
    solve; ``start`` may be any signed vector, the map is linear).
    """
    p_pi = jnp.einsum("sa,sat->st", policy, transitions)
    system = jnp.eye(p_pi.shape[0]) - gamma * (p_pi * continuation[:, None]).T
    return jnp.linalg.solve(system, start)


def causal_log_likelihood(transitions, reward, gamma, continuation, counts, n_iterations):
    """``sum_i log pi(a_i | s_i)`` of the action counts ``[S, A]`` under the MCE policy."""
    q = soft_q(transitions, reward, gamma, continuation, n_iterations)
    return jnp.sum(counts * jax.nn.log_softmax(q, axis=1))


def feature_expectation_gradient(transitions, reward, gamma, continuation, counts, n_iterations):
    """``dL/dtheta`` as expert minus expected feature expectations (module docstring)."""
    q = soft_q(transitions, reward, gamma, continuation, n_iterations)
    policy = jax.nn.softmax(q, axis=1)
    step = transitions * continuation[:, None, None]  # [S, A, S']
    expert = jnp.einsum("sa,sat->t", counts, step)
    model = jnp.einsum("s,sa,sat->t", counts.sum(axis=1), policy, step)
    return gamma * discounted_visitation(transitions, policy, expert - model, gamma, continuation)


@jax.jit
def _value_and_gradient(reward, transitions, gamma, continuation, counts, l2, n_iterations):
    ll = causal_log_likelihood(transitions, reward, gamma, continuation, counts, n_iterations)
    grad = feature_expectation_gradient(
        transitions, reward, gamma, continuation, counts, n_iterations
    )
    return ll - 0.5 * l2 * jnp.sum(reward**2), grad - l2 * reward


@dataclass
class MaxCausalEntropyIRL:
    """Tabular MCE IRL with one-hot state features, scikit-learn style (module docstring).

    Attributes:
        l2: precision of the Gaussian prior on the state rewards (must be > 0: a greedy
            expert's likelihood grows without bound with the reward scale).
        tol: tolerance of soft value iteration (:func:`soft_iterations`).
        max_iter: L-BFGS iterations.

    :meth:`fit` learns ``reward_`` ``[S]``, ``q_values_`` ``[S, A]`` (soft Q of ``reward_``),
    ``policy_`` (its softmax), ``log_likelihood_`` (causal log likelihood of the samples),
    ``n_iterations_`` and ``converged_``.

    Example::

        mce = MaxCausalEntropyIRL(l2=0.1).fit(mdp, states, actions)
        policy_agreement(q_true, mce.q_values_)
    """

    l2: float = 0.1
    tol: float = 1e-12
    max_iter: int = 500

    def __post_init__(self) -> None:
        if not (self.l2 > 0 and np.isfinite(self.l2)):
            raise ValueError(f"MaxCausalEntropyIRL: l2 must be positive and finite, got {self.l2}")
        if not 0 < self.tol < 1 or self.max_iter < 1:
            raise ValueError(
                f"MaxCausalEntropyIRL: need 0 < tol < 1 and max_iter >= 1, got {self.tol}, "
                f"{self.max_iter}"
            )

    def fit(self, mdp: TabularMDP | tuple, states, actions) -> MaxCausalEntropyIRL:
        """Maximise the penalised causal log likelihood of the samples; returns ``self``.

        The arguments are those of :meth:`pmirl.bayesian_irl.BayesianIRL.fit` (the dynamics and
        discount of ``mdp``, its reward ignored; the expert's ``[N]`` states and actions).
        """
        require_x64()
        mdp = as_mdp(mdp)
        counts = action_counts(states, actions, mdp.n_states, mdp.n_actions)
        n_iterations = soft_iterations(mdp.gamma, self.tol)
        args = (
            jnp.asarray(mdp.transitions),
            mdp.gamma,
            jnp.asarray(mdp.continuation),
            jnp.asarray(counts),
            self.l2,
            n_iterations,
        )

        def negative(theta):
            value, grad = _value_and_gradient(jnp.asarray(theta), *args)
            return -float(value), -np.asarray(grad, dtype=np.float64)

        result = minimize(
            negative,
            np.zeros(mdp.n_states),
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": self.max_iter},
        )
        self.reward_ = np.asarray(result.x, dtype=np.float64)
        q = soft_q(args[0], jnp.asarray(self.reward_), mdp.gamma, args[2], n_iterations)
        self.q_values_ = np.asarray(q, dtype=np.float64)
        self.policy_ = np.asarray(jax.nn.softmax(q, axis=1), dtype=np.float64)
        self.log_likelihood_ = float(
            causal_log_likelihood(args[0], jnp.asarray(self.reward_), *args[1:4], n_iterations)
        )
        self.n_iterations_ = int(result.nit)
        self.converged_ = bool(result.success)
        return self
