"""Simulation-based calibration of the population posterior (Talts et al. 2018).

Each replicate draws the population means ``mu``, spreads ``tau`` and subjects' ``z`` from the
hierarchical model's prior (:class:`pmirl.population.model.PopulationModel`), draws every
decision's action from the subjects' softmax policies (eq. 2.3) at fixed states (the likelihood
of eq. 2.5 is conditional on the states, so the states may come from any walks), samples the
posterior with NUTS and records the rank of each true value among ``L`` thinned posterior draws.
If the inference is calibrated the ranks are uniform on ``0..L``:

- :func:`rank_statistics`: per quantity a chi-square test of uniform rank-histogram bins
  (:func:`scipy.stats.chisquare`) and the coverage of the central 50% and 90% intervals;
- the figure is :func:`pmirl.population.figures.rank_histograms`.

One MCMC object serves every replicate (``jit_model_args``: compiled once, the new actions are
arguments), so a replicate costs its sampling only.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chisquare

from pmirl._jax import jax, jnp
from pmirl.features import Demonstrations
from pmirl.model import ModularModel
from pmirl.population.data import PopulationData
from pmirl.population.infer import Sampler, nuts_kernel
from pmirl.population.model import Parameterisation, PopulationModel, Priors
from pmirl.population.pointwise import prepare, subject_objectives


def sbc_sampler() -> Sampler:
    """NUTS of a calibration replicate: one chain of 400 warmup steps and 400 draws from
    NumPyro's ``init_to_uniform(radius=1)``, diagonal mass matrix, tree depth up to 10, float64
    features."""
    return Sampler(
        chains=1,
        warmup=400,
        draws=400,
        init="uniform",
        dense_mass=False,
        max_tree_depth=10,
        dtype="float64",
    )


@dataclass(frozen=True)
class SBCSettings:
    """Settings of a calibration run.

    Args:
        replicates: number of simulated data sets.
        nuts: NUTS per replicate (:class:`pmirl.population.infer.Sampler`: one chain, the
            ``"uniform"`` start; its warmup steps, draws, target acceptance, tree depth, mass
            matrix and features' dtype are used; its own seed is not: every replicate's NUTS
            key is split from ``seed``).
        thin: keep every ``thin``-th draw for the ranks (``L = draws // thin``), reducing the
            autocorrelation that would make the histogram look non-uniform.
        bins: rank-histogram bins of the uniformity test.
        seed: master seed (prior draws, actions and NUTS keys are split from it).
    """

    replicates: int = 100
    nuts: Sampler = field(default_factory=sbc_sampler)
    thin: int = 4
    bins: int = 10
    seed: int = 0

    def __post_init__(self) -> None:
        if self.replicates < 2 or self.nuts.draws < self.thin or self.thin < 1 or self.bins < 2:
            raise ValueError(f"invalid SBC settings {self}")
        if self.nuts.chains != 1 or self.nuts.init != "uniform":
            raise ValueError(
                "SBC settings: nuts must be one chain with init='uniform', got "
                f"chains={self.nuts.chains}, init={self.nuts.init!r}"
            )


def prior_draw(pm: PopulationModel, key) -> dict[str, np.ndarray]:
    """One draw of ``mu``, ``tau``, ``z`` from the hierarchical prior."""
    from numpyro.infer import Predictive

    def prior_only():
        pm.subject_x()

    draw = Predictive(prior_only, num_samples=1)(key)
    return {k: np.asarray(v[0]) for k, v in draw.items()}


def simulate_actions(pm: PopulationModel, x: np.ndarray, arrays, key) -> np.ndarray:
    """``[N]`` actions drawn from each decision's softmax policy under subject parameters ``x``.

    The log probabilities of all actions come from the same pointwise likelihood the posterior
    uses (:func:`pmirl.population.pointwise.decision_log_likelihood`, each action in turn).
    """
    from pmirl.population.pointwise import decision_log_likelihood

    par = pm.parameterisation
    theta = par.to_theta(jnp.asarray(x))
    n_actions = arrays.distance.shape[1]
    logp = jnp.stack(
        [
            decision_log_likelihood(
                par.model, theta, arrays._replace(actions=jnp.full_like(arrays.actions, a))
            )
            for a in range(n_actions)
        ],
        axis=1,
    )
    return np.asarray(jax.random.categorical(key, logp, axis=1))


def _truth(draw: dict[str, np.ndarray], pm: PopulationModel) -> dict[str, np.ndarray]:
    x = pm.x_from_samples({k: v[None] for k, v in draw.items()})[0]
    return {"mu": draw["mu"], "tau": draw["tau"], "x": x}


def _posterior_values(samples: dict, pm: PopulationModel) -> dict[str, np.ndarray]:
    return {"mu": samples["mu"], "tau": samples["tau"], "x": pm.x_from_samples(samples)}


def _stacked(model: ModularModel, data: PopulationData, actions: np.ndarray, spec, dtype: str):
    """The subjects' objective data of ``data`` with its actions replaced."""
    demos = Demonstrations(data.demos.features, actions, data.demos.groups)
    changed = dataclasses.replace(data, demos=demos)
    new_spec, stacked = subject_objectives(model, changed, dtype=dtype)
    if new_spec != spec:
        raise ValueError("the objectives' layout changed with the actions")
    return stacked


def quantity_names(pm: PopulationModel, subjects, groups) -> dict[str, list[str]]:
    """Labels of the ranked quantities: ``mu[group, parameter]``, ``tau[parameter]``,
    ``x[subject, parameter]`` (the subject's unconstrained parameters)."""
    names = pm.parameterisation.names
    return {
        "mu": [f"mu[{g}, {p}]" for g in groups for p in names],
        "tau": [f"tau[{p}]" for p in names],
        "x": [f"x[{s}, {p}]" for s in subjects for p in names],
    }


def run_sbc(
    data: PopulationData,
    model: ModularModel,
    settings: SBCSettings | None = None,
    priors: Priors | None = None,
    progress=None,
) -> dict:
    """Run simulation-based calibration of the hierarchical model at the states of ``data``.

    Args:
        data: the decisions whose states (features) and subject/trial structure are kept; their
            actions are replaced by simulated ones in every replicate.
        model: the modular model.
        settings: :class:`SBCSettings`.
        priors: prior scales (the same prior generates and fits).
        progress: optional callable, called once per replicate.

    Returns:
        ``ranks`` (quantity label -> ``[replicates]`` rank in ``0..L``), ``L``, ``covered_50`` and
        ``covered_90`` (label -> ``[replicates]`` bool), ``divergences`` per replicate.
    """
    from numpyro.infer import MCMC

    settings = settings or SBCSettings()
    par = Parameterisation(model, priors or Priors())
    nuts = settings.nuts
    spec, _ = subject_objectives(model, data, dtype=nuts.dtype)
    groups = tuple(int(g) for g in data.group_of_subject)
    pm = PopulationModel(par, "hierarchical", data.n_subjects, groups, spec=spec)
    arrays = prepare(model, data)
    mcmc = MCMC(
        nuts_kernel(pm, nuts),
        num_warmup=nuts.warmup,
        num_samples=nuts.draws,
        num_chains=1,
        progress_bar=False,
        jit_model_args=True,
    )
    labels = quantity_names(pm, data.subjects, data.groups)
    ranks = {n: [] for names in labels.values() for n in names}
    cover50 = {n: [] for n in ranks}
    cover90 = {n: [] for n in ranks}
    divergences = []
    key = jax.random.PRNGKey(settings.seed)
    for _ in range(settings.replicates):
        key, k_prior, k_actions, k_mcmc = jax.random.split(key, 4)
        truth = _truth(prior_draw(pm, k_prior), pm)
        actions = simulate_actions(pm, truth["x"], arrays, k_actions)
        stacked = _stacked(model, data, actions, spec, nuts.dtype)
        mcmc.run(k_mcmc, stacked, extra_fields=("diverging",))
        samples = {k: np.asarray(v) for k, v in mcmc.get_samples().items()}
        divergences.append(int(np.asarray(mcmc.get_extra_fields()["diverging"]).sum()))
        post = _posterior_values(samples, pm)
        for kind, names in labels.items():
            true = np.asarray(truth[kind]).ravel()
            draws = post[kind].reshape(post[kind].shape[0], -1)
            thinned = draws[:: settings.thin]
            for j, name in enumerate(names):
                ranks[name].append(int((thinned[:, j] < true[j]).sum()))
                q = np.quantile(draws[:, j], [0.25, 0.75, 0.05, 0.95])
                cover50[name].append(bool(q[0] <= true[j] <= q[1]))
                cover90[name].append(bool(q[2] <= true[j] <= q[3]))
        if progress is not None:
            progress()
    return {
        "ranks": {k: np.array(v) for k, v in ranks.items()},
        "L": int(len(range(0, nuts.draws, settings.thin))),
        "covered_50": {k: np.array(v) for k, v in cover50.items()},
        "covered_90": {k: np.array(v) for k, v in cover90.items()},
        "divergences": divergences,
        "settings": settings,
    }


def rank_statistics(result: dict, bins: int | None = None) -> dict:
    """Uniformity test per quantity and overall, and interval coverage.

    Returns:
        ``per_quantity``: label -> ``chi2``, ``p_value`` (uniform bins), ``coverage_50``,
        ``coverage_90``; ``overall``: the chi-square test of all ranks pooled, the mean
        coverages, the smallest per-quantity p-value and its Bonferroni-adjusted value.
    """
    bins = bins or result["settings"].bins
    n_ranks = result["L"] + 1
    per = {}
    for name, r in result["ranks"].items():
        counts = np.histogram(r, bins=bins, range=(0, n_ranks))[0]
        test = chisquare(counts)
        per[name] = {
            "chi2": float(test.statistic),
            "p_value": float(test.pvalue),
            "coverage_50": float(result["covered_50"][name].mean()),
            "coverage_90": float(result["covered_90"][name].mean()),
        }
    pooled = np.concatenate(list(result["ranks"].values()))
    counts = np.histogram(pooled, bins=bins, range=(0, n_ranks))[0]
    p_min = min(v["p_value"] for v in per.values())
    return {
        "per_quantity": per,
        "overall": {
            "pooled_chi2_p_value": float(chisquare(counts).pvalue),
            "min_p_value": float(p_min),
            "min_p_value_bonferroni": float(min(1.0, p_min * len(per))),
            "coverage_50": float(np.mean([v["coverage_50"] for v in per.values()])),
            "coverage_90": float(np.mean([v["coverage_90"] for v in per.values()])),
            "replicates": int(len(pooled) // max(len(per), 1)),
            "divergent_replicates": int(np.sum(np.asarray(result["divergences"]) > 0)),
        },
    }
