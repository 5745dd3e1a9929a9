"""What the study browser gathers: results found by content, the data, the model's view of
every decision, the agents' walks and the study views (no browser needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pmirl.browser.collect import choose_data, collect, fitted_models
from pmirl.browser.predict import module_q_values
from pmirl.browser.sources import classify, find_results, resolve_data
from pmirl.navigation.agents import ModularAgent
from pmirl.navigation.decisions import trial_decisions
from pmirl.navigation.fit import navigation_model


def test_result_kinds_are_recognised_by_content():
    assert classify({"experiment": "demo"}) == "demo"
    assert classify({"config": {}, "study": {}, "rows": []}) == "table-4.2"
    assert classify({"settings": {"n_folds": 3}, "tasks": {}}) == "evaluate"
    assert classify({"settings": {"by": "subject"}, "fits": []}) == "fit"
    assert classify({"settings": {}, "fits": []}) is None
    assert classify([1, 2]) is None


def test_find_results_lists_what_it_does_not_use(tmp_path, study):
    (tmp_path / "fit.json").write_text((study["out"] / "fit.json").read_text())
    (tmp_path / "other.json").write_text(json.dumps({"a": 1}))
    (tmp_path / "broken.json").write_text("{")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "truth.json").write_text(json.dumps({"experiment": "demo"}))
    found, skipped = find_results(tmp_path)
    assert [(r.label, r.kind) for r in found] == [("fit.json", "fit")]
    assert [s.split(":")[0] for s in skipped] == ["broken.json", "other.json"]
    assert len(found[0].fits) == len(study["fits"]["fits"])
    with pytest.raises(ValueError, match="not a folder"):
        find_results(tmp_path / "fit.json")


def test_a_moved_output_folder_finds_its_data(tmp_path, study):
    found, _ = find_results(study["out"])
    result = found[0]
    result.data = tmp_path / "gone" / "data" / "table"  # recorded where it no longer is
    assert resolve_data(result, study["data"].parents[1]) == study["data"]
    result.data = tmp_path / "nowhere"
    assert resolve_data(result, study["out"]) is None


def test_results_without_a_data_path_need_data(study):
    found, _ = find_results(study["out"])
    with pytest.raises(ValueError, match="--data"):
        choose_data(found, study["out"], None)
    data, same = choose_data(found, study["out"], study["data"])
    assert data == study["data"] and same == found


def test_every_trial_is_shown_with_the_pooled_fit(study):
    content = study["content"]
    trials = study["trials"]
    assert len(content["trials"]) == len(trials)
    assert len({t["id"] for t in content["trials"]}) == len(trials)
    assert content["subjects"] == sorted({t.subject for t in trials}, key=int)
    assert content["tasks"] == [4]
    for entry, trial in zip(content["trials"], trials, strict=True):
        assert entry["fit"] == "fit.json: task 4"
        np.testing.assert_allclose(entry["human"], trial.position, atol=5e-4)
        assert entry["modular"][0] == entry["human"][0] == entry["reflex"][0]


def test_decisions_carry_the_fitted_policy_and_module_q(study):
    entry, trial = study["content"]["trials"][0], study["trials"][0]
    fit = study["fits"]["fits"][0]
    model = navigation_model()
    theta = np.array([fit["parameters"][n] for n in model.parameter_names])
    data, _ = trial_decisions(trial)
    shown = entry["decisions"]
    assert shown["sample"] == data.sample.tolist()
    assert shown["human"] == data.actions.tolist()
    expected = ModularAgent(model, theta).policy(data)
    np.testing.assert_allclose(shown["p"], expected, atol=6e-5)
    q = np.asarray(shown["q"])  # [M, N, A], normalised rewards
    assert q.shape == (3, len(data), 7)
    logits = ModularAgent(model, theta).q_values(data)  # scaled rewards: the policy's logits
    rounding = 3 * 5e-5 * entry["eta"]  # three module Q values rounded to 4 decimals
    np.testing.assert_allclose(q.sum(axis=0) * entry["eta"], logits, atol=rounding)
    assert entry["eta"] == pytest.approx(fit["eta"], rel=1e-3)


def test_module_q_values_add_up_to_the_models_q():
    rng = np.random.default_rng(0)
    model = navigation_model()
    theta = model.pack([30.0, -12.0, 50.0], [0.3, 0.2, 0.7])
    from pmirl.features import Features

    features = Features(
        rng.uniform(0, 3, (5, 7, 3)),
        np.ones((5, 3), bool),
        np.arange(3),
        ("target", "obstacle", "path"),
    )
    q, eta = module_q_values(model, theta, features)
    assert eta == pytest.approx(92.0)
    np.testing.assert_allclose(q.sum(axis=0) * eta, model.q_values(theta, features), rtol=1e-12)
    assert np.abs(q[1]).max() <= 12.0 / 92.0  # the obstacle's share of the normalised reward


def test_parameter_intervals_hold_the_estimates(study):
    rows = study["content"]["parameters"]
    assert len(rows) == 1
    row = rows[0]
    assert row["n_decisions"] == study["fits"]["fits"][0]["n_decisions"]
    for module in row["modules"]:
        for kind in ("weight", "discount"):
            low, high = row["intervals"][f"{module}.{kind}"]
            assert low <= row[kind][module] + 1e-9 and row[kind][module] <= high + 1e-9
            assert low < high


def test_a_fit_on_other_decisions_gets_a_note_not_intervals(tmp_path, study):
    fits = json.loads((study["out"] / "fit.json").read_text())
    fits["fits"][0]["n_decisions"] += 1
    (tmp_path / "fit.json").write_text(json.dumps(fits))
    content = collect(tmp_path, data=study["data"], walks=False)
    assert content["parameters"][0]["intervals"] == {}
    assert any("decisions, the fit had" in n for n in content["notes"])
    assert content["trials"][0]["modular"] is None and content["trials"][0]["reflex"] is None


def test_walks_in_lockstep_equal_each_walk_alone(study):
    """trial_walks walks every trial's agents together; each walk is the one it walks alone."""
    from pmirl.browser.walks import trial_walks
    from pmirl.navigation.agents import ReflexAgent
    from pmirl.navigation.decisions import NavigationConfig
    from pmirl.navigation.simulate import agent_walks

    trials = study["trials"]
    fitted = fitted_models(find_results(study["out"])[0])[0]
    config = fitted.config
    covering = [fitted, None] + [fitted] * (len(trials) - 2)
    seeds = list(range(11, 11 + len(trials)))
    walked, found = trial_walks(trials, covering, seeds)
    assert found == 0
    for trial, cover, seed, (modular, reflex) in zip(trials, covering, seeds, walked, strict=True):
        own = config if cover is not None else NavigationConfig()
        alone = agent_walks(trial, ReflexAgent(), own, "greedy", [0])[0]
        np.testing.assert_array_equal(reflex, alone.position)
        if cover is None:
            assert modular is None
            continue
        agent = ModularAgent(fitted.model, fitted.theta)
        alone = agent_walks(trial, agent, config, "softmax", [seed])[0]
        np.testing.assert_array_equal(modular, alone.position)


class _Walk:
    def __init__(self, position):
        self.position = position


def test_stored_walks_are_shown_not_walked_again(study, monkeypatch, tmp_path):
    """A walk stored under the job's key (Figure 4.5's file) is what the page shows; only
    the others walk, and a walk of other parameters is not taken for one."""
    from pmirl.browser import walks as page_walks
    from pmirl.browser.collect import stored_walks
    from pmirl.browser.walks import trial_walks
    from pmirl.navigation.agents import ReflexAgent
    from pmirl.navigation.simulate import agent_walk_jobs
    from pmirl.navigation.walk_store import keyed_walks, save_walks, walk_key

    trials = study["trials"]
    fitted = fitted_models(find_results(study["out"])[0])[0]
    config = fitted.config
    covering = [fitted] * len(trials)
    own, _ = trial_walks(trials, covering, list(range(len(trials))))
    # another run's walks of the same agents (other seeds) through the first trial's scene
    agent = ModularAgent(fitted.model, fitted.theta)
    jobs = agent_walk_jobs(trials[0], agent, config, "softmax", [99]) + agent_walk_jobs(
        trials[0], ReflexAgent(), config, "greedy", [0]
    )
    elsewhere = [np.full((5, 2), 1.5), np.full((6, 2), 2.5)]  # marked: not what walking gives
    stored = {walk_key(j, config): w for j, w in zip(jobs, elsewhere, strict=True)}
    walked, found = trial_walks(trials, covering, list(range(len(trials))), stored)
    assert found == 2
    np.testing.assert_array_equal(walked[0][0], elsewhere[0])
    np.testing.assert_array_equal(walked[0][1], elsewhere[1])
    for (modular, reflex), (m, r) in zip(walked[1:], own[1:], strict=True):
        np.testing.assert_array_equal(modular, m)
        np.testing.assert_array_equal(reflex, r)

    def no_walking(*args, **kwargs):
        raise AssertionError("walked although every walk is stored")

    everything = keyed_walks(
        [j for t in trials for j in agent_walk_jobs(t, ReflexAgent(), config, "greedy", [0])],
        [_Walk(r) for _, r in own],
        config,
    )
    everything.update(
        keyed_walks(
            [j for t in trials for j in agent_walk_jobs(t, agent, config, "softmax", [7])],
            [_Walk(m) for m, _ in own],
            config,
        )
    )
    monkeypatch.setattr(page_walks, "walk_many", no_walking)
    walked, found = trial_walks(trials, covering, [0] * len(trials), everything)
    assert found == 2 * len(trials)
    other = ModularAgent(fitted.model, fitted.theta * 1.001)  # other parameters: not found
    wrong = keyed_walks(
        agent_walk_jobs(trials[0], other, config, "softmax", [1]), [_Walk(own[0][0])], config
    )
    monkeypatch.undo()
    assert trial_walks(trials[:1], covering[:1], [0], wrong)[1] == 0
    # in a folder: read with the note, a broken file named
    folder = tmp_path / "results"
    (folder / "figure-4.5").mkdir(parents=True)
    save_walks(folder / "figure-4.5" / "figure-4.5-walks.npz", stored)
    (folder / "bad-walks.npz").write_bytes(b"junk")
    found_walks, files, notes = stored_walks(folder)
    assert files == ["figure-4.5/figure-4.5-walks.npz"] and set(found_walks) == set(stored)
    assert len(notes) == 1 and notes[0].startswith("bad-walks.npz: stored walks not used")
