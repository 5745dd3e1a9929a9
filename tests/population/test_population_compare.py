"""Model comparison: candidates, refit bookkeeping, paired differences, LOO on a known case."""

import numpy as np
import pytest
from _cluster import on_local_cluster
from _population import jittered_thetas, synthetic_model, synthetic_population

from pmirl.population.compare import (
    Candidate,
    candidates,
    compare,
    log_predictive_density,
    loo_with_refits,
    paired_difference,
    psis_loo,
    replace_pointwise,
)
from pmirl.population.infer import Sampler, infer


def test_candidates_keep_the_path_module():
    names = [c.name for c in candidates(synthetic_model, ("target", "obstacle", "path"))]
    assert names == [
        "pooled (target+obstacle+path)",
        "independent (target+obstacle+path)",
        "hierarchical (target+obstacle+path)",
        "hierarchical (target+path)",
        "hierarchical (obstacle+path)",
        "hierarchical (path)",
    ]
    with pytest.raises(ValueError, match="kept module"):
        candidates(synthetic_model, ("target",), keep="path")


def test_paired_difference_standard_error():
    a = np.array([1.0, 2.0, 3.0, 4.0])
    b = np.array([0.5, 2.5, 2.0, 3.0])
    out = paired_difference(a, b)
    d = a - b
    assert out["difference"] == pytest.approx(d.sum())
    assert out["se"] == pytest.approx(np.sqrt(4 * d.var(ddof=1)))
    with pytest.raises(ValueError, match="equal 1-D"):
        paired_difference(a, b[:3])


def test_log_predictive_density_is_log_mean_exp():
    ll = np.log(np.array([[0.2, 0.5], [0.4, 0.1]]))  # [draws, trials]
    np.testing.assert_allclose(log_predictive_density(ll), np.log([0.3, 0.3]))


@pytest.fixture(scope="module")
def strong_obstacle():
    """Subjects who avoid obstacles strongly: the obstacle module is needed."""
    model = synthetic_model()
    thetas = jittered_thetas(model, [0.2, -0.5, 0.3], [0.5, 0.3, 0.7], 12.0, 0.3, seed=4)
    return synthetic_population(thetas, model, n_trials=4, per_trial=40, seed=2)


def test_replace_pointwise_recomputes_totals(strong_obstacle, small_population):
    data, model, _ = small_population
    from pmirl.population.infer import infer

    post = infer(data, model, sampler=Sampler(chains=2, warmup=60, draws=60), warn=False)
    loo = psis_loo(post.idata)
    new = replace_pointwise(loo, {0: -50.0, 3: -40.0})
    assert new["loo_i"].values[0] == -50.0 and new["pareto_k"].values[3] == 0.0
    assert new["elpd_loo"] == pytest.approx(new["loo_i"].values.sum())
    assert loo["loo_i"].values[0] != -50.0  # the original is untouched


@pytest.mark.slow
def test_loo_prefers_the_true_module_set(strong_obstacle):
    sampler = Sampler(chains=2, warmup=300, draws=300, seed=1)
    results = [
        loo_with_refits(Candidate(c.name, c.model), strong_obstacle, sampler, max_refits=2)
        for c in candidates(synthetic_model, ("target", "obstacle", "path"))[2:]
    ]
    table = compare(results)
    assert table.index[0] == "hierarchical (target+obstacle+path)"
    # the models without the obstacle module lose by more than 2 standard errors
    for name in ("hierarchical (target+path)", "hierarchical (path)"):
        assert table.loc[name, "elpd_diff"] > 2 * table.loc[name, "dse"]


@pytest.mark.slow
def test_refits_are_work_units_with_the_same_result_on_a_cluster(small_population):

    data, model, _ = small_population
    sampler = Sampler(chains=2, warmup=40, draws=40, seed=3)
    post = infer(data, model, sampler=sampler, warn=False)
    candidate = Candidate("full", model)

    def run():  # every trial above k = -1: the two highest-k trials are refit exactly
        return loo_with_refits(
            candidate, data, sampler, k_threshold=-1.0, max_refits=2, posterior=post
        )

    here = run()
    with on_local_cluster():
        there = run()
    assert len(here.refit_trials) == 2 and here.refit_trials == there.refit_trials
    np.testing.assert_array_equal(here.loo["loo_i"].values, there.loo["loo_i"].values)
    before = psis_loo(post.idata)["loo_i"].values
    changed = np.flatnonzero(here.loo["loo_i"].values != before)
    assert sorted(data.trial_labels()[i] for i in changed) == sorted(here.refit_trials)
