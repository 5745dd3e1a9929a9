import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pmirl.data.trial import Trial
from pmirl.navigation.actions import ActionSet, heading_of, heading_vector, wrap_deg
from pmirl.navigation.decisions import (
    REASON_BEYOND,
    REASON_FIRST,
    REASON_LAST,
    REASON_NEXT,
    REASON_PREVIOUS,
    NavigationConfig,
    _advance,
    decisions,
    path_arc_length,
    path_points,
    path_progress,
    track_path_progress,
    trial_decisions,
)

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "vr-walking"


def walk(turns_deg, step=0.2, start=(0.0, 0.0), heading0=0.0):
    """Positions of a walk that turns by ``turns_deg[k]`` before step k + 1 (first step at
    ``heading0``)."""
    pos = [np.asarray(start, float)]
    heading = heading0
    pos.append(pos[-1] + step * heading_vector(heading))
    for turn in turns_deg:
        heading += turn
        pos.append(pos[-1] + step * heading_vector(heading))
    return np.array(pos)


def make_trial(
    position,
    targets=(),
    obstacles=(),
    path=((0, 0), (0, 10)),
    removed=None,
    obstacle_removed=None,
    heading=None,
    subject="s1",
    number=1,
    task=4,
):
    position = np.asarray(position, float)
    targets = np.asarray(targets, float).reshape(-1, 2)
    obstacles = np.asarray(obstacles, float).reshape(-1, 2)
    return Trial(
        subject=subject,
        trial=number,
        task=task,
        t=np.arange(len(position)),
        position=position,
        heading_deg=heading,
        targets=targets,
        target_removed_at=np.full(len(targets), -1) if removed is None else removed,
        obstacles=obstacles,
        obstacle_removed_at=(
            np.full(len(obstacles), -1) if obstacle_removed is None else obstacle_removed
        ),
        path=np.asarray(path, float).reshape(-1, 2),
    )


def test_straight_line_is_action_3():
    trial = make_trial(walk([0.0] * 8), targets=[(1, 1)])
    d, report = trial_decisions(trial)
    assert len(d) == trial.n_samples - 2
    assert np.all(d.actions == 3)
    np.testing.assert_allclose(d.observed_turn_deg, 0.0, atol=1e-9)
    np.testing.assert_allclose(d.heading_deg, 0.0, atol=1e-9)
    assert report["excluded"] == {REASON_FIRST: 1, REASON_LAST: 1}
    np.testing.assert_allclose(d.step_length, 0.2)


@pytest.mark.parametrize("turn, action", [(30.0, 4), (-30.0, 2), (60.0, 5), (-90.0, 0)])
def test_constant_turn_sign_convention(turn, action):
    # positive turn = from +z towards +x ("right"), ActionSet angle +30 = index 4
    trial = make_trial(walk([turn] * 6))
    d, _ = trial_decisions(trial)
    assert np.all(d.actions == action)
    np.testing.assert_allclose(d.observed_turn_deg, turn, atol=1e-9)
    assert ActionSet().angles_deg[action] == turn


def test_right_turn_moves_towards_plus_x():
    d, _ = trial_decisions(make_trial(walk([30.0])))  # heading 0 (+z), then turn right
    assert d.actions.tolist() == [4]
    nxt = walk([30.0])[2] - walk([30.0])[1]
    assert nxt[0] > 0  # moved towards +x


def test_zero_length_steps_excluded_and_counted():
    pos = walk([0.0] * 6)
    pos = np.insert(pos, 3, pos[3], axis=0)  # stand still once: rows 3 and 4 identical
    pos = np.insert(pos, 6, pos[6] - [0.0, 0.004], axis=0)  # a 4 mm jitter step
    trial = make_trial(pos)
    d, report = trial_decisions(trial)
    # rows whose next step is short: 3 (zero) and 6 (4 mm); rows whose previous is: 4 and 7
    assert report["excluded"] == {
        REASON_FIRST: 1,
        REASON_LAST: 1,
        REASON_NEXT: 2,
        REASON_PREVIOUS: 2,
    }
    assert report["n_decisions"] + sum(report["excluded"].values()) == trial.n_samples
    assert not np.isin(d.sample, [0, 3, 4, 6, 7, trial.n_samples - 1]).any()
    assert np.all(d.actions == 3)
    # with a tiny min_step_m only the exact zero step is excluded
    _, report = trial_decisions(trial, NavigationConfig(min_step_m=1e-6))
    assert report["excluded"][REASON_NEXT] == 1 and report["excluded"][REASON_PREVIOUS] == 1


def test_features_hand_computed():
    pos = np.array([[0.0, -0.2], [0.0, 0.0], [0.0, 0.2]])
    trial = make_trial(pos, targets=[(0.0, 1.0)], obstacles=[(1.0, 0.0)], path=[(0, 0), (0, 3)])
    config = NavigationConfig(step_length=0.2, path_object="lookahead", lookahead_m=1.0)
    d, _ = trial_decisions(trial, config)
    f = d.features
    assert f.module_names == ("target", "obstacle", "path")
    assert f.module_of.tolist() == [0, 1, 2]
    # one decision at (0, 0), heading 0; actions -90 .. 90: outcomes 0.2 * (sin a, cos a)
    a = np.deg2rad(np.arange(-90, 91, 30))
    out = 0.2 * np.stack([np.sin(a), np.cos(a)], 1)
    target = np.hypot(out[:, 0] - 0.0, out[:, 1] - 1.0)
    obstacle = np.hypot(out[:, 0] - 1.0, out[:, 1] - 0.0)
    path = np.hypot(out[:, 0] - 0.0, out[:, 1] - 1.0)  # lookahead point (0, 1)
    np.testing.assert_allclose(f.distance[0], np.stack([target, obstacle, path], 1))
    assert f.distance[0, 3, 0] == pytest.approx(0.8)  # straight ahead to the target
    assert f.distance[0, 6, 1] == pytest.approx(0.8)  # +90 (right) towards the obstacle
    np.testing.assert_allclose(d.current_distance[0], [1.0, 1.0, 1.0])
    np.testing.assert_allclose(d.path_point[0], [0.0, 1.0])


def loop_features(trial, config):
    """Slow version: per decision, per action, per kept object."""
    d, _ = trial_decisions(trial, config)
    acts = config.actions
    rows = []
    for n, t in enumerate(d.sample):
        p = trial.position[t]
        h = heading_of(p - trial.position[t - 1])
        step = d.step_length[n]
        cols = []
        for objects, present in (
            (trial.targets, trial.targets_present(t)),
            (trial.obstacles, trial.obstacles_present(t)),
        ):
            idx = [i for i in range(len(objects)) if present[i]]
            idx.sort(key=lambda i: np.hypot(*(objects[i] - p)))
            idx = idx[: config.k_nearest]
            for j in range(config.k_nearest):
                cols.append(objects[idx[j]] if j < len(idx) else None)
        cols.append(d.path_point[n])
        dist = np.zeros((acts.n_actions, len(cols)))
        for a, angle in enumerate(acts.angles_deg):
            q = p + step * heading_vector(h + angle)
            for k, obj in enumerate(cols):
                dist[a, k] = 0.0 if obj is None else np.hypot(*(q - obj))
        rows.append(dist)
    return d, np.array(rows)


@pytest.mark.parametrize("k", [1, 2])
def test_features_match_loop(k):
    rng = np.random.default_rng(3)
    pos = walk(rng.uniform(-40, 40, 25), step=0.2)
    steps = rng.uniform(0.1, 0.3, len(pos))
    pos = np.cumsum(np.diff(pos, axis=0, prepend=pos[:1]) * steps[:, None] / 0.2, axis=0)
    targets = rng.uniform(-2, 2, (5, 2))
    obstacles = rng.uniform(-2, 2, (1, 2))  # fewer obstacles than k=2: padded as absent
    removed = np.array([-1, 4, 10, -1, 0])
    trial = make_trial(pos, targets, obstacles, path=rng.uniform(-2, 2, (6, 2)), removed=removed)
    config = NavigationConfig(k_nearest=k)
    d, _ = trial_decisions(trial, config)
    _, slow = loop_features(trial, config)
    np.testing.assert_allclose(d.features.distance, slow, atol=1e-12)
    # presence: targets gone from their removal row on
    n_present = np.array([trial.targets_present(t).sum() for t in d.sample])
    assert np.array_equal(d.features.present[:, :k].sum(1), np.minimum(n_present, k))
    if k == 2:
        assert not d.features.present[:, 3].any()  # the second obstacle column is padding
        # columns ordered nearest first (current distance)
        both = d.features.present[:, 0] & d.features.present[:, 1]
        assert np.all(d.current_distance[both, 0] <= d.current_distance[both, 1])


def test_removed_target_absent_after_removal():
    pos = walk([0.0] * 10)
    near, far = (0.5, 1.0), (-1.0, 1.5)
    trial = make_trial(pos, targets=[near, far], removed=np.array([5, -1]))
    d, _ = trial_decisions(trial)
    before, after = d.sample < 5, d.sample >= 5
    # before removal the nearest target is `near`, afterwards only `far` remains
    np.testing.assert_allclose(
        d.current_distance[before, 0], np.hypot(*(pos[d.sample[before]] - near).T)
    )
    np.testing.assert_allclose(
        d.current_distance[after, 0], np.hypot(*(pos[d.sample[after]] - far).T)
    )
    d_all, _ = trial_decisions(trial, NavigationConfig(k_nearest=None))
    assert d_all.features.present[before, 0].all() and not d_all.features.present[after, 0].any()
    assert d_all.features.present[:, 1].all()


def test_path_definitions_hand_made():
    path = np.array([[0, 0], [0, 1], [0, 2], [1, 2]], float)
    np.testing.assert_allclose(path_arc_length(path), [0, 1, 2, 3])
    points = np.array([[0.1, 0.4], [0.1, 1.7], [0.6, 2.2], [-0.5, -0.5], [3.0, 2.0]])
    progress, dist = path_progress(path, points)
    np.testing.assert_allclose(progress, [0.4, 1.7, 2.6, 0.0, 3.0])
    np.testing.assert_allclose(dist, [0.1, 0.1, 0.2, np.hypot(0.5, 0.5), 2.0])
    np.testing.assert_allclose(
        path_points(path, points, "next_waypoint"),
        [[0, 1], [0, 2], [1, 2], [0, 0], [1, 2]],
    )
    np.testing.assert_allclose(
        path_points(path, points, "lookahead", 1.0),
        [[0, 1.4], [0.7, 2], [1, 2], [0, 1], [1, 2]],
    )
    np.testing.assert_allclose(
        path_points(path, points, "nearest_waypoint"),
        [[0, 0], [0, 2], [1, 2], [0, 0], [1, 2]],
    )
    # a waypoint exactly reached counts as passed
    np.testing.assert_allclose(path_points(path, [[0.0, 1.0]], "next_waypoint"), [[0, 2]])


def loop_advance(cost, free, slope):
    out = np.full(cost.size, np.inf)
    for j in range(cost.size):
        for i in range(j + 1):
            out[j] = min(out[j], cost[i] + slope * max(0, j - i - free))
    return out


@pytest.mark.parametrize("free", [0, 1, 3, 7, 30])
def test_advance_matches_loop(free):
    rng = np.random.default_rng(free)
    cost = rng.uniform(0, 5, 25)
    cost[rng.random(25) < 0.2] = np.inf
    np.testing.assert_allclose(_advance(cost, free, 0.3), loop_advance(cost, free, 0.3))


def test_tracked_progress_ignores_a_crossing():
    # A path that goes up x=0, loops right and comes back down x=0.3, near its first leg.
    path = np.array([[0, 0], [0, 4], [1, 4], [1, 5], [0.3, 5], [0.3, 0.5], [3, 0.5]], float)
    # walk up the first leg 0.2 m to its right: the later leg is nearer (0.1 m)
    positions = np.stack([np.full(20, 0.2), np.linspace(0.4, 3.8, 20)], 1)
    global_progress, _ = path_progress(path, positions)
    assert global_progress.min() > 6.7  # the unconstrained closest point is on the later leg
    progress, dist = track_path_progress(path, positions)
    np.testing.assert_allclose(progress, positions[:, 1], atol=0.02)
    np.testing.assert_allclose(dist, 0.2, atol=0.02)
    assert np.all(np.diff(progress) >= 0)
    # walking down the returning leg: the tracker follows once the walk is there
    down = np.stack([np.full(10, 0.35), np.linspace(4.5, 1.0, 10)], 1)
    up_and_down = np.concatenate(
        [positions, [[0.0, 4.0], [0.5, 4.2], [1.0, 4.5], [0.6, 5.0]], down]
    )
    progress, _ = track_path_progress(path, up_and_down)
    arc = path_arc_length(path)
    assert np.all(np.diff(progress) >= -1e-12)
    np.testing.assert_allclose(progress[-1], arc[5] - 1.0 + 0.5, atol=0.06)


def test_tracked_progress_walk_starting_part_way():
    path = np.array([[0, 0], [0, 10]], float)
    positions = np.stack([np.zeros(8), np.linspace(5.0, 6.4, 8)], 1)
    progress, _ = track_path_progress(path, positions)
    # the jump to 5 m costs 4.5; the walk pays it back within a few samples
    assert np.all(np.abs(progress[4:] - positions[4:, 1]) < 0.03)


def test_recorded_heading_and_first_sample():
    pos = walk([0.0, 30.0, 0.0, 0.0])
    recorded = np.array([0.0, 0.0, 0.0, 0.0, 30.0, 30.0])  # the step t-2 -> t-1
    trial = make_trial(pos, heading=recorded)
    d, report = trial_decisions(trial, NavigationConfig(heading="recorded"))
    assert REASON_FIRST not in report["excluded"]
    assert d.sample.tolist() == [0, 1, 2, 3, 4]
    # relative to the stale heading the 30 degree turn shows up twice
    assert d.actions.tolist() == [3, 3, 4, 4, 3]
    d, _ = trial_decisions(trial)
    assert d.actions.tolist() == [3, 4, 3, 3]
    with pytest.raises(ValueError, match="no recorded heading"):
        trial_decisions(make_trial(pos), NavigationConfig(heading="recorded"))


def test_turn_beyond_action_range():
    trial = make_trial(walk([0.0, 150.0, 0.0, -120.0, 0.0]))
    d, report = trial_decisions(trial)
    assert report["flagged"] == {REASON_BEYOND: 2}
    np.testing.assert_allclose(d.observed_turn_deg, [0, 150, 0, -120, 0], atol=1e-9)
    assert d.actions.tolist() == [3, 6, 3, 0, 3]
    d, report = trial_decisions(trial, NavigationConfig(exclude_beyond_range=True))
    assert report["excluded"][REASON_BEYOND] == 2 and d.actions.tolist() == [3, 3, 3]
    # exactly at the edge (105 degrees) is not beyond
    assert trial_decisions(make_trial(walk([105.0])))[1]["flagged"][REASON_BEYOND] == 0


def test_step_length_settings():
    pos = walk([0.0] * 5)
    pos[3:] += [0.0, 0.1]  # one step of 0.3, the others 0.2
    trial = make_trial(pos)
    d, _ = trial_decisions(trial, NavigationConfig(step_length="observed"))
    np.testing.assert_allclose(d.step_length, d.observed_step_m)
    np.testing.assert_allclose(d.observed_step_m, [0.2, 0.3, 0.2, 0.2, 0.2])
    d, _ = trial_decisions(trial)
    np.testing.assert_allclose(d.step_length, 0.2)
    d, _ = trial_decisions(trial, NavigationConfig(step_length=0.5))
    np.testing.assert_allclose(d.step_length, 0.5)


def test_decisions_concatenate_and_report():
    a = make_trial(walk([0.0] * 6), targets=[(1, 1), (2, 2)], obstacles=[(0, 3)], number=1, task=1)
    b = make_trial(
        walk([10.0] * 9),
        targets=[(1, 0)],
        obstacles=[(0, 1), (1, 2), (3, 3)],
        subject="s2",
        number=7,
        task=3,
    )
    for k in (1, None):
        d, report = decisions([a, b], NavigationConfig(k_nearest=k))
        da, _ = trial_decisions(a, NavigationConfig(k_nearest=k))
        db, _ = trial_decisions(b, NavigationConfig(k_nearest=k))
        assert len(d) == len(da) + len(db) == report["total"]["n_decisions"]
        assert report["total"]["n_samples"] == a.n_samples + b.n_samples
        assert report["total"]["excluded"] == {REASON_FIRST: 2, REASON_LAST: 2}
        assert [r["n_decisions"] for r in report["per_trial"]] == [len(da), len(db)]
        assert d.groups["subject"].tolist() == ["s1"] * len(da) + ["s2"] * len(db)
        assert d.groups["task"].tolist() == [1] * len(da) + [3] * len(db)
        # current distances stay aligned with the (padded) feature columns
        f = d.features
        assert d.current_distance.shape == (len(d), f.n_objects)
        for part, rows in ((da, slice(0, len(da))), (db, slice(len(da), None))):
            for m in range(3):
                src = np.flatnonzero(part.features.module_of == m)
                dst = np.flatnonzero(f.module_of == m)[: src.size]
                np.testing.assert_allclose(
                    d.current_distance[rows][:, dst], part.current_distance[:, src]
                )
                np.testing.assert_allclose(
                    f.distance[rows][:, :, dst], part.features.distance[:, :, src]
                )
    sub = d.subset(d.groups["subject"] == "s2")
    assert len(sub) == len(db) and np.array_equal(sub.sample, db.sample)


def test_config_errors():
    with pytest.raises(ValueError, match="heading"):
        NavigationConfig(heading="head")
    with pytest.raises(ValueError, match="step_length"):
        NavigationConfig(step_length="mean")
    with pytest.raises(ValueError, match="step_length"):
        NavigationConfig(step_length=-1.0)
    with pytest.raises(ValueError, match="path_object"):
        NavigationConfig(path_object="closest")
    with pytest.raises(ValueError, match="k_nearest"):
        NavigationConfig(k_nearest=0)
    with pytest.raises(ValueError, match="module_names"):
        NavigationConfig(module_names=("a", "a", "b"))
    with pytest.raises(ValueError, match="no trials"):
        decisions([])


def test_real_data_one_subject():
    if not DATA.is_dir():
        pytest.skip(f"vr-walking data not found at {DATA} (shared data folder absent)")
    from pmirl.data.io import read_trials

    trials, read_report = read_trials(DATA, format="vr-walking", subjects=[26])
    d, report = decisions(trials)
    total = report["total"]
    assert total["n_trials"] == len(trials) == 32
    assert total["n_samples"] == read_report.n_samples_used
    assert total["n_decisions"] + sum(total["excluded"].values()) == total["n_samples"]
    assert total["excluded"][REASON_FIRST] == total["excluded"][REASON_LAST] == len(trials)
    for r, trial in zip(report["per_trial"], trials, strict=True):
        assert r["n_samples"] == trial.n_samples
        assert r["n_decisions"] + sum(r["excluded"].values()) == r["n_samples"]
    assert len(d) == total["n_decisions"] and set(d.groups["subject"]) == {"26"}
    assert set(d.groups["task"]) == {1, 2, 3, 4}
    # the file's angle is the heading one step older: recorded[t + 1] == displacement heading[t]
    agree = []
    for trial in trials:
        one, _ = trial_decisions(trial)
        nxt = one.sample + 1
        agree.append(np.abs(wrap_deg(trial.heading_deg[nxt] - one.heading_deg)) <= 0.5)
    assert np.concatenate(agree).mean() > 0.9
    # humans mostly walk straight ahead
    assert np.bincount(d.actions, minlength=7).argmax() == 3


def test_decisions_remember_converted_trials(monkeypatch):
    """decisions() converts a trial once per settings; callers get copies of the same numbers."""
    from pmirl.navigation import decisions as module

    a = make_trial(walk([0.0] * 6), targets=[(1, 1), (2, 2)], obstacles=[(0, 3)], number=1)
    b = make_trial(walk([10.0] * 9), targets=[(1, 0)], obstacles=[(0, 1)], number=2)
    calls = []
    original = module.trial_decisions
    monkeypatch.setattr(
        module, "trial_decisions", lambda t, *args: calls.append(t) or original(t, *args)
    )
    first, report = decisions([a, b])
    report["per_trial"][0]["excluded"].clear()  # the caller's copy
    first.features.distance[:] = -1.0
    second, again = decisions([b, a])
    assert calls == [a, b]  # the second call converted nothing
    assert again["per_trial"][1]["excluded"] == {REASON_FIRST: 1, REASON_LAST: 1}
    alone, _ = original(a)
    assert np.array_equal(second.features.distance[len(original(b)[0]) :], alone.features.distance)
    decisions([a], NavigationConfig(k_nearest=2))  # other settings: converted again
    assert calls == [a, b, a]
    c = make_trial(walk([0.0] * 6), targets=[(1, 1), (2, 2)], obstacles=[(0, 3)], number=1)
    decisions([c])  # an equal trial in another object (the same data read again): known
    assert calls == [a, b, a]
    for changed in (
        make_trial(walk([0.0] * 6), targets=[(1, 1), (2, 2)], obstacles=[(0, 3)], number=4),
        make_trial(walk([0.0] * 6), targets=[(1, 1), (2, 2.5)], obstacles=[(0, 3)], number=1),
        dataclasses.replace(a, source="elsewhere.data"),
    ):
        decisions([changed])  # another trial number, scene or source: converted
        assert calls[-1] is changed
    assert len(calls) == 6


def test_decision_memo_follows_the_latest_trial_with_that_content():
    """An entry lives while some trial object with its content does (the same data read
    again keeps it), and goes when the last one is collected."""
    import gc

    from pmirl.navigation.decisions import _Memo

    memo, config = _Memo(), NavigationConfig()
    a = make_trial(walk([0.0] * 8), targets=[(1, 1)], number=1)
    memo.decisions([a], config)
    again = dataclasses.replace(a)  # equal, another object
    assert memo._get(again, config) is not None  # now follows `again`
    del a
    gc.collect()
    b, c = (make_trial(walk([0.0] * 8), number=n) for n in (2, 3))
    memo.decisions([b], config)  # purges the dead
    assert memo._get(again, config) is not None and len(memo._entries) == 2
    del again
    gc.collect()
    memo.decisions([c], config)
    assert len(memo._entries) == 2  # the entry of the collected content is gone
    assert memo._get(b, config) is not None and memo._get(c, config) is not None


def test_decision_memo_is_bounded_and_forgets_collected_trials():
    import gc

    from pmirl.navigation.decisions import _Memo

    memo = _Memo(max_decisions=10)
    config = NavigationConfig()
    trials = [make_trial(walk([0.0] * 8), targets=[(1, 1)], number=i) for i in range(3)]
    out = memo.decisions(trials, config)
    assert [len(o[0]) for o in out] == [8, 8, 8]
    assert len(memo._entries) == 1 and memo._held == 8  # 24 decisions > 10: two dropped
    assert memo._get(trials[2], config) is out[2] and memo._get(trials[0], config) is None
    memo = _Memo(max_decisions=100)
    out = memo.decisions(trials, config)
    assert len(memo._entries) == 3 and memo._held == 24
    del trials[2], out
    gc.collect()
    memo.decisions([make_trial(walk([0.0] * 8), number=9)], config)  # purges the collected one
    assert len(memo._entries) == 3 and memo._held == 24
    assert all(memo._get(t, config) is not None for t in trials)


def test_the_memo_key_reads_every_field_the_decisions_can():
    """A trial's content key covers all its fields but ``meta`` (which the decisions do not
    read): a field added to Trial must be added to ARRAY_FIELDS (or to the identity)."""
    from pmirl.data.trial import ARRAY_FIELDS
    from pmirl.navigation.decisions import content_key

    named = {"subject", "trial", "task", "source", "meta"}
    assert {f.name for f in dataclasses.fields(Trial)} == named | set(ARRAY_FIELDS)
    a = make_trial(walk([0.0] * 6), targets=[(1, 1)], number=1)
    assert content_key(a) == content_key(dataclasses.replace(a, meta={"x": 1}))
    moved = a.position.copy()
    moved[-1, 0] += 1e-12
    assert content_key(a) != content_key(dataclasses.replace(a, position=moved))
