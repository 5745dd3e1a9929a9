"""Tests for pmirl.experiments.figure_4_7 (thesis Figure 4.7: parameters per subject, task 4)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from _cluster import on_local_cluster
from matplotlib.container import BarContainer
from scipy.stats import t as student_t

from pmirl.experiments.figure_4_7 import (
    PARAMETERS,
    SUMMARY_COLUMNS,
    TRIAL_COLUMNS,
    Config,
    make_figure,
    run,
)
from pmirl.navigation.simulate import simulate_study

N_TRIALS = 3


@pytest.fixture(scope="module")
def study():
    trials, truth = simulate_study(tasks=(4,), n_subjects=2, n_trials=N_TRIALS, seed=5)
    return trials, truth


@pytest.fixture(scope="module")
def tiny_run(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("figure-4.7")
    config = Config(n_starts=2)
    return out, config, run(config, out, progress=False, trials=study[0])


def test_run_writes_png_csv_json(tiny_run):
    out, _, result = tiny_run
    assert (out / "figure-4.7.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with (out / "figure-4.7.csv").open() as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert tuple(reader.fieldnames) == SUMMARY_COLUMNS
    assert len(rows) == 2 * len(PARAMETERS)  # subjects x parameters
    assert {(r["subject"], r["parameter"]) for r in rows} == {
        (s, p) for s in ("1", "2") for p in PARAMETERS
    }
    for r in rows:
        assert int(r["n_trials"]) == N_TRIALS
        assert float(r["low"]) <= float(r["mean"]) <= float(r["high"])
        assert float(r["min"]) <= float(r["median"]) <= float(r["max"])
    with (out / "figure-4.7-trials.csv").open() as f:
        reader = csv.DictReader(f)
        trials = list(reader)
    assert tuple(reader.fieldnames) == TRIAL_COLUMNS
    assert len(trials) == 2 * N_TRIALS
    for t in trials:
        weights = [float(t[p]) for p in PARAMETERS[:3]]
        assert sum(abs(w) for w in weights) == pytest.approx(1.0)
        assert all(0.1 - 1e-9 <= float(t[p]) <= 0.9 + 1e-9 for p in PARAMETERS[3:])
    saved = json.loads((out / "figure-4.7.json").read_text())
    assert saved["counts"]["n_trials"] == saved["counts"]["n_fitted"] + saved["counts"]["n_skipped"]
    assert saved["counts"]["n_fitted"] == 2 * N_TRIALS
    assert [b["parameter"] for b in saved["between_subjects"]] == list(PARAMETERS)
    assert set(saved["subject_fits"]) == {"1", "2"}
    assert "Kruskal-Wallis" in (out / "figure-4.7.md").read_text()


def test_summary_is_the_mean_and_t_interval_of_the_trial_fits(tiny_run):
    _, config, result = tiny_run
    for row in result["summary"]:
        values = [t[row["parameter"]] for t in result["trials"] if t["subject"] == row["subject"]]
        mean, sd = np.mean(values), np.std(values, ddof=1)
        half = student_t.ppf(0.975, len(values) - 1) * sd / np.sqrt(len(values))
        assert row["mean"] == pytest.approx(mean)
        assert row["low"] == pytest.approx(mean - half)
        assert row["high"] == pytest.approx(mean + half)


def test_subject_fits_have_intervals_around_their_estimates(tiny_run):
    _, _, result = tiny_run
    for fit in result["subject_fits"].values():
        for p in PARAMETERS:
            iv = fit["intervals"][p]
            assert iv["low"] <= iv["estimate"] <= iv["high"]
        # the obstacle and target weights have the expected signs on these synthetic walkers
        assert fit["intervals"]["target.weight"]["estimate"] > 0
        assert fit["intervals"]["obstacle.weight"]["estimate"] < 0


def test_figure_has_one_bar_per_module_per_subject(tiny_run):
    _, config, result = tiny_run
    fig = make_figure(result["summary"], result["trials"], config)
    axes = fig.axes
    assert len(axes) == 2
    for ax in axes:
        bars = [c for c in ax.containers if isinstance(c, BarContainer)]
        assert len(bars) == 2  # one container per subject
        assert [len(c) for c in bars] == [3, 3]  # one bar per module
        heights = sorted(round(p.get_height(), 9) for c in bars for p in c)
        assert len(heights) == 6
    labels = [t.get_text() for t in axes[0].get_xticklabels()]
    assert labels == ["target", "obstacle", "path"]
    weight_means = sorted(
        round(r["mean"], 9) for r in result["summary"] if r["parameter"].endswith(".weight")
    )
    assert (
        sorted(
            round(p.get_height(), 9)
            for c in axes[0].containers
            if isinstance(c, BarContainer)
            for p in c
        )
        == weight_means
    )


def test_too_few_decisions_are_skipped_and_reported(study, tmp_path):
    with pytest.raises(ValueError, match="no trial could be fitted"):
        run(Config(min_decisions=100_000), tmp_path, progress=False, trials=study[0])


def test_config_and_missing_data(tmp_path, study):
    with pytest.raises(ValueError, match="method"):
        Config(method="adam")
    with pytest.raises(ValueError, match="discount_bounds"):
        Config(discount_bounds=(0.9, 0.1))
    with pytest.raises(ValueError, match="Config.data"):
        run(Config(), tmp_path, progress=False)
    with pytest.raises(ValueError, match="no trials of task 3"):
        run(Config(task=3), tmp_path, progress=False, trials=study[0])


def test_on_a_dask_cluster_the_fits_are_the_same(tiny_run, study, tmp_path):
    """Every trial and subject fit is a work unit: on a 2-worker cluster the same files."""
    out, config, _ = tiny_run
    with on_local_cluster():
        run(config, tmp_path, progress=False, trials=study[0])
    for name in ("figure-4.7.csv", "figure-4.7-trials.csv", "figure-4.7-between.csv"):
        assert (tmp_path / name).read_text() == (out / name).read_text()
