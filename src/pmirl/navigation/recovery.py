"""Parameter recovery: do fits find the parameters that made the data (known truth)?

For synthetic subjects with known normalised rewards ("weights"), discounts and eta, a fit is
compared with the truth parameter by parameter: the error (``|estimate - truth|``, on the log
scale for eta), the Wald interval of :func:`pmirl.fitting.intervals.fit_intervals` (delta
method for the weights and eta) and whether it covers the truth; summarised per task and
parameter with an identification flag: a discount whose module's reward is about zero is "not
identified", a parameter whose median interval is wider than ``wide_interval`` is "weak".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pmirl.fitting.intervals import fit_intervals
from pmirl.model import ModularModel
from pmirl.navigation.decisions import NavigationConfig, decisions
from pmirl.navigation.fit import (
    DISCOUNT_NAMES,
    WEIGHT_NAMES,
    FitSettings,
    TaskFit,
    check_optimizer,
    fit_decisions,
)
from pmirl.thesis import MODULE_NAMES

WEIGHTS, DISCOUNTS = WEIGHT_NAMES, DISCOUNT_NAMES
PARAMETERS = WEIGHTS + DISCOUNTS + ("eta",)
"""Reported parameters: the normalised rewards ("weights"), the discounts and eta."""
IDENTIFIABLE_REWARD = 0.05
"""A module whose true (or thesis) |reward| is below this has no identifiable discount."""


@dataclass
class RecoverySettings:
    """How fits are made and judged in a recovery study.

    Attributes:
        method: optimizer, ``"lbfgs"`` (multi-start, default) or ``"cmaes"``.
        n_starts: L-BFGS starts.
        level: interval coverage.
        wide_interval: a parameter whose median interval width exceeds this is flagged weak
            (weights and discounts; for eta, the width of the log interval).
        zero_reward: a discount whose module's mean true |weight| is below this is flagged
            "not identified (reward ~ 0)".
    """

    method: str = "lbfgs"
    n_starts: int = 8
    level: float = 0.95
    wide_interval: float = 0.5
    zero_reward: float = 0.05

    def __post_init__(self) -> None:
        check_optimizer(self.method, self.n_starts)
        if not 0.0 < self.level < 1.0:
            raise ValueError(f"level must lie in (0, 1), got {self.level}")


def _index(model: ModularModel, name: str) -> int | None:
    names = model.parameter_names
    return names.index(name) if name in names else None


def _at_bound(model: ModularModel, theta: np.ndarray, parameter: str, rtol: float = 1e-6) -> bool:
    bounds = model.bounds
    span = np.maximum(bounds[:, 1] - bounds[:, 0], 1e-12)
    near = (np.abs(theta - bounds[:, 0]) <= rtol * span) | (
        np.abs(theta - bounds[:, 1]) <= rtol * span
    )
    if parameter.endswith(".discount"):
        j = _index(model, parameter)
        return bool(near[j]) if j is not None else False
    rewards = [_index(model, f"{m}.reward") for m in model.module_names]
    if parameter == "eta":
        return bool(near[rewards].any())
    j = _index(model, parameter.replace(".weight", ".reward"))
    return bool(near[j])


def truth_values(task_truth: dict) -> dict[str, float]:
    """The true value of each of :data:`PARAMETERS` from a ``truth.json`` task entry."""
    out = {}
    for m, name in enumerate(task_truth["modules"]):
        out[f"{name}.weight"] = float(task_truth["normalized_rewards"][m])
        out[f"{name}.discount"] = float(task_truth["discounts"][m])
    out["eta"] = float(task_truth["eta"])
    return out


def error(parameter: str, estimate: float, truth: float) -> float:
    """``|estimate - truth|``, or ``|log(estimate / truth)|`` for eta."""
    if parameter == "eta":
        if not (estimate > 0 and truth > 0):
            return float("inf")
        return float(abs(np.log(estimate / truth)))
    return float(abs(estimate - truth))


def interval_width(parameter: str, low: float, high: float) -> float:
    """``high - low``, or ``log(high / low)`` for eta (infinite when ``low`` is 0)."""
    if parameter == "eta":
        return float(np.log(high / low)) if low > 0 else float("inf")
    return float(high - low)


def fit_and_compare(
    data, truth: dict[str, float], model: ModularModel, settings: RecoverySettings, seed: int
) -> dict:
    """Fit one subject's decisions in one task and compare with the truth.

    Returns:
        ``{"fit": {...}, "rows": [...]}`` with one row (:data:`FIT_COLUMNS` less the key
        columns) per parameter.
    """
    options = {"n_starts": settings.n_starts} if settings.method == "lbfgs" else {}
    result = fit_decisions(
        data, model, FitSettings(settings.method, random_state=seed, options=options)
    )
    intervals = fit_intervals(result, data.demos, settings.level)
    rows = []
    for parameter in PARAMETERS:
        iv, true = intervals[parameter], truth[parameter]
        rows.append(
            {
                "parameter": parameter,
                "truth": true,
                "estimate": iv["estimate"],
                "error": error(parameter, iv["estimate"], true),
                "low": iv["low"],
                "high": iv["high"],
                "width": interval_width(parameter, iv["low"], iv["high"]),
                "covered": bool(iv["low"] <= true <= iv["high"]),
                "se": iv["se"],
                "at_bound": _at_bound(model, result.params, parameter),
                "n_decisions": result.n_decisions,
                "log_likelihood": result.log_likelihood,
                "converged": result.converged,
            }
        )
    fit = {
        "params": result.parameters,
        "log_likelihood": result.log_likelihood,
        "n_decisions": result.n_decisions,
        "converged": result.converged,
        "message": result.message,
        "at_bounds": result.at_bounds(),
        "wall_time_s": result.wall_time,
    }
    return {"fit": fit, "rows": rows}


def _recovery_unit(unit: tuple, _seed: int) -> dict:
    """One subject and task: decisions, fit, comparison (a work unit of :func:`recover`,
    seeded by its own seed); with the decisions ``excluded``."""
    trials, truth, seed, navigation, model, settings = unit
    data, report = decisions(trials, navigation)
    result = fit_and_compare(data, truth, model, settings, seed)
    return {**result, "excluded": report["total"]["excluded"]}


def recover(
    units: dict,
    navigation: NavigationConfig,
    model: ModularModel,
    settings: RecoverySettings,
    advance=None,
) -> dict:
    """:func:`fit_and_compare` of every unit, each a work unit
    (:func:`pmirl.parallel.map_units`: in this process or on the cluster of an enclosing
    :func:`pmirl.parallel.cluster` block; the same results).

    Args:
        units: key (e.g. ``(subject, task)``) -> ``(trials, truth, seed)``: the trials to fit,
            the true values (:func:`truth_values`) and the fit's seed.
        navigation: how trajectories become decisions.
        model, settings: the model fitted and how (:class:`RecoverySettings`).
        advance: called once per finished unit.

    Returns:
        key -> ``{"fit", "rows", "excluded"}``, in the units' order.
    """
    from pmirl.parallel import map_units

    work = {k: (*u, navigation, model, settings) for k, u in units.items()}
    return map_units(_recovery_unit, work, advance=advance)


def identification(
    parameter: str, rows: list[dict], settings: RecoverySettings, truth_weights: dict
) -> str:
    """The identification flag of one parameter in one task (module docstring)."""
    if parameter.endswith(".discount"):
        module = parameter.split(".")[0]
        if truth_weights.get(module, 1.0) < settings.zero_reward:
            return "not identified (reward ~ 0)"
    widths = np.array([r["width"] for r in rows], dtype=float)
    if widths.size and float(np.median(widths)) > settings.wide_interval:
        return "weak (wide intervals)"
    return "identified"


def summarize(rows: list[dict], settings: RecoverySettings) -> list[dict]:
    """One row per task (in the order of ``settings.tasks`` when it has them, else sorted) and
    parameter: fits, truth and estimate means, MAE, bias, coverage, median width, whole-range
    and at-bound counts, identification."""
    out = []
    tasks = getattr(settings, "tasks", None) or sorted({r["task"] for r in rows})
    for task in tasks:
        of_task = [r for r in rows if r["task"] == task]
        weights = {}
        for p in WEIGHTS:
            values = [abs(r["truth"]) for r in of_task if r["parameter"] == p]
            if values:
                weights[p.split(".")[0]] = float(np.mean(values))
        for parameter in PARAMETERS:
            mine = [r for r in of_task if r["parameter"] == parameter]
            if not mine:
                continue
            est = np.array([r["estimate"] for r in mine], dtype=float)
            true = np.array([r["truth"] for r in mine], dtype=float)
            signed = np.log(est / true) if parameter == "eta" else est - true
            out.append(
                {
                    "task": task,
                    "parameter": parameter,
                    "n_fits": len(mine),
                    "truth_mean": float(true.mean()),
                    "estimate_mean": float(est.mean()),
                    "mae": float(np.mean([r["error"] for r in mine])),
                    "bias": float(np.mean(signed)),
                    "coverage": float(np.mean([r["covered"] for r in mine])),
                    "median_width": float(np.median([r["width"] for r in mine])),
                    "n_whole_range": int(sum(not np.isfinite(r["se"]) for r in mine)),
                    "n_at_bound": int(sum(r["at_bound"] for r in mine)),
                    "identification": identification(parameter, mine, settings, weights),
                }
            )
    return out


def overall_coverage(summary: list[dict]) -> dict[str, dict]:
    """Coverage pooled over tasks and parameters, per identification flag:
    ``flag -> {"n", "covered", "coverage"}`` (fits counted, not rows of ``summary``)."""
    out: dict[str, dict] = {}
    for r in summary:
        entry = out.setdefault(r["identification"], {"n": 0, "covered": 0})
        entry["n"] += r["n_fits"]
        entry["covered"] += int(round(r["coverage"] * r["n_fits"]))
    for entry in out.values():
        entry["coverage"] = entry["covered"] / entry["n"] if entry["n"] else float("nan")
    return out


# ----- pooled fits against a reference (truth or thesis) -----------------------------------


def truth_by_task(truth: dict, tasks: list[int]) -> dict[int, dict]:
    """Per task, the true normalised rewards, discounts and eta (mean over subjects) in
    :data:`MODULE_NAMES` order."""
    out = {}
    for task in tasks:
        per = [s[str(task)] for s in truth["subjects"].values() if str(task) in s]
        if not per:
            continue
        out[task] = {
            "normalized_rewards": np.mean([p["normalized_rewards"] for p in per], axis=0).tolist(),
            "discounts": np.mean([p["discounts"] for p in per], axis=0).tolist(),
            "eta": float(np.mean([p["eta"] for p in per])),
            "n_subjects": len(per),
        }
    return out


def recovery_rows(fits: dict[int, TaskFit], reference: dict[int, dict]) -> list[dict]:
    """Per task and module: recovered reward and discount, the reference (truth or thesis) and
    the differences; ``identifiable`` is False where the reference |reward| is below
    :data:`IDENTIFIABLE_REWARD` (the discount then has no effect on the policy)."""
    rows = []
    for task, fit in sorted(fits.items()):
        ref = reference.get(task)
        rewards, discounts = fit.vector("normalized_rewards"), fit.vector("discounts")
        at_bounds = set(fit.summary.get("at_bounds", []))
        for i, module in enumerate(MODULE_NAMES):
            ref_r = None if ref is None else float(ref["normalized_rewards"][i])
            ref_g = None if ref is None else float(ref["discounts"][i])
            rows.append(
                {
                    "task": task,
                    "module": module,
                    "reward": rewards[i],
                    "reference_reward": ref_r,
                    "reward_error": None if ref_r is None else rewards[i] - ref_r,
                    "discount": discounts[i],
                    "reference_discount": ref_g,
                    "discount_error": None if ref_g is None else discounts[i] - ref_g,
                    "identifiable": None if ref_r is None else abs(ref_r) >= IDENTIFIABLE_REWARD,
                    "discount_at_bound": f"{module}.discount" in at_bounds,
                }
            )
    return rows


def recovery_summary(rows: list[dict]) -> dict:
    """Largest and mean absolute errors (discounts: identifiable modules only)."""
    r = [abs(x["reward_error"]) for x in rows if x["reward_error"] is not None]
    g = [
        abs(x["discount_error"])
        for x in rows
        if x["discount_error"] is not None and x["identifiable"]
    ]
    return {
        "max_abs_reward_error": max(r) if r else None,
        "mean_abs_reward_error": float(np.mean(r)) if r else None,
        "max_abs_discount_error_identifiable": max(g) if g else None,
        "mean_abs_discount_error_identifiable": float(np.mean(g)) if g else None,
    }
