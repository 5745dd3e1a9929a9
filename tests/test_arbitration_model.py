"""Combination rules inside the model, objective, fits, intervals and walking agents."""

from __future__ import annotations

import numpy as np
import pytest
from _loops import loop_log_likelihood
from test_arbitration import loop_q

from pmirl.arbitration import RULES, Rule, state_distance
from pmirl.features import Demonstrations, Features
from pmirl.fitting import fit, hessian_intervals
from pmirl.model import ModularModel, module_q
from pmirl.modules import Module
from pmirl.objective import Objective, reference_log_likelihood

NAMES = ("target", "obstacle", "path")
TRUE_EXTRA = {
    "sum": None,
    "schedule": [3.0, 0.5, -0.5],
    "schedule-hard": [0.5, -0.5],
    "state-weights": [1.0, 4.0, 1.5, 6.0, 4.0, 1.0],
}


def rule_model(rule: str) -> ModularModel:
    modules = tuple(Module(n, discount_bounds=(0.1, 0.9)) for n in NAMES)
    return ModularModel(modules, estimate_eta=True, eta_max=100.0, rule=rule)


def true_theta(model: ModularModel) -> np.ndarray:
    extra = TRUE_EXTRA[model.rule.name]
    return model.pack([40.0, -30.0, 30.0], [0.6, 0.3, 0.7], rule_params=extra)


def synthetic_demos(model, theta, n=2000, seed=0) -> Demonstrations:
    """Decisions whose state distances spread over 0.2-4 m, actions drawn from the policy."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(0.2, 4.0, size=(n, 1, 3))
    distance = np.maximum(base + 0.19 * rng.uniform(-1, 1, size=(n, 7, 3)), 0.0)
    present = rng.uniform(size=(n, 3)) > 0.1
    features = Features(distance, present, np.arange(3), NAMES)
    p = model.policy(theta, features)
    actions = np.minimum((rng.uniform(size=(n, 1)) > p.cumsum(axis=1)).sum(axis=1), 6)
    return Demonstrations(features, actions)


def test_sum_layout_is_unchanged_and_rule_parameters_follow():
    plain = ModularModel(tuple(Module(n) for n in NAMES))
    assert plain.rule == Rule("sum") and plain.n_parameters == 6
    gated = ModularModel(tuple(Module(n) for n in NAMES), rule="state-weights")
    assert gated.parameter_names[:6] == plain.parameter_names
    assert gated.parameter_names[6:8] == ("target.midpoint", "target.slope")
    assert gated.bounds.shape == (12, 2)
    theta = gated.pack([1, -1, 1], [0.5, 0.5, 0.5], rule_params=np.arange(6.0))
    np.testing.assert_allclose(gated.rule_parameters(theta), np.arange(6.0))
    with pytest.raises(ValueError, match="takes 6 parameters"):
        gated.pack([1, -1, 1], [0.5, 0.5, 0.5], rule_params=[1.0])
    with pytest.raises(TypeError, match="Rule or its name"):
        ModularModel(tuple(Module(n) for n in NAMES), rule=3)


@pytest.mark.parametrize("rule", RULES)
def test_model_q_values_match_the_loop(rule):
    model = rule_model(rule)
    theta = true_theta(model)
    demos = synthetic_demos(model, theta, n=40, seed=1)
    f = demos.features
    rewards, discounts, radii, _ = (np.asarray(a) for a in model.unpack(theta))
    per_object = module_q(rewards, discounts, radii, f.distance, np)
    extra = np.asarray(model.rule_parameters(theta))
    want = loop_q(rule, extra, per_object, f.present, f.module_of, f.distance, 3)
    np.testing.assert_allclose(model.q_values(theta, f), want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("rule", RULES)
def test_objective_matches_reference_and_loop(rule):
    model = rule_model(rule)
    theta = true_theta(model)
    demos = synthetic_demos(model, theta, n=150, seed=2)
    weights = np.random.default_rng(3).uniform(0, 2, size=len(demos))
    objective = Objective(model, demos, weights=weights)
    q = model.q_values(theta, demos.features)
    loop = sum(
        w * loop_log_likelihood(q[[i]], demos.actions[[i]], 1.0) for i, w in enumerate(weights)
    )
    assert objective.log_likelihood(theta) == pytest.approx(loop, rel=1e-10)
    ref = reference_log_likelihood(model, theta, demos, weights=weights)
    assert ref == pytest.approx(loop, rel=1e-10)
    ll, _ = objective.batch(np.stack([theta, theta]))
    np.testing.assert_allclose(ll, loop, rtol=1e-10)
    thesis = Objective(model, demos, likelihood="thesis").log_likelihood(theta)
    ref = reference_log_likelihood(model, theta, demos, likelihood="thesis")
    assert thesis == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize("rule", ["schedule", "state-weights"])
def test_objective_gradient_matches_finite_differences(rule):
    model = rule_model(rule)
    theta = true_theta(model)
    demos = synthetic_demos(model, theta, n=200, seed=4)
    objective = Objective(model, demos, l1=0.01)
    _, grad = objective.value_and_grad(theta)
    for i in range(theta.size):
        step = 1e-5 * max(1.0, abs(theta[i]))
        up, down = theta.copy(), theta.copy()
        up[i] += step
        down[i] -= step
        fd = (objective.penalized(up) - objective.penalized(down)) / (2 * step)
        assert grad[i] == pytest.approx(fd, rel=1e-4, abs=1e-5)


def test_schedule_parameters_are_recovered_by_lbfgs():
    model = rule_model("schedule")
    theta = true_theta(model)
    demos = synthetic_demos(model, theta, n=3000, seed=0)
    result = fit(model, demos, method="lbfgs", random_state=0)
    got = dict(zip(model.parameter_names, result.params, strict=True))
    assert got["schedule.temperature"] == pytest.approx(3.0, abs=0.8)
    assert got["obstacle.urgency"] == pytest.approx(0.5, abs=0.25)
    assert got["path.urgency"] == pytest.approx(-0.5, abs=0.25)
    assert got["obstacle.discount"] == pytest.approx(0.3, abs=0.05)
    intervals = hessian_intervals(result_objective(model, demos), result.params)
    low, high = intervals["schedule.temperature"]
    assert low < got["schedule.temperature"] < high


def result_objective(model, demos):
    return Objective(model, demos)


@pytest.mark.slow
def test_hard_schedule_urgencies_are_recovered_by_cmaes():
    model = rule_model("schedule-hard")
    theta = true_theta(model)
    demos = synthetic_demos(model, theta, n=3000, seed=0)
    result = fit(model, demos, method="cmaes", random_state=0)
    got = dict(zip(model.parameter_names, result.params, strict=True))
    assert got["obstacle.urgency"] == pytest.approx(0.5, abs=0.15)
    assert got["path.urgency"] == pytest.approx(-0.5, abs=0.15)


def effective_sensitivity(model, theta, features):
    """``[N, M]`` per-state ``w_m(s) r_m gamma_m ** D_m log gamma_m``: how strongly a module
    steers (the part of the state-dependent weights the data determine)."""
    f = model.prepare(features)
    state = state_distance(f.distance, f.present, f.module_of, 3)
    rewards, discounts, _, _ = (np.asarray(a) for a in model.unpack(theta))
    extra = np.asarray(model.rule_parameters(theta))
    gate = 1.0 / (1.0 + np.exp(-extra[1::2] * (extra[0::2] - state)))
    return gate * rewards * discounts**state * np.log(discounts)


def test_state_weights_are_recovered_where_the_data_determine_them():
    model = rule_model("state-weights")
    theta = true_theta(model)
    demos = synthetic_demos(model, theta, n=3000, seed=0)
    result = fit(model, demos, method="lbfgs", random_state=0)
    true = effective_sensitivity(model, theta, demos.features)
    got = effective_sensitivity(model, result.params, demos.features)
    present = demos.features.present
    for m in range(3):  # relative L2 error over the states where the module has an object
        t, g = true[present[:, m], m], got[present[:, m], m]
        assert np.linalg.norm(g - t) < 0.2 * np.linalg.norm(t), NAMES[m]
    assert result.log_likelihood >= Objective(model, demos).log_likelihood(theta) - 1e-6


def test_state_weights_agent_avoids_the_obstacle_the_sum_agent_walks_into():
    """Same rewards and discounts; the gated agent ignores the target until it is within 0.3 m.

    The sum agent is drawn off the path towards a target behind an obstacle and walks into the
    obstacle; the state-weights agent keeps to the path (the target is never near it) and hits
    nothing. Greedy walks, so the outcome is deterministic.
    """
    from pmirl.navigation.agents import ModularAgent
    from pmirl.navigation.decisions import NavigationConfig
    from pmirl.navigation.scenes import Scene
    from pmirl.navigation.simulate import walk

    scene = Scene(
        targets=np.array([[1.0, 0.2]]),
        obstacles=np.array([[0.45, 0.35]]),
        path=np.array([[0.0, -3.0], [0.0, 3.0]]),
        start=np.array([0.0, -3.0]),
        start_heading_deg=0.0,
    )
    hits = {}
    for rule, extra in [("sum", None), ("state-weights", [0.3, 20.0, 5.0, 20.0, 5.0, 20.0])]:
        model = ModularModel(tuple(Module(n) for n in NAMES), estimate_eta=True, rule=rule)
        theta = model.pack([50.0, -2.0, 20.0], [0.9, 0.1, 0.6], rule_params=extra)
        trial = walk(scene, ModularAgent(model, theta), NavigationConfig(), sampling="greedy")
        hits[rule] = trial.meta["obstacles_hit"]
        assert trial.meta["reached_end"]
    assert hits == {"sum": 1, "state-weights": 0}


def test_hard_schedule_fit_never_ends_below_its_warm_start():
    from pmirl.navigation.rules import RuleFits, fit_hard_schedule

    model = rule_model("schedule-hard")
    theta = true_theta(model)
    demos = synthetic_demos(model, theta, n=1500, seed=3)
    objective = Objective(model, demos)
    start_ll = objective.log_likelihood(theta)
    weights = np.ones(len(demos.actions))
    weights[::3] = 0.0  # a cross-validation fold's weights are honoured too
    for w in (None, weights):
        result = fit_hard_schedule(demos, model, theta, RuleFits(cmaes_evaluations=60), 0, w)
        start = Objective(model, demos, weights=w).log_likelihood(theta)
        assert result.log_likelihood >= start - 1e-9
        assert result.params.shape == theta.shape
    assert start_ll < 0
