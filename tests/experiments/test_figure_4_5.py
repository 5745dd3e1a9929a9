"""Tests for pmirl.experiments.figure_4_5 (thesis Figure 4.5: targets and obstacles hit)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from pmirl.data.vr_walking import THESIS_DROP_FIRST
from pmirl.experiments.figure_4_5 import (
    MEASURES,
    SUMMARY_COLUMNS,
    TRIAL_COLUMNS,
    WALKERS,
    Config,
    run,
)
from pmirl.navigation.simulate import simulate_study, write_study

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FAST_FIT = {"method": "lbfgs", "fit_options": {"n_starts": 2}}


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    """1 simulated subject x 2 trials per task (vr-walking copy read back by run)."""
    trials, truth = simulate_study(n_subjects=1, n_trials=2, seed=5)
    paths = write_study(trials, truth, tmp_path_factory.mktemp("study"))
    return paths["samples"].parent, trials


@pytest.fixture(scope="module")
def tiny_run(tiny_study, tmp_path_factory):
    data, _ = tiny_study
    out = tmp_path_factory.mktemp("figure-4.5")
    config = Config(data=data, walks_per_trial=2, drop_first=0, drop_last=0, **FAST_FIT)
    return out, run(config, out, progress=False)


def test_run_writes_png_and_tables_with_the_expected_fields(tiny_run):
    out, result = tiny_run
    png = out / "figure-4.5.png"
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 10_000
    with (out / "figure-4.5.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == SUMMARY_COLUMNS
    assert {(r["task"], r["walker"], r["measure"]) for r in rows} == {
        (str(t), w, m) for t in (1, 2, 3, 4) for w in WALKERS for m in MEASURES
    }
    for r in rows:
        assert float(r["ci_low"]) - 1e-9 <= float(r["mean"]) <= float(r["ci_high"]) + 1e-9
        assert int(r["n_trials"]) == 2
    saved = json.loads((out / "figure-4.5.json").read_text())
    assert "bootstrap" in saved["interval"]
    assert saved["summary"] == result["summary"]
    assert set(saved["fits"]) == {"1", "2", "3", "4"}
    assert "| task | walker |" in saved["table"]


def test_trial_records_count_every_walk_and_the_humans_hits(tiny_run, tiny_study):
    out, result = tiny_run
    _, trials = tiny_study
    with (out / "figure-4.5-trials.csv").open() as f:
        records = list(csv.DictReader(f))
    assert tuple(records[0]) == TRIAL_COLUMNS
    per_walker = {w: sum(r["walker"] == w for r in records) for w in WALKERS}
    # 8 human trials; softmax modular and random walk twice each, greedy reflex once
    assert per_walker == {"human": 8, "modular": 16, "reflex": 8, "random": 16}
    for t in trials:
        mine = [
            r
            for r in records
            if r["walker"] == "human" and r["subject"] == t.subject and int(r["trial"]) == t.trial
        ]
        assert len(mine) == 1
        # simulated walks record every collection in removed_at, from sample 1 on
        assert int(mine[0]["targets_hit"]) == int((t.target_removed_at >= 0).sum())
        assert int(mine[0]["obstacles_hit"]) == int((t.obstacle_removed_at >= 0).sum())
    # the summary's human mean is the mean of those counts
    for task in (1, 2, 3, 4):
        counts = [int((t.target_removed_at >= 0).sum()) for t in trials if t.task == task]
        row = next(
            r
            for r in result["summary"]
            if r["task"] == task and r["walker"] == "human" and r["measure"] == "targets_hit"
        )
        assert row["mean"] == pytest.approx(np.mean(counts))
        # agent per-trial values are means over walks before averaging over trials
        agent = [
            r
            for r in records
            if r["walker"] == "modular"
            and r["trial"] in {str(t.trial) for t in trials if t.task == task}
        ]
        by_trial = {}
        for r in agent:
            by_trial.setdefault(r["trial"], []).append(int(r["obstacles_hit"]))
        row = next(
            r
            for r in result["summary"]
            if r["task"] == task and r["walker"] == "modular" and r["measure"] == "obstacles_hit"
        )
        assert row["mean"] == pytest.approx(np.mean([np.mean(v) for v in by_trial.values()]))


def test_agent_subset_and_bad_config(tiny_study, tmp_path):
    data, trials = tiny_study
    result = run(
        Config(data=data, tasks=(2,), agents=("random",)), tmp_path, progress=False, trials=trials
    )
    assert {r["walker"] for r in result["summary"]} == {"human", "random"}
    assert result["fits"] == {}
    with pytest.raises(ValueError, match="unknown agent"):
        Config(data=data, agents=("oracle",))
    with pytest.raises(ValueError, match="level"):
        Config(data=data, level=1.5)


# ----- the real data -------------------------------------------------------------------------

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "vr-walking"


def _listed(field: str) -> int:
    return len([p for p in field.split(";") if p.strip()])


def test_real_data_human_hits_match_the_files(tmp_path):
    if not REAL.is_dir():
        pytest.skip(f"real vr-walking data not found at {REAL} (shared/ folder absent)")
    config = Config(data=REAL, subjects=("26",), tasks=(3,), agents=("random",))
    result = run(config, tmp_path, progress=False)
    with (tmp_path / "figure-4.5-trials.csv").open() as f:
        humans = [r for r in csv.DictReader(f) if r["walker"] == "human"]
    assert len(humans) == 8
    for r in humans:
        # objects listed at the first kept row minus those listed at the file's last row
        lines = (REAL / "subj26" / f"26_{r['trial']}_3.data").read_text().strip().splitlines()
        first, last = lines[THESIS_DROP_FIRST].split("#"), lines[-1].split("#")
        assert int(r["targets_hit"]) == _listed(first[2]) - _listed(last[2])
        assert int(r["obstacles_hit"]) == _listed(first[3]) - _listed(last[3])
        assert int(r["n_targets"]) == _listed(first[2])
    row = next(
        r for r in result["summary"] if r["walker"] == "human" and r["measure"] == "targets_hit"
    )
    assert row["mean"] > 5  # task 3: the subjects collect targets


def test_the_first_walk_of_the_modular_and_reflex_agents_is_stored(tiny_run, tiny_study):
    """figure-4.5-walks.npz holds, per human trial, the first modular walk and the Reflex
    walk under their keys (the study page finds them so); the random walker's are not kept."""
    from pmirl.data.io import read_trials
    from pmirl.navigation.agents import ReflexAgent
    from pmirl.navigation.fit import TaskFit
    from pmirl.navigation.simulate import agent_walk_jobs, agent_walks
    from pmirl.navigation.walk_store import load_walks, walk_key

    out, result = tiny_run
    stored = load_walks(out / "figure-4.5-walks.npz")
    assert str(result.files["walks"]) == str(out / "figure-4.5-walks.npz")
    trials, _ = read_trials(tiny_study[0], drop_first=0, drop_last=0)
    config = Config().navigation
    fits = json.loads((out / "figure-4.5.json").read_text())["fits"]
    assert len(stored) == 2 * len(trials)
    for trial in trials:
        fit = TaskFit.from_summary(trial.task, fits[str(trial.task)]["fit"])
        reflex = agent_walks(trial, ReflexAgent(), config, "greedy", [0])[0]
        job = agent_walk_jobs(trial, ReflexAgent(), config, "greedy", [0])[0]
        np.testing.assert_array_equal(stored[walk_key(job, config)], reflex.position)
        modular = agent_walk_jobs(trial, fit.agent(), config, "softmax", [12345])[0]
        assert walk_key(modular, config) in stored
