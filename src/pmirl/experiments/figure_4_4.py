"""Thesis Figure 4.4: human and modular-agent trajectories per task, with the recovered parameters.

Section 4.2: the modular model (modules ``[target, obstacle, path]``, a reward and a discount
each, thesis eq. 2.2; softmax confidence eta, eq. 2.3) is fitted per task to the decisions of
every subject together (pooled, :func:`pmirl.navigation.fit.fit_decisions`, eq. 2.5), and the
agent with the recovered parameters walks the humans' scenes.

One panel per task (2 x 2):

- **Scene**: the scene that the most subjects walked in that task (scenes are matched by
  geometry: the same path waypoints and the same targets and obstacles, each within
  ``scene_tolerance_m``, :func:`pmirl.navigation.scenes.same_scene`; in the real data a trial
  number is one scene for every subject, 8 paths used 16 times each across the tasks).
  ``Config.scenes`` picks a scene
  explicitly. The panel shows the *representative* trial's scene: the targets (blue) and
  obstacles (red) present at its first kept sample, the path (gray) and its end point.
- **Humans** (black): every trial of that scene, the samples as read (after the reader's
  cut-offs: for the vr-walking data the first 5 and last 15 samples are gone, so the black
  lines stop short of the end point).
- **Agent** (green): the modular agent with the task's pooled fit, walking with
  :func:`pmirl.navigation.simulate.walk` from each human trial's first kept position and heading
  (:func:`pmirl.navigation.scenes.scene_from_trial`) at that trial's median step length until it
  reaches the end point or ``max_steps_factor`` times the human's number of steps.
  ``sampling="softmax"`` (default) samples the policy with the fitted eta
  (``walks_per_trial`` seeds per human trial); ``"greedy"`` takes the argmax (one walk, it is
  deterministic).
- **Caption**: the recovered normalised rewards (absolute values sum to 1) and discounts in
  ``[target, obstacle, path]`` order, the fitted eta, and the thesis's values; the rewards of
  the modules the task instructs are bold, as in the thesis.

Outputs (``out/``): ``figure-4.4.png``, ``figure-4.4.csv`` (every plotted trajectory, long
format: ``task, walker, subject, trial, walk, sample, x, z``), ``figure-4.4-parameters.csv``
(per task and module: ours and the thesis's reward and discount) and ``figure-4.4.json``
(settings, the fits, the scenes, per-walk outcomes).

The pieces shared with Figure 4.5 and the demo are in the library:
:func:`pmirl.data.io.load_trials`, :func:`pmirl.navigation.fit.fit_tasks` /
:class:`pmirl.navigation.fit.TaskFit`, :func:`pmirl.navigation.simulate.agent_walk_jobs`,
:func:`pmirl.navigation.simulate.count_hits`, :func:`pmirl.navigation.scenes.choose_scene`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pmirl import report as _common
from pmirl.data.trial import Trial
from pmirl.experiments.registry import ExperimentResult
from pmirl.navigation.fit import TaskFit, tasks_of
from pmirl.navigation.lockstep import walk_many
from pmirl.navigation.scenes import choose_scene, scene_from_trial, subject_key
from pmirl.navigation.simulate import SceneWalks, agent_walk_jobs, trial_hits
from pmirl.report import spawn_seeds, write_csv
from pmirl.thesis import FIGURE_4_4 as THESIS_PARAMETERS
from pmirl.thesis import MODULE_NAMES, TASK_MODULES, TASK_NAMES

STEM = "figure-4.4"
TRAJECTORY_COLUMNS = ("task", "walker", "subject", "trial", "walk", "sample", "x", "z")
PARAMETER_COLUMNS = (
    "task",
    "module",
    "reward",
    "discount",
    "thesis_reward",
    "thesis_discount",
    "eta",
    "n_decisions",
    "method",
)


@dataclass
class Config(SceneWalks):
    """Settings of the Figure 4.4 reproduction (module docstring).

    Attributes (after those of :class:`pmirl.navigation.simulate.SceneWalks`: data, tasks,
    subjects, cut-offs, navigation, method, fit_options, seed, sampling, walks_per_trial,
    max_steps_factor):
        scene_tolerance_m: how far waypoints and objects may differ in one scene.
        scenes: per task, ``"subject/trial"`` of the trial to show (None: automatic).
        dpi: resolution of the PNG.
    """

    scene_tolerance_m: float = 0.05
    scenes: dict[int, str] | None = None
    dpi: int = 120

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.scenes is not None:
            self.scenes = {int(k): str(v) for k, v in self.scenes.items()}
            bad = [v for v in self.scenes.values() if v.count("/") != 1]
            if bad:
                raise ValueError(f"Config: scenes must map task -> 'subject/trial', got {bad}")
        if not self.scene_tolerance_m >= 0:
            raise ValueError(
                f"Config: scene_tolerance_m must be >= 0, got {self.scene_tolerance_m}"
            )


# ----- the figure -----------------------------------------------------------------------------


def format_vector(values: Sequence[float], bold: Sequence[bool] | None = None) -> str:
    """``[.035, -.017, .948]`` (the thesis's style, 3 decimals, no leading zero); entries with
    ``bold`` True in mathtext bold."""
    cells = []
    for i, v in enumerate(values):
        if v is None or not math.isfinite(v):
            text = "nan"
        else:
            text = f"{v:.3f}".replace("0.", ".", 1) if abs(v) < 1 else f"{v:.3f}"
            if text in ("-.000",):
                text = ".000"
        if bold is not None and bold[i]:
            text = r"$\mathbf{" + text + "}$"
        cells.append(text)
    return "[" + ", ".join(cells) + "]"


def caption(task: int, fit: TaskFit) -> str:
    """The panel caption: task, our rewards (instructed modules bold), discounts, eta, and the
    thesis's values."""
    relevant = TASK_MODULES.get(task, ())
    bold = [m in relevant for m in MODULE_NAMES]
    lines = [
        f"rewards {format_vector(fit.vector('normalized_rewards'), bold)}  "
        f"discounts {format_vector(fit.vector('discounts'))}  η {fit.eta:.1f}"
    ]
    thesis = THESIS_PARAMETERS.get(task)
    if thesis is not None:
        lines.append(
            f"thesis: rewards {format_vector(thesis['rewards'], bold)}  "
            f"discounts {format_vector(thesis['discounts'])}"
        )
    return "\n".join(lines)


def _extent(points: list[np.ndarray], margin: float = 0.3) -> tuple[tuple, tuple]:
    allp = np.vstack([p.reshape(-1, 2) for p in points if p.size])
    lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    return (lo[0], hi[0]), (lo[1], hi[1])


def plot_panel(
    ax,
    task: int,
    shown: Trial,
    humans: Sequence[Trial],
    agents: Sequence[Trial],
    fit: TaskFit | None,
    sampling: str,
) -> None:
    """One panel: the scene of ``shown``, human (black) and agent (green) trajectories."""
    scene = scene_from_trial(shown)
    ax.plot(
        scene.path[:, 0],
        scene.path[:, 1],
        color="0.6",
        lw=4,
        alpha=0.6,
        solid_capstyle="round",
        zorder=1,
    )
    ax.plot(*scene.end, marker="*", color="0.35", ms=13, zorder=2, ls="none")
    styles = (
        (scene.targets, {"s": 70, "color": "tab:blue", "edgecolor": "navy"}),
        (scene.obstacles, {"s": 60, "marker": "s", "color": "tab:red", "edgecolor": "darkred"}),
    )
    for objects, style in styles:
        if len(objects):
            ax.scatter(objects[:, 0], objects[:, 1], zorder=3, **style)
    for t in agents:
        ax.plot(t.position[:, 0], t.position[:, 1], color="tab:green", lw=1.2, alpha=0.75, zorder=4)
    for t in humans:
        ax.plot(t.position[:, 0], t.position[:, 1], color="black", lw=1.3, alpha=0.85, zorder=5)
        ax.plot(*t.position[0], marker="o", color="black", ms=4, zorder=6)
    xlim, ylim = _extent(
        [scene.path, scene.targets, scene.obstacles]
        + [t.position for t in humans]
        + [t.position for t in agents]
    )
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)" if fit is None else f"x (m)\n\n{caption(task, fit)}", fontsize=9)
    ax.set_ylabel("z (m)")
    subjects = sorted({t.subject for t in humans}, key=subject_key)
    plural = "s" if len(humans) != 1 else ""
    title = (
        f"Task {task}: {TASK_NAMES.get(task, f'task {task}')}\n"
        f"scene of subject {shown.subject}, trial {shown.trial}; {len(humans)} human "
        f"trial{plural} (subject{'s' if len(subjects) > 1 else ''} {', '.join(subjects)}), "
        f"{len(agents)} agent walk{'s' if len(agents) != 1 else ''}"
    )
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.2)


def plot(panels: list[dict], sampling: str, path: Path, dpi: int = 120) -> Path:
    """The 2 x 2 figure (fewer panels for fewer tasks), one :func:`plot_panel` per task."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    n = len(panels)
    cols = 1 if n == 1 else 2
    rows = int(math.ceil(n / cols))
    fig = Figure(figsize=(7.2 * cols, 6.6 * rows + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax, panel in zip(axes, panels, strict=False):
        plot_panel(
            ax,
            panel["task"],
            panel["shown"],
            panel["humans"],
            panel["agents"],
            panel["fit"],
            sampling,
        )
    for ax in axes[n:]:
        ax.set_visible(False)
    how = "softmax policy, fitted η" if sampling == "softmax" else "greedy (argmax Q)"
    handles = [
        Line2D([], [], color="black", lw=1.5, marker="o", ms=4, label="human trajectories"),
        Line2D(
            [], [], color="tab:green", lw=1.5, label=f"modular agent, recovered parameters ({how})"
        ),
        Line2D([], [], color="tab:blue", marker="o", ls="none", ms=8, label="target"),
        Line2D([], [], color="tab:red", marker="s", ls="none", ms=8, label="obstacle"),
        Line2D([], [], color="0.6", lw=4, label="path"),
        Line2D([], [], color="0.35", marker="*", ls="none", ms=12, label="end of path"),
    ]
    # The title rides on the legend: constrained layout stacks a suptitle and an outside
    # legend on top of each other.
    fig.legend(
        handles=handles,
        loc="outside upper center",
        ncol=3,
        fontsize=9,
        frameon=False,
        title="Figure 4.4: human (black) and modular agent (green) trajectories per task;"
        " rewards normalised (Σ|r| = 1), [target, obstacle, path]; instructed "
        "modules bold",
        title_fontsize=10.5,
    )
    fig.get_layout_engine().set(h_pad=0.08, w_pad=0.08)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def trajectory_rows(task: int, walker: str, trial: Trial, walk_index: int) -> list[dict]:
    """Rows of :data:`TRAJECTORY_COLUMNS` for one trajectory."""
    return [
        {
            "task": task,
            "walker": walker,
            "subject": trial.subject,
            "trial": trial.trial,
            "walk": walk_index,
            "sample": i,
            "x": float(x),
            "z": float(z),
        }
        for i, (x, z) in enumerate(trial.position)
    ]


def parameter_rows(fits: dict[int, TaskFit], method: str) -> list[dict]:
    """Rows of :data:`PARAMETER_COLUMNS`: per task and module, ours and the thesis's values."""
    rows = []
    for task, fit in sorted(fits.items()):
        thesis = THESIS_PARAMETERS.get(task)
        rewards, discounts = fit.vector("normalized_rewards"), fit.vector("discounts")
        for i, module in enumerate(MODULE_NAMES):
            rows.append(
                {
                    "task": task,
                    "module": module,
                    "reward": rewards[i],
                    "discount": discounts[i],
                    "thesis_reward": None if thesis is None else thesis["rewards"][i],
                    "thesis_discount": None if thesis is None else thesis["discounts"][i],
                    "eta": fit.eta,
                    "n_decisions": fit.summary.get("n_decisions"),
                    "method": method,
                }
            )
    return rows


def _n_walks(config: Config) -> int:
    return 1 if config.sampling == "greedy" else int(config.walks_per_trial)


def _task_panel(config: Config, trials, task: int, fit: TaskFit, seed: int) -> dict:
    """One task's panel: the scene shown, its human trials and the agent's walks."""
    of_task = [t for t in trials if t.task == task]
    pick = (config.scenes or {}).get(task)
    shown, humans = choose_scene(of_task, config.scene_tolerance_m, pick)
    n_walks = _n_walks(config)
    walk_seeds = spawn_seeds(seed, len(humans) * n_walks)
    agent = fit.agent()
    jobs = []
    for j, human in enumerate(humans):
        jobs += agent_walk_jobs(
            human,
            agent,
            config.navigation,
            config.sampling,
            walk_seeds[j * n_walks : (j + 1) * n_walks],
            config.max_steps_factor,
        )
    agents = walk_many(jobs, config.navigation)  # all of the task's walks in lockstep
    return {"task": task, "shown": shown, "humans": humans, "agents": agents, "fit": fit}


def _panel_rows(panel: dict, config: Config) -> list[dict]:
    rows = []
    for h in panel["humans"]:
        rows += trajectory_rows(panel["task"], "human", h, 0)
    for j, a in enumerate(panel["agents"]):
        rows += trajectory_rows(panel["task"], "agent", a, j % _n_walks(config))
    return rows


def _panel_summary(panel: dict, config: Config) -> dict:
    """The task's JSON entry: the fit beside the thesis's values, the scene, every walk."""
    task, shown, n_walks = panel["task"], panel["shown"], _n_walks(config)
    thesis = THESIS_PARAMETERS.get(task)
    return {
        **panel["fit"].to_dict(),
        "thesis_normalized_rewards": list(thesis["rewards"]) if thesis else None,
        "thesis_discounts": list(thesis["discounts"]) if thesis else None,
        "scene": {"subject": shown.subject, "trial": shown.trial, "source": shown.source},
        "human_trials": [
            {"subject": h.subject, "trial": h.trial, "n_samples": h.n_samples, **trial_hits(h)}
            for h in panel["humans"]
        ],
        "agent_walks": [
            {
                "subject": a.subject,
                "trial": a.trial,
                "walk": j % n_walks,
                "n_steps": a.meta["n_steps"],
                "reached_end": a.meta["reached_end"],
                "step_length": a.meta["step_length"],
                **trial_hits(a),
            }
            for j, a in enumerate(panel["agents"])
        ],
    }


def n_steps(config: Config, trials: Sequence[Trial], fits: dict | None = None) -> int:
    """Progress steps of :func:`run`: one per fit still to make, one per task's walks."""
    tasks = tasks_of(trials, config.tasks)
    return (0 if fits else len(tasks)) + len(tasks)


def run(config: Config, out: Path | str, progress: bool = True, **inputs: Any) -> ExperimentResult:
    """Draw Figure 4.4 and write ``figure-4.4.{png,csv,json}`` and ``figure-4.4-parameters.csv``.

    Args:
        config: the settings.
        out: output folder (created).
        progress: show a rich progress bar (ignored when an ``advance`` callback is given).
        inputs: ``trials`` (if already read), ``fits`` (per task, the pooled fits, if already
            made) and ``advance`` (an outer progress callback of :func:`n_steps` calls):
            :meth:`pmirl.navigation.simulate.SceneWalks.start`.

    Returns:
        The JSON content: ``config``, ``tasks`` (per task: the fit with the thesis's values,
        the scene shown, the human trials and the agent walks' outcomes), ``wall_time_s`` and
        ``files``.
    """
    walk = config.start(out, **inputs)
    trials, tasks, out = walk.trials, walk.tasks, walk.out
    seeds = spawn_seeds(config.seed, 1 + len(tasks))
    with _common.progress(
        n_steps(config, trials, walk.fits), "Figure 4.4", progress and walk.advance is None
    ) as bar:
        step = walk.advance or bar
        fits = config.task_fits(trials, tasks, walk.fits, seeds[0], step, "Figure 4.4")
        panels, rows, summary = [], [], {}
        for i, task in enumerate(tasks):
            step(0, description=f"Figure 4.4: task {task} walks")
            panel = _task_panel(config, trials, task, fits[task], seeds[1 + i])
            panels.append(panel)
            rows += _panel_rows(panel, config)
            summary[str(task)] = _panel_summary(panel, config)
            step()
    files = {
        "png": str(plot(panels, config.sampling, out / f"{STEM}.png", config.dpi)),
        "csv": str(write_csv(out / f"{STEM}.csv", rows, TRAJECTORY_COLUMNS)),
        "parameters_csv": str(
            write_csv(
                out / f"{STEM}-parameters.csv",
                parameter_rows({t: fits[t] for t in tasks}, config.method),
                PARAMETER_COLUMNS,
            )
        ),
        "json": str(out / f"{STEM}.json"),
    }
    content = {"sampling": config.sampling, "modules": list(MODULE_NAMES), "tasks": summary}
    return ExperimentResult(STEM, walk.finish(STEM, config, files, content), files)
