"""The compiled, batched CMA-ES: pycma's bound handling and defaults, the answers of pycma's
one-at-a-time fits, and results that depend on each problem's seed only."""

import cma
import numpy as np
import pytest
from cma.transformations import BoxConstraintsLinQuadTransformation
from test_fit import MODULES, simulated

from pmirl._jax import jnp
from pmirl.fitting import fit_cmaes
from pmirl.fitting.batched import batch_objectives
from pmirl.fitting.batched_cmaes import REASONS, constants, fit_cmaes_batched, to_unit_cube
from pmirl.model import ModularModel
from pmirl.modules import Module


@pytest.fixture(scope="module")
def data():
    return [simulated(400, seed=s) for s in range(4)]


@pytest.fixture(scope="module")
def model():
    return ModularModel(MODULES, estimate_eta=True, eta_max=50.0)


def test_bound_transformation_is_pycmas():
    """Inside, near the bounds and far outside (its periodic continuation)."""
    x = np.concatenate(
        [np.linspace(-3.7, 4.2, 2001), np.random.default_rng(0).normal(0.5, 5.0, 2000)]
    )
    reference = BoxConstraintsLinQuadTransformation([[0.0, 1.0]])
    expected = np.array([reference([v])[0] for v in x])
    np.testing.assert_allclose(np.asarray(to_unit_cube(jnp.asarray(x))), expected, atol=1e-12)


@pytest.mark.parametrize("n", [2, 4, 5, 7, 12])
def test_population_weights_and_rates_are_pycmas(n):
    """The parts of the strategy that pycma and Hansen's tutorial define alike."""
    sp = cma.CMAEvolutionStrategy(np.full(n, 0.5), 0.3, {"verbose": -9}).sp
    c = constants(n)
    assert (c.lam, c.mu) == (sp.popsize, sp.weights.mu)
    np.testing.assert_allclose(c.weights[: c.mu], np.asarray(sp.weights)[: c.mu], rtol=1e-12)
    assert c.mueff == pytest.approx(sp.weights.mueff, rel=1e-12)
    assert (c.c1, c.cc) == pytest.approx((sp.c1, sp.cc), rel=1e-12)
    # active update: negative weights; the covariance's decay factor 1 - c1 - cmu * sum(w) is
    # at most 1 (equal where the tutorial's alpha_mu^- bound is the active one)
    assert all(w <= 0 for w in c.weights[c.mu :])  # odd popsize: one weight 0
    assert 0 < 1 - c.c1 - c.cmu * sum(c.weights) <= 1 + 1e-12


def test_batched_fits_equal_pycmas_one_at_a_time(data, model):
    """One optimum per problem: the log likelihoods agree to 1e-4 per fit."""
    objectives = batch_objectives(model, data)
    seeds = [3, 1, 4, 1]
    batched = fit_cmaes_batched(objectives, random_state=seeds)
    serial = [fit_cmaes(o, random_state=s) for o, s in zip(objectives, seeds, strict=True)]
    for a, b in zip(batched, serial, strict=True):
        assert a.log_likelihood == pytest.approx(b.log_likelihood, abs=1e-4)
        assert a.optimizer == "cmaes-batched" and a.converged
        assert a.message.startswith("tolfun after ")
        lo, hi = model.bounds.T
        assert np.all((lo <= a.params) & (a.params <= hi))


def test_each_fit_depends_on_its_own_seed_only(data, model):
    """With the same number of slots: the chunk length, the other problems and their order
    change nothing, bit for bit; with other slot counts XLA may round the sums differently
    (the trajectories then part, to the same optimum)."""
    objectives = batch_objectives(model, data)
    seeds = [5, 6, 7, 8]
    ref = fit_cmaes_batched(objectives, random_state=seeds, slots=2)
    for chunk in (7, 1000):
        got = fit_cmaes_batched(objectives, random_state=seeds, slots=2, chunk=chunk)
        assert [r.params.tolist() for r in got] == [r.params.tolist() for r in ref]
    order = [3, 1, 0, 2]
    shuffled = fit_cmaes_batched(
        [objectives[k] for k in order], random_state=[seeds[k] for k in order], slots=2
    )
    for k, r in zip(order, shuffled, strict=True):
        np.testing.assert_array_equal(r.params, ref[k].params)
    other = fit_cmaes_batched(objectives, random_state=[5, 6, 99, 8], slots=2)
    assert not np.array_equal(other[2].params, ref[2].params)
    np.testing.assert_array_equal(other[3].params, ref[3].params)
    for slots in (1, 4):
        got = fit_cmaes_batched(objectives, random_state=seeds, slots=slots)
        for a, b in zip(got, ref, strict=True):
            assert a.log_likelihood == pytest.approx(b.log_likelihood, abs=1e-6)


def test_budget_start_point_and_bounds(data):
    narrow = tuple(Module(m.name, discount_bounds=(0.6, 0.7)) for m in MODULES)
    model = ModularModel(narrow, estimate_eta=True, eta_max=50.0)
    objectives = batch_objectives(model, data[:2])
    spent = fit_cmaes_batched(objectives, max_evaluations=20, random_state=0)
    lam = constants(model.n_parameters).lam
    for r in spent:
        assert r.message == f"maxfevals after {-(-20 // lam)} generations" and not r.converged
        assert r.n_evaluations == -(-20 // lam) * lam
    full = fit_cmaes_batched(objectives, random_state=0)
    discounts = np.concatenate([r.discounts for r in full])
    assert np.all((0.6 <= discounts) & (discounts <= 0.7))
    on_bound = np.isclose(discounts[:, None], [0.6, 0.7], atol=1e-3).any(axis=1)
    assert on_bound.sum() >= 2  # the optimum is on a bound there, and CMA-ES gets to it
    start = model.bounds.mean(axis=1) * 0.9
    moved = fit_cmaes_batched(objectives, x0=[start, None], max_evaluations=1, random_state=0)
    assert not np.array_equal(moved[0].params, moved[1].params)
    assert set(REASONS) >= {"tolfun", "tolx", "maxfevals"}


def test_refuses_mixed_batches(data, model):
    objectives = batch_objectives(model, data[:2])
    with pytest.raises(ValueError, match="x0 has 1 start points for 2 objectives"):
        fit_cmaes_batched(objectives, x0=[None])
    with pytest.raises(ValueError, match="random_state has 3 seeds"):
        fit_cmaes_batched(objectives, random_state=[1, 2, 3])
    other = batch_objectives(ModularModel(MODULES[:2], estimate_eta=True), data[:1])
    with pytest.raises(ValueError, match="another model"):
        fit_cmaes_batched(objectives + other)
