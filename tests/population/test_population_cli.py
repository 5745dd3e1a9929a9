"""``pmirl infer`` end to end on a tiny simulated study."""

import json

import pytest
from typer.testing import CliRunner

from pmirl.cli import app
from pmirl.navigation.simulate import simulate_study, write_study
from pmirl.population.infer import load, settings_of


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny")
    trials, truth = simulate_study(tasks=4, n_subjects=2, n_trials=2, seed=5)
    write_study(trials, truth, folder)
    return folder


def test_infer_writes_posterior_summary_tables_and_figures(tiny_study, tmp_path):
    out = tmp_path / "out"
    groups = tmp_path / "groups.csv"
    groups.write_text("subject,group\n1,a\n2,b\n")
    args = ["infer", str(tiny_study / "vr-walking"), "--task", "4", "--out", str(out)]
    args += ["--chains", "2", "--warmup", "30", "--draws", "30", "--ppc-draws", "1"]
    args += ["--groups", str(groups), "--adapt-mass", "never", "--quiet"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert settings_of(load(out / "posterior.nc"))["sampler"]["adapt_mass"] == "never"
    for name in (
        "posterior.nc",
        "summary.json",
        "subjects.csv",
        "population.csv",
        "forest.png",
        "group_contrasts.csv",
        "ppc.csv",
        "ppc.png",
        "ppc.json",
    ):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["population"]["obstacle"]["reward"]) == {"mean", "low", "high"}
    assert set(summary["groups"]) == {"a", "b"}
    assert summary["diagnostics"]["draws"] == 60
    assert "r_hat_max" in result.output
    before = (out / "summary.json").stat().st_mtime_ns
    again = CliRunner().invoke(app, args)  # the folder is not empty: refused before any work
    assert again.exit_code == 2
    assert (out / "summary.json").stat().st_mtime_ns == before


def test_infer_names_a_bad_groups_file(tiny_study, tmp_path):
    bad = tmp_path / "groups.csv"
    bad.write_text("who,group\n1,a\n")
    args = ["infer", str(tiny_study / "vr-walking"), "--task", "4", "--out", str(tmp_path / "o")]
    result = CliRunner().invoke(app, [*args, "--groups", str(bad), "--quiet"])
    assert result.exit_code == 2
    assert "subject" in result.output and "group" in result.output


@pytest.mark.slow
def test_compare_writes_loo_and_ml_tables(tiny_study, tmp_path):
    out = tmp_path / "cmp"
    args = ["compare", str(tiny_study / "vr-walking"), "--task", "4", "--out", str(out)]
    args += ["--chains", "2", "--warmup", "30", "--draws", "30", "--max-refits", "1"]
    args += ["--folds", "2", "--quiet"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    for name in ("compare.json", "loo.csv", "ml.csv", "compare.md", "compare.png"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "compare.json").read_text())
    assert len(summary["loo"]) == 6 and len(summary["ml"]) == 4
    assert {"elpd_loo", "elpd_diff", "dse", "weight"} <= set(summary["loo"][0])


def test_infer_refuses_an_unknown_adapt_mass(tiny_study, tmp_path):
    args = ["infer", str(tiny_study / "vr-walking"), "--task", "4", "--out", str(tmp_path / "o")]
    result = CliRunner().invoke(app, [*args, "--adapt-mass", "sometimes", "--quiet"])
    assert result.exit_code == 2
    assert "adapt_mass must be one of" in result.output
