"""The NUTS warm start: subjects' modes, the Laplace mass matrix, dispersed per-chain starts."""

import numpy as np
import pytest

from pmirl._jax import jax, jnp
from pmirl.population.infer import Sampler, infer
from pmirl.population.model import Parameterisation, PopulationModel
from pmirl.population.pointwise import subject_objectives
from pmirl.population.warmstart import centre_and_blocks, warm_start


def _model(data, model, variant, centring="mixed"):
    spec, stacked = subject_objectives(model, data)
    groups = tuple(data.group_of_subject.tolist())
    pm = PopulationModel(Parameterisation(model), variant, data.n_subjects, groups, centring, spec)
    return pm, stacked


def _energy(pm, stacked):
    from numpyro.infer.util import potential_energy

    return lambda params: potential_energy(pm, (stacked,), {}, params)


def test_independent_warm_start_is_the_laplace_approximation(small_population):
    data, model, _ = small_population
    pm, stacked = _model(data, model, "independent")
    ws = warm_start(pm, stacked, chains=3, seed=0)
    x = ws.subject_modes
    s, d = x.shape
    energy = _energy(pm, stacked)
    flat = lambda f: energy({"x": f.reshape(s, d)})  # noqa: E731
    grad = np.asarray(jax.grad(flat)(jnp.asarray(x.ravel())))
    assert np.abs(grad).max() < 1e-3  # a mode
    full = np.asarray(jax.hessian(flat)(jnp.asarray(x.ravel())))
    for k in range(s):  # the separable potential: the blocks of the full Hessian
        block = full[k * d : (k + 1) * d, k * d : (k + 1) * d]
        np.testing.assert_allclose(ws.subject_hessians[k], block, rtol=1e-6, atol=1e-6)
    ((key, mass),) = ws.inverse_mass_matrix.items()
    assert key == ("x",)
    np.testing.assert_allclose(np.asarray(mass), np.linalg.inv(full), rtol=1e-5, atol=1e-9)
    starts = np.asarray(ws.params["x"])
    assert starts.shape == (3, s, d)
    assert np.ptp(starts, axis=0).min() > 0  # dispersed chains


@pytest.mark.parametrize("centring", ["mixed", "centred"])
def test_hierarchical_starts_are_finite_and_ordered_like_numpyro(small_population, centring):
    data, model, _ = small_population
    pm, stacked = _model(data, model, "hierarchical", centring)
    ws = warm_start(pm, stacked, chains=2, seed=1)
    ((key, mass),) = ws.inverse_mass_matrix.items()
    assert key == tuple(sorted(ws.params))
    n = sum(int(np.prod(v.shape[1:])) for v in ws.params.values())
    assert mass.shape == (n, n)
    assert np.linalg.eigvalsh(np.asarray(mass)).min() > 0
    energy = _energy(pm, stacked)
    for c in range(2):
        value = energy({k: v[c] for k, v in ws.params.items()})
        assert np.isfinite(float(value))
    # the centre maps back to the subjects' modes (x = mu + tau z where non-centred)
    centre, _ = centre_and_blocks(pm, ws.subject_modes, ws.subject_hessians)
    values = {**centre, "tau": np.exp(centre["tau"])}
    np.testing.assert_allclose(pm.x_from_samples(values), ws.subject_modes, atol=1e-9)


@pytest.mark.slow
def test_warm_and_uniform_starts_sample_the_same_posterior(small_population):
    data, model, _ = small_population
    means = {}
    for init in ("laplace", "uniform"):
        sampler = Sampler(chains=2, warmup=200, draws=300, seed=4, init=init)
        post = infer(data, model, sampler=sampler, warn=False)
        means[init] = post.idata.posterior["subject_theta"].values.mean(axis=(0, 1))
        sd = post.idata.posterior["subject_theta"].values.std(axis=(0, 1))
    np.testing.assert_array_less(np.abs(means["laplace"] - means["uniform"]), 0.5 * sd + 1e-3)
