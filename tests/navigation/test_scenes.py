"""Tests for walking scenes (pmirl.navigation.scenes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _navigation_synth import hand_made_trial

from pmirl.data.trial import Trial
from pmirl.navigation.scenes import (
    OBJECT_AREA_HALF_M,
    ROOM_M,
    Scene,
    catmull_rom,
    choose_scene,
    distance_to_segments,
    generate_scene,
    polyline_segments,
    resample_polyline,
    same_scene,
    scene_from_trial,
    scene_groups,
)

REAL_DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "vr-walking"


def distance_to_polyline(points, polyline) -> np.ndarray:
    """Distance from each point to the polyline, as the environment computes it (its
    segments prepared once by ``polyline_segments``)."""
    return distance_to_segments(points, polyline_segments(polyline))


def _slow_distance(point, line) -> float:
    """Distance to a polyline by dense sampling of each segment (obviously correct)."""
    u = np.linspace(0.0, 1.0, 20001)[:, None]
    best = np.inf
    for a, b in zip(line[:-1], line[1:], strict=True):
        pts = a + u * (b - a)
        best = min(best, float(np.hypot(*(pts - point).T).min()))
    return best


def test_distance_to_polyline_matches_dense_sampling():
    rng = np.random.default_rng(0)
    line = rng.uniform(-2, 2, (6, 2))
    points = rng.uniform(-3, 3, (20, 2))
    fast = distance_to_polyline(points, line)
    slow = np.array([_slow_distance(p, line) for p in points])
    np.testing.assert_allclose(fast, slow, atol=1e-3)


def test_distance_to_polyline_closed_forms():
    line = np.array([[0.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(
        distance_to_polyline([[1.0, 1.0], [-3.0, 4.0], [2.0, -0.5]], line), [1.0, 5.0, 0.5]
    )


def test_generate_scene_is_reproducible_and_seed_dependent():
    a, b, c = generate_scene(3), generate_scene(3), generate_scene(4)
    for name in ("targets", "obstacles", "path", "start"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.start_heading_deg == b.start_heading_deg
    assert not np.array_equal(a.path, c.path) or not np.array_equal(a.targets, c.targets)


@pytest.mark.parametrize("seed", range(12))
def test_generated_scenes_are_valid(seed):
    scene = generate_scene(seed)
    half = np.array(ROOM_M) / 2
    assert scene.targets.shape == (12, 2) and scene.obstacles.shape == (12, 2)
    for arr in (scene.targets, scene.obstacles, scene.path, scene.start[None]):
        assert (np.abs(arr) < half).all()
    objects = np.vstack([scene.targets, scene.obstacles])
    assert (np.abs(objects) <= np.array(OBJECT_AREA_HALF_M) + 1e-12).all()
    gaps = np.hypot(*(objects[:, None] - objects[None]).transpose(2, 0, 1))
    gaps[np.diag_indices(len(objects))] = np.inf
    assert gaps.min() >= 0.15
    assert np.hypot(*(objects - scene.start).T).min() >= 0.6
    assert 20 <= len(scene.path) <= 35
    spacing = np.hypot(*np.diff(scene.path, axis=0).T)
    np.testing.assert_allclose(spacing, spacing.mean(), rtol=0.15)  # near-uniform spacing
    assert 0.45 < spacing.mean() < 0.75
    assert np.hypot(*(scene.start - scene.path[0])) <= 0.3 + 1e-12
    np.testing.assert_array_equal(scene.end, scene.path[-1])
    # the path runs between opposite corners of the central area
    assert np.all(np.sign(scene.path[0]) == -np.sign(scene.path[-1]))
    assert np.hypot(*(scene.path[0] - scene.path[-1])) > 4.0


def test_generated_scene_statistics_resemble_the_real_rooms():
    scenes = [generate_scene(s) for s in range(40)]
    counts = np.array([len(s.path) for s in scenes])
    assert 22 <= np.median(counts) <= 30  # real: 22 to 33, median 28
    lengths = np.array([s.path_length for s in scenes])
    assert 12.0 <= np.median(lengths) <= 19.0  # real median 16.3 m
    d = np.concatenate([distance_to_polyline(s.targets, s.path) for s in scenes])
    q1, q2, q3 = np.percentile(d, [25, 50, 75])  # real targets: 0.24 / 0.50 / 0.75 m
    assert 0.12 < q1 < 0.35 and 0.3 < q2 < 0.65 and 0.5 < q3 < 0.95


def test_generate_scene_options_and_errors():
    scene = generate_scene(0, n_targets=3, n_obstacles=0, target_radius=0.4)
    assert scene.targets.shape == (3, 2) and scene.obstacles.shape == (0, 2)
    assert scene.target_radius == 0.4
    with pytest.raises(ValueError, match="n_waypoints"):
        generate_scene(0, n_waypoints=(10, 5))
    with pytest.raises(ValueError, match="no path"):
        generate_scene(0, n_waypoints=(80, 90), max_tries=20)
    with pytest.raises(ValueError, match="inside the room"):
        generate_scene(0, room=(4.0, 4.0))
    with pytest.raises(ValueError, match="cannot place"):
        generate_scene(0, n_targets=400, min_separation=0.5, max_tries=5)


def test_scene_validation():
    path = [[0.0, 0.0], [1.0, 0.0]]
    with pytest.raises(ValueError, match="outside"):
        Scene(targets=[[9.0, 0.0]], obstacles=[], path=path, start=[0, 0])
    with pytest.raises(ValueError, match="at least 2 waypoints"):
        Scene(targets=[], obstacles=[], path=[[0.0, 0.0]], start=[0, 0])
    with pytest.raises(ValueError, match=r"shape \[n, 2\]"):
        Scene(targets=[1.0, 2.0, 3.0], obstacles=[], path=path, start=[0, 0])
    with pytest.raises(ValueError, match="NaN"):
        Scene(targets=[[np.nan, 0.0]], obstacles=[], path=path, start=[0, 0])
    scene = Scene(targets=[], obstacles=[], path=path, start=[0, 0])
    with pytest.raises(ValueError):
        scene.path[0, 0] = 5.0  # read-only


def test_catmull_rom_passes_through_controls_and_resampling_is_even():
    control = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [3.0, 1.0]])
    curve = catmull_rom(control, samples_per_segment=50)
    for c in control:
        assert np.hypot(*(curve - c).T).min() < 1e-9
    even = resample_polyline(curve, 30)
    steps = np.hypot(*np.diff(even, axis=0).T)
    np.testing.assert_allclose(steps, steps.mean(), rtol=0.05)
    np.testing.assert_allclose(even[[0, -1]], control[[0, -1]])


def test_scene_from_trial_keeps_present_objects_and_start():
    trial = Trial(
        subject="1",
        trial=1,
        task=4,
        t=np.arange(3),
        position=[[0.0, 0.0], [0.0, 0.2], [0.0, 0.4]],
        heading_deg=[10.0, 0.0, 0.0],
        targets=[[1.0, 1.0], [0.0, 0.3]],
        target_removed_at=[-1, 0],
        obstacles=[[-1.0, 1.0]],
        obstacle_removed_at=[2],
        path=[[0.0, 0.0], [0.0, 2.0]],
        end=[0.0, 2.0],
    )
    scene = scene_from_trial(trial)
    np.testing.assert_array_equal(scene.targets, [[1.0, 1.0]])
    np.testing.assert_array_equal(scene.obstacles, [[-1.0, 1.0]])
    np.testing.assert_array_equal(scene.start, [0.0, 0.0])
    assert scene.start_heading_deg == 10.0
    assert len(scene_from_trial(trial, present_only=False).targets) == 2


def test_scene_from_real_trials():
    if not REAL_DATA.is_dir():
        pytest.skip(f"real vr-walking data not found at {REAL_DATA}")
    from pmirl.data.vr_walking import read_vr_walking

    trials, _ = read_vr_walking(REAL_DATA, subjects=[26], tasks=[4])
    for trial in trials:
        scene = scene_from_trial(trial)
        np.testing.assert_array_equal(scene.end, trial.end)
        assert len(scene.targets) == int(trial.targets_present(0).sum())


# ----- matching scenes ---------------------------------------------------------------------


def test_same_scene_and_grouping():
    base = hand_made_trial([[0, 0], [1, 1]], [-1, -1], [[2, 0]], [-1], subject="1", trial=5)
    jitter = hand_made_trial(
        [[0.01, 0], [1, 1.02]], [3, -1], [[2, 0.01]], [-1], subject="2", trial=5
    )
    moved = hand_made_trial([[0, 0], [1, 1.5]], [-1, -1], [[2, 0]], [-1], subject="3", trial=5)
    other_path = hand_made_trial(
        [[0, 0], [1, 1]],
        [-1, -1],
        [[2, 0]],
        [-1],
        subject="4",
        trial=6,
        path=[[1.0, -2.0], [1.0, 2.0]],
    )
    assert same_scene(base, jitter, 0.05)
    assert not same_scene(base, jitter, 0.01)
    assert not same_scene(base, moved)
    assert not same_scene(base, other_path)
    groups = scene_groups([base, moved, jitter, other_path])
    assert [[(t.subject, t.trial) for t in g] for g in groups] == [
        [("1", 5), ("2", 5)],
        [("3", 5)],
        [("4", 6)],
    ]
    shown, humans = choose_scene([moved, other_path, jitter, base])
    assert (shown.subject, shown.trial) == ("1", 5)
    assert {t.subject for t in humans} == {"1", "2"}
    shown, humans = choose_scene([moved, other_path, jitter, base], pick="4/6")
    assert (shown.subject, [t.subject for t in humans]) == ("4", ["4"])
    with pytest.raises(ValueError, match="no trial"):
        choose_scene([base], pick="9/9")
