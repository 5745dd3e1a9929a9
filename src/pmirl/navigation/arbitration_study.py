"""Comparing combination rules on walking trials: real-data scores and model recovery.

The library side of ``pmirl reproduce arbitration`` and ``arbitration-recovery``
(:mod:`pmirl.navigation.rules` fits the rules): per task, every rule's in-sample information
criteria, cross-validated log likelihood over trials with the paired standard error of its
difference to the sum (:func:`pmirl.population.compare.paired_difference`), angular difference,
and the walking agents' hits on the human scenes (:func:`pooled_results`,
:func:`subject_results`); synthetic data sets generated under each rule, every rule fitted and
the winner by cross-validated likelihood (:func:`one_dataset`, :func:`confusion`), with the
generating rule's parameter recovery (:func:`recovery_summary`).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pmirl._checks import check_choice
from pmirl._threads import single_threaded_blas
from pmirl.data.trial import Trial
from pmirl.fitting import FitResult
from pmirl.model import ModularModel
from pmirl.navigation.agents import ModularAgent
from pmirl.navigation.decisions import NavigationConfig, NavigationDecisions, decisions
from pmirl.navigation.evaluate import trial_keys
from pmirl.navigation.rules import (
    RuleFits,
    RulesJob,
    cross_validate,
    fit_rules,
    fold_jobs,
    held_out_scores,
    per_trial,
    rule_model,
    scores,
)
from pmirl.navigation.scenes import generate_scene
from pmirl.navigation.simulate import DEFAULT_ETA, SAMPLING, agent_walks, trial_hits, walk
from pmirl.population.compare import paired_difference
from pmirl.report import spawn_seeds
from pmirl.thesis import FIGURE_4_4

BY = ("pooled", "subject")
"""The groupings of the rule fits: all subjects' decisions of a task, or each subject's."""


@dataclass(frozen=True)
class RuleStudy:
    """How the rules are compared on human trials.

    Attributes:
        fits: which rules and how they are fitted.
        navigation: the decisions' and walkers' feature settings.
        subject_cv: cross-validate the per-subject fits too (each subject over its own trials).
        walks_per_trial: walks per human trial and rule (softmax sampling; greedy: 1).
        sampling: the agents' action choice, ``"softmax"`` or ``"greedy"``.
        max_steps_factor: a walk stops after this many times the human's steps.
    """

    fits: RuleFits = field(default_factory=RuleFits)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    subject_cv: bool = True
    walks_per_trial: int = 2
    sampling: str = "softmax"
    max_steps_factor: float = 2.0

    def __post_init__(self) -> None:
        check_choice("sampling", self.sampling, SAMPLING, "RuleStudy")
        if self.walks_per_trial < 0:
            raise ValueError(f"walks_per_trial must be >= 0, got {self.walks_per_trial}")


@dataclass(frozen=True)
class RuleRecovery:
    """How the synthetic data sets of the model recovery are made and fitted.

    Attributes:
        fits: which rules (generating and fitted) and how they are fitted.
        navigation: the features' and walkers' settings.
        n_trials: walks per data set; n_subjects: subject labels they are dealt to.
        max_steps: steps before a walk gives up.
        truth: the generating parameters, ``"fitted"`` or ``"thesis"`` (:func:`true_theta`).
        tie_se: the winner is the simplest rule within this many paired standard errors of
            the best cross-validated one (:func:`parsimonious_winner`; 0: the best).
    """

    fits: RuleFits = field(default_factory=RuleFits)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    n_trials: int = 32
    n_subjects: int = 4
    max_steps: int = 400
    truth: str = "fitted"
    tie_se: float = 1.0


# ----- real data -------------------------------------------------------------------------------


def information(fits: Sequence[FitResult]) -> dict[str, float]:
    """In-sample log likelihood, fitted parameters ``k``, AIC and BIC of one or more fits
    (per subject: summed, ``k`` added; ``N`` the decisions of all of them)."""
    ll = float(sum(f.log_likelihood for f in fits))
    k = int(sum(f.model.n_parameters for f in fits))
    n = int(sum(f.n_decisions for f in fits))
    return {
        "log_likelihood": ll,
        "n_parameters": k,
        "aic": 2 * k - 2 * ll,
        "bic": k * math.log(max(n, 1)) - 2 * ll,
    }


def cv_columns(cv: dict, keys: np.ndarray, rule: str) -> dict[str, float]:
    """Cross-validated log likelihood, its difference to the sum with the paired standard error
    over trials, and the cross-validated angular difference, of ``rule``."""
    mine = per_trial(cv[rule]["log_likelihood"], keys)
    diff = paired_difference(mine, per_trial(cv["sum"]["log_likelihood"], keys))
    return {
        "cv_log_likelihood": float(mine.sum()),
        "cv_log_likelihood_vs_sum": diff["difference"],
        "cv_log_likelihood_se_vs_sum": diff["se"] if rule != "sum" else 0.0,
        "cv_angular_difference_deg": float(np.mean(cv[rule]["angle"])),
    }


def hit_columns(walks: list[dict]) -> dict[str, float]:
    """Targets and obstacles hit per trial (mean over trials of the mean over walks)."""
    if not walks:
        nan = float("nan")
        return {"targets_hit_per_trial": nan, "obstacles_hit_per_trial": nan}
    trials = sorted({(w["subject"], w["trial"]) for w in walks})
    out = {}
    for measure in ("targets_hit", "obstacles_hit"):
        per = [
            np.mean([w[measure] for w in walks if (w["subject"], w["trial"]) == t]) for t in trials
        ]
        out[f"{measure}_per_trial"] = float(np.mean(per))
    reached = [w["reached_end"] for w in walks if w.get("reached_end") is not None]
    out["reached_end_share"] = float(np.mean(reached)) if reached else None
    return out


def walk_records(task, rule, by, humans: Sequence[Trial], fit_of, settings: RuleStudy, seeds):
    """Walks of ``rule``'s agent through each human scene; ``fit_of(trial)`` gives the fit."""
    n_walks = 1 if settings.sampling == "greedy" else settings.walks_per_trial
    records = []
    for human, seed in zip(humans, seeds, strict=True):
        fit = fit_of(human)
        agent = ModularAgent(fit.model, fit.params)
        walk_seeds = spawn_seeds(seed, n_walks)
        for w, trial in enumerate(
            agent_walks(
                human,
                agent,
                settings.navigation,
                settings.sampling,
                walk_seeds,
                settings.max_steps_factor,
                label=f"{rule}:",
            )
        ):
            records.append(
                {
                    "task": task,
                    "rule": rule,
                    "by": by,
                    "subject": human.subject,
                    "trial": human.trial,
                    "walk": w,
                    **trial_hits(trial),
                    "n_steps": int(trial.meta["n_steps"]),
                    "reached_end": bool(trial.meta["reached_end"]),
                    "_trial": trial,
                }
            )
    return records


def human_records(task: int, humans: Sequence[Trial]) -> list[dict]:
    """The humans' own hits, as walk records (``rule="human"``)."""
    return [
        {
            "task": task,
            "rule": "human",
            "by": "human",
            "subject": h.subject,
            "trial": h.trial,
            "walk": 0,
            **trial_hits(h),
            "n_steps": h.n_samples - 1,
            "reached_end": None,
            "_trial": h,
        }
        for h in humans
    ]


# ----- one task ----------------------------------------------------------------------------------


def _row(task, rule, by, data, fits: Sequence[FitResult], cv, keys, angle, walks) -> dict:
    return {
        "task": task,
        "rule": rule,
        "by": by,
        "n_decisions": len(data),
        "n_trials": int(np.unique(keys).size),
        **information(fits),
        **cv_columns(cv, keys, rule),
        "angular_difference_deg": angle,
        **hit_columns(walks),
    }


def _fit_summary(task, by, subject, fits: dict[str, FitResult]) -> list[dict]:
    return [
        {
            "task": task,
            "by": by,
            "subject": subject,
            "rule": rule,
            "parameters": f.model.named(f.params),
            "log_likelihood": f.log_likelihood,
            "converged": f.converged,
            "optimizer": f.optimizer,
            "not_identified": list(f.not_identified),
        }
        for rule, f in fits.items()
    ]


def group_jobs(data: NavigationDecisions, fits: RuleFits, seed: int, cv: bool) -> dict:
    """The work units of one group's fits (:class:`pmirl.navigation.rules.RulesJob`): every
    rule on all its decisions (key ``("fit",)``) and, with ``cv``, each fold's refit
    (``("fold", f)``, :func:`pmirl.navigation.rules.fold_jobs`)."""
    jobs: dict = {("fit",): RulesJob(data, fits, seed)}
    if cv:
        jobs.update({("fold", f): job for f, job in fold_jobs(data, fits, seed)[1].items()})
    return jobs


def _group_cv(data: NavigationDecisions, fits: RuleFits, seed: int, done, prefix) -> dict:
    """The held-out scores of one group from its fold refits ``done[(*prefix, "fold", f)]``."""
    folds, jobs = fold_jobs(data, fits, seed)
    return held_out_scores(data, fits, folds, {f: done[(*prefix, "fold", f)] for f in jobs})


def subject_index(data: NavigationDecisions) -> dict[str, np.ndarray]:
    """Each subject's rows of ``data``, in sorted subject order."""
    subject = np.asarray(data.groups["subject"]).astype(str)
    return {str(s): np.flatnonzero(subject == s) for s in sorted(set(subject))}


def task_jobs(data: NavigationDecisions, settings: RuleStudy, seed: int, by=BY) -> dict:
    """Every fit of one task as a work unit, by ``("pooled", None, ...)`` and
    ``("subject", s, ...)`` keys (:func:`group_jobs`; per subject, cross-validated with
    ``settings.subject_cv``)."""
    jobs = {}
    if "pooled" in by:
        pooled = group_jobs(data, settings.fits, seed, True)
        jobs.update({("pooled", None, *k): job for k, job in pooled.items()})
    if "subject" in by:
        for s, index in subject_index(data).items():
            mine = group_jobs(data.subset(index), settings.fits, seed, settings.subject_cv)
            jobs.update({("subject", s, *k): job for k, job in mine.items()})
    return jobs


def pooled_results(task, humans, data, settings: RuleStudy, seed: int, done: dict):
    """Rows, fit summaries and walks of the pooled fits of one task (``done``: the results of
    the task's :func:`task_jobs`)."""
    keys = trial_keys(data)
    fits = done[("pooled", None, "fit")]
    cv = _group_cv(data, settings.fits, seed, done, ("pooled", None))
    rows, walks = [], []
    seeds = spawn_seeds(seed + 101, len(humans))
    for rule, fit in fits.items():
        mine = walk_records(task, rule, "pooled", humans, lambda h, f=fit: f, settings, seeds)
        angle = float(np.mean(scores(fit, data)["angular_difference_deg"]))
        rows.append(_row(task, rule, "pooled", data, [fit], cv, keys, angle, mine))
        walks += mine
    return rows, _fit_summary(task, "pooled", None, fits), walks


def subject_results(task, humans, data, settings: RuleStudy, seed: int, done: dict):
    """Rows (summed over subjects), fit summaries and walks of the per-subject fits of one
    task; with ``settings.subject_cv`` each subject is cross-validated over its own trials (else
    the rows' cross-validated columns are NaN). ``done``: the results of the task's
    :func:`task_jobs`."""
    keys = trial_keys(data)
    rules = settings.fits.rules
    cv = {r: {"log_likelihood": np.zeros(len(data)), "angle": np.zeros(len(data))} for r in rules}
    fits, summaries, angle = {}, [], {r: np.zeros(len(data)) for r in rules}
    for s, index in subject_index(data).items():
        part = data.subset(index)
        fits[s] = done[("subject", s, "fit")]
        for rule, fit in fits[s].items():
            angle[rule][index] = scores(fit, part)["angular_difference_deg"]
        held_out = (
            _group_cv(part, settings.fits, seed, done, ("subject", s))
            if settings.subject_cv
            else {}
        )
        for rule in rules:
            nan = np.full(index.size, np.nan)
            cv[rule]["log_likelihood"][index] = held_out.get(rule, {}).get("log_likelihood", nan)
            cv[rule]["angle"][index] = held_out.get(rule, {}).get("angle", nan)
        summaries += _fit_summary(task, "subject", s, fits[s])
    rows, walks = [], []
    seeds = spawn_seeds(seed + 202, len(humans))
    for rule in rules:
        mine = walk_records(
            task,
            rule,
            "subject",
            humans,
            lambda h, r=rule: fits[str(h.subject)][r],
            settings,
            seeds,
        )
        chosen = [fits[s][rule] for s in sorted(fits)]
        rows.append(
            _row(task, rule, "subject", data, chosen, cv, keys, float(np.mean(angle[rule])), mine)
        )
        walks += mine
    return rows, summaries, walks


# ----- model recovery ---------------------------------------------------------------------------


TASK = 4
TRUE_PARAMETERS: dict[str, dict] = {
    "sum": {"reward_scale": 1.0, "rule": None},
    "schedule": {"reward_scale": 3.0, "rule": (3.0, 0.5, -0.5)},
    "schedule-hard": {"reward_scale": 3.0, "rule": (0.5, -0.5)},
    "state-weights": {"reward_scale": 1.5, "rule": (1.5, 4.0, 1.0, 6.0, 4.0, 1.0)},
}
"""Per rule: the factor on the thesis's task-4 scaled rewards (the scheduled Q is a convex
combination of module Qs, about a third of the sum) and the rule's parameters
(:meth:`pmirl.arbitration.Rule.parameters` order): soft schedule at 3 per metre with the
obstacle 0.5 m more urgent and the path 0.5 m less; targets weighted within about 1.5 m,
obstacles within 1 m, the path nearly always."""


FITTED_PARAMETERS: dict[str, dict] = {
    "schedule": {
        "rewards": (24.47, -34.75, 222.35),
        "discounts": (0.28, 0.1, 0.9),
        "rule": (1.25, -0.98, 0.21),
    },
    "schedule-hard": {
        "rewards": (24.47, -34.75, 222.35),
        "discounts": (0.28, 0.1, 0.9),
        "rule": (-0.98, 0.21),
    },
    "state-weights": {
        "rewards": (7.75, -13.75, 117.93),
        "discounts": (0.9, 0.1, 0.1),
        "rule": (4.99, 4.25, 0.42, -4.91, 0.64, -8.54),
    },
}
"""Truths taken from the rules' pooled fits on the real data (``pmirl reproduce arbitration``,
docs/arbitration.md): the soft schedule of task 4 (where it did best; the hard schedule keeps its
urgencies), the state-dependent weights of task 1 (where they did best). Scaled rewards
``eta * r``; the sum keeps the thesis's task-4 parameters (:data:`TRUE_PARAMETERS`)."""
TRUTHS = ("fitted", "thesis")


def true_theta(rule: str, model: ModularModel, truth: str = "fitted") -> np.ndarray:
    """The generating parameters of ``rule`` for ``model``: ``"fitted"`` (the rule's fit on the
    real data, :data:`FITTED_PARAMETERS`; the thesis's for the sum) or ``"thesis"`` (the
    thesis's task-4 parameters with the rule parameters of :data:`TRUE_PARAMETERS`)."""
    if truth not in TRUTHS:
        raise ValueError(f"truth must be one of {TRUTHS}, got {truth!r}")
    if truth == "fitted" and rule in FITTED_PARAMETERS:
        spec = FITTED_PARAMETERS[rule]
        return model.pack(spec["rewards"], spec["discounts"], rule_params=spec["rule"])
    spec = TRUE_PARAMETERS[rule]
    rewards = np.asarray(FIGURE_4_4[TASK]["rewards"]) * DEFAULT_ETA[TASK] * spec["reward_scale"]
    discounts = FIGURE_4_4[TASK]["discounts"]
    return model.pack(rewards, discounts, rule_params=spec["rule"])


def synthetic_trials(model, theta, settings: RuleRecovery, seed: int) -> list[Trial]:
    """``n_trials`` walks of the agent through fresh random scenes (softmax sampling)."""
    agent = ModularAgent(model, theta)
    trials = []
    for j, s in enumerate(spawn_seeds(seed, settings.n_trials)):
        scene_seed, walk_seed = spawn_seeds(s, 2)
        trials.append(
            walk(
                generate_scene(scene_seed),
                agent,
                settings.navigation,
                seed=walk_seed,
                max_steps=settings.max_steps,
                subject=f"s{j % settings.n_subjects + 1}",
                trial=j // settings.n_subjects + 1,
                task=TASK,
            )
        )
    return trials


def _chain(rule: str, rules: tuple[str, ...]) -> tuple[str, ...]:
    """The rules fitted before ``rule`` for its warm start, and ``rule``."""
    before = {"schedule-hard": ("sum", "schedule"), "sum": ()}.get(rule, ("sum",))
    return tuple(r for r in rules if r in before or r == rule)


def one_dataset(
    rule: str, index: int, settings: RuleRecovery, seed: int
) -> tuple[dict, list[dict]]:
    """Generate one data set under ``rule``, cross-validate every rule, fit ``rule`` itself."""
    model = rule_model(rule)
    theta = true_theta(rule, model, settings.truth)
    data, _ = decisions(synthetic_trials(model, theta, settings, seed), settings.navigation)
    fold_seed, fit_seed = spawn_seeds(seed + 1, 2)
    cv = cross_validate(data, settings.fits, fold_seed)
    totals = {r: float(v["log_likelihood"].sum()) for r, v in cv.items()}
    keys = trial_keys(data)
    trials = {r: per_trial(v["log_likelihood"], keys) for r, v in cv.items()}
    sizes = {r: rule_model(r).n_parameters for r in cv}
    own = dataclasses.replace(settings.fits, rules=_chain(rule, settings.fits.rules))
    fitted = fit_rules(data, own, fit_seed)[rule]
    fitted_values = dict(zip(fitted.model.parameter_names, fitted.params, strict=True))
    recovery = [
        {
            "rule": rule,
            "dataset": index,
            "parameter": name,
            "true": float(value),
            "fitted": float(fitted_values.get(name, np.nan)),
        }
        for name, value in zip(model.parameter_names, theta, strict=True)
    ]
    record = {
        "rule": rule,
        "dataset": index,
        "n_decisions": len(data),
        "cv_log_likelihood": totals,
        "cv_log_likelihood_per_trial": {r: v.tolist() for r, v in trials.items()},
        "n_parameters": sizes,
        "winner_by_cv": max(totals, key=totals.get),
        "winner": parsimonious_winner(trials, sizes, settings.tie_se),
    }
    return record, recovery


@single_threaded_blas
def dataset_unit(unit: tuple, seed: int = 0) -> tuple[dict, list[dict]]:
    """:func:`one_dataset` of ``unit = (rule, index, settings, seed)``: a work unit
    (:func:`pmirl.parallel.map_units`) with its own seed (the unit's ``seed`` is not used);
    one BLAS thread (:func:`pmirl.navigation.rules.run_rules_job` says why)."""
    rule, index, settings, own_seed = unit
    return one_dataset(rule, index, settings, own_seed)


def parsimonious_winner(
    per_trial_ll: dict[str, np.ndarray], n_parameters: dict[str, int], tie_se: float = 1.0
) -> str:
    """The rule chosen by the one-standard-error rule (Hastie, Tibshirani & Friedman, *The
    Elements of Statistical Learning*, 7.10): among the rules whose cross-validated log
    likelihood is within ``tie_se`` paired standard errors (over trials,
    :func:`pmirl.population.compare.paired_difference`) of the best one's, the one with the
    fewest parameters (then the higher likelihood). ``tie_se = 0``: the best by CV alone.

    Why: the rules are nested or nearly so (the soft schedule at temperature 0 is the sum with
    its rewards divided by the number of modules, state weights with slope 0 are the sum with
    halved rewards, the soft schedule at a high temperature is the hard one), so on data of
    the simpler rule the richer one matches it up to noise, and the best CV score alone picks
    either (in the first recovery run the sum's data went half to the soft schedule, by 1.1 and
    8.2 log-likelihood units).
    """
    if tie_se < 0:
        raise ValueError(f"tie_se must be >= 0, got {tie_se}")
    best = max(per_trial_ll, key=lambda r: float(np.sum(per_trial_ll[r])))
    close = []
    for rule, values in per_trial_ll.items():
        diff = paired_difference(values, per_trial_ll[best])
        se = diff["se"] if np.isfinite(diff["se"]) else 0.0
        if diff["difference"] >= -tie_se * se:
            close.append(rule)
    return min(close, key=lambda r: (n_parameters[r], -float(np.sum(per_trial_ll[r]))))


def confusion(records: list[dict], rules: tuple[str, ...], winner: str = "winner") -> dict:
    """``rules``, ``counts`` and ``matrix`` (fractions; rows = generating rule) of the records'
    ``winner`` (the parsimonious winner; ``"winner_by_cv"``: the best by CV alone)."""
    counts = np.zeros((len(rules), len(rules)), dtype=np.int64)
    for r in records:
        counts[rules.index(r["rule"]), rules.index(r[winner])] += 1
    totals = counts.sum(axis=1, keepdims=True)
    matrix = counts / np.where(totals > 0, totals, 1)
    return {
        "rules": list(rules),
        "matrix": matrix.tolist(),
        "counts": counts.tolist(),
        "n_datasets": totals[:, 0].tolist(),
        "diagonal": np.diag(matrix).tolist(),
    }


def recovery_summary(rows: list[dict]) -> list[dict]:
    """Per rule and parameter: true value, mean and SD of the fitted values, RMSE."""
    out = []
    for rule, parameter in dict.fromkeys((r["rule"], r["parameter"]) for r in rows):
        mine = [r for r in rows if r["rule"] == rule and r["parameter"] == parameter]
        fitted = np.array([r["fitted"] for r in mine])
        true = mine[0]["true"]
        out.append(
            {
                "rule": rule,
                "parameter": parameter,
                "true": true,
                "fitted_mean": float(np.mean(fitted)),
                "fitted_sd": float(np.std(fitted, ddof=1)) if fitted.size > 1 else float("nan"),
                "rmse": float(np.sqrt(np.mean((fitted - true) ** 2))),
            }
        )
    return out


# ----- PSIS-LOO per rule -------------------------------------------------------------------------


NOT_SAMPLED = {
    "schedule-hard": "not sampled: piecewise constant in its urgencies (no gradient for NUTS)"
}
"""Rules PSIS-LOO skips, with the reason recorded in their rows."""
LOO_COLUMNS = (
    "loo_elpd",
    "loo_elpd_se",
    "loo_elpd_vs_sum",
    "loo_elpd_se_vs_sum",
    "loo_pareto_k_max",
    "loo_pareto_k_over_0_7",
    "loo_r_hat_max",
    "loo_divergences",
    "loo_note",
)


def bayes_missing() -> str | None:
    """Why PSIS-LOO cannot run here (NumPyro or ArviZ not importable), or None."""
    import importlib.util

    missing = [m for m in ("numpyro", "arviz") if importlib.util.find_spec(m) is None]
    if not missing:
        return None
    return f"{' and '.join(missing)} not installed: pip install 'pmirl[bayes]' for PSIS-LOO"


def _loo_of(data, rule: str, sampler) -> dict:
    """The pooled posterior of ``rule`` on ``data`` and its PSIS-LOO over trials."""
    from pmirl.population.compare import psis_loo
    from pmirl.population.infer import infer

    post = infer(data, rule_model(rule), "pooled", sampler, warn=False)
    with warnings.catch_warnings():  # ArviZ's high-k warning: k is reported in the row
        warnings.filterwarnings("ignore", "Estimated shape parameter of Pareto", UserWarning)
        loo = psis_loo(post.idata)
    k = np.asarray(loo["pareto_k"].values, dtype=np.float64)
    return {
        "pointwise": np.asarray(loo["loo_i"].values, dtype=np.float64),
        "loo_elpd": float(loo["elpd_loo"]),
        "loo_elpd_se": float(loo["se"]),
        "loo_pareto_k_max": float(np.max(k)),
        "loo_pareto_k_over_0_7": int((k > 0.7).sum()),
        "loo_r_hat_max": post.diagnostics["r_hat_max"],
        "loo_divergences": post.diagnostics["divergences"],
        "loo_note": "; ".join(post.diagnostics["problems"]),
    }


def loo_rules(demos, groups, rules: Sequence[str], sampler) -> dict[str, dict]:
    """PSIS-LOO over trials of each rule's pooled population model (one task's decisions).

    Each rule that NUTS can sample (not :data:`NOT_SAMPLED`) is sampled with
    :func:`pmirl.population.infer.infer` (``variant="pooled"``: one parameter vector for all
    subjects, eq. 2.5 as the likelihood) and scored by :func:`pmirl.population.compare.psis_loo`
    (leave one trial out). Its difference to the sum is the paired sum of per-trial elpd
    differences with the standard error ``sqrt(T var(d_t))`` (as :func:`arviz.compare`).

    Args:
        demos: the task's decisions (:attr:`pmirl.navigation.decisions.NavigationData.demos`).
        groups: subject -> group (or None), as :func:`pmirl.population.data.population_data`.
        rules: the rules (``"sum"`` is always scored: the reference).
        sampler: NUTS settings (:class:`pmirl.population.infer.Sampler`).

    Returns:
        Per rule the :data:`LOO_COLUMNS` (None where not computed; ``loo_note`` says why, or
        lists the sampler's diagnostic problems).
    """
    from pmirl.population.data import population_data

    data = population_data(demos, groups)
    sampled = [r for r in dict.fromkeys(("sum", *rules)) if r not in NOT_SAMPLED]
    done = {r: _loo_of(data, r, sampler) for r in sampled}
    out = {}
    for rule in rules:
        if rule not in done:
            out[rule] = {**dict.fromkeys(LOO_COLUMNS), "loo_note": NOT_SAMPLED[rule]}
            continue
        diff = paired_difference(done[rule]["pointwise"], done["sum"]["pointwise"])
        out[rule] = {k: v for k, v in done[rule].items() if k != "pointwise"}
        out[rule]["loo_elpd_vs_sum"] = diff["difference"]
        out[rule]["loo_elpd_se_vs_sum"] = diff["se"] if rule != "sum" else 0.0
    return out
