"""Simulated walkers and synthetic subjects: the modular agent walks (thesis Figure 4.4).

:func:`walk` runs an agent through a :class:`pmirl.navigation.scenes.Scene` in the
:class:`pmirl.navigation.env.NavigationEnv` and records the walk as a
:class:`pmirl.data.trial.Trial`, so that every reader, writer, fit and figure works on it
unchanged. At every step the agent sees exactly the features the fit computes for that sample
(:class:`pmirl.navigation.walk_features.WalkFeatures` builds them incrementally;
:func:`state_features` is the slow reference through
:func:`pmirl.navigation.decisions.trial_decisions`, and the tests check that the two and the
fit agree), and picks its action greedily or by sampling its softmax policy (eq. 2.3). The
walks themselves run in :mod:`pmirl.navigation.lockstep` (:func:`walk` is one job of
:func:`pmirl.navigation.lockstep.walk_many`).

The simulated walker takes constant steps of ``step_length`` (default 0.19 m, the real data's
median), so the fit's ``step_length="median"`` gives its action outcomes exactly. A step into
a wall is clamped (counted in ``Trial.meta["steps_clamped_at_wall"]``); the fit reads such a
step as the nearest action, the only place where the fit's action can differ from the walker's.

:class:`SyntheticSubject` holds the true parameters of one subject in each task: normalised
rewards and discounts of the ``[target, obstacle, path]`` modules and the confidence ``eta``
(the model's ``estimate_eta`` convention: the policy is ``softmax(eta * Q)`` with the
normalised rewards). The defaults are the thesis's Figure 4.4 estimates;
:meth:`SyntheticSubject.draw` jitters them between subjects. :func:`simulate_study` walks a
whole study and :func:`simulate_to_folder` writes it in the vr-walking and table formats with a
``truth.json``.

Recorded heading convention (as in the real files): ``heading_deg[t]`` is the direction of the
step from sample ``t - 2`` to ``t - 1``, compass yaw ``atan2(dx, dz)``; samples 0 and 1 hold the
start heading.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pmirl.data.selection import DataSelection
from pmirl.data.trial import Trial
from pmirl.features import Features
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.navigation.actions import heading_vector
from pmirl.navigation.agents import Agent, ModularAgent
from pmirl.navigation.decisions import (
    NavigationConfig,
    trial_decisions,
)
from pmirl.navigation.env import STEP_LENGTH_M
from pmirl.navigation.lockstep import SAMPLING, WalkJob, walk_many
from pmirl.navigation.scenes import Scene, generate_scene, scene_from_trial
from pmirl.navigation.walk_features import (  # noqa: F401 - also importable from here
    WalkFeatures,
    check_walk_config,
    decisions_of,
)
from pmirl.thesis import FIGURE_4_4 as THESIS_PARAMETERS
from pmirl.thesis import MODULE_NAMES

DEFAULT_ETA: dict[int, float] = {1: 120.0, 2: 50.0, 3: 50.0, 4: 60.0}
"""Confidence per task on the normalised-reward scale, tuned so that the synthetic agent's
action differs from its own greedy action by about 30 degrees on average (the thesis's
modular agent differs from the humans by 26 to 39 degrees, Table 4.2). Measured on 16 walks
per task after the thesis cut-offs: 29.8, 31.4, 29.6 and 29.9 degrees (standard error 1)."""


def synthetic_model(eta_max: float = 1000.0) -> ModularModel:
    """The model of the synthetic subjects: target, obstacle, path; nearest object; eta fitted
    through scaled rewards (:class:`ModularModel` with ``estimate_eta=True``).

    ``eta_max`` defaults to 1000, not the model's 100: on the normalised scale the walkers'
    confidence is 50 to 120 (:data:`DEFAULT_ETA`), so scaled rewards ``eta * r`` reach about
    115, beyond the default bound."""
    return ModularModel(
        tuple(Module(name) for name in MODULE_NAMES), estimate_eta=True, eta_max=eta_max
    )


# ----- features of one state ------------------------------------------------------------------


def _with_steps(history, step_length: float, start_heading_deg, min_step_m: float):
    """The walk so far plus one step ahead; with a virtual previous sample behind the last one
    when it has no previous step of ``min_step_m`` (then ``shift`` is 1)."""
    shift = 0
    last_step = history[-1] - history[-2] if history.shape[0] > 1 else np.zeros(2)
    if np.hypot(*last_step) < min_step_m:
        if start_heading_deg is None:
            raise ValueError("the walk has no previous step: give start_heading_deg")
        behind = history[-1] - float(step_length) * heading_vector(float(start_heading_deg))
        history = np.vstack([history[:-1], behind, history[-1:]])
        shift = 1
        last_step = history[-1] - history[-2]
    ahead = history[-1] + float(step_length) * last_step / np.hypot(*last_step)
    return np.vstack([history, ahead]), shift


def state_features(
    scene: Scene,
    positions,
    step_length: float,
    start_heading_deg: float | None = None,
    target_removed_at=None,
    obstacle_removed_at=None,
    config: NavigationConfig | None = None,
) -> Features:
    """The features (one decision, ``[1, A, K]``) the fit computes for the walk's last sample.

    The fit's geometry can depend on the walk so far (the path object follows the progress
    along the path tracked causally over the whole walk, see
    :func:`pmirl.navigation.decisions.track_path_progress`), so this builds the :class:`Trial` of
    the walk up to now plus one step ahead along the current heading (the action the fit
    reads from it is irrelevant) and runs :func:`pmirl.navigation.decisions.trial_decisions` on
    it: the features of the last sample are then those of the same sample in the finished,
    recorded walk, as long as the walk's steps are ``step_length`` long (the fit's
    ``step_length="median"``) and ``config`` is the fit's.

    At the first sample (no previous step) a virtual previous sample one ``step_length``
    behind along ``start_heading_deg`` gives the heading; the fit never uses that decision
    (it has no previous step). The same stand-in replaces a previous step shorter than
    ``config.min_step_m`` (a walker stopped by a wall), where the fit drops the decision too.

    Args:
        scene: the scene.
        positions: ``[t + 1, 2]`` the walk's samples so far; the last is the current state.
        step_length: metres per step of the walk.
        start_heading_deg: the heading at the first sample (needed when ``t == 0``), or the
            heading to use after a too-short step.
        target_removed_at / obstacle_removed_at: sample at which each object was taken, -1 if
            still there (None: all there).
        config: the navigation settings (default :class:`NavigationConfig`).
    """
    config = config or NavigationConfig()
    check_walk_config(config)
    history = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    if history.shape[0] == 0:
        raise ValueError("state_features needs at least one position")
    if not step_length >= config.min_step_m:
        raise ValueError(
            f"step_length {step_length} is shorter than config.min_step_m {config.min_step_m}: "
            "the walk's steps would have no direction"
        )
    n_t, n_o = len(scene.targets), len(scene.obstacles)
    t_removed = np.full(n_t, -1) if target_removed_at is None else np.asarray(target_removed_at)
    o_removed = np.full(n_o, -1) if obstacle_removed_at is None else np.asarray(obstacle_removed_at)
    history, shift = _with_steps(history, step_length, start_heading_deg, config.min_step_m)
    n = history.shape[0]

    def shifted(removed: np.ndarray) -> np.ndarray:
        return np.where(removed < 0, -1, removed + shift)

    trial = Trial(
        subject="state",
        trial=0,
        task=0,
        t=np.arange(n),
        position=history,
        heading_deg=None,
        targets=scene.targets,
        target_removed_at=shifted(t_removed),
        obstacles=scene.obstacles,
        obstacle_removed_at=shifted(o_removed),
        path=scene.path,
        end=scene.end,
    )
    decisions, _ = trial_decisions(trial, config)
    row = np.flatnonzero(decisions.sample == n - 2)
    if row.size != 1:
        raise ValueError("the walk's last sample has no decision (a step shorter than min_step_m)")
    return decisions.features.subset(row)


# ----- walking --------------------------------------------------------------------------------


def walk(
    scene: Scene,
    agent: Agent,
    config: NavigationConfig | None = None,
    seed: int | np.random.Generator = 0,
    max_steps: int = 500,
    sampling: str = "softmax",
    step_length: float = STEP_LENGTH_M,
    subject: str = "sim",
    trial: int = 1,
    task: int = 0,
    env_options: dict[str, Any] | None = None,
) -> Trial:
    """Walk ``agent`` through ``scene`` from its start until the end point or ``max_steps``.

    At each sample the agent gets its state as the fit sees it
    (:meth:`pmirl.navigation.walk_features.WalkFeatures.decisions`, a
    :class:`NavigationDecisions` with one decision) and picks an action: ``"softmax"``
    samples its ``policy`` with ``seed``, ``"greedy"`` takes the argmax of its ``q_values``
    (lowest index on ties).

    Args:
        scene: the scene to walk.
        agent: a :class:`pmirl.navigation.agents.Agent` (modular, Reflex, random): its
            ``q_values(state)`` / ``policy(state)`` (``[1, A]``) choose the action.
        config: the navigation settings the features are computed with (must use the
            ``"displacement"`` heading); its action set is the walker's.
        seed: seed (or Generator) of the action sampling.
        max_steps: steps before giving up (the trial then ends away from the end point).
        sampling: ``"softmax"`` or ``"greedy"``.
        step_length: metres per step (default: the real data's median, 0.19 m).
        subject / trial / task: the labels of the returned trial.
        env_options: further :class:`NavigationEnv` arguments (rewards, radii).

    Returns:
        The walk as a Trial: ``t = 0..T-1``, positions, the recorded-heading convention
        (module docstring), every object of the scene with the sample at which it was
        collected or hit (``removed_at``, -1 never), the path and its end point.
        ``meta`` holds ``format="simulated"``, whether the end was reached, and the counts.
    """
    job = WalkJob(
        scene, agent, seed, max_steps, sampling, step_length, subject, trial, task, env_options
    )
    return walk_many([job], config)[0]


@dataclass
class SceneWalks(DataSelection):
    """Agents walking the humans' scenes of a study (thesis Figures 4.4 and 4.5): which trials
    (:class:`pmirl.data.selection.DataSelection`), how the pooled per-task fit is made, how the
    agents walk.

    Attributes:
        navigation: how trajectories become decisions (the fit's and the agents' features).
        method: optimizer of the pooled per-task fit, ``"cmaes"`` (the thesis) or ``"lbfgs"``.
        fit_options: optimizer options (over :data:`pmirl.navigation.fit.DEFAULT_OPTIONS`).
        seed: master seed (fits and walks).
        sampling: the modular agent's action choice, ``"softmax"`` (fitted eta) or ``"greedy"``.
        walks_per_trial: softmax walks per human trial (greedy: always 1).
        max_steps_factor: an agent walk stops after this many times the human's steps.
    """

    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    method: str = "cmaes"
    fit_options: dict | None = None
    seed: int = 0
    sampling: str = "softmax"
    walks_per_trial: int = 2
    max_steps_factor: float = 2.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self.fit_settings(0)  # checks the method
        check_walk_settings(
            self.sampling, self.walks_per_trial, self.max_steps_factor, self.navigation
        )

    def fit_settings(self, seed: int):
        """The :class:`pmirl.navigation.fit.FitSettings` of the pooled per-task fits."""
        from pmirl.navigation.fit import FitSettings

        return FitSettings(self.method, random_state=seed, options=self.fit_options or {})

    def start(
        self,
        out: Path | str,
        trials: Sequence[Trial] | None = None,
        fits: dict | None = None,
        advance: Callable[..., None] | None = None,
    ) -> WalkRun:
        """Start a run in ``out`` (created): the inputs a caller such as the demo may give
        instead of letting the run read and fit.

        Args:
            out: the output folder.
            trials: the trials, if already read (default: :meth:`load`).
            fits: per task, the pooled fits, if already made (default: :meth:`task_fits`).
            advance: an outer progress callback instead of the run's own bar.
        """
        from time import perf_counter

        from pmirl.navigation.fit import tasks_of

        started = perf_counter()
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        trials, report = self.given_or_load(trials)
        tasks = tasks_of(trials, self.tasks)
        return WalkRun(out, trials, report, tasks, fits, advance, started)

    def task_fits(
        self,
        trials: Sequence[Trial],
        tasks: Sequence[int],
        fits: dict | None,
        seed: int,
        step: Callable[..., None],
        label: str,
    ) -> dict:
        """The pooled fit of every task: ``fits`` as given or, when None, made
        (:func:`pmirl.navigation.fit.fit_tasks`, seeded by ``seed``).

        Args:
            trials, tasks: the trials and the tasks to fit.
            fits: per task, the fits already made (None: fit them).
            seed: the fits' seed.
            step: the progress callback (a description update, then one call per task).
            label: the run named in the progress description (e.g. ``"Figure 4.4"``).

        Raises:
            ValueError: a task without a fit.
        """
        from pmirl.navigation.fit import fit_tasks

        if fits is None:
            step(0, description=f"{label}: fitting {len(tasks)} tasks ({self.method})")
            settings = self.fit_settings(seed)
            fits = fit_tasks(trials, tasks, self.navigation, settings, advance=step)
        missing = [t for t in tasks if t not in fits]
        if missing:
            raise ValueError(f"no fit given for task(s) {missing}")
        return fits


@dataclass(frozen=True)
class WalkRun:
    """A started run of agents walking the humans' scenes (:meth:`SceneWalks.start`): what it
    was given or read.

    Attributes:
        out: the output folder (created).
        trials: the trials (given, or read from the selection).
        read_report: the reader's report (None when the trials were given).
        tasks: the tasks to process (the selection's present in the trials, sorted).
        fits: per task, the pooled fits given (None: the run fits them).
        advance: an outer progress callback given instead of a bar (None: the run's own bar).
        started: :func:`time.perf_counter` at the start.
    """

    out: Path
    trials: Sequence[Trial]
    read_report: Any
    tasks: list[int]
    fits: dict | None
    advance: Callable[..., None] | None
    started: float

    def finish(self, stem: str, config: Any, files: dict, content: dict) -> dict:
        """Write ``out/STEM.json``: the experiment, its config, the read report, ``content``,
        the wall time and ``files``; return that content."""
        from time import perf_counter

        from pmirl.report import to_jsonable, write_json

        result = {
            "experiment": stem,
            "config": to_jsonable(dataclasses.asdict(config)),
            "read_report": None if self.read_report is None else self.read_report.summary(),
            **content,
            "wall_time_s": perf_counter() - self.started,
            "files": files,
        }
        write_json(self.out / f"{stem}.json", result)
        return result


def check_walk_settings(
    sampling: str, walks_per_trial: int, max_steps_factor: float, navigation: NavigationConfig
) -> None:
    """Checks of the settings of agents walking human scenes (:func:`agent_walks`).

    Raises:
        ValueError: naming the setting and its value.
    """
    if sampling not in SAMPLING:
        raise ValueError(f"sampling must be one of {SAMPLING}, got {sampling!r}")
    if int(walks_per_trial) < 1:
        raise ValueError(f"walks_per_trial must be >= 1, got {walks_per_trial}")
    if not max_steps_factor > 0:
        raise ValueError(f"max_steps_factor must be positive, got {max_steps_factor}")
    if not isinstance(navigation, NavigationConfig):
        raise ValueError("navigation must be a NavigationConfig")
    if navigation.heading != "displacement":
        raise ValueError(
            "the agent walks with the 'displacement' heading; navigation.heading must "
            f"be 'displacement', got {navigation.heading!r}"
        )


# ----- walking human scenes, counting hits ---------------------------------------------------


def median_step(trial: Trial, min_step_m: float = 0.01) -> float:
    """The trial's median step of at least ``min_step_m`` (the fit's ``step_length="median"``);
    0.19 m (the real data's median) when the trial has no such step."""
    steps = np.hypot(*np.diff(trial.position, axis=0).T)
    steps = steps[steps >= min_step_m]
    return float(np.median(steps)) if steps.size else 0.19


def agent_walk_jobs(
    human: Trial,
    agent,
    navigation: NavigationConfig,
    sampling: str,
    seeds: Sequence[int],
    max_steps_factor: float = 2.0,
    label: str = "agent",
) -> list:
    """Walks of ``agent`` through a human trial's scene, one per seed, as
    :class:`pmirl.navigation.lockstep.WalkJob` (:func:`agent_walks` walks them).

    Each walk starts at the trial's first sample (position and heading,
    :func:`pmirl.navigation.scenes.scene_from_trial`: the objects present there), steps the trial's
    median step (:func:`median_step`) and stops at the end point or after
    ``ceil(max_steps_factor * (human samples - 1))`` steps (at least 10).

    Args:
        human: the human trial whose scene is walked.
        agent: anything :class:`pmirl.navigation.agents.Agent` (:func:`walk`).
        navigation: the features' settings (the fit's).
        sampling: ``"softmax"`` or ``"greedy"``.
        seeds: one walk per seed.
        max_steps_factor: the step limit relative to the human's steps.
        label: the walks' ``subject`` label prefix.
    """
    scene = scene_from_trial(human)
    step = median_step(human, navigation.min_step_m)
    max_steps = max(10, int(math.ceil(max_steps_factor * (human.n_samples - 1))))
    return [
        WalkJob(
            scene,
            agent,
            seed=int(s),
            max_steps=max_steps,
            sampling=sampling,
            step_length=step,
            subject=f"{label}{human.subject}",
            trial=human.trial,
            task=human.task,
        )
        for s in seeds
    ]


def agent_walks(human: Trial, agent, navigation: NavigationConfig, *args, **kwargs) -> list[Trial]:
    """Walks of ``agent`` through a human trial's scene, one per seed: the walks of
    :func:`agent_walk_jobs` (the same arguments: ``sampling``, ``seeds``,
    ``max_steps_factor``, ``label``), in lockstep (:func:`pmirl.navigation.lockstep.walk_many`)."""
    return walk_many(agent_walk_jobs(human, agent, navigation, *args, **kwargs), navigation)


def count_hits(removed_at: np.ndarray, n_samples: int, include_after_last: bool = True) -> int:
    """Objects hit (collected or walked into) during a trial, from their ``removed_at``.

    An object counts when it is present at the first sample and gone later:
    ``removed_at >= 1``. Objects already gone at the first sample (``removed_at == 0``: taken
    before the kept samples, e.g. during the 5 samples the vr-walking reader drops) are not
    part of the scene. ``removed_at == n_samples`` means "gone after the last kept sample"
    (during the dropped last samples): counted when ``include_after_last`` (default), since
    the agent walks all the way to the end point.

    Args:
        removed_at: ``[n]`` the first sample at which each object is gone, -1 never.
        n_samples: the trial's number of samples.
        include_after_last: count objects gone only after the last sample.
    """
    removed = np.asarray(removed_at, dtype=np.int64).reshape(-1)
    upper = n_samples if include_after_last else n_samples - 1
    return int(((removed >= 1) & (removed <= upper)).sum())


def trial_hits(trial: Trial, include_after_last: bool = True) -> dict[str, int]:
    """``targets_hit``, ``obstacles_hit`` (:func:`count_hits`) and the counts present at the
    first sample (``n_targets``, ``n_obstacles``) of one trial."""
    return {
        "targets_hit": count_hits(trial.target_removed_at, trial.n_samples, include_after_last),
        "obstacles_hit": count_hits(trial.obstacle_removed_at, trial.n_samples, include_after_last),
        "n_targets": int(trial.targets_present(0).sum()),
        "n_obstacles": int(trial.obstacles_present(0).sum()),
    }


# ----- synthetic subjects ---------------------------------------------------------------------


@dataclass(frozen=True)
class TaskParameters:
    """True parameters of one subject in one task, modules ``[target, obstacle, path]``.

    Attributes:
        rewards: normalised rewards (absolute values sum to 1).
        discounts: discounts in [0, 1].
        eta: confidence on the normalised scale (policy ``softmax(eta * Q)``).
    """

    rewards: tuple[float, float, float]
    discounts: tuple[float, float, float]
    eta: float

    def __post_init__(self) -> None:
        rewards = np.asarray(self.rewards, dtype=np.float64).reshape(-1)
        discounts = np.asarray(self.discounts, dtype=np.float64).reshape(-1)
        if rewards.shape != (3,) or discounts.shape != (3,):
            raise ValueError(
                f"need 3 rewards and 3 discounts (target, obstacle, path), got "
                f"{rewards.shape[0]} and {discounts.shape[0]}"
            )
        scale = np.abs(rewards).sum()
        if not scale > 0:
            raise ValueError("the rewards are all zero: nothing to normalise")
        if ((discounts < 0) | (discounts > 1)).any():
            raise ValueError(f"discounts must lie in [0, 1], got {discounts.tolist()}")
        if not (np.isfinite(self.eta) and self.eta > 0):
            raise ValueError(f"eta must be positive, got {self.eta}")
        object.__setattr__(self, "rewards", tuple(map(float, rewards / scale)))
        object.__setattr__(self, "discounts", tuple(map(float, discounts)))
        object.__setattr__(self, "eta", float(self.eta))

    def as_dict(self) -> dict[str, Any]:
        return {
            "normalized_rewards": list(self.rewards),
            "discounts": list(self.discounts),
            "eta": self.eta,
            "modules": list(MODULE_NAMES),
        }


@dataclass(frozen=True)
class SyntheticSubject:
    """A simulated subject: true :class:`TaskParameters` per task.

    Attributes:
        subject: the subject's identifier (alphanumeric, for the vr-walking file names).
        tasks: task number -> parameters.
        model: the model whose ``theta`` the parameters map to (:func:`synthetic_model`).
    """

    subject: str
    tasks: dict[int, TaskParameters]
    model: ModularModel = field(default_factory=synthetic_model)

    def __post_init__(self) -> None:
        if not str(self.subject).isalnum():
            raise ValueError(f"subject {self.subject!r} must be alphanumeric")
        object.__setattr__(self, "subject", str(self.subject))

    @classmethod
    def thesis(
        cls,
        subject: str = "1",
        tasks: Iterable[int] = (1, 2, 3, 4),
        eta: dict[int, float] | float | None = None,
    ) -> SyntheticSubject:
        """The Figure 4.4 parameters without jitter."""
        return cls.draw(
            subject, None, tasks, eta=eta, reward_jitter=0.0, discount_jitter=0.0, eta_jitter=0.0
        )

    @classmethod
    def draw(
        cls,
        subject: str,
        seed: int | np.random.Generator | None,
        tasks: Iterable[int] = (1, 2, 3, 4),
        eta: dict[int, float] | float | None = None,
        reward_jitter: float = 0.05,
        discount_jitter: float = 0.05,
        eta_jitter: float = 0.2,
        base: dict[int, dict[str, tuple[float, float, float]]] | None = None,
    ) -> SyntheticSubject:
        """A subject whose parameters scatter around ``base`` (default: the thesis's).

        Each reward gets Gaussian noise of sd ``reward_jitter`` and keeps its sign (the
        target and path rewards stay >= 0, the obstacle reward <= 0), then the rewards are
        renormalised; each discount gets noise of sd ``discount_jitter`` and is clipped to
        [0.05, 0.95]; eta is multiplied by ``exp(N(0, eta_jitter))``.

        Args:
            subject: identifier.
            seed: seed or Generator of the jitter (None with zero jitter: no randomness).
            tasks: the tasks to give parameters for (keys of ``base``).
            eta: per-task (or one) confidence; default :data:`DEFAULT_ETA`.
            reward_jitter / discount_jitter / eta_jitter: between-subject spread.
            base: per task, ``{"rewards": ..., "discounts": ...}``.
        """
        base = THESIS_PARAMETERS if base is None else base
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        etas = _eta_per_task(eta)
        params = {}
        for task in tasks:
            if task not in base:
                raise ValueError(f"no base parameters for task {task}; known: {sorted(base)}")
            if task not in etas:
                raise ValueError(f"no eta for task {task}")
            r = np.asarray(base[task]["rewards"], dtype=np.float64)
            g = np.asarray(base[task]["discounts"], dtype=np.float64)
            sign = np.array([1.0, -1.0, 1.0])
            if reward_jitter > 0:
                r = sign * np.maximum(sign * (r + rng.normal(0, reward_jitter, 3)), 0.0)
            if discount_jitter > 0:
                g = np.clip(g + rng.normal(0, discount_jitter, 3), 0.05, 0.95)
            e = etas[task] * (float(np.exp(rng.normal(0, eta_jitter))) if eta_jitter > 0 else 1.0)
            params[int(task)] = TaskParameters(tuple(r), tuple(g), e)
        return cls(subject, params)

    def theta(self, task: int) -> np.ndarray:
        """The model's ``theta`` for ``task`` (scaled rewards ``eta * r``, discounts)."""
        p = self._task(task)
        return self.model.pack(rewards=p.rewards, discounts=p.discounts, eta=p.eta)

    def agent(self, task: int) -> ModularAgent:
        """The modular agent of this subject in ``task``."""
        return ModularAgent(self.model, self.theta(task))

    def _task(self, task: int) -> TaskParameters:
        if task not in self.tasks:
            raise ValueError(f"subject {self.subject} has no parameters for task {task}")
        return self.tasks[task]

    def truth(self) -> dict[str, Any]:
        """The true parameters, by task, as plain JSON-ready values."""
        return {str(task): p.as_dict() for task, p in sorted(self.tasks.items())}


def _eta_per_task(eta: dict[int, float] | float | None) -> dict[int, float]:
    if eta is None:
        return dict(DEFAULT_ETA)
    if isinstance(eta, dict):
        return {int(k): float(v) for k, v in eta.items()}
    return {task: float(eta) for task in THESIS_PARAMETERS}


# ----- studies --------------------------------------------------------------------------------


def _tasks(tasks: int | Iterable[int]) -> list[int]:
    out = [int(tasks)] if isinstance(tasks, int | np.integer) else [int(t) for t in tasks]
    if not out:
        raise ValueError("no tasks to simulate")
    if len(set(out)) != len(out):
        raise ValueError(f"tasks repeat: {out}")
    return out


def _draw_subjects(n: int, sequence, tasks: list[int], options: dict) -> list[SyntheticSubject]:
    if n < 1:
        raise ValueError(f"n_subjects must be >= 1, got {n}")
    return [
        SyntheticSubject.draw(str(i + 1), np.random.default_rng(s), tasks, **options)
        for i, s in enumerate(sequence.spawn(n))
    ]


def _subject_jobs(
    subject, tasks, n_trials, scene_rng, walk_rng, walk_options, scene_options
) -> list:
    """One subject's walks (:class:`pmirl.navigation.lockstep.WalkJob`), numbered 1, 2, ...
    in task order, each in a new scene; they share the subject's ``walk_rng`` (consumed one
    walk after another)."""
    out = []
    for task in tasks:
        agent = subject.agent(task)
        for _ in range(n_trials):
            scene = generate_scene(scene_rng, **(scene_options or {}))
            out.append(
                WalkJob(
                    scene,
                    agent,
                    walk_rng,
                    **walk_options,
                    subject=subject.subject,
                    trial=len(out) + 1,
                    task=task,
                )
            )
    return out


def _truth(settings: dict, sampling, step_length, config, subjects, outcomes) -> dict:
    """The ``truth.json`` content of a simulated study (:func:`simulate_study`)."""
    return {
        **settings,
        "modules": list(MODULE_NAMES),
        "sampling": sampling,
        "step_length": float(step_length),
        "config": _config_dict(config),
        "parameter_convention": (
            "policy softmax(eta * Q), Q = sum_m r_m * gamma_m ** d_m with the normalised "
            "rewards r (sum |r| = 1); fit with ModularModel(estimate_eta=True) and compare "
            "normalized_rewards, discounts and eta"
        ),
        "subjects": {s.subject: s.truth() for s in subjects},
        "trials": outcomes,
    }


def simulate_study(
    tasks: int | Iterable[int] = (1, 2, 3, 4),
    n_subjects: int = 4,
    n_trials: int = 8,
    seed: int = 0,
    config: NavigationConfig | None = None,
    subjects: list[SyntheticSubject] | None = None,
    sampling: str = "softmax",
    max_steps: int = 500,
    step_length: float = STEP_LENGTH_M,
    scene_options: dict[str, Any] | None = None,
    subject_options: dict[str, Any] | None = None,
) -> tuple[list[Trial], dict[str, Any]]:
    """Simulate a study: each subject walks ``n_trials`` new scenes in each task.

    Trials are numbered per subject 1, 2, ... in task order (like the real files, one task per
    block). Every scene is drawn with :func:`generate_scene`; all randomness comes from
    ``seed``.

    Args:
        tasks: a task number or several.
        n_subjects: number of subjects (ignored when ``subjects`` is given).
        n_trials: trials per subject and task.
        seed: the study's seed.
        config: navigation settings of the agent's features (and of a later fit).
        subjects: the subjects; default :meth:`SyntheticSubject.draw` for ``"1"``, ``"2"``, ...
        sampling: ``"softmax"`` or ``"greedy"`` (:func:`walk`).
        max_steps: step limit per trial.
        step_length: metres per step.
        scene_options: further :func:`generate_scene` arguments.
        subject_options: further :meth:`SyntheticSubject.draw` arguments (eta, jitter).

    Returns:
        ``(trials, truth)``; ``truth`` holds ``seed``, the settings and, per subject and task,
        the true normalised rewards, discounts and eta, plus per-trial outcome counts.
    """
    task_list = _tasks(tasks)
    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1, got {n_trials}")
    config = config or NavigationConfig()
    check_walk_config(config)
    subject_seq, scene_seq, walk_seq = np.random.SeedSequence(seed).spawn(3)
    if subjects is None:
        subjects = _draw_subjects(n_subjects, subject_seq, task_list, subject_options or {})
    names = [s.subject for s in subjects]
    if len(set(names)) != len(names):
        raise ValueError(f"subject identifiers repeat: {names}")
    scene_rngs = [np.random.default_rng(s) for s in scene_seq.spawn(len(subjects))]
    walk_rngs = [np.random.default_rng(s) for s in walk_seq.spawn(len(subjects))]
    walk_options = {"max_steps": max_steps, "sampling": sampling, "step_length": step_length}
    jobs = []
    for subject, scene_rng, walk_rng in zip(subjects, scene_rngs, walk_rngs, strict=True):
        jobs += _subject_jobs(
            subject, task_list, n_trials, scene_rng, walk_rng, walk_options, scene_options
        )
    trials: list[Trial] = walk_many(jobs, config)  # the subjects in lockstep
    outcomes = [
        {
            "subject": t.subject,
            "trial": t.trial,
            "task": t.task,
            "n_samples": t.n_samples,
            **{k: t.meta[k] for k in ("reached_end", "targets_collected", "obstacles_hit")},
        }
        for t in trials
    ]
    settings = {"seed": int(seed), "tasks": task_list, "n_trials": int(n_trials)}
    truth = _truth(settings, sampling, step_length, config, subjects, outcomes)
    return trials, truth


def _config_dict(config: NavigationConfig) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            value = dataclasses.asdict(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[f.name] = value
    return out


def write_study(trials: list[Trial], truth: dict[str, Any], out: str | Path) -> dict[str, Path]:
    """Write a simulated study: ``out/vr-walking/``, ``out/table/{samples,objects}.csv``,
    ``out/truth.json``. Returns the paths written (keys ``vr_walking``, ``samples``,
    ``objects``, ``truth``)."""
    from pmirl.data.io import write_table, write_vr_walking

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    vr = out / "vr-walking"
    write_vr_walking(trials, vr)
    samples, objects = out / "table" / "samples.csv", out / "table" / "objects.csv"
    write_table(trials, samples, objects)
    truth_path = out / "truth.json"
    truth_path.write_text(json.dumps(truth, indent=2) + "\n")
    return {"vr_walking": vr, "samples": samples, "objects": objects, "truth": truth_path}


def simulate_to_folder(
    tasks: int | Iterable[int],
    n_subjects: int,
    n_trials: int,
    seed: int,
    out: str | Path,
    **options,
) -> dict[str, Path]:
    """Simulate a study (:func:`simulate_study`) and write it (:func:`write_study`).

    The CLI ``pmirl simulate --task N --subjects K --trials T --seed S --out DIR`` calls this.
    ``options`` go to :func:`simulate_study`.
    """
    trials, truth = simulate_study(tasks, n_subjects, n_trials, seed, **options)
    return write_study(trials, truth, out)
