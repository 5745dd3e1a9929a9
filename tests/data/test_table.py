"""Tests for the long-format table reader and writer (pmirl.data.table) and format dispatch."""

from __future__ import annotations

import importlib.util
import io
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _trials import assert_same_trials
from _trials import random_trial as _random_trial

from pmirl.data.io import detect_format, read_trials
from pmirl.data.table import find_tables, read_table, read_table_dir, write_table
from pmirl.data.trial import Trial
from pmirl.data.vr_walking import write_vr_walking

SAMPLES = """subject,trial,task,t,x,y,heading
s1,1,3,0,0.0,-2.0,0.0
s1,1,3,1,0.0,-1.8,0.0
s1,1,3,2,0.05,-1.6,0.0
s1,1,3,3,0.1,-1.4,14.036
s1,2,1,10.0,1.0,1.0,
s1,2,1,10.5,1.2,1.0,
s1,2,1,11.5,1.4,1.0,
"""

OBJECTS = """subject,trial,kind,x,y,order,radius,removed_at
s1,1,target,0.1,-1.3,,0.2,3
s1,1,obstacle,-0.5,0.0,,0.2,
s1,1,path,0.0,2.0,1,,
s1,1,path,0.0,-2.0,0,,
s1,1,end,0.0,2.0,,,
s1,2,target,1.5,1.5,,,10.5
s1,2,target,1.6,1.5,,,12
s1,2,path,3.0,1.0,5,,
s1,2,path,2.0,1.0,7,,
s1,2,path,1.0,1.0,9,,
s1,2,end,1.0,1.0,,,
"""


NO_CUT = {"drop_first": 0, "drop_last": 0}
needs_parquet = pytest.mark.skipif(
    importlib.util.find_spec("pyarrow") is None, reason="Parquet needs the parquet extra"
)


def _tables(folder: Path, samples: str = SAMPLES, objects: str = OBJECTS) -> tuple[Path, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "samples.csv").write_text(samples)
    (folder / "objects.csv").write_text(objects)
    return folder / "samples.csv", folder / "objects.csv"


def test_reads_documented_example(tmp_path):
    trials, report = read_table(*_tables(tmp_path), **NO_CUT)
    first, second = trials
    assert (first.subject, first.trial, first.task) == ("s1", 1, 3)
    np.testing.assert_allclose(first.position[:, 1], [-2.0, -1.8, -1.6, -1.4])
    np.testing.assert_allclose(first.heading_deg, [0, 0, 0, 14.036])
    assert first.target_removed_at.tolist() == [3]  # gone at t = 3, i.e. row 3
    assert first.obstacle_removed_at.tolist() == [-1]
    np.testing.assert_allclose(first.target_radius, [0.2])
    np.testing.assert_allclose(first.path, [[0, -2], [0, 2]])  # sorted by order
    np.testing.assert_allclose(first.end, [0, 2])
    # trial 2: float t, no heading, removed_at 10.5 -> row 1; 12 (after the last t) -> row 3
    assert second.heading_deg is None
    np.testing.assert_allclose(second.t, [10.0, 10.5, 11.5])
    assert second.target_removed_at.tolist() == [1, 3]
    assert second.target_radius is None and second.obstacles.shape == (0, 2)
    np.testing.assert_allclose(second.path, [[3, 1], [2, 1], [1, 1]])
    assert report.n_files == 2 and report.n_samples_read == report.n_samples_used == 7
    assert "paths reversed to finish at the end point: 0 of 2" in report.notes


def test_path_is_reversed_towards_end(tmp_path):
    objects = OBJECTS.replace("s1,1,end,0.0,2.0", "s1,1,end,0.0,-2.0")
    trials, report = read_table(*_tables(tmp_path, objects=objects), **NO_CUT)
    np.testing.assert_allclose(trials[0].path, [[0, 2], [0, -2]])
    assert trials[0].meta["path_reversed"]
    assert "paths reversed to finish at the end point: 1 of 2" in report.notes


def test_condition_column_and_filters(tmp_path):
    samples = SAMPLES.replace("subject,trial,task,", "subject,trial,condition,")
    trials, report = read_table(*_tables(tmp_path, samples=samples), tasks=[1], **NO_CUT)
    assert [(tr.trial, tr.task) for tr in trials] == [(2, 1)]
    assert report.n_samples_read == 3
    trials, _ = read_table(*_tables(tmp_path), subjects=["s1"], **NO_CUT)
    assert len(trials) == 2
    with pytest.raises(ValueError, match="no samples match"):
        read_table(*_tables(tmp_path), subjects=["s9"], **NO_CUT)


def test_cutoffs(tmp_path):
    (first,), report = read_table(*_tables(tmp_path), drop_first=1, drop_last=1, tasks=[3])
    np.testing.assert_allclose(first.t, [1, 2])
    assert first.target_removed_at.tolist() == [2]  # row 3 -> row 2 = gone after the kept rows
    assert report.n_samples_used == 2 and sum(report.excluded.values()) == 2
    # trial 2 (3 samples) is too short: excluded and counted, the read goes on
    trials, report = read_table(*_tables(tmp_path), drop_first=1, drop_last=1)
    assert [t.trial for t in trials] == [1]
    (reason,) = report.trials_excluded
    assert report.trials_excluded[reason] == 1 and report.excluded[reason] == 3
    assert "shorter than the cut-offs" in reason and "excluded 1 trials" in report.summary()
    assert any("trial 2" in note and "3 samples" in note for note in report.notes)
    with pytest.raises(ValueError, match="no usable trial: all 2 trials have fewer than 8"):
        read_table(*_tables(tmp_path), drop_first=3, drop_last=3)


@pytest.mark.parametrize(
    ("table", "old", "new", "line", "message"),
    [
        ("samples", "task,t,x,y", "task,t,x,z", None, "missing column(s) ['y']"),
        ("samples", ",heading\n", "\n", 2, "expected 6 comma-separated fields (as the header)"),
        ("samples", "s1,1,3,2,0.05", "s1,1,3,2,abc", 4, "x 'abc' is not a number"),
        ("samples", "s1,1,3,2,0.05", "s1,1.5,3,2,0.05", 4, "trial '1.5' is not an integer"),
        (
            "samples",
            "s1,1,3,2,0.05",
            "s1,1,3,2,nan",
            4,
            "(empty or NaN) in column 'x'",
        ),
        (
            "samples",
            "s1,1,3,2,0.05",
            "s1,1,3,,0.05",
            4,
            "(empty or NaN) in column 't'",
        ),
        ("samples", "s1,1,3,3,0.1", "s1,1,3,1,0.1", 5, "t = 1 does not increase"),
        ("samples", "s1,1,3,3,0.1", "s1,1,2,3,0.1", 5, "several tasks"),
        ("samples", "s1,1,3,3,0.1,-1.4,14.036", "s1,1,3,3,0.1,-1.4,", 5, "heading missing here"),
        ("objects", "s1,1,obstacle", "s1,1,wall", 3, "unknown kind 'wall'"),
        ("objects", "path,0.0,2.0,1", "path,0.0,2.0,", 4, "path waypoint without 'order'"),
        ("objects", "path,0.0,2.0,1", "path,0.0,2.0,0", 5, "path order 0 repeated"),
        ("objects", "s1,1,obstacle", "s3,1,obstacle", 3, "trial 1, which has no samples"),
        ("objects", "end,1.0,1.0,,,", "end,1.0,1.0,,,\ns1,2,end,2.0,2.0,,,", 13, "second 'end'"),
        ("objects", "0.2,3\n", "0.2,-1\n", 2, "removed_at -1 is before the trial's first t"),
        ("objects", "end,0.0,2.0,,,", "end,0.0,2.0,,,4", 6, "removed_at is only for targets"),
        ("objects", "1.5,1.5,,,10.5", "1.5,1.5,,0.3,10.5", 8, "radius missing here"),
        ("objects", "target,0.1,-1.3", "target,0.1,inf", 2, "y is infinite"),
    ],
)
def test_csv_errors_name_file_and_line(tmp_path, table, old, new, line, message):
    texts = {"samples": SAMPLES, "objects": OBJECTS}
    assert texts[table].count(old) == 1
    texts[table] = texts[table].replace(old, new)
    samples, objects = _tables(tmp_path, texts["samples"], texts["objects"])
    with pytest.raises(ValueError) as error:
        read_table(samples, objects, **NO_CUT)
    text = str(error.value)
    assert message in text
    file = samples if table == "samples" else objects
    assert (f"{file}:{line}: " if line else f"{file}: ") in text


def test_blank_lines_keep_line_numbers(tmp_path):
    samples = SAMPLES.replace("s1,1,3,1,", "\ns1,1,3,1,").replace("s1,1,3,2,0.05", "s1,1,3,2,x")
    with pytest.raises(ValueError, match=r"samples.csv:5: x 'x' is not a number"):
        read_table(*_tables(tmp_path, samples=samples), **NO_CUT)


@needs_parquet
def test_parquet_errors_name_row(tmp_path):
    samples = pd.read_csv(io.StringIO(SAMPLES), dtype={"subject": str})
    samples.loc[4, "x"] = np.nan
    samples.to_parquet(tmp_path / "samples.parquet")
    pd.read_csv(io.StringIO(OBJECTS), dtype={"subject": str}).to_parquet(
        tmp_path / "objects.parquet"
    )
    with pytest.raises(ValueError, match=r"samples.parquet: row 4: missing value .* 'x'"):
        read_table_dir(tmp_path, **NO_CUT)


def test_unknown_extension_and_missing_files(tmp_path):
    with pytest.raises(ValueError, match="unknown table format '.txt'"):
        read_table(tmp_path / "samples.txt", tmp_path / "objects.csv", **NO_CUT)
    with pytest.raises(ValueError, match="no such file"):
        read_table(tmp_path / "samples.csv", tmp_path / "objects.csv", **NO_CUT)
    with pytest.raises(ValueError, match="no samples.csv or samples.parquet"):
        find_tables(tmp_path)
    _tables(tmp_path)
    (tmp_path / "samples.parquet").write_bytes(b"")
    with pytest.raises(ValueError, match="both samples.csv and samples.parquet"):
        find_tables(tmp_path)
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(ValueError, match="empty.csv: empty file"):
        read_table(tmp_path / "empty.csv", None, **NO_CUT)


@pytest.mark.parametrize("suffix", [".csv", pytest.param(".parquet", marks=needs_parquet)])
def test_write_then_read_round_trip(tmp_path, suffix):
    rng = np.random.default_rng(7)
    trials = [
        _random_trial("1", 1, 10, rng),
        _random_trial("1", 2, 6, rng, float_t=True),
        _random_trial("2", 3, 8, rng),
        _random_trial("10", 1, 5, rng, float_t=True),
    ]
    write_table(trials, tmp_path / f"samples{suffix}", tmp_path / f"objects{suffix}")
    got, report = read_trials(tmp_path, **NO_CUT)
    assert_same_trials(got, trials)
    assert report.n_samples_used == 10 + 6 + 8 + 5


def test_csv_is_clean(tmp_path):
    rng = np.random.default_rng(8)
    write_table([_random_trial("1", 2, 4, rng)], tmp_path / "s.csv", tmp_path / "o.csv")
    samples = (tmp_path / "s.csv").read_text().splitlines()
    assert samples[0] == "subject,trial,task,t,x,y"
    assert samples[1].startswith("1,2,") and ",5," in samples[1]  # integer t written as 5
    objects = pd.read_csv(tmp_path / "o.csv", dtype=str, keep_default_na=False)
    assert set(objects["kind"]) == {"target", "obstacle", "path", "end"}
    assert objects.loc[objects["kind"] == "path", "order"].tolist() == [str(i) for i in range(6)]


@needs_parquet
def test_auto_detection(tmp_path):
    _tables(tmp_path / "table")
    assert detect_format(tmp_path / "table") == "table"
    assert detect_format(tmp_path / "table" / "samples.csv") == "table"
    trials, _ = read_trials(tmp_path / "table" / "samples.csv", **NO_CUT)
    assert len(trials) == 2
    rng = np.random.default_rng(9)
    trial = Trial(
        subject="3",
        trial=1,
        task=2,
        t=np.arange(30),
        position=rng.normal(0, 1, (30, 2)),
        heading_deg=None,
        targets=np.zeros((0, 2)),
        target_removed_at=np.zeros(0, dtype=int),
        obstacles=np.zeros((0, 2)),
        obstacle_removed_at=np.zeros(0, dtype=int),
        path=np.array([[0.0, 0.0], [1.0, 1.0]]),
        end=np.array([1.0, 1.0]),
    )
    (file,) = write_vr_walking([trial], tmp_path / "vr")
    assert detect_format(tmp_path / "vr") == "vr-walking"
    assert detect_format(file) == "vr-walking"
    (vr,), report = read_trials(tmp_path / "vr")  # vr-walking defaults: 5 and 15 dropped
    assert vr.n_samples == 10 and report.n_samples_used == 10
    (vr,), _ = read_trials(file, drop_first=0, drop_last=0)
    assert vr.n_samples == 30
    write_table([trial], tmp_path / "t2" / "samples.parquet", tmp_path / "t2" / "objects.parquet")
    (tab,), report = read_trials(tmp_path / "t2")  # the same default cut-offs: 5 and 15
    assert tab.n_samples == 10 and report.cutoffs == (5, 15)
    (tab,), _ = read_trials(tmp_path / "t2", format="table", drop_first=5, drop_last=15)
    assert tab.n_samples == 10
    (tmp_path / "other").mkdir()
    with pytest.raises(ValueError, match="no .data files .* and no samples.csv"):
        read_trials(tmp_path / "other")
    with pytest.raises(ValueError, match="unknown format 'xml'"):
        read_trials(tmp_path / "other", format="xml")


def test_cells_become_numbers_as_python_float_reads_them():
    """The column parser is Python's ``float`` cell by cell (correctly rounded), with missing
    cells, booleans and digit separators as NaN; the fast path (all usable cells numbers)
    and the cell-by-cell path (some are not) agree."""
    from pmirl.data.table import _to_float

    def expected(cells, missing):
        out = []
        for cell, absent in zip(cells, missing, strict=True):
            ok = not absent and not isinstance(cell, bool) and "_" not in str(cell)
            try:
                out.append(float(cell) if ok else np.nan)
            except (TypeError, ValueError):
                out.append(np.nan)
        return np.array(out)

    numbers = ["1.5", "2", "", "1_000", True, "3e-3", "0.1000000000000000055511151231257827"]
    numbers += [" 7 ", "nan", "-inf", "1e400", None]
    for cells in (numbers, [*numbers, "x", "0x10"]):
        values = pd.Series(cells, dtype=object)
        missing = values.isna().to_numpy() | (values.astype(str).str.strip() == "").to_numpy()
        got = _to_float(values, missing)
        np.testing.assert_array_equal(got, expected(cells, missing))
    assert np.isnan(got[-2:]).all() and got[0] == 1.5
