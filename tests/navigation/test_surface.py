"""Tests of pmirl.navigation.surface: the likelihood over the reward weights (Figure 4.6)."""

from __future__ import annotations

import numpy as np
import pytest

from pmirl.navigation.decisions import NavigationConfig, decisions
from pmirl.navigation.simulate import SyntheticSubject, simulate_study
from pmirl.navigation.surface import (
    fixed_discount_model,
    module_values,
    profile_eta,
    ray_derivatives,
    second_differences,
    weight_grid,
    weights_to_axes,
)
from pmirl.objective import Objective

TRUTH = SyntheticSubject.thesis("1", tasks=[4], eta=60.0)


@pytest.fixture(scope="module")
def task_data():
    """Two copies of the thesis's task-4 subject (known weights), 4 trials each."""
    subjects = [TRUTH, SyntheticSubject("2", TRUTH.tasks)]
    trials, _ = simulate_study(tasks=(4,), n_trials=4, seed=3, subjects=subjects)
    data, _ = decisions(trials, NavigationConfig())
    return data


def test_weight_grid_triangle_and_diamond():
    tri = weight_grid(0.25, "triangle")
    assert tri["weights"].shape == (15, 3)
    np.testing.assert_allclose(np.abs(tri["weights"]).sum(axis=1), 1.0)
    assert (tri["weights"][:, 0] >= 0).all() and (tri["weights"][:, 1] <= 0).all()
    assert (tri["weights"][:, 2] >= 0).all()
    np.testing.assert_allclose(tri["x"], tri["weights"][:, 0])
    np.testing.assert_allclose(tri["y"], -tri["weights"][:, 1])
    dia = weight_grid(0.25, "diamond")
    assert dia["weights"].shape == (41, 3)  # 2 n^2 + 2 n + 1 lattice points with |i|+|j| <= n
    np.testing.assert_allclose(np.abs(dia["weights"]).sum(axis=1), 1.0)
    assert weights_to_axes([0.3, -0.2, 0.5]) == (0.3, 0.2)
    with pytest.raises(ValueError, match="region"):
        weight_grid(0.25, "square")


def test_ray_derivatives_match_finite_differences(task_data):
    model = fixed_discount_model([0.2, 0.15, 0.6], 1000.0)
    phi = module_values(model, task_data.demos)
    w = np.array([[0.3, -0.2, 0.5], [0.1, -0.6, 0.3]])
    eta = np.array([40.0, 5.0])
    ll, d1, d2 = ray_derivatives(phi, task_data.actions, w, eta)
    # the log likelihood equals the objective's (eq. 2.5) at the rewards eta * w
    objective = Objective(model, task_data.demos)
    np.testing.assert_allclose(ll, objective.batch(eta[:, None] * w)[0], rtol=1e-10)
    h = 1e-3
    up, _, _ = ray_derivatives(phi, task_data.actions, w, eta + h)
    down, _, _ = ray_derivatives(phi, task_data.actions, w, eta - h)
    np.testing.assert_allclose(d1, (up - down) / (2 * h), rtol=1e-5)
    np.testing.assert_allclose(d2, (up + down - 2 * ll) / h**2, rtol=1e-3)
    assert (d2 < 0).all()


def test_profile_eta_matches_a_dense_search(task_data):
    model = fixed_discount_model([0.2, 0.15, 0.6], 1000.0)
    phi = module_values(model, task_data.demos)
    objective = Objective(model, task_data.demos)
    w = np.array(
        [[0.3, -0.2, 0.5], [0.05, -0.05, 0.9], [0.0, 0.0, 1.0], [0.6, 0.3, 0.1], [0.0, -1.0, 0.0]]
    )
    upper = np.full(len(w), 300.0)
    eta, ll = profile_eta(phi, task_data.actions, w, upper, start=np.full(len(w), 60.0))
    dense = np.linspace(0.0, 300.0, 3001)
    for k in range(len(w)):
        values = objective.batch(dense[:, None] * w[k])[0]
        assert ll[k] >= values.max() - 1e-8
        assert abs(eta[k] - dense[values.argmax()]) <= 0.2
    # a direction worse than uniform choice (attracted by obstacles, repelled by the path)
    bad, _ = profile_eta(phi, task_data.actions, np.array([[0.0, 0.5, -0.5]]), np.array([50.0]))
    assert bad[0] == 0.0
    # the bound is respected: a tiny upper bound is hit
    capped, _ = profile_eta(phi, task_data.actions, w[:1], np.array([1.0]))
    assert capped[0] == pytest.approx(1.0)


def test_profile_eta_converges_in_a_few_steps(task_data, monkeypatch):
    """Newton overshooting just past the far end of the bracket is followed by the false
    position, not by ~25 halvings: a whole weight grid takes a handful of derivative calls,
    and each end point is the optimum of its ray (derivative 0, or on a bound)."""
    from pmirl.navigation import surface

    model = fixed_discount_model([0.2, 0.15, 0.6], 1000.0)
    phi = module_values(model, task_data.demos)
    w = weight_grid(0.05)["weights"]
    upper = 1000.0 / np.abs(w).max(axis=1)
    calls = []
    original = surface.ray_derivatives
    monkeypatch.setattr(
        surface, "ray_derivatives", lambda *args: calls.append(1) or original(*args)
    )
    eta, _ = profile_eta(phi, task_data.actions, w, upper, start=np.full(len(w), 30.0))
    assert len(calls) <= 12
    _, d1, d2 = original(phi, task_data.actions, w, eta)
    inside = (eta > 0) & (eta < upper)
    assert inside.sum() > len(w) // 2
    # within the tolerance of the optimum: |d1 / d2| is the distance Newton still sees
    assert (np.abs(d1[inside] / d2[inside]) <= 1e-6 * (1 + eta[inside])).all()


def test_second_differences_detect_convexity():
    grid = weight_grid(0.1)
    concave = -((grid["x"] - 0.3) ** 2) - 2 * (grid["y"] - 0.2) ** 2
    assert (second_differences(grid, concave) < 0).all()
    convex = -concave
    assert (second_differences(grid, convex) > 0).all()


def test_task_surfaces_in_threads_equal_one_after_another(monkeypatch):
    """The tasks' surfaces run in threads: the same numbers in one thread or two."""
    from pmirl.navigation.surface import SurfaceSettings, task_surfaces

    subjects = [SyntheticSubject.thesis("1", tasks=[2, 4], eta=60.0)]
    trials, _ = simulate_study(tasks=(2, 4), n_trials=2, seed=4, subjects=subjects)
    by_task = {t: [tr for tr in trials if tr.task == t] for t in (2, 4)}
    settings = SurfaceSettings(grid_step=0.1, n_starts=2, n_concavity_points=3)
    results, done = {}, []

    def advance(*args, **kwargs):
        done.append(1)

    for threads in ("2", "1"):
        monkeypatch.setenv("PMIRL_THREADS", threads)
        results[threads] = task_surfaces(by_task, NavigationConfig(), settings, 5, advance)
        assert list(results[threads]) == [2, 4]
    assert len(done) == 4
    for task in (2, 4):
        two, one = results["2"][task], results["1"][task]
        for key in ("ll_profile", "eta_profile", "ll_fixed_eta"):
            assert np.array_equal(two[key], one[key]), key
        assert two["fit"] == one["fit"] and two["concavity"] == one["concavity"]


def test_task_surfaces_run_the_tasks_in_threads(monkeypatch):
    """Outside a cluster block the tasks are :func:`pmirl.parallel.map_units` units on threads:
    two tasks that wait for each other both finish, each seeded by ``seed``."""
    import threading

    from pmirl.navigation import surface

    barrier = threading.Barrier(2, timeout=30)

    def both_at_once(unit, seed):
        barrier.wait()
        return unit[3]

    monkeypatch.setattr(surface, "_trials_surface", both_at_once)
    monkeypatch.setenv("PMIRL_THREADS", "2")
    settings = surface.SurfaceSettings(grid_step=0.1)
    ticks = []
    advance = lambda: ticks.append(1)  # noqa: E731
    done = surface.task_surfaces({2: [], 4: []}, NavigationConfig(), settings, 5, advance)
    assert done == {2: 5, 4: 5} and ticks == [1, 1]
