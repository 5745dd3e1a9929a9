"""Reader and writer for the human virtual-reality walking data (thesis Section 4.2).

Layout: a folder of ``subjNN/NN_TRIAL_TASK.data`` files (one file per trial), a folder of
``.data`` files directly, or a single file. Each line is one sample::

    t#agentX,agentZ,angleDeg#tx,tz;tx,tz;...;#ox,oz;...;#px,pz;...;#elevX,elevZ

``t`` is the sample index, ``agentX,agentZ`` the subject's floor position in metres,
``angleDeg`` a compass-style heading (0 deg = +z, 90 deg = +x), then the targets, obstacles and
path waypoints still listed at that sample (``;``-separated ``x,z`` pairs, a trailing ``;``
ends a list, an empty field is an empty list), and the end point of the path (``elev``).
Coordinates are rounded to 1 mm.

Conventions this reader applies (all counted in the :class:`~pmirl.data.trial.ReadReport`):

- Objects (targets, obstacles) are matched across rows by their coordinates rounded to 1 mm.
  A trial's object list is the union of the objects listed in it; ``removed_at`` is the first
  sample at which an object is no longer listed (``-1``: never). Collected targets disappear,
  and so do obstacles the subject walks into. An object that appears after the trial's first
  row, or reappears after disappearing, is an error (it never happens in the real data).
- The path is oriented to finish at the end point (about half the files list it from the far
  end). An end point of ``(-100, -100)`` means "not recorded": the path is then oriented to
  finish at the endpoint nearest the subject's last position, and ``Trial.end`` is None.
  Path waypoints equal to ``(-100, -100)`` are the same marker and are dropped (with a note).
- A file whose path or end point changes part-way holds several trials run back to back (the
  real file ``subj25/25_40_4.data`` holds three: the path, the end point and every object
  change at rows 107 and 222, and subject 25 has no files for trials 41 and 42). Each such
  scene becomes its own :class:`Trial`, numbered ``TRIAL``, ``TRIAL + 1``, ...; a number that
  another file of the subject already uses is an error.
- The heading is the file's angle. A NaN angle is accepted only on the first two lines (where
  no step t-2 -> t-1 exists; ``subj25/25_39_4.data`` line 1 has one) and replaced by the
  direction of the first step, with a note; elsewhere it is an error. On the real data the
  angle equals the direction of the step from row t-2 to row t-1, ``atan2(dx, dz)`` in
  degrees, to within the 1 mm rounding of the positions (see :func:`heading_consistency`).
- The thesis drops the first 5 and the last 15 samples of each trial (``drop_first``,
  ``drop_last``, default :data:`~pmirl.data.trial.DEFAULT_CUTOFFS` as for every format,
  :mod:`pmirl.data.cutoffs`); the reader applies the cut-offs and records them in
  ``ReadReport.excluded`` and in each trial's ``meta``; a trial too short for them is excluded
  and counted. Zero-length steps (standing still) are kept and counted.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pmirl.atomic import atomic_write_text
from pmirl.data.cutoffs import apply_cutoffs, cut_trials, cutoff_exclusions  # noqa: F401 (re-exported)
from pmirl.data.trial import DEFAULT_CUTOFFS, ReadReport, Trial

FILE_PATTERN = re.compile(r"^(?P<subject>[A-Za-z0-9]+)_(?P<trial>\d+)_(?P<task>\d+)\.data$")
SUBJECT_FOLDER = re.compile(r"^subj(?P<subject>[A-Za-z0-9]+)$")
MISSING_END = (-100.0, -100.0)
THESIS_DROP_FIRST, THESIS_DROP_LAST = DEFAULT_CUTOFFS
ROUNDING_M = 0.001
N_FIELDS = 6

Point = tuple[float, float]
Key = tuple[int, int]


@dataclasses.dataclass(frozen=True)
class _Rows:
    """The parsed rows of one ``.data`` file (before it is split into trials)."""

    path: Path
    subject: str
    trial: int
    task: int
    t: np.ndarray
    position: np.ndarray
    heading: np.ndarray
    targets: list[list[Point]]
    obstacles: list[list[Point]]
    waypoints: list[tuple[Point, ...]]
    end: list[Point]
    nan_headings: int = 0


def _key(point: Point) -> Key:
    """Identity of an object: its coordinates rounded to 1 mm."""
    return (round(point[0] / ROUNDING_M), round(point[1] / ROUNDING_M))


def _number(text: str, where: str, what: str, allow_nan: bool = False) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: malformed number {text!r} in {what}") from None
    if not math.isfinite(value) and not (allow_nan and math.isnan(value)):
        raise ValueError(f"{where}: {text!r} (NaN or infinite) in {what}")
    return value


MAX_COORDINATE_M = 1e12
"""Coordinates beyond this (in metres) are refused: not a position in any room, and objects'
identities (:func:`_key`, in millimetres) overflow near 1e305."""


def _coordinate(text: str, where: str, what: str) -> float:
    value = _number(text, where, what)
    if abs(value) > MAX_COORDINATE_M:
        raise ValueError(f"{where}: {text!r} in {what} is beyond {MAX_COORDINATE_M:g} m")
    return value


def _point(text: str, where: str, what: str) -> Point:
    parts = text.split(",")
    if len(parts) != 2:
        raise ValueError(f"{where}: expected 'x,z' in {what}, got {text!r}")
    return (_coordinate(parts[0], where, what), _coordinate(parts[1], where, what))


def _points(text: str, where: str, what: str) -> list[Point]:
    items = text.split(";")
    if items and items[-1] == "":
        items = items[:-1]
    if any(item == "" for item in items):
        raise ValueError(f"{where}: empty entry in the {what} list {text!r}")
    return [_point(item, where, what) for item in items]


def _path_points(text: str, where: str, what: str) -> tuple[Point, ...]:
    return tuple(_points(text, where, what))


def parse_file_name(path: Path) -> tuple[str, int, int]:
    """Subject, trial and task from a ``NN_TRIAL_TASK.data`` file name.

    Raises:
        ValueError: the name does not match, or the ``subjNN`` folder names another subject.
    """
    match = FILE_PATTERN.match(path.name)
    if match is None:
        raise ValueError(f"{path}: file name does not match NN_TRIAL_TASK.data")
    subject = match["subject"]
    folder = SUBJECT_FOLDER.match(path.parent.name)
    if folder is not None and folder["subject"] != subject:
        raise ValueError(f"{path}: file of subject {subject} in folder {path.parent.name}")
    return subject, int(match["trial"]), int(match["task"])


def _parse_rows(path: Path) -> _Rows:
    """Parse and validate every line of one ``.data`` file."""
    subject, trial, task = parse_file_name(path)
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not a text file ({error})") from None
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ValueError(f"{path}: empty file")
    t, position, heading = [], [], []
    targets, obstacles, waypoints, end = [], [], [], []
    # The object lists repeat from line to line: a text parsed once is the same list object in
    # every later row (no row mutates them), which _objects and _scene_bounds use to skip rows.
    parsed: dict[tuple[str, str], Any] = {}

    def listed(text: str, where: str, what: str, parse: Callable[..., Any]) -> Any:
        if (what, text) not in parsed:
            parsed[what, text] = parse(text, where, what)
        return parsed[what, text]

    for number, line in enumerate(lines, start=1):
        where = f"{path}:{number}"
        fields = line.strip().split("#")
        if len(fields) != N_FIELDS:
            raise ValueError(
                f"{where}: expected {N_FIELDS} '#'-separated fields "
                f"(t#x,z,angle#targets#obstacles#path#endX,endZ), got {len(fields)}"
            )
        if not re.fullmatch(r"-?\d+", fields[0]):
            raise ValueError(f"{where}: malformed sample index t {fields[0]!r}")
        t.append(int(fields[0]))
        if len(t) > 1 and t[-1] <= t[-2]:
            kind = "duplicate" if t[-1] == t[-2] else "decreasing"
            raise ValueError(f"{where}: {kind} sample index t = {t[-1]} after {t[-2]}")
        agent = fields[1].split(",")
        if len(agent) != 3:
            raise ValueError(f"{where}: expected 'x,z,angle' for the agent, got {fields[1]!r}")
        position.append(
            (_coordinate(agent[0], where, "agent x"), _coordinate(agent[1], where, "agent z"))
        )
        heading.append(_number(agent[2], where, "agent angle", allow_nan=number <= 2))
        targets.append(listed(fields[2], where, "targets", _points))
        obstacles.append(listed(fields[3], where, "obstacles", _points))
        waypoints.append(listed(fields[4], where, "path", _path_points))
        end.append(listed(fields[5], where, "end point", _point))
    heading = np.asarray(heading, dtype=np.float64)
    n_nan = int(np.isnan(heading).sum())
    if n_nan:
        heading = np.where(np.isnan(heading), previous_step_heading_deg(position), heading)
    return _Rows(
        path=path,
        subject=subject,
        trial=trial,
        task=task,
        t=np.asarray(t, dtype=np.float64),
        position=np.asarray(position, dtype=np.float64).reshape(-1, 2),
        heading=heading,
        nan_headings=n_nan,
        targets=targets,
        obstacles=obstacles,
        waypoints=waypoints,
        end=end,
    )


def _scene_bounds(rows: _Rows) -> list[tuple[int, int]]:
    """Row ranges ``[start, stop)`` over which the path and the end point stay the same."""
    keys, previous = [], None
    for w, e in zip(rows.waypoints, rows.end, strict=True):
        same = previous is not None and w is previous[0] and e is previous[1]
        keys.append(keys[-1] if same else (tuple(_key(p) for p in w), _key(e)))
        previous = (w, e)
    starts = [0] + [i for i in range(1, len(keys)) if keys[i] != keys[i - 1]]
    return list(zip(starts, starts[1:] + [len(keys)], strict=True))


def _objects(
    listed: list[list[Point]], start: int, stop: int, path: Path, kind: str
) -> tuple[np.ndarray, np.ndarray]:
    """Union of the objects listed in rows ``[start, stop)`` and the row each disappears at.

    Returns:
        ``(positions [n, 2], removed_at [n])``, ``removed_at`` relative to ``start``, -1: never.
    """
    first: dict[Key, Point] = {}
    for point in listed[start]:
        if _key(point) in first:
            raise ValueError(f"{path}:{start + 1}: {kind} {point} listed twice")
        first[_key(point)] = point
    removed: dict[Key, int] = {}
    for row in range(start + 1, stop):
        if listed[row] is listed[row - 1]:
            continue  # the same text as the row before: nothing appears or disappears
        current = [_key(p) for p in listed[row]]
        if len(set(current)) != len(current):
            raise ValueError(f"{path}:{row + 1}: a {kind} is listed twice")
        for key, point in zip(current, listed[row], strict=True):
            if key not in first:
                raise ValueError(
                    f"{path}:{row + 1}: {kind} {point} first listed here, not at the trial's "
                    f"first line {start + 1} (objects may only disappear during a trial)"
                )
            if key in removed:
                raise ValueError(
                    f"{path}:{row + 1}: {kind} {point} reappears after disappearing at line "
                    f"{start + removed[key] + 1}"
                )
        present = set(current)
        for key in first:
            if key not in removed and key not in present:
                removed[key] = row - start
    positions = np.asarray(list(first.values()), dtype=np.float64).reshape(-1, 2)
    removed_at = np.asarray([removed.get(key, -1) for key in first], dtype=np.int64)
    return positions, removed_at


def _orient_path(waypoints: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, bool]:
    """Order the waypoints so that the last is the endpoint nearest ``end``."""
    if waypoints.shape[0] < 2:
        return waypoints, False
    if np.linalg.norm(waypoints[0] - end) < np.linalg.norm(waypoints[-1] - end):
        return waypoints[::-1].copy(), True
    return waypoints, False


def _scene_trial(rows: _Rows, start: int, stop: int, trial: int) -> Trial:
    """Build the :class:`Trial` for rows ``[start, stop)`` of a parsed file."""
    targets, target_removed = _objects(rows.targets, start, stop, rows.path, "target")
    obstacles, obstacle_removed = _objects(rows.obstacles, start, stop, rows.path, "obstacle")
    listed = rows.waypoints[start]
    kept = [p for p in listed if _key(p) != _key(MISSING_END)]
    waypoints = np.asarray(kept, dtype=np.float64).reshape(-1, 2)
    end_recorded = rows.end[start] != MISSING_END
    end = np.asarray(rows.end[start] if end_recorded else rows.position[stop - 1])
    path, reversed_ = _orient_path(waypoints, end)
    source = (
        str(rows.path)
        if (start, stop) == (0, len(rows.t))
        else (f"{rows.path} (lines {start + 1}-{stop})")
    )
    return Trial(
        subject=rows.subject,
        trial=trial,
        task=rows.task,
        t=rows.t[start:stop],
        position=rows.position[start:stop],
        heading_deg=rows.heading[start:stop],
        targets=targets,
        target_removed_at=target_removed,
        obstacles=obstacles,
        obstacle_removed_at=obstacle_removed,
        path=path,
        end=end if end_recorded else None,
        source=source,
        meta={
            "format": "vr-walking",
            "file": str(rows.path),
            "file_trial": rows.trial,
            "lines": (start + 1, stop),
            "path_reversed": reversed_,
            "end_recorded": end_recorded,
            "path_markers_dropped": len(listed) - len(kept),
        },
    )


def previous_step_heading_deg(position: np.ndarray) -> np.ndarray:
    """Heading at each sample as the direction of the step from sample t-2 to sample t-1.

    The convention of the vr-walking files: compass yaw ``atan2(dx, dz)`` in degrees in
    ``[0, 360)`` (0 = +z, 90 = +x). Samples 0 and 1 take the direction of the first non-zero
    step; a zero-length step keeps the previous heading; no movement at all gives 0.

    Args:
        position: ``[T, 2]`` positions ``(x, z)``.

    Returns:
        ``[T]`` headings in degrees.
    """
    position = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    step = np.diff(position, axis=0)
    moving = np.any(step != 0, axis=1)
    direction = np.degrees(np.arctan2(step[:, 0], step[:, 1])) % 360.0
    heading = np.zeros(position.shape[0])
    current = direction[np.flatnonzero(moving)[0]] if moving.any() else 0.0
    heading[: min(2, heading.size)] = current
    for t in range(2, heading.size):
        if moving[t - 2]:
            current = direction[t - 2]
        heading[t] = current
    return heading


def heading_consistency(
    position: np.ndarray, heading_deg: np.ndarray, tolerance_deg: float = 0.5
) -> dict[str, int]:
    """Check the claim that ``heading[t]`` is the direction of the step from t-2 to t-1.

    Args:
        position: ``[T, 2]`` positions (rounded to 1 mm in the vr-walking files).
        heading_deg: ``[T]`` recorded headings.
        tolerance_deg: agreement tolerance in degrees.

    Returns:
        ``checked`` (rows t >= 2 whose step t-2 -> t-1 is non-zero), ``zero_step`` (rows
        skipped for a zero-length step), ``within_tolerance``, and ``within_rounding``: rows
        whose difference is within what rounding both positions to 1 mm can cause,
        ``asin(1.5 mm / step length)`` (plus 0.001 deg for the rounding of the angle).
    """
    position = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    heading_deg = np.asarray(heading_deg, dtype=np.float64).reshape(-1)
    step = np.diff(position, axis=0)[:-1]
    if step.shape[0] == 0:
        return {"checked": 0, "zero_step": 0, "within_tolerance": 0, "within_rounding": 0}
    length = np.hypot(step[:, 0], step[:, 1])
    moving = length > 0
    predicted = np.degrees(np.arctan2(step[:, 0], step[:, 1]))
    difference = np.abs((heading_deg[2:] - predicted + 180.0) % 360.0 - 180.0)[moving]
    bound = np.degrees(np.arcsin(np.minimum(1.0, 1.5 * ROUNDING_M / length[moving]))) + 0.001
    return {
        "checked": int(moving.sum()),
        "zero_step": int((~moving).sum()),
        "within_tolerance": int((difference <= tolerance_deg).sum()),
        "within_rounding": int((difference <= np.maximum(bound, tolerance_deg)).sum()),
    }


def find_data_files(path: str | Path) -> list[Path]:
    """The ``.data`` files of a vr-walking data set: a file, a folder, or subject folders.

    Raises:
        ValueError: the path does not exist, or holds no ``.data`` file.
    """
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise ValueError(f"{path}: no such file or folder")
    files = sorted({*path.glob("*.data"), *path.glob("*/*.data")})
    files = [f for f in files if f.is_file()]
    if not files:
        raise ValueError(f"{path}: no .data files in the folder or its subject folders")
    return files


def _matches(value: str | int, allowed: set[str] | None) -> bool:
    if allowed is None:
        return True
    text = str(value)
    return text in allowed or (text.isdigit() and str(int(text)) in allowed)


def _normalise(values: Iterable[str | int] | str | int | None) -> set[str] | None:
    if values is None:
        return None
    if isinstance(values, str | int):
        values = [values]
    return {str(int(v)) if str(v).isdigit() else str(v) for v in values}


def read_vr_walking(
    path: str | Path,
    subjects: Iterable[str | int] | None = None,
    tasks: Iterable[int] | None = None,
    drop_first: int = THESIS_DROP_FIRST,
    drop_last: int = THESIS_DROP_LAST,
) -> tuple[list[Trial], ReadReport]:
    """Read vr-walking trials, validate them and apply the thesis cut-offs.

    Args:
        path: a ``.data`` file, a folder of them, or a folder of ``subjNN`` folders.
        subjects: subjects to read (e.g. ``[25, "26"]``); None reads all.
        tasks: tasks to read (1 to 4); None reads all.
        drop_first: samples dropped at the start of each trial (thesis: 5).
        drop_last: samples dropped at the end of each trial (thesis: 15).

    Returns:
        The trials, sorted by subject and trial, and a report of what was used and excluded.

    Raises:
        ValueError: naming the file and line, for a malformed file name or line, a missing
            field, a NaN, a non-increasing sample index, an object that appears or reappears
            during a trial, a duplicate trial, a folder with no (matching) ``.data`` file, or
            no trial long enough for the cut-offs (shorter trials are excluded and counted).
    """
    subject_set, task_set = _normalise(subjects), _normalise(tasks)
    files = find_data_files(path)
    selected = []
    for file in files:
        subject, _, task = parse_file_name(file)
        if _matches(subject, subject_set) and _matches(task, task_set):
            selected.append(file)
    if not selected:
        raise ValueError(f"{path}: no .data file matches subjects={subjects} tasks={tasks}")
    parsed = [_parse_rows(file) for file in selected]
    trials, notes = _split_into_trials(parsed)
    n_read = sum(trial.n_samples for trial in trials)
    notes += _data_notes(trials)
    n_found = len(trials)
    cut = cut_trials(trials, drop_first, drop_last)
    trials = cut.trials
    n_used = sum(trial.n_samples for trial in trials)
    used_zero = sum(int((np.diff(tr.position, axis=0) == 0).all(axis=1).sum()) for tr in trials)
    notes.append(f"zero-length steps within the used samples: {used_zero} (kept)")
    report = ReadReport(
        n_files=len(selected),
        n_samples_read=n_read,
        n_samples_used=n_used,
        excluded=cut.excluded,
        notes=(f"{n_found} trials from {len(selected)} files", *cut.notes, *notes),
        trials_excluded=cut.trials_excluded,
        cutoffs=(int(drop_first), int(drop_last)),
    )
    return trials, report


def _split_into_trials(parsed: Sequence[_Rows]) -> tuple[list[Trial], list[str]]:
    """One trial per scene of each file; checks that (subject, trial) is unique."""
    trials: list[Trial] = []
    notes: list[str] = []
    owner: dict[tuple[str, int], Path] = {(r.subject, r.trial): r.path for r in parsed}
    if len(owner) != len(parsed):
        seen: dict[tuple[str, int], Path] = {}
        for rows in parsed:
            key = (rows.subject, rows.trial)
            if key in seen:
                raise ValueError(
                    f"{rows.path}: subject {key[0]} trial {key[1]} also in {seen[key]}"
                )
            seen[key] = rows.path
    for rows in parsed:
        if rows.nan_headings:
            notes.append(
                f"{rows.path}: {rows.nan_headings} NaN angle(s) in the first two lines (no step "
                "t-2 -> t-1 exists there) replaced by the direction of the first step"
            )
        bounds = _scene_bounds(rows)
        if len(bounds) > 1:
            numbers = [rows.trial + k for k in range(len(bounds))]
            for number in numbers[1:]:
                other = owner.get((rows.subject, number))
                if other is not None:
                    raise ValueError(
                        f"{rows.path}: the path changes at line {bounds[1][0] + 1} (several "
                        f"trials in one file), but trial number {number} is taken by {other}"
                    )
                owner[(rows.subject, number)] = rows.path
            spans = ", ".join(f"lines {a + 1}-{b}" for a, b in bounds)
            notes.append(
                f"{rows.path}: path and end point change part-way: {len(bounds)} trials "
                f"({spans}) read as trials {', '.join(map(str, numbers))}"
            )
        else:
            numbers = [rows.trial]
        for (start, stop), number in zip(bounds, numbers, strict=True):
            trial = _scene_trial(rows, start, stop, number)
            if not trial.meta["end_recorded"]:
                notes.append(
                    f"{trial.source}: end point not recorded (-100, -100); path oriented to "
                    "finish nearest the subject's last position; Trial.end is None"
                )
            if trial.meta["path_markers_dropped"]:
                notes.append(
                    f"{trial.source}: {trial.meta['path_markers_dropped']} path waypoints "
                    "(-100, -100) ('not recorded' marker) dropped"
                )
            trials.append(trial)
    trials.sort(key=trial_sort_key)
    return trials, notes


def trial_sort_key(trial: Trial) -> tuple[tuple[int, int | str], int]:
    """Sort key for trials: numeric subjects first (by number), then by trial number."""
    subject = trial.subject
    return ((0, int(subject)) if subject.isdigit() else (1, subject)), trial.trial


def _data_notes(trials: Sequence[Trial]) -> list[str]:
    """Counts over all rows (before the cut-offs) for the report."""
    reversed_ = sum(bool(tr.meta.get("path_reversed")) for tr in trials)
    n_targets = sum(tr.targets.shape[0] for tr in trials)
    n_obstacles = sum(tr.obstacles.shape[0] for tr in trials)
    gone_targets = sum(int((tr.target_removed_at >= 0).sum()) for tr in trials)
    gone_obstacles = sum(int((tr.obstacle_removed_at >= 0).sum()) for tr in trials)
    zero = {
        f"{tr.subject}_{tr.trial}": int((np.diff(tr.position, axis=0) == 0).all(axis=1).sum())
        for tr in trials
    }
    steps = [np.hypot(*np.diff(tr.position, axis=0).T) for tr in trials]
    short = sum(int((s < 0.01).sum()) for s in steps)
    with_end = [tr for tr in trials if tr.end is not None]
    end_at_path = sum(
        tr.path.shape[0] > 0 and float(np.linalg.norm(tr.path[-1] - tr.end)) <= ROUNDING_M
        for tr in with_end
    )
    check = {"checked": 0, "zero_step": 0, "within_tolerance": 0, "within_rounding": 0}
    for tr in trials:
        for name, count in heading_consistency(tr.position, tr.heading_deg).items():
            check[name] += count
    percent = 100.0 * check["within_tolerance"] / max(1, check["checked"])
    worst = ", ".join(f"{k}: {v}" for k, v in sorted(zero.items(), key=lambda kv: -kv[1]) if v)
    return [
        f"paths reversed to finish at the end point: {reversed_} of {len(trials)}",
        f"targets disappearing during the trial: {gone_targets} of {n_targets}",
        f"obstacles disappearing during the trial: {gone_obstacles} of {n_obstacles}",
        f"end point equals the path's last waypoint (to 1 mm) in {end_at_path} of "
        f"{len(with_end)} trials with a recorded end point",
        f"zero-length steps in all rows: {sum(zero.values())} ({worst or 'none'}); "
        f"steps shorter than 1 cm: {short} of {sum(s.size for s in steps)}",
        "heading = direction of the step from row t-2 to row t-1 (atan2(dx, dz)) within 0.5 deg "
        f"at {check['within_tolerance']} of {check['checked']} rows with a non-zero step "
        f"({percent:.1f}%); within the 1 mm rounding bound at {check['within_rounding']}; "
        f"{check['zero_step']} rows follow a zero-length step",
    ]


def _format(value: float) -> str:
    return repr(float(value))


def _format_points(points: np.ndarray) -> str:
    return "".join(f"{_format(x)},{_format(z)};" for x, z in points)


def _check_writable(trial: Trial) -> None:
    where = f"{trial.source or 'trial'} (subject {trial.subject}, trial {trial.trial})"
    if FILE_PATTERN.match(f"{trial.subject}_{trial.trial}_{trial.task}.data") is None:
        raise ValueError(f"{where}: subject {trial.subject!r} is not alphanumeric")
    if not np.all(trial.t == np.round(trial.t)):
        raise ValueError(f"{where}: the vr-walking format needs integer sample indices t")
    if trial.target_radius is not None or trial.obstacle_radius is not None:
        raise ValueError(f"{where}: the vr-walking format cannot store radii; use write_table")
    n = trial.n_samples
    for kind, objects, removed in (
        ("target", trial.targets, trial.target_removed_at),
        ("obstacle", trial.obstacles, trial.obstacle_removed_at),
    ):
        if len({_key(tuple(p)) for p in objects}) != objects.shape[0]:
            raise ValueError(f"{where}: two {kind}s at the same position (to 1 mm)")
        bad = (removed == 0) | (removed >= n)
        if bad.any():
            raise ValueError(
                f"{where}: {kind} {objects[bad][0].tolist()} has removed_at "
                f"{int(removed[bad][0])}, which the vr-walking format cannot represent "
                f"(it lists objects while present: 0 < removed_at < {n} or -1); use write_table"
            )
    if trial.end is not None and _key(tuple(trial.end)) == _key(MISSING_END):
        raise ValueError(f"{where}: end point {MISSING_END} is the 'not recorded' marker")
    if any(_key(tuple(p)) == _key(MISSING_END) for p in trial.path):
        raise ValueError(f"{where}: path waypoint {MISSING_END} is the 'not recorded' marker")


def write_vr_walking(trials: Iterable[Trial], folder: str | Path) -> list[Path]:
    """Write trials in the vr-walking layout, ``folder/subjNN/NN_TRIAL_TASK.data``.

    Positions and coordinates are written at full precision (the real files use 1 mm). A
    missing heading is written as :func:`previous_step_heading_deg`; a missing end point as
    ``-100,-100``. The path is written in its (end-oriented) order.

    Args:
        trials: the trials to write.
        folder: output folder (created if needed).

    Returns:
        The files written.

    Raises:
        ValueError: a trial the format cannot hold (non-integer t, radii, an object absent
            throughout or removed after the last sample, two objects at one position), or
            two trials that would be written to the same file.
    """
    folder = Path(folder)
    written: list[Path] = []
    for trial in trials:
        _check_writable(trial)
        file = folder / f"subj{trial.subject}" / f"{trial.subject}_{trial.trial}_{trial.task}.data"
        if file in written:
            raise ValueError(f"{file}: two trials for subject {trial.subject} trial {trial.trial}")
        heading = trial.heading_deg
        if heading is None:
            heading = previous_step_heading_deg(trial.position)
        end = MISSING_END if trial.end is None else tuple(trial.end)
        tail = f"{_format_points(trial.path)}#{_format(end[0])},{_format(end[1])}"
        lines = []
        for i in range(trial.n_samples):
            targets = _format_points(trial.targets[trial.targets_present(i)])
            obstacles = _format_points(trial.obstacles[trial.obstacles_present(i)])
            x, z = trial.position[i]
            lines.append(
                f"{int(trial.t[i])}#{_format(x)},{_format(z)},{_format(heading[i])}"
                f"#{targets}#{obstacles}#{tail}\n"
            )
        atomic_write_text(file, "".join(lines))
        written.append(file)
    return written
