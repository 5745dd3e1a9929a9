"""The demo's hierarchical fit: run on a tiny simulated study, skipped with a reason otherwise."""

import importlib.util
from pathlib import Path

import pytest

from pmirl.navigation.simulate import simulate_study
from pmirl.population import demo_fit


def _rel(path):
    return Path(path).name


def test_skips_name_their_reason(monkeypatch, tmp_path):
    trials, truth = simulate_study(tasks=4, n_subjects=2, n_trials=1, seed=1)
    given = demo_fit.demo_posterior(trials, None, [4], tmp_path, quick=False, seed=0)
    assert given["status"] == "skipped" and "truth" in given["reason"]
    quick = demo_fit.demo_posterior(trials, truth, [4], tmp_path, quick=True, seed=0)
    assert "quick" in quick["reason"]
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name: None if name == "numpyro" else real(name)
    )
    missing = demo_fit.demo_posterior(trials, truth, [4], tmp_path, quick=False, seed=0)
    assert missing["status"] == "skipped" and "pmirl[bayes]" in missing["reason"]
    lines = "\n".join(demo_fit.demo_lines(missing, _rel))
    assert "## Hierarchical Bayesian fit" in lines and "pmirl[bayes]" in lines
    assert not list(tmp_path.iterdir())  # nothing written when skipped


@pytest.mark.slow
def test_fit_of_the_simulated_study_shows_truth_beside_the_posterior(monkeypatch, tmp_path):
    monkeypatch.setattr(demo_fit, "DEMO_WARMUP", 40)
    monkeypatch.setattr(demo_fit, "DEMO_DRAWS", 40)
    trials, truth = simulate_study(tasks=[1, 4], n_subjects=2, n_trials=2, seed=3)
    section = demo_fit.demo_posterior(trials, truth, [1, 4], tmp_path, quick=False, seed=0)
    assert section["status"] == "ok" and section["task"] == 4
    assert section["sampler"] == {"chains": 2, "warmup": 40, "draws": 40}
    for key in ("forest", "truth", "posterior"):
        assert Path(section["files"][key]).is_file(), key
    assert Path(section["files"]["forest"]).parent == tmp_path / "hierarchical"
    assert 0.0 <= section["coverage"] <= 1.0
    lines = "\n".join(demo_fit.demo_lines(section, _rel))
    assert "![hierarchical fit](forest.png)" in lines
    assert "R-hat max" in lines and "covers the truth" in lines
    assert "A quick look" in lines and "`pmirl infer DATA --task N --out DIR`" in lines


def test_the_demo_sampler_is_a_quick_look():
    """The demo's fit stays small: 2 chains (R-hat needs two), at most a few hundred
    iterations (the report says how to run a full fit)."""
    assert demo_fit.DEMO_CHAINS == 2
    assert demo_fit.DEMO_WARMUP + demo_fit.DEMO_DRAWS <= 300


@pytest.mark.parametrize("section", [None])
def test_a_missing_section_reads_not_run(section):
    assert "Skipped: not run." in demo_fit.demo_lines(section, _rel)
