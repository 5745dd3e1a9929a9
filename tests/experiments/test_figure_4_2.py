"""Tests for pmirl.experiments.figure_4_2 (thesis Figure 4.2: modular IRL vs Bayesian IRL)."""

from __future__ import annotations

import csv
import json
import pickle
from dataclasses import replace

import numpy as np
import pytest

from pmirl.bayesian_irl import PolicyWalkSettings
from pmirl.experiments.figure_4_2 import CSV_COLUMNS, METHODS, Config, run
from pmirl.gridworld.layout import expert_demonstrations, grid_features, true_q
from pmirl.gridworld.learners import (
    birl_mdp,
    derived_seed,
    expert_samples,
    first_reaching,
    fit_birl,
    fit_modular,
    make_layout,
    truth_model,
)
from pmirl.metrics import best_action_sets, greedy_actions, policy_agreement

TINY = dict(
    size=5,
    n_objects=2,
    rewards=(1.0, -1.0),
    discounts=(0.9, 0.7),
    sample_sizes=(5, 25),
    n_repetitions=2,
    birl_walk=dict(n_steps=2000, burn_in=500, alpha=20.0),
    modular_free_starts=2,
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("figure-4.2")
    return out, run(Config(**TINY), out, progress=False)


def test_run_writes_png_csv_json(tiny_run):
    out, result = tiny_run
    png = out / "figure-4.2.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with (out / "figure-4.2.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    assert len(rows) == len(METHODS) * 2
    assert {(r["method"], int(r["n_samples"])) for r in rows} == {
        (m, n) for m in METHODS for n in (5, 25)
    }
    for r in rows:
        lo, mean, hi = float(r["ci_low"]), float(r["mean_agreement"]), float(r["ci_high"])
        assert 0.0 <= lo <= mean <= hi <= 1.0
        assert int(r["n_repetitions"]) == 2
        assert float(r["mean_wall_time_s"]) > 0
    saved = json.loads((out / "figure-4.2.json").read_text())
    assert saved["config"]["size"] == 5
    assert set(saved["reach"]["first_size"]) == set(METHODS)
    assert len(saved["records"]) == len(METHODS) * 2 * 2
    assert all(0.0 <= rec["agreement"] <= 1.0 for rec in saved["records"])
    assert [row["mean_agreement"] for row in saved["summary"]] == pytest.approx(
        [row["mean_agreement"] for row in result["summary"]]
    )
    # the reported first size is consistent with the table
    for method, first in saved["reach"]["first_size"].items():
        means = {
            r["n_samples"]: r["mean_agreement"] for r in saved["summary"] if r["method"] == method
        }
        assert first == first_reaching(list(means), list(means.values()), 0.95)


def test_run_gives_every_method_the_same_samples(tiny_run):
    _, result = tiny_run
    by_key: dict = {}
    for rec in result["records"]:
        by_key.setdefault((rec["repetition"], rec["n_samples"]), set()).add(
            (rec["layout_seed"], rec["distinct_states"])
        )
    assert all(len(v) == 1 for v in by_key.values())


def test_run_is_reproducible(tiny_run, tmp_path):
    _, first = tiny_run
    config = Config(**{**TINY, "methods": ("modular_fixed", "birl"), "n_repetitions": 1})
    again = run(config, tmp_path, progress=False)
    old = {
        (r["method"], r["n_samples"]): r["agreement"]
        for r in first["records"]
        if r["repetition"] == 0
    }
    for r in again["records"]:
        assert r["agreement"] == old[(r["method"], r["n_samples"])]


def test_every_fit_is_a_work_unit_and_a_dask_cluster_gives_the_same_records(tiny_run, tmp_path):
    """Repetitions x sample sizes x methods run as units on a real 2-worker cluster (through
    ``parallel.cluster``): every record and summary equals the in-process run's."""
    distributed = pytest.importorskip("distributed")
    from _cluster import on_local_cluster, untimed

    from pmirl.experiments.figure_4_2 import learning_units
    from pmirl.report import to_jsonable

    _, here = tiny_run
    units = learning_units(Config(**TINY))
    assert list(units) == [(r, n, m) for r in (0, 1) for n in (5, 25) for m in METHODS]
    assert pickle.loads(pickle.dumps(units)) == units  # workers in other processes get them
    with on_local_cluster() as client, distributed.get_task_stream(client) as stream:
        there = run(Config(**TINY), tmp_path, progress=False)
    assert len(stream.data) == len(units)
    for part in ("records", "summary", "reach"):
        assert untimed(to_jsonable(there[part])) == untimed(to_jsonable(here[part])), part


def test_modular_fixed_discounts_recover_the_policy_from_all_states():
    """Rewards only, discounts at the truth: the likelihood is concave, so the fit must match."""
    config = Config(size=7, n_objects=3, rewards=(1.0, 2.0, -1.0), discounts=(0.9, 0.8, 0.6))
    agreements = []
    for seed in (0, 1):
        layout = make_layout(config, seed)
        model, theta = truth_model(config, layout)
        demos = expert_demonstrations(layout, model, theta)  # every state once
        res = fit_modular(config, layout, demos, free_discounts=False)
        agreements.append(policy_agreement(true_q(layout, model, theta), res["q"]))
        assert agreements[-1] >= 0.95
        # only the rewards are fitted; their ratios are those of the truth
        rewards = np.array([res["params"][f"{n}.reward"] for n in layout.module_names])
        assert len(res["params"]) == 3
        np.testing.assert_array_equal(np.sign(rewards), np.sign(config.rewards))
    # 1.0 here; discounts fixed at wrong values (0.3, 0.3, 0.99) give 0.98 and 0.88, and a tight
    # reward bound (2) 0.86 and 0.84
    assert np.mean(agreements) >= 0.99


def test_birl_agreement_grows_with_samples():
    config = Config(
        size=5,
        n_objects=2,
        rewards=(1.0, -1.0),
        discounts=(0.9, 0.7),
        birl_walk=PolicyWalkSettings(n_steps=4000, burn_in=1000, alpha=20.0),
    )
    mdp = birl_mdp(config)
    few, many = [], []
    for seed in range(3):
        layout = make_layout(config, seed)
        model, theta = truth_model(config, layout)
        q_true = true_q(layout, model, theta)
        for n, bucket in ((3, few), (100, many)):
            demos = expert_samples(config, layout, n, seed=10 + seed)
            bucket.append(policy_agreement(q_true, fit_birl(config, mdp, demos, seed)["q"]))
    assert np.mean(many) >= 0.8
    assert np.mean(many) > np.mean(few) + 0.2


def test_greedy_expert_takes_optimal_actions_and_breaks_ties_at_random():
    config = Config(size=6, n_objects=2, rewards=(1.0, -1.0), discounts=(0.9, 0.7))
    layout = make_layout(config, 3)
    model, theta = truth_model(config, layout)
    demos = expert_samples(config, layout, 4000, seed=1)
    states = demos.groups["state"]
    best = best_action_sets(true_q(layout, model, theta))
    assert best[states, demos.actions].all()
    tied = best[states].sum(axis=1) > 1
    assert tied.sum() > 50  # the check can fail: this layout has tied states
    lowest = greedy_actions(true_q(layout, model, theta))[states]
    share_not_lowest = (demos.actions[tied] != lowest[tied]).mean()
    assert 0.3 < share_not_lowest < 0.7  # two-way ties: about half
    lowest_demos = expert_samples(replace(config, expert_ties="lowest"), layout, 4000, seed=1)
    np.testing.assert_array_equal(lowest_demos.groups["state"], states)
    np.testing.assert_array_equal(lowest_demos.actions, lowest)


def test_softmax_expert_matches_its_policy():
    config = Config(
        size=4,
        n_objects=1,
        rewards=(1.0, -1.0),
        discounts=(0.9, 0.7),
        expert="softmax",
        expert_eta=2.0,
    )
    layout = make_layout(config, 0)
    model, theta = truth_model(config, layout)
    demos = expert_samples(config, layout, 20_000, seed=0)
    p = model.policy(theta, grid_features(layout))[demos.groups["state"]]
    counts = np.bincount(demos.actions, minlength=4) / len(demos)
    np.testing.assert_allclose(counts, p.mean(axis=0), atol=0.015)


def test_samples_are_seeded_and_drawn_with_replacement():
    config = Config(size=3, n_objects=1, rewards=(1.0, -1.0), discounts=(0.9, 0.7))
    layout = make_layout(config, 0)
    a = expert_samples(config, layout, 50, seed=7)
    b = expert_samples(config, layout, 50, seed=7)
    np.testing.assert_array_equal(a.groups["state"], b.groups["state"])
    np.testing.assert_array_equal(a.actions, b.actions)
    assert len(a) == 50 > layout.n_states  # more samples than the 9 states


def test_first_reaching():
    assert first_reaching([20, 5, 10], [0.97, 0.5, 0.96], 0.95) == 10
    assert first_reaching([5, 10], [0.5, 0.94], 0.95) is None
    assert first_reaching([5, 10], [0.95, 0.2], 0.95) == 5


def test_derived_seed_is_keyed_by_value():
    assert derived_seed(1, 2) == derived_seed(1, 2)
    assert derived_seed(1, 2) != derived_seed(2, 1)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(rewards=(1.0, 2.0), discounts=(0.9,)), "one discount per reward"),
        (dict(sample_sizes=(0, 5)), "sample sizes"),
        (dict(methods=("modular_fixed", "maxent")), "unknown method"),
        (dict(expert_ties="first"), "expert_ties"),
        (dict(birl_walk=dict(n_steps=20_000, burn_in=30_000)), "birl_walk.burn_in"),
        (dict(size=3), "do not fit"),
    ],
)
def test_config_rejects_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Config(**kwargs)
