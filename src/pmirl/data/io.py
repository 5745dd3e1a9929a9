"""Read behaviour data in any supported format: one entry point, format detected by content.

Formats:

- ``"vr-walking"``: the human VR walking data, ``subjNN/NN_TRIAL_TASK.data``
  (:mod:`pmirl.data.vr_walking`).
- ``"table"``: long-format samples and objects tables, CSV or Parquet
  (:mod:`pmirl.data.table`, ``docs/data-format.md``; Parquet needs the ``parquet`` extra).

Cut-offs are an analysis setting, the same for both formats: by default the first 5 and the
last 15 samples of each trial are dropped (thesis Section 4.2,
:data:`pmirl.data.trial.DEFAULT_CUTOFFS`); trials too short for them are excluded and counted.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pmirl.data.table import FORMATS, find_tables, read_table, write_table
from pmirl.data.trial import DEFAULT_CUTOFFS, ReadReport, Trial
from pmirl.data.vr_walking import read_vr_walking, write_vr_walking

READ_FORMATS = ("auto", "vr-walking", "table")

__all__ = ["detect_format", "read_trials", "write_table", "write_vr_walking"]


def _has_tables(folder: Path) -> bool:
    return any((folder / f"samples{suffix}").is_file() for suffix in FORMATS)


def detect_format(path: str | Path) -> str:
    """``"vr-walking"`` or ``"table"`` from what ``path`` holds.

    A ``.data`` file, or a folder with ``.data`` files (directly or in subject folders), is
    vr-walking; a ``samples.csv``/``samples.parquet`` file, or a folder holding one, is a table.

    Raises:
        ValueError: the path does not exist or holds neither.
    """
    path = Path(path)
    if path.is_file():
        if path.suffix == ".data":
            return "vr-walking"
        if path.stem == "samples" and path.suffix.lower() in FORMATS:
            return "table"
        raise ValueError(f"{path}: neither a .data file nor a samples.csv/.parquet table")
    if not path.is_dir():
        raise ValueError(f"{path}: no such file or folder")
    has_tables = _has_tables(path)
    has_data = any(path.glob("*.data")) or any(path.glob("*/*.data"))
    if has_tables and has_data:
        raise ValueError(f"{path}: holds both .data files and a samples table; give format=")
    if has_tables:
        return "table"
    if has_data:
        return "vr-walking"
    raise ValueError(
        f"{path}: no .data files (vr-walking) and no samples.csv/.parquet (table) found"
    )


def _table_files(path: Path) -> tuple[Path, Path]:
    if path.is_dir():
        return find_tables(path)
    for suffix in FORMATS:
        objects = path.with_name(f"objects{suffix}")
        if objects.is_file():
            return path, objects
    raise ValueError(f"{path}: no objects.csv or objects.parquet next to it")


def read_trials(
    path: str | Path,
    format: str = "auto",
    subjects: Iterable[str | int] | None = None,
    tasks: Iterable[int] | None = None,
    drop_first: int | None = None,
    drop_last: int | None = None,
) -> tuple[list[Trial], ReadReport]:
    """Read and validate trials from a file or folder.

    Args:
        path: a vr-walking file or folder, or a table folder / ``samples`` file (the
            ``objects`` table is found next to it).
        format: ``"auto"`` (detect by content), ``"vr-walking"`` or ``"table"``.
        subjects: subjects to read; None reads all.
        tasks: tasks to read; None reads all.
        drop_first: samples dropped at the start of each trial; None: the default for every
            format, the thesis's 5 (:data:`pmirl.data.trial.DEFAULT_CUTOFFS`).
        drop_last: samples dropped at the end of each trial; None: the thesis's 15.

    Returns:
        The trials and a report of what was read, used and excluded.

    Raises:
        ValueError: an unknown format, undetectable content, or invalid data (naming file
            and line).
    """
    if format not in READ_FORMATS:
        raise ValueError(f"unknown format {format!r}; expected one of {READ_FORMATS}")
    path = Path(path)
    drop_first = DEFAULT_CUTOFFS[0] if drop_first is None else drop_first
    drop_last = DEFAULT_CUTOFFS[1] if drop_last is None else drop_last
    if format == "auto":
        format = detect_format(path)
    if format == "vr-walking":
        return read_vr_walking(
            path,
            subjects=subjects,
            tasks=tasks,
            drop_first=drop_first,
            drop_last=drop_last,
        )
    samples, objects = _table_files(path)
    return read_table(
        samples,
        objects,
        drop_first=drop_first,
        drop_last=drop_last,
        subjects=subjects,
        tasks=tasks,
    )


def load_trials(
    data: str | Path | None, *selection: Any, **by_name: Any
) -> tuple[list[Trial], ReadReport]:
    """:func:`read_trials` (format detected) for an analysis that needs trials: at least one
    must be read.

    Args:
        data: the folder or file (None: an error, the analysis was given no data).
        selection, by_name: the arguments of :func:`read_trials` after ``format``, by position
            or by name: ``subjects``, ``tasks``, ``drop_first``, ``drop_last``.

    Raises:
        ValueError: ``data`` is None, or no trial of the subjects and tasks was read.
    """
    if data is None:
        raise ValueError("no data folder given: set Config.data (or pass trials to run)")
    call = inspect.signature(read_trials).bind(data, "auto", *selection, **by_name)
    call.apply_defaults()
    trials, report = read_trials(*call.args, **call.kwargs)
    if not trials:
        wanted = call.arguments
        raise ValueError(
            f"{data}: no trials read (subjects {wanted['subjects']}, tasks {wanted['tasks']})"
        )
    return trials, report
