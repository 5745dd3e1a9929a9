"""Thesis Table 4.2: the modular agent against Reflex and Random agents on the human walking data.

Per task (pooled over subjects, section 4.2), for each agent: the angular difference between the
human's action and the agent's chosen action, and the log likelihood of the human's actions, in
sample and cross-validated over trials, in both likelihood conventions (honest: fitted eta;
thesis: normalised rewards at eta = 1, see :mod:`pmirl.navigation.evaluate`); the number of
decisions; the
fitted parameters per task beside the thesis's Figure 4.4; module importance (cross-validated
log likelihood lost when a module is removed and the model refitted); the thesis's numbers beside
ours.

Works on any folder in the vr-walking layout (the real data, or synthetic data written by
:func:`pmirl.navigation.simulate.simulate_to_folder`), and on the table format
(:func:`pmirl.data.io.read_trials` detects it).

Outputs (``out/``): ``table-4.2.md``, ``table-4.2.csv`` (one row per task and agent),
``table-4.2.json`` (settings, every number, per-fold fits).

:func:`compare_settings` (``table-4.2-settings.*``) compares model and feature definitions (path
object, k nearest instances, radius, discount bounds...) by cross-validated log likelihood.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pmirl.data.io import load_trials
from pmirl.experiments.registry import ExperimentResult
from pmirl.navigation.decisions import NavigationConfig, decisions
from pmirl.navigation.evaluate import (
    EvalSettings,
    evaluate_decisions,
    evaluate_study,
    importance_table,
)
from pmirl.navigation.fit import (
    DEFAULT_ETA_MAX,
    MODULE_NAMES,
    THESIS_DISCOUNT_BOUNDS,
    navigation_model,
    parameter_cells,
    parameter_columns,
)
from pmirl.report import (
    cells,
    fmt,
    markdown_table,
    progress,
    to_jsonable,
    write_csv,
    write_json,
)
from pmirl.thesis import FIGURE_4_4 as THESIS_FIGURE_4_4
from pmirl.thesis import TABLE_4_2 as THESIS_TABLE_4_2
from pmirl.thesis import TASK_NAMES, table_4_2_n_decisions

STEM = "table-4.2"


@dataclass(frozen=True)
class Config:
    """Settings of the Table 4.2 run.

    Args:
        data: a folder in the vr-walking layout (or the table format); required.
        tasks: the tasks (each fitted pooled over subjects).
        subjects: the subjects to read (None: all).
        drop_first / drop_last: samples cut from each trial (None: the thesis's 5 and 15).
        n_folds: folds of the cross-validation over trials.
        seed: seed of folds, fits and the random agent.
        method: optimizer of the headline (in-sample) fit: ``"cmaes"`` (the thesis) or
            ``"lbfgs"``.
        cv_method: optimizer of the per-fold fits (multi-start L-BFGS by default: on the real
            data it reaches CMA-ES's optimum, see ``check_optimizer``).
        navigation: how trajectories become decisions.
        radius: fit a radius per module.
        objects: ``"nearest"`` (the thesis) or ``"sum"`` over the ``navigation.k_nearest``
            instances of each module.
        discount_bounds: discount bounds (default the thesis's [0.1, 0.9]).
        eta_max: the largest eta.
        l1: L1 weight of eq. 2.7.
        importance: compute module importance.
        check_optimizer: also fit in sample with the other optimizer and report the difference.
        quick: a small, fast run (smoke tests): L-BFGS with 2 starts everywhere, no optimizer
            check.
    """

    data: Path | None = None
    tasks: tuple[int, ...] = (1, 2, 3, 4)
    subjects: tuple[str, ...] | None = None
    drop_first: int | None = None
    drop_last: int | None = None
    n_folds: int = 5
    seed: int = 0
    method: str = "cmaes"
    cv_method: str = "lbfgs"
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    radius: bool = False
    objects: str = "nearest"
    discount_bounds: tuple[float, float] = THESIS_DISCOUNT_BOUNDS
    eta_max: float = DEFAULT_ETA_MAX
    l1: float = 0.0
    importance: bool = True
    check_optimizer: bool = True
    quick: bool = False

    def model(self):
        """The navigation model of these settings."""
        return navigation_model(
            radius=self.radius,
            discount_bounds=tuple(self.discount_bounds),
            eta_max=self.eta_max,
            objects=self.objects,
        )


def _read(config: Config):
    return load_trials(
        config.data, config.subjects, config.tasks, config.drop_first, config.drop_last
    )


_EVAL_FIELDS = ("seed", "method", "cv_method", "l1", "importance", "check_optimizer")
"""The fields :class:`Config` shares with :class:`EvalSettings` (``n_folds`` is ``folds``)."""


def eval_settings(config: Config) -> EvalSettings:
    """The evaluation settings of ``config`` (quick: L-BFGS with 2 starts, no check)."""
    shared = {name: getattr(config, name) for name in _EVAL_FIELDS}
    settings = EvalSettings(folds=config.n_folds, **shared)
    if config.quick:
        quick = {"n_starts": 2}
        return settings.replace(
            method="lbfgs",
            cv_method="lbfgs",
            check_optimizer=False,
            options=quick,
            cv_options=quick,
        )
    return settings


def run(config: Config, out: str | Path, progress: bool = True) -> ExperimentResult:
    """Evaluate the agents per task and write ``table-4.2.{md,csv,json}`` to ``out``.

    Returns:
        The JSON-ready result (also written to ``table-4.2.json``).
    """
    start = time.perf_counter()
    out = Path(out)
    trials, report = _read(config)
    study = evaluate_study(
        trials,
        task=list(config.tasks) if config.tasks else None,
        config=config.navigation,
        model=config.model(),
        settings=eval_settings(config),
        progress=progress,
    )
    result = {
        "config": to_jsonable(dataclasses.asdict(config)),
        "read_report": {
            "summary": report.summary(),
            "n_files": report.n_files,
            "n_samples_read": report.n_samples_read,
            "n_samples_used": report.n_samples_used,
            "excluded": report.excluded,
            "notes": list(report.notes),
        },
        "thesis": {
            "table_4_2": THESIS_TABLE_4_2,
            "figure_4_4": THESIS_FIGURE_4_4,
            "n_decisions": {t: table_4_2_n_decisions(t) for t in THESIS_TABLE_4_2},
        },
        "study": study,
        "wall_time_s": time.perf_counter() - start,
    }
    result["rows"] = table_rows(study)
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": out / f"{STEM}.json", "csv": out / f"{STEM}.csv", "md": out / f"{STEM}.md"}
    result["files"] = {k: str(v) for k, v in files.items()}
    write_json(files["json"], result)
    write_csv(files["csv"], result["rows"])
    files["md"].write_text(markdown(result) + "\n")
    return ExperimentResult(STEM, to_jsonable(result), files)


# ----- tables ----------------------------------------------------------------------------------


def _thesis(task: int, agent: str, key: str):
    return THESIS_TABLE_4_2.get(task, {}).get(agent, {}).get(key)


def table_rows(study: dict) -> list[dict]:
    """One row per task and agent: our metrics (in sample and CV) beside the thesis's."""
    rows = []
    for task, result in study["tasks"].items():
        t = int(task)
        for agent, metrics in result["agents"].items():
            ins, cv = metrics["in_sample"], metrics.get("cv", {})
            thesis_agent = "reflex" if agent == "reflex" else agent
            thesis_ll = _thesis(t, thesis_agent, "log_likelihood")
            thesis_n = table_4_2_n_decisions(t) if t in THESIS_TABLE_4_2 else None
            rows.append(
                {
                    "task": t,
                    "task_name": TASK_NAMES.get(t, str(t)),
                    "agent": agent,
                    "n_decisions": ins["n_decisions"],
                    "angular_difference_deg": ins["angular_difference_deg"],
                    "cv_angular_difference_deg": cv.get("angular_difference_deg"),
                    "angular_difference_observed_deg": ins["angular_difference_observed_deg"],
                    "expected_angular_difference_deg": ins["expected_angular_difference_deg"],
                    "log_likelihood": ins["log_likelihood"],
                    "cv_log_likelihood": cv.get("log_likelihood"),
                    "thesis_log_likelihood": ins["thesis_log_likelihood"],
                    "cv_thesis_log_likelihood": cv.get("thesis_log_likelihood"),
                    "thesis_log_likelihood_step": ins.get("thesis_log_likelihood_step"),
                    "log_likelihood_per_decision": ins["log_likelihood_per_decision"],
                    "thesis_log_likelihood_per_decision": ins["thesis_log_likelihood"]
                    / max(ins["n_decisions"], 1),
                    "published_angular_difference_deg": _thesis(
                        t, thesis_agent, "angular_difference_deg"
                    ),
                    "published_log_likelihood": thesis_ll,
                    "published_n_decisions": thesis_n,
                    "published_log_likelihood_per_decision": thesis_ll / thesis_n
                    if thesis_ll is not None and thesis_n
                    else None,
                }
            )
    return rows


_ANGLE_KEYS = (
    "published_angular_difference_deg",
    "angular_difference_deg",
    "cv_angular_difference_deg",
)
_LOG_LIKELIHOOD_KEYS = (
    "published_log_likelihood",
    "thesis_log_likelihood",
    "cv_thesis_log_likelihood",
    "log_likelihood",
    "cv_log_likelihood",
)
_PER_DECISION_KEYS = (
    "published_log_likelihood_per_decision",
    "thesis_log_likelihood_per_decision",
    "log_likelihood_per_decision",
)


_MAIN_HEADER = (
    "task",
    "agent",
    "N (thesis)",
    "ang. diff. thesis",
    "ang. diff.",
    "CV ang. diff.",
    "LL thesis",
    "LL (eta=1)",
    "CV LL (eta=1)",
    "LL (fitted eta)",
    "CV LL (fitted eta)",
)


def _main_table(rows: list[dict]) -> str:
    body = []
    for r in rows:
        n = f"{r['n_decisions']} ({fmt(r['published_n_decisions'], 0)})"
        body.append(
            [
                f"{r['task']} {r['task_name']}",
                r["agent"],
                n,
                *cells(r, 2, *_ANGLE_KEYS),
                *cells(r, 1, *_LOG_LIKELIHOOD_KEYS),
            ]
        )
    return markdown_table(body, _MAIN_HEADER)


_PER_DECISION_HEADER = (
    "task",
    "agent",
    "thesis LL/N",
    "ours LL/N (eta=1)",
    "ours LL/N (fitted eta)",
    "thesis LL - random",
    "ours LL (eta=1) - random",
)


def _per_decision_table(rows: list[dict]) -> str:
    random = {r["task"]: r for r in rows if r["agent"] == "random"}
    body = []
    for r in rows:
        base = random.get(r["task"])
        pub = (
            r["published_log_likelihood"] - base["published_log_likelihood"]
            if base
            and r["published_log_likelihood"] is not None
            and base["published_log_likelihood"] is not None
            else None
        )
        ours = r["thesis_log_likelihood"] - base["thesis_log_likelihood"] if base else None
        body.append(
            [
                str(r["task"]),
                r["agent"],
                *cells(r, 4, *_PER_DECISION_KEYS),
                fmt(pub, 1),
                fmt(ours, 1),
            ]
        )
    return markdown_table(body, _PER_DECISION_HEADER)


def _parameter_table(study: dict) -> str:
    header = ["task", "source", *parameter_columns(MODULE_NAMES), "radii", "eta", "LL", "at bounds"]
    body = []
    for task, result in study["tasks"].items():
        fit = result["fit"]
        modules = fit["modules"]
        radii = (
            ", ".join(fmt(fit["radii"][m], 2) for m in modules)
            if any(fit["radii"][m] for m in modules)
            else "0"
        )
        body.append(
            [
                task,
                f"ours ({fit['optimizer']})",
                *parameter_cells(fit, MODULE_NAMES),
                radii,
                fmt(fit["eta"], 1),
                fmt(fit["log_likelihood"], 1),
                ", ".join(fit["at_bounds"]) or "none",
            ]
        )
        thesis = THESIS_FIGURE_4_4.get(int(task))
        if thesis:
            body.append(
                [
                    task,
                    "thesis",
                    *[fmt(v, 3) for v in thesis["rewards"]],
                    *[fmt(v, 3) for v in thesis["discounts"]],
                    "—",
                    "—",
                    "—",
                    "—",
                ]
            )
    return markdown_table(body, header)


def _optimizer_table(study: dict) -> str:
    tasks = {t: r["optimizer_check"] for t, r in study["tasks"].items() if "optimizer_check" in r}
    if not tasks:
        return "(optimizer check not run)"
    header = ["task", "method", "LL", "other", "other LL", "difference", "max |Δθ|"]
    body = [
        [
            t,
            c["method"],
            fmt(c["log_likelihood"], 3),
            c["other"],
            fmt(c["other_log_likelihood"], 3),
            fmt(c["difference"], 4),
            fmt(c["max_abs_parameter_difference"], 4),
        ]
        for t, c in tasks.items()
    ]
    return markdown_table(body, header)


def _reflex_eta_table(study: dict) -> str:
    header = ["task", "Reflex variant", "eta in sample", "eta per fold"]
    body = []
    for t, r in study["tasks"].items():
        for name, etas in r["reflex_eta"].items():
            body.append(
                [
                    t,
                    name,
                    fmt(etas["in_sample"], 3),
                    ", ".join(fmt(e, 3) for e in etas.get("folds", [])) or "—",
                ]
            )
    return markdown_table(body, header)


def markdown(result: dict) -> str:
    """The ``table-4.2.md`` text of a :func:`run` result."""
    study = result["study"]
    settings = study["settings"]
    rows = result["rows"]
    lines = [
        "# Table 4.2: modular agent vs Reflex and Random agents",
        "",
        f"Data: `{result['config']['data']}`; {result['read_report']['summary']}.",
        f"In-sample fit: {settings['method']}; cross-validation: {settings['n_folds']} folds over "
        f"trials (seed {settings['seed']}), per-fold fits {settings['cv_method']}. "
        f"Wall time {result['wall_time_s']:.1f} s.",
        "",
        "Angular difference: mean angle (degrees) between the human's action and the agent's "
        "chosen action. LL: log likelihood of the human's actions. *eta=1*: the thesis's "
        "convention (normalised rewards at eta = 1; Reflex score in metres at eta = 1). "
        "*fitted eta*: the honest likelihood (eta estimated with the normalised rewards; the "
        "Reflex agent's temperature fitted by maximum likelihood). CV: each trial scored by "
        "the fit on the other folds' trials. N: our decisions (the thesis's, implied by its "
        "random agent's -N log 7). `reflex` is the thesis's description (nearest target or "
        "obstacle, whichever is closer); `reflex_target` only chases the nearest target.",
        "",
        _main_table(rows),
        "",
        "## Per decision and relative to the random agent",
        "",
        _per_decision_table(rows),
        "",
        "## Fitted parameters (in sample, pooled) beside the thesis's Figure 4.4",
        "",
        "Normalised rewards (absolute values sum to 1) and discounts, [target, obstacle, path]; "
        "eta on the normalised-reward scale.",
        "",
        _parameter_table(study),
        "",
        "## Module importance (cross-validated LL lost when the module is removed, refitted)",
        "",
        importance_table(study),
        "",
        "## Optimizer check (in sample)",
        "",
        _optimizer_table(study),
        "",
        "## Reflex temperatures (honest convention)",
        "",
        _reflex_eta_table(study),
    ]
    return "\n".join(lines)


# ----- comparing settings by cross-validated likelihood ---------------------------------------

SETTING_VARIANTS: dict[str, dict] = {
    "default (lookahead 1 m, k=1, no radius, γ in [0.1, 0.9])": {},
    "path: next waypoint": {"navigation": {"path_object": "next_waypoint"}},
    "path: nearest waypoint": {"navigation": {"path_object": "nearest_waypoint"}},
    "path: lookahead 0.5 m": {"navigation": {"lookahead_m": 0.5}},
    "path: lookahead 2 m": {"navigation": {"lookahead_m": 2.0}},
    "path: lookahead 3 m": {"navigation": {"lookahead_m": 3.0}},
    "k=2 nearest, summed": {"navigation": {"k_nearest": 2}, "objects": "sum"},
    "k=3 nearest, summed": {"navigation": {"k_nearest": 3}, "objects": "sum"},
    "radius fitted": {"radius": True},
    "γ in [0, 1]": {"discount_bounds": (0.0, 1.0)},
    "radius fitted, γ in [0, 1]": {"radius": True, "discount_bounds": (0.0, 1.0)},
    "heading: recorded (one step older)": {"navigation": {"heading": "recorded"}},
    "step length: observed": {"navigation": {"step_length": "observed"}},
    "fit the thesis convention (eta=1) directly": {"likelihood": "thesis"},
    "fit the thesis convention, radius, γ in [0, 1]": {
        "likelihood": "thesis",
        "radius": True,
        "discount_bounds": (0.0, 1.0),
    },
}
"""Variants of the model and features compared by :func:`compare_settings`."""


def _variant_row(result: dict, model) -> dict:
    """The numbers of one variant and task from an :func:`evaluate_decisions` result."""
    agents, fit = result["agents"], result["fit"]
    modular, target = agents["modular"], agents["reflex_target"]["cv"]
    return {
        "n_decisions": result["n_decisions"],
        "cv_log_likelihood": modular["cv"]["log_likelihood"],
        "log_likelihood": modular["in_sample"]["log_likelihood"],
        "cv_angular_difference_deg": modular["cv"]["angular_difference_deg"],
        "cv_thesis_log_likelihood": modular["cv"]["thesis_log_likelihood"],
        "reflex_cv_log_likelihood": agents["reflex"]["cv"]["log_likelihood"],
        "reflex_target_cv_log_likelihood": target["log_likelihood"],
        "reflex_target_cv_thesis_log_likelihood": target["thesis_log_likelihood"],
        "n_parameters": model.n_parameters,
        **{k: fit[k] for k in ("normalized_rewards", "discounts", "radii", "eta")},
    }


def compare_settings(
    config: Config,
    out: str | Path | None = None,
    variants: dict[str, dict] | None = None,
    progress_enabled: bool = True,
) -> dict:
    """Cross-validated log likelihood of the modular agent per task for each variant.

    Each variant changes the navigation config (``"navigation"``: NavigationConfig fields), the
    model (``"radius"``, ``"discount_bounds"``, ``"objects"``), the likelihood the fit maximises
    (``"likelihood"``: ``"honest"`` or ``"thesis"``) or several; the folds (by trial,
    ``config.seed``) and the optimizer (``config.cv_method``) are the same for all. Writes
    ``table-4.2-settings.{md,csv,json}`` to ``out`` when given.
    """
    variants = SETTING_VARIANTS if variants is None else variants
    trials, _ = _read(config)
    tasks = list(config.tasks)
    start = time.perf_counter()
    rows = []
    base = eval_settings(config)
    base = base.replace(method=base.cv_method, options=base.cv_options, importance=False)
    with progress(len(variants) * len(tasks), "settings", enabled=progress_enabled) as advance:
        for name, variant in variants.items():
            nav = dataclasses.replace(config.navigation, **variant.get("navigation", {}))
            model = navigation_model(
                radius=variant.get("radius", config.radius),
                discount_bounds=tuple(variant.get("discount_bounds", config.discount_bounds)),
                eta_max=config.eta_max,
                objects=variant.get("objects", config.objects),
            )
            settings = base.replace(
                likelihood=variant.get("likelihood", "honest"), check_optimizer=False
            )
            for task in tasks:
                began = time.perf_counter()
                data, _ = decisions([t for t in trials if t.task == task], nav)
                result = evaluate_decisions(data, model, settings)
                rows.append(
                    {
                        "variant": name,
                        "task": task,
                        **_variant_row(result, model),
                        "wall_time_s": time.perf_counter() - began,
                    }
                )
                advance()
    result = {
        "config": to_jsonable(dataclasses.asdict(config)),
        "rows": rows,
        "wall_time_s": time.perf_counter() - start,
    }
    result["table"] = (
        "Cross-validated log likelihood of the modular agent, honest convention (fitted eta):\n\n"
        + settings_table(rows)
        + "\n\nThe same fits, thesis convention (normalised rewards at eta = 1):\n\n"
        + settings_table(rows, "cv_thesis_log_likelihood")
    )
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / f"{STEM}-settings.json", result)
        flat = [{k: v for k, v in r.items() if not isinstance(v, dict)} for r in rows]
        write_csv(out / f"{STEM}-settings.csv", flat)
        (out / f"{STEM}-settings.md").write_text(
            "# Table 4.2: model and feature settings by cross-validated log likelihood\n\n"
            + result["table"]
            + "\n"
        )
    return to_jsonable(result)


def settings_table(rows: Sequence[dict], key: str = "cv_log_likelihood") -> str:
    """CV log likelihood (``key``) per variant (rows) and task (columns), with the difference
    to the first variant; the Reflex agents' values close the table."""
    tasks = sorted({r["task"] for r in rows})
    names = list(dict.fromkeys(r["variant"] for r in rows))
    by = {(r["variant"], r["task"]): r for r in rows}
    base = names[0]
    header = ["variant", *[f"task {t} (Δ)" for t in tasks], "total Δ"]
    body = []
    for name in names:
        cells, total = [], 0.0
        for t in tasks:
            r = by.get((name, t))
            if r is None or by.get((base, t)) is None:
                cells.append("—")
                continue
            delta = r[key] - by[(base, t)][key]
            total += delta
            cells.append(f"{r[key]:.1f} ({delta:+.1f})")
        body.append([name, *cells, f"{total:+.1f}"])
    reflex_key = (
        "reflex_target_cv_thesis_log_likelihood"
        if key == "cv_thesis_log_likelihood"
        else "reflex_target_cv_log_likelihood"
    )
    first = {t: by.get((base, t)) for t in tasks}
    body.append(
        [
            "(Reflex, target only)",
            *[fmt(first[t][reflex_key], 1) if first[t] else "—" for t in tasks],
            "",
        ]
    )
    return markdown_table(body, header)


def main(argv: Sequence[str] | None = None) -> None:  # pragma: no cover - manual entry point
    """``python -m pmirl.experiments.table_4_2 [out] [--quick] [--settings]``."""
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    quick = "--quick" in args
    settings = "--settings" in args
    positional = [a for a in args if not a.startswith("--")]
    out = Path(positional[0]) if positional else Path("table-4.2-out")
    config = Config(quick=quick)
    if settings:
        print(compare_settings(config, out)["table"])
    else:
        result = run(config, out)
        print(markdown(result))


if __name__ == "__main__":  # pragma: no cover
    main()


__all__ = [
    "Config",
    "SETTING_VARIANTS",
    "THESIS_FIGURE_4_4",
    "THESIS_TABLE_4_2",
    "compare_settings",
    "markdown",
    "run",
    "settings_table",
    "table_rows",
]
