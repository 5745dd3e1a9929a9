"""Generic long-format behaviour tables (CSV or Parquet): one samples table, one objects table.

The format is chosen by the file extension (``.csv`` or ``.parquet``). See
``docs/data-format.md`` for a worked example.

**samples** (one row per sample; a trial's rows in time order):

====================  =========  ====================================================
column                type       meaning
====================  =========  ====================================================
subject               text       subject identifier
trial                 integer    trial number (unique within a subject)
task (or condition)   integer    task or condition number (constant within a trial)
t                     number     sample index or time, strictly increasing in a trial
x, y                  number     agent position (metres); ``y`` is the vr-walking ``z``
heading               number     optional: heading in degrees, compass yaw
                                 (0 = +y, 90 = +x), i.e. ``atan2(dx, dy)``
group                 text       optional: the subject's group (patients / controls,
                                 an instruction set); constant within a trial, read
                                 into ``Trial.meta["group"]`` (empty = no group)
====================  =========  ====================================================

**objects** (one row per object):

=========== ======= ==========================================================================
column      type    meaning
=========== ======= ==========================================================================
subject     text    as in samples; every (subject, trial) must have samples
trial       integer
kind        text    ``target``, ``obstacle``, ``path`` (a waypoint) or ``end`` (path end point;
                    at most one per trial)
x, y        number  position
order       integer waypoint order along the path (required for ``path``, unique in a
                    trial; empty for other kinds)
radius      number  optional: object radius (targets, obstacles); all or none of a kind in a
                    trial
removed_at  number  optional: the ``t`` of the first sample at which the target or obstacle is
                    gone; empty = never. A value after the trial's last ``t`` means gone after
                    the last sample.
=========== ======= ==========================================================================

Empty cells (CSV) or nulls (Parquet) mean "missing"; a missing value in a required column is
an error, as are a non-numeric entry, a non-increasing ``t`` within a trial, an unknown kind, a
path waypoint without ``order``, and objects for a trial without samples. Errors name the
file and the CSV line (``row index + 2`` when there are no blank lines) or the Parquet row
index. Paths are oriented to finish at the ``end`` point (reversed if needed, counted in the
report).
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from pmirl.atomic import atomic_path
from pmirl.data.cutoffs import cut_trials
from pmirl.data.trial import DEFAULT_CUTOFFS, ReadReport, Trial
from pmirl.data.vr_walking import trial_sort_key

SAMPLE_COLUMNS = ("subject", "trial", "task", "t", "x", "y")
OBJECT_COLUMNS = ("subject", "trial", "kind", "x", "y")
TABLE_KINDS = ("target", "obstacle", "path", "end")
FORMATS = (".csv", ".parquet")
_MISSING_TEXT = frozenset({"", "nan", "NaN", "NA", "N/A", "null", "None"})

Where = Callable[[int], str]


class ParquetUnavailable(ImportError, ValueError):
    """Parquet was asked for but pyarrow (the ``parquet`` extra) is not installed (also a
    ValueError: a user error, reported as such by the CLI)."""


def require_parquet(path: str | Path) -> None:
    """Raise :class:`ParquetUnavailable` naming ``path`` unless pyarrow can be imported."""
    import importlib.util

    if importlib.util.find_spec("pyarrow") is None:
        raise ParquetUnavailable(
            f"{path}: reading or writing Parquet needs pyarrow, which is not installed; "
            "install it with: pip install 'pmirl[parquet]' (or use .csv tables)"
        )


def _format_of(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{path}: unknown table format {suffix!r}; use .csv or .parquet")
    return suffix


def _load(path: str | Path) -> tuple[pd.DataFrame, Where]:
    """Load a table; returns it and a function giving the location of a row for messages."""
    if hasattr(path, "load_table"):  # an in-memory table (pmirl.data.frames.FrameTable)
        return path.load_table()
    path = Path(path)
    suffix = _format_of(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    if suffix == ".csv":
        return _load_csv(path)
    require_parquet(path)
    try:
        frame = pd.read_parquet(path)
    except Exception as error:  # pyarrow raises several types for unreadable files
        raise ValueError(f"{path}: not a readable Parquet file ({error})") from None
    return frame.reset_index(drop=True), lambda row: f"{path}: row {row}"


def _load_csv(path: Path) -> tuple[pd.DataFrame, Where]:
    """Read a CSV as text cells, checking the field count and keeping each row's line number.

    Raises:
        ValueError: naming the file (and line): not UTF-8 text, malformed CSV, no header, a
            repeated column name, or a row with another number of fields than the header.
    """
    reader = None
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            reader = csv.reader(handle)
            header, rows, lines = _csv_rows(reader, path)
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not a UTF-8 text file ({error.reason})") from None
    except csv.Error as error:
        line = reader.line_num if reader is not None else "?"
        raise ValueError(f"{path}:{line}: malformed CSV ({error})") from None
    frame = pd.DataFrame(rows, columns=header, dtype=object)
    return frame, lambda row: f"{path}:{lines[row]}"


def _csv_rows(reader, path: Path) -> tuple[list[str], list[list[str]], list[int]]:
    header = next(reader, None)
    while header is not None and not any(cell.strip() for cell in header):
        header = next(reader, None)
    if header is None:
        raise ValueError(f"{path}: empty file (no header)")
    header = [cell.strip() for cell in header]
    repeated = sorted({c for c in header if header.count(c) > 1})
    if repeated:
        raise ValueError(f"{path}:{reader.line_num}: column(s) {repeated} repeated in the header")
    rows, lines = [], []
    for cells in reader:
        stripped = [cell.strip() for cell in cells]
        if not any(stripped):
            continue  # blank line
        if len(cells) != len(header):
            raise ValueError(
                f"{path}:{reader.line_num}: expected {len(header)} comma-separated fields "
                f"(as the header), got {len(cells)}"
            )
        rows.append(stripped)
        lines.append(reader.line_num)
    return header, rows, lines


def _missing(values: pd.Series) -> np.ndarray:
    text = values.astype(str).str.strip()
    return (values.isna() | text.isin(_MISSING_TEXT)).to_numpy()


def _to_float(values: pd.Series, missing: np.ndarray) -> np.ndarray:
    """Numbers of a column (NaN where missing or not a number). Text cells are parsed with
    Python's correctly rounded ``float`` (``pandas.to_numeric`` before pandas 3 is not: CSV
    round trips would lose the last bit)."""
    if values.dtype != object:
        return pd.to_numeric(values.where(~missing), errors="coerce").to_numpy(dtype=np.float64)
    out = np.full(values.shape[0], np.nan)
    cells = values.to_numpy()
    text = values.astype(str)
    usable = ~missing & ~values.map(lambda v: isinstance(v, bool)).to_numpy()
    usable &= ~text.str.contains("_", regex=False).to_numpy()
    try:  # every usable cell a number: one C loop of float() (an object array's cast)
        out[usable] = cells[usable].astype(np.float64)
        return out
    except (TypeError, ValueError):
        pass
    for i in np.flatnonzero(usable):
        try:
            out[i] = float(cells[i])
        except (TypeError, ValueError):
            pass
    return out


def _numbers(
    frame: pd.DataFrame, column: str, where: Where, required: bool, integer: bool = False
) -> np.ndarray:
    """A column as float64 (NaN where missing), validated."""
    values = frame[column]
    missing = _missing(values)
    if pd.api.types.is_bool_dtype(values):
        raise ValueError(f"{where(0)}: column {column!r} holds booleans, expected numbers")
    numbers = _to_float(values, missing)
    bad = ~missing & np.isnan(numbers)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{where(row)}: {column} {values.iloc[row]!r} is not a number")
    if np.isinf(numbers).any():
        row = int(np.flatnonzero(np.isinf(numbers))[0])
        raise ValueError(f"{where(row)}: {column} is infinite")
    if required and missing.any():
        row = int(np.flatnonzero(missing)[0])
        raise ValueError(f"{where(row)}: missing value (empty or NaN) in column {column!r}")
    if integer:
        fractional = ~missing & (numbers != np.round(numbers))
        if fractional.any():
            row = int(np.flatnonzero(fractional)[0])
            raise ValueError(f"{where(row)}: {column} {values.iloc[row]!r} is not an integer")
    return numbers


def _texts(frame: pd.DataFrame, column: str, where: Where) -> np.ndarray:
    """A required identifier column as strings (integer-valued numbers without ``.0``)."""
    values = frame[column]
    missing = _missing(values)
    if missing.any():
        row = int(np.flatnonzero(missing)[0])
        raise ValueError(f"{where(row)}: missing value (empty or NaN) in column {column!r}")

    def text(value: object) -> str:
        if isinstance(value, float | np.floating) and float(value).is_integer():
            return str(int(value))
        return str(value).strip()

    return np.asarray([text(v) for v in values], dtype=object)


def _optional_texts(frame: pd.DataFrame, column: str, where: Where) -> np.ndarray | None:
    """An optional text column (None where a cell is empty), or None without the column."""
    if column not in frame.columns:
        return None
    missing = _missing(frame[column])
    out = np.full(frame.shape[0], None, dtype=object)
    if (~missing).any():
        out[~missing] = _texts(frame.loc[~missing], column, where)
    return out


def _trial_group(values: np.ndarray | None, rows: np.ndarray, where: Where, name: str):
    """The one group of a trial's rows (None if none given); an error if it changes."""
    if values is None:
        return None
    mine = values[rows]
    given = [v for v in mine if v is not None]
    if not given:
        return None
    first = given[0]
    for row, value in zip(rows, mine, strict=True):
        if value != first:
            shown = "empty" if value is None else repr(value)
            raise ValueError(
                f"{where(int(row))}: group {shown} differs from {first!r} earlier in {name} "
                "(a trial belongs to one group)"
            )
    return first


def _trial_meta(objects_path, path_reversed: bool, group: str | None) -> dict:
    """A table trial's ``meta``: its source, whether its path was reversed, its group."""
    meta = {"format": "table", "objects_file": str(objects_path), "path_reversed": path_reversed}
    return meta if group is None else {**meta, "group": group}


def _require(frame: pd.DataFrame, columns: Iterable[str], path: str | Path) -> None:
    absent = [c for c in columns if c not in frame.columns]
    if absent:
        raise ValueError(f"{path}: missing column(s) {absent}; found {list(frame.columns)}")


def _task_column(frame: pd.DataFrame, path: str | Path) -> str:
    has_task, has_condition = "task" in frame.columns, "condition" in frame.columns
    if has_task and has_condition:
        raise ValueError(f"{path}: both 'task' and 'condition' columns; give one")
    if not (has_task or has_condition):
        raise ValueError(
            f"{path}: missing column 'task' (or 'condition'); found {list(frame.columns)}"
        )
    return "task" if has_task else "condition"


def _selected(
    subject: np.ndarray,
    task: np.ndarray | None,
    subjects: Iterable[str | int] | None,
    tasks: Iterable[int] | None,
) -> np.ndarray:
    keep = np.ones(subject.shape[0], dtype=bool)
    if subjects is not None:
        wanted = {str(s) for s in ([subjects] if isinstance(subjects, str | int) else subjects)}
        keep &= np.isin(subject.astype(str), list(wanted))
    if tasks is not None and task is not None:
        wanted_tasks = [int(t) for t in ([tasks] if isinstance(tasks, int) else tasks)]
        keep &= np.isin(task, wanted_tasks)
    return keep


def _sample_groups(
    samples_path: str | Path, subjects: Iterable[str | int] | None, tasks: Iterable[int] | None
) -> tuple[dict[tuple[str, int], dict], set[tuple[str, int]], int]:
    """Validated samples of the selected trials grouped by (subject, trial).

    Returns:
        The groups, the (subject, trial) keys of every trial in the table, the rows read.
    """
    frame, where = _load(samples_path)
    _require(frame, ("subject", "trial", "t", "x", "y"), samples_path)
    task_column = _task_column(frame, samples_path)
    if frame.shape[0] == 0:
        raise ValueError(f"{samples_path}: no samples")
    subject = _texts(frame, "subject", where)
    trial = _numbers(frame, "trial", where, required=True, integer=True).astype(np.int64)
    task = _numbers(frame, task_column, where, required=True, integer=True).astype(np.int64)
    t = _numbers(frame, "t", where, required=True)
    xy = np.stack([_numbers(frame, c, where, required=True) for c in ("x", "y")], axis=1)
    heading = None
    if "heading" in frame.columns:
        heading = _numbers(frame, "heading", where, required=False)
    group_of_row = _optional_texts(frame, "group", where)
    every = {(s, int(n)) for s, n in zip(subject, trial, strict=True)}
    keep = _selected(subject, task, subjects, tasks)
    groups: dict[tuple[str, int], dict] = {}
    for row in np.flatnonzero(keep):
        groups.setdefault((subject[row], int(trial[row])), {"rows": []})["rows"].append(int(row))
    if not groups:
        raise ValueError(f"{samples_path}: no samples match subjects={subjects} tasks={tasks}")
    for (subj, number), group in groups.items():
        rows = np.asarray(group["rows"])
        tasks_here = np.unique(task[rows])
        if tasks_here.size > 1:
            row = int(rows[np.flatnonzero(task[rows] != task[rows[0]])[0]])
            raise ValueError(
                f"{where(row)}: subject {subj} trial {number} has several tasks "
                f"{tasks_here.tolist()}"
            )
        steps = np.diff(t[rows])
        if (steps <= 0).any():
            i = int(np.flatnonzero(steps <= 0)[0])
            raise ValueError(
                f"{where(int(rows[i + 1]))}: t = {t[rows[i + 1]]:g} does not increase (previous "
                f"sample of subject {subj} trial {number} has t = {t[rows[i]]:g})"
            )
        group_heading = None
        if heading is not None:
            missing = np.isnan(heading[rows])
            if missing.any() and not missing.all():
                row = int(rows[np.flatnonzero(missing)[0]])
                raise ValueError(
                    f"{where(row)}: heading missing here but given for other samples of "
                    f"subject {subj} trial {number}"
                )
            group_heading = None if missing.all() else heading[rows]
        group.update(
            task=int(task[rows[0]]),
            t=t[rows],
            position=xy[rows],
            heading=group_heading,
            group=_trial_group(group_of_row, rows, where, f"subject {subj} trial {number}"),
        )
    return groups, every, int(frame.shape[0])


def _object_groups(
    objects_path: str | Path, groups: dict[tuple[str, int], dict], every: set[tuple[str, int]]
) -> None:
    """Validate the objects table and attach each trial's objects to ``groups``."""
    frame, where = _load(objects_path)
    _require(frame, OBJECT_COLUMNS, objects_path)
    if frame.shape[0] == 0:
        return
    subject = _texts(frame, "subject", where)
    trial = _numbers(frame, "trial", where, required=True, integer=True).astype(np.int64)
    kind = np.asarray([str(k).strip().lower() for k in frame["kind"]], dtype=object)
    unknown = ~np.isin(kind, TABLE_KINDS)
    if unknown.any():
        row = int(np.flatnonzero(unknown)[0])
        raise ValueError(
            f"{where(row)}: unknown kind {frame['kind'].iloc[row]!r}; expected one of {TABLE_KINDS}"
        )
    xy = np.stack([_numbers(frame, c, where, required=True) for c in ("x", "y")], axis=1)
    nan = np.full(frame.shape[0], np.nan)

    def optional(column: str, integer: bool = False) -> np.ndarray:
        if column not in frame.columns:
            return nan
        return _numbers(frame, column, where, required=False, integer=integer)

    order, radius, removed = (
        optional("order", integer=True),
        optional("radius"),
        optional("removed_at"),
    )
    for row in range(frame.shape[0]):
        if kind[row] == "path" and np.isnan(order[row]):
            raise ValueError(f"{where(row)}: path waypoint without 'order'")
        if kind[row] in ("path", "end") and not np.isnan(removed[row]):
            raise ValueError(f"{where(row)}: removed_at is only for targets and obstacles")
        if kind[row] in ("path", "end") and not np.isnan(radius[row]):
            raise ValueError(f"{where(row)}: radius is only for targets and obstacles")
        key = (subject[row], int(trial[row]))
        if key not in every:
            raise ValueError(
                f"{where(row)}: object for subject {key[0]} trial {key[1]}, which has no samples"
            )
        if key not in groups:
            continue
        groups[key].setdefault("objects", []).append(row)
    for (subj, number), group in groups.items():
        rows = np.asarray(group.get("objects", []), dtype=np.int64)
        group.update(
            _trial_objects(
                rows, kind, xy, order, radius, removed, group["t"], where, f"{subj} trial {number}"
            )
        )


def _trial_objects(
    rows: np.ndarray,
    kind: np.ndarray,
    xy: np.ndarray,
    order: np.ndarray,
    radius: np.ndarray,
    removed: np.ndarray,
    t: np.ndarray,
    where: Where,
    name: str,
) -> dict:
    """Targets, obstacles, path and end of one trial from its object rows."""
    out: dict = {}
    for label in ("target", "obstacle"):
        mine = rows[kind[rows] == label]
        r = radius[mine]
        if np.isnan(r).any() and not np.isnan(r).all():
            row = int(mine[np.flatnonzero(np.isnan(r))[0]])
            raise ValueError(f"{where(row)}: radius missing here but given for other {label}s")
        removed_t = removed[mine]
        early = removed_t < t[0]
        if early.any():
            row = int(mine[np.flatnonzero(early)[0]])
            raise ValueError(
                f"{where(row)}: removed_at {removed_t[early][0]:g} is before the trial's first "
                f"t = {t[0]:g} (leave it empty for 'never removed')"
            )
        index = np.searchsorted(t, np.nan_to_num(removed_t, nan=t[0]), side="left")
        out[label + "s"] = xy[mine]
        out[label + "_removed_at"] = np.where(np.isnan(removed_t), -1, index).astype(np.int64)
        out[label + "_radius"] = None if (r.size == 0 or np.isnan(r).all()) else r
    path_rows = rows[kind[rows] == "path"]
    path_order = order[path_rows]
    if np.unique(path_order).size != path_order.size:
        values, counts = np.unique(path_order, return_counts=True)
        duplicate = values[counts > 1][0]
        row = int(path_rows[np.flatnonzero(path_order == duplicate)[1]])
        raise ValueError(f"{where(row)}: path order {duplicate:g} repeated in subject {name}")
    out["path"] = xy[path_rows[np.argsort(path_order, kind="stable")]]
    end_rows = rows[kind[rows] == "end"]
    if end_rows.size > 1:
        raise ValueError(f"{where(int(end_rows[1]))}: second 'end' point for subject {name}")
    out["end"] = xy[end_rows[0]] if end_rows.size else None
    return out


def read_table(
    samples_path: str | Path,
    objects_path: str | Path | None,
    drop_first: int = DEFAULT_CUTOFFS[0],
    drop_last: int = DEFAULT_CUTOFFS[1],
    subjects: Iterable[str | int] | None = None,
    tasks: Iterable[int] | None = None,
) -> tuple[list[Trial], ReadReport]:
    """Read trials from a samples table and an objects table (schema in the module docstring).

    Args:
        samples_path: ``.csv`` or ``.parquet`` samples table.
        objects_path: ``.csv`` or ``.parquet`` objects table, or None for trials without
            objects.
        drop_first: samples dropped at the start of each trial (default: the thesis's 5, as
            for every format, :data:`pmirl.data.trial.DEFAULT_CUTOFFS`).
        drop_last: samples dropped at the end of each trial (default 15).
        subjects: subjects to read; None reads all.
        tasks: tasks to read; None reads all.

    Returns:
        The trials, sorted by subject and trial, and a report of what was used and excluded
        (trials too short for the cut-offs are excluded and counted).

    Raises:
        ValueError: naming the file and line (or row) for any invalid entry, or no trial long
            enough for the cut-offs.
    """
    groups, every, n_rows = _sample_groups(samples_path, subjects, tasks)
    if objects_path is not None:
        _object_groups(objects_path, groups, every)
    trials = []
    reversed_ = 0
    for (subject, number), group in groups.items():
        path = group.get("path", np.zeros((0, 2)))
        end = group.get("end")
        flipped = False
        if end is not None and path.shape[0] > 1:
            if np.linalg.norm(path[0] - end) < np.linalg.norm(path[-1] - end):
                path, flipped = path[::-1].copy(), True
        reversed_ += flipped
        empty = np.zeros((0, 2))
        trial = Trial(
            subject=subject,
            trial=number,
            task=group["task"],
            t=group["t"],
            position=group["position"],
            heading_deg=group["heading"],
            targets=group.get("targets", empty),
            target_removed_at=group.get("target_removed_at", np.zeros(0, dtype=np.int64)),
            obstacles=group.get("obstacles", empty),
            obstacle_removed_at=group.get("obstacle_removed_at", np.zeros(0, dtype=np.int64)),
            path=path,
            end=end,
            target_radius=group.get("target_radius"),
            obstacle_radius=group.get("obstacle_radius"),
            source=str(samples_path),
            meta=_trial_meta(objects_path, flipped, group["group"]),
        )
        trials.append(trial)
    trials.sort(key=trial_sort_key)
    n_read = sum(int(g["t"].size) for g in groups.values())
    notes = [f"{len(trials)} trials from {samples_path} and {objects_path}"]
    if n_read != n_rows:
        notes.append(f"{n_rows - n_read} sample rows of other subjects or tasks not selected")
    notes.append(f"paths reversed to finish at the end point: {reversed_} of {len(trials)}")
    n_found = len(trials)
    cut = cut_trials(trials, drop_first, drop_last)
    report = ReadReport(
        n_files=n_found,
        n_samples_read=n_read,
        n_samples_used=sum(tr.n_samples for tr in cut.trials),
        excluded=cut.excluded,
        notes=(*notes, *cut.notes),
        trials_excluded=cut.trials_excluded,
        cutoffs=(int(drop_first), int(drop_last)),
    )
    return cut.trials, report


def _find(folder: Path, stem: str) -> Path:
    found = [
        folder / f"{stem}{suffix}" for suffix in FORMATS if (folder / f"{stem}{suffix}").is_file()
    ]
    if not found:
        raise ValueError(f"{folder}: no {stem}.csv or {stem}.parquet")
    if len(found) > 1:
        raise ValueError(f"{folder}: both {found[0].name} and {found[1].name}; keep one")
    return found[0]


def find_tables(folder: str | Path) -> tuple[Path, Path]:
    """The ``samples.csv|parquet`` and ``objects.csv|parquet`` files of a table folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder}: no such folder")
    return _find(folder, "samples"), _find(folder, "objects")


def read_table_dir(
    folder: str | Path,
    drop_first: int = DEFAULT_CUTOFFS[0],
    drop_last: int = DEFAULT_CUTOFFS[1],
    subjects: Iterable[str | int] | None = None,
    tasks: Iterable[int] | None = None,
) -> tuple[list[Trial], ReadReport]:
    """:func:`read_table` on ``folder/samples.{csv,parquet}`` and ``folder/objects.{...}``."""
    samples, objects = find_tables(folder)
    return read_table(samples, objects, drop_first, drop_last, subjects=subjects, tasks=tasks)


def _integer_or_float(values: np.ndarray) -> pd.Series:
    """Nullable integers when every present value is whole (clean CSV), floats otherwise."""
    values = np.asarray(values, dtype=np.float64)
    present = values[~np.isnan(values)]
    if np.all(present == np.round(present)) and np.all(np.abs(present) < 2**53):
        return pd.Series(values).astype("Int64")
    return pd.Series(values)


def trials_to_frames(trials: Iterable[Trial]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The samples and objects tables (as DataFrames) for a list of trials."""
    samples, objects = [], []
    trials = list(trials)
    if not trials:
        raise ValueError("no trials to write")
    keys = [(tr.subject, tr.trial) for tr in trials]
    if len(set(keys)) != len(keys):
        raise ValueError("two trials with the same subject and trial number")
    with_heading = any(tr.heading_deg is not None for tr in trials)
    with_group = any(tr.meta.get("group") is not None for tr in trials)
    with_radius = any(
        tr.target_radius is not None or tr.obstacle_radius is not None for tr in trials
    )
    for tr in trials:
        n = tr.n_samples
        block = {
            "subject": [tr.subject] * n,
            "trial": np.full(n, tr.trial),
            "task": np.full(n, tr.task),
            "t": tr.t,
            "x": tr.position[:, 0],
            "y": tr.position[:, 1],
        }
        if with_heading:
            block["heading"] = tr.heading_deg if tr.heading_deg is not None else np.full(n, np.nan)
        if with_group:
            block["group"] = [tr.meta.get("group")] * n
        samples.append(pd.DataFrame(block))
        after_last = tr.t[-1] + 1.0
        for label, xy, removed, radius in (
            ("target", tr.targets, tr.target_removed_at, tr.target_radius),
            ("obstacle", tr.obstacles, tr.obstacle_removed_at, tr.obstacle_radius),
        ):
            removed_t = np.where(
                removed < 0,
                np.nan,
                np.where(removed < n, tr.t[np.minimum(removed, n - 1)], after_last),
            )
            objects.append(_object_frame(tr, label, xy, np.nan, removed_t, radius))
        objects.append(
            _object_frame(tr, "path", tr.path, np.arange(tr.path.shape[0]), np.nan, None)
        )
        if tr.end is not None:
            objects.append(_object_frame(tr, "end", tr.end.reshape(1, 2), np.nan, np.nan, None))
    samples_frame = pd.concat(samples, ignore_index=True)
    objects_frame = pd.concat(objects, ignore_index=True)
    samples_frame["subject"] = samples_frame["subject"].astype(str)
    samples_frame["t"] = _integer_or_float(samples_frame["t"].to_numpy())
    objects_frame["subject"] = objects_frame["subject"].astype(str)
    objects_frame["order"] = _integer_or_float(objects_frame["order"].to_numpy(dtype=np.float64))
    objects_frame["removed_at"] = _integer_or_float(
        objects_frame["removed_at"].to_numpy(dtype=np.float64)
    )
    if not with_radius:
        objects_frame = objects_frame.drop(columns="radius")
    return samples_frame, objects_frame


def _object_frame(
    trial: Trial,
    kind: str,
    xy: np.ndarray,
    order: np.ndarray | float,
    removed_t: np.ndarray | float,
    radius: np.ndarray | None,
) -> pd.DataFrame:
    n = xy.shape[0]
    return pd.DataFrame(
        {
            "subject": [trial.subject] * n,
            "trial": np.full(n, trial.trial, dtype=np.int64),
            "kind": [kind] * n,
            "x": xy[:, 0],
            "y": xy[:, 1],
            "order": np.broadcast_to(np.asarray(order, dtype=np.float64), (n,)),
            "radius": np.full(n, np.nan) if radius is None else radius,
            "removed_at": np.broadcast_to(np.asarray(removed_t, dtype=np.float64), (n,)),
        }
    )


def write_table(
    trials: Iterable[Trial], samples_path: str | Path, objects_path: str | Path
) -> None:
    """Write trials as a samples table and an objects table (format from each extension).

    ``removed_at`` is written as the ``t`` of the first sample at which the object is gone
    (the last ``t`` + 1 for an object gone after the last sample); path waypoints get
    ``order`` 0, 1, ... in their (end-oriented) order.

    Each file is written atomically (:mod:`pmirl.atomic`).

    Raises:
        ValueError: an unknown extension, or two trials with the same subject and trial.
        ParquetUnavailable: a ``.parquet`` path without pyarrow installed.
    """
    samples_path, objects_path = Path(samples_path), Path(objects_path)
    formats = (_format_of(samples_path), _format_of(objects_path))
    for path, suffix in ((samples_path, formats[0]), (objects_path, formats[1])):
        if suffix == ".parquet":
            require_parquet(path)
    samples, objects = trials_to_frames(trials)
    for frame, path, suffix in (
        (samples, samples_path, formats[0]),
        (objects, objects_path, formats[1]),
    ):
        with atomic_path(path) as tmp:
            if suffix == ".csv":
                frame.to_csv(tmp, index=False)
            else:
                frame.to_parquet(tmp, index=False)
