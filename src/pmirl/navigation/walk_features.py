"""What a walker sees: the fit's features of a walk's latest sample, as the walk goes.

:class:`WalkFeatures` tracks one walk sample by sample and gives its latest state
(:class:`WalkState`); :func:`decisions_of` turns the states of several walks into one
:class:`pmirl.navigation.decisions.NavigationDecisions`, what the agents score. The walkers of
:mod:`pmirl.navigation.lockstep` and :mod:`pmirl.navigation.simulate` use them;
:func:`pmirl.navigation.simulate.state_features` is the slow reference through the fit.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pmirl.features import Demonstrations, Features
from pmirl.navigation.actions import heading_of
from pmirl.navigation.decisions import (
    NavigationConfig,
    NavigationDecisions,
    _advance,
    _distance,
    _resample,
    path_arc_length,
    path_points,
    track_path_progress,
)
from pmirl.navigation.scenes import Scene


def check_walk_config(config: NavigationConfig) -> None:
    """Refuse a ``config`` whose heading is not the walker's (``"displacement"``)."""
    if config.heading != "displacement":
        raise ValueError(
            "walk simulates the 'displacement' heading (the direction of the last step); "
            f"config.heading={config.heading!r} would give the agent a one-step-older heading "
            "than the one it turns from"
        )


@dataclass(frozen=True)
class WalkState:
    """One walk's latest sample (:meth:`WalkFeatures.state`): sample index ``t``, position
    ``[2]``, heading, step length, the feature columns' object positions ``[K, 2]``, presence
    ``[K]`` and module ``[K]``, and the navigation settings."""

    t: int
    position: np.ndarray
    heading_deg: float
    step_length: float
    objects: np.ndarray
    present: np.ndarray
    module_of: np.ndarray
    config: NavigationConfig


def decisions_of(states: Sequence[WalkState]) -> NavigationDecisions:
    """The states of several walks (one config, the same columns) as one
    :class:`NavigationDecisions`, one decision per walk, in order (what the agents see).

    The features are the fit's: the distance from each action's outcome to each present object
    (0 where absent); ``current_distance`` is the distance from the current position, as the
    fit computes it (the Reflex agent's input); the action (unknown yet) is recorded as 0.
    Every number is computed element by element, so a walk's row is the same whichever walks
    share the batch.
    """
    config = states[0].config
    if any(not np.array_equal(s.module_of, states[0].module_of) for s in states[1:]):
        raise ValueError("decisions_of: the walks' feature columns belong to other modules")
    return batch_decisions(
        config,
        np.array([s.t for s in states], dtype=np.int64),
        np.stack([s.position for s in states]),
        np.array([s.heading_deg for s in states]),
        np.array([s.step_length for s in states]),
        np.stack([s.objects for s in states]),
        np.stack([s.present for s in states]),
        states[0].module_of,
    )


def batch_decisions(
    config: NavigationConfig,
    t: np.ndarray,
    position: np.ndarray,
    heading_deg: np.ndarray,
    step_length: np.ndarray,
    objects: np.ndarray,
    present: np.ndarray,
    module_of: np.ndarray,
) -> NavigationDecisions:
    """:func:`decisions_of` of walks given as arrays: sample ``t [n]``, ``position [n, 2]``,
    ``heading_deg [n]``, ``step_length [n]``, the columns' ``objects [n, K, 2]`` (the path
    object last) and ``present [n, K]``, and their ``module_of [K]``."""
    p, heading, step = position, heading_deg, step_length
    outcomes = config.actions.outcomes(p, heading, step)
    gap = outcomes[:, :, None, :] - objects[:, None, :, :]
    distance = np.where(present[:, None, :], np.hypot(gap[..., 0], gap[..., 1]), 0.0)
    here = objects - p[:, None, :]
    current = np.where(present, np.hypot(here[..., 0], here[..., 1]), 0.0)
    features = Features(distance, present, module_of, config.module_names)
    n = len(t)
    return NavigationDecisions(
        demos=Demonstrations(features, np.zeros(n, dtype=np.int64)),
        position=p,
        heading_deg=heading,
        observed_turn_deg=np.zeros(n),
        step_length=step,
        observed_step_m=step.copy(),
        current_distance=current,
        path_point=objects[:, -1].copy(),
        sample=np.asarray(t, dtype=np.int64),
        angles_deg=config.actions.angles_deg,
    )


class WalkFeatures:
    """The fit's features of a walk's latest sample, computed incrementally as the walk goes.

    Equal to :func:`pmirl.navigation.simulate.state_features` (and so to
    :func:`pmirl.navigation.decisions.trial_decisions` on the finished walk) at every sample
    with a previous step, in ``O(1)`` per sample instead of re-reading the whole walk: the
    progress along the path is tracked with the same causal filter as
    :func:`pmirl.navigation.decisions.track_path_progress`, one sample at a time. The tests
    compare the two on whole walks.

    Args:
        scene: the scene walked.
        config: the navigation settings (the fit's; ``heading="displacement"``).
        step_length: metres per step of the walk (used for the action outcomes when
            ``config.step_length`` is ``"median"`` or ``"observed"``).
        track: track the progress along the path (False: it stays 0, and the path object
            with it; for an agent whose choices do not read the features).
    """

    def __init__(
        self, scene: Scene, config: NavigationConfig, step_length: float, track: bool = True
    ) -> None:
        check_walk_config(config)
        self.scene = scene
        self.config = config
        self.step_length = (
            float(config.step_length)
            if not isinstance(config.step_length, str)
            else float(step_length)
        )
        self._positions: list[np.ndarray] = []
        self.progress = 0.0
        self._tracking = track and config.path_object in ("next_waypoint", "lookahead")
        self._grid = None
        self._arc = path_arc_length(scene.path)
        self._module_of: np.ndarray | None = None  # the columns' modules (the same every step)
        if self._tracking and self._arc[-1] > 0:
            resolution = inspect.signature(track_path_progress).parameters["resolution_m"].default
            points, arc = _resample(scene.path, resolution)
            spacing = arc[1] - arc[0]
            self._grid = (points, arc)
            self._free = int(np.floor(config.progress_free_advance_m / spacing + 1e-9))
            self._slope = config.progress_jump_penalty * spacing
            self._cost = np.full(arc.size, np.inf)
            self._cost[0] = 0.0

    def append(self, position) -> None:
        """Add the walk's next sample."""
        p = np.asarray(position, dtype=np.float64).reshape(2).copy()
        self._positions.append(p)
        if self._grid is not None:
            points, arc = self._grid
            cost = _advance(self._cost, self._free, self._slope) + _distance(*(points - p).T)
            best = int(cost.argmin())
            self._cost = cost - cost[best]
            self.progress = float(arc[best])

    def features(
        self, heading_deg: float, target_removed_at=None, obstacle_removed_at=None
    ) -> Features:
        """Features ``[1, A, K]`` of the latest sample.

        Args:
            heading_deg: the heading to use when the latest sample has no previous step of at
                least ``config.min_step_m`` (the first sample, or a walker stopped by a wall;
                the fit drops such decisions). Otherwise the heading is the direction of the
                last step, as in the fit.
            target_removed_at / obstacle_removed_at: sample at which each object was taken,
                -1 if still there (None: all there).
        """
        return self.decisions(heading_deg, target_removed_at, obstacle_removed_at).features

    def decisions(
        self, heading_deg: float, target_removed_at=None, obstacle_removed_at=None
    ) -> NavigationDecisions:
        """The latest sample as one :class:`NavigationDecisions` (what an agent sees).

        Its features are :meth:`features`; ``current_distance`` is the distance from the
        current position to each object, as the fit computes it (the Reflex agent's input);
        the action (unknown yet) is recorded as 0. Arguments as :meth:`features`.
        """
        return decisions_of([self.state(heading_deg, target_removed_at, obstacle_removed_at)])

    def state(
        self, heading_deg: float, target_removed_at=None, obstacle_removed_at=None
    ) -> WalkState:
        """The latest sample's geometry (what :meth:`decisions` is made of; arguments as
        :meth:`features`): many walks' states become one batch with :func:`decisions_of`."""
        if not self._positions:
            raise ValueError("append a position before asking for features")
        t = len(self._positions) - 1
        p = self._positions[-1]
        heading = self._heading(float(heading_deg))
        objects, present, module_of = self._objects(t, p, target_removed_at, obstacle_removed_at)
        return WalkState(t, p, heading, self.step_length, objects, present, module_of, self.config)

    def _heading(self, fallback: float) -> float:
        """The direction of the last step, or ``fallback`` without a long enough step."""
        if len(self._positions) >= 2:
            step = self._positions[-1] - self._positions[-2]
            if np.hypot(*step) >= self.config.min_step_m:
                return float(heading_of(step))
        return fallback

    def _objects(self, t: int, p: np.ndarray, target_removed_at, obstacle_removed_at):
        """Positions ``[K, 2]``, presence ``[K]`` and module ``[K]`` of the feature columns."""
        config, scene = self.config, self.scene
        columns = []
        for objects, removed in (
            (scene.targets, target_removed_at),
            (scene.obstacles, obstacle_removed_at),
        ):
            removed = np.full(len(objects), -1) if removed is None else np.asarray(removed)
            columns.append(_nearest(objects, removed, t, p, config.k_nearest))
        if config.path_object == "nearest_waypoint":
            point = path_points(scene.path, p[None], config.path_object)
        else:
            point = path_points(
                scene.path,
                p[None],
                config.path_object,
                config.lookahead_m,
                np.array([self.progress]),
                self._arc,
            )
        columns.append((point, np.ones(1, bool)))
        objects = np.concatenate([c[0] for c in columns], axis=0)
        present = np.concatenate([c[1] for c in columns])
        if self._module_of is None or self._module_of.size != present.size:
            module_of = np.concatenate([np.full(c[1].size, m) for m, c in enumerate(columns)])
            self._module_of = module_of.astype(np.int64)
        return objects, present, self._module_of


def _nearest(objects: np.ndarray, removed: np.ndarray, t: int, p: np.ndarray, k: int | None):
    """The ``k`` present objects nearest to ``p`` at sample ``t`` (all, in order, if None),
    padded as absent: positions ``[k, 2]`` and presence ``[k]`` (as the fit chooses them)."""
    present = (removed < 0) | (removed > t)
    if objects.shape[0] == 0:  # k absent columns (none when k is None), as in the fit
        n = 0 if k is None else k
        return np.zeros((n, 2)), np.zeros(n, bool)
    if k is None:
        return objects, present
    current = np.hypot(*(objects - p).T)
    order = np.argsort(np.where(present, current, np.inf), kind="stable")[:k]
    chosen, chosen_present = objects[order], present[order]
    if order.size < k:
        pad = k - order.size
        chosen = np.vstack([chosen, np.zeros((pad, 2))])
        chosen_present = np.concatenate([chosen_present, np.zeros(pad, bool)])
    return chosen, chosen_present
