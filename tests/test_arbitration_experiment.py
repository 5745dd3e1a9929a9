"""``pmirl reproduce arbitration`` end to end on tiny synthetic data."""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest

from pmirl.experiments import arbitration
from pmirl.navigation.rules import RuleFits


def tiny_config(root):
    from pmirl.navigation.simulate import simulate_to_folder

    paths = simulate_to_folder((4,), 2, 3, 7, root / "synthetic", max_steps=60)
    return arbitration.Config(
        data=paths["vr_walking"],
        fits=RuleFits(folds=2, n_starts=1, cmaes_evaluations=300),
        walks_per_trial=1,
    )


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("arbitration")
    result = arbitration.run(tiny_config(root), root / "out", progress=False)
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


def test_every_rule_fit_is_a_work_unit_and_a_dask_cluster_gives_the_same_results(tmp_path):
    """Per task: the pooled fit, its 2 folds, and each of 2 subjects' fit and 2 folds (9 units)
    on a real 2-worker cluster give the same rows, fits and walks as in this process (two
    rules: the cheap ones)."""
    distributed = pytest.importorskip("distributed")
    from _cluster import on_local_cluster, untimed

    from pmirl.data.io import load_trials
    from pmirl.navigation.arbitration_study import task_jobs
    from pmirl.navigation.decisions import decisions
    from pmirl.report import to_jsonable

    config = dataclasses.replace(
        tiny_config(tmp_path), fits=RuleFits(("sum", "state-weights"), folds=2, n_starts=1)
    )
    here = arbitration.run(config, tmp_path / "here", progress=False).summary
    trials, _ = load_trials(config.data, None, None, None, None)
    data, _ = decisions(trials, config.navigation)
    jobs = task_jobs(data, config.study, 0)
    assert sorted(map(str, jobs)) == sorted(
        str((by, s, *k))
        for by, s in (("pooled", None), ("subject", "1"), ("subject", "2"))
        for k in (("fit",), ("fold", 0), ("fold", 1))
    )
    again = pickle.loads(pickle.dumps(jobs))  # workers in other processes get them
    fold = ("pooled", None, "fold", 1)
    np.testing.assert_array_equal(again[fold].weights, jobs[fold].weights)
    with on_local_cluster() as client, distributed.get_task_stream(client) as stream:
        there = arbitration.run(config, tmp_path / "there", progress=False).summary
    assert len(stream.data) == len(jobs)
    for part in ("rows", "fits", "walks", "humans"):
        assert untimed(to_jsonable(there[part])) == untimed(to_jsonable(here[part])), part
