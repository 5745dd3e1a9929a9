"""Thesis Figure 4.5: targets hit and obstacles hit per trial, humans against agents, per task.

Section 4.2: "The number of targets hit should be large, and the number of obstacles hit should
be small, when the corresponding module is active." For every human trial of a task, each agent
walks the same scene (:func:`pmirl.navigation.simulate.agent_walk_jobs`: from the human's first
kept position and heading, at the human's median step, until the end point or
``max_steps_factor`` times the human's steps) and its hits are counted the same way as the
human's.

Walkers:

- ``human``: the trials as read.
- ``modular``: the modular agent with the task's pooled fit (thesis Figure 4.4 parameters,
  :func:`pmirl.navigation.fit.fit_tasks`); ``sampling="softmax"`` (default) samples
  its policy with the fitted eta, ``walks_per_trial`` seeds per trial; ``"greedy"`` walks once.
- ``reflex``: :class:`pmirl.navigation.agents.ReflexAgent` (towards the nearest target or away
  from the nearest obstacle, whichever is closer; the path when neither is present), greedy by
  default (``reflex_sampling``): the thesis's reflex agent "greedily chases", and its
  maximum-likelihood eta on the real task-1 decisions is 0, which would make a softmax reflex
  walker a random one. :func:`pmirl.navigation.simulate.walk` hands every agent its state as
  :class:`pmirl.navigation.decisions.NavigationDecisions` (with the distances from the
  *current* position that the Reflex agent compares), so the agent scored on the human
  decisions is the one that walks.
- ``random``: :class:`pmirl.navigation.agents.RandomAgent`, uniform over the 7 actions. It
  rarely reaches the end, so its counts grow with the step limit (``max_steps_factor``).

Hits (:func:`pmirl.navigation.simulate.count_hits`): an object counts when it is present at
the trial's first sample and gone later (``removed_at >= 1``), including objects gone only
after the last kept sample (``removed_at == n_samples``: during the samples the vr-walking
reader drops at the end) unless ``count_after_last=False``. Objects gone before the first kept
sample are not part of the scene for anyone (the agents' scene holds the objects present
there). A target disappears when collected; an obstacle when walked into (within 0.25 m and
0.22 m of a sample, the contact radii that reproduce the real data,
:mod:`pmirl.navigation.scenes`); in the real data obstacles vanish mostly in the tasks where they
were to be ignored.

Intervals: per trial, an agent's count is the mean over its walks; the interval of the mean
over trials is a percentile bootstrap over trials (``n_bootstrap`` resamples, seeded), at
``level`` (default 95%).

Outputs (``out/``): ``figure-4.5.png``, ``figure-4.5.csv`` (per task, walker and measure:
mean, interval, trials), ``figure-4.5-trials.csv`` (every walk: subject, trial, task, walker,
walk, counts, steps, end reached), ``figure-4.5-walks.npz`` (per trial the positions of the
first walk of the modular and of the Reflex agent, keyed by what defines them,
:mod:`pmirl.navigation.walk_store`; the study page shows these instead of walking again) and
``figure-4.5.json``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pmirl import report as _common
from pmirl.data.trial import Trial
from pmirl.experiments.registry import ExperimentResult
from pmirl.navigation.agents import Agent, RandomAgent, ReflexAgent
from pmirl.navigation.decisions import decisions
from pmirl.navigation.fit import TaskFit, tasks_of
from pmirl.navigation.lockstep import walk_many
from pmirl.navigation.simulate import (
    SAMPLING,
    SceneWalks,
    agent_walk_jobs,
    median_step,
    trial_hits,
)
from pmirl.navigation.walk_store import keyed_walks, save_walks
from pmirl.report import (
    fmt,
    markdown_table,
    spawn_seeds,
    write_csv,
)
from pmirl.stats import bootstrap_interval
from pmirl.thesis import TASK_NAMES

STEM = "figure-4.5"
AGENTS = ("modular", "reflex", "random")
WALKERS = ("human",) + AGENTS
MEASURES = ("targets_hit", "obstacles_hit")
MEASURE_LABELS = {
    "targets_hit": "targets hit per trial",
    "obstacles_hit": "obstacles hit per trial",
}
WALKER_LABELS = {
    "human": "humans",
    "modular": "modular agent (recovered parameters)",
    "reflex": "Reflex agent",
    "random": "Random agent",
}
WALKER_COLORS = {"human": "black", "modular": "tab:green", "reflex": "tab:orange", "random": "0.6"}
SUMMARY_COLUMNS = (
    "task",
    "walker",
    "measure",
    "mean",
    "ci_low",
    "ci_high",
    "n_trials",
    "n_walks",
    "reached_end_share",
    "mean_steps",
)
TRIAL_COLUMNS = (
    "task",
    "walker",
    "subject",
    "trial",
    "walk",
    "targets_hit",
    "obstacles_hit",
    "n_targets",
    "n_obstacles",
    "n_steps",
    "reached_end",
    "step_length",
)


@dataclass
class Config(SceneWalks):
    """Settings of the Figure 4.5 reproduction (module docstring).

    The fields of :class:`pmirl.navigation.simulate.SceneWalks` (the data, the fits and the
    agents' walks), and

    Attributes:
        agents: which of :data:`AGENTS` walk.
        reflex_sampling: the Reflex agent's, ``"greedy"`` (default) or ``"softmax"`` (with its
            maximum-likelihood eta on the task's human decisions).
        reflex_reaction_distance_m: :class:`ReflexAgent` ``reaction_distance_m`` (None: the
            thesis's wording, always react to the closer object).
        count_after_last: count objects gone only after the last kept sample (module docstring).
        n_bootstrap: bootstrap resamples of the intervals.
        level: coverage of the intervals.
        dpi: resolution of the PNG.
    """

    agents: tuple[str, ...] = AGENTS
    reflex_sampling: str = "greedy"
    reflex_reaction_distance_m: float | None = None
    count_after_last: bool = True
    n_bootstrap: int = 2000
    level: float = 0.95
    dpi: int = 120

    def __post_init__(self) -> None:
        super().__post_init__()
        self.agents = tuple(self.agents)
        unknown = [a for a in self.agents if a not in AGENTS]
        if unknown:
            raise ValueError(f"Config: unknown agent(s) {unknown}; choose from {AGENTS}")
        if self.reflex_sampling not in SAMPLING:
            raise ValueError(
                f"Config: reflex_sampling must be one of {SAMPLING}, got {self.reflex_sampling!r}"
            )
        if self.n_bootstrap < 1:
            raise ValueError(f"Config: n_bootstrap must be >= 1, got {self.n_bootstrap}")
        if not 0.0 < self.level < 1.0:
            raise ValueError(f"Config: level must lie in (0, 1), got {self.level}")


# ----- intervals and summaries ----------------------------------------------------------------


def summarize(
    records: list[dict],
    tasks: Sequence[int],
    walkers: Sequence[str],
    level: float,
    n_bootstrap: int,
    seed: int,
) -> list[dict]:
    """Rows of :data:`SUMMARY_COLUMNS`: per task, walker and measure, the mean over trials of
    the per-trial count (mean over walks) and its bootstrap interval."""
    rows = []
    seeds = spawn_seeds(seed, len(tasks) * len(walkers) * len(MEASURES))
    k = 0
    for task in tasks:
        for walker in walkers:
            mine = [r for r in records if r["task"] == task and r["walker"] == walker]
            trials = sorted({(r["subject"], r["trial"]) for r in mine})
            for measure in MEASURES:
                per_trial = [
                    float(np.mean([r[measure] for r in mine if (r["subject"], r["trial"]) == key]))
                    for key in trials
                ]
                lo, hi = bootstrap_interval(per_trial, level, n_bootstrap, seeds[k])
                k += 1
                rows.append(
                    {
                        "task": task,
                        "walker": walker,
                        "measure": measure,
                        "mean": float(np.mean(per_trial)) if per_trial else float("nan"),
                        "ci_low": lo,
                        "ci_high": hi,
                        "n_trials": len(per_trial),
                        "n_walks": len(mine),
                        "reached_end_share": (
                            float(np.mean([bool(r["reached_end"]) for r in mine]))
                            if mine and walker != "human"
                            else None
                        ),
                        "mean_steps": float(np.mean([r["n_steps"] for r in mine]))
                        if mine
                        else None,
                    }
                )
    return rows


def hits_table(rows: list[dict]) -> str:
    """A Markdown table: per task and walker, targets and obstacles hit (mean [interval])."""
    tasks = sorted({r["task"] for r in rows})
    walkers = [w for w in WALKERS if any(r["walker"] == w for r in rows)]
    out = []
    for task in tasks:
        for walker in walkers:
            cells = []
            for measure in MEASURES:
                r = next(
                    r
                    for r in rows
                    if r["task"] == task and r["walker"] == walker and r["measure"] == measure
                )
                cells.append(f"{fmt(r['mean'])} [{fmt(r['ci_low'])}, {fmt(r['ci_high'])}]")
            first = next(r for r in rows if r["task"] == task and r["walker"] == walker)
            end = first["reached_end_share"]
            out.append(
                [
                    f"{task}: {TASK_NAMES.get(task, '')}",
                    walker,
                    *cells,
                    str(first["n_trials"]),
                    "—" if end is None else f"{end:.0%}",
                ]
            )
    return markdown_table(
        out, ["task", "walker", "targets hit", "obstacles hit", "trials", "agent reached end"]
    )


# ----- the figure -----------------------------------------------------------------------------


def plot(rows: list[dict], config: Config, path: Path) -> Path:
    """Two panels (targets hit, obstacles hit): grouped bars per task, one per walker, with the
    bootstrap intervals."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    tasks = sorted({r["task"] for r in rows})
    walkers = [w for w in WALKERS if any(r["walker"] == w for r in rows)]
    fig = Figure(
        figsize=(max(8.0, 0.75 * len(tasks) * len(walkers) + 1.5), 5.2), layout="constrained"
    )
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    width = 0.8 / len(walkers)
    x = np.arange(len(tasks))
    for ax, measure in zip(axes, MEASURES, strict=True):
        for j, walker in enumerate(walkers):
            mine = [
                next(
                    r
                    for r in rows
                    if r["task"] == t and r["walker"] == walker and r["measure"] == measure
                )
                for t in tasks
            ]
            mean = np.array([r["mean"] for r in mine], dtype=float)
            err = np.array(
                [[r["mean"] - r["ci_low"] for r in mine], [r["ci_high"] - r["mean"] for r in mine]],
                dtype=float,
            )
            ax.bar(
                x + (j - (len(walkers) - 1) / 2) * width,
                mean,
                width * 0.95,
                yerr=np.maximum(err, 0.0),
                capsize=3,
                color=WALKER_COLORS[walker],
                edgecolor="black",
                linewidth=0.5,
                label=WALKER_LABELS[walker],
                error_kw={"elinewidth": 1.0, "ecolor": "0.2"},
            )
        ax.set_xticks(x)
        ax.set_xticklabels([f"task {t}\n{TASK_NAMES.get(t, '')}" for t in tasks], fontsize=8.5)
        ax.set_ylabel(MEASURE_LABELS[measure])
        ax.set_title(MEASURE_LABELS[measure].capitalize(), fontsize=10)
        ax.grid(True, axis="y", alpha=0.3)
        ax.set_axisbelow(True)
    handles, labels = axes[0].get_legend_handles_labels()
    how = "softmax, fitted η" if config.sampling == "softmax" else "greedy"
    fig.legend(
        handles,
        labels,
        loc="outside upper center",
        ncol=len(walkers),
        fontsize=8.5,
        frameon=False,
        title_fontsize=10,
        title=f"Figure 4.5: targets and obstacles hit per trial (mean, {config.level:.0%} "
        "bootstrap interval over trials)\nagents walk the humans' scenes (modular: "
        f"{how}; Reflex: {config.reflex_sampling}; Random: uniform)",
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=config.dpi)
    return path


# ----- the experiment -------------------------------------------------------------------------


def _record(
    task: int, walker: str, human: Trial, walk_index: int, trial: Trial, count_after_last: bool
) -> dict:
    hits = trial_hits(trial, count_after_last)
    return {
        "task": task,
        "walker": walker,
        "subject": human.subject,
        "trial": human.trial,
        "walk": walk_index,
        **hits,
        "n_steps": trial.meta.get("n_steps", trial.n_samples - 1),
        "reached_end": trial.meta.get("reached_end"),
        "step_length": trial.meta.get("step_length", median_step(trial)),
    }


def n_steps(config: Config, trials: Sequence[Trial], fits: dict | None = None) -> int:
    """Progress steps of :func:`run`: one per fit still to make, one per human trial."""
    tasks = tasks_of(trials, config.tasks)
    need_fit = "modular" in config.agents and not fits
    return (len(tasks) if need_fit else 0) + sum(1 for t in trials if t.task in tasks)


def _walkers(config: Config, humans: list[Trial], fit: TaskFit | None) -> dict:
    """The task's walking agents and how each chooses: ``name -> (agent, sampling)``.

    The same objects are scored on human decisions elsewhere (one agent protocol); the Reflex
    agent gets its maximum-likelihood eta on the humans' decisions when it samples.
    """
    reflex = ReflexAgent(reaction_distance_m=config.reflex_reaction_distance_m)
    if "reflex" in config.agents and config.reflex_sampling == "softmax":
        reflex.fit(decisions(humans, config.navigation)[0])
    walkers: dict[str, tuple[Agent, str]] = {
        "modular": (fit.agent() if fit is not None else None, config.sampling),
        "reflex": (reflex, config.reflex_sampling),
        "random": (RandomAgent(), "softmax"),
    }
    return {name: walkers[name] for name in AGENTS if name in config.agents}


def _trial_jobs(config: Config, human: Trial, walkers: dict, seed: int) -> list[tuple]:
    """Every agent walk through the human's scene: ``(agent name, walk index, job)``."""
    agent_seeds = dict(zip(AGENTS, spawn_seeds(seed, len(AGENTS)), strict=True))
    jobs = []
    for name, (agent, sampling) in walkers.items():
        n = 1 if sampling == "greedy" else int(config.walks_per_trial)
        walks = agent_walk_jobs(
            human,
            agent,
            config.navigation,
            sampling,
            spawn_seeds(agent_seeds[name], n),
            config.max_steps_factor,
            label=name,
        )
        jobs += [(name, j, job) for j, job in enumerate(walks)]
    return jobs


def _task_records(
    config: Config, task: int, humans: list[Trial], walkers: dict, seed
) -> tuple[list, dict]:
    """Per human trial, its record and every agent walk's through its scene, and the first
    walk of each storable agent there (:func:`pmirl.navigation.walk_store.keyed_walks`); the
    walks of the whole task in lockstep (:func:`pmirl.navigation.lockstep.walk_many`)."""
    seeds = spawn_seeds(seed, len(humans))
    jobs = [_trial_jobs(config, h, walkers, s) for h, s in zip(humans, seeds, strict=True)]
    flat = [job for trial in jobs for _, _, job in trial]
    walked = walk_many(flat, config.navigation)
    walks = iter(walked)
    records = []
    for human, trial in zip(humans, jobs, strict=True):
        records.append(_record(task, "human", human, 0, human, config.count_after_last))
        records += [
            _record(task, name, human, j, next(walks), config.count_after_last)
            for name, j, _ in trial
        ]
    return records, keyed_walks(flat, walked, config.navigation)


def _walk_tasks(config, trials, tasks, fits, seed: int, step) -> tuple[list[dict], dict, dict]:
    """Every walk of every task: the records, the Reflex agent's eta per task and the stored
    walks (:func:`_task_records`)."""
    records: list[dict] = []
    reflex_eta: dict[str, float] = {}
    stored: dict = {}
    for task, task_seed in zip(tasks, spawn_seeds(seed, len(tasks)), strict=True):
        step(0, description=f"Figure 4.5: task {task} walks")
        humans = [t for t in trials if t.task == task]
        walkers = _walkers(config, humans, fits[task] if fits else None)
        if "reflex" in walkers and config.reflex_sampling == "softmax":
            reflex_eta[str(task)] = walkers["reflex"][0].eta_used
        task_records, task_walks = _task_records(config, task, humans, walkers, task_seed)
        records += task_records
        stored.update(task_walks)
        step(len(humans))
    return records, reflex_eta, stored


def _summary(config: Config, rows, records, reflex_eta, fits, tasks) -> dict:
    return {
        "hit_definition": (
            "an object present at the trial's first sample and gone later (removed_at >= 1"
            + ("" if config.count_after_last else ", < n_samples")
            + ")"
        ),
        "interval": f"percentile bootstrap over trials, {config.n_bootstrap} resamples, "
        f"{config.level:.0%}",
        "summary": rows,
        "table": hits_table(rows),
        "reflex_eta": reflex_eta,
        "fits": {str(t): fits[t].to_dict() for t in tasks} if fits else {},
        "records": records,
    }


def run(config: Config, out: Path | str, progress: bool = True, **inputs: Any) -> ExperimentResult:
    """Count hits and draw Figure 4.5; write ``figure-4.5.{png,csv,json}``,
    ``figure-4.5-trials.csv`` and ``figure-4.5-walks.npz`` (per trial the first walk of the
    modular and the Reflex agent, :mod:`pmirl.navigation.walk_store`: the study page shows
    them).

    Args: those of the Figure 4.4 run (``config``, ``out``, ``progress``; ``inputs``:
    ``trials`` and ``fits`` if already read / made, ``advance``, an outer progress callback of
    :func:`n_steps` calls: :meth:`pmirl.navigation.simulate.SceneWalks.start`).

    Returns:
        The JSON content: ``config``, ``summary`` (rows of :data:`SUMMARY_COLUMNS`), ``table``
        (Markdown), ``records`` (every walk), ``reflex_eta`` (per task, when softmax),
        ``wall_time_s`` and ``files``.
    """
    walk = config.start(out, **inputs)
    trials, tasks, out, fits = walk.trials, walk.tasks, walk.out, walk.fits
    seeds = spawn_seeds(config.seed, 3)
    total = n_steps(config, trials, fits)
    with _common.progress(total, "Figure 4.5", progress and walk.advance is None) as bar:
        step = walk.advance or bar
        if "modular" in config.agents:
            fits = config.task_fits(trials, tasks, fits, seeds[0], step, "Figure 4.5")
        records, reflex_eta, stored = _walk_tasks(config, trials, tasks, fits, seeds[1], step)
    walkers = [w for w in WALKERS if w == "human" or w in config.agents]
    rows = summarize(records, tasks, walkers, config.level, config.n_bootstrap, seeds[2])
    files = {
        "png": str(plot(rows, config, out / f"{STEM}.png")),
        "csv": str(write_csv(out / f"{STEM}.csv", rows, SUMMARY_COLUMNS)),
        "trials_csv": str(write_csv(out / f"{STEM}-trials.csv", records, TRIAL_COLUMNS)),
        "walks": str(save_walks(out / f"{STEM}-walks.npz", stored)),
        "json": str(out / f"{STEM}.json"),
    }
    content = _summary(config, rows, records, reflex_eta, fits, tasks)
    return ExperimentResult(STEM, walk.finish(STEM, config, files, content), files)
