"""Many walks in lockstep: one agent call per step for all the walks an agent makes.

:func:`pmirl.navigation.simulate.walk` asks its agent for one decision per step, and a walk's
Python overhead (the agent's Q values, the policy, building the decision, the environment's
step) is most of its cost. :func:`walk_many` advances many walks together: every walk in
progress is a row of one :class:`pmirl.navigation.walk_batch.WalkBatch` (the environment's
dynamics and the fit's features computed for all rows at once), at each step the rows that
share an agent (the same object) and a sampling become one
:class:`pmirl.navigation.decisions.NavigationDecisions`
(:func:`pmirl.navigation.walk_features.batch_decisions`), the agent scores them in one call, and
each walk then picks its action with its own random generator. :func:`walk_each` does the same
with one :class:`pmirl.navigation.env.NavigationEnv` and one
:class:`pmirl.navigation.walk_features.WalkFeatures` per walk: the reference. Every number of
a walk is computed element by element, row by row, so each walk is the same, bit for bit, as
when it walks alone and as :func:`walk_each` makes it (:func:`walk_many` of one job is
:func:`pmirl.navigation.simulate.walk`; the tests compare batches with single walks and the two
engines).

Walks whose ``seed`` is the *same* :class:`numpy.random.Generator` consume it one after
another, as they would in a loop (a synthetic subject's trials,
:func:`pmirl.navigation.simulate.simulate_study`): such a walk starts when the previous one
with that generator has finished.

Walkers whose agent does not read the state (``reads_state = False``: the random agent, which
rarely reaches the end and walks the longest) walk in a batch of their own that does not track
their progress along the path (half of a walk step's cost otherwise); their choices, and so
their walks, are the same.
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
from pmirl.navigation.walk_batch import PolicyError, WalkBatch, sample_actions
from pmirl.navigation.walk_features import (
    WalkFeatures,
    batch_decisions,
    check_walk_config,
    decisions_of,
)

SAMPLING = ("softmax", "greedy")
"""How a walker picks its action: sampling its softmax policy, or its greedy action."""


def recorded_heading(position: np.ndarray, start_heading_deg: float) -> np.ndarray:
    """The file's heading: direction of the step from sample ``t - 2`` to ``t - 1``.

    Samples 0 and 1 (no such step) and samples after a zero-length step keep the start heading
    or the previous value.
    """
    position = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    heading = np.full(position.shape[0], float(np.mod(start_heading_deg, 360.0)))
    if position.shape[0] > 2:
        step = position[1:-1] - position[:-2]  # the step before each sample from 2 on
        moved = np.any(step != 0, axis=1)
        latest = np.maximum.accumulate(np.where(moved, np.arange(moved.size), -1))
        heading[2:] = np.where(latest >= 0, heading_of(step)[np.maximum(latest, 0)], heading[0])
    return heading


def _walk_trial(scene, labels, position, removed, actions, counts: dict, step_length) -> Trial:
    """The finished walk as a :class:`Trial` (see :func:`pmirl.navigation.simulate.walk`):
    its ``position [T + 1, 2]``, the targets' and obstacles' ``removed`` samples, its actions
    and counts."""
    subject, trial, task = labels
    target_removed_at, obstacle_removed_at = removed
    return Trial(
        subject=subject,
        trial=trial,
        task=task,
        t=np.arange(position.shape[0]),
        position=position,
        heading_deg=recorded_heading(position, scene.start_heading_deg),
        targets=scene.targets,
        target_removed_at=target_removed_at,
        obstacles=scene.obstacles,
        obstacle_removed_at=obstacle_removed_at,
        path=scene.path,
        end=scene.end,
        source=f"simulated (subject {subject}, trial {trial}, task {task})",
        meta={
            "format": "simulated",
            "reached_end": counts["reached_end"],
            "n_steps": len(actions),
            "actions": np.asarray(actions, dtype=np.int64),
            "targets_collected": int((target_removed_at >= 0).sum()),
            "obstacles_hit": int((obstacle_removed_at >= 0).sum()),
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


def _started(job: WalkJob, config: NavigationConfig) -> tuple[np.random.Generator, NavigationEnv]:
    """A walk's generator and its environment, reset (the reset takes one draw)."""
    seed = job.seed
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    env = NavigationEnv(
        job.scene,
        action_set=config.actions,
        step_length=job.step_length,
        max_steps=job.max_steps,
        **(job.env_options or {}),
    )
    env.reset(seed=int(rng.integers(2**31)))
    return rng, env


class _Walker:
    """A walk in progress: its generator, environment, feature tracker and counts."""

    def __init__(self, job: WalkJob, config: NavigationConfig) -> None:
        self.job = job
        self.rng, self.env = _started(job, config)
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
        env = self.env
        removed = (env.target_removed_at.copy(), env.obstacle_removed_at.copy())
        return _walk_trial(
            job.scene, labels, env.positions, removed, self.actions, counts, job.step_length
        )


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


def walk_each(jobs: Sequence[WalkJob], config: NavigationConfig | None = None) -> list[Trial]:
    """:func:`walk_many` the slow way: each walk its own
    :class:`pmirl.navigation.env.NavigationEnv` and
    :class:`pmirl.navigation.walk_features.WalkFeatures`, stepped one at a time (the agents
    still score the walks of a step in one call per agent). The reference :func:`walk_many` is
    tested against and benchmarked with; the same walks, bit for bit."""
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


class _Rows:
    """The walks in a :class:`pmirl.navigation.walk_batch.WalkBatch`, row by row: each row's
    job, generator, positions and actions so far (None: a finished row awaiting
    :meth:`WalkBatch.keep`)."""

    def __init__(
        self,
        jobs: Sequence[WalkJob],
        config: NavigationConfig,
        members: Sequence[int] | None = None,
        track: bool = True,
    ) -> None:
        """``members``: the jobs this batch walks (None: all); ``track``: track their
        progress along the path (:class:`WalkFeatures`)."""
        self.jobs, self.config = jobs, config
        members = range(len(jobs)) if members is None else members
        self.trackers = {
            i: WalkFeatures(jobs[i].scene, config, jobs[i].step_length, track) for i in members
        }
        self.batch = WalkBatch(config, list(self.trackers.values()))
        self.walks: list[dict | None] = []
        self._groups: list | None = None

    def start(self, rows: list[int | None], queues: list[int], indices: list[int]) -> None:
        """Load job ``indices[i]`` (of queue ``queues[i]``) into ``rows[i]`` (None: a new row)."""
        envs = []
        for row, q, i in zip(rows, queues, indices, strict=True):
            rng, env = _started(self.jobs[i], self.config)
            envs.append(env)
            walk = {"job": i, "queue": q, "rng": rng, "positions": [env.position.tolist()]}
            walk["actions"] = []
            if row is None:
                self.walks.append(walk)
            else:
                self.walks[row] = walk
        self.batch.load(rows, envs, [self.trackers[i] for i in indices])
        self._groups = None

    def keep(self) -> None:
        """Drop the finished rows."""
        alive = np.array([w is not None for w in self.walks])
        self.batch.keep(alive)
        self.walks = [w for w in self.walks if w is not None]
        self._groups = None

    def groups(self) -> list[tuple[WalkJob, np.ndarray]]:
        """The rows scored together: one agent object, sampling and feature columns."""
        if self._groups is None:
            by_key: dict[tuple, list[int]] = {}
            k = self.config.k_nearest
            for row, walk in enumerate(self.walks):
                if walk is None:
                    continue
                job = self.jobs[walk["job"]]
                width = () if k is not None else (len(job.scene.targets), len(job.scene.obstacles))
                by_key.setdefault((id(job.agent), job.sampling, *width), []).append(row)
            self._groups = [
                (self.jobs[self.walks[rows[0]]["job"]], np.asarray(rows, dtype=np.int64))
                for rows in by_key.values()
            ]
        return self._groups

    def actions(self) -> np.ndarray:
        """Every row's action this step (0 for finished rows)."""
        state = self.batch.state_arrays()
        actions = np.zeros(len(self.walks), dtype=np.int64)
        for job, rows in self.groups():
            decisions = _group_decisions(self.config, state, rows, job.scene)
            if job.sampling == "greedy":
                actions[rows] = np.asarray(job.agent.q_values(decisions)).argmax(axis=1)
            else:
                policy = np.asarray(job.agent.policy(decisions))
                rngs = [self.walks[r]["rng"] for r in rows]
                try:
                    actions[rows] = sample_actions(policy, rngs)
                except PolicyError as error:
                    bad = self.jobs[self.walks[rows[error.row]]["job"]]
                    raise ValueError(
                        f"walk of subject {bad.subject}, trial {bad.trial}, task {bad.task} at "
                        f"sample {int(state['t'][rows[error.row]])}: {error}"
                    ) from None
        return actions


def _group_decisions(config: NavigationConfig, state: dict, rows: np.ndarray, scene):
    """The decisions of ``rows`` (one group of :meth:`_Rows.groups`; ``scene`` gives the
    columns when ``k_nearest`` is None)."""
    k = config.k_nearest
    n_t, n_o = (k, k) if k is not None else (len(scene.targets), len(scene.obstacles))
    (targets, t_present), (obstacles, o_present) = state["targets"], state["obstacles"]
    objects = np.concatenate(
        [targets[rows, :n_t], obstacles[rows, :n_o], state["path"][rows]], axis=1
    )
    present = np.concatenate(
        [t_present[rows, :n_t], o_present[rows, :n_o], np.ones((rows.size, 1), bool)], axis=1
    )
    module_of = np.repeat(np.arange(3, dtype=np.int64), [n_t, n_o, 1])
    return batch_decisions(
        config,
        state["t"][rows],
        state["position"][rows],
        state["heading"][rows],
        state["step"][rows],
        objects,
        present,
        module_of,
    )


def walk_many(jobs: Sequence[WalkJob], config: NavigationConfig | None = None) -> list[Trial]:
    """Walk every job (module docstring); the walks as :class:`Trial`, in the jobs' order.

    Each is what :func:`pmirl.navigation.simulate.walk` returns for the job's arguments, and
    what :func:`walk_each` makes of the jobs. The walks advance as the rows of one
    :class:`pmirl.navigation.walk_batch.WalkBatch`.

    Args:
        jobs: the walks.
        config: the navigation settings of the features (``"displacement"`` heading); its
            action set is the walkers'.
    """
    config = config or NavigationConfig()
    check_walk_config(config)
    results: list[Trial | None] = [None] * len(jobs)
    if not jobs:
        return []
    queues = _queues(jobs)
    # walkers whose agents do not read the features (the random one, which walks the longest)
    # go in a batch that does not track the progress along the path: the same walks
    blind = [all(not getattr(jobs[i].agent, "reads_state", True) for i in q) for q in queues]
    for track in (True, False):
        part = [q for q, b in zip(queues, blind, strict=True) if b is not track]
        if part:
            _walk_queues(jobs, part, config, track, results)
    return results  # type: ignore[return-value]


def _walk_queues(jobs, queues: list, config: NavigationConfig, track: bool, results: list):
    """Walk the jobs of ``queues`` as the rows of one batch, into ``results`` (by job)."""
    rows = _Rows(jobs, config, [i for q in queues for i in q], track)
    rows.start([None] * len(queues), list(range(len(queues))), [q[0] for q in queues])
    finished = 0
    while finished < len(rows.walks):
        actions = rows.actions()
        outcome = rows.batch.advance(actions)
        positions, taken = rows.batch.position.tolist(), actions.tolist()
        done = outcome["terminated"] | outcome["truncated"]
        again: tuple[list, list, list] = ([], [], [])
        for row, walk in enumerate(rows.walks):
            if walk is None:
                continue
            walk["positions"].append(positions[row])
            walk["actions"].append(taken[row])
            if done[row]:
                results[walk["job"]] = _finished(rows, row, walk, bool(outcome["terminated"][row]))
                queue = queues[walk["queue"]]
                queue.popleft()
                if queue:
                    for part, value in zip(again, (row, walk["queue"], queue[0]), strict=True):
                        part.append(value)
                else:
                    rows.walks[row] = None
                    finished += 1
        if again[0]:
            rows.start(*again)
        if done.any():
            rows._groups = None
        if finished and finished * 8 >= len(rows.walks):
            rows.keep()
            finished = 0


def _finished(rows: _Rows, row: int, walk: dict, reached_end: bool) -> Trial:
    """The finished walk of ``row`` as a :class:`Trial`."""
    job, batch = rows.jobs[walk["job"]], rows.batch
    counts = {"reached_end": reached_end, "return": float(batch.total[row])}
    counts["clamped"] = int(batch.clamped[row])
    removed = (
        batch.target_removed[row, : len(job.scene.targets)].copy(),
        batch.obstacle_removed[row, : len(job.scene.obstacles)].copy(),
    )
    labels = (job.subject, job.trial, job.task)
    position = np.array(walk["positions"], dtype=np.float64)
    return _walk_trial(
        job.scene, labels, position, removed, walk["actions"], counts, job.step_length
    )
