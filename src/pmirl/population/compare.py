"""Model comparison by leave-one-trial-out: PSIS-LOO with exact refits for high Pareto k.

The pointwise unit is the trial (decisions within a trial are not independent). For each
candidate (a variant of the population model and a set of modules) :func:`loo_with_refits`
computes PSIS-LOO through ArviZ (:func:`arviz.loo` on the per-trial ``actions`` log
likelihood); the trials whose Pareto k exceeds ``k_threshold`` (0.7, Vehtari et al. 2017)
are refit exactly without that trial (the likelihood weights of its decisions set to 0) and
their PSIS value is replaced by the exact held-out log predictive density
``log mean_s p(y_trial | theta_s)`` over the refit's draws (as :func:`arviz.reloo` does).
Each refit is a :func:`pmirl.parallel.map_units` work unit seeded from the sampler's seed and
the trial's label (on the Dask cluster of an enclosing :func:`pmirl.parallel.cluster` block, else
in this process): the same result for any number of workers.
:func:`compare` runs :func:`arviz.compare` on the results (elpd differences with their paired
standard errors over trials).

:func:`candidates` lists the comparisons of ``pmirl compare``: pooled, independent and
hierarchical for the full model, and the hierarchical model on every module subset that keeps
the path module.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from pmirl.model import ModularModel
from pmirl.parallel import map_units
from pmirl.population.data import PopulationData
from pmirl.population.infer import Posterior, Sampler, infer
from pmirl.population.model import Priors

K_THRESHOLD = 0.7


@dataclass(frozen=True)
class Candidate:
    """One model of a comparison: a modular model and a population variant."""

    name: str
    model: ModularModel
    variant: str = "hierarchical"


def candidates(
    make_model: Callable[[Sequence[str]], ModularModel],
    modules: Sequence[str],
    keep: str = "path",
) -> list[Candidate]:
    """Pooled, independent and hierarchical on all ``modules``, plus the hierarchical model on
    every proper subset of ``modules`` that contains ``keep``.

    Args:
        make_model: module names -> model (e.g. ``lambda m: navigation_model(modules=m)``).
        modules: the full model's modules.
        keep: the module every subset keeps.
    """
    modules = tuple(modules)
    if keep not in modules:
        raise ValueError(f"the kept module {keep!r} is not among {modules}")
    full = make_model(modules)
    out = [Candidate(f"{v} ({'+'.join(modules)})", full, v) for v in ("pooled", "independent")]
    out.append(Candidate(f"hierarchical ({'+'.join(modules)})", full, "hierarchical"))
    others = [m for m in modules if m != keep]
    for size in range(len(others) - 1, -1, -1):
        for chosen in itertools.combinations(others, size):
            subset = tuple(m for m in modules if m in chosen or m == keep)
            out.append(Candidate(f"hierarchical ({'+'.join(subset)})", make_model(subset)))
    return out


def log_predictive_density(trial_ll: np.ndarray) -> np.ndarray:
    """``[T]`` ``log mean_s exp(ll[s, t])`` over draws (all leading axes are draws)."""
    ll = np.asarray(trial_ll, dtype=np.float64)
    flat = ll.reshape(-1, ll.shape[-1])
    return logsumexp(flat, axis=0) - np.log(flat.shape[0])


def psis_loo(idata):
    """PSIS-LOO over trials (:func:`arviz.loo`, pointwise, on the per-trial ``actions`` log
    likelihood)."""
    import arviz as az

    return az.loo(idata, pointwise=True, var_name="actions")


def replace_pointwise(loo, exact: dict[int, float]):
    """A copy of ArviZ's ELPD result with the trials in ``exact`` (index -> exact elpd) replaced;
    their Pareto k is set to 0 (as :func:`arviz.reloo` does) and the totals are recomputed."""
    out = copy.deepcopy(loo)
    if not exact:
        return out
    index = np.array(sorted(exact))
    values = np.array([exact[i] for i in index])
    loo_i = out["loo_i"].values.copy()
    p_loo_i = getattr(out, "p_loo_i", None)
    old = loo_i[index].copy()
    loo_i[index] = values
    out["loo_i"].values = loo_i
    out["pareto_k"].values[index] = 0.0
    n = loo_i.size
    out["elpd_loo"] = float(loo_i.sum())
    out["se"] = float(np.sqrt(n * np.var(loo_i)))
    out["p_loo"] = float(out["p_loo"] - (values - old).sum())
    out["warning"] = bool((out["pareto_k"].values > K_THRESHOLD).any())
    del p_loo_i
    return out


@dataclass
class LooResult:
    """PSIS-LOO of one candidate after exact refits."""

    candidate: Candidate
    posterior: Posterior
    loo: object
    refit_trials: list[str]
    pareto_k: np.ndarray
    skipped_high_k: list[str]


def loo_with_refits(
    candidate: Candidate,
    data: PopulationData,
    sampler: Sampler,
    priors: Priors | None = None,
    k_threshold: float = K_THRESHOLD,
    max_refits: int = 8,
    refit_sampler: Sampler | None = None,
    posterior: Posterior | None = None,
) -> LooResult:
    """PSIS-LOO of ``candidate`` with exact leave-one-trial-out refits where k is high.

    Args:
        candidate: model and variant.
        data: the population data.
        sampler: NUTS settings of the full fit.
        priors: prior scales.
        k_threshold: Pareto k above which a trial is refit exactly.
        max_refits: at most this many refits (highest k first); further high-k trials are
            listed in ``skipped_high_k`` and keep their PSIS value (nothing hidden).
        refit_sampler: NUTS settings of the refits (default ``sampler``).
        posterior: an existing full fit of the candidate (skips the full fit).
    """
    post = posterior or infer(data, candidate.model, candidate.variant, sampler, priors, warn=False)
    loo = psis_loo(post.idata)
    k = np.asarray(loo["pareto_k"].values)
    high = [int(i) for i in np.argsort(-k) if k[i] > k_threshold]
    labels = data.trial_labels()
    chosen = high[:max_refits]
    units = {
        ("refit", labels[i]): (data, candidate, refit_sampler or sampler, priors, i) for i in chosen
    }
    done = map_units(refit_trial, units, seed=sampler.seed)
    exact = {i: done[("refit", labels[i])] for i in chosen}
    return LooResult(
        candidate,
        post,
        replace_pointwise(loo, exact),
        [labels[i] for i in sorted(exact)],
        k,
        [labels[i] for i in high[max_refits:]],
    )


def refit_trial(unit: tuple, seed: int) -> float:
    """The exact held-out ``log mean_s p(y_i | theta_s)`` of trial ``i`` from a refit without
    it; ``unit = (data, candidate, sampler, priors, i)``, the refit's NUTS seeded by ``seed``
    (a :func:`pmirl.parallel.map_units` unit of :func:`loo_with_refits`)."""
    data, candidate, sampler, priors, i = unit
    refit = infer(
        data,
        candidate.model,
        candidate.variant,
        dataclasses.replace(sampler, seed=seed % 2**31),
        priors,
        weights=data.without_trials([i]),
        warn=False,
    )
    ll = np.asarray(refit.idata.log_likelihood["actions"].values)[..., i]
    return float(log_predictive_density(ll[..., None])[0])


def compare(results: Sequence[LooResult]):
    """:func:`arviz.compare` of the candidates' (refit-corrected) LOO results: a DataFrame with
    ``elpd_loo``, ``p_loo``, ``elpd_diff``, ``dse`` (the paired standard error of the
    difference over trials), ``weight`` (stacking), ``warning``."""
    import arviz as az

    return az.compare({r.candidate.name: r.loo for r in results}, ic="loo")


def paired_difference(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Sum of pointwise differences ``a - b`` (per trial) and its paired standard error
    ``sqrt(T * var(a - b))`` (the standard error ArviZ reports for elpd differences)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired values need equal 1-D shapes, got {a.shape} and {b.shape}")
    d = a - b
    return {
        "difference": float(d.sum()),
        "se": float(np.sqrt(d.size * np.var(d, ddof=1))) if d.size > 1 else float("nan"),
        "n": int(d.size),
    }
