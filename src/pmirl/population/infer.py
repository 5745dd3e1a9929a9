"""Posterior inference of a population model with NUTS (NumPyro), diagnostics, ArviZ output.

:func:`infer` samples :class:`pmirl.population.model.PopulationModel` with several seeded chains
and returns an :class:`arviz.InferenceData` holding

- ``posterior``: the sampled variables (``mu``, ``tau``, ``z`` or ``x``) and, per draw, the
  derived quantities every table reads: ``subject_reward`` (normalised, ``sum |r| = 1``),
  ``subject_discount``, ``subject_eta`` and, for the pooled and hierarchical variants,
  ``population_reward``, ``population_discount``, ``population_eta`` (the parameters at the
  group means ``mu``);
- ``log_likelihood``: ``actions`` ``(chain, draw, trial)``, the log likelihood of each trial (the
  pointwise unit of leave-one-trial-out, :mod:`pmirl.population.compare`);
- ``sample_stats``: ``diverging``, ``energy``, ``n_steps``, ``tree_depth``;
- ``attrs["pmirl"]``: the settings as JSON (model, priors, variant, seed, subjects, groups).

Diagnostics (:func:`diagnostics`) are always computed: split R-hat, bulk and tail ESS of the
sampled variables and the number of divergent transitions; :class:`DiagnosticsWarning` is
raised (as a warning) when R-hat > 1.01, an ESS < 400 or any transition diverged.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pmirl._jax import jax, jnp
from pmirl.fitting.result import model_to_dict
from pmirl.model import ModularModel
from pmirl.population.data import PopulationData
from pmirl.population.model import Parameterisation, PopulationModel, Priors
from pmirl.population.pointwise import (
    prepare,
    subject_objectives,
    trial_log_likelihood_draws,
)
from pmirl.population.warmstart import warm_start

CHAIN_METHODS = ("vectorized", "parallel", "sequential", "units")
INITS = ("laplace", "uniform")
ADAPT_MASS = ("auto", "always", "never")
RHAT_MAX = 1.01
ESS_MIN = 400
SAMPLED = ("mu", "tau", "z", "x_c", "x")


class DiagnosticsWarning(UserWarning):
    """The sampler's diagnostics are off: R-hat > 1.01, ESS < 400 or divergences."""


@dataclass(frozen=True)
class Sampler:
    """NUTS settings.

    Args:
        chains: number of chains (at least 2 for a meaningful R-hat).
        warmup: adaptation steps per chain.
        draws: kept draws per chain.
        seed: the master seed (chains get independent streams from it).
        chain_method: ``"vectorized"`` (one program, all chains in lock-step), ``"parallel"``
            (one CPU device per chain: needs ``numpyro.set_host_device_count`` before JAX
            starts), ``"sequential"`` or ``"units"``: every chain a work unit of
            :func:`pmirl.parallel.map_units` (on the Dask cluster of an enclosing
            :func:`pmirl.parallel.cluster` block, else in this process), seeded from ``seed``
            and the chain's number only, so the posterior is the same for any number of
            workers (the other methods split one key over the chains instead).
        target_accept: NUTS target acceptance probability.
        max_tree_depth: NUTS maximum tree depth.
        dense_mass: adapt a dense mass matrix (the reward-discount and scale correlations
            within a subject are strong; docs/population.md) instead of a diagonal one.
        init: ``"laplace"`` (default: chains start dispersed around the subjects' modes, with
            the mass matrix of that Laplace approximation; :mod:`pmirl.population.warmstart`)
            or ``"uniform"`` (NumPyro's ``init_to_uniform(radius=1)``, identity mass matrix).
        dtype: the features' type in the likelihood (``"float32"``, default: each decision in
            float32, the sum over decisions in float64, :class:`pmirl.objective.Objective`;
            ``"float64"``).
        adapt_mass: whether the warm-up adapts the mass matrix: ``"always"``, ``"never"``
            (the Laplace start's matrix is kept) or ``"auto"`` (default,
            :func:`adapts_mass`: a dense matrix is not re-estimated from fewer warm-up draws
            than it has dimensions).
    """

    chains: int = 4
    warmup: int = 1000
    draws: int = 1000
    seed: int = 0
    chain_method: str = "vectorized"
    target_accept: float = 0.9
    max_tree_depth: int = 8
    dense_mass: bool = True
    init: str = "laplace"
    dtype: str = "float32"
    adapt_mass: str = "auto"

    def __post_init__(self) -> None:
        if self.chains < 1 or self.warmup < 1 or self.draws < 1:
            raise ValueError(
                f"chains, warmup and draws must be >= 1, got {self.chains}, {self.warmup}, "
                f"{self.draws}"
            )
        for name, choices in (
            ("chain_method", CHAIN_METHODS),
            ("init", INITS),
            ("adapt_mass", ADAPT_MASS),
        ):
            if getattr(self, name) not in choices:
                raise ValueError(f"{name} must be one of {choices}, got {getattr(self, name)!r}")
        if not 0 < self.target_accept < 1:
            raise ValueError(f"target_accept must lie in (0, 1), got {self.target_accept}")


@dataclass
class Posterior:
    """The result of :func:`infer`: the ArviZ data plus what made it."""

    idata: object
    diagnostics: dict
    population_model: PopulationModel
    data: PopulationData
    sampler: Sampler
    wall_time_s: float
    settings: dict = field(default_factory=dict)

    @property
    def model(self) -> ModularModel:
        return self.population_model.parameterisation.model

    def subject_thetas(self) -> np.ndarray:
        """``[chain, draw, S, D]`` per-subject ``theta`` draws."""
        post = self.idata.posterior
        return np.asarray(post["subject_theta"].values)

    def save(self, path: str | Path) -> Path:
        """Write the InferenceData to netCDF (``posterior.nc``)."""
        return save(self.idata, path)


def use_host_devices(n: int) -> None:
    """Give JAX ``n`` CPU devices (for ``chain_method="parallel"``); effective only before JAX
    runs its first computation (:func:`numpyro.set_host_device_count`)."""
    import numpyro

    numpyro.set_host_device_count(int(n))


_NUMPYRO_LOCK = threading.RLock()
"""NumPyro's effect handlers live on one process-wide stack: two models traced at once in two
threads (a threaded Dask worker) would mix their sites, so a process runs one MCMC at a time."""


def run_nuts(pm: PopulationModel, stacked, sampler: Sampler, progress=False):
    """Run NUTS on ``pm``; return samples and extra fields grouped by chain."""
    if sampler.chain_method == "units":  # each unit takes the lock (run_chain)
        return _chain_units(pm, stacked, sampler)
    with _NUMPYRO_LOCK:
        return _mcmc(pm, stacked, sampler, progress)


EXTRA_FIELDS = ("diverging", "energy", "num_steps", "adapt_state.step_size", "accept_prob")


@functools.cache
def compiled_init_nuts() -> type:
    """NumPyro's ``NUTS`` whose :meth:`init` runs under ``jax.jit``.

    NumPyro initialises the chains eagerly (``vmap`` over chains outside ``jit``): each of its
    ~500 operations is dispatched (and, without a compilation cache, compiled) on its own, ~5 s
    of a 20 s demo fit. Compiled, the initialisation is one program: the same operations, so
    the same starting state up to floating-point rounding (tested), and a different rounding of
    the step-size search can then change the draws (not their distribution). The model's data
    are arguments of the compiled function, not constants.
    """
    from numpyro.infer import NUTS

    class CompiledInitNUTS(NUTS):
        def init(self, rng_key, num_warmup, init_params=None, model_args=(), model_kwargs=None):
            kwargs = {} if model_kwargs is None else model_kwargs

            def init(key, params, args):
                return NUTS.init(self, key, num_warmup, params, args, kwargs)

            return jax.jit(init)(rng_key, init_params, tuple(model_args))

    return CompiledInitNUTS


def adapts_mass(sampler: Sampler, inverse_mass_matrix=None) -> bool:
    """Whether NUTS's warm-up re-estimates the mass matrix (``sampler.adapt_mass``).

    ``"auto"``: always without a starting matrix and for a diagonal one; a dense matrix only
    when the last window of the warm-up's schedule (NumPyro's, after Stan's) holds at least as
    many draws as the matrix has dimensions. With fewer, the estimate is singular and only its
    regularisation fills the missing directions: on a 22-subject study (144 dimensions) the
    demo's 100 warm-up steps (a window of 75) left 196 of 200 iterations at 255 leapfrog steps,
    the tree's limit; keeping the Laplace matrix took 32 (docs/population.md).
    """
    if sampler.adapt_mass != "auto":
        return sampler.adapt_mass == "always"
    if inverse_mass_matrix is None or not sampler.dense_mass:
        return True
    from numpyro.infer.hmc_util import build_adaptation_schedule

    schedule = build_adaptation_schedule(sampler.warmup)
    window = schedule[-2] if len(schedule) >= 3 else schedule[-1]  # the last slow window
    dimensions = sum(int(np.shape(m)[0]) for m in inverse_mass_matrix.values())
    return window.end - window.start + 1 >= dimensions


def nuts_kernel(pm: PopulationModel, sampler: Sampler, inverse_mass_matrix=None):
    """NumPyro's NUTS on ``pm`` with the sampler's acceptance target, tree depth and mass
    matrix (uniform starts within radius 1 where no start is given; re-estimated in the
    warm-up as :func:`adapts_mass` says); its initialisation is compiled
    (:func:`compiled_init_nuts`)."""
    from numpyro.infer import init_to_uniform

    return compiled_init_nuts()(
        pm,
        target_accept_prob=sampler.target_accept,
        max_tree_depth=sampler.max_tree_depth,
        dense_mass=sampler.dense_mass,
        init_strategy=init_to_uniform(radius=1.0),
        inverse_mass_matrix=inverse_mass_matrix,
        adapt_mass_matrix=adapts_mass(sampler, inverse_mass_matrix),
    )


def _mcmc(pm: PopulationModel, stacked, sampler: Sampler, progress=False):
    """All chains in one :class:`numpyro.infer.MCMC` (one key split over the chains)."""
    from numpyro.infer import MCMC

    start, mass = _start(pm, stacked, sampler)
    mcmc = MCMC(
        nuts_kernel(pm, sampler, mass),
        num_warmup=sampler.warmup,
        num_samples=sampler.draws,
        num_chains=sampler.chains,
        chain_method=sampler.chain_method,
        progress_bar=progress,
    )
    # with chain_method="parallel" and fewer CPU devices than chains, numpyro warns and runs
    # the chains sequentially (use_host_devices must run before JAX starts)
    mcmc.run(
        jax.random.PRNGKey(sampler.seed), stacked, init_params=start, extra_fields=EXTRA_FIELDS
    )
    samples = {k: np.asarray(v) for k, v in mcmc.get_samples(group_by_chain=True).items()}
    extra = {k: np.asarray(v) for k, v in mcmc.get_extra_fields(group_by_chain=True).items()}
    return samples, extra


def run_chain(unit: tuple, seed: int) -> tuple[dict, dict]:
    """One chain of ``unit = (population model, stacked data, sampler)`` seeded by ``seed``
    (the work unit of ``chain_method="units"``; :func:`pmirl.parallel.map_units`)."""
    pm, stacked, sampler = unit
    one = dataclasses.replace(sampler, chains=1, seed=seed % 2**31, chain_method="sequential")
    with _NUMPYRO_LOCK:
        return _mcmc(pm, jax.tree_util.tree_map(jnp.asarray, stacked), one)


def _chain_units(pm: PopulationModel, stacked, sampler: Sampler):
    """Every chain a :func:`pmirl.parallel.map_units` unit (seed: study seed and chain key)."""
    from pmirl.parallel import map_units

    data = jax.tree_util.tree_map(np.asarray, stacked)
    units = {("chain", c): (pm, data, sampler) for c in range(sampler.chains)}
    done = list(map_units(run_chain, units, seed=sampler.seed).values())
    samples = {k: np.concatenate([d[0][k] for d in done]) for k in done[0][0]}
    extra = {k: np.concatenate([d[1][k] for d in done]) for k in done[0][1]}
    return samples, extra


def _start(pm: PopulationModel, stacked, sampler: Sampler):
    """Initial points (chain axis only for several chains) and inverse mass matrix, or Nones."""
    if sampler.init == "uniform":
        return None, None
    ws = warm_start(pm, stacked, sampler.chains, sampler.seed)
    params = ws.params
    if sampler.chains == 1:
        params = {k: v[0] for k, v in params.items()}
    mass = ws.inverse_mass_matrix
    if not sampler.dense_mass:
        mass = {k: jnp.diag(v) for k, v in mass.items()}
    return params, mass


def module_arrays(model: ModularModel, thetas: np.ndarray) -> dict[str, np.ndarray]:
    """Normalised rewards ``[..., M]``, discounts ``[..., M]`` and eta ``[...]`` of ``thetas``.

    The normalisation of :meth:`ModularModel.normalize` (``sum |r| = 1``, eta on that scale),
    vectorised over draws.
    """
    thetas = np.asarray(thetas, dtype=np.float64)
    lead = thetas.shape[:-1]
    flat = jnp.asarray(thetas.reshape(-1, thetas.shape[-1]))
    rewards, discounts, _ = jax.vmap(lambda th: model.unpack(th)[:3])(flat)
    eta = model.unpack(flat[0])[3]
    rewards, discounts = np.asarray(rewards), np.asarray(discounts)
    scale = np.abs(rewards).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        normalised = np.where(scale[:, None] > 0, rewards / scale[:, None], np.nan)
    m = rewards.shape[-1]
    return {
        "reward": normalised.reshape(lead + (m,)),
        "discount": discounts.reshape(lead + (m,)),
        "eta": (float(eta) * scale).reshape(lead),
    }


def _derived(pm: PopulationModel, samples: dict) -> dict[str, np.ndarray]:
    par = pm.parameterisation
    x = pm.x_from_samples(samples)
    theta = np.asarray(par.to_theta(jnp.asarray(x)))
    out = {"subject_theta": theta}
    out.update({f"subject_{k}": v for k, v in module_arrays(par.model, theta).items()})
    if pm.variant != "independent":
        theta_pop = np.asarray(par.to_theta(jnp.asarray(samples["mu"])))
        out["population_theta"] = theta_pop
        pop = module_arrays(par.model, theta_pop)
        out.update({f"population_{k}": v for k, v in pop.items()})
    return out


DIMS = {
    "mu": ["group", "parameter"],
    "tau": ["parameter"],
    "z": ["subject", "noncentred"],
    "x_c": ["subject", "centred"],
    "x": ["subject", "parameter"],
    "subject_theta": ["subject", "parameter"],
    "subject_reward": ["subject", "module"],
    "subject_discount": ["subject", "module"],
    "subject_eta": ["subject"],
    "population_theta": ["group", "parameter"],
    "population_reward": ["group", "module"],
    "population_discount": ["group", "module"],
    "population_eta": ["group"],
    "actions": ["trial"],
}


def to_inference_data(
    pm: PopulationModel, data: PopulationData, samples: dict, extra: dict, settings: dict
):
    """Build the :class:`arviz.InferenceData` (module docstring) from NUTS output."""
    import arviz as az

    posterior = {**samples, **_derived(pm, samples)}
    model = pm.parameterisation.model
    ll = trial_log_likelihood_draws(
        model, posterior["subject_theta"], prepare(model, data), data.n_trials
    )
    stats = {
        "diverging": extra["diverging"].astype(bool),
        "energy": extra["energy"],
        "n_steps": extra["num_steps"],
        "tree_depth": np.floor(np.log2(np.maximum(extra["num_steps"], 1))).astype(int),
        "step_size": extra["adapt_state.step_size"],
        "acceptance_rate": extra["accept_prob"],
    }
    mask = pm.centred_mask()
    names = np.asarray(model.parameter_names)
    coords = {
        "group": list(data.groups),
        "parameter": list(model.parameter_names),
        "centred": names[mask].tolist(),
        "noncentred": names[~mask].tolist(),
        "subject": list(data.subjects),
        "module": list(model.module_names),
        "trial": data.trial_labels(),
    }
    idata = az.from_dict(
        posterior=posterior,
        sample_stats=stats,
        log_likelihood={"actions": ll},
        constant_data={
            "subject_of_trial": data.subject_of_trial,
            "group_of_subject": data.group_of_subject,
            "decisions_per_trial": data.decisions_per_trial(),
        },
        coords=coords,
        dims={
            **DIMS,
            "subject_of_trial": ["trial"],
            "group_of_subject": ["subject"],
            "decisions_per_trial": ["trial"],
        },
        attrs={"pmirl": json.dumps(settings)},
    )
    return idata


def diagnostics(idata, warn: bool = True) -> dict:
    """R-hat, bulk and tail ESS of the sampled variables and the divergences.

    Returns:
        ``r_hat_max``, ``ess_bulk_min``, ``ess_tail_min``, ``divergences``, ``draws`` (chains
        times draws), ``chains``, ``ok`` and ``problems`` (one line per failed check). With
        ``warn`` a :class:`DiagnosticsWarning` lists the problems.
    """
    import arviz as az

    names = [v for v in SAMPLED if v in idata.posterior]
    post = idata.posterior[names]
    rhat = az.rhat(post)
    bulk = az.ess(post, method="bulk")
    tail = az.ess(post, method="tail")
    chains = int(idata.posterior.sizes["chain"])
    r_hat_max = max(float(np.nanmax(rhat[v].values)) for v in names) if chains > 1 else float("nan")
    ess_bulk_min = min(float(np.nanmin(bulk[v].values)) for v in names)
    ess_tail_min = min(float(np.nanmin(tail[v].values)) for v in names)
    divergences = int(idata.sample_stats["diverging"].values.sum())
    draws = int(idata.posterior.sizes["draw"])
    problems = []
    if chains < 2:
        problems.append("one chain: R-hat needs at least 2 chains")
    elif not r_hat_max <= RHAT_MAX:
        problems.append(f"R-hat {r_hat_max:.3f} > {RHAT_MAX}: chains disagree")
    if not ess_bulk_min >= ESS_MIN:
        problems.append(f"bulk ESS {ess_bulk_min:.0f} < {ESS_MIN}")
    if not ess_tail_min >= ESS_MIN:
        problems.append(f"tail ESS {ess_tail_min:.0f} < {ESS_MIN}")
    if divergences:
        problems.append(f"{divergences} divergent transition(s)")
    out = {
        "r_hat_max": r_hat_max,
        "ess_bulk_min": ess_bulk_min,
        "ess_tail_min": ess_tail_min,
        "divergences": divergences,
        "draws": chains * draws,
        "chains": chains,
        "ok": not problems,
        "problems": problems,
    }
    if warn and problems:
        warnings.warn(
            "posterior diagnostics are off: "
            + "; ".join(problems)
            + " (run more chains or draws, or raise target_accept)",
            DiagnosticsWarning,
            stacklevel=2,
        )
    return out


def infer(
    data: PopulationData,
    model: ModularModel,
    variant: str = "hierarchical",
    sampler: Sampler | None = None,
    priors: Priors | None = None,
    weights: np.ndarray | None = None,
    progress: bool = False,
    warn: bool = True,
    centring: str = "mixed",
) -> Posterior:
    """Sample the population posterior of ``model`` on ``data`` with NUTS.

    Args:
        data: decisions indexed by subject, trial and group
            (:func:`pmirl.population.data.population_data`).
        model: the modular model (e.g. :func:`pmirl.navigation.fit.navigation_model`); with
            ``estimate_eta=True`` the rewards are scaled rewards (:mod:`pmirl.population.model`).
        variant: ``"hierarchical"``, ``"independent"`` or ``"pooled"``.
        sampler: NUTS settings (default :class:`Sampler`: 4 chains, 1000 + 1000).
        priors: prior scales (default :class:`Priors`).
        weights: ``[N]`` per-decision weights of the likelihood (0 holds decisions out, for
            exact leave-trials-out refits); the pointwise log likelihood covers every trial.
        progress: NumPyro's progress bar (stderr).
        warn: warn (:class:`DiagnosticsWarning`) when the diagnostics are off.
        centring: ``"mixed"`` (default), ``"non-centred"`` or ``"centred"``
            (:class:`pmirl.population.model.PopulationModel`).
    """
    sampler = sampler or Sampler()
    par = Parameterisation(model, priors or Priors())
    spec, stacked = subject_objectives(model, data, weights, dtype=sampler.dtype)
    pm = PopulationModel(
        par, variant, data.n_subjects, tuple(data.group_of_subject.tolist()), centring, spec
    )
    settings = {
        "variant": variant,
        "centring": centring,
        "model": model_to_dict(model),
        "modules": list(model.module_names),
        "parameters": list(model.parameter_names),
        "estimate_eta": model.estimate_eta,
        "bounds": model.bounds.tolist(),
        "priors": dataclasses.asdict(par.priors),
        "sampler": dataclasses.asdict(sampler),
        "subjects": list(data.subjects),
        "groups": {
            s: data.groups[g] for s, g in zip(data.subjects, data.group_of_subject, strict=True)
        },
        "n_decisions": int(len(data) if weights is None else (np.asarray(weights) > 0).sum()),
        "n_trials": data.n_trials,
    }
    start = time.perf_counter()
    samples, extra = run_nuts(pm, stacked, sampler, progress)
    wall = time.perf_counter() - start
    settings["sampling_time_s"] = wall
    idata = to_inference_data(pm, data, samples, extra, settings)
    diag = diagnostics(idata, warn=warn)
    return Posterior(idata, diag, pm, data, sampler, wall, settings)


def save(idata, path: str | Path) -> Path:
    """Write ``idata`` to netCDF (h5netcdf engine)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    idata.to_netcdf(str(path), engine="h5netcdf")
    return path


def load(path: str | Path):
    """Read an InferenceData written by :func:`save`."""
    import arviz as az

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such posterior file")
    return az.from_netcdf(str(path), engine="h5netcdf")


def settings_of(idata) -> dict:
    """The settings stored in ``idata.attrs["pmirl"]`` (or in the posterior's attrs)."""
    raw = idata.attrs.get("pmirl") if hasattr(idata, "attrs") else None
    if raw is None:
        raw = idata.posterior.attrs.get("pmirl", "{}")
    return json.loads(raw)
