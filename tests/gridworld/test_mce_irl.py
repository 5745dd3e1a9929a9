"""Tabular Maximum Causal Entropy IRL (pmirl.gridworld.mce_irl) against slow references."""

from __future__ import annotations

import numpy as np
import pytest

from pmirl._jax import jax, jnp
from pmirl.gridworld.mce_irl import (
    MaxCausalEntropyIRL,
    causal_log_likelihood,
    discounted_visitation,
    feature_expectation_gradient,
    soft_iterations,
    soft_q,
)
from pmirl.mdp import TabularMDP, gridworld_mdp
from pmirl.metrics import policy_agreement

GAMMA = 0.8


@pytest.fixture(scope="module")
def mdp_parts():
    """A random 6-state, 3-action MDP with one terminal state, a reward and action counts."""
    rng = np.random.default_rng(0)
    transitions = rng.random((6, 3, 6))
    transitions /= transitions.sum(axis=2, keepdims=True)
    continuation = np.ones(6)
    continuation[2] = 0.0  # terminal
    reward = rng.normal(size=6)
    counts = rng.integers(0, 4, size=(6, 3)).astype(float)
    return transitions, continuation, reward, counts


def _slow_soft_q(transitions, reward, gamma, continuation, sweeps=400):
    """Soft value iteration, state by state and action by action."""
    n_states, n_actions, _ = transitions.shape
    values = np.zeros(n_states)
    for _ in range(sweeps):
        q = np.zeros((n_states, n_actions))
        for s in range(n_states):
            for a in range(n_actions):
                future = sum(transitions[s, a, t] * values[t] for t in range(n_states))
                q[s, a] = reward[s] + gamma * continuation[s] * future
        values = np.array([np.log(np.sum(np.exp(q[s]))) for s in range(n_states)])
    return q


def test_soft_q_matches_a_slow_loop_and_is_a_fixed_point(mdp_parts):
    transitions, continuation, reward, _ = mdp_parts
    n = soft_iterations(GAMMA)
    q = np.asarray(soft_q(jnp.asarray(transitions), jnp.asarray(reward), GAMMA, continuation, n))
    np.testing.assert_allclose(q, _slow_soft_q(transitions, reward, GAMMA, continuation), atol=1e-9)
    values = np.log(np.exp(q).sum(axis=1))
    backup = reward[:, None] + GAMMA * continuation[:, None] * (transitions @ values)
    np.testing.assert_allclose(q, backup, atol=1e-9)
    assert np.allclose(q[2], reward[2])  # terminal: no continuation


def test_soft_iterations_reach_the_tolerance():
    assert soft_iterations(0.9, 1e-12) == 263 and 0.9**263 <= 1e-12 < 0.9**262
    assert soft_iterations(0.0) == 1


def test_visitation_matches_a_rollout_loop(mdp_parts):
    transitions, continuation, reward, _ = mdp_parts
    n = soft_iterations(GAMMA)
    q = soft_q(jnp.asarray(transitions), jnp.asarray(reward), GAMMA, continuation, n)
    policy = np.asarray(jax.nn.softmax(q, axis=1))
    start = np.array([0.5, 0.0, 0.2, 0.3, 0.0, 0.0])
    mu = np.asarray(discounted_visitation(transitions, policy, start, GAMMA, continuation))
    expected, y = np.zeros(6), start.copy()
    for t in range(300):  # sum_t gamma^t y_t, one step at a time
        expected += GAMMA**t * y
        nxt = np.zeros(6)
        for s in range(6):
            for a in range(3):
                nxt += continuation[s] * y[s] * policy[s, a] * transitions[s, a]
        y = nxt
    np.testing.assert_allclose(mu, expected, atol=1e-12)
    assert mu[2] >= start[2]  # the terminal state is visited but leads nowhere


def test_gradient_is_the_feature_expectation_difference(mdp_parts):
    transitions, continuation, reward, counts = mdp_parts
    n = soft_iterations(GAMMA)
    args = (jnp.asarray(transitions),)
    rest = (GAMMA, jnp.asarray(continuation), jnp.asarray(counts), n)

    def ll(theta):
        return float(causal_log_likelihood(*args, jnp.asarray(theta), *rest))

    grad = np.asarray(feature_expectation_gradient(*args, jnp.asarray(reward), *rest))
    eps = 1e-6
    fd = np.array(
        [(ll(reward + eps * e) - ll(reward - eps * e)) / (2 * eps) for e in np.eye(reward.size)]
    )
    np.testing.assert_allclose(grad, fd, atol=1e-6)
    auto = jax.grad(lambda r: causal_log_likelihood(*args, r, *rest))(jnp.asarray(reward))
    np.testing.assert_allclose(grad, np.asarray(auto), atol=1e-9)
    assert np.abs(grad).max() > 1e-2  # not trivially zero


def test_fit_recovers_the_experts_policy_on_a_small_grid():
    mdp = gridworld_mdp(4, 4, gamma=0.9)
    truth = np.zeros(16)
    truth[[3, 12]] = 2.0, -2.0
    n = soft_iterations(0.9)
    q = np.asarray(
        soft_q(jnp.asarray(mdp.transitions), jnp.asarray(truth), 0.9, mdp.continuation, n)
    )
    policy = np.asarray(jax.nn.softmax(q, axis=1))
    rng = np.random.default_rng(1)
    states = np.repeat(np.arange(16), 400)
    actions = np.array([rng.choice(4, p=policy[s]) for s in states])
    mce = MaxCausalEntropyIRL(l2=1e-3).fit(mdp, states, actions)
    assert mce.converged_
    assert np.abs(mce.policy_ - policy).max() < 0.06
    assert policy_agreement(q, mce.q_values_) == 1.0
    # a reward that ignores the data does worse
    uniform = np.asarray(
        causal_log_likelihood(
            jnp.asarray(mdp.transitions),
            jnp.zeros(16),
            0.9,
            mdp.continuation,
            jnp.asarray(np.bincount(states * 4 + actions, minlength=64).reshape(16, 4)),
            n,
        )
    )
    assert mce.log_likelihood_ > uniform + 100


def test_fit_accepts_a_transitions_gamma_pair_and_rejects_bad_samples():
    mdp = gridworld_mdp(3, 4, gamma=0.5)
    a = MaxCausalEntropyIRL().fit((mdp.transitions, 0.5), np.array([0, 4]), np.array([1, 3]))
    b = MaxCausalEntropyIRL().fit(mdp, np.array([0, 4]), np.array([1, 3]))
    np.testing.assert_allclose(a.reward_, b.reward_)
    with pytest.raises(ValueError, match="outside"):
        MaxCausalEntropyIRL().fit(mdp, np.array([0, 9]), np.array([1, 3]))
    with pytest.raises(ValueError, match="outside"):
        MaxCausalEntropyIRL().fit(mdp, np.array([0, 1]), np.array([1, 4]))
    with pytest.raises(ValueError, match="l2"):
        MaxCausalEntropyIRL(l2=0.0)
    with pytest.raises(ValueError, match="TabularMDP"):
        MaxCausalEntropyIRL().fit("grid", np.array([0]), np.array([0]))
    assert isinstance(mdp, TabularMDP)
