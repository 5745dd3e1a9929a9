"""Model recovery for the combination rules: can walking data tell the rules apart?

Synthetic subjects are generated under each rule of :mod:`pmirl.arbitration` with known
parameters (:data:`pmirl.navigation.arbitration_study.TRUE_PARAMETERS`: the thesis's task-4
rewards, discounts and confidence, Figure 4.4, with rule parameters under which the rule
matters). Each data set holds
``n_trials`` walks through fresh random scenes with the real rooms' statistics
(:func:`pmirl.navigation.scenes.generate_scene`: 12 targets, 12 obstacles, a curved path; 32
trials, as many as the real study has per task), walked by the rule's agent sampling its softmax
policy (:func:`pmirl.navigation.simulate.walk`). Every rule is fitted to every data set and the
winner is the simplest rule (fewest parameters) among those whose cross-validated log likelihood
over trials (:func:`pmirl.navigation.rules.cross_validate`) is within ``tie_se`` paired standard
errors of the best one (the one-standard-error rule,
:func:`pmirl.navigation.arbitration_study.parsimonious_winner`; the rules are nested, so on data
of the simpler rule the richer one ties with it up to noise). The confusion matrix holds, for each
generating rule (row), the fraction of its data sets won by each rule (column).

Parameter recovery: the generating rule's own in-sample fit against the truth, per parameter.

Outputs (``out/``): ``confusion.json`` (``rules``, ``matrix`` of fractions with rows =
generating rule, ``counts``, ``n_datasets``, and ``matrix_by_cv``: the winner by the best CV
log likelihood alone), ``confusion.png``, ``recovery.csv`` (one row per
data set and parameter: true, fitted), ``arbitration-recovery.md`` and
``arbitration-recovery.json`` (settings, every data set's CV log likelihoods and winner).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pmirl import report
from pmirl.experiments.registry import ExperimentResult
from pmirl.navigation.arbitration_study import (
    TRUE_PARAMETERS,
    RuleRecovery,
    confusion,
    dataset_unit,
    recovery_summary,
)
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.rules import RuleFits
from pmirl.navigation.synthetic import StudySize
from pmirl.parallel import map_units

STEM = "arbitration-recovery"
RECOVERY_COLUMNS = ("rule", "dataset", "parameter", "true", "fitted")


def _size() -> StudySize:
    return StudySize(n_subjects=4, n_trials=32, max_steps=400)


def _fits() -> RuleFits:
    return RuleFits(folds=4, n_starts=2, cmaes_evaluations=4000)


@dataclass
class Config:
    """Settings of the model recovery (module docstring).

    Attributes:
        n_datasets: synthetic data sets per generating rule.
        size: each data set (:class:`pmirl.navigation.synthetic.StudySize`): its walks
            (``n_trials``; the real study: 32 per task), the subject labels they are dealt to
            (``n_subjects``, for the record only) and the steps before a walk gives up.
        fits: the generating and fitted rules (``"sum"`` among them) and how they are fitted
            (:class:`pmirl.navigation.rules.RuleFits`: cross-validation folds over trials,
            L-BFGS starts, the hard schedule's CMA-ES budget).
        truth: generating parameters, ``"fitted"`` (each rule's fit on the real data) or
            ``"thesis"`` (:func:`pmirl.navigation.arbitration_study.true_theta`).
        tie_se: the winner is the simplest rule within this many paired SE of the best CV
            log likelihood (:func:`pmirl.navigation.arbitration_study.parsimonious_winner`).
        navigation: the features' and walkers' settings.
        seed: master seed (scenes, walks, folds, fits).
        dpi: resolution of the PNG.
    """

    n_datasets: int = 5
    size: StudySize = field(default_factory=_size)
    fits: RuleFits = field(default_factory=_fits)
    truth: str = "fitted"
    tie_se: float = 1.0
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    seed: int = 0
    dpi: int = 120

    def __post_init__(self) -> None:
        if "sum" not in self.fits.rules:
            raise ValueError("Config: rules must include 'sum' (every warm start begins there)")
        if self.n_datasets < 1:
            raise ValueError(f"Config: n_datasets must be >= 1, got {self.n_datasets}")
        if self.size.n_trials < self.fits.folds:
            raise ValueError(f"Config: n_trials ({self.size.n_trials}) < folds ({self.fits.folds})")

    @property
    def rules(self) -> tuple[str, ...]:
        """The generating and fitted rules (``fits.rules``)."""
        return self.fits.rules

    @property
    def recovery(self) -> RuleRecovery:
        """How the data sets are made and fitted (:class:`RuleRecovery`)."""
        size = self.size
        return RuleRecovery(
            self.fits,
            self.navigation,
            size.n_trials,
            size.n_subjects,
            size.max_steps,
            self.truth,
            self.tie_se,
        )


def plot_confusion(result: dict, path: Path, dpi: int) -> Path:
    """The confusion matrix as a heat map with the fractions written in."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    matrix = np.asarray(result["matrix"])
    rules = result["rules"]
    fig, ax = plt.subplots(figsize=(1.6 + 1.1 * len(rules), 1.2 + 1.0 * len(rules)))
    ax.imshow(matrix, vmin=0, vmax=1, cmap="Blues")
    for i in range(len(rules)):
        for j in range(len(rules)):
            ax.text(
                j,
                i,
                f"{matrix[i, j]:.2f}",
                ha="center",
                va="center",
                color="white" if matrix[i, j] > 0.6 else "black",
            )
    ax.set_xticks(range(len(rules)), rules, rotation=30, ha="right")
    ax.set_yticks(range(len(rules)), rules)
    tie = result.get("tie_se", 0.0)
    ax.set_xlabel(f"winner (simplest rule within {tie:g} paired SE of the best CV log lik.)")
    ax.set_ylabel("generating rule")
    ax.set_title(f"model recovery ({result['n_datasets'][0]} data sets per rule)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def markdown(result: dict, summary: list[dict]) -> str:
    """The confusion matrix and the parameter recovery as Markdown tables."""
    rules = result["rules"]
    table = report.markdown_table(
        [
            [r] + [report.fmt(v) for v in row]
            for r, row in zip(rules, result["matrix"], strict=True)
        ],
        ["generating \\ winner"] + rules,
    )
    recovery = report.markdown_table(
        [
            [
                s["rule"],
                s["parameter"],
                report.fmt(s["true"], 3),
                report.fmt(s["fitted_mean"], 3),
                report.fmt(s["fitted_sd"], 3),
                report.fmt(s["rmse"], 3),
            ]
            for s in summary
        ],
        ["rule", "parameter", "true", "fitted mean", "fitted SD", "RMSE"],
    )
    return f"# Model recovery of the combination rules\n\n{table}\n\n## Parameters\n\n{recovery}\n"


def run(config: Config, out: str | Path, progress: bool = True) -> ExperimentResult:
    """Run the model recovery (module docstring) and write its outputs into ``out``.

    Each data set (generating rule x index: generated, every rule cross-validated, its own rule
    fitted) is a work unit (:func:`pmirl.navigation.arbitration_study.dataset_unit`): in this
    process, or on the Dask cluster of an enclosing :func:`pmirl.parallel.cluster` block; its
    seed is the one the serial loop gave it, so the results are the same.
    """
    start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = report.spawn_seeds(config.seed, len(config.rules) * config.n_datasets)
    keys = [(rule, i) for rule in config.rules for i in range(config.n_datasets)]
    units = {key: (*key, config.recovery, int(seed)) for key, seed in zip(keys, seeds, strict=True)}
    with _progress(len(units), progress) as advance:
        done = map_units(dataset_unit, units, advance=advance)
    records = [record for record, _ in done.values()]
    rows = [row for _, recovery in done.values() for row in recovery]
    result = confusion(records, config.rules)
    result["matrix_by_cv"] = confusion(records, config.rules, "winner_by_cv")["matrix"]
    result["tie_se"] = config.tie_se
    summary_rows = recovery_summary(rows)
    files = {
        "confusion": report.write_json(out / "confusion.json", result),
        "figure": plot_confusion(result, out / "confusion.png", config.dpi),
        "csv": report.write_csv(out / "recovery.csv", rows, RECOVERY_COLUMNS),
        "markdown": out / f"{STEM}.md",
    }
    files["markdown"].write_text(markdown(result, summary_rows))
    summary = {
        "settings": report.to_jsonable(dataclasses.asdict(config)),
        "true_parameters": TRUE_PARAMETERS,
        "confusion": result,
        "datasets": records,
        "recovery": summary_rows,
        "wall_time_s": time.perf_counter() - start,
    }
    files["json"] = report.write_json(out / f"{STEM}.json", report.to_jsonable(summary))
    return ExperimentResult(STEM, summary, files)


def _progress(total: int, enabled: bool):
    return report.progress(total, "arbitration recovery: data sets", enabled)
