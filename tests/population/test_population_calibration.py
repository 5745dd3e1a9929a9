"""Simulation-based calibration: a reduced run of ``pmirl reproduce calibration``."""

import dataclasses
import json

import numpy as np
import pytest

from pmirl.experiments import calibration, registry
from pmirl.navigation.synthetic import StudySize
from pmirl.population.calibration import rank_statistics, sbc_sampler
from pmirl.population.infer import Sampler


def test_reduced_calibration_run(tmp_path):
    nuts = dataclasses.replace(sbc_sampler(), warmup=80, draws=60)
    config = calibration.Config(
        size=StudySize(n_subjects=2, n_trials=1),
        sbc=calibration.SBCSettings(replicates=6, nuts=nuts, thin=3),
        seed=2,
    )
    assert config.sbc.seed == 2  # the master seed
    with pytest.raises(ValueError, match="master seed"):
        calibration.Config(sbc=calibration.SBCSettings(seed=5), seed=2)
    result = registry.run("calibration", config, tmp_path, progress=False)
    assert set(result.files) == {"csv", "png", "json"}
    summary = json.loads((tmp_path / "calibration.json").read_text())
    per = summary["per_quantity"]
    assert len(per) == 6 + 6 + 2 * 6  # mu, tau, and each subject's parameters
    assert summary["L"] == 20
    assert summary["overall"]["replicates"] == 6
    assert summary["config"]["sbc"]["nuts"]["draws"] == 60
    # a posterior that ignored the data or mapped the truth wrongly covers far less often
    assert summary["overall"]["coverage_90"] > 0.6
    for values in per.values():
        assert 0 <= values["coverage_50"] <= values["coverage_90"] <= 1


def test_rank_statistics_detect_non_uniform_ranks():
    rng = np.random.default_rng(0)
    n = 200
    result = {
        "ranks": {"uniform": rng.integers(0, 21, n), "biased": np.full(n, 20)},
        "L": 20,
        "covered_50": {"uniform": rng.random(n) < 0.5, "biased": np.zeros(n, bool)},
        "covered_90": {"uniform": rng.random(n) < 0.9, "biased": np.zeros(n, bool)},
        "divergences": [0] * n,
        "settings": calibration.SBCSettings(replicates=n),
    }
    stats = rank_statistics(result, bins=5)
    assert stats["per_quantity"]["uniform"]["p_value"] > 0.01
    assert stats["per_quantity"]["biased"]["p_value"] < 1e-10
    assert stats["per_quantity"]["biased"]["coverage_90"] == 0.0
    assert stats["overall"]["min_p_value_bonferroni"] < 1e-9


@pytest.mark.parametrize(
    "bad",
    [
        {"replicates": 1},
        {"thin": 0},
        {"nuts": Sampler(chains=2, init="uniform")},
        {"nuts": Sampler(chains=1, init="laplace")},
    ],
)
def test_invalid_settings(bad):
    with pytest.raises(ValueError, match="SBC"):
        calibration.SBCSettings(**bad)


def test_the_command_options_and_quick_map_onto_the_nested_settings():
    entry = registry.get("calibration")
    config = entry.config_from_options(replicates=7, seed=3)
    assert config.sbc.replicates == 7 and config.sbc.seed == 3
    quick = entry.config_from_options(replicates=100, quick=True).effective()
    assert (quick.sbc.replicates, quick.sbc.nuts.warmup, quick.sbc.nuts.draws) == (20, 150, 200)
    assert (quick.size.n_subjects, quick.size.n_trials) == (2, 2)
    walks = calibration.Config(size=StudySize(n_subjects=3, n_trials=3, max_steps=123), quick=True)
    assert walks.effective().size.max_steps == 123  # quick changes the counts only
