"""Walking scenes: a path to follow, targets to collect, obstacles to avoid (thesis section 4.2).

A :class:`Scene` is the static layout of one trial: where the targets, obstacles and path
waypoints are, where the walker starts and how it faces, and how close the walker must come to
an object to touch it. :func:`scene_from_trial` takes the scene of a recorded trial;
:func:`generate_scene` draws a new one that imitates the real vr-walking rooms.

What the generator imitates, measured on the 128 real trials (``shared/data/vr-walking``):

- The paths run from one corner of a ``4.9 m x 3.7 m`` central area to the opposite corner in
  three sweeps (N, S and Z shapes, with rounded corners), 22 to 33 waypoints spaced 0.61 m apart
  (2 ft; 5th to 95th percentile 0.43 to 0.65 m), 12 to 20 m long (median 16.3 m). The waypoints
  lie within ``x`` in [-3.05, 2.74] m, ``z`` in [-2.13, 1.98] m; the room is 8.534 m x 7.315 m.
- 12 targets and 12 obstacles lie in ``|x| <= 2.44``, ``|z| <= 1.83`` (8 ft x 6 ft), spread about
  uniformly: their distance to the path has quartiles 0.24 / 0.50 / 0.75 m (targets) and
  0.22 / 0.42 / 0.69 m (obstacles); uniform points over the real paths give 0.20 / 0.40 / 0.66 m.
- The walker starts 0.24 m (median) from the path's first waypoint.
- An object disappears at the first sample at which the walker's recorded position is within
  the contact radius: 0.25 m for targets and 0.22 m for obstacles reproduce the recorded
  disappearances of 96.8% of targets and 98.3% of obstacles, at the exact row for 89% and
  97% (:data:`TARGET_CONTACT_M`, :data:`OBSTACLE_CONTACT_M`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pmirl.data.trial import Trial
from pmirl.navigation.actions import heading_of

ROOM_M = (8.534, 7.315)
"""Size ``(x, z)`` of the vr-walking room in metres, centred on the origin."""
TARGET_CONTACT_M = 0.25
"""Distance at which a target is collected (measured on the real data, module docstring)."""
OBSTACLE_CONTACT_M = 0.22
"""Distance at which an obstacle is hit and disappears (measured on the real data)."""
WAYPOINT_SPACING_M = 0.61
"""Median distance between successive path waypoints in the real data (2 ft)."""
OBJECT_AREA_HALF_M = (2.44, 1.83)
"""Half extents ``(x, z)`` of the area holding the real targets and obstacles (8 ft x 6 ft)."""
PATH_AREA_HALF_M = (2.45, 1.85)
"""Half extents ``(x, z)`` of the corners and sweeps of generated paths."""


def _points(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"scene {name} must have shape [n, 2], got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"scene {name} holds NaN or infinite coordinates")
    return arr


@dataclass(frozen=True, eq=False)
class Scene:
    """The static layout of one walking trial.

    Attributes:
        targets: ``[n_t, 2]`` target positions ``(x, z)`` in metres.
        obstacles: ``[n_o, 2]`` obstacle positions.
        path: ``[P, 2]`` ordered path waypoints; the last one is the end point.
        start: ``[2]`` the walker's start position.
        start_heading_deg: the walker's initial compass heading (0 = +z, 90 = +x).
        room: ``(x, z)`` size of the room, centred on the origin; everything must lie inside.
        target_radius: contact radius of targets (collected when the walker is this close).
        obstacle_radius: contact radius of obstacles (hit and removed when this close).

    Scenes compare by identity (they hold arrays); the arrays are read-only.
    """

    targets: np.ndarray
    obstacles: np.ndarray
    path: np.ndarray
    start: np.ndarray
    start_heading_deg: float = 0.0
    room: tuple[float, float] = ROOM_M
    target_radius: float = TARGET_CONTACT_M
    obstacle_radius: float = OBSTACLE_CONTACT_M

    def __post_init__(self) -> None:
        targets = _points(self.targets, "targets")
        obstacles = _points(self.obstacles, "obstacles")
        path = _points(self.path, "path")
        if path.shape[0] < 2:
            raise ValueError(f"a scene's path needs at least 2 waypoints, got {path.shape[0]}")
        start = np.asarray(self.start, dtype=np.float64).reshape(-1)
        if start.shape != (2,) or not np.isfinite(start).all():
            raise ValueError(f"scene start must be a finite (x, z) point, got {self.start}")
        heading = float(self.start_heading_deg)
        if not np.isfinite(heading):
            raise ValueError(f"scene start heading must be finite, got {self.start_heading_deg}")
        room = (float(self.room[0]), float(self.room[1]))
        if not (room[0] > 0 and room[1] > 0):
            raise ValueError(f"room size must be positive, got {self.room}")
        for name in ("target_radius", "obstacle_radius"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"scene {name} must be >= 0, got {getattr(self, name)}")
        half = np.array(room) / 2
        for name, arr in (
            ("targets", targets),
            ("obstacles", obstacles),
            ("path", path),
            ("start", start[None]),
        ):
            outside = (np.abs(arr) > half).any(axis=1)
            if outside.any():
                raise ValueError(
                    f"scene {name} point {arr[outside][0].tolist()} lies outside the "
                    f"{room[0]} m x {room[1]} m room centred on the origin"
                )
        for name, arr in (
            ("targets", targets),
            ("obstacles", obstacles),
            ("path", path),
            ("start", start),
        ):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "start_heading_deg", heading)
        object.__setattr__(self, "room", room)
        object.__setattr__(self, "target_radius", float(self.target_radius))
        object.__setattr__(self, "obstacle_radius", float(self.obstacle_radius))

    @property
    def end(self) -> np.ndarray:
        """``[2]`` the end point of the path (its last waypoint)."""
        return self.path[-1]

    @property
    def path_length(self) -> float:
        """Length of the path polyline in metres."""
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())


def polyline_segments(polyline) -> tuple[np.ndarray, ...]:
    """A polyline ``[P, 2]`` prepared for :func:`distance_to_segments`: its points, and the
    segments' starts ``[S, 2]``, vectors ``[S, 2]`` and squared lengths ``[S]`` (computed once
    for a walk's many queries)."""
    line = np.asarray(polyline, dtype=np.float64).reshape(-1, 2)
    if line.shape[0] == 1:
        return (line,)
    ab = np.diff(line, axis=0)
    return line, line[:-1], ab, (ab * ab).sum(axis=1)


def distance_to_segments(points, segments: tuple[np.ndarray, ...]) -> np.ndarray:
    """Distance ``[n]`` from each point ``[n, 2]`` to a polyline (its nearest segment),
    prepared by :func:`polyline_segments`."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(segments) == 1:
        return np.linalg.norm(points - segments[0][0], axis=1)
    _, a, ab, length2 = segments
    return segment_distances(points, a, ab, length2).min(axis=1)


def segment_distances(points: np.ndarray, a, ab, length2) -> np.ndarray:
    """``[n, S]`` the distance from each point ``[n, 2]`` to each segment of starts ``a``,
    vectors ``ab`` (``[S, 2]``, or ``[n, S, 2]``: each point its own segments) and squared
    lengths ``length2`` (``[S]`` or ``[n, S]``); the same numbers either way."""
    rel = points[:, None, :] - a
    positive = length2 > 0
    u = np.where(positive, (rel * ab).sum(axis=2) / np.where(positive, length2, 1.0), 0.0)
    closest = a + np.clip(u, 0.0, 1.0)[..., None] * ab
    return np.linalg.norm(points[:, None, :] - closest, axis=2)


def scene_from_trial(trial: Trial, present_only: bool = True) -> Scene:
    """The scene of a recorded trial, for replaying it with a simulated walker.

    Args:
        trial: the trial (as read, after any cut-offs).
        present_only: keep only the objects present at the trial's first sample (a target
            collected before the kept samples is not part of the scene any more).

    The start is the first sample's position and heading (the recorded heading, else the
    direction of the first non-zero step). The room grows, if needed, to hold everything.
    """
    keep_t = trial.targets_present(0) if present_only else np.ones(len(trial.targets), bool)
    keep_o = trial.obstacles_present(0) if present_only else np.ones(len(trial.obstacles), bool)
    path = trial.path
    if trial.end is not None and np.linalg.norm(path[-1] - trial.end) > 1e-9:
        path = np.vstack([path, trial.end])
    if trial.heading_deg is not None:
        heading = float(trial.heading_deg[0])
    else:
        steps = np.diff(trial.position, axis=0)
        moving = np.flatnonzero(np.any(steps != 0, axis=1))
        heading = float(heading_of(steps[moving[0]])) if moving.size else 0.0
    everything = np.vstack([trial.targets, trial.obstacles, path, trial.position])
    room = tuple(np.maximum(np.array(ROOM_M), 2 * np.abs(everything).max(axis=0) + 1e-6))
    return Scene(
        targets=trial.targets[keep_t],
        obstacles=trial.obstacles[keep_o],
        path=path,
        start=trial.position[0],
        start_heading_deg=heading,
        room=room,
    )


# ----- generation ---------------------------------------------------------------------------


def catmull_rom(control: np.ndarray, samples_per_segment: int = 40) -> np.ndarray:
    """A centripetal Catmull-Rom curve through the control points ``[C, 2]``, densely sampled."""
    control = np.asarray(control, dtype=np.float64)
    pts = np.vstack([2 * control[0] - control[1], control, 2 * control[-1] - control[-2]])
    out = [control[:1]]
    for i in range(1, len(pts) - 2):
        p0, p1, p2, p3 = pts[i - 1], pts[i], pts[i + 1], pts[i + 2]
        t0 = 0.0
        t1 = t0 + max(np.linalg.norm(p1 - p0), 1e-9) ** 0.5
        t2 = t1 + max(np.linalg.norm(p2 - p1), 1e-9) ** 0.5
        t3 = t2 + max(np.linalg.norm(p3 - p2), 1e-9) ** 0.5
        t = np.linspace(t1, t2, samples_per_segment + 1)[1:, None]
        a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
        a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
        a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
        b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
        b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
        out.append((t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2)
    return np.vstack(out)


def resample_polyline(line: np.ndarray, n_points: int) -> np.ndarray:
    """``n_points`` points evenly spaced by arc length along a polyline (ends included)."""
    line = np.asarray(line, dtype=np.float64)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    s = np.linspace(0.0, arc[-1], n_points)
    return np.stack([np.interp(s, arc, line[:, 0]), np.interp(s, arc, line[:, 1])], axis=1)


def _segments_cross(path: np.ndarray) -> bool:
    """Whether two non-adjacent segments of the polyline intersect."""
    a, b = path[:-1], path[1:]
    n = a.shape[0]

    def orient(p, q, r):
        return np.sign(
            (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
            - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
        )

    i, j = np.triu_indices(n, k=2)
    o1 = orient(a[i], b[i], a[j])
    o2 = orient(a[i], b[i], b[j])
    o3 = orient(a[j], b[j], a[i])
    o4 = orient(a[j], b[j], b[i])
    return bool(np.any((o1 * o2 < 0) & (o3 * o4 < 0)))


def _sweep_controls(rng: np.random.Generator, half: np.ndarray) -> np.ndarray:
    """Control points of a three-sweep path from one corner of the area to the opposite one."""
    axis = int(rng.integers(2))  # 0: the sweeps run along z (vertical strokes), 1: along x
    flip = rng.choice([-1.0, 1.0], size=2)
    u_half, v_half = (half[0], half[1]) if axis == 0 else (half[1], half[0])
    # Three strokes across v, at positions along u from the start side to the end side.
    u = np.array([u_half, 0.0, -u_half]) + rng.uniform(-0.3, 0.3, 3) * u_half * np.array(
        [0.3, 1.0, 0.3]
    )
    slant = rng.uniform(-0.25, 0.25, size=(3, 2)) * u_half  # strokes need not be straight
    reach = rng.uniform(0.55, 1.0, size=(3, 2)) * v_half
    points = []
    for k in range(3):
        top, bottom = reach[k, 0], -reach[k, 1]
        first, second = (top, bottom) if k % 2 == 0 else (bottom, top)
        points += [(u[k] + slant[k, 0], first), (u[k] + slant[k, 1], second)]
    points = [(float(np.clip(a, -u_half, u_half)), b) for a, b in points]
    # The path starts and ends at the area's corners (or a little inside).
    points[0] = (u_half - rng.uniform(0, 0.1) * u_half, v_half * rng.uniform(0.8, 1.0))
    points[-1] = (-u_half, -v_half * rng.uniform(0.9, 1.0))
    uv = np.asarray(points)
    xz = uv if axis == 0 else uv[:, ::-1]
    return xz * flip


def _draw_path(rng, path_half, limit, waypoints: tuple[int, int], spacing: float, max_tries: int):
    """A path of ``waypoints`` waypoints ``spacing`` apart inside ``limit`` that does not cross
    itself (:func:`generate_scene`), redrawn up to ``max_tries`` times."""
    lo, hi = waypoints
    for _ in range(max_tries):
        curve = catmull_rom(_sweep_controls(rng, path_half))
        length = float(np.linalg.norm(np.diff(curve, axis=0), axis=1).sum())
        count = int(round(length / spacing)) + 1
        if not lo <= count <= hi:
            continue
        path = resample_polyline(curve, count)
        if (np.abs(path) > limit).any() or _segments_cross(path):
            continue
        return path
    raise ValueError(
        f"no path with {lo} to {hi} waypoints {spacing} m apart fits the area "
        f"{tuple(float(v) for v in path_half)} in {max_tries} tries"
    )


def generate_scene(
    seed: int | np.random.Generator,
    room: tuple[float, float] = ROOM_M,
    n_targets: int = 12,
    n_obstacles: int = 12,
    n_waypoints: tuple[int, int] = (20, 35),
    spacing: float = WAYPOINT_SPACING_M,
    object_area: tuple[float, float] = OBJECT_AREA_HALF_M,
    path_area: tuple[float, float] = PATH_AREA_HALF_M,
    min_separation: float = 0.15,
    start_clearance: float = 0.6,
    target_radius: float = TARGET_CONTACT_M,
    obstacle_radius: float = OBSTACLE_CONTACT_M,
    max_tries: int = 1000,
) -> Scene:
    """A random scene like the real vr-walking rooms (module docstring), reproducible by seed.

    The path is a smooth (centripetal Catmull-Rom) curve in three sweeps from one corner of
    ``path_area`` to the opposite corner, with random sweep positions and reach, then resampled
    to waypoints ``spacing`` apart; curves with a waypoint count outside ``n_waypoints``, that
    cross themselves or leave the room (with a 0.5 m margin) are redrawn. Targets and obstacles
    are uniform in ``object_area``, at least ``min_separation`` apart and ``start_clearance``
    from the start. The walker starts up to 0.3 m from the first waypoint, facing along the
    first path segment within +-45 degrees.

    Args:
        seed: an int seed or a numpy Generator.
        room: room size ``(x, z)`` in metres.
        n_targets / n_obstacles: object counts.
        n_waypoints: inclusive range of the number of waypoints.
        spacing: target distance between successive waypoints (real data: 0.61 m).
        object_area: half extents ``(x, z)`` of the area holding the objects.
        path_area: half extents ``(x, z)`` of the path's corners and sweeps.
        min_separation: smallest distance between two objects.
        start_clearance: smallest distance from the start to an object.
        target_radius / obstacle_radius: contact radii of the scene.
        max_tries: redraws allowed before giving up.

    Raises:
        ValueError: impossible settings (an area outside the room, a waypoint range that no
            drawn path meets within ``max_tries``, too many objects for the area).
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    lo, hi = int(n_waypoints[0]), int(n_waypoints[1])
    if not 2 <= lo <= hi:
        raise ValueError(f"n_waypoints must be a range 2 <= lo <= hi, got {n_waypoints}")
    if not spacing > 0:
        raise ValueError(f"spacing must be positive, got {spacing}")
    if n_targets < 0 or n_obstacles < 0:
        raise ValueError(f"object counts must be >= 0, got {n_targets}, {n_obstacles}")
    half_room = np.asarray(room, dtype=np.float64) / 2
    path_half = np.asarray(path_area, dtype=np.float64)
    object_half = np.asarray(object_area, dtype=np.float64)
    if (path_half >= half_room).any() or (object_half >= half_room).any():
        raise ValueError(
            f"path area {tuple(path_area)} and object area {tuple(object_area)} (half extents) "
            f"must lie inside the room {tuple(room)}"
        )
    path = _draw_path(rng, path_half, half_room - 0.5, (lo, hi), spacing, max_tries)
    radius, angle = rng.uniform(0.0, 0.3), rng.uniform(0, 2 * np.pi)
    start = path[0] + radius * np.array([np.sin(angle), np.cos(angle)])
    heading = float(heading_of(path[1] - path[0]) + rng.uniform(-45.0, 45.0)) % 360.0
    objects = _scatter(
        rng, n_targets + n_obstacles, object_half, min_separation, start, start_clearance, max_tries
    )
    return Scene(
        targets=objects[:n_targets],
        obstacles=objects[n_targets:],
        path=path,
        start=start,
        start_heading_deg=heading,
        room=(float(room[0]), float(room[1])),
        target_radius=target_radius,
        obstacle_radius=obstacle_radius,
    )


def _scatter(
    rng: np.random.Generator,
    n: int,
    half: np.ndarray,
    min_separation: float,
    start: np.ndarray,
    clearance: float,
    max_tries: int,
) -> np.ndarray:
    """``n`` uniform points in ``[-half, half]``, ``min_separation`` apart, clear of ``start``."""
    points: list[np.ndarray] = []
    tries = 0
    while len(points) < n:
        tries += 1
        if tries > max_tries * max(n, 1):
            raise ValueError(
                f"cannot place {n} objects {min_separation} m apart in the area of half extents "
                f"{half.tolist()} (start clearance {clearance} m)"
            )
        p = rng.uniform(-half, half)
        if np.linalg.norm(p - start) < clearance:
            continue
        if points and np.linalg.norm(np.asarray(points) - p, axis=1).min() < min_separation:
            continue
        points.append(p)
    return np.asarray(points).reshape(n, 2)


# ----- matching scenes between trials -------------------------------------------------------


def _hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    if a.shape[0] == 0 and b.shape[0] == 0:
        return 0.0
    if a.shape[0] == 0 or b.shape[0] == 0:
        return math.inf
    d = np.hypot(*(a[:, None, :] - b[None, :, :]).transpose(2, 0, 1))
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def same_scene(a: Trial, b: Trial, tolerance_m: float = 0.05) -> bool:
    """Whether two trials walk the same scene: as many path waypoints, each within
    ``tolerance_m``, and every target and obstacle of one within ``tolerance_m`` of one of the
    other's (all objects listed in the trial, collected or not)."""
    if a.path.shape != b.path.shape:
        return False
    if a.path.size and np.hypot(*(a.path - b.path).T).max() > tolerance_m:
        return False
    return (
        _hausdorff(a.targets, b.targets) <= tolerance_m
        and _hausdorff(a.obstacles, b.obstacles) <= tolerance_m
    )


def scene_groups(trials: Sequence[Trial], tolerance_m: float = 0.05) -> list[list[Trial]]:
    """Trials grouped by scene (:func:`same_scene` with a group's first trial), in input order."""
    groups: list[list[Trial]] = []
    for trial in trials:
        for group in groups:
            if same_scene(group[0], trial, tolerance_m):
                group.append(trial)
                break
        else:
            groups.append([trial])
    return groups


def subject_key(subject: str) -> tuple:
    """Sort key of subject ids: numbers in numeric order, then names."""
    return (0, int(subject), "") if subject.isdigit() else (1, 0, subject)


def _order(trials: Sequence[Trial]) -> list[Trial]:
    return sorted(trials, key=lambda t: (subject_key(t.subject), t.trial))


def choose_scene(
    trials: Sequence[Trial], tolerance_m: float = 0.05, pick: str | None = None
) -> tuple[Trial, list[Trial]]:
    """The representative trial of one task and every trial of its scene.

    Without ``pick``: the scene walked by the most subjects (then the most trials, then the
    earliest trial number); its representative is its first trial by subject and trial
    number. With ``pick="subject/trial"``: that trial and the trials of its scene.

    Raises:
        ValueError: ``pick`` names no trial of ``trials``.
    """
    ordered = _order(trials)
    groups = scene_groups(ordered, tolerance_m)
    if pick is not None:
        subject, number = pick.split("/")
        for group in groups:
            for t in group:
                if t.subject == subject and str(t.trial) == number.strip():
                    return t, [t] + [o for o in group if o is not t]
        raise ValueError(f"no trial {pick!r} (subject/trial) among the task's trials")
    best = min(groups, key=lambda g: (-len({t.subject for t in g}), -len(g), g[0].trial))
    return best[0], best
