"""Walks in lockstep (pmirl.navigation.lockstep) equal the same walks made one at a time."""

from __future__ import annotations

import numpy as np
import pytest

from pmirl.navigation.agents import ModularAgent, RandomAgent, ReflexAgent
from pmirl.navigation.decisions import NavigationConfig
from pmirl.navigation.lockstep import WalkJob, _Walker, walk_many
from pmirl.navigation.scenes import generate_scene
from pmirl.navigation.simulate import decisions_of, simulate_study, synthetic_model, walk


def _modular(rewards=(0.3, -0.3, 0.4), discounts=(0.6, 0.5, 0.7), eta=60.0) -> ModularAgent:
    model = synthetic_model()
    return ModularAgent(model, model.pack(rewards=rewards, discounts=discounts, eta=eta))


def _same(a, b) -> None:
    assert np.array_equal(a.position, b.position)
    assert np.array_equal(a.heading_deg, b.heading_deg)
    assert np.array_equal(a.target_removed_at, b.target_removed_at)
    assert np.array_equal(a.obstacle_removed_at, b.obstacle_removed_at)
    assert (a.subject, a.trial, a.task) == (b.subject, b.trial, b.task)
    assert a.meta.keys() == b.meta.keys()
    for key, value in a.meta.items():
        assert np.array_equal(value, b.meta[key]), key


def _jobs() -> list[WalkJob]:
    """Walks of several agents (two sharing one object), samplings, lengths and limits."""
    shared, reflex, random = _modular(), ReflexAgent(), RandomAgent()
    jobs = []
    for i in range(6):
        scene = generate_scene(100 + i)
        for agent, sampling in ((shared, "softmax"), (reflex, "greedy"), (random, "softmax")):
            steps = 40 + 25 * i  # walks end at different steps: the batch shrinks as they do
            jobs.append(WalkJob(scene, agent, 7 * i + 1, steps, sampling, 0.17 + 0.01 * i))
        jobs.append(WalkJob(scene, _modular(eta=20.0), i, 120, "greedy", 0.19, "own", i, 2))
    return jobs


def test_lockstep_walks_equal_single_walks():
    jobs = _jobs()
    together = walk_many(jobs)
    assert len(together) == len(jobs)
    for job, trial in zip(jobs, together, strict=True):
        alone = walk(
            job.scene,
            job.agent,
            seed=job.seed,
            max_steps=job.max_steps,
            sampling=job.sampling,
            step_length=job.step_length,
            subject=job.subject,
            trial=job.trial,
            task=job.task,
        )
        _same(trial, alone)
    assert len({t.n_samples for t in together}) > 3  # the walks really ended apart


def test_lockstep_does_not_depend_on_the_batch():
    jobs = _jobs()
    forward = walk_many(jobs)
    backward = walk_many(jobs[::-1])[::-1]
    halves = walk_many(jobs[::2]) + walk_many(jobs[1::2])
    reordered = [None] * len(jobs)
    reordered[::2], reordered[1::2] = halves[: len(jobs[::2])], halves[len(jobs[::2]) :]
    for a, b, c in zip(forward, backward, reordered, strict=True):
        _same(a, b)
        _same(a, c)


def test_shared_generator_is_consumed_walk_after_walk():
    """Walks sharing a Generator draw from it in the jobs' order, as a loop of walks would."""
    agent = _modular(eta=15.0)
    scenes = [generate_scene(200 + i) for i in range(4)]

    def jobs(rng_a, rng_b):
        out = []
        for i, scene in enumerate(scenes):
            out.append(WalkJob(scene, agent, rng_a, 60 + 10 * i, "softmax", trial=i))
            out.append(WalkJob(scene, agent, rng_b, 30 + 20 * i, "softmax", trial=10 + i))
        return out

    together = walk_many(jobs(np.random.default_rng(1), np.random.default_rng(2)))
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(2)
    alone = [
        walk(j.scene, agent, seed=j.seed, max_steps=j.max_steps, trial=j.trial)
        for j in jobs(rng_a, rng_b)
    ]
    for a, b in zip(together, alone, strict=True):
        _same(a, b)


def test_simulated_study_walks_as_one_subject_at_a_time():
    """simulate_study walks its subjects in lockstep: subject 1's trials are those of a study
    of subject 1 alone (the seeds of a subject do not depend on the number of subjects)."""
    options = {"reward_jitter": 0.0, "discount_jitter": 0.0, "eta_jitter": 0.0}
    kw = {"tasks": (1, 3), "n_trials": 2, "seed": 3, "subject_options": options}
    both, _ = simulate_study(n_subjects=2, **kw)
    alone, _ = simulate_study(n_subjects=1, **kw)
    first = [t for t in both if t.subject == "1"]
    assert len(first) == len(alone) == 4 and len(both) == 8
    for a, b in zip(first, alone, strict=True):
        _same(a, b)


def test_scenes_of_different_widths_walk_together():
    """With ``k_nearest=None`` each scene has its own number of feature columns."""
    config = NavigationConfig(k_nearest=None)
    reflex = ReflexAgent()
    scenes = [generate_scene(300 + i, n_targets=3 + i, n_obstacles=2 * i) for i in range(5)]
    assert len({len(s.targets) + len(s.obstacles) for s in scenes}) > 1
    jobs = [WalkJob(s, reflex, i, 80, "greedy") for i, s in enumerate(scenes)]
    for job, trial in zip(jobs, walk_many(jobs, config), strict=True):
        _same(
            trial, walk(job.scene, reflex, config, seed=job.seed, max_steps=80, sampling="greedy")
        )


def test_job_checks_sampling():
    with pytest.raises(ValueError, match="sampling"):
        WalkJob(generate_scene(0), RandomAgent(), sampling="argmax")


def test_scenes_with_the_same_width_but_other_modules_walk_together():
    """Two scenes with 3 + 2 and 2 + 3 targets + obstacles have the same number of feature
    columns under ``k_nearest=None`` but other modules per column: they are scored apart
    (one batch of both would be refused by ``decisions_of``)."""
    config = NavigationConfig(k_nearest=None)
    reflex = ReflexAgent()
    scenes = [generate_scene(41, n_targets=3, n_obstacles=2)]
    scenes.append(generate_scene(42, n_targets=2, n_obstacles=3))
    states = [_Walker(WalkJob(s, reflex), config).state() for s in scenes]
    with pytest.raises(ValueError, match="other modules"):
        decisions_of(states)
    jobs = [WalkJob(s, reflex, i, 80, "greedy") for i, s in enumerate(scenes)]
    for job, trial in zip(jobs, walk_many(jobs, config), strict=True):
        _same(
            trial, walk(job.scene, reflex, config, seed=job.seed, max_steps=80, sampling="greedy")
        )


def test_lockstep_and_the_walk_features_do_not_import_simulate():
    """simulate imports lockstep (its walks run there), so lockstep, and the walk features it
    is built on, import nothing from simulate: no import cycle, not even a function-local one."""
    import ast
    import inspect

    from pmirl.navigation import lockstep, walk_features

    for module in (lockstep, walk_features):
        tree = ast.parse(inspect.getsource(module))
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert "pmirl.navigation.simulate" not in imported, module.__name__
        assert "pmirl.navigation.lockstep" not in imported or module is not walk_features
