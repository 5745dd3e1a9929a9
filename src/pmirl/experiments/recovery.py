"""Parameter recovery on synthetic subjects: does the fit find the parameters that made the data?

Synthetic subjects (:class:`pmirl.navigation.simulate.SyntheticSubject`) have known normalised
rewards ("weights", absolute values summing to 1), discounts and confidence eta per task,
scattered around the thesis's Figure 4.4 estimates (:meth:`SyntheticSubject.draw`). Each subject
walks ``size.n_trials`` fresh scenes per task
(:meth:`pmirl.navigation.synthetic.StudySize.simulate`); the navigation model
(:func:`pmirl.navigation.fit.navigation_model`, eta estimated through scaled rewards,
``eta_max`` = 1000) is fitted per subject and task (multi-start L-BFGS by default), and the
recovered weights, discounts and eta are compared with the truth:

- **error**: ``|estimate - truth|`` for weights and discounts; ``|log(estimate / truth)|`` for
  eta. Reported per task and parameter as the mean absolute error (MAE) and the bias.
- **coverage**: the share of fits whose 95% interval contains the truth. Intervals are Wald
  intervals from the observed information ``-H`` (the Hessian of eq. 2.5 at the fit, by
  autodiff), through the delta method for the derived quantities: the weights
  ``w = u / sum |u|`` (a smooth map of the scaled rewards ``u`` away from ``u = 0``, Jacobian
  ``dw_m/du_k = delta_mk / S - u_m sign(u_k) / S**2``), eta ``= sum |u|`` (interval on the log
  scale) and the discounts directly; clipped to ``[-1, 1]`` and ``[0, 1]``. Directions of the
  parameter space that the information does not determine (eigenvalues ``<= 1e-10`` times the
  largest) give an infinite standard error to every quantity that loads on them, i.e. the whole
  range. Close to 95% coverage means the intervals are honest; far below means they are too
  narrow (a Wald interval assumes a locally quadratic log likelihood, which a ridge or a bound
  breaks).

**Identification** (reported, not hidden): the discount of a module whose reward is about zero
does not change the policy at all (task 1's target and obstacle, task 2's target: flagged
"not identified (reward ~ 0)"); a module whose discount is near 1 has nearly the same Q for
every action; and the path module's object is always about ``lookahead_m`` ahead, so its
distances after the 7 actions span a narrow range in which ``u * gamma ** d`` is nearly
linear: its reward (and with it eta and every weight) trades off against its discount along a
ridge of the likelihood. Parameters whose median interval is wider than ``wide_interval``
are flagged "weak (wide intervals)".

Outputs (``out/``): ``recovery.md`` (the table and notes), ``recovery.csv`` (one row per task
and parameter), ``recovery-fits.csv`` (one row per fit and parameter), ``recovery.json``
(everything) and ``recovery.png`` (true against recovered, one panel per parameter).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pmirl import report as _common
from pmirl.experiments.registry import ExperimentResult
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.fit import (
    DISCOUNT_NAMES,
    WEIGHT_NAMES,
    navigation_model,
)
from pmirl.navigation.recovery import (
    RecoverySettings,
    overall_coverage,
    recover,
    summarize,
    truth_values,
)
from pmirl.navigation.simulate import THESIS_PARAMETERS
from pmirl.navigation.synthetic import StudySize, SubjectSpread
from pmirl.report import cells, fmt, markdown_table, spawn_seeds, write_csv, write_json

STEM = "recovery"
WEIGHTS, DISCOUNTS = WEIGHT_NAMES, DISCOUNT_NAMES

SUMMARY_COLUMNS = (
    "task",
    "parameter",
    "n_fits",
    "truth_mean",
    "estimate_mean",
    "mae",
    "bias",
    "coverage",
    "median_width",
    "n_whole_range",
    "n_at_bound",
    "identification",
)
FIT_COLUMNS = (
    "subject",
    "task",
    "parameter",
    "truth",
    "estimate",
    "error",
    "low",
    "high",
    "width",
    "covered",
    "se",
    "at_bound",
    "n_decisions",
    "log_likelihood",
    "converged",
)


@dataclass
class Config(RecoverySettings):
    """Settings of the recovery study.

    Attributes:
        tasks: the tasks simulated and fitted (1-4, the thesis's).
        size: the synthetic study (:class:`pmirl.navigation.synthetic.StudySize`): subjects
            (each fitted separately per task), trials per subject and task (the thesis: 8) and
            the step limit of a walk.
        seed: seed of the study (subjects, scenes, walks) and of the fits.
        spread: between-subject spread of rewards, discounts and log eta around the thesis's
            Figure 4.4 values (:class:`pmirl.navigation.synthetic.SubjectSpread`).
        eta_max: bound of eta in the fitted model (its rewards are bounded by +-eta_max); the
            walkers' eta is 50-120, so the model's default 100 is too small.
        discount_bounds: bounds of the fitted discounts. Default [0, 1], not the thesis's
            [0.1, 0.9] (:func:`pmirl.navigation.fit.navigation_model`'s default): the true
            discounts scatter in [0.05, 0.95] (thesis values 0.1 and 0.9 plus jitter), and a
            truth outside the bounds could never be covered.
        method / n_starts / level / wide_interval / zero_reward: as
            :class:`pmirl.navigation.recovery.RecoverySettings`.
        navigation: how walks become decisions (the walker and the fit use the same).
        dpi: PNG resolution.
    """

    tasks: tuple[int, ...] = (1, 2, 3, 4)
    size: StudySize = field(default_factory=StudySize)
    seed: int = 0
    spread: SubjectSpread = field(default_factory=SubjectSpread)
    eta_max: float = 1000.0
    discount_bounds: tuple[float, float] = (0.0, 1.0)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    dpi: int = 120

    def __post_init__(self) -> None:
        super().__post_init__()
        self.tasks = tuple(int(t) for t in self.tasks)
        unknown = [t for t in self.tasks if t not in THESIS_PARAMETERS]
        if not self.tasks or unknown:
            raise ValueError(
                f"Config: tasks must be among {sorted(THESIS_PARAMETERS)}, got {self.tasks}"
            )
        if len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"Config: tasks repeat: {self.tasks}")
        self.discount_bounds = tuple(float(b) for b in self.discount_bounds)
        lo, hi = self.discount_bounds
        if not 0.0 <= lo < hi <= 1.0:
            raise ValueError(
                f"Config: discount_bounds must satisfy 0 <= low < high <= 1, got "
                f"{self.discount_bounds}"
            )
        if not self.eta_max > 0:
            raise ValueError(f"Config: eta_max must be positive, got {self.eta_max}")


# ----- plot and report -------------------------------------------------------------------------


def plot(rows: list[dict], config: Config, path: Path) -> Path:
    """True against recovered values, one panel per parameter, colour by task, 95% bars."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 6.4))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 4)
    panels = list(WEIGHTS) + ["eta"] + list(DISCOUNTS)
    slots = [axes[0, 0], axes[0, 1], axes[0, 2], axes[0, 3], axes[1, 0], axes[1, 1], axes[1, 2]]
    for ax, parameter in zip(slots, panels, strict=True):
        for task in config.tasks:
            mine = [r for r in rows if r["parameter"] == parameter and r["task"] == task]
            if not mine:
                continue
            x = np.array([r["truth"] for r in mine])
            y = np.array([r["estimate"] for r in mine])
            lo = np.array([r["low"] for r in mine])
            hi = np.array([r["high"] for r in mine])
            ax.errorbar(
                x,
                y,
                yerr=[np.maximum(y - lo, 0), np.maximum(hi - y, 0)],
                fmt="o",
                ms=4,
                lw=0.7,
                capsize=0,
                alpha=0.8,
                color=f"C{task - 1}",
                label=f"task {task}",
            )
        if parameter == "eta":
            ax.set_xscale("log")
            ax.set_yscale("log")
            lims = [20.0, config.eta_max * 3]
        elif parameter.endswith(".weight"):
            lims = [-1.02, 1.02]
        else:
            lims = [-0.02, 1.02]
        ax.plot(lims, lims, color="0.5", lw=0.8, ls="--")
        ax.set_xlim(lims if parameter != "eta" else [20.0, 300.0])
        ax.set_ylim(lims)
        if parameter == "eta":
            from matplotlib.ticker import NullFormatter

            ax.set_xticks([30, 50, 100, 200])
            ax.set_xticklabels(["30", "50", "100", "200"])
            ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(parameter, fontsize=10)
        ax.set_xlabel("true", fontsize=8)
        ax.set_ylabel("recovered", fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(True, alpha=0.3)
    handles, labels = slots[0].get_legend_handles_labels()
    axes[1, 3].axis("off")
    axes[1, 3].legend(
        handles,
        labels,
        loc="center",
        fontsize=9,
        title=f"{config.size.n_subjects} subjects x {config.size.n_trials} trials per task",
    )
    fig.suptitle(
        f"Parameter recovery: per-subject fits; bars are {config.level:.0%} Wald "
        "(delta-method) intervals, clipped to the range",
        fontsize=11,
    )
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=config.dpi)
    return path


def _markdown(config: Config, summary: list[dict], timings: dict, fits: list[dict]) -> str:
    table = markdown_table(
        [
            [
                str(r["task"]),
                r["parameter"],
                *cells(r, 3, "truth_mean", "estimate_mean", "mae", "bias"),
                fmt(r["coverage"], 2),
                fmt(r["median_width"], 3),
                f"{r['n_whole_range']}/{r['n_fits']}",
                f"{r['n_at_bound']}/{r['n_fits']}",
                r["identification"],
            ]
            for r in summary
        ],
        [
            "task",
            "parameter",
            "truth (mean)",
            "recovered (mean)",
            "MAE",
            "bias",
            f"coverage ({config.level:.0%})",
            "median width",
            "whole range",
            "at bound",
            "identification",
        ],
    )
    at_bounds = {}
    for f in fits:
        for name in f["at_bounds"]:
            at_bounds.setdefault(f["task"], {}).setdefault(name, 0)
            at_bounds[f["task"]][name] += 1
    bounds_text = (
        "; ".join(
            f"task {t}: " + ", ".join(f"{n} x{c}" for n, c in sorted(v.items()))
            for t, v in sorted(at_bounds.items())
        )
        or "none"
    )
    overall = overall_coverage(summary)
    overall_text = "; ".join(
        f"{flag}: {v['covered']}/{v['n']} = {fmt(v['coverage'], 2)}" for flag, v in overall.items()
    )
    return (
        "# Parameter recovery on synthetic subjects\n\n"
        f"{config.size.n_subjects} synthetic subjects around the thesis's Figure 4.4 parameters "
        f"(jitter: rewards {config.spread.reward}, discounts {config.spread.discount}, "
        f"log eta {config.spread.eta}), {config.size.n_trials} trials per task, "
        f"seed {config.seed}; "
        f"fit per subject and task: {config.method}, eta estimated (eta_max "
        f"{config.eta_max:g}), discounts in [{config.discount_bounds[0]:g}, "
        f"{config.discount_bounds[1]:g}].\n\n"
        "Error: |recovered - true| (eta: |log(recovered / true)|, bias in log units). "
        f"Intervals: {config.level:.0%} Wald intervals from the observed information "
        "(Hessian of eq. 2.5), delta method for the weights w = u / sum|u| and for eta = "
        'sum|u| (log scale), clipped to the range; "whole range" counts fits where the '
        "information matrix is singular along a direction the quantity loads on. Width of "
        "eta's interval: log(high / low).\n\n"
        f"{table}\n\n"
        f"Coverage pooled over tasks and parameters, by identification flag: {overall_text}."
        "\n\n"
        f"Parameters at a bound of the fit: {bounds_text}.\n\n"
        "Identification: the discount of a module with reward ~ 0 does not affect the policy "
        "(not identified); the path object is always about one lookahead ahead, so the path "
        "reward trades off against the path discount (and with it eta and all weights) along "
        "a ridge; a module with discount near 1 has nearly the same Q for every action. "
        "Coverage far below the nominal level means the Wald intervals are too narrow there.\n\n"
        f"Wall time: simulate {timings['simulate_s']:.1f} s, fit {timings['fit_s']:.1f} s, "
        f"total {timings['total_s']:.1f} s.\n"
    )


# ----- the experiment --------------------------------------------------------------------------


def _simulate(config: Config) -> tuple[list, dict]:
    return config.size.simulate(config.tasks, config.seed, config.navigation, config.spread)


def _fit_all(config: Config, trials, truth: dict, progress: bool) -> tuple[list, list]:
    """Fit every subject and task; the per-parameter rows and the per-fit entries."""
    model = navigation_model(
        estimate_eta=True, eta_max=config.eta_max, discount_bounds=config.discount_bounds
    )
    keys = [(s, t) for s in truth["subjects"] for t in config.tasks]
    units = {
        (subject, task): (
            [t for t in trials if t.subject == subject and t.task == task],
            truth_values(truth["subjects"][subject][str(task)]),
            seed,
        )
        for (subject, task), seed in zip(keys, spawn_seeds(config.seed, len(keys)), strict=True)
    }
    rows: list[dict] = []
    fits: list[dict] = []
    with _common.progress(len(keys), "recovery fits", progress) as advance:
        done = recover(units, config.navigation, model, config, advance)
    for (subject, task), res in done.items():
        key = {"subject": subject, "task": task}
        fits.append({**key, **res["fit"], "excluded": res["excluded"]})
        rows += [{**key, **r} for r in res["rows"]]
    return rows, fits


def run(config: Config | None, out: Path | str, progress: bool = True) -> ExperimentResult:
    """Simulate the study, fit every subject and task, write ``recovery.{md,csv,json,png}``.

    Args:
        config: the settings (None: the defaults).
        out: output folder (created).
        progress: show a progress bar.

    Returns:
        The JSON content: ``config``, ``truth`` (the simulated study's truth), ``fits`` (per
        subject and task), ``rows`` (per fit and parameter), ``summary`` (per task and
        parameter, :data:`SUMMARY_COLUMNS`), ``timings`` and ``files``.
    """
    config = config or Config()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    trials, truth = _simulate(config)
    simulated = time.perf_counter()
    rows, fits = _fit_all(config, trials, truth, progress)
    fitted = time.perf_counter()
    summary = summarize(rows, config)
    timings = {"simulate_s": simulated - start, "fit_s": fitted - simulated}
    files = {
        "png": str(plot(rows, config, out / f"{STEM}.png")),
        "csv": str(write_csv(out / f"{STEM}.csv", summary, SUMMARY_COLUMNS)),
        "fits_csv": str(write_csv(out / f"{STEM}-fits.csv", rows, FIT_COLUMNS)),
        "json": str(out / f"{STEM}.json"),
        "md": str(out / f"{STEM}.md"),
    }
    timings["total_s"] = time.perf_counter() - start
    (out / f"{STEM}.md").write_text(_markdown(config, summary, timings, fits))
    result = {
        "experiment": "recovery",
        "config": asdict(config),
        "interval_method": (
            f"Wald {config.level:.0%} from the observed information, delta method for weights "
            "and eta (log scale), clipped to the range"
        ),
        "truth": {k: v for k, v in truth.items() if k != "trials"},
        "fits": fits,
        "rows": rows,
        "summary": summary,
        "overall_coverage": overall_coverage(summary),
        "timings": timings,
        "wall_time_s": timings["total_s"],
        "files": files,
    }
    write_json(out / f"{STEM}.json", result)
    return ExperimentResult(STEM, result, files)
