"""PSIS-LOO per combination rule in ``pmirl reproduce arbitration`` (tiny synthetic data)."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from pmirl.experiments import arbitration, registry
from pmirl.navigation import arbitration_study
from pmirl.navigation.rules import RuleFits
from pmirl.population.infer import Sampler


@pytest.fixture(scope="module")
def with_loo(tmp_path_factory):
    pytest.importorskip("numpyro")
    pytest.importorskip("arviz")
    from pmirl.navigation.simulate import simulate_to_folder

    root = tmp_path_factory.mktemp("arbitration-loo")
    paths = simulate_to_folder((4,), 2, 3, 11, root / "synthetic", max_steps=60)
    config = arbitration.Config(
        data=paths["vr_walking"],
        fits=RuleFits(("sum", "schedule-hard", "state-weights"), 2, 1, 200),
        by=("pooled", "subject"),
        subject_cv=False,
        walks_per_trial=0,
        loo=Sampler(chains=2, warmup=60, draws=60),
    )
    result = arbitration.run(config, root / "out", progress=False)
    return result.summary, root / "out"


@pytest.mark.slow
def test_loo_columns_filled_for_sampled_rules_and_null_for_the_hard_schedule(with_loo):
    summary, out = with_loo
    rows = {(r["rule"], r["by"]): r for r in summary["rows"]}
    for rule in ("sum", "state-weights"):
        r = rows[rule, "pooled"]
        assert np.isfinite(r["loo_elpd"]) and r["loo_elpd"] < 0 and r["loo_elpd_se"] > 0
        assert np.isfinite(r["loo_pareto_k_max"]) and 0 <= r["loo_pareto_k_over_0_7"] <= 6
        assert np.isfinite(r["loo_r_hat_max"])
    assert rows["sum", "pooled"]["loo_elpd_vs_sum"] == 0.0
    weights = rows["state-weights", "pooled"]
    assert np.isfinite(weights["loo_elpd_se_vs_sum"]) and weights["loo_elpd_se_vs_sum"] > 0
    # elpd difference = difference of the elpds (paired over the same trials)
    assert weights["loo_elpd_vs_sum"] == pytest.approx(
        weights["loo_elpd"] - rows["sum", "pooled"]["loo_elpd"], abs=1e-6
    )
    hard = rows["schedule-hard", "pooled"]
    assert hard["loo_elpd"] is None and hard["loo_elpd_se_vs_sum"] is None
    assert "not sampled" in hard["loo_note"]
    assert all(rows[rule, "subject"]["loo_elpd"] is None for rule in ("sum", "state-weights"))
    saved = json.loads((out / "arbitration.json").read_text())
    assert {r["rule"]: r["loo_elpd"] for r in saved["rows"] if r["by"] == "pooled"} == {
        rule: rows[rule, "pooled"]["loo_elpd"] for rule in ("sum", "schedule-hard", "state-weights")
    }
    table = (out / "arbitration.md").read_text()
    assert "LOO - sum (SE)" in table
    assert f"{weights['loo_elpd_vs_sum']:.1f}" in table


def test_loo_needs_the_bayes_extra(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "numpyro" else real(name, *a)
    )
    assert "pmirl[bayes]" in arbitration_study.bayes_missing()
    with pytest.raises(ValueError, match=r"numpyro not installed.*pmirl\[bayes\]"):
        arbitration.Config(data=".", loo=Sampler(chains=2))
    arbitration.Config(data=".", loo=None)  # off: nothing needed


def test_the_loo_options_map_onto_the_nested_sampler():
    pytest.importorskip("numpyro")
    pytest.importorskip("arviz")
    entry = registry.get("arbitration")
    off = entry.config_from_options(data=".", loo=False, seed=5)
    assert off.loo is None
    on = entry.config_from_options(data=".", loo=True, loo_draws=50, seed=5)
    assert (on.loo.chains, on.loo.warmup, on.loo.draws) == (2, 50, 50)
    assert on.loo.seed == 5  # the master seed seeds the chains
    assert entry.config_from_options(data=".", loo=True).loo.draws == registry.LOO_DRAWS
    with pytest.raises(ValueError, match="draws"):  # checked before any fit
        entry.config_from_options(data=".", loo=True, loo_draws=0)
    with pytest.raises(ValueError, match="give loo before setting loo.draws"):
        entry.config_from_options(data=".", loo=False, loo_draws=50)
