"""Tests for pmirl.experiments.demo (``pmirl demo``): the whole pipeline, end to end, quick."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from _cluster import untimed

from pmirl.data.io import read_trials
from pmirl.experiments.demo import (
    Config,
    recovery_rows,
    recovery_summary,
    roundtrip_check,
    run,
    truth_by_task,
)
from pmirl.navigation.fit import TaskFit, navigation_model
from pmirl.navigation.simulate import THESIS_PARAMETERS
from pmirl.thesis import TASK_NAMES


@pytest.fixture(scope="module")
def quick_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return out, run(Config(quick=True, seed=1), out, progress=False)


def test_quick_demo_runs_end_to_end(quick_demo):
    out, result = quick_demo
    report = (out / "report.md").read_text()
    truth = json.loads((out / "data" / "truth.json").read_text())
    # the study was written in both formats and read back
    assert (out / "data" / "table" / "samples.csv").is_file()
    assert any((out / "data" / "vr-walking").rglob("*.data"))
    trials, _ = read_trials(out / "data" / "table")
    assert len(trials) == 4  # 1 subject x 1 trial x 4 tasks
    assert result["data"]["roundtrip"]["unmatched"] == 0
    assert result["data"]["roundtrip"]["max_position_difference_m"] <= 0.0005 + 1e-12
    # every task, the true and recovered parameters, and the figures are in the report
    for task, name in TASK_NAMES.items():
        assert f"{task}: {name}" in report
        true = truth["subjects"]["1"][str(task)]
        for value in true["normalized_rewards"] + true["discounts"]:
            assert f"{value:.3f}" in report
        fit = result["fits"][str(task)]
        for value in fit["normalized_rewards"]:
            assert f"{value:.3f}" in report
    assert "true reward" in report and "recovered reward" in report
    assert "Recovery error" in report
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report):
        assert not link.startswith("/"), f"image link {link} is not relative"
        assert (out / link).is_file()
    assert {"figure-4.4/figure-4.4.png", "figure-4.5/figure-4.5.png"} <= set(
        re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    )
    # the agents' table (modular vs Reflex vs Random)
    for agent in ("modular", "reflex", "random"):
        assert f"| {agent} |" in report
    saved = json.loads((out / "demo.json").read_text())
    assert saved["reference"]["label"] == "true"
    assert len(saved["recovery"]["rows"]) == 12
    assert {str(out / "report.md"), str(out / "demo.json")} <= set(saved["files"].values())
    assert result.name == "demo" and result.files["report"] == out / "report.md"


def test_figures_4_4_and_4_5_draw_the_demos_own_fits(quick_demo):
    """The demo hands Figures 4.4 and 4.5 its fits (their ``run`` takes ``**inputs``): they
    neither read the data again nor refit (a refit has a wall time of its own)."""
    out, _ = quick_demo
    fits = json.loads((out / "demo.json").read_text())["fits"]
    figure_4_4 = json.loads((out / "figure-4.4" / "figure-4.4.json").read_text())["tasks"]
    figure_4_5 = json.loads((out / "figure-4.5" / "figure-4.5.json").read_text())["fits"]
    for task, fit in fits.items():
        for drawn in (figure_4_4[task]["fit"], figure_4_5[task]["fit"]):
            assert drawn["parameters"] == fit["fit"]["parameters"]
            assert drawn["wall_time_s"] == fit["fit"]["wall_time_s"]


def test_the_page_reads_the_data_as_the_demo_did_and_shows_figure_4_5s_walks(quick_demo):
    """The study page reads the simulated data with the demo's cut-offs (none: so every fit
    gets its intervals) and shows Figure 4.5's stored walks instead of walking again."""
    from pmirl.browser.collect import collect

    out, result = quick_demo
    assert result["data"]["cutoffs"] == [0, 0]
    content = collect(out)
    assert "cut-offs: first 0 and last 0" in content["read_report"]
    assert all(row["intervals"] for row in content["parameters"])
    assert not any("the fit had" in note for note in content["notes"])
    n = len(content["trials"])
    assert f"agents' walks: {2 * n} of {2 * n} from figure-4.5/figure-4.5-walks.npz" in " ".join(
        content["notes"]
    )
    # the demo hands the page its trials: the page is the one `pmirl report` writes
    trials, _ = read_trials(out / "data" / "table", drop_first=0, drop_last=0)
    given = collect(out, trials=trials[::-1], read_report=result["data"]["read_report"])
    assert given == content
    from typer.testing import CliRunner

    from pmirl.cli import app

    page = out / "again.html"
    done = CliRunner().invoke(app, ["report", str(out), "--out", str(page), "--quiet"])
    assert done.exit_code == 0, done.output
    from pmirl.browser.page import render

    assert page.read_text() == render(content)  # read with the recorded cut-offs


def test_figure_inputs_follow_the_run_signature():
    from pmirl.experiments.demo import _accepted

    inputs = {"trials": [1], "fits": {}, "advance": print}
    assert _accepted(lambda config, out, progress=True, **inputs: None, inputs) == inputs
    assert _accepted(lambda config, out, progress=True, trials=None: None, inputs) == {
        "trials": [1]
    }


def test_recovery_rows_use_the_truth(quick_demo):
    out, result = quick_demo
    truth = json.loads((out / "data" / "truth.json").read_text())
    for row in result["recovery"]["rows"]:
        true = truth["subjects"]["1"][str(row["task"])]
        i = ("target", "obstacle", "path").index(row["module"])
        assert row["reference_reward"] == pytest.approx(true["normalized_rewards"][i])
        assert row["reward_error"] == pytest.approx(row["reward"] - true["normalized_rewards"][i])
        assert row["identifiable"] == (abs(true["normalized_rewards"][i]) >= 0.05)


def test_demo_on_given_data_uses_its_truth_or_the_thesis(quick_demo, tmp_path):
    out, _ = quick_demo
    # a simulated study's root folder: its truth is found and shown
    result = run(Config(data=out / "data", quick=True, tasks=(4,)), tmp_path / "a", progress=False)
    assert result["reference"]["label"] == "true"
    assert result["data"]["read_from"].endswith("table")
    # the vr-walking copy alone (no truth next to it): the thesis's values instead
    alone = tmp_path / "alone" / "vr-walking"
    shutil.copytree(out / "data" / "vr-walking", alone)
    result = run(Config(data=alone, quick=True, tasks=(3, 4)), tmp_path / "b", progress=False)
    report = (tmp_path / "b" / "report.md").read_text()
    assert result["reference"]["label"] == "thesis"
    assert "thesis reward" in report and "ours − thesis" in report
    assert set(result["fits"]) == {"3", "4"}
    assert result["recovery"]["rows"][0]["reference_reward"] == THESIS_PARAMETERS[3]["rewards"][0]


def test_recovery_summary_known_numbers():
    model = navigation_model()
    theta = model.pack(rewards=[30.0, -10.0, 60.0], discounts=[0.2, 0.5, 0.8])
    summary = {
        "normalized_rewards": {"target": 0.3, "obstacle": -0.1, "path": 0.6},
        "discounts": {"target": 0.2, "obstacle": 0.5, "path": 0.8},
        "eta": 100.0,
        "at_bounds": [],
    }
    fits = {1: TaskFit(1, model, theta, summary)}
    reference = {1: {"normalized_rewards": [0.0, -0.2, 0.8], "discounts": [0.9, 0.4, 0.8]}}
    rows = recovery_rows(fits, reference)
    assert [r["reward_error"] for r in rows] == pytest.approx([0.3, 0.1, -0.2])
    assert [r["identifiable"] for r in rows] == [False, True, True]
    s = recovery_summary(rows)
    assert s["max_abs_reward_error"] == pytest.approx(0.3)
    assert s["mean_abs_reward_error"] == pytest.approx(0.2)
    # the target's discount (true reward 0) is left out of the discount error
    assert s["max_abs_discount_error_identifiable"] == pytest.approx(0.1)


def test_truth_by_task_averages_subjects():
    truth = {
        "subjects": {
            "1": {
                "4": {
                    "normalized_rewards": [0.2, -0.2, 0.6],
                    "discounts": [0.1, 0.2, 0.3],
                    "eta": 40.0,
                }
            },
            "2": {
                "4": {
                    "normalized_rewards": [0.4, -0.2, 0.4],
                    "discounts": [0.3, 0.2, 0.5],
                    "eta": 60.0,
                }
            },
        }
    }
    out = truth_by_task(truth, [4])
    np.testing.assert_allclose(out[4]["normalized_rewards"], [0.3, -0.2, 0.5])
    np.testing.assert_allclose(out[4]["discounts"], [0.2, 0.2, 0.4])
    assert out[4]["eta"] == 50.0 and out[4]["n_subjects"] == 2


def test_roundtrip_check_detects_differences(quick_demo):
    out, _ = quick_demo
    table, _ = read_trials(out / "data" / "table", drop_first=0, drop_last=0)
    vr, _ = read_trials(out / "data" / "vr-walking", drop_first=0, drop_last=0)
    check = roundtrip_check(table, vr)
    assert check["unmatched"] == 0 and check["same_removals"] == len(table)
    check = roundtrip_check(table, vr[1:])
    assert check["unmatched"] == 1


def test_config_validation():
    with pytest.raises(ValueError, match="n_folds"):
        Config(n_folds=1)
    with pytest.raises(ValueError, match="method"):
        Config(method="sgd")
    settings = Config(quick=True).resolved()
    assert settings["n_subjects"] == 1 and settings["n_folds"] == 0
    assert Config(n_trials=7).resolved()["n_trials"] == 7


@pytest.mark.slow
def test_quick_demo_on_two_worker_processes_is_the_same(quick_demo, tmp_path):
    """``pmirl demo --workers 2``: every unit pickled to a worker process, the same results."""
    pytest.importorskip("distributed")
    from pmirl import parallel

    out, here = quick_demo
    with parallel.cluster(workers=2):
        there = run(Config(quick=True, seed=1), tmp_path, progress=False)
    assert untimed(there["evaluation"]) == untimed(here["evaluation"])
    assert untimed(there["fits"]) == untimed(here["fits"])
    for name in ("figure-4.4/figure-4.4.csv", "figure-4.5/figure-4.5.csv"):
        assert (tmp_path / name).read_text() == (out / name).read_text()


def _untimed_json(out) -> dict:
    """demo.json without times, with the output folder's paths made relative."""
    text = (out / "demo.json").read_text().replace(str(out), "OUT")
    result = untimed(json.loads(text))
    del result["timings_s"]
    return result


@pytest.mark.slow
def test_demo_lanes_give_the_same_results_in_one_or_two_threads(tmp_path, monkeypatch):
    """The lanes of the demo (fits and their figures; Figures 4.6/4.7; the hierarchical fit)
    run in threads: every number and figure table is the same one after the other."""
    config = Config(quick=True, seed=2, other_figures=True)
    results = {}
    for threads in ("2", "1"):
        monkeypatch.setenv("PMIRL_THREADS", threads)
        run(config, tmp_path / threads, progress=False)
        results[threads] = _untimed_json(tmp_path / threads)
    two, one = results["2"], results["1"]
    assert (
        two["figures"].keys()
        == one["figures"].keys()
        == {
            "figure-4.4",
            "figure-4.5",
            "figure-4.6",
            "figure-4.7",
        }
    )
    assert all(f["status"] == "ok" for f in one["figures"].values()), one["figures"]
    assert two == one
    for name in ("figure-4.5/figure-4.5.csv", "figure-4.6/figure-4.6.csv"):
        assert (tmp_path / "2" / name).read_text() == (tmp_path / "1" / name).read_text()


@pytest.mark.slow
def test_hierarchical_fit_in_a_process_of_its_own_is_the_same(tmp_path, monkeypatch):
    """The hierarchical fit runs in a one-thread process of its own (pmirl._spawn), beside the
    lanes on several threads and before them on one: the same section, posterior tables and
    every other number."""
    pytest.importorskip("numpyro")
    config = Config(n_subjects=2, n_trials=2, tasks=(4,), n_folds=0, other_figures=False)
    results = {}
    for threads in ("2", "1"):
        monkeypatch.setenv("PMIRL_THREADS", threads)
        run(config, tmp_path / threads, progress=False)
        results[threads] = _untimed_json(tmp_path / threads)
    assert results["2"]["hierarchical"]["status"] == "ok"
    for result in results.values():
        result["hierarchical"]["summary"].pop("sampling_time_s", None)
    assert results["2"] == results["1"]
    for name in ("truth.csv", "subjects.csv", "population.csv"):
        two, one = (tmp_path / t / "hierarchical" / name for t in ("2", "1"))
        assert two.read_text() == one.read_text()


def test_a_failing_lane_stops_the_hierarchical_process(tmp_path, monkeypatch):
    """When lane 1 or 2 raises, the demo fails and its hierarchical process is ended, not
    left running."""
    pytest.importorskip("numpyro")
    from concurrent.futures import Future

    from pmirl.experiments import demo

    class Spawned(Future):
        stopped = 0

        def stop(self):
            Spawned.stopped += 1

    class Process:
        def __init__(self, preload, one_thread):
            assert "numpyro" in preload  # imported while the data are read
            assert one_thread  # the fit's numbers do not depend on the machine's cores

        def call(self, *args, **kwargs):
            return Spawned()

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return None

    monkeypatch.setattr(demo, "Prestarted", Process)

    def broken(self):
        raise RuntimeError("lane 1 broke")

    monkeypatch.setattr(demo._Lanes, "fitted", broken)
    monkeypatch.setenv("PMIRL_THREADS", "2")
    config = Config(n_subjects=1, n_trials=1, tasks=(4,), n_folds=0, other_figures=False)
    with pytest.raises(RuntimeError, match="lane 1 broke"):
        run(config, tmp_path, progress=False)
    assert Spawned.stopped == 1
