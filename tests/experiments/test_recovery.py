"""Tests for pmirl.experiments.recovery (parameter recovery on synthetic subjects)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from _cluster import on_local_cluster
from scipy.stats import norm

from pmirl.experiments.recovery import FIT_COLUMNS, SUMMARY_COLUMNS, Config, run
from pmirl.navigation.recovery import PARAMETERS, error, truth_values
from pmirl.navigation.simulate import simulate_study
from pmirl.navigation.synthetic import StudySize, SubjectSpread

SMALL = dict(tasks=(4,), size=StudySize(n_subjects=2, n_trials=5), seed=2, n_starts=4)
TOLERANCE = {  # mean absolute error allowed on task 4 (all modules active: identified)
    "target.weight": 0.08,
    "obstacle.weight": 0.08,
    "path.weight": 0.12,
    "target.discount": 0.1,
    "obstacle.discount": 0.1,
}
Z = norm.ppf(0.975)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("recovery")
    return out, run(Config(**SMALL), out, progress=False)


def test_run_writes_the_files(small_run):
    out, result = small_run
    assert (out / "recovery.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with (out / "recovery.csv").open() as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert tuple(reader.fieldnames) == SUMMARY_COLUMNS
    assert [r["parameter"] for r in rows] == list(PARAMETERS)
    with (out / "recovery-fits.csv").open() as f:
        reader = csv.DictReader(f)
        fits = list(reader)
    assert tuple(reader.fieldnames) == FIT_COLUMNS
    assert len(fits) == 2 * len(PARAMETERS)
    saved = json.loads((out / "recovery.json").read_text())
    assert set(saved) >= {"config", "truth", "fits", "rows", "summary", "timings", "files"}
    assert saved["config"]["size"] == {"n_subjects": 2, "n_trials": 5, "max_steps": 500}
    assert saved["config"]["spread"] == {"reward": 0.05, "discount": 0.05, "eta": 0.2}
    assert "coverage" in (out / "recovery.md").read_text()


def test_task_4_is_recovered_within_tolerance(small_run):
    _, result = small_run
    summary = {r["parameter"]: r for r in result["summary"]}
    for parameter, tolerance in TOLERANCE.items():
        assert summary[parameter]["mae"] < tolerance, (parameter, summary[parameter])
    for r in result["summary"]:
        assert 0.0 <= r["coverage"] <= 1.0
        assert r["n_fits"] == 2


def test_rows_compare_with_the_simulated_truth(small_run):
    _, result = small_run
    for row in result["rows"]:
        true = truth_values(result["truth"]["subjects"][row["subject"]][str(row["task"])])
        assert row["truth"] == true[row["parameter"]]
        assert row["error"] == pytest.approx(error(row["parameter"], row["estimate"], row["truth"]))
        assert row["covered"] == (row["low"] <= row["truth"] <= row["high"])
        assert row["low"] <= row["estimate"] <= row["high"]
    weights = {}
    for row in result["rows"]:
        if row["parameter"].endswith(".weight"):
            weights.setdefault(row["subject"], []).append(row["estimate"])
    for values in weights.values():
        assert sum(abs(v) for v in values) == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(tasks=(5,)), "tasks"),
        (dict(tasks=(4, 4)), "repeat"),
        (dict(method="adam"), "method"),
        (dict(discount_bounds=(0.5, 0.5)), "discount_bounds"),
        (dict(level=1.0), "level"),
    ],
)
def test_config_rejects_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Config(**kwargs)


def test_study_size_and_spread_reject_bad_settings():
    for bad, match in ((dict(n_subjects=0), "n_subjects"), (dict(max_steps=0), "max_steps")):
        with pytest.raises(ValueError, match=match):
            StudySize(**bad)
    with pytest.raises(ValueError, match="eta"):
        SubjectSpread(eta=-0.1)


def test_study_size_simulates_the_study_it_describes():
    size = StudySize(n_subjects=2, n_trials=1, max_steps=30)
    still = SubjectSpread(reward=0.0, discount=0.0, eta=0.0)
    trials, truth = size.simulate(4, 3, spread=still)
    options = {"max_steps": 30, "subject_options": still.draw_options()}
    same, same_truth = simulate_study(4, 2, 1, 3, **options)
    assert [(t.subject, t.trial) for t in trials] == [(t.subject, t.trial) for t in same]
    for mine, theirs in zip(trials, same, strict=True):
        np.testing.assert_array_equal(mine.position, theirs.position)
    assert truth["subjects"] == same_truth["subjects"]
    assert truth["subjects"]["1"] == truth["subjects"]["2"]  # no spread: the same parameters
    assert all(t.n_samples <= 31 for t in trials)
    _, spread_truth = size.simulate(4, 3)
    assert spread_truth["subjects"]["1"] != spread_truth["subjects"]["2"]


def test_on_a_dask_cluster_the_fits_are_the_same(small_run, tmp_path):
    """Every subject x task fit is a work unit: on a 2-worker cluster the same numbers."""
    out, _ = small_run
    with on_local_cluster():
        run(Config(**SMALL), tmp_path, progress=False)
    assert (tmp_path / "recovery.csv").read_text() == (out / "recovery.csv").read_text()
    with (
        (out / "recovery-fits.csv").open() as here,
        (tmp_path / "recovery-fits.csv").open() as there,
    ):
        untimed = [
            [{k: v for k, v in r.items() if "time" not in k} for r in csv.DictReader(f)]
            for f in (here, there)
        ]
    assert untimed[0] == untimed[1]
