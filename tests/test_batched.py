"""The batched optimizer gives the answers of one-at-a-time fits."""

import numpy as np
import pytest
from test_fit import MODULES, simulated

from pmirl.arbitration import Rule
from pmirl.fitting import fit_lbfgs
from pmirl.fitting.batched import batch_objectives, can_batch, fit_all, fit_batched
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective


@pytest.fixture(scope="module")
def data():
    return [simulated(500, seed=s) for s in range(3)]


def assert_same_fits(batched, serial):
    for a, b in zip(batched, serial, strict=True):
        assert a.log_likelihood == pytest.approx(b.log_likelihood, abs=1e-4)
        assert a.objective == pytest.approx(b.objective, abs=1e-4)


def test_batched_equals_serial_with_folds_and_l1(data):
    model = ModularModel(MODULES, estimate_eta=True, eta_max=50.0)
    rng = np.random.default_rng(0)
    weights = [None, (rng.random(500) > 0.3).astype(float), None]
    objectives = batch_objectives(model, data, weights=weights, l1=[0.0, 0.0, 0.5])
    batched = fit_batched(objectives, n_starts=3, random_state=[0, 1, 2])
    serial = [fit_lbfgs(o, n_starts=3, random_state=s) for s, o in enumerate(objectives)]
    assert_same_fits(batched, serial)
    assert all(r.optimizer == "lbfgs-batched" and r.converged for r in batched)
    assert batched[1].n_decisions == int((weights[1] > 0).sum())


@pytest.mark.slow
def test_batched_reaches_bounds_and_zero_rewards(data):
    # narrow discount bounds put discounts on a bound; a strong L1 puts a reward at 0
    narrow = tuple(Module(m.name, discount_bounds=(0.6, 0.7)) for m in MODULES)
    model = ModularModel(narrow, estimate_eta=True, eta_max=50.0)
    objectives = batch_objectives(model, data, l1=[0.0, 10.0, 40.0])
    batched = fit_batched(objectives, n_starts=2)
    serial = [fit_lbfgs(o, n_starts=2) for o in objectives]
    assert_same_fits(batched[:2], serial[:2])
    discounts = np.concatenate([r.discounts for r in batched])
    assert np.isin(discounts, [0.6, 0.7]).sum() >= 3  # exactly on a bound
    # at the L1 kink L-BFGS-B (serial) may stop short; the batched fit holds the reward at 0
    assert batched[2].objective >= serial[2].objective - 1e-4
    assert (batched[2].normalized_rewards == 0).any()


def test_fit_batched_data_sets_of_several_sizes_and_errors(data):
    model = ModularModel(MODULES, estimate_eta=True, eta_max=50.0)
    part = data[1].subset(np.arange(300))
    results = fit_batched(batch_objectives(model, [data[0], part, data[2]]), n_starts=3)
    single = fit_lbfgs(Objective(model, part), n_starts=3)
    assert results[1].log_likelihood == pytest.approx(single.log_likelihood, abs=1e-4)
    other = ModularModel(MODULES[:2], estimate_eta=True)
    with pytest.raises(ValueError, match="another model"):
        fit_batched([Objective(model, data[0]), Objective(other, data[0])])
    with pytest.raises(ValueError, match="one pad_to"):
        fit_batched([Objective(model, data[0]), Objective(model, data[0], pad_to=4096)])
    with pytest.raises(ValueError, match="honest"):
        fit_batched([Objective(model, data[0], likelihood="thesis")])
    with pytest.raises(ValueError, match="seeds"):
        fit_batched(batch_objectives(model, data[:2]), random_state=[1])


def test_fit_all_batched_equals_one_at_a_time(data):
    model = ModularModel(MODULES, estimate_eta=True, eta_max=50.0)
    rng = np.random.default_rng(3)
    weights = [(rng.random(500) > 0.25).astype(float) for _ in range(3)]
    options = {"n_starts": 3}
    one = fit_all(model, data[0], weights, random_state=[4, 5, 6], options=options)
    many = fit_all(model, data[0], weights, random_state=[4, 5, 6], options=options, batched=True)
    assert [r.optimizer for r in one] == ["lbfgs"] * 3
    assert [r.optimizer for r in many] == ["lbfgs-batched"] * 3
    assert_same_fits(many, one)


@pytest.mark.parametrize("likelihood", ["honest", "thesis"])
def test_fit_all_batched_cmaes_equals_pycma_one_at_a_time(data, likelihood):
    """CMA-ES batches in either likelihood convention (it needs no gradient)."""
    model = ModularModel(MODULES, estimate_eta=True, eta_max=50.0)
    rng = np.random.default_rng(4)
    weights = [(rng.random(500) > 0.25).astype(float) for _ in range(3)]
    kwargs = {"random_state": [7, 8, 9], "likelihood": likelihood, "method": "cmaes"}
    one = fit_all(model, data[1], weights, **kwargs)
    many = fit_all(model, data[1], weights, batched=True, options={"restarts": 0}, **kwargs)
    assert [r.optimizer for r in one] == ["cmaes"] * 3
    assert [r.optimizer for r in many] == ["cmaes-batched"] * 3
    assert_same_fits(many, one)


def test_can_batch():
    assert can_batch("lbfgs", "honest", {"n_starts": 2})
    assert not can_batch("lbfgs", "thesis", {})  # a kink at zero rewards
    assert not can_batch("lbfgs", "honest", {"x0": None})
    assert can_batch("cmaes", "thesis", {"popsize": 12, "restarts": 0})
    assert not can_batch("cmaes", "honest", {"restarts": 2})  # IPOP restarts: pycma only
    assert not can_batch("adam", "honest", {})


def test_batched_refuses_a_combination_rule(data):
    model = ModularModel(MODULES, estimate_eta=True, eta_max=50.0, rule=Rule("state-weights"))
    objectives = [Objective(model, d) for d in data[:2]]
    with pytest.raises(ValueError, match="sum rule only"):
        fit_batched(objectives)
