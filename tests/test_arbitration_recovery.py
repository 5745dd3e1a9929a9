"""``pmirl reproduce arbitration-recovery`` on a reduced configuration."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pmirl.arbitration import RULES
from pmirl.experiments import arbitration_recovery as recovery
from pmirl.navigation.arbitration_study import confusion, parsimonious_winner, true_theta
from pmirl.navigation.rules import RuleFits, rule_model
from pmirl.navigation.synthetic import StudySize

REDUCED = dict(
    n_datasets=1,
    size=StudySize(n_subjects=4, n_trials=4, max_steps=40),
    fits=RuleFits(("sum", "state-weights"), folds=2, n_starts=1),
)


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("arbitration-recovery")
    return out, recovery.run(recovery.Config(**REDUCED), out, progress=False)


def test_reduced_recovery_writes_a_confusion_matrix(reduced):
    tmp_path, result = reduced
    saved = json.loads((tmp_path / "confusion.json").read_text())
    assert saved["rules"] == ["sum", "state-weights"]
    matrix = np.asarray(saved["matrix"])
    assert matrix.shape == (2, 2)
    np.testing.assert_allclose(matrix.sum(axis=1), 1.0)
    assert saved["n_datasets"] == [1, 1]
    for record in result["datasets"]:
        totals = record["cv_log_likelihood"]
        assert record["winner_by_cv"] == max(totals, key=totals.get)
        trials = {r: np.asarray(v) for r, v in record["cv_log_likelihood_per_trial"].items()}
        assert record["winner"] == parsimonious_winner(trials, record["n_parameters"])
        for rule, values in trials.items():
            assert np.isclose(values.sum(), totals[rule]) and values.size == 4
    assert np.asarray(saved["matrix_by_cv"]).shape == (2, 2) and saved["tie_se"] == 1.0
    names = {r["parameter"] for r in result["recovery"] if r["rule"] == "state-weights"}
    assert {"target.midpoint", "obstacle.slope", "path.reward"} <= names
    assert (tmp_path / "confusion.png").stat().st_size > 0
    assert "generating" in (tmp_path / "arbitration-recovery.md").read_text()


def test_each_data_set_is_a_work_unit_and_a_dask_cluster_gives_the_same_results(reduced, tmp_path):
    """The 2 rules x 1 data set on a real 2-worker cluster: the same records and recovery."""
    distributed = pytest.importorskip("distributed")
    from _cluster import on_local_cluster, untimed

    from pmirl.report import to_jsonable

    _, here = reduced
    with on_local_cluster() as client, distributed.get_task_stream(client) as stream:
        there = recovery.run(recovery.Config(**REDUCED), tmp_path, progress=False)
    assert len(stream.data) == 2  # one unit per data set (its folds run inside it)
    for part in ("datasets", "recovery", "confusion"):
        assert untimed(to_jsonable(there[part])) == untimed(to_jsonable(here[part])), part


def test_worker_processes_give_the_same_results(reduced, tmp_path):
    """The units and their results cross process boundaries (pickled) on a local cluster of 2
    worker processes (``parallel.cluster(workers=2)``, as ``--workers 2``): the same results."""
    pytest.importorskip("distributed")
    from _cluster import untimed

    from pmirl import parallel
    from pmirl.report import to_jsonable

    _, here = reduced
    with parallel.cluster(workers=2) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        there = recovery.run(recovery.Config(**REDUCED), tmp_path, progress=False)
    for part in ("datasets", "recovery", "confusion"):
        assert untimed(to_jsonable(there[part])) == untimed(to_jsonable(here[part])), part


def test_true_parameters_fit_each_rule():
    for rule in RULES:
        model = rule_model(rule)
        theta = true_theta(rule, model)
        assert theta.shape == (model.n_parameters,)
        assert ((theta >= model.bounds[:, 0]) & (theta <= model.bounds[:, 1])).all(), rule


def test_confusion_counts_winners_per_generating_rule():
    records = [
        {"rule": "sum", "winner": "sum", "winner_by_cv": "schedule"},
        {"rule": "sum", "winner": "schedule", "winner_by_cv": "schedule"},
        {"rule": "schedule", "winner": "schedule", "winner_by_cv": "schedule"},
    ]
    result = confusion(records, ("sum", "schedule"))
    assert result["matrix"] == [[0.5, 0.5], [0.0, 1.0]]
    assert result["diagonal"] == [0.5, 1.0]
    assert confusion(records, ("sum", "schedule"), "winner_by_cv")["matrix"] == [[0, 1], [0, 1]]


def test_config_errors():
    with pytest.raises(ValueError, match="include 'sum'"):
        recovery.Config(fits=RuleFits(rules=("schedule",)))
    with pytest.raises(ValueError, match="folds"):
        recovery.Config(size=StudySize(n_trials=2), fits=RuleFits(folds=4))
    with pytest.raises(ValueError, match="n_datasets"):
        recovery.Config(n_datasets=0)


def test_parsimonious_winner_is_the_simplest_rule_within_one_se():
    rng = np.random.default_rng(0)
    sizes = {"sum": 6, "schedule": 9, "state-weights": 12}
    base = rng.normal(-100.0, 5.0, size=32)
    noise = rng.normal(0.0, 1.0, size=32)
    noise = (noise - noise.mean()) / noise.std(ddof=1)  # SE of a difference: sqrt(32) = 5.7
    close = {"sum": base, "schedule": base + 0.1 + noise, "state-weights": base - 3.0 + noise}
    assert parsimonious_winner(close, sizes) == "sum"  # schedule ahead by ~3, within 1 SE
    assert parsimonious_winner(close, sizes, tie_se=0.0) == "schedule"  # the best by CV
    clear = {**close, "state-weights": base + 2.0 + noise}  # ahead by ~64 >> 1 SE
    assert parsimonious_winner(clear, sizes) == "state-weights"
    with pytest.raises(ValueError, match="tie_se"):
        parsimonious_winner(close, sizes, tie_se=-1.0)
