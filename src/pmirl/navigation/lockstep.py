"""Many walks in lockstep: one agent call per step for all the walks an agent makes.

:func:`pmirl.navigation.simulate.walk` asks its agent for one decision per step, and a walk's
Python overhead (the agent's Q values, the policy, building the decision) is most of its cost.
:func:`walk_many` advances many walks together: at each step the states of all walks that
share an agent (the same object) and a sampling become one
:class:`pmirl.navigation.decisions.NavigationDecisions`
(:func:`pmirl.navigation.walk_features.decisions_of`), the agent scores them in one call, and each
walk then picks its action with its own random generator. Every number of a walk is computed
element by element, row by row, so each walk is the same, bit for bit, as when it walks alone
(:func:`walk_many` of one job is :func:`pmirl.navigation.simulate.walk`; the tests compare
batches with single walks).

Walks whose ``seed`` is the *same* :class:`numpy.random.Generator` consume it one after
another, as they would in a loop (a synthetic subject's trials,
:func:`pmirl.navigation.simulate.simulate_study`): such a walk starts when the previous one
with that generator has finished.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pmirl.data.trial import Trial
from pmirl.navigation.actions import heading_of
from pmirl.navigation.agents import Agent
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.env import STEP_LENGTH_M, NavigationEnv
from pmirl.navigation.scenes import Scene
from pmirl.navigation.walk_features import WalkFeatures, check_walk_config, decisions_of

SAMPLING = ("softmax", "greedy")
"""How a walker picks its action: sampling its softmax policy, or its greedy action."""


def recorded_heading(position: np.ndarray, start_heading_deg: float) -> np.ndarray:
    """The file's heading: direction of the step from sample ``t - 2`` to ``t - 1``.

    Samples 0 and 1 (no such step) and samples after a zero-length step keep the start heading
    or the previous value.
    """
    position = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    heading = np.full(position.shape[0], float(np.mod(start_heading_deg, 360.0)))
    for t in range(2, position.shape[0]):
        step = position[t - 1] - position[t - 2]
        heading[t] = float(heading_of(step)) if np.any(step) else heading[t - 1]
    return heading


def _walk_trial(env, scene, labels, actions, counts: dict, step_length: float) -> Trial:
    """The finished walk as a :class:`Trial` (see :func:`pmirl.navigation.simulate.walk`)."""
    subject, trial, task = labels
    position = env.positions
    return Trial(
        subject=subject,
        trial=trial,
        task=task,
        t=np.arange(position.shape[0]),
        position=position,
        heading_deg=recorded_heading(position, scene.start_heading_deg),
        targets=scene.targets,
        target_removed_at=env.target_removed_at.copy(),
        obstacles=scene.obstacles,
        obstacle_removed_at=env.obstacle_removed_at.copy(),
        path=scene.path,
        end=scene.end,
        source=f"simulated (subject {subject}, trial {trial}, task {task})",
        meta={
            "format": "simulated",
            "reached_end": counts["reached_end"],
            "n_steps": len(actions),
            "actions": np.asarray(actions, dtype=np.int64),
            "targets_collected": int((env.target_removed_at >= 0).sum()),
            "obstacles_hit": int((env.obstacle_removed_at >= 0).sum()),
            "return": counts["return"],
            "steps_clamped_at_wall": int(counts["clamped"]),
            "step_length": float(step_length),
        },
    )


@dataclass(frozen=True)
class WalkJob:
    """One walk of :func:`walk_many` (the arguments of :func:`pmirl.navigation.simulate.walk`).

    Attributes:
        scene: the scene to walk.
        agent: the walking agent (walks sharing the object are scored in one call).
        seed: seed (or Generator, consumed in the jobs' order) of the walk's randomness.
        max_steps: steps before giving up.
        sampling: ``"softmax"`` or ``"greedy"``.
        step_length: metres per step.
        subject / trial / task: the labels of the returned trial.
        env_options: further :class:`pmirl.navigation.env.NavigationEnv` arguments.
    """

    scene: Scene
    agent: Agent
    seed: int | np.random.Generator = 0
    max_steps: int = 500
    sampling: str = "softmax"
    step_length: float = STEP_LENGTH_M
    subject: str = "sim"
    trial: int = 1
    task: int = 0
    env_options: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.sampling not in SAMPLING:
            raise ValueError(f"sampling must be one of {SAMPLING}, got {self.sampling!r}")


class _Walker:
    """A walk in progress: its generator, environment, feature tracker and counts."""

    def __init__(self, job: WalkJob, config: NavigationConfig) -> None:
        self.job = job
        seed = job.seed
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.env = NavigationEnv(
            job.scene,
            action_set=config.actions,
            step_length=job.step_length,
            max_steps=job.max_steps,
            **(job.env_options or {}),
        )
        self.env.reset(seed=int(self.rng.integers(2**31)))
        self.tracker = WalkFeatures(job.scene, config, job.step_length)
        self.tracker.append(self.env.position)
        self.actions: list[int] = []
        self.total, self.clamped, self.done = 0.0, 0, False

    def state(self):
        env = self.env
        return self.tracker.state(env.heading_deg, env.target_removed_at, env.obstacle_removed_at)

    def choose(self, values: np.ndarray) -> int:
        """The action from the agent's row for this walk: ``q_values`` (greedy, lowest index
        on ties) or ``policy`` (sampled)."""
        if self.job.sampling == "greedy":
            return int(values.argmax())
        p = np.asarray(values, dtype=np.float64)
        p = p / p.sum()
        return int(self.rng.choice(p.size, p=p))

    def step(self, action: int) -> None:
        reward, terminated, truncated, info = self.env.advance(action)
        self.tracker.append(self.env.position)
        self.actions.append(action)
        self.total += reward
        self.clamped += int(info["clamped"])
        self.done = terminated or truncated
        self.reached_end = bool(terminated)

    def trial(self) -> Trial:
        job = self.job
        counts = {"reached_end": self.reached_end, "return": float(self.total)}
        counts["clamped"] = self.clamped
        labels = (job.subject, job.trial, job.task)
        return _walk_trial(self.env, job.scene, labels, self.actions, counts, job.step_length)


def _queues(jobs: Sequence[WalkJob]) -> list[deque[int]]:
    """The jobs as queues: those sharing a Generator in one queue (in order), others alone."""
    by_rng: dict[int, deque[int]] = {}
    queues: list[deque[int]] = []
    for i, job in enumerate(jobs):
        if isinstance(job.seed, np.random.Generator):
            if id(job.seed) not in by_rng:
                by_rng[id(job.seed)] = deque()
                queues.append(by_rng[id(job.seed)])
            by_rng[id(job.seed)].append(i)
        else:
            queues.append(deque([i]))
    return queues


def _scores(walkers: Sequence[_Walker]) -> list[np.ndarray]:
    """Each walker's row of its agent's scores: one call per agent object, sampling and
    feature columns' modules (``k_nearest=None`` gives each scene its own columns)."""
    states = [w.state() for w in walkers]
    groups: dict[tuple[int, str, bytes], list[int]] = {}
    for i, (w, state) in enumerate(zip(walkers, states, strict=True)):
        key = (id(w.job.agent), w.job.sampling, state.module_of.tobytes())
        groups.setdefault(key, []).append(i)
    rows: list[np.ndarray] = [np.empty(0)] * len(walkers)
    for (_, sampling, _), members in groups.items():
        agent = walkers[members[0]].job.agent
        state = decisions_of([states[i] for i in members])
        values = np.asarray(agent.q_values(state) if sampling == "greedy" else agent.policy(state))
        for row, i in enumerate(members):
            rows[i] = values[row]
    return rows


def walk_many(jobs: Sequence[WalkJob], config: NavigationConfig | None = None) -> list[Trial]:
    """Walk every job (module docstring); the walks as :class:`Trial`, in the jobs' order.

    Each is what :func:`pmirl.navigation.simulate.walk` returns for the job's arguments.

    Args:
        jobs: the walks.
        config: the navigation settings of the features (``"displacement"`` heading); its
            action set is the walkers'.
    """
    config = config or NavigationConfig()
    check_walk_config(config)
    results: list[Trial | None] = [None] * len(jobs)
    queues = _queues(jobs)
    active = {q: _Walker(jobs[queue[0]], config) for q, queue in enumerate(queues)}
    while active:
        order = list(active)
        walkers = [active[q] for q in order]
        for q, walker, values in zip(order, walkers, _scores(walkers), strict=True):
            walker.step(walker.choose(values))
            if walker.done:
                results[queues[q].popleft()] = walker.trial()
                if queues[q]:
                    active[q] = _Walker(jobs[queues[q][0]], config)
                else:
                    del active[q]
    return results  # type: ignore[return-value]
