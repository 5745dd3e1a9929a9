"""Maximum-likelihood comparison: AIC/BIC and CV log likelihood over trials with paired SE."""

import numpy as np
import pytest
from _population import synthetic_model

from pmirl.population.ml import (
    cv_trial_log_likelihood,
    information_criteria,
    ml_comparison,
    trial_folds,
)


def test_trial_folds_spread_each_subjects_trials(small_population):
    data, _, _ = small_population
    folds = trial_folds(data, 3, seed=1)
    for s in range(data.n_subjects):
        assert sorted(folds[data.subject_of_trial == s]) == [0, 1, 2]
    with pytest.raises(ValueError, match="n_folds"):
        trial_folds(data, 1)


def test_information_criteria(small_population):
    data, model, _ = small_population
    per_subject = information_criteria(data, model, "subject")
    pooled = information_criteria(data, model, "pooled")
    assert per_subject["k"] == 3 * 6 and pooled["k"] == 6
    assert per_subject["aic"] == pytest.approx(2 * 18 - 2 * per_subject["log_likelihood"])
    assert per_subject["bic"] == pytest.approx(18 * np.log(270) - 2 * per_subject["log_likelihood"])
    assert per_subject["log_likelihood"] >= pooled["log_likelihood"] - 1e-6  # nested


def test_ml_comparison_ranks_by_cv_with_paired_se(small_population):
    data, model, _ = small_population
    models = {"full": model, "path only": synthetic_model(("path",))}
    table, pointwise = ml_comparison(data, models, "pooled", n_folds=3)
    assert table["model"].iloc[0] == "full"
    assert table["cv_difference"].iloc[0] == 0.0
    worse = table.iloc[1]
    d = pointwise["path only"] - pointwise["full"]
    assert worse["cv_difference"] == pytest.approx(d.sum())
    assert worse["cv_difference_se"] == pytest.approx(np.sqrt(d.size * d.var(ddof=1)))
    assert np.isfinite(pointwise["full"]).all() and pointwise["full"].shape == (9,)
    same = cv_trial_log_likelihood(data, model, trial_folds(data, 3), "pooled")
    np.testing.assert_allclose(same, pointwise["full"])  # one fold assignment for every model
    with pytest.raises(ValueError, match="one fold per trial"):
        cv_trial_log_likelihood(data, model, np.zeros(4, int), "pooled")
