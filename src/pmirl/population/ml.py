"""Maximum-likelihood model comparison: AIC, BIC and cross-validated log likelihood per trial.

For the maximum-likelihood fits (:func:`pmirl.fitting.fit`, eq. 2.5) of a model, pooled over
subjects or per subject:

- :func:`information_criteria`: in-sample log likelihood, the number of fitted parameters
  ``k`` (``D`` pooled, ``S * D`` per subject), ``AIC = 2k - 2 LL`` and ``BIC = k ln N - 2 LL``
  with ``N`` the number of decisions;
- :func:`cv_trial_log_likelihood`: the held-out log likelihood of every trial under K-fold
  cross-validation over trials (:func:`trial_folds`; each fold refits on the other trials, the
  held-out decisions weighted 0);
- :func:`ml_comparison`: both for several models, and the difference of each model's CV log
  likelihood to the best one with its paired standard error over trials
  (:func:`pmirl.population.compare.paired_difference`), so that module importance
  (thesis Table 4.2) gets an uncertainty.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from pmirl._jax import jnp
from pmirl.fitting import fit
from pmirl.model import ModularModel
from pmirl.objective import Objective
from pmirl.population.compare import paired_difference
from pmirl.population.data import PopulationData
from pmirl.population.pointwise import prepare, trial_log_likelihood

BY = ("subject", "pooled")


def _subject_thetas(
    data: PopulationData, model: ModularModel, by: str, weights: np.ndarray, seed: int, **options
) -> tuple[np.ndarray, float]:
    """``[S, D]`` ML parameters (one row per subject, or the pooled fit repeated) and the
    weighted in-sample log likelihood."""
    if by not in BY:
        raise ValueError(f"by must be one of {BY}, got {by!r}")
    settings = {"n_starts": 4, **options}
    if by == "pooled":
        result = fit(
            model,
            data.demos,
            "lbfgs",
            random_state=seed,
            objective=Objective(model, data.demos, weights=weights),
            **settings,
        )
        return np.repeat(result.params[None], data.n_subjects, axis=0), result.log_likelihood
    thetas, total = [], 0.0
    for s in range(data.n_subjects):
        mask = data.subject_index == s
        demos = data.demos.subset(mask)
        result = fit(
            model,
            demos,
            "lbfgs",
            random_state=seed,
            objective=Objective(model, demos, weights=weights[mask]),
            **settings,
        )
        thetas.append(result.params)
        total += result.log_likelihood
    return np.array(thetas), total


def information_criteria(
    data: PopulationData, model: ModularModel, by: str = "subject", seed: int = 0, **options
) -> dict[str, float]:
    """In-sample log likelihood, ``k``, ``n``, AIC and BIC of the ML fit(s)."""
    _, ll = _subject_thetas(data, model, by, np.ones(len(data)), seed, **options)
    k = model.n_parameters * (data.n_subjects if by == "subject" else 1)
    n = len(data)
    return {
        "log_likelihood": float(ll),
        "k": int(k),
        "n": int(n),
        "aic": float(2 * k - 2 * ll),
        "bic": float(k * np.log(n) - 2 * ll),
    }


def trial_folds(data: PopulationData, n_folds: int, seed: int = 0) -> np.ndarray:
    """``[T]`` fold of each trial: each subject's trials dealt in random order over the folds,
    so every fold holds trials of every subject (with at least ``n_folds`` trials each)."""
    if n_folds < 2:
        raise ValueError(f"n_folds must be >= 2, got {n_folds}")
    rng = np.random.default_rng(seed)
    folds = np.empty(data.n_trials, dtype=np.int64)
    for s in range(data.n_subjects):
        trials = np.flatnonzero(data.subject_of_trial == s)
        folds[rng.permutation(trials)] = np.arange(trials.size) % n_folds
    return folds


def cv_trial_log_likelihood(
    data: PopulationData,
    model: ModularModel,
    folds: np.ndarray,
    by: str = "subject",
    seed: int = 0,
    **options,
) -> np.ndarray:
    """``[T]`` held-out log likelihood of each trial under cross-validation over trials.

    Args:
        data: the decisions.
        model: the model fitted on every fold's other trials (eq. 2.5, weights 0 on the held-out
            decisions).
        folds: ``[T]`` fold of each trial (:func:`trial_folds`); one assignment shared by every
            compared model keeps their differences paired.
        by: ``"subject"`` (a fit per subject) or ``"pooled"``.
        seed: the fits' seed.
        **options: further :func:`pmirl.fitting.fit` options (``n_starts``, default 4).
    """
    folds = np.asarray(folds)
    if folds.shape != (data.n_trials,):
        raise ValueError(f"folds: expected one fold per trial ({data.n_trials}), got {folds.shape}")
    arrays = prepare(model, data)
    out = np.full(data.n_trials, np.nan)
    for f in np.unique(folds):
        held = np.flatnonzero(folds == f)
        thetas, _ = _subject_thetas(data, model, by, data.without_trials(held), seed, **options)
        ll = np.asarray(trial_log_likelihood(model, jnp.asarray(thetas), arrays, data.n_trials))
        out[held] = ll[held]
    return out


def ml_comparison(
    data: PopulationData,
    models: Mapping[str, ModularModel],
    by: str = "subject",
    n_folds: int = 4,
    seed: int = 0,
    **options,
) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    """AIC, BIC and CV log likelihood of each model, with the CV difference to the best model
    and its paired standard error over trials.

    Returns:
        The table (one row per model, best CV first) and each model's ``[T]`` held-out trial
        log likelihoods.
    """
    rows, pointwise = [], {}
    folds = trial_folds(data, n_folds, seed)
    for name, model in models.items():
        ic = information_criteria(data, model, by, seed, **options)
        cv = cv_trial_log_likelihood(data, model, folds, by, seed, **options)
        pointwise[name] = cv
        rows.append({"model": name, **ic, "cv_log_likelihood": float(cv.sum())})
    table = pd.DataFrame(rows).sort_values("cv_log_likelihood", ascending=False)
    best = table["model"].iloc[0]
    diffs = [paired_difference(pointwise[m], pointwise[best]) for m in table["model"]]
    table["cv_difference"] = [d["difference"] for d in diffs]
    table["cv_difference_se"] = [d["se"] for d in diffs]
    return table.reset_index(drop=True), pointwise
