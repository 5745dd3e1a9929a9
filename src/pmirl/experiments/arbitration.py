"""How modules combine, compared on walking data: sum, scheduling, state-dependent weights.

For every task and every combination rule of :mod:`pmirl.arbitration` (the thesis's sum of
eq. 2.1, soft and hard scheduling, logistic state-dependent weights), the navigation model
(:func:`pmirl.navigation.fit.navigation_model` with the rule) is fitted

- ``by="pooled"``: to all subjects' decisions of the task (the thesis's Figure 4.4 fit);
- ``by="subject"``: to each subject's decisions separately (the rows sum over subjects).

Scores per task, rule and grouping:

- in-sample log likelihood (eq. 2.5), the number of fitted parameters ``k``, ``AIC = 2k - 2LL``
  and ``BIC = k ln N - 2LL`` (``N`` decisions);
- the log likelihood of held-out trials under K-fold cross-validation over whole trials
  (:func:`pmirl.navigation.evaluate.trial_folds`; per subject, that subject's trials), and its
  difference to the sum's with the paired standard error over trials
  (:func:`pmirl.population.compare.paired_difference`, ``sqrt(T var(d_t))``);
- the cross-validated angular difference between the human's and the agent's chosen action;
- the walking agent of each rule on every human scene (:func:`pmirl.navigation.simulate.agent_walks`
  with the fit of the row's grouping): targets and obstacles hit per trial, beside the humans';
- with ``loo`` (NUTS settings; needs the ``bayes`` extra), PSIS-LOO over trials of each rule's
  pooled population posterior (:func:`pmirl.navigation.arbitration_study.loo_rules`): elpd, its
  difference to the sum with the paired SE, the largest Pareto k and the count above 0.7, the
  R-hat (the hard schedule is skipped: NUTS needs a gradient; per-subject rows: None).

Fits (:mod:`pmirl.navigation.rules`): multi-start L-BFGS-B for the differentiable rules, each
also started from the sum's optimum mapped into the rule, so that the state-dependent weights
(which contain the sum) never end below it in sample; CMA-ES for the hard schedule, started from
the soft schedule's optimum.

Outputs (``out/``): ``arbitration.json`` (settings, ``rows``, the humans' hits, every fit with its
parameters, per task, grouping, subject and rule, and every walk's counts),
``arbitration.csv`` (the rows), ``arbitration.md``, ``arbitration-likelihood.png``,
``arbitration-hits.png`` and ``arbitration-scene.png``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pmirl._checks import check_choice, check_master_seed
from pmirl.arbitration import RULES
from pmirl.data.io import load_trials
from pmirl.data.trial import Trial
from pmirl.experiments.registry import ExperimentResult
from pmirl.navigation.arbitration_study import (
    BY,
    LOO_COLUMNS,
    RuleStudy,
    bayes_missing,
    hit_columns,
    human_records,
    loo_rules,
    pooled_results,
    subject_results,
    task_jobs,
)
from pmirl.navigation.decisions import NavigationConfig, decisions
from pmirl.navigation.rules import RuleFits, run_rules_job, settings_from
from pmirl.navigation.simulate import SAMPLING, trial_hits
from pmirl.parallel import map_units
from pmirl.population.data import groups_from_trials
from pmirl.population.infer import Sampler
from pmirl.report import (
    fmt,
    markdown_table,
    progress,
    spawn_seeds,
    to_jsonable,
    write_csv,
    write_json,
)

STEM = "arbitration"
ROW_COLUMNS = (
    "task",
    "rule",
    "by",
    "n_decisions",
    "n_trials",
    "n_parameters",
    "log_likelihood",
    "aic",
    "bic",
    "cv_log_likelihood",
    "cv_log_likelihood_vs_sum",
    "cv_log_likelihood_se_vs_sum",
    "cv_angular_difference_deg",
    "angular_difference_deg",
    "targets_hit_per_trial",
    "obstacles_hit_per_trial",
    "reached_end_share",
    *LOO_COLUMNS,
)
RULE_COLORS = {
    "human": "black",
    "sum": "tab:green",
    "schedule": "tab:blue",
    "schedule-hard": "tab:purple",
    "state-weights": "tab:orange",
}


@dataclass
class Config:
    """Settings of the arbitration comparison (module docstring).

    Attributes:
        data: a folder (or file) readable by :func:`pmirl.data.io.read_trials`.
        tasks / subjects: what to read (None: all).
        drop_first / drop_last: cut-offs (None: the readers' defaults).
        navigation: the decisions' and walkers' feature settings.
        fits: the combination rules to compare and how they are fitted
            (:class:`pmirl.navigation.rules.RuleFits`: cross-validation folds over trials, per
            subject at most its trial count; L-BFGS starts besides the warm start; the hard
            schedule's CMA-ES budget). ``"sum"`` is always added: it is the reference.
        by: groupings, a subset of :data:`BY`.
        subject_cv: cross-validate the per-subject fits too (each subject over its own trials).
        walks_per_trial: walks per human trial and rule (softmax sampling; greedy: 1).
        sampling: the agents' action choice, ``"softmax"`` or ``"greedy"``.
        max_steps_factor: a walk stops after this many times the human's steps.
        loo: the NUTS settings of PSIS-LOO of each rule's pooled posterior
            (:class:`pmirl.population.infer.Sampler`; ``pmirl reproduce arbitration --loo``:
            2 chains of 300 warmup steps and 300 draws); None (default): no LOO (it is slow).
            Its chains are seeded by ``seed``: the master seed replaces ``loo.seed`` (a different
            ``loo.seed`` is refused).
        seed: master seed (folds, fits, walks, NUTS).
        dpi: resolution of the PNGs.
    """

    data: Path
    tasks: tuple[int, ...] | None = None
    subjects: tuple[str, ...] | None = None
    drop_first: int | None = None
    drop_last: int | None = None
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    fits: RuleFits = field(default_factory=RuleFits)
    by: tuple[str, ...] = BY
    subject_cv: bool = True
    walks_per_trial: int = 2
    sampling: str = "softmax"
    max_steps_factor: float = 2.0
    loo: Sampler | None = None
    seed: int = 0
    dpi: int = 120

    def __post_init__(self) -> None:
        self.data = Path(self.data)
        if "sum" not in self.fits.rules:
            self.fits = dataclasses.replace(self.fits, rules=("sum", *self.fits.rules))
        bad = [b for b in self.by if b not in BY]
        if bad or not self.by:
            raise ValueError(f"Config: by must be a non-empty subset of {BY}, got {self.by}")
        self.by = tuple(self.by)
        check_choice("sampling", self.sampling, SAMPLING, "Config")
        if self.walks_per_trial < 0:
            raise ValueError(f"Config: walks_per_trial must be >= 0, got {self.walks_per_trial}")
        if self.loo is not None:
            if bayes_missing():
                raise ValueError(f"Config: loo needs NumPyro and ArviZ: {bayes_missing()}")
            check_master_seed("loo.seed", self.loo.seed, Sampler().seed, self.seed, "Config")
            self.loo = dataclasses.replace(self.loo, seed=self.seed)

    @property
    def rules(self) -> tuple[str, ...]:
        """The compared rules (``fits.rules``, the sum among them)."""
        return self.fits.rules

    @property
    def study(self) -> RuleStudy:
        """How the rules are fitted and compared (:class:`RuleStudy`)."""
        return settings_from(RuleStudy, self)


# ----- figures and tables ------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_likelihood(rows: list[dict], path: Path, dpi: int) -> Path:
    """Cross-validated log likelihood of each rule minus the sum's, +-1 paired SE, by task."""
    plt = _pyplot()
    tasks = sorted({r["task"] for r in rows})
    rules = [r for r in RULES if r != "sum" and any(x["rule"] == r for x in rows)]
    fig, ax = plt.subplots(figsize=(3.6 + 1.6 * len(tasks), 3.6))
    width = 0.8 / max(len(rules), 1)
    for j, rule in enumerate(rules):
        for by, marker in (("pooled", "o"), ("subject", "s")):
            mine = [r for r in rows if r["rule"] == rule and r["by"] == by]
            x = [tasks.index(r["task"]) + (j - (len(rules) - 1) / 2) * width for r in mine]
            y = [r["cv_log_likelihood_vs_sum"] for r in mine]
            e = [r["cv_log_likelihood_se_vs_sum"] for r in mine]
            offset = 0.08 * width if by == "subject" else -0.08 * width
            ax.errorbar(
                np.add(x, offset),
                y,
                yerr=e,
                fmt=marker,
                color=RULE_COLORS[rule],
                mfc="white" if by == "subject" else RULE_COLORS[rule],
                capsize=2,
                label=f"{rule} ({by})",
            )
    ax.axhline(0.0, color="0.5", lw=1)
    ax.set_xticks(range(len(tasks)), [f"task {t}" for t in tasks])
    ax.set_ylabel("CV log likelihood - sum's")
    ax.set_title("CV log likelihood vs the sum, +-1 paired SE", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_hits(rows: list[dict], human: dict, path: Path, dpi: int) -> Path:
    """Targets and obstacles hit per trial: each rule's agent (pooled fit) against the humans."""
    plt = _pyplot()
    tasks = sorted({r["task"] for r in rows})
    walkers = ["human"] + [r for r in RULES if any(x["rule"] == r for x in rows)]
    fig, axes = plt.subplots(1, 2, figsize=(2.5 + 2.2 * len(tasks), 3.4))
    width = 0.8 / len(walkers)
    for ax, measure in zip(axes, ("targets_hit", "obstacles_hit"), strict=True):
        for j, walker in enumerate(walkers):
            y = [
                human[t][f"{measure}_per_trial"]
                if walker == "human"
                else next(
                    (
                        r[f"{measure}_per_trial"]
                        for r in rows
                        if r["task"] == t and r["rule"] == walker and r["by"] == "pooled"
                    ),
                    np.nan,
                )
                for t in tasks
            ]
            x = np.arange(len(tasks)) + (j - (len(walkers) - 1) / 2) * width
            ax.bar(x, y, width, color=RULE_COLORS[walker], label=walker)
        ax.set_xticks(range(len(tasks)), [f"task {t}" for t in tasks])
        ax.set_title(measure.replace("_", " ") + " per trial")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_scene(human: Trial, walks: dict[str, Trial], path: Path, dpi: int) -> Path:
    """One human scene walked by each rule's agent (pooled fit), beside the human."""
    from pmirl.navigation.scenes import scene_from_trial

    plt = _pyplot()
    scene = scene_from_trial(human)
    fig, ax = plt.subplots(figsize=(5.2, 5.2))
    ax.plot(*scene.path.T, color="0.7", lw=5, alpha=0.6, solid_capstyle="round")
    if len(scene.targets):
        ax.scatter(*scene.targets.T, s=60, color="tab:blue", edgecolor="navy", label="targets")
    if len(scene.obstacles):
        ax.scatter(*scene.obstacles.T, s=60, color="tab:red", marker="s", label="obstacles")
    ax.plot(*human.position.T, color="black", lw=2, label="human")
    for rule, trial in walks.items():
        hits = trial_hits(trial)
        ax.plot(
            *trial.position.T,
            color=RULE_COLORS[rule],
            lw=1.5,
            label=f"{rule} ({hits['targets_hit']} targets, {hits['obstacles_hit']} obstacles)",
        )
    ax.set_aspect("equal")
    ax.set_title(f"task {human.task}, {human.subject} trial {human.trial}", fontsize=9)
    ax.legend(fontsize=6, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _loo_cells(r: dict) -> list[str]:
    """The PSIS-LOO cells of a row (empty where not computed)."""
    if r.get("loo_elpd") is None:
        return ["", "", ""]
    return [
        f"{fmt(r['loo_elpd'], 1)} ({fmt(r['loo_elpd_se'], 1)})",
        f"{fmt(r['loo_elpd_vs_sum'], 1)} ({fmt(r['loo_elpd_se_vs_sum'], 1)})",
        f"{fmt(r['loo_pareto_k_max'], 2)} ({r['loo_pareto_k_over_0_7']})",
    ]


def markdown(rows: list[dict], human: dict) -> str:
    """The rows as a Markdown table, with the humans' hits per task."""
    header = [
        "task",
        "rule",
        "by",
        "k",
        "LL",
        "AIC",
        "BIC",
        "CV LL",
        "CV LL - sum (SE)",
        "CV angle",
        "targets/trial",
        "obstacles/trial",
        "LOO elpd (SE)",
        "LOO - sum (SE)",
        "max k (> 0.7)",
    ]
    body = [
        [
            r["task"],
            r["rule"],
            r["by"],
            r["n_parameters"],
            fmt(r["log_likelihood"], 1),
            fmt(r["aic"], 1),
            fmt(r["bic"], 1),
            fmt(r["cv_log_likelihood"], 1),
            f"{fmt(r['cv_log_likelihood_vs_sum'], 1)} ({fmt(r['cv_log_likelihood_se_vs_sum'], 1)})",
            fmt(r["cv_angular_difference_deg"], 1),
            fmt(r["targets_hit_per_trial"]),
            fmt(r["obstacles_hit_per_trial"]),
            *_loo_cells(r),
        ]
        for r in rows
    ]
    body += [
        [
            t,
            "human",
            "",
            "",
            "",
            "",
            "",
            "",
            "",
            "",
            fmt(h["targets_hit_per_trial"]),
            fmt(h["obstacles_hit_per_trial"]),
            "",
            "",
            "",
        ]
        for t, h in sorted(human.items())
    ]
    return "# How modules combine: rules compared\n\n" + markdown_table(body, header) + "\n"


# ----- the experiment ----------------------------------------------------------------------------


def _scene_walks(walks: list[dict], task: int) -> tuple[Trial, dict[str, Trial]]:
    """The first human trial of ``task`` and the first pooled walk of each rule through it."""
    mine = [w for w in walks if w["task"] == task and w["by"] in ("pooled", "human")]
    human = next(w for w in mine if w["by"] == "human")
    key = (human["subject"], human["trial"])
    shown = {
        w["rule"]: w["_trial"]
        for w in mine
        if w["by"] == "pooled" and w["walk"] == 0 and (w["subject"], w["trial"]) == key
    }
    return human["_trial"], shown


def run(config: Config, out: str | Path, progress: bool = True) -> ExperimentResult:
    """Run the comparison (module docstring) and write its outputs into ``out``.

    Every rule-set fit (per task: pooled, each cross-validation fold, each subject and its
    folds) is a work unit (:func:`_fit_all`): in this process, or on the Dask cluster of an
    enclosing :func:`pmirl.parallel.cluster` block, with the same results; the walks and LOO
    run here.

    Returns:
        The result; its summary (the JSON content): ``settings``, ``rows``
        (:data:`ROW_COLUMNS`), ``humans`` (hits per task), ``fits`` (every fit's parameters, per
        task, grouping, subject and rule), ``walks``, ``files``, ``wall_time_s``.
    """
    start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    trials, report = load_trials(
        config.data, config.subjects, config.tasks, config.drop_first, config.drop_last
    )
    tasks = sorted({t.task for t in trials})
    humans = {task: [t for t in trials if t.task == task] for task in tasks}
    data = {task: decisions(humans[task], config.navigation)[0] for task in tasks}
    seeds = dict(zip(tasks, spawn_seeds(config.seed, len(tasks)), strict=True))
    done = _fit_all(config, data, seeds, progress)
    rows, fits, walks, human = [], [], [], {}
    for task in tasks:
        mine = human_records(task, humans[task])
        human[task] = hit_columns(mine)
        walks += mine
        for by, runner in (("pooled", pooled_results), ("subject", subject_results)):
            if by in config.by:
                r, f, w = runner(
                    task, humans[task], data[task], config.study, seeds[task], done[task]
                )
                rows, fits, walks = rows + r, fits + f, walks + w
        _add_loo(config, rows, task, humans[task], data[task])
    files = _write(config, out, rows, human, fits, walks)
    summary = {
        "settings": {**to_jsonable(dataclasses.asdict(config)), "read": report.to_dict()},
        "rows": rows,
        "humans": human,
        "fits": fits,
        "walks": [{k: v for k, v in w.items() if k != "_trial"} for w in walks],
        "files": {k: str(v) for k, v in files.items()},
        "wall_time_s": time.perf_counter() - start,
    }
    files["json"] = write_json(out / f"{STEM}.json", to_jsonable(summary))
    summary["files"]["json"] = str(files["json"])
    return ExperimentResult("arbitration", summary, files)


def _add_loo(config: Config, rows: list[dict], task: int, humans, data) -> None:
    """Fill the task's rows' :data:`LOO_COLUMNS` (pooled rows with ``config.loo``; else None)."""
    mine = [r for r in rows if r["task"] == task]
    loo = {}
    if config.loo is not None and "pooled" in config.by:
        loo = loo_rules(data.demos, groups_from_trials(humans), config.rules, config.loo)
    for r in mine:
        r.update(loo.get(r["rule"], {}) if r["by"] == "pooled" else {})
        for column in LOO_COLUMNS:
            r.setdefault(column, None)


def _fit_all(config: Config, data: dict, seeds: dict, enabled: bool) -> dict:
    """Every task's fits (:func:`pmirl.navigation.arbitration_study.task_jobs`) as work units of
    one :func:`pmirl.parallel.map_units` call (in this process, or on the Dask cluster of an
    enclosing :func:`pmirl.parallel.cluster` block), by task."""
    jobs = {
        (task, *key): job
        for task in data
        for key, job in task_jobs(data[task], config.study, seeds[task], config.by).items()
    }
    with progress(len(jobs), "arbitration rules: fits", enabled) as advance:
        done = map_units(run_rules_job, jobs, advance=advance)
    return {task: {k[1:]: v for k, v in done.items() if k[0] == task} for task in data}


def _write(config: Config, out: Path, rows, human, fits, walks) -> dict[str, Path]:
    """CSV, Markdown and the three figures."""
    files = {
        "csv": write_csv(out / f"{STEM}.csv", rows, ROW_COLUMNS),
        "markdown": out / f"{STEM}.md",
        "likelihood_figure": plot_likelihood(rows, out / f"{STEM}-likelihood.png", config.dpi),
    }
    files["markdown"].write_text(markdown(rows, human))
    if "pooled" in config.by:
        files["hits_figure"] = plot_hits(rows, human, out / f"{STEM}-hits.png", config.dpi)
        shown_human, shown = _scene_walks(walks, max(human))
        files["scene_figure"] = plot_scene(
            shown_human, shown, out / f"{STEM}-scene.png", config.dpi
        )
    return files
