"""Simulated walkers and synthetic subjects: the modular agent walks (thesis Figure 4.4).

:func:`walk` runs an agent through a :class:`pmirl.domains.scenes.Scene` in the
:class:`pmirl.domains.navigation_env.NavigationEnv` and records the walk as a
:class:`pmirl.data.trial.Trial`, so that every reader, writer, fit and figure works on it
unchanged. At every step the agent sees exactly the features the fit computes for that sample
(:func:`state_features` builds them with :func:`pmirl.domains.navigation.trial_decisions`), and
picks its action greedily or by sampling its softmax policy (thesis eq. 2.3).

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
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from pmirl.data.trial import Trial
from pmirl.domains.actions import heading_of, heading_vector
from pmirl.domains.navigation import NavigationConfig, trial_decisions
from pmirl.domains.navigation_env import STEP_LENGTH_M, NavigationEnv
from pmirl.domains.scenes import Scene, generate_scene
from pmirl.features import Features
from pmirl.model import ModularModel
from pmirl.modules import Module

MODULE_NAMES = ("target", "obstacle", "path")
SAMPLING = ("softmax", "greedy")

THESIS_PARAMETERS: dict[int, dict[str, tuple[float, float, float]]] = {
    1: {"rewards": (0.035, -0.017, 0.948), "discounts": (0.892, 0.181, 0.900)},
    2: {"rewards": (0.000, -0.227, 0.773), "discounts": (0.900, 0.134, 0.618)},
    3: {"rewards": (0.395, -0.098, 0.506), "discounts": (0.189, 0.100, 0.407)},
    4: {"rewards": (0.312, -0.180, 0.508), "discounts": (0.148, 0.100, 0.570)},
}
"""Thesis Figure 4.4: normalised rewards and discounts per task, ``[target, obstacle, path]``."""

DEFAULT_ETA: dict[int, float] = {1: 40.0, 2: 40.0, 3: 40.0, 4: 40.0}
"""Confidence per task on the normalised-reward scale (tuned: module docstring of tests)."""


class Agent(Protocol):
    """What :func:`walk` needs of an agent: Q values or a policy over features."""

    def q_values(self, features: Features) -> np.ndarray: ...

    def policy(self, features: Features) -> np.ndarray: ...


@dataclass(frozen=True)
class ModelAgent:
    """A modular agent with fixed parameters: ``ModularModel`` plus ``theta``.

    Args:
        model: the model (modules and eta treatment).
        theta: its parameter vector (:meth:`ModularModel.pack`).
    """

    model: ModularModel
    theta: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", self.model.check_theta(self.theta))

    def q_values(self, features: Features) -> np.ndarray:
        """Global Q ``[N, A]`` (thesis eq. 2.1, 2.2)."""
        return self.model.q_values(self.theta, features)

    def policy(self, features: Features) -> np.ndarray:
        """Softmax action probabilities ``[N, A]`` (thesis eq. 2.3)."""
        return self.model.policy(self.theta, features)


def synthetic_model(eta_max: float = 1000.0) -> ModularModel:
    """The model of the synthetic subjects: target, obstacle, path; nearest object; eta fitted
    through scaled rewards (:class:`ModularModel` with ``estimate_eta=True``)."""
    return ModularModel(
        tuple(Module(name) for name in MODULE_NAMES), estimate_eta=True, eta_max=eta_max
    )


# ----- features of one state ------------------------------------------------------------------


def _check_config(config: NavigationConfig) -> None:
    if config.heading != "displacement":
        raise ValueError(
            "walk simulates the 'displacement' heading (the direction of the last step); "
            f"config.heading={config.heading!r} would give the agent a one-step-older heading "
            "than the one it turns from"
        )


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
    :func:`pmirl.domains.navigation.track_path_progress`), so this builds the :class:`Trial` of
    the walk up to now plus one step ahead along the current heading (the action the fit
    reads from it is irrelevant) and runs :func:`pmirl.domains.navigation.trial_decisions` on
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
    _check_config(config)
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
    shift = 0
    last_step = history[-1] - history[-2] if history.shape[0] > 1 else np.zeros(2)
    if np.hypot(*last_step) < config.min_step_m:
        if start_heading_deg is None:
            raise ValueError("the walk has no previous step: give start_heading_deg")
        behind = history[-1] - float(step_length) * heading_vector(float(start_heading_deg))
        history = np.vstack([history[:-1], behind, history[-1:]])
        shift = 1
        last_step = history[-1] - history[-2]
    ahead = history[-1] + float(step_length) * last_step / np.hypot(*last_step)
    history = np.vstack([history, ahead])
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


def _choose(agent: Agent, features: Features, sampling: str, rng: np.random.Generator) -> int:
    if sampling == "greedy":
        return int(np.asarray(agent.q_values(features))[0].argmax())
    p = np.asarray(agent.policy(features), dtype=np.float64)[0]
    p = p / p.sum()
    return int(rng.choice(p.size, p=p))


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

    At each sample the agent gets the fit's features of its state (:func:`state_features`)
    and picks an action: ``"softmax"`` samples its ``policy`` with ``seed``, ``"greedy"`` takes
    the argmax of its ``q_values`` (lowest index on ties).

    Args:
        scene: the scene to walk.
        agent: anything with ``q_values(features)`` / ``policy(features)`` (``[N, A]``).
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
    config = config or NavigationConfig()
    _check_config(config)
    if sampling not in SAMPLING:
        raise ValueError(f"sampling must be one of {SAMPLING}, got {sampling!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    env = NavigationEnv(
        scene,
        action_set=config.actions,
        step_length=step_length,
        max_steps=max_steps,
        **(env_options or {}),
    )
    env.reset(seed=int(rng.integers(2**31)))
    terminated = truncated = False
    actions, total = [], 0.0
    while not (terminated or truncated):
        features = state_features(
            scene,
            env.positions,
            step_length,
            env.heading_deg,
            env.target_removed_at,
            env.obstacle_removed_at,
            config,
        )
        action = _choose(agent, features, sampling, rng)
        _, reward, terminated, truncated, _ = env.step(action)
        actions.append(action)
        total += reward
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
            "reached_end": bool(terminated),
            "n_steps": len(actions),
            "actions": np.asarray(actions, dtype=np.int64),
            "targets_collected": int((env.target_removed_at >= 0).sum()),
            "obstacles_hit": int((env.obstacle_removed_at >= 0).sum()),
            "return": float(total),
            "step_length": float(step_length),
        },
    )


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

    def agent(self, task: int) -> ModelAgent:
        """The modular agent of this subject in ``task``."""
        return ModelAgent(self.model, self.theta(task))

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
    _check_config(config)
    sequence = np.random.SeedSequence(seed)
    subject_seq, scene_seq, walk_seq = sequence.spawn(3)
    if subjects is None:
        if n_subjects < 1:
            raise ValueError(f"n_subjects must be >= 1, got {n_subjects}")
        seeds = subject_seq.spawn(n_subjects)
        subjects = [
            SyntheticSubject.draw(
                str(i + 1), np.random.default_rng(s), task_list, **(subject_options or {})
            )
            for i, s in enumerate(seeds)
        ]
    names = [s.subject for s in subjects]
    if len(set(names)) != len(names):
        raise ValueError(f"subject identifiers repeat: {names}")
    scene_rngs = [np.random.default_rng(s) for s in scene_seq.spawn(len(subjects))]
    walk_rngs = [np.random.default_rng(s) for s in walk_seq.spawn(len(subjects))]
    trials: list[Trial] = []
    outcomes: list[dict[str, Any]] = []
    for subject, scene_rng, walk_rng in zip(subjects, scene_rngs, walk_rngs, strict=True):
        number = 0
        for task in task_list:
            agent = subject.agent(task)
            for _ in range(n_trials):
                number += 1
                scene = generate_scene(scene_rng, **(scene_options or {}))
                trial = walk(
                    scene,
                    agent,
                    config,
                    walk_rng,
                    max_steps,
                    sampling,
                    step_length,
                    subject=subject.subject,
                    trial=number,
                    task=task,
                )
                trials.append(trial)
                outcomes.append(
                    {
                        "subject": subject.subject,
                        "trial": number,
                        "task": task,
                        "n_samples": trial.n_samples,
                        "reached_end": trial.meta["reached_end"],
                        "targets_collected": trial.meta["targets_collected"],
                        "obstacles_hit": trial.meta["obstacles_hit"],
                    }
                )
    truth = {
        "seed": int(seed),
        "tasks": task_list,
        "n_trials": int(n_trials),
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
