"""The in-memory form of one walking trial, shared by every reader, writer and domain.

A :class:`Trial` holds the agent's samples and the scene it walked through. Objects that can
disappear during the trial (a collected target, an obstacle the subject walked into) carry the
index of the first sample at which they are gone (``removed_at``; ``-1`` for never removed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

OBJECT_KINDS = ("target", "obstacle", "path")
DEFAULT_CUTOFFS = (5, 15)
"""Samples dropped at the start and at the end of each trial, ``(drop_first, drop_last)``, by
every reader unless told otherwise: the thesis's 5 and 15 (Section 4.2), where the subject sets
off and slows down at the end point. An analysis setting, the same for every file format
(:mod:`pmirl.data.cutoffs`)."""
ARRAY_FIELDS = (
    "t",
    "position",
    "heading_deg",
    "targets",
    "target_removed_at",
    "obstacles",
    "obstacle_removed_at",
    "path",
    "end",
    "target_radius",
    "obstacle_radius",
)
"""The fields of :class:`Trial` that hold arrays (or None): its samples and its scene."""


@dataclass(frozen=True)
class Trial:
    """One trial: samples of the agent plus its scene.

    Attributes:
        subject: subject identifier (e.g. ``"25"``).
        trial: trial number within the subject.
        task: task or condition number (1 to 4 in the vr-walking data).
        t: ``[T]`` sample indices (or times), strictly increasing.
        position: ``[T, 2]`` agent positions ``(x, z)`` in metres.
        heading_deg: ``[T]`` recorded heading in degrees (compass yaw, 0 = +z, 90 = +x), or None.
        targets: ``[n_t, 2]`` target positions.
        target_removed_at: ``[n_t]`` first sample index at which each target is gone, -1 if never.
        obstacles: ``[n_o, 2]`` obstacle positions.
        obstacle_removed_at: ``[n_o]`` as for targets.
        path: ``[P, 2]`` ordered path waypoints, oriented to end at ``end``.
        end: ``[2]`` end point of the path, or None.
        target_radius / obstacle_radius: optional per-object radii, ``[n]`` or None.
        source: where the trial came from (file name), for error messages.
    """

    subject: str
    trial: int
    task: int
    t: np.ndarray
    position: np.ndarray
    heading_deg: np.ndarray | None
    targets: np.ndarray
    target_removed_at: np.ndarray
    obstacles: np.ndarray
    obstacle_removed_at: np.ndarray
    path: np.ndarray
    end: np.ndarray | None = None
    target_radius: np.ndarray | None = None
    obstacle_radius: np.ndarray | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"{self.source or 'trial'} (subject {self.subject}, trial {self.trial})"
        pos = np.asarray(self.position, dtype=np.float64).reshape(-1, 2)
        t = np.asarray(self.t, dtype=np.float64)
        if t.shape != (pos.shape[0],):
            raise ValueError(f"{where}: t has {t.shape} entries for {pos.shape[0]} positions")
        if np.isnan(pos).any() or np.isnan(t).any():
            raise ValueError(f"{where}: NaN in samples")
        if t.size > 1 and (np.diff(t) <= 0).any():
            i = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise ValueError(f"{where}: sample times not increasing at sample {i + 1}")
        for name in ("targets", "obstacles", "path"):
            arr = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1, 2)
            if np.isnan(arr).any():
                raise ValueError(f"{where}: NaN in {name}")
            object.__setattr__(self, name, arr)
        for name, objs in (("target", self.targets), ("obstacle", self.obstacles)):
            removed = np.asarray(getattr(self, f"{name}_removed_at"), dtype=np.int64).reshape(-1)
            if removed.shape != (objs.shape[0],):
                raise ValueError(
                    f"{where}: {name}_removed_at has {removed.size} entries for {objs.shape[0]} "
                    f"{name}s"
                )
            object.__setattr__(self, f"{name}_removed_at", removed)
            radius = getattr(self, f"{name}_radius")
            if radius is not None:
                radius = np.asarray(radius, dtype=np.float64).reshape(-1)
                if radius.shape != (objs.shape[0],):
                    raise ValueError(f"{where}: {name}_radius does not match the {name}s")
                object.__setattr__(self, f"{name}_radius", radius)
        if self.heading_deg is not None:
            heading = np.asarray(self.heading_deg, dtype=np.float64).reshape(-1)
            if heading.shape != t.shape:
                raise ValueError(
                    f"{where}: heading_deg has {heading.size} entries, expected {t.size}"
                )
            object.__setattr__(self, "heading_deg", heading)
        if self.end is not None:
            object.__setattr__(self, "end", np.asarray(self.end, dtype=np.float64).reshape(2))
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "subject", str(self.subject))
        object.__setattr__(self, "trial", int(self.trial))
        object.__setattr__(self, "task", int(self.task))

    @property
    def n_samples(self) -> int:
        return self.position.shape[0]

    def targets_present(self, sample: int) -> np.ndarray:
        """Bool mask of the targets that still exist at ``sample``."""
        r = self.target_removed_at
        return (r < 0) | (r > sample)

    def obstacles_present(self, sample: int) -> np.ndarray:
        """Bool mask of the obstacles that still exist at ``sample``."""
        r = self.obstacle_removed_at
        return (r < 0) | (r > sample)


@dataclass(frozen=True)
class ReadReport:
    """What a reader used and what it excluded, and why (nothing is dropped silently).

    Attributes:
        n_files: files read (for tables: trials read).
        n_samples_read: samples in the input.
        n_samples_used: samples kept.
        excluded: reason -> number of samples excluded for that reason.
        notes: free-text remarks (e.g. paths re-oriented to finish at the end point).
        trials_excluded: reason -> number of whole trials excluded for that reason.
        cutoffs: the ``(drop_first, drop_last)`` applied to every trial.
    """

    n_files: int
    n_samples_read: int
    n_samples_used: int
    excluded: dict[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    trials_excluded: dict[str, int] = field(default_factory=dict)
    cutoffs: tuple[int, int] = DEFAULT_CUTOFFS

    def summary(self) -> str:
        parts = [
            f"read {self.n_files} files, {self.n_samples_read} samples; used {self.n_samples_used}"
        ]
        parts.append(f"cut-offs: first {self.cutoffs[0]} and last {self.cutoffs[1]} samples")
        for reason, count in self.trials_excluded.items():
            parts.append(f"excluded {count} trials: {reason}")
        for reason, count in self.excluded.items():
            parts.append(f"excluded {count} samples: {reason}")
        return "; ".join(parts)

    def to_dict(self) -> dict:
        """Every count of the report, JSON-ready (for results: what the analysis used)."""
        return {
            "n_files": self.n_files,
            "n_samples_read": self.n_samples_read,
            "n_samples_used": self.n_samples_used,
            "cutoffs": {"drop_first": self.cutoffs[0], "drop_last": self.cutoffs[1]},
            "trials_excluded": dict(self.trials_excluded),
            "samples_excluded": dict(self.excluded),
            "notes": list(self.notes),
        }
