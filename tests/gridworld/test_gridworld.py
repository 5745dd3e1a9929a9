"""Tests for pmirl.gridworld.layout: features, layouts, experts, recovery (thesis 4.1.1)."""

from __future__ import annotations

import numpy as np
import pytest

from pmirl.fitting import fit
from pmirl.gridworld.layout import (
    GridLayout,
    expert_demonstrations,
    grid_features,
    random_layout,
    state_values,
    true_q,
)
from pmirl.mdp import GRID_MOVES_4, GRID_MOVES_8
from pmirl.metrics import policy_agreement
from pmirl.model import ModularModel
from pmirl.modules import Module

NAMES = ("a", "b")


def two_module_model(objects: str = "nearest", **kwargs) -> ModularModel:
    return ModularModel(tuple(Module(n, objects=objects) for n in NAMES), **kwargs)


def slow_features(layout: GridLayout) -> np.ndarray:
    """Loop version: distance after each clipped move to each object."""
    n = layout.size
    cells = layout.object_cells
    out = np.zeros((n * n, layout.n_actions, len(cells)))
    for s in range(n * n):
        row, col = divmod(s, n)
        for a, (dr, dc) in enumerate(layout.move_array):
            r2 = min(max(row + dr, 0), n - 1)
            c2 = min(max(col + dc, 0), n - 1)
            for k, (orow, ocol) in enumerate(cells):
                dx, dy = abs(r2 - orow), abs(c2 - ocol)
                out[s, a, k] = {
                    "manhattan": dx + dy,
                    "chebyshev": max(dx, dy),
                    "euclidean": (dx * dx + dy * dy) ** 0.5,
                }[layout.metric]
    return out


def test_features_match_hand_computed_distances_on_3x3():
    # Module a: object at (0, 0); module b: object at (2, 1). Agent in the centre (state 4).
    layout = GridLayout(3, NAMES, (np.array([[0, 0]]), np.array([[2, 1]])))
    f = grid_features(layout, np.array([4]))
    # Moves: up -> (0, 1), down -> (2, 1), left -> (1, 0), right -> (1, 2).
    np.testing.assert_array_equal(f.distance[0, :, 0], [1, 3, 1, 3])
    np.testing.assert_array_equal(f.distance[0, :, 1], [2, 0, 2, 2])
    assert f.present.all()
    np.testing.assert_array_equal(f.module_of, [0, 1])
    assert f.module_names == NAMES


def test_moves_are_the_shared_library_order():
    assert GridLayout(3, ("a",), (np.array([[0, 0]]),)).move_array is GRID_MOVES_4
    assert GridLayout(3, ("a",), (np.array([[0, 0]]),), moves=8).move_array is GRID_MOVES_8


def test_wall_clipping_keeps_the_agent_in_place():
    layout = GridLayout(3, ("a",), (np.array([[2, 2]]),))
    f = grid_features(layout, np.array([0]))  # corner (0, 0)
    # up and left hit walls: stay at (0, 0), distance 4; down (1, 0) and right (0, 1): 3.
    np.testing.assert_array_equal(f.distance[0, :, 0], [4, 3, 4, 3])
    layout8 = GridLayout(3, ("a",), (np.array([[2, 2]]),), moves=8)
    f8 = grid_features(layout8, np.array([0]))
    # Chebyshev; up-left stays (2), up-right slides to (0, 1) (2), down-left to (1, 0) (2),
    # down-right to (1, 1) (1).
    np.testing.assert_array_equal(f8.distance[0, :, 0], [2, 2, 2, 2, 2, 2, 2, 1])


@pytest.mark.parametrize(
    "moves, metric", [(4, None), (4, "euclidean"), (8, None), (8, "manhattan")]
)
def test_features_match_loop_version(moves, metric):
    layout = random_layout(6, 2, 3, seed=3, moves=moves, metric=metric)
    np.testing.assert_allclose(grid_features(layout).distance, slow_features(layout))


def test_default_metric_is_the_shortest_path_of_the_moves():
    obj = (np.array([[0, 0]]),)
    assert GridLayout(4, ("a",), obj).metric == "manhattan"
    assert GridLayout(4, ("a",), obj, moves=8).metric == "chebyshev"


def test_layout_rejects_bad_input():
    with pytest.raises(ValueError, match="share cell"):
        GridLayout(4, NAMES, (np.array([[1, 1]]), np.array([[1, 1]])))
    with pytest.raises(ValueError, match="must lie in"):
        GridLayout(4, ("a",), (np.array([[4, 0]]),))
    with pytest.raises(ValueError, match="moves must be 4 or 8"):
        GridLayout(4, ("a",), (np.array([[0, 0]]),), moves=6)
    with pytest.raises(ValueError, match="metric"):
        GridLayout(4, ("a",), (np.array([[0, 0]]),), metric="taxicab")
    with pytest.raises(ValueError, match="do not fit"):
        random_layout(2, 2, 3, seed=0)


def test_random_layout_is_seeded_and_cells_are_distinct():
    a = random_layout(5, 3, 8, seed=7)
    b = random_layout(5, 3, 8, seed=7)
    c = random_layout(5, 3, 8, seed=8)
    np.testing.assert_array_equal(a.object_cells, b.object_cells)
    assert not np.array_equal(a.object_cells, c.object_cells)
    ids = a.object_cells @ [5, 1]
    assert np.unique(ids).size == 24
    assert [len(o) for o in a.objects] == [8, 8, 8]


def test_present_mask_is_passed_through():
    layout = random_layout(4, 2, 2, seed=0)
    mask = np.array([True, False, True, True])
    f = grid_features(layout, np.array([0, 5]), present=mask)
    np.testing.assert_array_equal(f.present, [mask, mask])
    with pytest.raises(ValueError, match="present must have shape"):
        grid_features(layout, np.array([0]), present=np.ones(3, bool))


def test_true_q_is_the_closed_form():
    layout = GridLayout(3, NAMES, (np.array([[0, 0]]), np.array([[2, 1]])))
    model = two_module_model()
    q = true_q(layout, model, model.pack([1.0, -0.5], [0.9, 0.5]), np.array([4]))
    expected = 0.9 ** np.array([1, 3, 1, 3]) - 0.5 * 0.5 ** np.array([2, 0, 2, 2])
    np.testing.assert_allclose(q[0], expected)


def test_nearest_object_counts_only_the_closest():
    layout = GridLayout(3, ("a",), (np.array([[0, 0], [2, 2]]),))
    nearest = ModularModel((Module("a"),))
    summed = ModularModel((Module("a", objects="sum"),))
    theta = nearest.pack([1.0], [0.5])
    q_n = true_q(layout, nearest, theta, np.array([4]))[0]
    q_s = true_q(layout, summed, theta, np.array([4]))[0]
    # up -> (0, 1): distances 1 and 3.
    assert q_n[0] == pytest.approx(0.5)
    assert q_s[0] == pytest.approx(0.5 + 0.125)


def test_greedy_expert_breaks_ties_by_lowest_index_or_lists_all():
    # One object at (0, 0); from (1, 1) "up" and "left" both reach distance 1.
    layout = GridLayout(3, ("a",), (np.array([[0, 0]]),))
    model = ModularModel((Module("a"),))
    theta = model.pack([1.0], [0.9])
    lowest = expert_demonstrations(layout, model, theta, states=np.array([4]))
    np.testing.assert_array_equal(lowest.actions, [0])  # up (index 0) beats left (index 2)
    every = expert_demonstrations(layout, model, theta, states=np.array([4]), ties="all")
    np.testing.assert_array_equal(every.actions, [0, 2])
    np.testing.assert_array_equal(every.groups["state"], [4, 4])


def test_expert_all_states_and_sampled_states():
    layout = random_layout(5, 2, 2, seed=1, module_names=NAMES)
    model = two_module_model()
    theta = model.pack([1.0, 1.0], [0.9, 0.9])
    demos = expert_demonstrations(layout, model, theta)
    np.testing.assert_array_equal(demos.groups["state"], np.arange(25))
    a = expert_demonstrations(layout, model, theta, policy="softmax", states=60, seed=4)
    b = expert_demonstrations(layout, model, theta, policy="softmax", states=60, seed=4)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.groups["state"], b.groups["state"])
    assert len(a) == 60  # more samples than states: drawn with replacement
    with pytest.raises(ValueError, match="policy"):
        expert_demonstrations(layout, model, theta, policy="random")
    with pytest.raises(ValueError, match="ties"):
        expert_demonstrations(layout, model, theta, ties="first")


def test_softmax_expert_samples_the_model_policy():
    layout = GridLayout(3, ("a",), (np.array([[0, 0]]),))
    model = ModularModel((Module("a"),), estimate_eta=True)
    theta = model.pack([1.0], [0.5], eta=3.0)
    states = np.full(20_000, 8)  # corner (2, 2)
    demos = expert_demonstrations(layout, model, theta, policy="softmax", states=states, seed=0)
    freq = np.bincount(demos.actions, minlength=4) / len(demos)
    expected = model.policy(theta, grid_features(layout, np.array([8])))[0]
    np.testing.assert_allclose(freq, expected, atol=0.015)


def test_policy_agreement_of_the_truth_is_one():
    layout = random_layout(8, 2, 3, seed=2, module_names=NAMES)
    model = two_module_model()
    theta = model.pack([1.0, -1.0], [0.9, 0.6])
    q = true_q(layout, model, theta)
    assert policy_agreement(q, q) == 1.0
    other = model.pack([-1.0, 1.0], [0.9, 0.6])
    assert policy_agreement(q, true_q(layout, model, other)) < 0.9


def test_recovers_rewards_and_discounts_from_softmax_expert():
    """Known parameters, 6000 softmax decisions on a 10x10 grid: normalised rewards within 0.05,
    discounts within 0.05, eta within 15%."""
    layout = random_layout(10, 2, 3, seed=5, module_names=NAMES)
    model = two_module_model(estimate_eta=True, eta_max=50.0)
    rewards, discounts, eta = np.array([0.6, -0.4]), np.array([0.85, 0.6]), 20.0
    theta = model.pack(rewards, discounts, eta=eta)
    demos = expert_demonstrations(layout, model, theta, policy="softmax", states=6000, seed=11)
    result = fit(model, demos, method="lbfgs", n_starts=4, random_state=0)
    np.testing.assert_allclose(result.normalized_rewards, rewards, atol=0.05)
    np.testing.assert_allclose(result.discounts, discounts, atol=0.05)
    assert result.eta == pytest.approx(eta, rel=0.15)
    q_true = true_q(layout, model, theta)
    assert policy_agreement(q_true, true_q(layout, model, result.params)) >= 0.99


def test_state_values_match_loop():
    layout = GridLayout(5, NAMES, (np.array([[0, 0], [4, 4]]), np.array([[1, 3]])))
    v = state_values(layout, [1.0, -0.5], [0.9, 0.7])
    for s in range(25):
        row, col = divmod(s, 5)
        d1 = min(row + col, 8 - row - col)
        d2 = abs(row - 1) + abs(col - 3)
        assert v[row, col] == pytest.approx(0.9**d1 - 0.5 * 0.7**d2)
    vs = state_values(layout, [1.0, -0.5], [0.9, 0.7], objects="sum")
    assert vs[0, 0] == pytest.approx(1 + 0.9**8 - 0.5 * 0.7**4)


@pytest.mark.parametrize(
    ("walk", "match"),
    [
        (dict(n_steps=100, burn_in=100), r"GridLearning: birl_walk\.burn_in=100 leaves no samples"),
        (dict(n_steps=100, burn_in=10, thinning=0), r"birl_walk\.thinning >= 1"),
        (dict(alpha=-1.0), r"GridLearning: birl_walk\.alpha must be finite"),
    ],
)
def test_grid_learning_checks_its_walk_with_the_samplers_check(walk, match):
    """GridLearning refuses the walk settings policy_walk would refuse, at construction, with
    the field's full name (the check is bayesian_irl.check_walk's)."""
    from pmirl.bayesian_irl import PolicyWalkSettings, check_walk
    from pmirl.gridworld.learners import GridLearning

    with pytest.raises(ValueError, match=match):
        GridLearning(birl_walk=walk)
    with pytest.raises(ValueError, match=match.split("birl_walk\\.")[-1]):
        check_walk(PolicyWalkSettings(**walk))
