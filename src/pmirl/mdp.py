"""Tabular Markov decision processes: planning, policies and a deterministic gridworld model.

Convention (thesis section 2.1.1): the reward is collected in the state the agent *is in*, and
the value of a state is that reward plus the discounted value of where the action leads,

    V^pi(s) = R(s) + gamma * sum_s' P(s, pi(s), s') V^pi(s'),
    Q(s, a) = R(s, a) + gamma * sum_s' P(s, a, s') V(s'),     V*(s) = max_a Q*(s, a).

A state reward ``R[S]`` is the special case ``R(s, a) = R(s)`` (it does not depend on the action,
so it shifts every action's Q in a state equally). A *terminal* state collects its reward and
then the episode stops: ``Q(s, a) = R(s, a)`` there, with no continuation. An *absorbing* state
(one that transitions to itself) is different: it collects its reward forever, so with a state
reward ``r`` its value is ``r / (1 - gamma)``.

Example: on a corridor whose last cell is the goal (reward ``r``, every other reward 0), a state
at distance ``d`` from the goal has ``V = gamma**d * r`` if the goal is terminal and
``V = gamma**d * r / (1 - gamma)`` if it is absorbing.

All functions are vectorised numpy; the planning routines are exact (policy iteration solves a
linear system per evaluation) or converge to a stated tolerance (value iteration).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from pmirl._arrays import axis_length
from pmirl.softmax import softmax_policy  # noqa: F401  (the Boltzmann policy of eq. 2.3)

#: Grid moves as ``(drow, dcol)``, in action order: up, down, left, right. Row 0 is the top row,
#: so "up" decreases the row index. States are numbered ``s = row * size + col``.
GRID_MOVES_4 = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)], dtype=np.int64)
GRID_MOVES_4.setflags(write=False)

#: The four moves of :data:`GRID_MOVES_4` followed by the diagonals, in action order:
#: up, down, left, right, up-left, up-right, down-left, down-right.
GRID_MOVES_8 = np.array(
    [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)], dtype=np.int64
)
GRID_MOVES_8.setflags(write=False)

_ROW_SUM_ATOL = 1e-8


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class TabularMDP:
    """A finite MDP ``(S, A, P, R, gamma)`` (thesis section 2.1.1), validated on construction.

    Attributes:
        transitions: ``[S, A, S']`` float64, ``P(s, a, s')``; every row ``P(s, a, :)`` sums to 1.
        reward: ``[S]`` reward of being in (reaching) a state, or ``[S, A]`` reward of taking an
            action in a state. See the module docstring for the value convention.
        gamma: discount factor in ``[0, 1)``.
        terminal: optional ``[S]`` bool mask of terminal states (episode ends after collecting the
            reward there). ``None`` means no terminal states.

    The arrays are copied and made read-only, so an MDP cannot change after it is built.
    """

    transitions: np.ndarray
    reward: np.ndarray
    gamma: float
    terminal: np.ndarray | None = None

    def __post_init__(self) -> None:
        transitions = np.array(self.transitions, dtype=np.float64)
        reward = np.array(self.reward, dtype=np.float64)
        if transitions.ndim != 3 or transitions.shape[0] != transitions.shape[2]:
            raise ValueError(
                f"transitions must have shape [S, A, S], got shape {transitions.shape}"
            )
        n_states, n_actions, _ = transitions.shape
        if n_states == 0 or n_actions == 0:
            raise ValueError(f"transitions has no states or no actions: shape {transitions.shape}")
        if not np.all(np.isfinite(transitions)) or (transitions < 0).any():
            raise ValueError("transitions must hold finite, non-negative probabilities")
        row_sums = transitions.sum(axis=2)
        bad = np.abs(row_sums - 1.0) > _ROW_SUM_ATOL
        if bad.any():
            s, a = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"transitions rows must sum to 1: {int(bad.sum())} rows do not "
                f"(first: state {s}, action {a} sums to {row_sums[s, a]:.12g})"
            )
        if reward.shape not in ((n_states,), (n_states, n_actions)):
            raise ValueError(
                f"reward must have shape [S] = ({n_states},) or [S, A] = ({n_states}, "
                f"{n_actions}), got {reward.shape}"
            )
        if not np.all(np.isfinite(reward)):
            raise ValueError("reward holds non-finite values")
        gamma = float(self.gamma)
        if not 0.0 <= gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")
        terminal = None
        if self.terminal is not None:
            terminal = np.array(self.terminal)
            if terminal.dtype != bool:
                raise ValueError(f"terminal must be a bool mask, got dtype {terminal.dtype}")
            if terminal.shape != (n_states,):
                raise ValueError(
                    f"terminal must have shape [S] = ({n_states},), got {terminal.shape}"
                )
            terminal = _readonly(terminal)
        object.__setattr__(self, "transitions", _readonly(transitions))
        object.__setattr__(self, "reward", _readonly(reward))
        object.__setattr__(self, "gamma", gamma)
        object.__setattr__(self, "terminal", terminal)

    n_states = axis_length("transitions", 0, "S: states.")
    n_actions = axis_length("transitions", 1, "A: actions.")

    @property
    def reward_sa(self) -> np.ndarray:
        """The reward as ``[S, A]`` (a state reward repeated over actions)."""
        if self.reward.ndim == 1:
            return np.broadcast_to(self.reward[:, None], (self.n_states, self.n_actions))
        return self.reward

    @property
    def continuation(self) -> np.ndarray:
        """``[S]`` float, 0 at terminal states and 1 elsewhere (whether the future counts)."""
        if self.terminal is None:
            return np.ones(self.n_states)
        return (~self.terminal).astype(np.float64)

    def with_reward(self, reward: np.ndarray) -> TabularMDP:
        """The same dynamics, discount and terminal states with another reward."""
        return TabularMDP(self.transitions, reward, self.gamma, self.terminal)


def q_from_v(mdp: TabularMDP, values: np.ndarray) -> np.ndarray:
    """One Bellman backup: ``Q(s, a) = R(s, a) + gamma * sum_s' P(s, a, s') V(s')``.

    Terminal states get ``Q(s, a) = R(s, a)`` (no continuation).

    Args:
        mdp: the MDP.
        values: ``[S]`` state values.

    Returns:
        ``[S, A]`` action values.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (mdp.n_states,):
        raise ValueError(f"values must have shape [S] = ({mdp.n_states},), got {values.shape}")
    future = mdp.transitions @ values  # [S, A]
    return mdp.reward_sa + mdp.gamma * mdp.continuation[:, None] * future


def _policy_matrix(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """A policy as ``[S, A]`` action probabilities (accepts ``[S]`` action indices)."""
    policy = np.asarray(policy)
    n_states, n_actions = mdp.n_states, mdp.n_actions
    if policy.shape == (n_states,):
        if not np.issubdtype(policy.dtype, np.integer):
            raise ValueError(
                f"a deterministic policy must hold integer actions, got {policy.dtype}"
            )
        if (policy < 0).any() or (policy >= n_actions).any():
            raise ValueError(f"policy holds actions outside [0, {n_actions - 1}]")
        return np.eye(n_actions)[policy]
    if policy.shape == (n_states, n_actions):
        policy = policy.astype(np.float64)
        if (policy < 0).any() or np.abs(policy.sum(axis=1) - 1.0).max() > _ROW_SUM_ATOL:
            raise ValueError("a stochastic policy must have non-negative rows summing to 1")
        return policy
    raise ValueError(
        f"policy must have shape [S] = ({n_states},) (actions) or [S, A] = ({n_states}, "
        f"{n_actions}) (probabilities), got {policy.shape}"
    )


def policy_evaluation(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """Exact value of a policy: solve ``(I - gamma * P_pi) V = R_pi`` (Bellman equation, 2.1.1).

    Args:
        mdp: the MDP.
        policy: ``[S]`` int actions (deterministic) or ``[S, A]`` action probabilities.

    Returns:
        ``[S]`` values ``V^pi``.
    """
    pi = _policy_matrix(mdp, policy)
    p_pi = np.einsum("sa,sat->st", pi, mdp.transitions)
    r_pi = (pi * mdp.reward_sa).sum(axis=1)
    system = np.eye(mdp.n_states) - mdp.gamma * mdp.continuation[:, None] * p_pi
    return np.linalg.solve(system, r_pi)


def greedy_policy(q: np.ndarray, atol: float = 1e-9) -> np.ndarray:
    """The greedy policy of ``Q``, ties (within ``atol``) broken to the lowest action index.

    Args:
        q: ``[S, A]`` action values.
        atol: actions within ``atol`` of the best are tied.

    Returns:
        ``[S]`` int64 actions.
    """
    return np.argmax(optimal_action_sets(q, atol), axis=1).astype(np.int64)


def optimal_action_sets(q: np.ndarray, atol: float = 1e-9) -> np.ndarray:
    """All best actions: ``[S, A]`` bool, true where ``Q(s, a) >= max_b Q(s, b) - atol``."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] == 0:
        raise ValueError(f"q must have shape [S, A] with A >= 1, got {q.shape}")
    if atol < 0:
        raise ValueError(f"atol must be non-negative, got {atol}")
    return q >= q.max(axis=1, keepdims=True) - atol


def value_iteration(
    mdp: TabularMDP, tol: float = 1e-10, max_iter: int = 100_000
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal values by repeated Bellman optimality backups.

    Stops when ``max |V_{k+1} - V_k| * gamma / (1 - gamma) <= tol``, which bounds the error of
    ``V_{k+1}`` against ``V*`` by ``tol`` in the sup norm. Warns if ``max_iter`` is reached.

    Args:
        mdp: the MDP.
        tol: target sup-norm error of the returned values.
        max_iter: most backups.

    Returns:
        ``(V, Q)``: ``[S]`` optimal values and ``[S, A]`` optimal action values.
    """
    if tol <= 0:
        raise ValueError(f"tol must be positive, got {tol}")
    values = np.zeros(mdp.n_states)
    factor = mdp.gamma / (1.0 - mdp.gamma)
    for _ in range(max_iter):
        q = q_from_v(mdp, values)
        new_values = q.max(axis=1)
        change = np.abs(new_values - values).max()
        values = new_values
        if change * factor <= tol:
            break
    else:
        warnings.warn(
            f"value_iteration did not reach tol={tol} in {max_iter} iterations "
            f"(last change {change:.3g})",
            RuntimeWarning,
            stacklevel=2,
        )
    return values, q_from_v(mdp, values)


def policy_iteration(
    mdp: TabularMDP,
    policy0: np.ndarray | None = None,
    atol: float = 1e-10,
    max_iter: int = 10_000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optimal values and policy by Howard's policy iteration with exact evaluation.

    Each iteration evaluates the current policy exactly (:func:`policy_evaluation`) and switches
    a state's action only where another action is better by more than ``atol`` (so ties never
    cause cycling; among improving actions the lowest index wins).

    Args:
        mdp: the MDP.
        policy0: optional ``[S]`` int warm-start policy (e.g. the optimal policy of a nearby
            reward); defaults to action 0 everywhere.
        atol: improvement threshold.
        max_iter: most iterations (policy iteration needs few; reaching it raises).

    Returns:
        ``(V, Q, policy)``: optimal values ``[S]``, action values ``[S, A]`` and a greedy
        ``[S]`` int64 policy (the warm-start action is kept where it is still optimal).
    """
    if policy0 is None:
        policy = np.zeros(mdp.n_states, dtype=np.int64)
    else:
        policy = np.asarray(policy0)
        if policy.shape != (mdp.n_states,) or not np.issubdtype(policy.dtype, np.integer):
            raise ValueError(
                f"policy0 must be [S] = ({mdp.n_states},) int actions, got shape "
                f"{policy.shape}, dtype {policy.dtype}"
            )
        policy = policy.astype(np.int64)
    rows = np.arange(mdp.n_states)
    for _ in range(max_iter):
        values = policy_evaluation(mdp, policy)
        q = q_from_v(mdp, values)
        improve = q.max(axis=1) > q[rows, policy] + atol
        if not improve.any():
            return values, q, policy
        policy = np.where(improve, greedy_policy(q, atol=0.0), policy)
    raise RuntimeError(f"policy_iteration did not converge in {max_iter} iterations")


def grid_next_states(size: int, moves: np.ndarray = GRID_MOVES_4) -> np.ndarray:
    """Deterministic successor of every grid cell under every move, clipped at the walls.

    Args:
        size: the grid is ``size x size``; state ``s = row * size + col``.
        moves: ``[A, 2]`` ``(drow, dcol)`` moves, e.g. :data:`GRID_MOVES_4`.

    Returns:
        ``[S, A]`` int64 next states (a move into a wall leaves the agent in place; a diagonal
        move along a wall slides along it, as each coordinate is clipped separately).
    """
    if int(size) != size or size < 1:
        raise ValueError(f"size must be a positive integer, got {size}")
    moves = np.asarray(moves, dtype=np.int64)
    if moves.ndim != 2 or moves.shape[1] != 2:
        raise ValueError(f"moves must have shape [A, 2] (drow, dcol), got {moves.shape}")
    rows, cols = np.divmod(np.arange(size * size), size)
    next_rows = np.clip(rows[:, None] + moves[None, :, 0], 0, size - 1)
    next_cols = np.clip(cols[:, None] + moves[None, :, 1], 0, size - 1)
    return next_rows * size + next_cols


def gridworld_mdp(
    size: int,
    n_moves: int = 4,
    gamma: float = 0.9,
    reward: np.ndarray | None = None,
    terminal: np.ndarray | None = None,
) -> TabularMDP:
    """A deterministic ``size x size`` gridworld (moves clipped at the walls).

    Args:
        size: grid side; state ``s = row * size + col``, row 0 at the top.
        n_moves: 4 (:data:`GRID_MOVES_4`: up, down, left, right) or 8 (:data:`GRID_MOVES_8`:
            those, then up-left, up-right, down-left, down-right).
        gamma: discount factor.
        reward: ``[S]`` or ``[S, A]`` reward; zeros if omitted.
        terminal: optional ``[S]`` bool terminal mask.

    Returns:
        The MDP, with ``transitions[s, a, grid_next_states(size)[s, a]] = 1``.
    """
    if n_moves == 4:
        moves = GRID_MOVES_4
    elif n_moves == 8:
        moves = GRID_MOVES_8
    else:
        raise ValueError(f"n_moves must be 4 or 8, got {n_moves}")
    next_states = grid_next_states(size, moves)
    n_states = size * size
    transitions = np.zeros((n_states, len(moves), n_states))
    s, a = np.meshgrid(np.arange(n_states), np.arange(len(moves)), indexing="ij")
    transitions[s, a, next_states] = 1.0
    if reward is None:
        reward = np.zeros(n_states)
    return TabularMDP(transitions, reward, gamma, terminal)
