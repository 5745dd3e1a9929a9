"""Thesis Figure 4.7: weights and discounts per subject in task 4, within and between subjects.

Every trial of the task is fitted on its own (about 100 decisions each) with the navigation
model (:func:`pmirl.navigation.fit.navigation_model`: target, obstacle, path; eta estimated
through scaled rewards with ``eta_max`` = 1000, since on ~100 decisions eta often exceeds 100;
discounts in the thesis's [0.1, 0.9] by default; multi-start L-BFGS). Per subject the figure
shows, for each module, the mean over trials of the weight (normalised reward, ``|w|`` summing
to 1; left panel) and of the discount (right panel), with the 95% Student-t interval of the
mean over trials (*within-subject consistency*: the thesis's error bars), the per-trial
estimates as dots, and the subject's own fit on all of its trials of the task as a black
diamond (with a Wald/delta-method interval, :func:`pmirl.fitting.intervals.derived_intervals`,
in the CSV and JSON).

*Between-subject comparison*, per parameter: the Kruskal-Wallis test across subjects of the
per-trial estimates (primary: the per-trial estimates are bounded and skewed, e.g. piled at a
discount bound), the one-way ANOVA for comparison, and the spread (standard deviation and
range) of the subject means.

Fits are counted honestly: trials with fewer than ``min_decisions`` decisions are skipped,
fits that did not converge, and fits with parameters at a bound (a reward at ``+-eta_max``:
eta saturated, near-deterministic choices; a discount at a bound) are counted in the summary.
They are kept in the means (set ``exclude_at_bounds`` to leave out trials with a reward at its
bound).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pmirl import report as _common
from pmirl.data.io import load_trials as _load_trials
from pmirl.data.trial import Trial
from pmirl.experiments.registry import ExperimentResult
from pmirl.fitting.intervals import fit_intervals
from pmirl.navigation.decisions import NavigationConfig, decisions
from pmirl.navigation.fit import DISCOUNT_NAMES as DISCOUNTS
from pmirl.navigation.fit import (
    MODULE_NAMES,
    ScaledFit,
    fit_decisions_many,
)
from pmirl.navigation.fit import WEIGHT_NAMES as WEIGHTS
from pmirl.navigation.scenes import subject_key
from pmirl.parallel import map_units
from pmirl.report import cells, fmt, markdown_table, spawn_seeds, write_csv, write_json
from pmirl.stats import between_subjects, mean_interval

STEM = "figure-4.7"
PARAMETERS = WEIGHTS + DISCOUNTS
TRIAL_COLUMNS = (
    "subject",
    "trial",
    "n_decisions",
    *PARAMETERS,
    "eta",
    "log_likelihood",
    "converged",
    "reward_at_bound",
    "at_bounds",
)
SUMMARY_COLUMNS = (
    "subject",
    "parameter",
    "n_trials",
    "mean",
    "sd",
    "low",
    "high",
    "median",
    "min",
    "max",
    "subject_fit",
    "subject_fit_low",
    "subject_fit_high",
)
BETWEEN_COLUMNS = (
    "parameter",
    "n_subjects",
    "kruskal_h",
    "kruskal_p",
    "anova_f",
    "anova_p",
    "sd_of_subject_means",
    "range_of_subject_means",
)


@dataclass
class Config(ScaledFit):
    """Settings of the Figure 4.7 reproduction (module docstring).

    Attributes (the fit's, :class:`pmirl.navigation.fit.ScaledFit`, among them):
        data: the data folder (:func:`pmirl.data.io.read_trials`); required unless trials are
            passed to :func:`run`.
        task: the task (the thesis: 4, all modules active).
        subjects: subjects to include (None: all).
        eta_max: bound of the scaled rewards (eta on the normalised scale up to this per module).
        discount_bounds: bounds of the discounts (default the thesis's [0.1, 0.9]).
        method / n_starts / seed: optimizer (L-BFGS starts) and the seed of the per-fit seeds.
        level: coverage of the intervals over trials.
        min_decisions: trials with fewer decisions are not fitted (counted).
        exclude_at_bounds: leave trials with a reward at its bound out of the means.
        subject_fits: also fit each subject on all its trials of the task.
        navigation: how trajectories become decisions.
        drop_first / drop_last: samples cut from each trial (None: the format's default).
        dpi: PNG resolution.
    """

    data: str | Path | None = None
    task: int = 4
    subjects: tuple[str, ...] | None = None
    seed: int = 0
    level: float = 0.95
    min_decisions: int = 20
    exclude_at_bounds: bool = False
    subject_fits: bool = True
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    drop_first: int | None = None
    drop_last: int | None = None
    dpi: int = 120

    def __post_init__(self) -> None:
        super().__post_init__()
        self.task = int(self.task)
        if self.subjects is not None:
            self.subjects = tuple(str(s) for s in self.subjects)
            if not self.subjects:
                raise ValueError("Config: subjects is empty (None selects every subject)")
        if not 0.0 < self.level < 1.0:
            raise ValueError(f"Config: level must lie in (0, 1), got {self.level}")
        if self.min_decisions < 1:
            raise ValueError("Config: min_decisions must be >= 1")


# ----- fits ------------------------------------------------------------------------------------


def trial_row(result) -> dict:
    """One trial's fit as a row: weights, discounts, eta, log likelihood and the bounds hit."""
    weights, discounts = result.normalized_rewards, result.discounts
    at = result.at_bounds()
    row = {f"{m}.weight": float(weights[k]) for k, m in enumerate(MODULE_NAMES)}
    row.update({f"{m}.discount": float(discounts[k]) for k, m in enumerate(MODULE_NAMES)})
    finite = np.isfinite(result.log_likelihood) and np.isfinite(result.params).all()
    row.update(
        {
            "n_decisions": result.n_decisions,
            "eta": result.eta,
            "log_likelihood": result.log_likelihood,
            "converged": bool(result.converged and finite),
            "reward_at_bound": any(n.endswith(".reward") for n in at),
            "at_bounds": ";".join(at),
        }
    )
    return row


def subject_entry(result, data, config: Config) -> dict:
    """A subject's fit on all its decisions of the task, with delta-method intervals."""
    intervals = fit_intervals(result, data.demos, config.level)
    return {
        "n_decisions": result.n_decisions,
        "log_likelihood": result.log_likelihood,
        "at_bounds": result.at_bounds(),
        "converged": result.converged,
        "intervals": intervals,
    }


def fit_blocks(datas: list, config: Config, seeds: list[int]) -> list:
    """The fits of ``datas`` (decisions), all at once (:func:`fit_decisions_many`; each
    seeded by its own seed, so the blocks a study is cut into do not change them)."""
    return fit_decisions_many(datas, config.model(), [config.fit_settings(s) for s in seeds])


def summarize(trial_rows: list[dict], subject_fits: dict, config: Config) -> list[dict]:
    """Per subject and parameter: mean, sd, t-interval, median, range, the subject's own fit."""
    out = []
    for subject in _subjects(trial_rows):
        mine = [r for r in trial_rows if r["subject"] == subject and _kept(r, config)]
        if not mine:
            continue
        for parameter in PARAMETERS:
            v = np.array([r[parameter] for r in mine], dtype=float)
            mean, sd, lo, hi = mean_interval(v, config.level)
            fit = subject_fits.get(subject, {}).get("intervals", {}).get(parameter, {})
            out.append(
                {
                    "subject": subject,
                    "parameter": parameter,
                    "n_trials": int(v.size),
                    "mean": mean,
                    "sd": sd,
                    "low": lo,
                    "high": hi,
                    "median": float(np.median(v)),
                    "min": float(v.min()),
                    "max": float(v.max()),
                    "subject_fit": fit.get("estimate"),
                    "subject_fit_low": fit.get("low"),
                    "subject_fit_high": fit.get("high"),
                }
            )
    return out


def _kept(row: dict, config: Config) -> bool:
    return row["converged"] and not (config.exclude_at_bounds and row["reward_at_bound"])


def _subjects(rows: list[dict]) -> list[str]:
    return sorted({r["subject"] for r in rows}, key=subject_key)


# ----- plot ------------------------------------------------------------------------------------


def make_figure(summary: list[dict], trial_rows: list[dict], config: Config):
    """The two-panel figure: bars (one per module per subject) with intervals, per-trial dots
    and the subjects' own fits; returns the matplotlib Figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    subjects = _subjects(summary) if summary else []
    fig = Figure(figsize=(12, 4.8))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    width = 0.8 / max(len(subjects), 1)
    rng = np.random.default_rng(0)  # jitter of the dots only
    for ax, names, title in (
        (axes[0], WEIGHTS, "weights (normalised rewards)"),
        (axes[1], DISCOUNTS, "discounts"),
    ):
        for s_index, subject in enumerate(subjects):
            rows = {r["parameter"]: r for r in summary if r["subject"] == subject}
            x = np.arange(len(names)) + (s_index - (len(subjects) - 1) / 2) * width
            mean = np.array([rows[p]["mean"] for p in names])
            lo = np.array([rows[p]["low"] for p in names])
            hi = np.array([rows[p]["high"] for p in names])
            err = np.vstack([np.nan_to_num(mean - lo), np.nan_to_num(hi - mean)])
            n = rows[names[0]]["n_trials"]
            ax.bar(
                x,
                mean,
                width=width * 0.92,
                color=f"C{s_index}",
                alpha=0.75,
                yerr=err,
                capsize=3,
                error_kw={"lw": 1.0},
                label=f"subject {subject} ({n} trials)",
            )
            for k, p in enumerate(names):
                v = [r[p] for r in trial_rows if r["subject"] == subject and _kept(r, config)]
                ax.plot(
                    x[k] + rng.uniform(-0.25, 0.25, len(v)) * width,
                    v,
                    ".",
                    color="0.2",
                    ms=3,
                    alpha=0.6,
                )
                fit = rows[p]["subject_fit"]
                if fit is not None:
                    ax.plot(x[k], fit, "D", color="k", ms=4)
        ax.set_xticks(np.arange(len(names)))
        ax.set_xticklabels([n.split(".")[0] for n in names])
        ax.axhline(0.0, color="0.4", lw=0.8)
        ax.set_title(title, fontsize=10)
        ax.grid(True, axis="y", alpha=0.3)
        if names is DISCOUNTS:
            ax.set_ylim(0.0, 1.0)
            for bound in config.discount_bounds:
                if 0.0 < bound < 1.0:
                    ax.axhline(bound, color="0.5", lw=0.8, ls=":")
        else:
            shown = [
                r[k]
                for r in summary
                if r["parameter"] in names
                for k in ("low", "high", "min", "max")
            ]
            shown = [v for v in shown if v is not None and np.isfinite(v)] or [0.0, 1.0]
            ax.set_ylim(
                max(-1.0, min(min(shown), 0.0) - 0.08), min(1.0, max(max(shown), 0.0) + 0.08)
            )
    axes[0].set_ylabel("mean over trials")
    axes[1].legend(fontsize=8, loc="upper left")
    fig.suptitle(
        f"Figure 4.7: task {config.task}, per-trial fits; bars: mean over trials with "
        f"{config.level:.0%} t-interval; dots: trials; diamonds: subject's fit on all its trials",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def plot(summary: list[dict], trial_rows: list[dict], config: Config, path: Path) -> Path:
    """Write :func:`make_figure` as a PNG."""
    path = Path(path)
    make_figure(summary, trial_rows, config).savefig(path, dpi=config.dpi)
    return path


# ----- the experiment --------------------------------------------------------------------------


def load_trials(config: Config) -> list[Trial]:
    """The trials of ``config.data`` for the configured tasks and subjects."""
    trials, _ = _load_trials(
        config.data, config.subjects, [config.task], config.drop_first, config.drop_last
    )
    return trials


def _counts(trial_rows: list[dict], skipped: list[dict]) -> dict:
    bounds: dict[str, int] = {}
    for r in trial_rows:
        for name in filter(None, r["at_bounds"].split(";")):
            bounds[name] = bounds.get(name, 0) + 1
    return {
        "n_trials": len(trial_rows) + len(skipped),
        "n_fitted": len(trial_rows),
        "n_skipped": len(skipped),
        "n_not_converged": int(sum(not r["converged"] for r in trial_rows)),
        "n_reward_at_bound": int(sum(r["reward_at_bound"] for r in trial_rows)),
        "n_any_at_bound": int(sum(bool(r["at_bounds"]) for r in trial_rows)),
        "at_bounds": bounds,
    }


def _markdown(
    config: Config, summary: list[dict], between: list[dict], counts: dict, wall: float
) -> str:
    rows = []
    for subject in _subjects(summary):
        mine = {r["parameter"]: r for r in summary if r["subject"] == subject}
        line = [subject, str(mine[PARAMETERS[0]]["n_trials"])]
        for p in PARAMETERS:
            r = mine[p]
            line.append(f"{fmt(r['mean'], 3)} [{fmt(r['low'], 3)}, {fmt(r['high'], 3)}]")
        rows.append(line)
    table = markdown_table(rows, ["subject", "trials"] + list(PARAMETERS))
    fits = []
    for subject in _subjects(summary):
        mine = {r["parameter"]: r for r in summary if r["subject"] == subject}
        if mine[PARAMETERS[0]]["subject_fit"] is None:
            continue
        fits.append(
            [subject]
            + [
                f"{fmt(mine[p]['subject_fit'], 3)} [{fmt(mine[p]['subject_fit_low'], 3)}, "
                f"{fmt(mine[p]['subject_fit_high'], 3)}]"
                for p in PARAMETERS
            ]
        )
    fit_table = markdown_table(fits, ["subject"] + list(PARAMETERS)) if fits else "(not run)"
    tests = markdown_table(
        [
            [
                b["parameter"],
                str(b["n_subjects"]),
                fmt(b["kruskal_h"], 2),
                fmt(b["kruskal_p"], 4),
                fmt(b["anova_f"], 2),
                fmt(b["anova_p"], 4),
                *cells(b, 3, "sd_of_subject_means", "range_of_subject_means"),
            ]
            for b in between
        ],
        [
            "parameter",
            "subjects",
            "Kruskal-Wallis H",
            "p",
            "ANOVA F",
            "p",
            "sd of subject means",
            "range of subject means",
        ],
    )
    bounds = ", ".join(f"{k} x{v}" for k, v in sorted(counts["at_bounds"].items())) or "none"
    return (
        f"# Figure 4.7: task {config.task}, weights and discounts per subject\n\n"
        f"Per-trial fits ({config.method}, eta estimated, eta_max {config.eta_max:g}, "
        f"discounts in [{config.discount_bounds[0]:g}, {config.discount_bounds[1]:g}]). "
        f"Mean over trials and {config.level:.0%} Student-t interval of the mean:\n\n"
        f"{table}\n\n"
        f"Each subject's fit on all its trials ({config.level:.0%} Wald/delta-method "
        f"intervals):\n\n{fit_table}\n\n"
        "Between subjects (per-trial estimates; Kruskal-Wallis primary):\n\n"
        f"{tests}\n\n"
        f"Trials: {counts['n_trials']}, fitted {counts['n_fitted']}, skipped (fewer than "
        f"{config.min_decisions} decisions) {counts['n_skipped']}, not converged "
        f"{counts['n_not_converged']}, with a reward at its bound (eta saturated) "
        f"{counts['n_reward_at_bound']}, with any parameter at a bound "
        f"{counts['n_any_at_bound']}. Parameters at bounds: {bounds}."
        + (
            " Trials with a reward at its bound are left out of the means."
            if config.exclude_at_bounds
            else ""
        )
        + f"\n\nWall time {wall:.1f} s.\n"
    )


def _task_trials(config: Config, trials) -> list[Trial]:
    """The trials of the task (and subjects), read from ``config.data`` when not given."""
    trials = load_trials(config) if trials is None else list(trials)
    trials = [
        t
        for t in trials
        if t.task == config.task and (config.subjects is None or t.subject in config.subjects)
    ]
    if not trials:
        raise ValueError(
            f"no trials of task {config.task}"
            + (f" for subjects {config.subjects}" if config.subjects else "")
        )
    return sorted(trials, key=lambda t: (subject_key(t.subject), t.trial))


TRIAL_BLOCK = 32
"""Trials per work unit: their fits run together (:func:`fit_blocks`); on a Dask cluster the
blocks are spread over the workers."""
SUBJECT_BLOCK = 8
"""Subjects per work unit of the subject fits."""


def _trials_unit(block: list[tuple], _seed: int, advance=None) -> list[dict]:
    """The fits of a block of ``(trial, config, seed)``, or the reasons trials are skipped: a
    work unit (each trial seeded by its own seed)."""
    rows, fitted = [], []
    for trial, config, seed in block:
        key = {"subject": trial.subject, "trial": trial.trial}
        try:
            data, _ = decisions([trial], config.navigation)
        except ValueError as err:
            rows.append({**key, "reason": str(err)})
            continue
        if len(data) < config.min_decisions:
            rows.append({**key, "reason": f"{len(data)} decisions < {config.min_decisions}"})
            continue
        rows.append(key)
        fitted.append((key, data, seed))
    if fitted:
        config = block[0][1]
        results = fit_blocks([d for _, d, _ in fitted], config, [s for *_, s in fitted])
        for (key, _, _), result in zip(fitted, results, strict=True):
            key.update(trial_row(result))
    if advance is not None:
        advance(len(block))
    return rows


def _subjects_unit(block: list[tuple], _seed: int, advance=None) -> list[dict]:
    """The fits of a block of subjects ``(trials, config, seed)`` on all their trials of the
    task, with intervals: a work unit."""
    config = block[0][1]
    datas = [decisions(trials, config.navigation)[0] for trials, _, _ in block]
    results = fit_blocks(datas, config, [seed for *_, seed in block])
    out = [subject_entry(r, d, config) for r, d in zip(results, datas, strict=True)]
    if advance is not None:
        advance(len(block))
    return out


def _blocks(items: list, size: int) -> dict[int, list]:
    return {i: items[i : i + size] for i in range(0, len(items), size)}


def _fit_trials(config: Config, trials, seeds, advance) -> tuple[list[dict], list[dict]]:
    """One fit per trial with enough decisions; the others listed with the reason. Blocks of
    :data:`TRIAL_BLOCK` trials are work units (:func:`pmirl.parallel.map_units`)."""
    units = _blocks([(t, config, s) for t, s in zip(trials, seeds, strict=False)], TRIAL_BLOCK)
    steps = {k: len(v) for k, v in units.items()}
    blocks = map_units(_trials_unit, units, advance=advance, steps=steps)
    done = [row for rows in blocks.values() for row in rows]
    return [r for r in done if "reason" not in r], [r for r in done if "reason" in r]


def _fit_subjects(config: Config, trials, subjects, seeds, advance) -> dict:
    """Every subject's fit on all its trials of the task (blocks of :data:`SUBJECT_BLOCK`
    subjects are work units)."""
    pairs = zip(subjects, seeds, strict=True)
    items = [([t for t in trials if t.subject == s], config, seed) for s, seed in pairs]
    units = _blocks(items, SUBJECT_BLOCK)
    steps = {k: len(v) for k, v in units.items()}
    done = map_units(_subjects_unit, units, advance=advance, steps=steps)
    entries = [e for k in units for e in done[k]]
    return dict(zip(subjects, entries, strict=True))


def _between(trial_rows: list[dict], config: Config) -> list[dict]:
    """Between-subject tests of every parameter (:func:`between_subjects`)."""
    out = []
    for parameter in PARAMETERS:
        groups = {
            s: np.array(
                [r[parameter] for r in trial_rows if r["subject"] == s and _kept(r, config)]
            )
            for s in _subjects(trial_rows)
        }
        out.append({"parameter": parameter, **between_subjects(groups)})
    return out


def run(
    config: Config | None, out: Path | str, progress: bool = True, trials: list[Trial] | None = None
) -> ExperimentResult:
    """Fit every trial of the task, summarise per subject, write ``figure-4.7.{png,csv,json,md}``.

    Args:
        config: the settings (None: the defaults, which need ``trials``), ``out`` the output
            folder (created) and ``progress`` a progress bar.
        trials: trials to use instead of reading ``config.data`` (filtered to the task and
            subjects).

    Returns:
        The JSON content: ``config``, ``trials`` (one row per trial fit), ``skipped``,
        ``summary`` (per subject and parameter), ``between_subjects``, ``subject_fits``,
        ``counts``, ``wall_time_s`` and ``files``.
    """
    config = config or Config()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    trials = _task_trials(config, trials)
    subjects = sorted({t.subject for t in trials}, key=subject_key)
    seeds = spawn_seeds(config.seed, len(trials) + len(subjects))
    total = len(trials) + (len(subjects) if config.subject_fits else 0)
    with _common.progress(total, f"Figure 4.7 (task {config.task})", progress) as advance:
        trial_rows, skipped = _fit_trials(config, trials, seeds, advance)
        subject_fits = {}
        if config.subject_fits:
            subject_fits = _fit_subjects(config, trials, subjects, seeds[len(trials) :], advance)
    if not trial_rows:
        raise ValueError(
            "no trial could be fitted (all skipped): "
            + "; ".join(f"{s['subject']}/{s['trial']}: {s['reason']}" for s in skipped)
        )
    summary = summarize(trial_rows, subject_fits, config)
    between = _between(trial_rows, config)
    counts = _counts(trial_rows, skipped)
    files = {
        "png": str(plot(summary, trial_rows, config, out / f"{STEM}.png")),
        "csv": str(write_csv(out / f"{STEM}.csv", summary, SUMMARY_COLUMNS)),
        "trials_csv": str(write_csv(out / f"{STEM}-trials.csv", trial_rows, TRIAL_COLUMNS)),
        "between_csv": str(write_csv(out / f"{STEM}-between.csv", between, BETWEEN_COLUMNS)),
        "json": str(out / f"{STEM}.json"),
        "md": str(out / f"{STEM}.md"),
    }
    wall = time.perf_counter() - start
    (out / f"{STEM}.md").write_text(_markdown(config, summary, between, counts, wall))
    result = {
        "experiment": "figure-4.7",
        "config": asdict(config),
        "interval_over_trials": f"Student t, {config.level:.0%}, of the mean over trials",
        "between_test": "Kruskal-Wallis (primary) and one-way ANOVA of per-trial estimates",
        "trials": trial_rows,
        "skipped": skipped,
        "summary": summary,
        "between_subjects": between,
        "subject_fits": subject_fits,
        "counts": counts,
        "wall_time_s": wall,
        "files": files,
    }
    write_json(out / f"{STEM}.json", result)
    return ExperimentResult(STEM, result, files)
