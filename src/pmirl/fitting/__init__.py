"""Fitting: one interface over several optimizers, one result type.

``fit(model, demos, method=...)`` binds the objective once (geometry precomputed), runs the
optimizer and optionally attaches likelihood-based intervals.

A module with no object at any fitted decision (a path-following task whose files list no
path) does not enter the likelihood (eq. 2.1: absent objects contribute nothing), so its reward
and discount are not identified: :func:`fit` holds them fixed (reward 0, so the module adds
nothing to Q), fits the other modules, and says so in :attr:`FitResult.not_identified`; the
result reports those parameters as NaN, never as a number.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from pmirl._jax import require_x64
from pmirl._threads import single_threaded_blas
from pmirl.features import Demonstrations
from pmirl.fitting.cmaes import fit_cmaes
from pmirl.fitting.intervals import hessian_intervals, profile_intervals, profile_likelihood
from pmirl.fitting.lbfgs import fit_lbfgs
from pmirl.fitting.lockstep import fit_lbfgs_many
from pmirl.fitting.result import FitResult
from pmirl.fitting.stack import seeds_for
from pmirl.model import ModularModel
from pmirl.objective import Objective

METHODS = ("cmaes", "lbfgs")
INTERVAL_METHODS = ("profile", "hessian")


def unidentified_modules(
    model: ModularModel, demos: Demonstrations, weights: np.ndarray | None = None
) -> tuple[str, ...]:
    """Modules of ``model`` with no present object at any decision of positive weight.

    Their parameters do not change the likelihood (eq. 2.1, 2.5), so no data determine them.
    A module whose name the features lack is left to :meth:`ModularModel.prepare` to report.
    """
    features = demos.features
    used = np.ones(len(demos), dtype=bool) if weights is None else np.asarray(weights) > 0
    present = features.present[used]
    index = {name: i for i, name in enumerate(features.module_names)}
    return tuple(
        m.name
        for m in model.modules
        if m.name in index and not present[:, features.module_of == index[m.name]].any()
    )


def hold_modules(model: ModularModel, names: tuple[str, ...]) -> ModularModel:
    """``model`` with the modules ``names`` held fixed at reward 0 (they add nothing to Q)."""
    modules = tuple(
        dataclasses.replace(
            m,
            fixed_reward=0.0,
            fixed_discount=1.0 if m.fixed_discount is None else m.fixed_discount,
            radius_bounds=None,
        )
        if m.name in names
        else m
        for m in model.modules
    )
    return dataclasses.replace(model, modules=modules)


def _identified(model: ModularModel, demos: Demonstrations, objective: Objective | None, l1):
    """The model and objective to fit, with the not-identified modules held fixed."""
    weights = None if objective is None else objective.weights
    missing = unidentified_modules(model, demos, weights)
    if len(missing) == len(model.modules):
        raise ValueError(
            f"no module has an object at any decision (modules {list(missing)} absent "
            "everywhere): nothing can be fitted"
        )
    if not missing:
        return model, objective or Objective(model, demos, l1=l1), ()
    held = hold_modules(model, missing)
    if objective is None:
        return held, Objective(held, demos, l1=l1), missing
    rebuilt = Objective(
        held, demos, l1=objective.l1, weights=objective.weights, likelihood=objective.likelihood
    )
    return held, rebuilt, missing


@single_threaded_blas
def fit(
    model: ModularModel,
    demos: Demonstrations,
    method: str = "cmaes",
    l1: float = 0.0,
    random_state: int = 0,
    intervals: str | None = None,
    level: float = 0.95,
    objective: Objective | None = None,
    n_grid: int = 21,
    **options,
) -> FitResult:
    """Fit ``model`` to ``demos`` by maximising eq. 2.7 (eq. 2.5 when ``l1 == 0``).

    A module with no object at any decision is held fixed and listed in
    ``result.not_identified`` (module docstring); the result's ``model`` is then the model
    with those modules held.

    Args:
        model: the modular model (modules, bounds, eta treatment).
        demos: expert decisions.
        method: ``"cmaes"`` (:func:`fit_cmaes`) or ``"lbfgs"`` (:func:`fit_lbfgs`).
        l1: L1 weight lambda on the rewards (eq. 2.7).
        random_state: seed of the optimizer.
        intervals: None, ``"profile"`` or ``"hessian"`` (see :mod:`pmirl.fitting.intervals`).
        level: coverage of the intervals.
        objective: a prebuilt :class:`Objective` for this model and data (saves compilation).
        n_grid: grid points per parameter of the profile likelihood.
        **options: passed to the optimizer.

    Raises:
        ValueError: an unknown method, or no module with an object at any decision.
    """
    require_x64()
    if method not in METHODS:
        raise ValueError(f"unknown method '{method}'; choose one of {METHODS}")
    if intervals is not None and intervals not in INTERVAL_METHODS:
        raise ValueError(f"unknown interval method '{intervals}'; choose one of {INTERVAL_METHODS}")
    original = model
    model, objective, missing = _identified(model, demos, objective, l1)
    runner = fit_cmaes if method == "cmaes" else fit_lbfgs
    result = runner(objective, random_state=random_state, **options)
    result.not_identified = missing
    if intervals == "profile":
        result.intervals, result.extra["profiles"] = profile_intervals(
            objective, result.params, level=level, n_grid=n_grid
        )
        result.interval_method = f"profile likelihood, {level:.0%}"
    elif intervals == "hessian":
        result.intervals = hessian_intervals(objective, result.params, level=level)
        result.interval_method = f"Wald (observed information), {level:.0%}"
    if intervals is not None and missing:  # not determined by the data: the whole range
        for name, (lo, hi) in zip(original.parameter_names, original.bounds, strict=True):
            if name.partition(".")[0] in missing:
                result.intervals[name] = (float(lo), float(hi))
    return result


@single_threaded_blas
def fit_many(
    model: ModularModel,
    demos: Sequence[Demonstrations],
    method: str = "lbfgs",
    l1: float = 0.0,
    random_state: int | Sequence[int] = 0,
    objectives: Sequence[Objective | None] | None = None,
    **options,
) -> list[FitResult]:
    """:func:`fit` (without intervals) of ``model`` on each data set: with L-BFGS all at once
    (:func:`pmirl.fitting.lockstep.fit_lbfgs_many`: scipy's algorithm for each, their
    evaluations batched), with CMA-ES one after the other.

    Args:
        model, method, l1, options: as :func:`fit`.
        demos: the data sets.
        random_state: the optimizers' seed, one for all or one per data set.
        objectives: per data set an optional prebuilt :class:`Objective` (its weights and
            likelihood are kept).
    """
    require_x64()
    if method not in METHODS:
        raise ValueError(f"unknown method '{method}'; choose one of {METHODS}")
    objectives = [None] * len(demos) if objectives is None else list(objectives)
    prepared = [_identified(model, d, o, l1) for d, o in zip(demos, objectives, strict=True)]
    seeds = seeds_for(random_state, len(prepared))
    if method == "lbfgs":
        results = fit_lbfgs_many([p[1] for p in prepared], random_state=seeds, **options)
    else:
        pairs = zip(prepared, seeds, strict=True)
        results = [fit_cmaes(p[1], random_state=s, **options) for p, s in pairs]
    for result, (_, _, missing) in zip(results, prepared, strict=True):
        result.not_identified = missing
    return results


__all__ = [
    "FitResult",
    "Objective",
    "fit",
    "fit_many",
    "fit_cmaes",
    "fit_lbfgs",
    "hessian_intervals",
    "profile_intervals",
    "profile_likelihood",
    "unidentified_modules",
    "hold_modules",
    "METHODS",
    "INTERVAL_METHODS",
]
