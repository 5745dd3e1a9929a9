"""Many walks advanced as arrays: the engine of :func:`pmirl.navigation.lockstep.walk_many`.

A walk's step is a few dozen small NumPy calls (the environment's dynamics,
:meth:`pmirl.navigation.env.NavigationEnv.advance`; the fit's features of the new sample,
:class:`pmirl.navigation.walk_features.WalkFeatures`), and on a study's thousands of walks that
per-call overhead was most of the time. :class:`WalkBatch` holds every walk in progress as one
row of arrays (scenes of different sizes padded: objects and path segments that do not exist,
path grid points at infinity) and makes each of those calls once per step for all rows.

Every number of a row is computed element by element with the same operations, in the same
order, as the one-walk classes compute it (the padding never reaches a real row's value: a
padded object is never present, a padded segment or grid point is infinitely far, a padded arc
length is infinite), so a walk is the same, bit for bit, whatever walks share its batch and as
:func:`pmirl.navigation.lockstep.walk_each` (the environment and feature tracker, one walk at
a time) makes it; the tests compare the two. Softmax sampling reproduces
:meth:`numpy.random.Generator.choice`: one ``random()`` draw per walk from its own generator,
compared with the normalised cumulative probabilities.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pmirl.navigation.actions import heading_of, heading_vector
from pmirl.navigation.decisions import NavigationConfig, _progress_step
from pmirl.navigation.env import NavigationEnv
from pmirl.navigation.scenes import segment_distances
from pmirl.navigation.walk_features import WalkFeatures, batch_decisions

_CHOICE_ATOL = float(np.sqrt(np.finfo(np.float64).eps))
"""The tolerance of :meth:`numpy.random.Generator.choice` on the probabilities' sum."""


@dataclass(frozen=True)
class _Widths:
    """Padded widths of the rows' arrays: targets, obstacles, path waypoints, grid points."""

    targets: int
    obstacles: int
    path: int
    grid: int

    @classmethod
    def of(cls, trackers: Sequence[WalkFeatures], k: int | None) -> _Widths:
        scenes = [t.scene for t in trackers]
        floor = 0 if k is None else k  # at least k columns: the fit pads to k
        grids = [t._grid[1].size for t in trackers if t._grid is not None]
        return cls(
            max([floor, *(len(s.targets) for s in scenes)]),
            max([floor, *(len(s.obstacles) for s in scenes)]),
            max(len(s.path) for s in scenes) + 1,  # one more: the interpolation reads j + 1
            max([1, *grids]),
        )


def _padded(values: np.ndarray, width: int, fill: float) -> np.ndarray:
    out = np.full((width, *values.shape[1:]), fill, dtype=values.dtype)
    out[: len(values)] = values
    return out


class WalkBatch:
    """Rows of walks in progress (module docstring).

    Args:
        config: the navigation settings of the features (``"displacement"`` heading).
        trackers: the feature trackers of every walk that will be loaded (their scenes and
            grids fix the padded widths).

    Each row is loaded with :meth:`load` (a walk's environment and tracker, freshly reset),
    advanced by :meth:`advance`, read by :meth:`state_arrays`, and dropped by :meth:`keep`.
    """

    def __init__(self, config: NavigationConfig, trackers: Sequence[WalkFeatures]) -> None:
        self.config = config
        self.widths = _Widths.of(trackers, config.k_nearest)
        self.angles = np.asarray(config.actions.angles_deg, dtype=np.float64)
        self._arrays: dict[str, np.ndarray] = {}

    # ----- rows ------------------------------------------------------------------------------
    def __len__(self) -> int:
        return 0 if not self._arrays else len(self._arrays["t"])

    def __getattr__(self, name: str) -> np.ndarray:
        arrays = self.__dict__.get("_arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    def _row(self, env: NavigationEnv, tracker: WalkFeatures) -> dict[str, np.ndarray]:
        """One walk's arrays (its row), from its reset environment and fresh tracker."""
        w, scene = self.widths, env.scene
        path = np.asarray(scene.path, dtype=np.float64)
        segments = env._segments  # (line, starts, vectors, squared lengths)
        n_seg = len(segments[1])
        grid_points, grid_arc = tracker._grid if tracker._grid is not None else (None, None)
        grid = grid_points is not None
        row = {
            "t": np.int64(0),
            "position": np.asarray(scene.start, dtype=np.float64).copy(),
            "previous": np.asarray(scene.start, dtype=np.float64).copy(),
            "heading": np.float64(env.heading_deg),
            "feature_step": np.float64(tracker.step_length),
            "env_step": np.float64(env.step_length),
            "half": np.asarray(env.room, dtype=np.float64) / 2,
            "max_steps": np.int64(env.max_steps),
            "target_radius": np.float64(scene.target_radius),
            "obstacle_radius": np.float64(scene.obstacle_radius),
            "path_radius": np.float64(env.path_radius),
            "end_radius": np.float64(env.end_radius),
            "end": np.asarray(scene.end, dtype=np.float64),
            "rewards": np.array(
                [env.target_reward, env.obstacle_reward, env.path_reward, env.end_reward]
            ),
            "total": np.float64(0.0),
            "clamped": np.int64(0),
            "targets": _padded(np.asarray(scene.targets, np.float64).reshape(-1, 2), w.targets, 0),
            "target_exists": np.arange(w.targets) < len(scene.targets),
            "target_removed": np.full(w.targets, -1, dtype=np.int64),
            "obstacles": _padded(
                np.asarray(scene.obstacles, np.float64).reshape(-1, 2), w.obstacles, 0
            ),
            "obstacle_exists": np.arange(w.obstacles) < len(scene.obstacles),
            "obstacle_removed": np.full(w.obstacles, -1, dtype=np.int64),
            "path": _padded(path, w.path, np.inf),
            "path_arc": _padded(tracker._arc, w.path, np.inf),
            "path_n": np.int64(len(path)),
            "segment_start": _padded(segments[1], w.path, 0.0),
            "segment_vector": _padded(segments[2], w.path, 0.0),
            "segment_length2": _padded(segments[3], w.path, 0.0),
            "segment_exists": np.arange(w.path) < n_seg,
            "grid": np.array(grid),
            "grid_x": _padded(grid_points[:, 0] if grid else np.zeros(0), w.grid, np.inf),
            "grid_z": _padded(grid_points[:, 1] if grid else np.zeros(0), w.grid, np.inf),
            "grid_arc": _padded(grid_arc if grid else np.zeros(0), w.grid, np.inf),
            "cost": _padded(tracker._cost if grid else np.zeros(0), w.grid, np.inf),
            "free": np.int64(tracker._free if grid else 0),
            "ramp": (tracker._slope if grid else 0.0) * np.arange(w.grid),
            "progress": np.float64(0.0),
        }
        return row

    def load(self, rows: Sequence[int | None], envs, trackers) -> None:
        """Put fresh walks in ``rows`` (an index, or None to append a row), then take their
        start sample as the tracker does (:meth:`WalkFeatures.append`)."""
        new = [self._row(env, tracker) for env, tracker in zip(envs, trackers, strict=True)]
        if not new:
            return
        stacked = {name: np.stack([r[name] for r in new]) for name in new[0]}
        index = []
        appended = [i for i, r in enumerate(rows) if r is None]
        n = len(self)
        if appended:
            tail = {name: value[appended] for name, value in stacked.items()}
            self._arrays = (
                tail
                if not self._arrays
                else {k: np.concatenate([v, tail[k]]) for k, v in self._arrays.items()}
            )
        cursor = n
        for i, r in enumerate(rows):
            if r is None:
                index.append(cursor)
                cursor += 1
            else:
                index.append(r)
                for name, value in self._arrays.items():
                    value[r] = stacked[name][i]
        self._track(np.asarray(index, dtype=np.int64))

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the rows of ``mask`` (in order)."""
        self._arrays = {name: value[mask] for name, value in self._arrays.items()}

    # ----- the features' geometry ------------------------------------------------------------
    def _track(self, rows: np.ndarray | None = None) -> None:
        """The progress along the path after the latest sample of ``rows`` (None: all)
        (:meth:`WalkFeatures.append`, one min-plus step of
        :func:`pmirl.navigation.decisions._advance` per row)."""
        every = rows is None
        rows = np.arange(len(self)) if every else rows
        if every and self.grid.all() and (self.free == self.free[0]).all():
            self._arrays["cost"], self._arrays["progress"] = self._tracked(rows, int(self.free[0]))
            return
        rows = rows[self.grid[rows]]
        for free in np.unique(self.free[rows]):
            these = rows[self.free[rows] == free]
            self.cost[these], self.progress[these] = self._tracked(these, int(free))

    def _tracked(self, rows: np.ndarray, free: int) -> tuple[np.ndarray, np.ndarray]:
        """The new cost and progress of ``rows`` (all of them: no copies), sharing ``free``."""
        whole = len(rows) == len(self)
        take = (lambda a: a) if whole else (lambda a: a[rows])
        cost, best = _progress_step(
            take(self.cost),
            free,
            take(self.ramp),
            take(self.grid_x),
            take(self.grid_z),
            self.position[rows],
        )
        return cost, take(self.grid_arc)[np.arange(len(rows)), best]

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Every row's latest sample as :func:`batch_decisions` reads it: ``t``, position,
        heading, step length and the nearest objects' positions and presence
        (:meth:`WalkFeatures.state`, ``k_nearest`` columns of targets, then obstacles, then the
        path object; all objects, padded, when ``k_nearest`` is None)."""
        config = self.config
        t, p = self.t, self.position
        step = p - self.previous
        long_enough = (t >= 1) & (np.hypot(step[:, 0], step[:, 1]) >= config.min_step_m)
        heading = np.where(long_enough, heading_of(step), self.heading)
        k = config.k_nearest
        targets = _nearest(self.targets, self.target_exists, self.target_removed, t, p, k)
        obstacles = _nearest(self.obstacles, self.obstacle_exists, self.obstacle_removed, t, p, k)
        return {
            "t": t,
            "position": p,
            "heading": heading,
            "step": self.feature_step,
            "targets": targets,
            "obstacles": obstacles,
            "path": self._path_point(p)[:, None, :],
        }

    def _path_point(self, p: np.ndarray) -> np.ndarray:
        """``[R, 2]`` each row's path object (:func:`pmirl.navigation.decisions.path_points`)."""
        how, path = self.config.path_object, self.path
        if how == "nearest_waypoint":
            with np.errstate(invalid="ignore"):
                d = np.hypot(path[..., 0] - p[:, None, 0], path[..., 1] - p[:, None, 1])
            return path[np.arange(len(p)), d.argmin(axis=1)]
        arc, progress, last = self.path_arc, self.progress, self.path_n - 1
        if how == "lookahead":
            end = arc[np.arange(len(p)), last]
            s = np.minimum(progress + self.config.lookahead_m, end)
            x = _interp(s, arc, path[..., 0], last)
            z = _interp(s, arc, path[..., 1], last)
            return np.stack([x, z], axis=1)
        index = (arc <= progress[:, None]).sum(axis=1)  # searchsorted(arc, progress, "right")
        index = np.where(progress <= 0.0, 0, np.minimum(index, last))
        return path[np.arange(len(p)), index]

    # ----- the environment's step ------------------------------------------------------------
    def advance(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """Every row takes its action (:meth:`NavigationEnv.advance`) and the tracker its new
        sample; ``reward``, ``terminated``, ``truncated`` and ``clamped`` per row."""
        start = self.position
        heading = self.heading + self.angles[actions]
        wanted = start + self.env_step[:, None] * heading_vector(heading)
        point = np.clip(wanted, -self.half, self.half)
        clamped = np.any(point != wanted, axis=1)
        moved = point - start
        self._arrays["heading"] = np.where(
            np.any(moved != 0, axis=1), heading_of(moved), self.heading
        )
        self._arrays["previous"], self._arrays["position"] = start, point
        t = self.t + 1
        self._arrays["t"] = t
        first = (t == 1)[:, None]
        t_hit, o_hit = self._contacts("target", point), self._contacts("obstacle", point)
        if first.any():  # objects touching the start are taken by the first step
            t0, o0 = self._contacts("target", start), self._contacts("obstacle", start)
            t_hit, o_hit = t_hit | (t0 & first), o_hit | (o0 & first)
        self._arrays["target_removed"] = np.where(t_hit, t[:, None], self.target_removed)
        self._arrays["obstacle_removed"] = np.where(o_hit, t[:, None], self.obstacle_removed)
        on_path = self._path_distance(point) <= self.path_radius
        gap = point - self.end
        at_end = np.hypot(gap[:, 0], gap[:, 1]) <= self.end_radius
        r = self.rewards
        reward = (
            r[:, 0] * t_hit.sum(axis=1) + r[:, 1] * o_hit.sum(axis=1) + r[:, 2] * on_path
        ) + r[:, 3] * at_end
        self._arrays["total"] = self.total + reward
        self._arrays["clamped"] = self.clamped + clamped
        self._track()
        truncated = ~at_end & (t >= self.max_steps)
        return {"reward": reward, "terminated": at_end, "truncated": truncated, "clamped": clamped}

    def _contacts(self, kind: str, point: np.ndarray) -> np.ndarray:
        """``[R, n]`` the targets or obstacles (``kind``) still there within their contact
        radius of each row's point (:meth:`NavigationEnv._contacts`)."""
        objects = self._arrays[f"{kind}s"]
        near = np.hypot(objects[..., 0] - point[:, None, 0], objects[..., 1] - point[:, None, 1])
        there = self._arrays[f"{kind}_exists"] & (self._arrays[f"{kind}_removed"] < 0)
        return there & (near <= self._arrays[f"{kind}_radius"][:, None])

    def _path_distance(self, point: np.ndarray) -> np.ndarray:
        """Distance from each row's point to its path polyline
        (:func:`pmirl.navigation.scenes.distance_to_segments`)."""
        d = segment_distances(point, self.segment_start, self.segment_vector, self.segment_length2)
        return np.where(self.segment_exists, d, np.inf).min(axis=1)


# ----- element-wise pieces --------------------------------------------------------------------


def _nearest(objects, exists, removed, t, p, k):
    """``(positions [R, k, 2], present [R, k])``: the ``k`` present objects nearest to each
    row's position, absent ones after (as :func:`pmirl.navigation.walk_features._nearest`);
    every (padded) object when ``k`` is None."""
    present = exists & ((removed < 0) | (removed > t[:, None]))
    if k is None:
        return objects, present
    current = np.hypot(objects[..., 0] - p[:, None, 0], objects[..., 1] - p[:, None, 1])
    key = np.where(present, current, np.inf)
    order = key.argmin(axis=1)[:, None] if k == 1 else np.argsort(key, axis=1, kind="stable")[:, :k]
    chosen = np.take_along_axis(objects, order[..., None], axis=1)
    return chosen, np.take_along_axis(present, order, axis=1)


def _interp(x: np.ndarray, xp: np.ndarray, fp: np.ndarray, last: np.ndarray) -> np.ndarray:
    """:func:`numpy.interp` of each row's ``x`` on its own ``xp [R, W]`` (padded with
    infinity after index ``last``) and ``fp``, operation for operation."""
    rows = np.arange(len(x))
    j = (xp <= x[:, None]).sum(axis=1) - 1
    inner = np.clip(j, 0, xp.shape[1] - 2)
    x0, x1 = xp[rows, inner], xp[rows, inner + 1]
    f0, f1 = fp[rows, inner], fp[rows, inner + 1]
    with np.errstate(all="ignore"):
        slope = (f1 - f0) / (x1 - x0)
        y = slope * (x - x0) + f0
        other = slope * (x - x1) + f1
    y = np.where(np.isnan(y), np.where(np.isnan(other) & (f0 == f1), f0, other), y)
    y = np.where(x0 == x, f0, y)
    y = np.where(j >= last, fp[rows, last], y)
    return np.where(j < 0, fp[:, 0], y)


class PolicyError(ValueError):
    """A policy row that is not a distribution (:func:`sample_actions`); ``row`` is its index."""

    def __init__(self, row: int, values: list[float]) -> None:
        super().__init__(f"the agent's policy is not a distribution: {values}")
        self.row = row


def sample_actions(policy: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
    """One action per row of ``policy [R, A]``, drawn as ``rng.choice(A, p=row / row.sum())``
    draws it with the row's generator (one ``random()`` each), bit for bit.

    Raises:
        PolicyError: a row has NaN or negative probabilities, or does not sum to 1 after the
            normalisation (what :meth:`numpy.random.Generator.choice` refuses); no generator
            has been drawn from.
    """
    p = np.ascontiguousarray(policy, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = p / p.sum(axis=1, keepdims=True)
    total = p.sum(axis=1)
    bad = np.isnan(total) | (p < 0).any(axis=1) | (np.abs(total - 1.0) > _CHOICE_ATOL)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise PolicyError(row, np.asarray(policy)[row].tolist())
    cdf = np.cumsum(p, axis=1)
    cdf = cdf / cdf[:, -1:]
    u = np.array([rng.random() for rng in rngs])
    return (cdf <= u[:, None]).sum(axis=1)


__all__ = ["PolicyError", "WalkBatch", "batch_decisions", "sample_actions"]
