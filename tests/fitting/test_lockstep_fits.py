"""pmirl.fitting.lockstep: scipy's L-BFGS-B for many objectives, their evaluations batched."""

from __future__ import annotations

import numpy as np
import pytest
from _problems import random_problem
from test_fit import MODULES, simulated

from pmirl.features import Demonstrations
from pmirl.fitting import fit_lbfgs, fit_many, lockstep
from pmirl.fitting.lockstep import CHUNK, evaluate_requests, fit_lbfgs_many
from pmirl.model import ModularModel
from pmirl.objective import Objective, _value_and_grad


@pytest.fixture(scope="module")
def problems():
    """Objectives of one model on data of three sizes (two share a padded shape), one with
    an L1 term and one with decision weights, and one of another model."""
    rng = np.random.default_rng(3)
    demos, model = random_problem(rng, 150)
    out = [
        Objective(model, demos),
        Objective(model, demos.subset(np.arange(100)), l1=0.3),
        Objective(model, demos.subset(np.arange(120)), weights=rng.random(120)),
        Objective(model, demos.subset(np.arange(40))),
    ]
    other_demos, other = random_problem(np.random.default_rng(4), 90, radius=())
    return out + [Objective(other, other_demos)]


def _one_by_one(requests):
    return [np.asarray(_value_and_grad(o.spec, theta, *o.data)) for o, theta in requests]


def _same(a, b):
    assert np.array_equal(a.params, b.params)
    assert a.log_likelihood == b.log_likelihood and a.objective == b.objective
    assert a.message == b.message and a.converged == b.converged
    assert a.n_evaluations == b.n_evaluations
    assert a.extra["start_objectives"] == b.extra["start_objectives"]


@pytest.mark.parametrize("max_iterations", [500, 3])
def test_the_driver_is_scipys_step_for_step(problems, monkeypatch, max_iterations):
    """Given the objective's own evaluations, the lockstep driver is scipy's minimize: the
    same end points, values, messages (also stopped at the iteration limit) and counts."""
    serial = [
        fit_lbfgs(o, n_starts=3, random_state=s, max_iterations=max_iterations)
        for s, o in enumerate(problems)
    ]
    monkeypatch.setattr(lockstep, "evaluate_requests", _one_by_one)
    together = fit_lbfgs_many(
        problems,
        n_starts=3,
        random_state=list(range(len(problems))),
        max_iterations=3 if max_iterations == 3 else 500,
    )
    for a, b in zip(together, serial, strict=True):
        _same(a, b)
    if max_iterations == 3:
        assert all("ITERATIONS REACHED LIMIT" in r.message for r in together)


def test_batched_fits_agree_with_one_at_a_time_and_not_with_their_companions(problems):
    """On well-posed data (softmax choices of known parameters) the batched fits are the
    one-at-a-time fits (log likelihood within 1e-6); on any data a fit's numbers do not
    depend on the fits beside it."""
    model = ModularModel(MODULES, estimate_eta=True, eta_max=50.0)
    rng = np.random.default_rng(1)
    data = [simulated(n, seed=s) for s, n in enumerate((300, 200, 250))]
    posed = [Objective(model, d) for d in data] + [
        Objective(model, data[0], weights=(rng.random(300) > 0.3).astype(float), l1=0.5)
    ]
    serial = [fit_lbfgs(o, n_starts=3, random_state=s) for s, o in enumerate(posed)]
    together = fit_lbfgs_many(posed, n_starts=3, random_state=list(range(len(posed))))
    for a, b in zip(together, serial, strict=True):
        assert a.log_likelihood == pytest.approx(b.log_likelihood, abs=1e-6)
        assert a.objective == pytest.approx(b.objective, abs=1e-6)
        assert a.converged and a.optimizer == "lbfgs"
    seeds = list(range(len(problems)))
    together = fit_lbfgs_many(problems, n_starts=3, random_state=seeds)
    # a fit's numbers do not depend on the fits beside it, nor on their order
    alone = fit_lbfgs_many(problems[2:3], n_starts=3, random_state=[2])
    reversed_ = fit_lbfgs_many(problems[::-1], n_starts=3, random_state=seeds[::-1])[::-1]
    _same(alone[0], together[2])
    for a, b in zip(reversed_, together, strict=True):
        _same(a, b)
    x0 = [None, problems[1].model.bounds.mean(axis=1), None, None, None]
    first = fit_lbfgs_many(problems, n_starts=1, random_state=seeds, x0=x0)[1]
    assert first.extra["n_starts"] == 1
    assert fit_lbfgs_many([]) == []


def test_a_chunk_row_is_the_same_wherever_it_is(problems):
    """Requests are evaluated CHUNK at a time per shape: a row's numbers do not depend on its
    place in the chunk or on the other rows, and equal the single evaluation to rounding."""
    rng = np.random.default_rng(0)
    requests = []
    for o in problems * 4:
        lo, hi = o.model.bounds.T
        requests.append((o, lo + (hi - lo) * rng.uniform(0.3, 0.7, lo.size)))
    out = evaluate_requests(requests)
    for got, want in zip(out, _one_by_one(requests), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
    order = rng.permutation(len(requests))
    shuffled = evaluate_requests([requests[i] for i in order])
    for k, i in enumerate(order):
        assert np.array_equal(shuffled[k], out[i])
    some = evaluate_requests(requests[:3])
    for k in range(3):
        assert np.array_equal(some[k], out[k])
    assert CHUNK == 8


def test_fit_many_holds_unidentified_modules_and_runs_cmaes_one_by_one():
    from dataclasses import replace

    from pmirl.fitting import fit

    rng = np.random.default_rng(5)
    data, model = random_problem(rng, 80)
    f = data.features
    absent = f.present.copy()
    absent[:, f.module_of == 0] = False  # module "t" never present
    blind = Demonstrations(replace(f, present=absent), data.actions)
    lbfgs = fit_many(model, [data, blind], method="lbfgs", random_state=[1, 2], n_starts=2)
    assert lbfgs[0].not_identified == () and lbfgs[1].not_identified == ("t",)
    one = fit(model, blind, method="lbfgs", random_state=2, n_starts=2)
    assert lbfgs[1].log_likelihood == pytest.approx(one.log_likelihood, abs=1e-6)
    cmaes = fit_many(model, [data], method="cmaes", random_state=1, max_evaluations=300)
    alone = fit(model, data, method="cmaes", random_state=1, max_evaluations=300)
    assert cmaes[0].log_likelihood == alone.log_likelihood
    with pytest.raises(ValueError, match="unknown method"):
        fit_many(model, [data], method="newton")


def test_fit_decisions_many_takes_one_settings_per_data_set_differing_in_seed_only():
    from pmirl.navigation.fit import FitSettings, fit_decisions, fit_decisions_many

    data = [simulated(120, seed=s) for s in range(2)]
    lbfgs = [FitSettings("lbfgs", random_state=s, options={"n_starts": 2}) for s in (3, 4)]
    many = fit_decisions_many(data, None, lbfgs)
    model = ModularModel(MODULES, estimate_eta=True, eta_max=50.0)
    assert len(many) == 2 and fit_decisions_many([], model, []) == []
    one = fit_decisions(data[1], None, lbfgs[1])
    assert many[1].log_likelihood == pytest.approx(one.log_likelihood, abs=1e-6)
    with pytest.raises(ValueError, match="2 data sets and 1 settings"):
        fit_decisions_many(data, None, lbfgs[:1])
    with pytest.raises(ValueError, match="differ only in random_state"):
        fit_decisions_many(data, None, [lbfgs[0], lbfgs[1].replace(l1=0.1)])


def test_another_scipys_setulb_falls_back_to_minimize(problems, monkeypatch):
    """The driver uses scipy's private setulb: where it does not behave as expected, the fits
    are scipy's minimize one at a time (the same results)."""
    assert lockstep.driver_works()

    def changed(*args):
        raise TypeError("setulb() takes 18 arguments")

    check = lockstep.driver_works
    monkeypatch.setattr(lockstep._lbfgsb, "setulb", changed)
    check.cache_clear()
    try:
        assert not check()
        monkeypatch.undo()  # minimize itself needs the real setulb
        monkeypatch.setattr(lockstep, "driver_works", lambda: False)
        got = fit_lbfgs_many(problems[:2], n_starts=2, random_state=[0, 1])
    finally:
        check.cache_clear()
    for a, o, s in zip(got, problems[:2], (0, 1), strict=True):
        _same(a, fit_lbfgs(o, n_starts=2, random_state=s))


def test_large_objectives_are_fitted_one_at_a_time(problems):
    """Above LARGEST elements a fit is fit_lbfgs's own (bit for bit), beside batched ones."""
    big = Objective(problems[0].model, random_problem(np.random.default_rng(9), 600)[0])
    assert not lockstep._small(big) and lockstep._small(problems[1])
    got = fit_lbfgs_many([big, problems[1]], n_starts=2, random_state=[4, 5])
    _same(got[0], fit_lbfgs(big, n_starts=2, random_state=4))
    _same(got[1], fit_lbfgs_many([problems[1]], n_starts=2, random_state=[5])[0])
