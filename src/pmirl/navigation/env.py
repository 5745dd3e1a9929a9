"""A Gymnasium environment of the walking task (thesis section 4.2): path, targets, obstacles.

The walker moves through a :class:`pmirl.navigation.scenes.Scene` with the egocentric actions of
:class:`pmirl.navigation.actions.ActionSet`: each action turns the heading by its angle and then
steps ``step_length`` metres forward. Sample ``t`` is the position after ``t`` steps (sample 0
is the scene's start), the same indexing as a :class:`pmirl.data.trial.Trial`.

Dynamics and rewards (the real experiment's, as measured in :mod:`pmirl.navigation.scenes`):

- A target within the scene's ``target_radius`` of a sample's position is collected: it gives
  ``target_reward`` and is gone from that sample on (its ``removed_at`` is that sample).
- An obstacle within ``obstacle_radius`` is hit: it gives ``obstacle_reward`` (a penalty) and
  disappears, as in the real data, where 147 of the 1525 obstacles vanish, nearly all in the
  tasks where obstacles were to be ignored. Objects already in contact at the start are taken
  by the first step (``removed_at`` 1): sample 0 always shows the whole scene.
- Every step that ends within ``path_radius`` of the path polyline earns ``path_reward``.
- The episode terminates when a step ends within ``end_radius`` of the path's end point
  (earning ``end_reward``) and truncates after ``max_steps`` steps.
- A step that would leave the room stops at the wall (the position is clamped; the heading
  becomes the direction actually moved; ``info["clamped"]``).

The heading is the direction of the last step (the scene's start heading before the first
step), the "displacement" heading of :class:`pmirl.navigation.decisions.NavigationConfig`.

Observation (a float64 ``Box``, names in :data:`OBSERVATION_NAMES`): position ``x, z``, the
compass heading in degrees (0 = +z, 90 = +x), then distance and bearing (degrees relative to
the heading, positive = right) of the nearest present target and the nearest present obstacle,
the distance to the path polyline, and distance and bearing of the path's end point. An absent
object reads as the room's diagonal at bearing 0.

With ``scene=None`` every :meth:`NavigationEnv.reset` draws a new scene with
:func:`pmirl.navigation.scenes.generate_scene` from ``self.np_random``; ``reset(options={"scene":
s})`` walks a given scene. Registered as ``"pmirl/Navigation-v0"``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pmirl.navigation.actions import ActionSet, heading_of, heading_vector, wrap_deg
from pmirl.navigation.scenes import (
    ROOM_M,
    Scene,
    distance_to_segments,
    generate_scene,
    polyline_segments,
)

ENV_ID = "pmirl/Navigation-v0"
STEP_LENGTH_M = 0.19
"""Median step between successive samples in the real data after the thesis cut-offs."""
OBSERVATION_NAMES = (
    "x",
    "z",
    "heading_deg",
    "target_distance",
    "target_bearing_deg",
    "obstacle_distance",
    "obstacle_bearing_deg",
    "path_distance",
    "end_distance",
    "end_bearing_deg",
)


class NavigationEnv(gym.Env):
    """Walk a scene: follow the path, collect targets, avoid obstacles (module docstring).

    Args:
        scene: the scene to walk, or None to draw one per reset.
        action_set: the egocentric actions (default 7, -90..+90 degrees by 30).
        step_length: metres moved per step (default 0.19, the real data's median).
        target_reward: reward of collecting a target.
        obstacle_reward: reward (negative: penalty) of hitting an obstacle.
        path_reward: reward of a step that ends within ``path_radius`` of the path.
        path_radius: how close to the path counts as on it, metres.
        end_reward: reward of reaching the end point.
        end_radius: how close to the end point ends the episode, metres.
        max_steps: steps before the episode is truncated.
        room: room size for drawn scenes (``scene=None``).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scene: Scene | None = None,
        action_set: ActionSet | None = None,
        step_length: float = STEP_LENGTH_M,
        target_reward: float = 1.0,
        obstacle_reward: float = -1.0,
        path_reward: float = 0.05,
        path_radius: float = 0.3,
        end_reward: float = 1.0,
        end_radius: float = 0.3,
        max_steps: int = 500,
        room: tuple[float, float] = ROOM_M,
    ) -> None:
        if scene is not None and not isinstance(scene, Scene):
            raise ValueError(f"scene must be a Scene or None, got {type(scene).__name__}")
        action_set = ActionSet() if action_set is None else action_set
        if not isinstance(action_set, ActionSet):
            raise ValueError(f"action_set must be an ActionSet, got {type(action_set).__name__}")
        for name, value in (("step_length", step_length), ("end_radius", end_radius)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value}")
        if not (np.isfinite(path_radius) and path_radius >= 0):
            raise ValueError(f"path_radius must be >= 0, got {path_radius}")
        if int(max_steps) != max_steps or max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {max_steps}")
        self.scene_fixed = scene
        self.action_set = action_set
        self.step_length = float(step_length)
        self.target_reward = float(target_reward)
        self.obstacle_reward = float(obstacle_reward)
        self.path_reward = float(path_reward)
        self.path_radius = float(path_radius)
        self.end_reward = float(end_reward)
        self.end_radius = float(end_radius)
        self.max_steps = int(max_steps)
        self.room = tuple(map(float, scene.room if scene is not None else room))
        half = np.asarray(self.room) / 2
        far = float(np.hypot(*self.room))
        self._far = far
        low = np.array([-half[0], -half[1], 0.0, 0.0, -180.0, 0.0, -180.0, 0.0, 0.0, -180.0])
        high = np.array([half[0], half[1], 360.0, far, 180.0, far, 180.0, far, far, 180.0])
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_space = spaces.Discrete(action_set.n_actions)
        self.scene: Scene | None = None

    # ----- state -----------------------------------------------------------------------------
    @property
    def position(self) -> np.ndarray:
        """``[2]`` the current position."""
        return self._positions[-1].copy()

    @property
    def positions(self) -> np.ndarray:
        """``[t + 1, 2]`` the positions of samples 0 .. t."""
        return np.asarray(self._positions)

    @property
    def t(self) -> int:
        """Steps taken (the current sample's index)."""
        return len(self._positions) - 1

    def targets_present(self) -> np.ndarray:
        return self.target_removed_at < 0

    def obstacles_present(self) -> np.ndarray:
        return self.obstacle_removed_at < 0

    def _nearest(self, objects: np.ndarray, present: np.ndarray) -> tuple[float, float]:
        if not present.any():
            return self._far, 0.0
        rel = objects[present] - self._positions[-1]
        d = np.hypot(rel[:, 0], rel[:, 1])
        i = int(d.argmin())
        return float(min(d[i], self._far)), self._bearing(rel[i])

    def _bearing(self, rel: np.ndarray) -> float:
        if not np.any(rel):
            return 0.0
        return float(wrap_deg(heading_of(rel) - self.heading_deg))

    def _observation(self) -> np.ndarray:
        scene = self.scene
        x, z = self._positions[-1]
        target = self._nearest(scene.targets, self.targets_present())
        obstacle = self._nearest(scene.obstacles, self.obstacles_present())
        path_d = float(distance_to_segments(self._positions[-1], self._segments)[0])
        end_rel = scene.end - self._positions[-1]
        obs = np.array(
            [
                x,
                z,
                self.heading_deg,
                *target,
                *obstacle,
                min(path_d, self._far),
                min(float(np.hypot(*end_rel)), self._far),
                self._bearing(end_rel),
            ],
            dtype=np.float64,
        )
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def _contacts(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        scene = self.scene
        t_hit = (
            self.targets_present() & (np.hypot(*(scene.targets - point).T) <= scene.target_radius)
            if len(scene.targets)
            else np.zeros(0, bool)
        )
        o_hit = (
            self.obstacles_present()
            & (np.hypot(*(scene.obstacles - point).T) <= scene.obstacle_radius)
            if len(scene.obstacles)
            else np.zeros(0, bool)
        )
        return t_hit, o_hit

    # ----- Gymnasium API ----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        """Start an episode at the scene's start; ``options={"scene": s}`` walks scene ``s``."""
        super().reset(seed=seed)
        scene = (options or {}).get("scene", self.scene_fixed)
        if scene is None:
            scene = generate_scene(self.np_random, room=self.room)
        if not isinstance(scene, Scene):
            raise ValueError(f"options['scene'] must be a Scene, got {type(scene).__name__}")
        if np.any(np.abs(np.asarray(scene.room) - np.asarray(self.room)) > 1e-9):
            raise ValueError(
                f"scene room {scene.room} differs from the environment's room {self.room} "
                "(the observation space depends on it)"
            )
        self.scene = scene
        self._segments = polyline_segments(scene.path)
        self._positions = [np.asarray(scene.start, dtype=np.float64).copy()]
        self.heading_deg = float(np.mod(scene.start_heading_deg, 360.0)) % 360.0
        self.target_removed_at = np.full(len(scene.targets), -1, dtype=np.int64)
        self.obstacle_removed_at = np.full(len(scene.obstacles), -1, dtype=np.int64)
        self._done = False
        return self._observation(), {"t": 0}

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        reward, terminated, truncated, info = self.advance(action)
        return self._observation(), reward, terminated, truncated, info

    def _action_index(self, action) -> int:
        """``action`` as an index of the action set; a ValueError naming it if it is not one.

        A Python ``int`` (what the walkers pass) is checked against the range directly:
        ``action_space.contains`` converts it to a NumPy integer first, a cost per step.
        """
        if type(action) is int:
            valid = 0 <= action < self.action_space.n
        else:
            valid = bool(self.action_space.contains(action))
        if not valid:
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        return int(action)

    def advance(self, action) -> tuple[float, bool, bool, dict]:
        """:meth:`step` without the observation: ``(reward, terminated, truncated, info)``.

        For walkers that read the state elsewhere (:func:`pmirl.navigation.simulate.walk`):
        the observation costs about as much as the step itself.
        """
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode is over: call reset()")
        index = self._action_index(action)
        scene = self.scene
        start = self._positions[-1]
        heading = self.heading_deg + float(self.action_set.angles_deg[index])
        wanted = start + self.step_length * heading_vector(heading)
        half = np.asarray(self.room) / 2
        point = np.clip(wanted, -half, half)
        clamped = bool(np.any(point != wanted))
        moved = point - start
        if np.any(moved):  # the heading is the direction of the step actually taken
            self.heading_deg = float(heading_of(moved))
        self._positions.append(point)
        t = self.t
        t_hit, o_hit = self._contacts(point)
        if t == 1:  # objects touching the start are taken by the first step
            t0, o0 = self._contacts(start)
            t_hit, o_hit = t_hit | t0, o_hit | o0
        self.target_removed_at[t_hit] = t
        self.obstacle_removed_at[o_hit] = t
        on_path = bool(distance_to_segments(point, self._segments)[0] <= self.path_radius)
        at_end = bool(np.hypot(*(point - scene.end)) <= self.end_radius)
        reward = (
            self.target_reward * int(t_hit.sum())
            + self.obstacle_reward * int(o_hit.sum())
            + self.path_reward * on_path
            + self.end_reward * at_end
        )
        terminated = at_end
        truncated = (not terminated) and t >= self.max_steps
        self._done = terminated or truncated
        info = {
            "t": t,
            "collected": np.flatnonzero(t_hit),
            "hit": np.flatnonzero(o_hit),
            "on_path": on_path,
            "clamped": clamped,
        }
        return float(reward), terminated, truncated, info


def register_env() -> None:
    """Register :data:`ENV_ID` with Gymnasium (once; importing this module does it)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="pmirl.navigation.env:NavigationEnv")


register_env()
