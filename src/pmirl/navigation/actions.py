"""Egocentric movement actions shared by the navigation fit and the simulator.

Headings are compass-style yaw in degrees, as in the vr-walking data: 0 degrees points to +z,
90 degrees to +x; the unit vector of heading ``h`` is ``(sin h, cos h)`` in ``(x, z)``.
An action turns by ``angle`` degrees relative to the current heading (positive = towards +x from
+z, i.e. clockwise seen from above, "right") and moves ``step_length`` forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def heading_vector(heading_deg) -> np.ndarray:
    """Unit vectors ``[..., 2]`` in ``(x, z)`` of compass headings in degrees."""
    h = np.deg2rad(np.asarray(heading_deg, dtype=np.float64))
    return np.stack([np.sin(h), np.cos(h)], axis=-1)


def heading_of(displacement) -> np.ndarray:
    """Compass heading in degrees, in [0, 360), of displacements ``[..., 2]`` (x, z)."""
    d = np.asarray(displacement, dtype=np.float64)
    return np.mod(np.rad2deg(np.arctan2(d[..., 0], d[..., 1])), 360.0)


def wrap_deg(angle) -> np.ndarray:
    """Angles wrapped to (-180, 180]."""
    a = np.mod(np.asarray(angle, dtype=np.float64) + 180.0, 360.0) - 180.0
    return np.where(a == -180.0, 180.0, a)


@dataclass(frozen=True)
class ActionSet:
    """Turn angles relative to the heading, each followed by a step forward.

    Args:
        n_actions: number of directions (default 7, the thesis's).
        max_turn_deg: the directions span ``[-max_turn_deg, +max_turn_deg]`` evenly
            (default 90: -90, -60, ..., +90 in 30 degree steps).
    """

    n_actions: int = 7
    max_turn_deg: float = 90.0

    def __post_init__(self) -> None:
        if self.n_actions < 1:
            raise ValueError(f"n_actions must be >= 1, got {self.n_actions}")
        if not 0.0 <= self.max_turn_deg <= 180.0:
            raise ValueError(f"max_turn_deg must lie in [0, 180], got {self.max_turn_deg}")
        angles = (
            np.zeros(1)
            if self.n_actions == 1
            else np.linspace(-self.max_turn_deg, self.max_turn_deg, self.n_actions)
        )
        angles.flags.writeable = False  # computed once: a walk asks for it at every step
        object.__setattr__(self, "_angles", angles)

    @property
    def angles_deg(self) -> np.ndarray:
        """``[A]`` turn angles in degrees, left (negative) to right (read-only)."""
        return self._angles

    def nearest(self, turn_deg) -> np.ndarray:
        """Index of the action whose angle is closest to each observed turn (degrees)."""
        turn = wrap_deg(turn_deg)
        diff = np.abs(wrap_deg(turn[..., None] - self.angles_deg))
        return diff.argmin(axis=-1)

    def outcomes(self, position, heading_deg, step_length) -> np.ndarray:
        """Positions ``[..., A, 2]`` reached by each action from ``position [..., 2]``.

        ``heading_deg`` is ``[...]`` and ``step_length`` a scalar or ``[...]``.
        """
        position = np.asarray(position, dtype=np.float64)
        heading = np.asarray(heading_deg, dtype=np.float64)[..., None] + self.angles_deg
        step = np.asarray(step_length, dtype=np.float64)[..., None, None]
        return position[..., None, :] + step * heading_vector(heading)
