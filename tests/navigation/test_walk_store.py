"""Tests for pmirl.navigation.walk_store: walks saved by their defining content, found again."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pmirl.navigation.agents import ModularAgent, RandomAgent, ReflexAgent
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.fit import navigation_model
from pmirl.navigation.lockstep import walk_many
from pmirl.navigation.scenes import Scene
from pmirl.navigation.simulate import agent_walk_jobs, simulate_study
from pmirl.navigation.walk_store import keyed_walks, load_walks, save_walks, walk_key


@pytest.fixture(scope="module")
def human():
    trials, _ = simulate_study(n_subjects=1, n_trials=1, tasks=(4,), seed=3)
    return trials[0]


def _theta():
    model = navigation_model()
    return model, model.bounds.mean(axis=1)


def test_the_key_names_everything_but_the_seed(human):
    model, theta = _theta()
    config = NavigationConfig()
    job = agent_walk_jobs(human, ModularAgent(model, theta), config, "softmax", [1])[0]
    key = walk_key(job, config)
    assert key is not None and len(key) == 32
    assert walk_key(replace(job, seed=2), config) == key  # the seed is not in it
    other_theta = theta.copy()
    other_theta[0] += 1e-9
    scene = job.scene
    moved = Scene(
        scene.targets, scene.obstacles + 1e-6, scene.path, scene.start, scene.start_heading_deg
    )
    changed = [
        replace(job, agent=ModularAgent(model, other_theta)),
        replace(job, scene=moved),
        replace(job, max_steps=job.max_steps + 1),
        replace(job, sampling="greedy"),
        replace(job, step_length=job.step_length * (1 + 1e-12)),
        replace(job, agent=ReflexAgent()),
        replace(job, agent=ReflexAgent(reaction_distance_m=1.0)),
    ]
    keys = [walk_key(j, config) for j in changed]
    assert key not in keys and len(set(keys)) == len(keys)
    assert walk_key(job, NavigationConfig(lookahead_m=2.0)) != key
    assert walk_key(replace(job, agent=RandomAgent()), config) is None
    assert walk_key(replace(job, env_options={"max_steps": 3}), config) is None


def test_saved_walks_come_back_and_only_the_first_of_a_key_is_kept(human, tmp_path):
    model, theta = _theta()
    config = NavigationConfig()
    agent = ModularAgent(model, theta)
    jobs = agent_walk_jobs(human, agent, config, "softmax", [1, 2])
    jobs += agent_walk_jobs(human, ReflexAgent(), config, "greedy", [0])
    jobs += agent_walk_jobs(human, RandomAgent(), config, "softmax", [4])
    walks = walk_many(jobs, config)
    keyed = keyed_walks(jobs, walks, config)
    assert list(keyed) == [walk_key(jobs[0], config), walk_key(jobs[2], config)]
    np.testing.assert_array_equal(keyed[walk_key(jobs[0], config)], walks[0].position)
    path = save_walks(tmp_path / "w-walks.npz", keyed)
    loaded = load_walks(path)
    assert list(loaded) == list(keyed)
    for key, positions in keyed.items():
        np.testing.assert_array_equal(loaded[key], positions)
    assert load_walks(save_walks(tmp_path / "empty-walks.npz", {})) == {}
    with pytest.raises(ValueError, match="3 jobs for 2 walks"):
        keyed_walks(jobs[:3], walks[:2], config)


def test_a_file_that_is_not_a_walks_file_is_named(tmp_path):
    bad = tmp_path / "bad-walks.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad-walks.npz: not a walks file"):
        load_walks(bad)
    other = tmp_path / "other-walks.npz"
    np.savez(other, format=np.array("something-else"))
    with pytest.raises(ValueError, match="expected 'pmirl-walks-1'"):
        load_walks(other)
    broken = tmp_path / "broken-walks.npz"
    np.savez(
        broken,
        format=np.array("pmirl-walks-1"),
        keys=np.array(["a" * 32]),
        lengths=np.array([5]),
        positions=np.zeros((4, 2)),
    )
    with pytest.raises(ValueError, match="do not match"):
        load_walks(broken)
