"""NUTS inference: ArviZ structure, diagnostics and their warning, netCDF round trip, tables."""

import json

import numpy as np
import pytest

from pmirl.population import tables
from pmirl.population.infer import DiagnosticsWarning, Sampler, infer, load, settings_of


@pytest.fixture(scope="module")
def posterior(small_population):
    data, model, _ = small_population
    return infer(data, model, sampler=Sampler(chains=2, warmup=300, draws=300, seed=3), warn=False)


def test_inference_data_holds_per_trial_log_likelihood_and_derived_quantities(posterior):
    idata = posterior.idata
    ll = idata.log_likelihood["actions"]
    assert ll.dims == ("chain", "draw", "trial") and ll.shape == (2, 300, 9)
    assert list(idata.log_likelihood["trial"].values)[:2] == ["1/1", "1/2"]
    rewards = idata.posterior["subject_reward"].values
    np.testing.assert_allclose(np.abs(rewards).sum(axis=-1), 1.0, rtol=1e-12)
    d = idata.posterior["population_discount"].values
    assert ((d > 0.1) & (d < 0.9)).all()
    # the per-trial values sum to the model's log likelihood at the same draw
    from pmirl.objective import Objective

    data = posterior.data
    theta = idata.posterior["subject_theta"].values[1, 7]
    direct = sum(
        Objective(posterior.model, data.demos.subset(data.subject_index == s)).log_likelihood(
            theta[s]
        )
        for s in range(data.n_subjects)
    )
    np.testing.assert_allclose(ll.values[1, 7].sum(), direct, rtol=1e-9)


def test_diagnostics_are_reported(posterior):
    diag = posterior.diagnostics
    assert set(diag) >= {"r_hat_max", "ess_bulk_min", "ess_tail_min", "divergences", "draws"}
    assert diag["draws"] == 600 and diag["chains"] == 2
    assert 0.99 < diag["r_hat_max"] < 1.2
    assert diag["ess_bulk_min"] > 20
    assert diag["ok"] == (not diag["problems"])


def test_a_deliberately_bad_run_warns(small_population):
    data, model, _ = small_population
    with pytest.warns(DiagnosticsWarning, match="ESS"):
        post = infer(data, model, sampler=Sampler(chains=2, warmup=15, draws=15, seed=0))
    assert not post.diagnostics["ok"]
    assert any("ESS" in p for p in post.diagnostics["problems"])


def test_netcdf_round_trip(posterior, tmp_path):
    path = posterior.save(tmp_path / "posterior.nc")
    back = load(path)
    for name in ("mu", "tau", "z", "subject_reward", "population_discount"):
        np.testing.assert_array_equal(back.posterior[name].values, posterior.idata.posterior[name])
    np.testing.assert_array_equal(
        back.log_likelihood["actions"].values, posterior.idata.log_likelihood["actions"].values
    )
    assert settings_of(back)["variant"] == "hierarchical"
    assert tables.subject_table(back).equals(tables.subject_table(posterior.idata))
    with pytest.raises(FileNotFoundError, match="no such posterior"):
        load(tmp_path / "missing.nc")


def test_summary_has_population_modules_with_intervals(posterior):
    summary = tables.summary(posterior.idata, posterior.diagnostics)
    json.dumps(summary)
    for module in ("target", "obstacle", "path"):
        for q in ("reward", "discount"):
            entry = summary["population"][module][q]
            assert entry["low"] <= entry["mean"] <= entry["high"]
    assert summary["diagnostics"]["draws"] == 600
    assert set(summary["subjects"]) == {"1", "2", "3"}


def test_independent_variant_has_no_population(small_population):
    data, model, _ = small_population
    post = infer(data, model, "independent", Sampler(chains=1, warmup=30, draws=30), warn=False)
    assert not tables.has_population(post.idata)
    with pytest.raises(ValueError, match="no population"):
        tables.population_table(post.idata)
    assert "population" not in tables.summary(post.idata, post.diagnostics)


@pytest.mark.slow
def test_a_pooled_rule_model_carries_the_rule_parameters(small_population):
    import dataclasses

    from pmirl.arbitration import Rule
    from pmirl.objective import Objective

    data, model, _ = small_population
    ruled = dataclasses.replace(model, rule=Rule("schedule"))
    sampler = Sampler(chains=2, warmup=60, draws=40, seed=2)
    post = infer(data, ruled, variant="pooled", sampler=sampler, warn=False)
    theta = post.idata.posterior["subject_theta"]
    assert list(theta["parameter"].values[-3:]) == [
        "schedule.temperature",
        "obstacle.urgency",
        "path.urgency",
    ]
    draw = theta.values[1, 5]
    ll = post.idata.log_likelihood["actions"].values[1, 5]
    direct = sum(
        Objective(ruled, data.demos.subset(data.subject_index == s)).log_likelihood(draw[s])
        for s in range(data.n_subjects)
    )
    np.testing.assert_allclose(ll.sum(), direct, rtol=1e-9)


def test_compiled_initialisation_gives_numpyros_starting_state(small_population):
    """The compiled NUTS initialisation (``compiled_init_nuts``) starts the chains where
    NumPyro's eager one does: same position, potential, gradient and step size (rounding)."""
    import jax
    from numpyro.infer import NUTS, init_to_uniform

    from pmirl.population.infer import compiled_init_nuts, nuts_kernel
    from pmirl.population.model import Parameterisation, PopulationModel, Priors
    from pmirl.population.pointwise import subject_objectives

    data, model, _ = small_population
    spec, stacked = subject_objectives(model, data, None)
    pm = PopulationModel(
        Parameterisation(model, Priors()), "hierarchical", data.n_subjects,
        tuple(data.group_of_subject.tolist()), "mixed", spec,
    )  # fmt: skip
    sampler = Sampler(chains=2, seed=0)
    compiled = nuts_kernel(pm, sampler)
    assert isinstance(compiled, compiled_init_nuts()) and isinstance(compiled, NUTS)
    eager = NUTS(
        pm,
        target_accept_prob=sampler.target_accept,
        max_tree_depth=sampler.max_tree_depth,
        dense_mass=sampler.dense_mass,
        init_strategy=init_to_uniform(radius=1.0),
    )
    keys = jax.random.split(jax.random.PRNGKey(4), 2)
    a = compiled.init(keys, 50, None, (stacked,))
    b = eager.init(keys, 50, None, (stacked,))
    for name in ("z", "z_grad"):
        for site in b._asdict()[name]:
            np.testing.assert_allclose(
                a._asdict()[name][site], b._asdict()[name][site], rtol=1e-9, atol=1e-12
            )
    np.testing.assert_allclose(a.potential_energy, b.potential_energy, rtol=1e-12)
    np.testing.assert_allclose(a.adapt_state.step_size, b.adapt_state.step_size, rtol=1e-6)
    # and the compiled kernel samples: one vectorised step from that state
    state = compiled.sample(a, (stacked,), {})
    assert np.all(np.isfinite(state.potential_energy))


def test_a_dense_mass_matrix_is_not_estimated_from_fewer_draws_than_dimensions():
    from pmirl.population.infer import adapts_mass

    mass = {("mu", "tau", "x_c", "z"): np.eye(30)}  # three subjects, six parameters each
    assert adapts_mass(Sampler(warmup=300), mass)  # the last window: 100 draws
    assert not adapts_mass(Sampler(warmup=30), mass)  # 23 draws
    assert adapts_mass(Sampler(warmup=30, adapt_mass="always"), mass)
    assert not adapts_mass(Sampler(warmup=300, adapt_mass="never"), mass)
    assert adapts_mass(Sampler(warmup=30), None)  # no matrix to keep (init="uniform")
    assert adapts_mass(Sampler(warmup=30, dense_mass=False), {"x": np.ones(30)})
    with pytest.raises(ValueError, match="adapt_mass must be one of"):
        Sampler(adapt_mass="sometimes")


def test_adapt_mass_reaches_the_sampler(small_population):
    """A short warm-up keeps the Laplace matrix ("auto" draws as "never"); "always" differs."""
    data, model, _ = small_population
    draws = {
        mode: infer(
            data, model, sampler=Sampler(chains=2, warmup=30, draws=20, adapt_mass=mode),
            warn=False,
        ).idata.posterior["mu"].values
        for mode in ("auto", "never", "always")
    }  # fmt: skip
    np.testing.assert_array_equal(draws["auto"], draws["never"])
    assert not np.allclose(draws["auto"], draws["always"])
