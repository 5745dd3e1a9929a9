"""The population likelihood agrees with the package's objective (eq. 2.5)."""

import numpy as np

from pmirl._jax import jnp
from pmirl.objective import Objective
from pmirl.population.pointwise import (
    decision_log_likelihood,
    prepare,
    subject_objectives,
    total_log_likelihood,
    trial_log_likelihood,
    trial_log_likelihood_draws,
)


def test_per_subject_sums_match_the_objective(small_population):
    data, model, thetas = small_population
    arrays = prepare(model, data)
    ll = np.asarray(decision_log_likelihood(model, jnp.asarray(thetas), arrays))
    for s in range(data.n_subjects):
        mask = data.subject_index == s
        expected = Objective(model, data.demos.subset(mask)).log_likelihood(thetas[s])
        np.testing.assert_allclose(ll[mask].sum(), expected, rtol=1e-10)
    spec, stacked = subject_objectives(model, data)
    total = float(total_log_likelihood(spec, jnp.asarray(thetas), stacked))
    np.testing.assert_allclose(total, ll.sum(), rtol=1e-10)


def test_size_buckets_merge_while_the_padding_is_cheap():
    from pmirl.population.pointwise import size_buckets

    assert size_buckets([320, 320, 384], overhead=2048) == [(384, [0, 1, 2])]
    study = [640, 512, 768, 1024, 640, 768, 512]
    assert size_buckets(study, overhead=2048) == [(1024, list(range(7)))]
    assert size_buckets(study, overhead=300) == [
        (640, [0, 1, 4, 6]),
        (768, [2, 5]),
        (1024, [3]),
    ]
    assert size_buckets(study, overhead=0) == [
        (512, [1, 6]),
        (640, [0, 4]),
        (768, [2, 5]),
        (1024, [3]),
    ]
    assert size_buckets([100], overhead=0) == [(100, [0])]
    # the 22-subject study's task 4: one subject of 1,016 decisions keeps a bucket of its own
    task4 = [512] * 2 + [640] * 11 + [768] * 8 + [1024]
    assert [(z, len(b)) for z, b in size_buckets(task4, overhead=2048)] == [(768, 21), (1024, 1)]


def test_subjects_of_other_sizes_are_padded_in_buckets(small_population, monkeypatch):
    """Each subject is padded to its own size and stacked with the subjects of that size
    (here every size its own bucket); the total is still the sum of every subject's eq. 2.5."""
    from pmirl.population import pointwise
    from pmirl.population.data import population_data

    monkeypatch.setattr(pointwise, "BUCKET_OVERHEAD", 0)
    data, model, thetas = small_population
    subject = data.demos.groups["subject"]
    keep = (subject != "2") | (np.cumsum(subject == "2") <= 20)  # subject 2: 20 decisions
    small = population_data(data.demos.subset(np.flatnonzero(keep)))
    spec, stacked = subject_objectives(model, small)
    assert [np.asarray(b).tolist() for b in stacked.subjects] == [[1], [0, 2]]
    total = float(total_log_likelihood(spec, jnp.asarray(thetas), stacked))
    expected = sum(
        Objective(model, small.demos.subset(small.subject_index == s)).log_likelihood(thetas[s])
        for s in range(small.n_subjects)
    )
    np.testing.assert_allclose(total, expected, rtol=1e-10)


def test_weights_hold_decisions_out(small_population):
    data, model, thetas = small_population
    w = data.without_trials([1])
    spec, stacked = subject_objectives(model, data, w)
    arrays = prepare(model, data)
    trial_ll = np.asarray(trial_log_likelihood(model, jnp.asarray(thetas), arrays, data.n_trials))
    total = float(total_log_likelihood(spec, jnp.asarray(thetas), stacked))
    np.testing.assert_allclose(total, trial_ll.sum() - trial_ll[1], rtol=1e-10)


def test_draws_are_evaluated_in_batches_unchanged(small_population):
    data, model, thetas = small_population
    arrays = prepare(model, data)
    draws = np.stack([thetas * (1 + 0.1 * k) for k in range(5)])[None]  # [1, 5, S, D]
    out = trial_log_likelihood_draws(model, draws, arrays, data.n_trials, batch=2)
    assert out.shape == (1, 5, data.n_trials)
    one = np.asarray(trial_log_likelihood(model, jnp.asarray(draws[0, 3]), arrays, data.n_trials))
    np.testing.assert_allclose(out[0, 3], one, rtol=1e-12)


def _rule_model(model, rule):
    import dataclasses

    from pmirl.arbitration import Rule

    return dataclasses.replace(model, rule=Rule(rule))


def test_rule_models_match_the_objective_per_trial_and_in_total(small_population):
    data, model, thetas = small_population
    for rule in ("schedule", "state-weights"):
        ruled = _rule_model(model, rule)
        extra = ruled.rule.defaults(ruled.module_names)
        bounds = ruled.bounds[len(thetas[0]) :]
        extra = np.clip(extra + 0.3 * np.arange(1, extra.size + 1), bounds[:, 0], bounds[:, 1])
        th = np.concatenate([thetas, np.tile(extra, (data.n_subjects, 1))], axis=1)
        arrays = prepare(ruled, data)
        ll = np.asarray(decision_log_likelihood(ruled, jnp.asarray(th), arrays))
        spec, stacked = subject_objectives(ruled, data)
        for s in range(data.n_subjects):
            mask = data.subject_index == s
            expected = Objective(ruled, data.demos.subset(mask)).log_likelihood(th[s])
            np.testing.assert_allclose(ll[mask].sum(), expected, rtol=1e-10)
        total = float(total_log_likelihood(spec, jnp.asarray(th), stacked))
        np.testing.assert_allclose(total, ll.sum(), rtol=1e-10)
        # the rule changes the likelihood (the sum model's value differs)
        plain = np.asarray(
            decision_log_likelihood(model, jnp.asarray(thetas), prepare(model, data))
        )
        assert abs(plain.sum() - ll.sum()) > 1e-3
