"""The navigation domain of thesis section 4.2: walking trajectories -> decisions and features.

A trial (:class:`pmirl.data.trial.Trial`) is a sequence of floor positions ``p_0 .. p_{T-1}``
in a scene of targets, obstacles and a path. Each usable sample ``t`` becomes one decision:

- **state**: the position ``p_t`` and the heading ``h_t``. With ``heading="displacement"`` (the
  default) ``h_t`` is the direction of the previous displacement ``p_t - p_{t-1}``; with
  ``heading="recorded"`` it is the file's angle (in the vr-walking data, the direction of
  ``p_{t-1} - p_{t-2}``: one step older).
- **action**: the observed movement direction ``p_{t+1} - p_t`` relative to ``h_t``, the
  *observed turn*, mapped to the nearest of the egocentric actions
  (:class:`pmirl.navigation.actions.ActionSet`, default -90..+90 degrees by 30; positive = towards
  +x from +z, "right"; index 3 = straight ahead).
- **features**: for every action ``a`` and module instance ``k``, the distance from the
  position action ``a`` leads to (:meth:`ActionSet.outcomes`, one step of the configured length
  from ``p_t``) to object ``k`` (thesis eq. 2.2 evaluates each module's Q at that distance).

Module instances: the ``k_nearest`` targets and obstacles nearest to the *current* position
``p_t`` (the thesis's state is the distance and angle to the nearest instance of each module,
section 4.1.1), and one path object, a point chosen by ``path_object``:

- ``"lookahead"`` (default): the point ``lookahead_m`` further along the path than the
  walker's progress along it (clamped at the path's end);
- ``"next_waypoint"``: the first waypoint beyond the walker's progress (the thesis's "next
  waypoint");
- ``"nearest_waypoint"``: the waypoint nearest to ``p_t``.

The progress is the arc length of the walker's position along the path, tracked causally so that
it does not jump to a later leg of the path that passes nearby (:func:`track_path_progress`).

Samples without a direction are excluded and counted (nothing is dropped silently): the first
sample (no previous step, with the displacement heading), the last sample (no next step), and
samples whose previous or next step is shorter than ``min_step_m`` (standing still: the 1 mm
rounding of the positions makes the direction of a millimetre step noise). Turns beyond the
action range (``|turn| > max_turn + half the action spacing``) are mapped to the extreme action
and counted; ``exclude_beyond_range=True`` drops them instead.
"""

from __future__ import annotations

import copy
import hashlib
import threading
import weakref
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import minimum_filter1d

from pmirl.data.trial import ARRAY_FIELDS, Trial
from pmirl.features import Demonstrations, Features, concatenate
from pmirl.navigation.actions import ActionSet, heading_of, wrap_deg

HEADING_SOURCES = ("displacement", "recorded")
STEP_LENGTHS = ("median", "observed")
PATH_OBJECTS = ("next_waypoint", "lookahead", "nearest_waypoint")

REASON_FIRST = "first sample: no previous step to give a heading"
REASON_LAST = "last sample: no next step to give an action"
REASON_PREVIOUS = "previous step shorter than min_step_m (standing still: no heading)"
REASON_NEXT = "next step shorter than min_step_m (standing still: no movement direction)"
REASON_BEYOND = "turn beyond action range"


@dataclass(frozen=True)
class NavigationConfig:
    """How trajectories become decisions and features (module docstring).

    Args:
        actions: the egocentric action set (default 7 actions, -90..+90 by 30 degrees).
        heading: ``"displacement"`` (direction of ``p_t - p_{t-1}``) or ``"recorded"`` (the
            trial's ``heading_deg``).
        step_length: length of the step each action takes in the features: ``"median"`` (the
            median of the trial's steps of at least ``min_step_m``; default), ``"observed"``
            (the decision's own step ``|p_{t+1} - p_t|``) or a fixed length in metres.
        path_object: ``"next_waypoint"``, ``"lookahead"`` (default) or ``"nearest_waypoint"``.
        lookahead_m: arc length ahead along the path for ``"lookahead"``, metres.
        k_nearest: targets and obstacles kept per decision, nearest to the current position
            first; None keeps every object of the trial (then the model's ``objects`` setting
            decides how they combine).
        module_names: the names of the (target, obstacle, path) modules in the features.
        min_step_m: steps shorter than this have no direction (default 1 cm: ten times the
            1 mm rounding, so the direction error is below asin(1.5 mm / 1 cm) = 8.6 degrees,
            well within half an action's 15 degrees).
        exclude_beyond_range: drop turns beyond the action range instead of mapping them to
            the extreme action.
        progress_free_advance_m, progress_jump_penalty: how the progress along the path
            (for ``"next_waypoint"`` and ``"lookahead"``) is tracked: free forward advance per
            sample and the cost per metre beyond it (:func:`track_path_progress`).
    """

    actions: ActionSet = field(default_factory=ActionSet)
    heading: str = "displacement"
    step_length: str | float = "median"
    path_object: str = "lookahead"
    lookahead_m: float = 1.0
    k_nearest: int | None = 1
    module_names: tuple[str, str, str] = ("target", "obstacle", "path")
    min_step_m: float = 0.01
    exclude_beyond_range: bool = False
    progress_free_advance_m: float = 0.5
    progress_jump_penalty: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.actions, ActionSet):
            raise ValueError(f"actions must be an ActionSet, got {type(self.actions).__name__}")
        if self.heading not in HEADING_SOURCES:
            raise ValueError(f"heading must be one of {HEADING_SOURCES}, got {self.heading!r}")
        if isinstance(self.step_length, str):
            if self.step_length not in STEP_LENGTHS:
                raise ValueError(
                    f"step_length must be one of {STEP_LENGTHS} or a length in metres, "
                    f"got {self.step_length!r}"
                )
        elif not (np.isfinite(self.step_length) and self.step_length > 0):
            raise ValueError(f"a fixed step_length must be positive, got {self.step_length}")
        if self.path_object not in PATH_OBJECTS:
            raise ValueError(f"path_object must be one of {PATH_OBJECTS}, got {self.path_object!r}")
        if not (np.isfinite(self.lookahead_m) and self.lookahead_m >= 0):
            raise ValueError(f"lookahead_m must be >= 0, got {self.lookahead_m}")
        if self.k_nearest is not None and int(self.k_nearest) < 1:
            raise ValueError(f"k_nearest must be >= 1 or None, got {self.k_nearest}")
        names = tuple(self.module_names)
        if len(names) != 3 or len(set(names)) != 3 or not all(names):
            raise ValueError(
                f"module_names must be 3 distinct names (target, obstacle, path), got {names}"
            )
        if not (self.progress_free_advance_m >= 0 and self.progress_jump_penalty >= 0):
            raise ValueError(
                "progress_free_advance_m and progress_jump_penalty must be >= 0, got "
                f"{self.progress_free_advance_m}, {self.progress_jump_penalty}"
            )
        if not self.min_step_m > 0:
            raise ValueError(f"min_step_m must be positive, got {self.min_step_m}")
        object.__setattr__(self, "module_names", names)

    @property
    def beyond_range_deg(self) -> float:
        """Turns of larger magnitude are "beyond the action range": max turn + half spacing."""
        angles = self.actions.angles_deg
        half = 0.5 * float(np.diff(angles).min()) if angles.size > 1 else 0.0
        return float(np.abs(angles).max()) + half


@dataclass(frozen=True)
class NavigationDecisions:
    """Decisions of walking trials: demonstrations plus the per-decision geometry behind them.

    Attributes:
        demos: features, actions and the groups ``subject`` (str), ``trial`` and ``task`` (int).
        position: ``[N, 2]`` position ``p_t`` of each decision.
        heading_deg: ``[N]`` heading ``h_t`` (compass degrees, 0 = +z, 90 = +x).
        observed_turn_deg: ``[N]`` observed movement direction relative to ``h_t``, degrees in
            (-180, 180], positive = right; compare with an agent's chosen action angle
            (:func:`pmirl.metrics.angular_difference_deg`).
        step_length: ``[N]`` the step length used for the action outcomes in the features.
        observed_step_m: ``[N]`` the observed step ``|p_{t+1} - p_t|``.
        current_distance: ``[N, K]`` distance from ``p_t`` itself to each object, the same
            columns as the features (padded columns are absent, value 0).
        path_point: ``[N, 2]`` the path object's position (NaN where the trial has no path).
        sample: ``[N]`` row index of the decision within its trial.
        angles_deg: ``[A]`` the action angles.
    """

    demos: Demonstrations
    position: np.ndarray
    heading_deg: np.ndarray
    observed_turn_deg: np.ndarray
    step_length: np.ndarray
    observed_step_m: np.ndarray
    current_distance: np.ndarray
    path_point: np.ndarray
    sample: np.ndarray
    angles_deg: np.ndarray

    def __post_init__(self) -> None:
        n, k = len(self.demos), self.demos.features.n_objects
        shapes = {
            "position": (n, 2),
            "heading_deg": (n,),
            "observed_turn_deg": (n,),
            "step_length": (n,),
            "observed_step_m": (n,),
            "current_distance": (n, k),
            "path_point": (n, 2),
            "sample": (n,),
            "angles_deg": (self.demos.features.n_actions,),
        }
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name))
            if value.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {value.shape}")
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return len(self.demos)

    @property
    def features(self) -> Features:
        return self.demos.features

    @property
    def actions(self) -> np.ndarray:
        return self.demos.actions

    @property
    def groups(self) -> dict[str, np.ndarray]:
        return self.demos.groups

    @property
    def action_angle_deg(self) -> np.ndarray:
        """``[N]`` the angle of the action each decision was mapped to."""
        return self.angles_deg[self.demos.actions]

    def current_features(self) -> Features:
        """The current distances as :class:`Features` with one "action" (for ``.nearest()``)."""
        f = self.demos.features
        return Features(self.current_distance[:, None, :], f.present, f.module_of, f.module_names)

    def subset(self, index: np.ndarray) -> NavigationDecisions:
        """The decisions at a subset (boolean mask or integer index)."""
        return NavigationDecisions(
            demos=self.demos.subset(index),
            position=self.position[index],
            heading_deg=self.heading_deg[index],
            observed_turn_deg=self.observed_turn_deg[index],
            step_length=self.step_length[index],
            observed_step_m=self.observed_step_m[index],
            current_distance=self.current_distance[index],
            path_point=self.path_point[index],
            sample=self.sample[index],
            angles_deg=self.angles_deg,
        )


# ----- path geometry -----------------------------------------------------------------------


def path_arc_length(path: np.ndarray) -> np.ndarray:
    """``[P]`` cumulative arc length of the waypoints along the polyline (0 at the first)."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])


def path_progress(path: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc-length position along the path of the closest point on it, for each point.

    Args:
        path: ``[P, 2]`` ordered waypoints (``P >= 1``).
        points: ``[N, 2]`` positions.

    Returns:
        ``(progress [N], distance [N])``: the arc length of the closest point of the polyline
        and the distance to it. Ties go to the earliest segment.
    """
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 0:
        raise ValueError("path_progress needs a path with at least one waypoint")
    if path.shape[0] == 1:
        return np.zeros(points.shape[0]), np.hypot(*(points - path[0]).T)
    start, seg = path[:-1], np.diff(path, axis=0)  # [S, 2]
    length2 = (seg**2).sum(axis=1)
    rel = points[:, None, :] - start[None, :, :]  # [N, S, 2]
    u = np.where(length2 > 0, (rel * seg).sum(axis=2) / np.where(length2 > 0, length2, 1.0), 0.0)
    u = np.clip(u, 0.0, 1.0)
    gap = rel - u[..., None] * seg
    dist = np.hypot(gap[..., 0], gap[..., 1])
    best = dist.argmin(axis=1)
    rows = np.arange(points.shape[0])
    progress = path_arc_length(path)[best] + u[rows, best] * np.sqrt(length2[best])
    return progress, dist[rows, best]


def _resample(path: np.ndarray, resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``resolution_m`` (at most) along the polyline, and their arc lengths."""
    arc = path_arc_length(path)
    n = max(2, int(np.ceil(arc[-1] / resolution_m)) + 1)
    s = np.linspace(0.0, arc[-1], n)
    return np.stack([np.interp(s, arc, path[:, 0]), np.interp(s, arc, path[:, 1])], axis=1), s


def _advance(cost: np.ndarray, free: int, slope: float) -> np.ndarray:
    """``out[j] = min_{i <= j} cost[i] + slope * max(0, j - i - free)`` (a forward-only move
    of up to ``free`` grid points is free, each further point costs ``slope``)."""
    g = cost.size
    # min over i in [j - free, j]; origin free // 2 puts the window's right end at j
    out = minimum_filter1d(cost, size=free + 1, origin=free // 2, mode="constant", cval=np.inf)
    if g > free + 1:
        index = np.arange(g)
        far = np.minimum.accumulate(cost - slope * index)  # min over i <= k of cost[i] - slope i
        jump = far[: g - free - 1] + slope * (index[free + 1 :] - free)
        out[free + 1 :] = np.minimum(out[free + 1 :], jump)
    return out


def _advance_rows(cost: np.ndarray, free: int, ramp: np.ndarray) -> np.ndarray:
    """:func:`_advance` of every row of ``cost [R, G]`` (one ``free``; ``ramp [R, G]`` is each
    row's ``slope * arange(G)``), the same numbers row by row. Entries after a row's grid are
    infinite and stay out of its real entries (the window and the running minimum only look
    back); ``slope * (j - free)`` of the jumps is ``ramp[j - free]``, the same product."""
    g = cost.shape[1]
    out = minimum_filter1d(
        cost, size=free + 1, origin=free // 2, mode="constant", cval=np.inf, axis=1
    )
    if g > free + 1:
        far = np.minimum.accumulate(cost - ramp, axis=1)
        jump = far[:, : g - free - 1]
        jump += ramp[:, 1 : g - free]
        np.minimum(out[:, free + 1 :], jump, out=out[:, free + 1 :])
    return out


def _distance(dx: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """``sqrt(dx ** 2 + dz ** 2)``, the tracker's distance to its grid points, computed in
    ``dx`` (overwritten). A quarter of the time of ``np.hypot`` (glibc's careful hypot: 22 ns
    an element here against 5 ns), which the progress tracking spent 40% of its time in; it
    differs from it in the last bit in about one case in six, and guards against an overflow
    that metres cannot reach. Every tracker (:func:`track_path_progress`, the walks' rows, one
    walk's :class:`~pmirl.navigation.walk_features.WalkFeatures`) uses it, so they agree bit
    for bit."""
    np.multiply(dx, dx, out=dx)
    dx += dz * dz
    return np.sqrt(dx, out=dx)


def _progress_step(cost, free: int, ramp, grid_x, grid_z, position) -> tuple:
    """One causal step of the tracked progress of every row (the loop body of
    :func:`track_path_progress`): ``cost [R, G]`` advanced (:func:`_advance_rows`), plus the
    distance from each row's ``position [R, 2]`` to its grid points ``(grid_x, grid_z) [R,
    G]``, less its minimum; ``(new cost, index of the minimum [R])``."""
    near = _distance(np.subtract(grid_x, position[:, :1]), np.subtract(grid_z, position[:, 1:]))
    cost = _advance_rows(cost, free, ramp)
    cost += near
    best = cost.argmin(axis=1)
    cost -= cost[np.arange(len(best)), best][:, None]
    return cost, best


def track_path_progress(
    path: np.ndarray,
    positions: np.ndarray,
    free_advance_m: float = 0.5,
    jump_penalty: float = 1.0,
    resolution_m: float = 0.02,
) -> tuple[np.ndarray, np.ndarray]:
    """Arc-length progress along the path of a walk, estimated causally sample by sample.

    The unconstrained closest point (:func:`path_progress`) jumps metres back and forth where a
    path comes back near itself, and where a walker strays from the path (on the vr-walking
    data, 234 jumps of more than 0.6 m between successive samples). Here the progress ``s_t``
    is the end of the progress history that best explains the walk so far: it minimises

        sum_{u <= t} |p_u - path(s_u)| + jump_penalty * sum_u max(0, s_u - s_{u-1} - free_advance_m)

    over histories that start at the path's start (``s_{-1} = 0``) and never move backward.
    Advances of up to ``free_advance_m`` per sample are free (a walker's step, or a cut
    corner); a longer jump (a shortcut, or a walk that starts part-way along the path) must be
    paid for by the walker being nearer the later part of the path. Computed exactly on the
    path resampled every ``resolution_m`` by dynamic programming (a min-plus filter), in
    ``O(T * G)`` for ``G`` path points.

    Args:
        path: ``[P, 2]`` ordered waypoints (``P >= 1``).
        positions: ``[T, 2]`` successive positions of one walk.
        free_advance_m: forward progress per sample that costs nothing, metres.
        jump_penalty: cost per metre of progress beyond that (metres of distance per metre).
        resolution_m: spacing of the points the path is resampled to.

    Returns:
        ``(progress [T], distance [T])``: arc length of the estimated point and the distance to it.
    """
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 0:
        raise ValueError("track_path_progress needs a path with at least one waypoint")
    if not (free_advance_m >= 0 and jump_penalty >= 0 and resolution_m > 0):
        raise ValueError(
            f"need free_advance_m >= 0, jump_penalty >= 0 and resolution_m > 0, got "
            f"{free_advance_m}, {jump_penalty}, {resolution_m}"
        )
    n = positions.shape[0]
    if n == 0 or path_arc_length(path)[-1] == 0:
        return np.zeros(n), np.hypot(*(positions - path[0]).T)
    points, arc = _resample(path, resolution_m)
    spacing = arc[1] - arc[0]
    free = int(np.floor(free_advance_m / spacing + 1e-9))
    dist = _distance(*(points[None, :, :] - positions[:, None, :]).transpose(2, 0, 1))  # [T, G]
    cost = np.full(arc.size, np.inf)
    cost[0] = 0.0
    index = np.empty(n, dtype=np.int64)
    for t in range(n):
        cost = _advance(cost, free, jump_penalty * spacing) + dist[t]
        index[t] = int(cost.argmin())
        cost = cost - cost[index[t]]
    return arc[index], dist[np.arange(n), index]


def track_path_progress_many(
    paths: list[np.ndarray],
    walks: list[np.ndarray],
    free_advance_m: float = 0.5,
    jump_penalty: float = 1.0,
    resolution_m: float = 0.02,
) -> list[np.ndarray]:
    """The progress of :func:`track_path_progress` for many walks, each along its own path:
    the same numbers, bit for bit, with one min-plus step per sample for all walks at once
    (:func:`_advance_rows`) instead of one call per sample and walk.

    Args:
        paths: ``[P_i, 2]`` each walk's path.
        walks: ``[T_i, 2]`` each walk's positions.
        free_advance_m, jump_penalty, resolution_m: as :func:`track_path_progress`.

    Returns:
        ``[T_i]`` each walk's progress (arc length of the estimated point).
    """
    if len(paths) != len(walks):
        raise ValueError(f"{len(paths)} paths for {len(walks)} walks")
    if not (free_advance_m >= 0 and jump_penalty >= 0 and resolution_m > 0):
        raise ValueError(
            f"need free_advance_m >= 0, jump_penalty >= 0 and resolution_m > 0, got "
            f"{free_advance_m}, {jump_penalty}, {resolution_m}"
        )
    walks = [np.asarray(w, dtype=np.float64).reshape(-1, 2) for w in walks]
    out = [np.zeros(w.shape[0]) for w in walks]
    grids: dict[int, list] = {}  # free -> [(walk, points, arc, slope)]
    for i, (path, walk) in enumerate(zip(paths, walks, strict=True)):
        path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        if path.shape[0] == 0:
            raise ValueError("track_path_progress needs a path with at least one waypoint")
        if walk.shape[0] == 0 or path_arc_length(path)[-1] == 0:
            continue
        points, arc = _resample(path, resolution_m)
        spacing = arc[1] - arc[0]
        free = int(np.floor(free_advance_m / spacing + 1e-9))
        grids.setdefault(free, []).append((i, points, arc, jump_penalty * spacing))
    for free, group in grids.items():
        group.sort(key=lambda g: -walks[g[0]].shape[0])  # the walks still going: a prefix
        lengths = np.array([walks[g[0]].shape[0] for g in group])
        width = max(g[2].size for g in group)
        gx, gz, cost = (np.full((len(group), width), np.inf) for _ in range(3))
        ramp = np.array([g[3] for g in group])[:, None] * np.arange(width)
        position = np.zeros((len(group), lengths[0], 2))
        for r, (i, points, _, _) in enumerate(group):
            gx[r, : points.shape[0]], gz[r, : points.shape[0]] = points.T
            position[r, : lengths[r]] = walks[i]
        cost[:, 0] = 0.0
        index = np.zeros((len(group), lengths[0]), dtype=np.int64)
        for t in range(lengths[0]):
            k = int((lengths > t).sum())
            step = (cost[:k], free, ramp[:k], gx[:k], gz[:k], position[:k, t])
            cost[:k], index[:k, t] = _progress_step(*step)
        for r, (i, _, arc, _) in enumerate(group):
            out[i] = arc[index[r, : lengths[r]]]
    return out


def path_points(
    path: np.ndarray,
    points: np.ndarray,
    how: str,
    lookahead_m: float = 1.0,
    progress: np.ndarray | None = None,
    arc: np.ndarray | None = None,
) -> np.ndarray:
    """The path object (a point) for each position ``points [N, 2]`` (module docstring).

    Args:
        path: ``[P, 2]`` ordered waypoints, oriented to finish at the path's end.
        points: ``[N, 2]`` positions.
        how: ``"next_waypoint"``, ``"lookahead"`` or ``"nearest_waypoint"``.
        lookahead_m: arc length ahead for ``"lookahead"``.
        progress: ``[N]`` arc-length progress of each position along the path (e.g. from
            :func:`track_path_progress`); None uses the unconstrained closest point
            (:func:`path_progress`).
        arc: the path's :func:`path_arc_length`, when already computed (a walk asks at
            every step).

    Returns:
        ``[N, 2]`` positions of the path object.
    """
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if how not in PATH_OBJECTS:
        raise ValueError(f"path object must be one of {PATH_OBJECTS}, got {how!r}")
    if path.shape[0] == 0:
        raise ValueError("the path has no waypoints")
    if how == "nearest_waypoint":
        d = np.hypot(*(points[:, None, :] - path[None, :, :]).transpose(2, 0, 1))
        return path[d.argmin(axis=1)]
    if progress is None:
        progress, _ = path_progress(path, points)
    progress = np.asarray(progress, dtype=np.float64).reshape(-1)
    if progress.shape != (points.shape[0],):
        raise ValueError(f"progress has shape {progress.shape}, expected ({points.shape[0]},)")
    arc = path_arc_length(path) if arc is None else arc
    if how == "lookahead":
        s = np.minimum(progress + lookahead_m, arc[-1])
        return np.stack([np.interp(s, arc, path[:, 0]), np.interp(s, arc, path[:, 1])], axis=1)
    # next_waypoint: the first waypoint beyond the progress; a point before the path's start
    # (progress 0) heads for the first waypoint; past the end, the last waypoint.
    index = np.searchsorted(arc, progress, side="right")
    index = np.where(progress <= 0.0, 0, np.minimum(index, path.shape[0] - 1))
    return path[index]


# ----- one trial ---------------------------------------------------------------------------


def _usable(trial: Trial, config: NavigationConfig) -> tuple[np.ndarray, dict[str, int]]:
    """Row indices of usable decisions and the counts of excluded rows by reason.

    Each excluded row counts once, under the first reason that applies in the order first
    sample, last sample, short next step, short previous step.
    """
    n = trial.n_samples
    step = np.hypot(*np.diff(trial.position, axis=0).T) if n > 1 else np.zeros(0)
    short = step < config.min_step_m  # [n - 1]: step from row i to row i + 1
    code = np.zeros(n, dtype=np.int64)  # 0 = usable, else index + 1 into `reasons`
    reasons = [REASON_FIRST, REASON_LAST, REASON_NEXT, REASON_PREVIOUS]
    if config.heading == "displacement":
        code[1:][short] = 4
    code[:-1][short] = 3
    code[-1] = 2
    if config.heading == "displacement":
        code[0] = 1
    excluded = {r: int((code == i + 1).sum()) for i, r in enumerate(reasons)}
    return np.flatnonzero(code == 0), {r: c for r, c in excluded.items() if c}


def _trial_step_length(trial: Trial, config: NavigationConfig, observed: np.ndarray):
    if not isinstance(config.step_length, str):
        return np.full(observed.shape, float(config.step_length))
    if config.step_length == "observed":
        return observed
    steps = np.hypot(*np.diff(trial.position, axis=0).T)
    steps = steps[steps >= config.min_step_m]
    if steps.size == 0:
        return np.full(observed.shape, np.nan)
    return np.full(observed.shape, float(np.median(steps)))


def _nearest_objects(objects, removed_at, rows, position, k):
    """Positions ``[N, k, 2]``, presence ``[N, k]`` and current distance ``[N, k]`` of the
    ``k`` present objects nearest to each position (all objects in trial order if k is None)."""
    n, n_obj = rows.size, objects.shape[0]
    present = (removed_at[None, :] < 0) | (removed_at[None, :] > rows[:, None])  # [N, n_obj]
    current = np.hypot(*(position[:, None, :] - objects[None, :, :]).transpose(2, 0, 1))
    if k is None:
        return np.broadcast_to(objects, (n, n_obj, 2)), present, current
    order = np.argsort(np.where(present, current, np.inf), axis=1, kind="stable")[:, :k]
    take = np.take_along_axis
    chosen = objects[order]  # [N, k', 2]
    chosen_present = take(present, order, axis=1)
    chosen_current = take(current, order, axis=1)
    if order.shape[1] < k:  # fewer objects than k in the whole trial: pad as absent
        pad = k - order.shape[1]
        chosen = np.concatenate([chosen, np.zeros((n, pad, 2))], axis=1)
        chosen_present = np.concatenate([chosen_present, np.zeros((n, pad), bool)], axis=1)
        chosen_current = np.concatenate([chosen_current, np.zeros((n, pad))], axis=1)
    return chosen, chosen_present, chosen_current


def _object_columns(trial: Trial, config: NavigationConfig, rows, position, progress) -> tuple:
    """The feature columns of every decision: per module, the chosen objects' positions
    ``[N, k, 2]``, presence ``[N, k]``, current distance ``[N, k]`` and the module's index;
    and the path object's position ``[N, 2]`` (NaN without a path). ``progress``: the walk's
    :func:`track_path_progress`, or None to compute it."""
    columns = []
    pairs = [(trial.targets, trial.target_removed_at), (trial.obstacles, trial.obstacle_removed_at)]
    for module, (objects, removed) in enumerate(pairs):
        chosen, present, current = _nearest_objects(
            objects, removed, rows, position, config.k_nearest
        )
        columns.append((chosen, present, current, module))
    n = rows.size
    if not trial.path.shape[0]:
        return columns, np.full((n, 2), np.nan)
    if progress is None:
        progress = _progress([trial], config)[0]
    point = path_points(
        trial.path, position, config.path_object, config.lookahead_m, progress[rows]
    )
    current = np.hypot(*(position - point).T)[:, None]
    columns.append((point[:, None, :], np.ones((n, 1), bool), current, 2))
    return columns, point


def _progress(trials: list[Trial], config: NavigationConfig) -> list[np.ndarray]:
    """Each trial's progress along its path (:func:`track_path_progress_many`; zeros for
    ``"nearest_waypoint"``, which does not read it, and for trials without a path)."""
    if config.path_object == "nearest_waypoint":
        return [np.zeros(t.n_samples) for t in trials]
    with_path = [i for i, t in enumerate(trials) if t.path.shape[0]]
    out = [np.zeros(t.n_samples) for t in trials]
    tracked = track_path_progress_many(
        [trials[i].path for i in with_path],
        [trials[i].position for i in with_path],
        config.progress_free_advance_m,
        config.progress_jump_penalty,
    )
    for i, progress in zip(with_path, tracked, strict=True):
        out[i] = progress
    return out


def trial_decisions(
    trial: Trial, config: NavigationConfig | None = None, progress: np.ndarray | None = None
) -> tuple[NavigationDecisions, dict]:
    """The decisions of one trial (module docstring) and a report of what was used.

    Args:
        trial: one walking trial (positions, scene; ``removed_at`` as row indices).
        config: conversion settings (default :class:`NavigationConfig`).
        progress: the trial's progress along its path per sample, when already computed
            (:func:`track_path_progress`; :func:`decisions` tracks all trials at once).

    Returns:
        ``(decisions, report)``; ``report`` holds ``subject``, ``trial``, ``task``,
        ``n_samples``, ``n_decisions``, ``excluded`` (reason -> count; ``n_samples`` equals
        ``n_decisions`` plus their sum), ``flagged`` (``"turn beyond action range"`` -> count,
        decisions kept unless ``exclude_beyond_range``) and ``step_length`` (median used).

    Raises:
        ValueError: ``heading="recorded"`` for a trial without a recorded heading.
    """
    config = config or NavigationConfig()
    where = f"{trial.source or 'trial'} (subject {trial.subject}, trial {trial.trial})"
    if config.heading == "recorded" and trial.heading_deg is None:
        raise ValueError(f"{where}: heading='recorded' but the trial has no recorded heading")
    rows, excluded = _usable(trial, config)
    pos = trial.position
    nxt = pos[np.minimum(rows + 1, trial.n_samples - 1)] - pos[rows]
    if config.heading == "displacement":
        heading = heading_of(pos[rows] - pos[np.maximum(rows - 1, 0)])
    else:
        heading = np.mod(trial.heading_deg[rows], 360.0)
    turn = wrap_deg(heading_of(nxt) - heading)
    beyond = np.abs(turn) > config.beyond_range_deg + 1e-9
    flagged = {REASON_BEYOND: int(beyond.sum())}
    if config.exclude_beyond_range and beyond.any():
        excluded[REASON_BEYOND] = int(beyond.sum())
        keep = ~beyond
        rows, nxt, heading, turn = rows[keep], nxt[keep], heading[keep], turn[keep]
    observed_step = np.hypot(nxt[:, 0], nxt[:, 1])
    step = _trial_step_length(trial, config, observed_step)
    position = pos[rows]
    outcomes = config.actions.outcomes(position, heading, step)  # [N, A, 2]

    columns, point = _object_columns(trial, config, rows, position, progress)
    n = rows.size
    objects = np.concatenate([c[0] for c in columns], axis=1)  # [N, K, 2]
    present = np.concatenate([c[1] for c in columns], axis=1)
    current = np.where(present, np.concatenate([c[2] for c in columns], axis=1), 0.0)
    module_of = np.concatenate([np.full(c[1].shape[1], c[3]) for c in columns]).astype(np.int64)
    gap = outcomes[:, :, None, :] - objects[:, None, :, :]  # [N, A, K, 2]
    distance = np.where(present[:, None, :], np.hypot(gap[..., 0], gap[..., 1]), 0.0)

    features = Features(distance, present, module_of, config.module_names)
    groups = {
        "subject": np.full(n, trial.subject),
        "trial": np.full(n, trial.trial, dtype=np.int64),
        "task": np.full(n, trial.task, dtype=np.int64),
    }
    demos = Demonstrations(features, config.actions.nearest(turn).astype(np.int64), groups)
    decisions = NavigationDecisions(
        demos=demos,
        position=position,
        heading_deg=heading,
        observed_turn_deg=turn,
        step_length=np.asarray(step, dtype=np.float64),
        observed_step_m=observed_step,
        current_distance=current,
        path_point=point,
        sample=rows.astype(np.int64),
        angles_deg=config.actions.angles_deg,
    )
    report = {
        **{k: getattr(trial, k) for k in ("subject", "trial", "task", "n_samples")},
        "n_decisions": n,
        "excluded": excluded,
        "flagged": flagged,
        "step_length": float(np.median(step)) if n else float("nan"),
    }
    return decisions, report


def concatenate_decisions(parts: list[NavigationDecisions]) -> NavigationDecisions:
    """Stack decisions of several trials (objects padded as absent, as
    :func:`pmirl.features.concatenate`)."""
    if not parts:
        raise ValueError("concatenate_decisions needs at least one NavigationDecisions")
    features = concatenate([p.features for p in parts])
    current = concatenate([p.current_features() for p in parts]).distance[:, 0, :]
    keys = list(parts[0].groups)
    for p in parts:
        if list(p.groups) != keys:
            raise ValueError(f"group names differ: {list(p.groups)} vs {keys}")
        if not np.array_equal(p.angles_deg, parts[0].angles_deg):
            raise ValueError("the parts use different action sets")
    groups = {k: np.concatenate([p.groups[k] for p in parts]) for k in keys}
    demos = Demonstrations(features, np.concatenate([p.actions for p in parts]), groups)

    def stack(name: str) -> np.ndarray:
        return np.concatenate([getattr(p, name) for p in parts])

    return NavigationDecisions(
        demos=demos,
        position=stack("position"),
        heading_deg=stack("heading_deg"),
        observed_turn_deg=stack("observed_turn_deg"),
        step_length=stack("step_length"),
        observed_step_m=stack("observed_step_m"),
        current_distance=current,
        path_point=stack("path_point"),
        sample=stack("sample"),
        angles_deg=parts[0].angles_deg,
    )


def content_key(trial: Trial) -> bytes:
    """A digest of everything of ``trial`` that its decisions are made of (identity, samples,
    scene, source; not ``meta``, which they do not read): the same for the same trial read
    again."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(repr((trial.subject, trial.trial, trial.task, trial.source)).encode())
    for name in ARRAY_FIELDS:
        value = getattr(trial, name)
        if value is None:
            digest.update(b"none")
            continue
        value = np.ascontiguousarray(value)
        digest.update(f"{name}{value.dtype.str}{value.shape}".encode())
        digest.update(value.tobytes())
    return digest.digest()


class _Memo:
    """The decisions of trials already converted (:func:`trial_decisions`), by trial content
    and settings: a study's commands convert the same trials again and again (each figure,
    each fold's tasks and subjects; the study page, which reads the data again), and the
    progress along the path is most of the cost.

    A trial is known by its content (:func:`content_key`), so the same data read again is
    not converted again. An entry lives while a trial object with that content does (a weak
    reference to the latest such object; when it is collected the entry is dropped), and at
    most ``max_decisions`` decisions are kept (about 300 bytes each with 7 actions and 3
    columns), the least recently used trials dropped first. Callers only see copies
    (:func:`concatenate_decisions` copies the parts; reports are deep-copied).
    """

    def __init__(self, max_decisions: int = 500_000) -> None:
        self.max_decisions = max_decisions
        self._entries: OrderedDict[tuple, list] = OrderedDict()
        self._held = 0
        self._gone: list[tuple] = []  # keys whose latest trial was garbage-collected since
        self._lock = threading.Lock()

    def _get(self, trial: Trial, config: NavigationConfig, key: tuple | None = None):
        key = (content_key(trial), config) if key is None else key
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                return None
            if entry[0]() is not trial:  # the same content in another object: follow it
                entry[0] = self._ref(trial, key)
            self._entries.move_to_end(key)
            return entry[1]

    def _ref(self, trial: Trial, key: tuple) -> weakref.ref:
        gone = self._gone  # the callback only records: it may run inside the lock (GC)
        return weakref.ref(trial, lambda _: gone.append(key))

    def decisions(self, trials: list[Trial], config: NavigationConfig) -> list[tuple]:
        """``(decisions, report)`` of each trial, converting those not known yet together
        (their progress in one :func:`track_path_progress_many`)."""
        keys = [(content_key(t), config) for t in trials]
        out = [self._get(t, config, k) for k, t in zip(keys, trials, strict=True)]
        missing = [i for i, o in enumerate(out) if o is None]
        if missing:
            todo = [trials[i] for i in missing]
            for i, trial, progress in zip(missing, todo, _progress(todo, config), strict=True):
                out[i] = trial_decisions(trial, config, progress)
                self._put(keys[i], trial, out[i])
        return out

    def _put(self, key: tuple, trial: Trial, entry: tuple) -> None:
        with self._lock:
            while self._gone:  # drop the entries whose latest trial was collected
                dead_key = self._gone.pop()
                dead = self._entries.get(dead_key)
                if dead is not None and dead[0]() is None:
                    del self._entries[dead_key]
                    self._held -= len(dead[1][0])
            old = self._entries.pop(key, None)
            self._held -= 0 if old is None else len(old[1][0])
            self._entries[key] = [self._ref(trial, key), entry]
            self._held += len(entry[0])
            while self._held > self.max_decisions and len(self._entries) > 1:
                _, (_, dropped) = self._entries.popitem(last=False)
                self._held -= len(dropped[0])


_MEMO = _Memo()


def decisions(
    trials: list[Trial], config: NavigationConfig | None = None
) -> tuple[NavigationDecisions, dict]:
    """The decisions of several trials, concatenated, with per-trial and total counts.

    Args:
        trials: the trials (e.g. from :func:`pmirl.data.vr_walking.read_vr_walking`).
        config: conversion settings (default :class:`NavigationConfig`).

    Returns:
        ``(decisions, report)``; ``report["per_trial"]`` lists each trial's report (see
        :func:`trial_decisions`), ``report["total"]`` sums ``n_trials``, ``n_samples``,
        ``n_decisions``, ``excluded`` and ``flagged`` over trials.

    Raises:
        ValueError: no trials, or no usable decision in any of them.
    """
    config = config or NavigationConfig()
    if not trials:
        raise ValueError("no trials to convert")
    parts, per_trial = [], []
    for part, report in _MEMO.decisions(trials, config):
        parts.append(part)
        per_trial.append(copy.deepcopy(report))
    total = {
        "n_trials": len(trials),
        "n_samples": 0,
        "n_decisions": 0,
        "excluded": {},
        "flagged": {},
    }
    for report in per_trial:
        total["n_samples"] += report["n_samples"]
        total["n_decisions"] += report["n_decisions"]
        for key in ("excluded", "flagged"):
            for reason, count in report[key].items():
                total[key][reason] = total[key].get(reason, 0) + count
    if total["n_decisions"] == 0:
        names = ", ".join(
            f"{t.source or 'trial'} (subject {t.subject}, trial {t.trial})" for t in trials[:3]
        )
        raise ValueError(
            f"none of the {len(trials)} trials has a usable decision (rows excluded: "
            f"{total['excluded']}; does the subject move?): {names}"
        )
    return concatenate_decisions(parts), {"total": total, "per_trial": per_trial}


def remembered_decisions(
    trial: Trial, config: NavigationConfig | None = None
) -> tuple[NavigationDecisions, dict]:
    """:func:`trial_decisions` of one trial through the memo of :func:`decisions` (converted
    once per content and settings; a copy, and no error for a trial without decisions)."""
    part, report = _MEMO.decisions([trial], config or NavigationConfig())[0]
    return concatenate_decisions([part]), copy.deepcopy(report)


def summary(report: dict) -> str:
    """One line describing a :func:`decisions` report."""
    total = report["total"]
    parts = [
        f"{total['n_trials']} trials, {total['n_samples']} samples -> "
        f"{total['n_decisions']} decisions"
    ]
    parts += [f"excluded {c}: {r}" for r, c in total["excluded"].items()]
    parts += [f"flagged {c}: {r}" for r, c in total["flagged"].items() if c]
    return "; ".join(parts)
