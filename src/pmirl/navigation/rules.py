"""Fitting the navigation model under several combination rules (:mod:`pmirl.arbitration`).

The building blocks of the rule comparisons (``pmirl reproduce arbitration`` and
``arbitration-recovery``): the navigation model with a rule (:func:`rule_model`), every rule
fitted to the same decisions with warm starts (:func:`fit_rules`), and K-fold cross-validation
over whole trials giving every rule's held-out score of every decision (:func:`cross_validate`).

Warm starts make the comparison fair to the nested rules: the state-dependent weights start at
the sum's optimum with the rewards doubled and every slope 0 (every gate 1/2: exactly the sum),
so their in-sample fit is never below the sum's; the soft schedule starts from the sum with the
rewards times the number of modules at temperature 0 (equal weights); the hard schedule, piecewise
constant in its urgencies (no gradient), is fitted by a local CMA-ES search from the soft
schedule's optimum that never ends below that start (:func:`fit_hard_schedule`).
The other rules use multi-start L-BFGS-B with the exact JAX gradient.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import numpy as np

from pmirl._threads import single_threaded_blas
from pmirl.arbitration import RULES, Rule
from pmirl.fitting import FitResult, hold_modules, unidentified_modules
from pmirl.model import ModularModel
from pmirl.navigation.decisions import NavigationDecisions
from pmirl.navigation.evaluate import decision_scores, trial_folds, trial_keys
from pmirl.navigation.fit import FitSettings, fit_decisions, navigation_model, policy_eta
from pmirl.objective import Objective
from pmirl.parallel import map_units


@dataclasses.dataclass(frozen=True)
class RuleFits:
    """Which rules are fitted and how.

    Attributes:
        rules: the rules, a subset of :data:`pmirl.arbitration.RULES` (fitted in that order:
            the sum first, the soft schedule before the hard one, for the warm starts).
        folds: cross-validation folds over trials (at most the number of trials).
        n_starts: L-BFGS starts besides the warm start.
        cmaes_evaluations: CMA-ES budget of the hard schedule.
    """

    rules: tuple[str, ...] = RULES
    folds: int = 5
    n_starts: int = 4
    cmaes_evaluations: int = 6000

    def __post_init__(self) -> None:
        unknown = [r for r in self.rules if r not in RULES]
        if unknown:
            raise ValueError(f"unknown rule(s) {unknown}; choose from {RULES}")
        object.__setattr__(self, "rules", tuple(r for r in RULES if r in self.rules))
        if self.folds < 2:
            raise ValueError(f"folds must be >= 2, got {self.folds}")
        if self.n_starts < 1 or self.cmaes_evaluations < 1:
            raise ValueError("n_starts and cmaes_evaluations must be >= 1")


def settings_from(cls: type, config, **given):
    """An instance of the dataclass ``cls``, each field read from ``config``'s attribute of the
    same name unless ``given``: how an experiment's flat Config becomes the library's settings
    (:class:`pmirl.navigation.arbitration_study.RuleStudy`).
    """
    names = [f.name for f in dataclasses.fields(cls)]
    return cls(**{n: given[n] if n in given else getattr(config, n) for n in names})


def rule_model(rule: str, base: ModularModel | None = None) -> ModularModel:
    """The navigation model (default :func:`navigation_model`) with the modules combined by
    ``rule``."""
    return dataclasses.replace(base or navigation_model(), rule=Rule(rule))


def warm_start(model: ModularModel, fits: dict[str, FitResult]) -> np.ndarray | None:
    """A start for ``model``'s rule from the fits made so far (module docstring), or None."""
    rule = model.rule.name
    source = {"schedule": "sum", "state-weights": "sum", "schedule-hard": "schedule"}.get(rule)
    if source not in fits:
        return None
    previous = fits[source]
    lo, hi = model.bounds.T
    if rule == "schedule-hard":  # the soft schedule without its temperature
        temperature = previous.model.parameter_names.index("schedule.temperature")
        return np.clip(np.delete(previous.params, temperature), lo, hi)
    rewards, discounts, radii, eta = (np.asarray(a) for a in previous.model.unpack(previous.params))
    factor = len(model.modules) if rule == "schedule" else 2.0
    theta = model.pack(rewards * factor, discounts, radii, eta=None if model.estimate_eta else eta)
    return np.clip(theta, lo, hi)


def fit_rule(
    data: NavigationDecisions,
    model: ModularModel,
    fits: dict[str, FitResult],
    settings: RuleFits,
    seed: int,
    weights: np.ndarray | None = None,
) -> FitResult:
    """Fit ``model`` (its rule) by L-BFGS (CMA-ES for the hard schedule), warm-started.

    Modules without an object in the fitted decisions are held first (as
    :func:`pmirl.fitting.fit` would), so that the warm start has the fitted layout.
    """
    missing = unidentified_modules(model, data.demos, weights)
    if missing:
        model = hold_modules(model, missing)
    x0 = warm_start(model, fits)
    if model.rule.name == "schedule-hard":
        return fit_hard_schedule(data, model, x0, settings, seed, weights)
    options = {"n_starts": settings.n_starts, "x0": x0}
    how = FitSettings(method="lbfgs", random_state=seed, options=options)
    return fit_decisions(data, model, how, weights=weights)


HARD_SIGMA0 = 0.02
"""CMA-ES's first step (unit cube) around the hard schedule's warm start: a local search."""


def fit_hard_schedule(
    data: NavigationDecisions,
    model: ModularModel,
    x0: np.ndarray | None,
    settings: RuleFits,
    seed: int,
    weights: np.ndarray | None = None,
) -> FitResult:
    """The hard schedule by CMA-ES, never ending below its warm start.

    Its likelihood is piecewise constant in the urgencies, so CMA-ES searches; but CMA-ES only
    evaluates samples *around* its mean, and with a wide first step (0.1 of every bound) all of
    them fell far below the warm start (on 2800 synthetic hard-schedule decisions: -4317 against
    -3644 at the start and -3634 at the truth). The search is local (:data:`HARD_SIGMA0`) from
    the soft schedule's optimum (which tends to the hard rule on hard-schedule data: its
    temperature goes to the upper bound), and the start is kept when nothing beats it.
    """
    if x0 is None:
        how = FitSettings(
            method="cmaes",
            random_state=seed,
            options={"max_evaluations": settings.cmaes_evaluations},
        )
        return fit_decisions(data, model, how, weights=weights)
    options = {"max_evaluations": settings.cmaes_evaluations, "x0": x0, "sigma0": HARD_SIGMA0}
    how = FitSettings(method="cmaes", random_state=seed, options=options)
    searched = fit_decisions(data, model, how, weights=weights)
    objective = Objective(model, getattr(data, "demos", data), weights=weights)
    ll, penalized = (float(v[0]) for v in objective.batch(np.asarray(x0)[None]))
    if penalized <= searched.objective:
        return searched
    return dataclasses.replace(
        searched,
        params=np.asarray(x0, dtype=np.float64),
        log_likelihood=ll,
        objective=penalized,
        message=f"{searched.message}; kept the warm start (CMA-ES found nothing better)",
    )


def fit_rules(
    data: NavigationDecisions, settings: RuleFits, seed: int, weights: np.ndarray | None = None
) -> dict[str, FitResult]:
    """Every rule of ``settings`` fitted to ``data`` (sum first: the others start from it)."""
    fits: dict[str, FitResult] = {}
    for rule in settings.rules:
        fits[rule] = fit_rule(data, rule_model(rule), fits, settings, seed, weights)
    return fits


def scores(fit: FitResult, data: NavigationDecisions) -> dict[str, np.ndarray]:
    """Per-decision log likelihood and angular difference of a fit on ``data``."""
    q = fit.model.q_values(fit.params, data.features)
    return decision_scores(q, policy_eta(fit.model, fit.params), data)


@dataclasses.dataclass(frozen=True)
class RulesJob:
    """Every rule of ``settings`` fitted to ``data`` (:func:`fit_rules`): one work unit
    (:func:`pmirl.parallel.map_units` with :func:`run_rules_job`).

    Attributes:
        data: the decisions.
        settings: which rules and how.
        seed: the fits' seed (part of the unit: the same wherever it runs).
        weights: per-decision weights (0 leaves a decision out: a cross-validation fold).
    """

    data: NavigationDecisions
    settings: RuleFits
    seed: int
    weights: np.ndarray | None = None


@single_threaded_blas
def run_rules_job(job: RulesJob, seed: int = 0) -> dict[str, FitResult]:
    """The fits of one :class:`RulesJob` (its own seed; ``seed``, the unit's, is not used).

    BLAS runs on one thread for the unit (:mod:`pmirl._threads`; in this process
    :func:`pmirl.parallel.map_units` holds that around all its units): with the limit set and
    restored between units (multi-threaded OpenBLAS waking up in between) a reduced
    arbitration recovery took 7 to 15 s instead of about 1 s (measured at load 9).
    """
    return fit_rules(job.data, job.settings, job.seed, job.weights)


def fold_jobs(
    data: NavigationDecisions, settings: RuleFits, seed: int
) -> tuple[np.ndarray, dict[int, RulesJob]]:
    """The trials' folds (K of whole trials, at most one per trial) and each fold's refit
    (the other folds' decisions, seed ``seed + 1 + fold``)."""
    n_trials = np.unique(trial_keys(data)).size
    folds = trial_folds(data, min(settings.folds, n_trials), seed)
    jobs = {
        int(f): RulesJob(data, settings, seed + 1 + int(f), (folds != f).astype(float))
        for f in np.unique(folds)
    }
    return folds, jobs


def held_out_scores(
    data: NavigationDecisions,
    settings: RuleFits,
    folds: np.ndarray,
    fold_fits: Mapping[int, dict[str, FitResult]],
) -> dict[str, dict[str, np.ndarray]]:
    """Every rule's per-decision scores on each fold's held-out decisions, from the fold's
    refit (:func:`fold_jobs`)."""
    out = {
        r: {"log_likelihood": np.zeros(len(data)), "angle": np.zeros(len(data))}
        for r in settings.rules
    }
    for f, fits in fold_fits.items():
        test = np.flatnonzero(folds == f)
        held_out = data.subset(test)
        for rule, fit in fits.items():
            s = scores(fit, held_out)
            out[rule]["log_likelihood"][test] = s["log_likelihood"]
            out[rule]["angle"][test] = s["angular_difference_deg"]
    return out


def cross_validate(
    data: NavigationDecisions,
    settings: RuleFits,
    seed: int,
    advance: Callable[[], None] | None = None,
) -> dict[str, dict[str, np.ndarray]]:
    """Held-out per-decision scores of every rule: K folds of whole trials, each refitted.

    Each fold's refit is a work unit (:func:`pmirl.parallel.map_units`): in this process, or on
    the Dask cluster of an enclosing :func:`pmirl.parallel.cluster` block.
    """
    folds, jobs = fold_jobs(data, settings, seed)
    return held_out_scores(data, settings, folds, map_units(run_rules_job, jobs, advance=advance))


def per_trial(values: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Sums of ``values`` per trial key, in sorted key order."""
    unique, index = np.unique(keys, return_inverse=True)
    return np.bincount(index, weights=values, minlength=unique.size)
