import numpy as np
import pytest

from pmirl.metrics import (
    angular_difference_deg,
    best_action_sets,
    log_likelihood_of_actions,
    policy_agreement,
)


def test_policy_agreement_counts_ties():
    q_true = np.array([[1.0, 1.0, 0.0], [0.0, 2.0, 1.0], [3.0, 0.0, 0.0]])
    q_fit = np.array([[0.0, 5.0, 1.0], [0.0, 1.0, 2.0], [1.0, 0.0, 0.0]])
    # row 0: fitted picks 1, a tied-best action -> agree; row 1: picks 2, wrong; row 2: agree
    assert policy_agreement(q_true, q_fit) == pytest.approx(2 / 3)
    assert policy_agreement(q_true, q_true) == 1.0
    assert best_action_sets(q_true)[0].tolist() == [True, True, False]


def test_angular_difference_wraps():
    np.testing.assert_allclose(angular_difference_deg([350, 10, 90], [10, 350, -90]), [20, 20, 180])


def test_log_likelihood_of_actions():
    p = np.array([[0.5, 0.5], [0.25, 0.75]])
    assert log_likelihood_of_actions(p, np.array([0, 1])) == pytest.approx(np.log(0.5 * 0.75))
    with pytest.raises(ValueError):
        policy_agreement(np.zeros((2, 2)), np.zeros((3, 2)))
