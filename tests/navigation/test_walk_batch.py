"""The array engine of the walks (pmirl.navigation.walk_batch) against one walk at a time.

``walk_many`` advances all walks as rows of arrays; ``walk_each`` steps each walk's own
environment and feature tracker. Every walk must be the same, bit for bit, whatever the
settings, scenes, agents and batch; the element-wise pieces equal the NumPy and one-walk
functions they stand for.
"""

from __future__ import annotations

import numpy as np
import pytest

from pmirl.navigation.agents import ModularAgent, RandomAgent, ReflexAgent
from pmirl.navigation.decisions import NavigationConfig, _advance, _advance_rows
from pmirl.navigation.lockstep import WalkJob, recorded_heading, walk_each, walk_many
from pmirl.navigation.scenes import Scene, generate_scene
from pmirl.navigation.simulate import synthetic_model
from pmirl.navigation.walk_batch import PolicyError, _interp, sample_actions


def _modular(eta=40.0, rewards=(0.4, -0.3, 0.3)) -> ModularAgent:
    model = synthetic_model()
    return ModularAgent(model, model.pack(rewards=rewards, discounts=(0.6, 0.5, 0.7), eta=eta))


def _same(a, b) -> None:
    assert np.array_equal(a.position, b.position)
    assert np.array_equal(a.heading_deg, b.heading_deg)
    assert np.array_equal(a.target_removed_at, b.target_removed_at)
    assert np.array_equal(a.obstacle_removed_at, b.obstacle_removed_at)
    assert (a.subject, a.trial, a.task, a.source) == (b.subject, b.trial, b.task, b.source)
    assert a.meta.keys() == b.meta.keys()
    for key, value in a.meta.items():
        assert np.array_equal(value, b.meta[key]), key


def _scenes() -> list[Scene]:
    """Scenes of other sizes: more and fewer objects, none at all, one touching the start, a
    small room the walkers run into."""
    scenes = [generate_scene(500 + i, n_targets=4 + 3 * i, n_obstacles=9 - 2 * i) for i in range(4)]
    scenes.append(generate_scene(510, n_targets=0, n_obstacles=0))
    base = generate_scene(511)
    touching = np.vstack([base.targets[:-1], base.start + [0.05, 0.0]])
    scenes.append(
        Scene(touching, base.obstacles, base.path, base.start, base.start_heading_deg, base.room)
    )
    return scenes


def _jobs(shared_rng: bool = False) -> list[WalkJob]:
    agents = [
        (_modular(), "softmax"),
        (_modular(eta=5.0), "softmax"),
        (_modular(), "greedy"),
        (ReflexAgent(), "greedy"),
        (RandomAgent(), "softmax"),
    ]
    rng = np.random.default_rng(9) if shared_rng else None
    jobs = []
    for i, scene in enumerate(_scenes()):
        for j, (agent, sampling) in enumerate(agents):
            seed = rng if rng is not None else 100 * i + j
            options = {"path_radius": 0.5, "end_reward": 3.0} if j == 1 else None
            jobs.append(
                WalkJob(
                    scene,
                    agent,
                    seed,
                    30 + 37 * j + 11 * i,
                    sampling,
                    0.15 + 0.02 * j,
                    f"s{i}",
                    j,
                    i % 4 + 1,
                    options,
                )
            )
    return jobs


CONFIGS = [
    NavigationConfig(),
    NavigationConfig(k_nearest=2, path_object="next_waypoint"),
    NavigationConfig(k_nearest=None, path_object="nearest_waypoint", step_length=0.2),
    NavigationConfig(k_nearest=3, lookahead_m=0.4, progress_free_advance_m=0.3),
]


@pytest.mark.parametrize("config", CONFIGS, ids=["default", "k2-next", "all-nearest", "k3"])
def test_array_engine_equals_one_walk_at_a_time(config):
    jobs = _jobs()
    many, each = walk_many(jobs, config), walk_each(jobs, config)
    for a, b in zip(many, each, strict=True):
        _same(a, b)
    if config != CONFIGS[0]:
        return
    # the walks are varied: some reach the end, some stop at the limit, some hit the wall
    assert {t.meta["reached_end"] for t in many} == {True, False}
    assert any(t.meta["steps_clamped_at_wall"] for t in many)
    assert any(t.meta["targets_collected"] for t in many)
    assert any((t.target_removed_at == 1).any() for t in many)  # taken by the first step


def test_array_engine_with_a_shared_generator():
    jobs = _jobs(shared_rng=True)
    each = walk_each(_jobs(shared_rng=True), NavigationConfig())
    for a, b in zip(walk_many(jobs, NavigationConfig()), each, strict=True):
        _same(a, b)


def test_walkers_that_ignore_the_state_walk_without_tracking(monkeypatch):
    """The random walkers (alone on their generators) walk in a batch of their own that does
    not track the progress along the path; a random walker sharing a generator with others
    stays with them. The walks are those of the reference either way."""
    from pmirl.navigation import lockstep

    batches = []
    original = lockstep._Rows

    def recorded(jobs, config, members=None, track=True):
        rows = original(jobs, config, members, track)
        batches.append((track, sorted(members), [t._grid is None for t in rows.trackers.values()]))
        return rows

    monkeypatch.setattr(lockstep, "_Rows", recorded)
    jobs = _jobs()
    for a, b in zip(walk_many(jobs), walk_each(jobs), strict=True):
        _same(a, b)
    random = sorted(i for i, j in enumerate(jobs) if isinstance(j.agent, RandomAgent))
    assert [(track, members) for track, members, _ in batches] == [
        (True, sorted(set(range(len(jobs))) - set(random))),
        (False, random),
    ]
    assert all(batches[1][2]) and not any(batches[0][2])  # no grid: nothing tracked
    batches.clear()
    walk_many(_jobs(shared_rng=True))
    assert [track for track, *_ in batches] == [True]


def test_array_engine_does_not_depend_on_the_batch():
    jobs = _jobs()
    alone = [walk_many([j])[0] for j in jobs[::7]]
    for a, b in zip(walk_many(jobs)[::7], alone, strict=True):
        _same(a, b)


def test_no_jobs():
    assert walk_many([]) == [] == walk_each([])


def test_sample_actions_is_generator_choice():
    rng = np.random.default_rng(0)
    policy = rng.random((400, 7)) ** 3
    policy[::5, 2] = 0.0
    policy[3] = [0, 0, 1, 0, 0, 0, 0]
    seeds = range(400)
    drawn = sample_actions(policy, [np.random.default_rng(s) for s in seeds])
    expected = []
    for row, s in zip(policy, seeds, strict=True):
        p = row / row.sum()
        expected.append(np.random.default_rng(s).choice(p.size, p=p))
    assert np.array_equal(drawn, expected)
    with pytest.raises(PolicyError, match="not a distribution") as error:
        sample_actions(np.array([[0.5, 0.5], [np.nan, 1.0]]), [rng, rng])
    assert error.value.row == 1
    with pytest.raises(ValueError, match="not a distribution"):
        sample_actions(np.array([[-0.5, 1.5]]), [rng])


class _Broken(RandomAgent):
    """A random agent whose policy turns NaN from sample 3 of its walks on."""

    def policy(self, data):
        p = super().policy(data)
        p[np.asarray(data.sample) >= 3] = np.nan
        return p


def test_a_broken_policy_names_the_walk():
    scene = generate_scene(7)
    jobs = [WalkJob(scene, RandomAgent(), 1, 20), WalkJob(scene, _Broken(), 2, 20, trial=5)]
    with pytest.raises(ValueError, match="trial 5, task 0 at sample 3: the agent's policy"):
        walk_many(jobs)


def test_interp_rows_is_numpy_interp():
    rng = np.random.default_rng(1)
    for _ in range(50):
        n = int(rng.integers(2, 9))
        xp = np.cumsum(rng.choice([0.0, 0.3, 1.0], size=n))  # with repeated values
        fp = rng.normal(size=n)
        x = np.concatenate([rng.uniform(-1, xp[-1] + 1, size=20), xp])
        width = n + 3
        xp_pad = np.full((x.size, width), np.inf)
        xp_pad[:, :n] = xp
        fp_pad = np.full((x.size, width), np.inf)
        fp_pad[:, :n] = fp
        got = _interp(x, xp_pad, fp_pad, np.full(x.size, n - 1))
        assert np.array_equal(got, [np.interp(v, xp, fp) for v in x])


def test_advance_rows_is_advance_row_by_row():
    rng = np.random.default_rng(2)
    for free in (0, 1, 4, 25):
        sizes = rng.integers(1, 60, size=6)
        width = int(sizes.max()) + 5
        slopes = rng.uniform(0.0, 0.1, size=6)
        cost = np.full((6, width), np.inf)
        rows = [rng.exponential(size=g) for g in sizes]
        for i, row in enumerate(rows):
            cost[i, : row.size] = row
        ramp = slopes[:, None] * np.arange(width)
        out = _advance_rows(cost, free, ramp)
        for i, row in enumerate(rows):
            assert np.array_equal(out[i, : row.size], _advance(row, free, slopes[i]))


def _recorded_heading_loop(position, start_heading_deg):
    """The file's heading, one sample at a time (the definition)."""
    from pmirl.navigation.actions import heading_of

    heading = np.full(position.shape[0], float(np.mod(start_heading_deg, 360.0)))
    for t in range(2, position.shape[0]):
        step = position[t - 1] - position[t - 2]
        heading[t] = float(heading_of(step)) if np.any(step) else heading[t - 1]
    return heading


def test_recorded_heading_equals_its_loop():
    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 3, 40):
        position = np.cumsum(rng.normal(size=(n, 2)) * (rng.random((n, 1)) > 0.3), axis=0)
        assert np.array_equal(
            recorded_heading(position, -30.0), _recorded_heading_loop(position, -30.0)
        )


@pytest.mark.parametrize("config", CONFIGS, ids=["default", "k2-next", "all-nearest", "k3"])
def test_rows_track_what_each_walk_tracks(config):
    """Step by step, each row's progress and state equal its own environment's and feature
    tracker's (:class:`NavigationEnv`, :class:`WalkFeatures`) under the same actions."""
    from pmirl.navigation.env import NavigationEnv
    from pmirl.navigation.walk_batch import WalkBatch
    from pmirl.navigation.walk_features import WalkFeatures

    scenes = _scenes()
    trackers = [WalkFeatures(s, config, 0.19) for s in scenes]
    envs = [NavigationEnv(s, action_set=config.actions, max_steps=400) for s in scenes]
    for env in envs:
        env.reset()
    batch = WalkBatch(config, [WalkFeatures(s, config, 0.19) for s in scenes])
    batch.load([None] * len(scenes), envs, [WalkFeatures(s, config, 0.19) for s in scenes])
    for tracker, env in zip(trackers, envs, strict=True):
        tracker.append(env.position)
    rng = np.random.default_rng(4)
    for _ in range(60):
        state = batch.state_arrays()
        for r, (tracker, env) in enumerate(zip(trackers, envs, strict=True)):
            one = tracker.state(env.heading_deg, env.target_removed_at, env.obstacle_removed_at)
            assert batch.progress[r] == tracker.progress
            assert state["heading"][r] == one.heading_deg
            assert np.array_equal(state["path"][r, 0], one.objects[-1])
            k = config.k_nearest or len(scenes[r].targets)
            assert np.array_equal(state["targets"][1][r, :k], one.present[:k])
        actions = rng.integers(0, config.actions.n_actions, size=len(scenes))
        outcome = batch.advance(actions)
        for r, (tracker, env) in enumerate(zip(trackers, envs, strict=True)):
            reward, terminated, _, info = env.advance(int(actions[r]))
            tracker.append(env.position)
            assert outcome["reward"][r] == reward and outcome["terminated"][r] == terminated
            assert outcome["clamped"][r] == info["clamped"]
            assert np.array_equal(batch.position[r], env.position)
        if outcome["terminated"].any():
            break


def test_progress_of_many_walks_is_progress_of_each():
    """:func:`track_path_progress_many` gives each walk's :func:`track_path_progress`, bit for
    bit: paths of other lengths and grids, walks of other lengths, empty walks, a path of no
    length, other settings."""
    from pmirl.navigation.decisions import track_path_progress, track_path_progress_many

    rng = np.random.default_rng(5)
    paths, walks = [], []
    for i in range(12):
        path = np.cumsum(rng.normal(size=(int(rng.integers(2, 30)), 2)) * 0.4, axis=0)
        paths.append(path)
        n = 0 if i == 3 else int(rng.integers(1, 120))
        walks.append(path[0] + np.cumsum(rng.normal(size=(n, 2)) * 0.2, axis=0))
    paths.append(np.zeros((3, 2)))  # no length
    walks.append(rng.normal(size=(5, 2)))
    for settings in ({}, {"free_advance_m": 0.13, "jump_penalty": 3.0, "resolution_m": 0.05}):
        many = track_path_progress_many(paths, walks, **settings)
        for path, walk, progress in zip(paths, walks, many, strict=True):
            assert np.array_equal(progress, track_path_progress(path, walk, **settings)[0])
    with pytest.raises(ValueError, match="paths for"):
        track_path_progress_many(paths[:2], walks[:3])
