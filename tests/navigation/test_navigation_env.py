"""Tests for the walking environment (pmirl.navigation.env)."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pmirl.navigation.actions import ActionSet
from pmirl.navigation.env import ENV_ID, OBSERVATION_NAMES, NavigationEnv, register_env
from pmirl.navigation.scenes import Scene, generate_scene

STRAIGHT = 3  # index of the 0-degree action in the default ActionSet


def _line_scene(targets=(), obstacles=(), length=3.0) -> Scene:
    """A straight path along +z from the origin; the walker starts at the origin facing +z."""
    path = np.stack([np.zeros(7), np.linspace(0.0, length, 7)], axis=1)
    return Scene(
        targets=np.asarray(targets, float).reshape(-1, 2),
        obstacles=np.asarray(obstacles, float).reshape(-1, 2),
        path=path,
        start=[0.0, 0.0],
        start_heading_deg=0.0,
    )


def test_check_env_passes_with_fixed_and_drawn_scenes():
    check_env(NavigationEnv(generate_scene(0)), skip_render_check=True)
    check_env(NavigationEnv(), skip_render_check=True)


def test_registered_and_double_registration_is_harmless():
    register_env()
    register_env()
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=5)
    assert obs.shape == (len(OBSERVATION_NAMES),)
    assert env.observation_space.contains(obs)
    env.close()


def _rollout(seed: int, n: int = 60):
    env = NavigationEnv()
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    rewards = []
    for _ in range(n):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards), env.target_removed_at.copy()


def test_seeded_rollouts_are_identical():
    a, b, c = _rollout(7), _rollout(7), _rollout(8)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert a[0].shape != c[0].shape or not np.array_equal(a[0], c[0])


def test_straight_walk_geometry_and_path_reward():
    env = NavigationEnv(_line_scene(), step_length=0.2, path_reward=0.1, end_reward=2.0)
    env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(STRAIGHT)
        total += r
        steps += 1
        assert info["on_path"]
        if term or trunc:
            break
    # reaches within 0.3 m of the end (z = 3) after ceil(2.7 / 0.2) = 14 steps
    assert term and not trunc and steps == 14
    np.testing.assert_allclose(env.positions[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diff(env.positions[:, 1]), 0.2)
    assert total == pytest.approx(14 * 0.1 + 2.0)
    with pytest.raises(RuntimeError, match="over"):
        env.step(STRAIGHT)


def test_turn_direction_convention():
    env = NavigationEnv(_line_scene(), step_length=0.5)
    env.reset(seed=0)
    env.step(6)  # +90 degrees: towards +x from +z ("right")
    np.testing.assert_allclose(env.position, [0.5, 0.0], atol=1e-12)
    assert env.heading_deg == pytest.approx(90.0)
    env.step(0)  # -90: back to facing +z
    np.testing.assert_allclose(env.position, [0.5, 0.5], atol=1e-12)
    assert env.heading_deg == pytest.approx(0.0, abs=1e-9) or env.heading_deg == pytest.approx(360)


def test_targets_collected_and_obstacles_hit_and_removed():
    scene = _line_scene(targets=[[0.1, 1.0], [2.0, 2.0]], obstacles=[[-0.1, 2.0]])
    env = NavigationEnv(
        scene,
        step_length=0.2,
        path_reward=0.0,
        end_reward=0.0,
        target_reward=1.0,
        obstacle_reward=-1.0,
    )
    env.reset(seed=0)
    rewards = []
    for _ in range(12):
        _, r, *_ = env.step(STRAIGHT)
        rewards.append(r)
    # positions z = 0.2 t; target at z = 1 within 0.25 m from t = 4 (z = 0.8: d = 0.224)
    assert env.target_removed_at.tolist() == [4, -1]
    # obstacle at z = 2 within 0.22 m from t = 10 (z = 2.0: d = 0.1; z = 1.8: d = 0.224)
    assert env.obstacle_removed_at.tolist() == [10]
    assert rewards[3] == 1.0 and rewards[9] == -1.0
    assert sum(rewards) == 0.0  # one target, one obstacle, nothing else
    obs = env._observation()
    assert obs[OBSERVATION_NAMES.index("obstacle_distance")] == pytest.approx(np.hypot(*env.room))


def test_objects_touching_the_start_are_taken_by_the_first_step():
    scene = _line_scene(targets=[[0.0, 0.1]])
    env = NavigationEnv(scene, step_length=0.2)
    env.reset(seed=0)
    env.step(0)  # walks away to the left
    assert env.target_removed_at.tolist() == [1]


def test_truncation_and_walls():
    scene = Scene(
        targets=[],
        obstacles=[],
        path=[[0.0, 0.0], [0.0, 1.0]],
        start=[4.2, 0.0],
        start_heading_deg=90.0,
    )
    env = NavigationEnv(scene, step_length=0.2, max_steps=5)
    env.reset(seed=0)
    _, _, term, trunc, info = env.step(STRAIGHT)
    assert info["clamped"] and env.position[0] == pytest.approx(env.room[0] / 2)
    for _ in range(3):
        _, _, term, trunc, _ = env.step(STRAIGHT)
        assert not (term or trunc)
    _, _, term, trunc, _ = env.step(STRAIGHT)
    assert trunc and not term


def test_reset_with_scene_option_and_errors():
    env = NavigationEnv(action_set=ActionSet(5, 60.0))
    assert env.action_space.n == 5
    scene = generate_scene(2)
    env.reset(seed=0, options={"scene": scene})
    np.testing.assert_array_equal(env.position, scene.start)
    with pytest.raises(ValueError, match="not in"):
        env.step(7)
    with pytest.raises(ValueError, match="room"):
        env.reset(options={"scene": Scene([], [], [[0, 0], [1, 0]], [0, 0], room=(9.0, 9.0))})
    with pytest.raises(ValueError, match="step_length"):
        NavigationEnv(step_length=0.0)
    with pytest.raises(RuntimeError, match="reset"):
        NavigationEnv(scene).step(0)


@pytest.mark.parametrize("action", [-1, 7, 99, np.int64(7), np.int64(-1), 2.5, "3", None])
def test_advance_refuses_an_action_outside_the_space_and_takes_no_step(action):
    """Python ints take the fast path, the rest ``action_space.contains``: both refuse an
    action that is not an index of the action set, naming it and the space, before moving."""
    env = NavigationEnv(action_set=ActionSet(7, 30.0))
    env.reset(seed=0, options={"scene": generate_scene(1)})
    start = env.positions.copy()
    message = rf"action {re.escape(repr(action))} is not in Discrete\(7\)"
    with pytest.raises(ValueError, match=message):
        env.advance(action)
    np.testing.assert_array_equal(env.positions, start)
    for valid in (0, 6, np.int64(3)):
        env.advance(valid)
    assert env.positions.shape[0] == start.shape[0] + 3
