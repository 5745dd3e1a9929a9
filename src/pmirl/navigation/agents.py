"""Baseline agents of thesis Table 4.2 (Reflex, Random) and the modular agent, one interface.

One protocol for every walking agent (:class:`Agent`): the same object is scored on human
decisions and walks in the simulator (:func:`pmirl.navigation.simulate.walk` hands it the
:class:`NavigationDecisions` of its current state). Every agent maps decisions to action
preferences and a stochastic policy:

- ``q_values(data) -> [N, A]``: the agent's preference for each action;
- ``policy(data) -> [N, A]``: action probabilities (rows sum to 1);
- ``choose(data, random_state=0) -> [N]``: the action the agent selects (the argmax of
  ``q_values``, lowest index on ties; uniformly at random for :class:`RandomAgent`);
- ``log_likelihood(data, actions=None) -> float``: the summed log probability of the actions
  taken (default: the demonstrated ones).

``data`` is a :class:`pmirl.navigation.decisions.NavigationDecisions`, a
:class:`pmirl.features.Demonstrations` or a :class:`pmirl.features.Features`; the Reflex agent
needs ``NavigationDecisions`` (it compares distances from the *current* position and scales by
the step length). :func:`evaluate_agent` computes the two metrics of Table 4.2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from pmirl.features import Demonstrations, Features
from pmirl.metrics import angular_difference_deg
from pmirl.model import ModularModel, q_with_rule
from pmirl.navigation.decisions import NavigationDecisions
from pmirl.softmax import log_likelihood, softmax_policy

AgentData = NavigationDecisions | Demonstrations | Features

REFLEX_MODES = ("target", "obstacle", "path", "straight")
REFLEX_UNITS = ("step", "metre")


def _features(data: AgentData) -> Features:
    if isinstance(data, NavigationDecisions):
        return data.features
    if isinstance(data, Demonstrations):
        return data.features
    if isinstance(data, Features):
        return data
    raise ValueError(
        f"expected NavigationDecisions, Demonstrations or Features, got {type(data).__name__}"
    )


def _actions(data: AgentData, actions) -> np.ndarray:
    if actions is None:
        if isinstance(data, Features):
            raise ValueError("Features carry no actions: pass actions=[N] explicitly")
        return data.actions
    actions = np.asarray(actions)
    n = _features(data).n_decisions
    if actions.shape != (n,):
        raise ValueError(f"actions must have shape ({n},), got {actions.shape}")
    return actions.astype(np.int64)


class Agent:
    """Shared methods; subclasses define :meth:`q_values` and :attr:`eta_used`."""

    name = "agent"
    reads_state = True
    """Whether the agent's choices depend on the decision's features (False: a walker need
    not track its progress along the path for it, :func:`pmirl.navigation.lockstep.walk_many`)."""

    def q_values(self, data: AgentData) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    @property
    def eta_used(self) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def policy(self, data: AgentData) -> np.ndarray:
        """Action probabilities ``[N, A]``: softmax of ``eta * q_values``."""
        return softmax_policy(self.q_values(data), self.eta_used)

    def choose(self, data: AgentData, random_state: int | None = 0) -> np.ndarray:
        """The action ``[N]`` the agent selects: argmax of ``q_values`` (lowest index on ties)."""
        return self.q_values(data).argmax(axis=1)

    def log_likelihood(self, data: AgentData, actions=None) -> float:
        """Sum of ``log policy[n, a_n]`` over decisions (thesis eq. 2.5 for this agent)."""
        return log_likelihood(self.q_values(data), _actions(data, actions), self.eta_used)


class RandomAgent(Agent):
    """Takes an action uniformly at random, ignoring the state (thesis Table 4.2)."""

    name = "random"
    reads_state = False

    def q_values(self, data: AgentData) -> np.ndarray:
        f = _features(data)
        return np.zeros((f.n_decisions, f.n_actions))

    @property
    def eta_used(self) -> float:
        return 1.0

    def choose(self, data: AgentData, random_state: int | None = 0) -> np.ndarray:
        """Uniformly random actions ``[N]`` from ``np.random.default_rng(random_state)``."""
        f = _features(data)
        return np.random.default_rng(random_state).integers(f.n_actions, size=f.n_decisions)


class ReflexAgent(Agent):
    """Greedily towards the nearest target or away from the nearest obstacle, whichever is
    closer (thesis section 4.2, Table 4.2).

    At each decision, with ``d_T`` and ``d_O`` the distances from the *current* position to the
    nearest present target and obstacle (absent: infinite):

    - ``d_T < d_O``: ``score[a] = -d_target(a)``, the distance to that target after action ``a``
      (the argmax minimises it);
    - otherwise, if an obstacle is present: ``score[a] = +d_obstacle(a)`` (moves away from it);
    - neither present: follow the path, ``score[a] = -d_path(a)``; with no path object either,
      go straight, ``score[a] = cos(angle_a)`` times the step.

    ``units="step"`` (default) divides the scores by the decision's step length, so that the
    score is the change of distance in steps (about ``cos`` of the angle between the action and
    the bearing to the object: in [-1, 1] whatever the walking speed); ``"metre"`` leaves them in
    metres. The policy is ``softmax(eta * score)``; :meth:`fit` sets ``eta_`` by 1-D maximum
    likelihood (the log likelihood is concave in ``eta``). The thesis does not say how its
    Reflex likelihoods were computed; its near-random values suggest the convention
    ``ReflexAgent(units="metre", eta=1.0)`` without fitting (see docs/navigation.md).

    Args:
        target, obstacle, path: module names in the features; None ignores that module (e.g.
            ``target=None`` for a reflex agent that only avoids obstacles).
        eta: the confidence used until :meth:`fit` sets ``eta_``.
        units: ``"step"`` or ``"metre"``.
        reaction_distance_m: if given, targets and obstacles farther than this from the current
            position are ignored (the agent then follows the path); None (default, the
            thesis's wording) always reacts to the closer of the two.
    """

    name = "reflex"

    def __init__(
        self,
        target: str | None = "target",
        obstacle: str | None = "obstacle",
        path: str | None = "path",
        eta: float = 1.0,
        units: str = "step",
        reaction_distance_m: float | None = None,
    ) -> None:
        if units not in REFLEX_UNITS:
            raise ValueError(f"units must be one of {REFLEX_UNITS}, got {units!r}")
        if not (np.isfinite(eta) and eta >= 0):
            raise ValueError(f"eta must be finite and >= 0, got {eta}")
        self.target = target
        self.obstacle = obstacle
        self.path = path
        self.eta = eta
        self.units = units
        if reaction_distance_m is not None and not reaction_distance_m > 0:
            raise ValueError(f"reaction_distance_m must be positive, got {reaction_distance_m}")
        self.reaction_distance_m = reaction_distance_m

    @property
    def eta_used(self) -> float:
        return float(getattr(self, "eta_", self.eta))

    def _nearest(self, data: NavigationDecisions, module: str | None):
        """Current distance ``[N]`` (inf if absent) and distance after each action ``[N, A]``
        of the module's object nearest to the current position."""
        f = data.features
        n = f.n_decisions
        if module is None:
            return np.full(n, np.inf), np.zeros((n, f.n_actions))
        if module not in f.module_names:
            raise ValueError(f"module {module!r} is not in the features {f.module_names}")
        cols = np.flatnonzero(f.module_of == f.module_names.index(module))
        if cols.size == 0:
            return np.full(n, np.inf), np.zeros((n, f.n_actions))
        current = np.where(f.present[:, cols], data.current_distance[:, cols], np.inf)
        best = current.argmin(axis=1)
        rows = np.arange(n)
        return current[rows, best], f.distance[rows, :, cols[best]]

    def preferences(self, data: AgentData) -> tuple[np.ndarray, np.ndarray]:
        """Scores ``[N, A]`` and the mode ``[N]`` (index into ``REFLEX_MODES``) of each decision.

        Raises:
            ValueError: ``data`` is not :class:`NavigationDecisions`.
        """
        if not isinstance(data, NavigationDecisions):
            raise ValueError(
                "ReflexAgent needs NavigationDecisions (distances from the current position and "
                f"step lengths), got {type(data).__name__}"
            )
        d_target, after_target = self._nearest(data, self.target)
        d_obstacle, after_obstacle = self._nearest(data, self.obstacle)
        d_path, after_path = self._nearest(data, self.path)
        if self.reaction_distance_m is not None:
            d_target = np.where(d_target <= self.reaction_distance_m, d_target, np.inf)
            d_obstacle = np.where(d_obstacle <= self.reaction_distance_m, d_obstacle, np.inf)
        step = data.step_length[:, None]
        straight = step * np.cos(np.deg2rad(data.angles_deg))[None, :]
        mode = np.where(
            d_target < d_obstacle,
            0,
            np.where(np.isfinite(d_obstacle), 1, np.where(np.isfinite(d_path), 2, 3)),
        )
        score = np.select(
            [mode[:, None] == 0, mode[:, None] == 1, mode[:, None] == 2],
            [-after_target, after_obstacle, -after_path],
            default=np.broadcast_to(straight, after_target.shape),
        )
        if self.units == "step":
            score = score / step
        return score, mode

    def q_values(self, data: AgentData) -> np.ndarray:
        """The preference scores ``[N, A]`` (class docstring)."""
        return self.preferences(data)[0]

    def fit(self, data: NavigationDecisions, actions=None, eta_max: float = 1000.0) -> ReflexAgent:
        """Set ``eta_`` to the maximum-likelihood confidence on ``data`` (bounded 1-D search).

        Also sets ``log_likelihood_`` (at ``eta_``). Returns ``self``.
        """
        q = self.q_values(data)
        actions = _actions(data, actions)
        if not eta_max > 0:
            raise ValueError(f"eta_max must be positive, got {eta_max}")
        result = minimize_scalar(
            lambda eta: -log_likelihood(q, actions, eta),
            bounds=(0.0, eta_max),
            method="bounded",
            options={"xatol": 1e-6 * max(1.0, eta_max)},
        )
        eta = float(result.x)
        for edge in (0.0, eta_max):  # the bounded search never evaluates the bounds
            if log_likelihood(q, actions, edge) > log_likelihood(q, actions, eta):
                eta = edge
        self.eta_ = eta
        self.log_likelihood_ = log_likelihood(q, actions, eta)
        return self


@dataclass(eq=False)
class ModularAgent(Agent):
    """The modular agent of a fitted (or true) parameter vector (thesis eq. 2.1 to 2.3).

    The one modular agent of the package: scored on human decisions (:func:`evaluate_agent`,
    :mod:`pmirl.navigation.evaluate`) and walked in the simulator
    (:func:`pmirl.navigation.simulate.walk`). Q values and policy are those of
    :meth:`ModularModel.q_values` / :meth:`ModularModel.policy`, evaluated in NumPy with the
    module parameters unpacked once: a walk asks for one decision at a time, where JAX's
    per-call dispatch would dominate.

    Args:
        model: the modular model.
        theta: its parameter vector (``model.parameter_names`` order, :meth:`ModularModel.pack`).
    """

    model: ModularModel
    theta: np.ndarray
    name: str = "modular"

    def __post_init__(self) -> None:
        self.theta = self.model.check_theta(self.theta)
        rewards, discounts, radii, eta = self.model.unpack(self.theta)
        self._arrays = (
            np.asarray(rewards, float),
            np.asarray(discounts, float),
            np.asarray(radii, float),
            float(eta),
        )

    @property
    def eta_used(self) -> float:
        return self._arrays[3]

    def q_values(self, data: AgentData) -> np.ndarray:
        """Global Q ``[N, A]`` (thesis eq. 2.1, 2.2)."""
        f = self.model.prepare(_features(data))
        rewards, discounts, radii, _ = self._arrays
        extra = np.asarray(self.model.rule_parameters(self.theta), float)  # pmirl.arbitration
        args = (rewards, discounts, radii, f.distance, f.present, f.module_of, np)
        return q_with_rule(self.model.rule, extra, *args)


def evaluate_agent(
    agent: Agent, data: NavigationDecisions, random_state: int | None = 0
) -> dict[str, float]:
    """The metrics of thesis Table 4.2 for one agent on human decisions.

    Returns:
        ``angular_difference_deg``: mean angle between the human's action and the agent's chosen
        action (both as action angles); ``angular_difference_observed_deg``: the same against the
        human's observed (undiscretised) turn; ``expected_angular_difference_deg``: its
        expectation under the agent's policy instead of its choice; ``log_likelihood``: summed
        log probability of the human's actions; ``n_decisions``.
    """
    chosen = data.angles_deg[agent.choose(data, random_state=random_state)]
    p = agent.policy(data)
    human = data.action_angle_deg
    per_action = angular_difference_deg(human[:, None], data.angles_deg[None, :])
    return {
        "angular_difference_deg": float(angular_difference_deg(human, chosen).mean()),
        "angular_difference_observed_deg": float(
            angular_difference_deg(data.observed_turn_deg, chosen).mean()
        ),
        "expected_angular_difference_deg": float((p * per_action).sum(axis=1).mean()),
        "log_likelihood": agent.log_likelihood(data),
        "n_decisions": len(data),
    }
