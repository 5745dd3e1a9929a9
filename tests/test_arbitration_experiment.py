"""``pmirl reproduce arbitration`` end to end on tiny synthetic data."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pmirl.experiments import arbitration
from pmirl.navigation.rules import RuleFits


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from pmirl.navigation.simulate import simulate_to_folder

    root = tmp_path_factory.mktemp("arbitration")
    paths = simulate_to_folder((4,), 2, 3, 7, root / "synthetic", max_steps=60)
    config = arbitration.Config(
        data=paths["vr_walking"],
        fits=RuleFits(folds=2, n_starts=1, cmaes_evaluations=300),
        walks_per_trial=1,
    )
    result = arbitration.run(config, root / "out", progress=False)
    assert result.files["json"] == root / "out" / "arbitration.json"
    return result.summary, root / "out"


def test_rows_have_every_rule_grouping_and_score(tiny):
    summary, out = tiny
    rows = summary["rows"]
    assert {(r["rule"], r["by"]) for r in rows} == {
        (rule, by) for rule in arbitration.RULES for by in arbitration.BY
    }
    for r in rows:
        assert set(arbitration.ROW_COLUMNS) <= set(r)
        assert np.isfinite(r["cv_log_likelihood"]) and r["cv_log_likelihood"] < 0
        assert r["n_trials"] == 6 and r["targets_hit_per_trial"] >= 0
        assert r["loo_elpd"] is None and r["loo_elpd_se_vs_sum"] is None  # loo off by default
    sums = [r for r in rows if r["rule"] == "sum"]
    assert all(r["cv_log_likelihood_vs_sum"] == 0 for r in sums)
    # per subject: two subjects' parameters count twice
    pooled = {r["rule"]: r for r in rows if r["by"] == "pooled"}
    subject = {r["rule"]: r for r in rows if r["by"] == "subject"}
    assert subject["sum"]["n_parameters"] == 2 * pooled["sum"]["n_parameters"]
    # the state-weights fit starts at the sum's optimum: never below it in sample
    assert pooled["state-weights"]["log_likelihood"] >= pooled["sum"]["log_likelihood"] - 1e-6


def test_outputs_are_written(tiny):
    summary, out = tiny
    saved = json.loads((out / "arbitration.json").read_text())
    assert len(saved["rows"]) == len(summary["rows"])
    assert saved["humans"]
    for name in (
        "arbitration.csv",
        "arbitration.md",
        "arbitration-likelihood.png",
        "arbitration-hits.png",
        "arbitration-scene.png",
    ):
        assert (out / name).stat().st_size > 0
    assert "schedule-hard" in (out / "arbitration.md").read_text()


def test_config_errors():
    with pytest.raises(ValueError, match="unknown rule"):
        arbitration.Config(data=".", fits=RuleFits(rules=("max",)))
    with pytest.raises(ValueError, match="folds"):
        arbitration.Config(data=".", fits=RuleFits(folds=1))
    only = arbitration.Config(data=".", fits=RuleFits(rules=("schedule",)))
    assert only.rules == ("sum", "schedule")  # the reference is always compared
