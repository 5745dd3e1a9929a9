"""Property tests of both readers (issue 12): whatever the bytes, a reader returns trials or
raises its own ``ValueError`` naming the file, never another exception.

Inputs: arbitrary bytes, and valid files (written by the writers from random trials) with
random mutations: fields dropped, duplicated or swapped, numbers replaced by text, NaN or huge
values, lines reordered, duplicated or deleted, the file truncated. The default suite runs a
short search; ``-m slow`` a long one.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from _trials import random_trial
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pmirl.data.io import read_trials
from pmirl.data.table import write_table
from pmirl.data.trial import Trial
from pmirl.data.vr_walking import write_vr_walking

SHORT = settings(
    max_examples=40,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
LONG = settings(SHORT, max_examples=1500)
NO_CUT = {"drop_first": 0, "drop_last": 0}

TEXT_REPLACEMENTS = ("abc", "nan", "NaN", "inf", "-inf", "1e308", "1e999", "-1e400", "", "1,2", "#")


def _vr_trial(seed: int) -> Trial:
    """A trial the vr-walking format can hold (integer t, objects removed part-way, no radii)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 12))
    path = rng.normal(0, 2, size=(3, 2)).round(3)
    return Trial(
        subject=str(int(rng.integers(1, 30))),
        trial=int(rng.integers(1, 50)),
        task=int(rng.integers(1, 5)),
        t=np.arange(n),
        position=rng.normal(0, 2, size=(n, 2)).round(3),
        heading_deg=rng.uniform(0, 360, n).round(3),
        targets=rng.normal(0, 2, size=(3, 2)).round(3),
        target_removed_at=rng.choice([-1, *range(1, n)], size=3),
        obstacles=rng.normal(0, 2, size=(2, 2)).round(3),
        obstacle_removed_at=rng.choice([-1, *range(1, n)], size=2),
        path=path,
        end=path[-1],
    )


def _mutate(text: str, data: st.DataObject, separators: str) -> str:
    """Apply 1 to 4 random mutations to the lines or fields of ``text``."""
    lines = text.splitlines()
    for _ in range(data.draw(st.integers(1, 4))):
        if not lines:
            break
        kind = data.draw(st.sampled_from(["field", "reorder", "dup_line", "del_line", "trunc"]))
        i = data.draw(st.integers(0, len(lines) - 1))
        if kind == "reorder":
            j = data.draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "dup_line":
            lines.insert(i, lines[i])
        elif kind == "del_line":
            del lines[i]
        elif kind == "trunc":
            joined = "\n".join(lines)
            lines = joined[: data.draw(st.integers(0, len(joined)))].splitlines()
        else:
            lines[i] = _mutate_fields(lines[i], data, separators)
    return "\n".join(lines) + "\n"


def _mutate_fields(line: str, data: st.DataObject, separators: str) -> str:
    sep = data.draw(st.sampled_from(list(separators)))
    fields = line.split(sep)
    k = data.draw(st.integers(0, len(fields) - 1))
    op = data.draw(st.sampled_from(["drop", "dup", "swap", "text"]))
    if op == "drop":
        del fields[k]
    elif op == "dup":
        fields.insert(k, fields[k])
    elif op == "swap":
        j = data.draw(st.integers(0, len(fields) - 1))
        fields[k], fields[j] = fields[j], fields[k]
    else:
        fields[k] = data.draw(st.sampled_from(TEXT_REPLACEMENTS))
    return sep.join(fields)


def _read_or_own_error(path: Path, names: tuple[str, ...], **kwargs) -> None:
    """``read_trials`` returns trials or raises a ValueError naming one of ``names``."""
    try:
        trials, report = read_trials(path, **kwargs)
    except ValueError as error:
        assert any(name in str(error) for name in names), str(error)
        return
    assert trials and all(isinstance(t, Trial) for t in trials)
    assert report.n_samples_used == sum(t.n_samples for t in trials)
    for trial in trials:
        assert np.isfinite(trial.position).all() and np.isfinite(trial.t).all()


# ----- vr-walking ------------------------------------------------------------------------------


def _check_vr_bytes(content: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        file = Path(folder) / "subj7" / "7_3_2.data"
        file.parent.mkdir()
        file.write_bytes(content)
        _read_or_own_error(file, (str(file),), format="vr-walking", **NO_CUT)


def _check_vr_mutation(seed: int, data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as folder:
        (file,) = write_vr_walking([_vr_trial(seed)], folder)
        file.write_text(_mutate(file.read_text(), data, "#,;"))
        _read_or_own_error(file, (str(file),), **NO_CUT)


@SHORT
@given(st.binary(max_size=400))
def test_vr_walking_arbitrary_bytes(content):
    _check_vr_bytes(content)


@SHORT
@given(st.integers(0, 10_000), st.data())
def test_vr_walking_mutated_files(seed, data):
    _check_vr_mutation(seed, data)


@pytest.mark.slow
@LONG
@given(st.binary(max_size=2000))
def test_vr_walking_arbitrary_bytes_long(content):
    _check_vr_bytes(content)


@pytest.mark.slow
@LONG
@given(st.integers(0, 10_000), st.data())
def test_vr_walking_mutated_files_long(seed, data):
    _check_vr_mutation(seed, data)


# ----- tables ----------------------------------------------------------------------------------


def _tables(folder: str, seed: int) -> tuple[Path, Path]:
    rng = np.random.default_rng(seed)
    trials = [random_trial("1", 1, int(rng.integers(2, 8)), rng), random_trial("x", 2, 4, rng)]
    samples, objects = Path(folder) / "samples.csv", Path(folder) / "objects.csv"
    write_table(trials, samples, objects)
    return samples, objects


def _check_table_bytes(seed: int, which: int, content: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        paths = _tables(folder, seed)
        paths[which].write_bytes(content)
        _read_or_own_error(Path(folder), tuple(map(str, paths)), **NO_CUT)


def _check_table_mutation(seed: int, which: int, data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as folder:
        paths = _tables(folder, seed)
        paths[which].write_text(_mutate(paths[which].read_text(), data, ","))
        _read_or_own_error(Path(folder), tuple(map(str, paths)), **NO_CUT)


@SHORT
@given(st.integers(0, 1000), st.integers(0, 1), st.binary(max_size=400))
def test_table_arbitrary_bytes(seed, which, content):
    _check_table_bytes(seed, which, content)


@SHORT
@given(st.integers(0, 1000), st.integers(0, 1), st.data())
def test_table_mutated_files(seed, which, data):
    _check_table_mutation(seed, which, data)


@pytest.mark.slow
@LONG
@given(st.integers(0, 1000), st.integers(0, 1), st.binary(max_size=2000))
def test_table_arbitrary_bytes_long(seed, which, content):
    _check_table_bytes(seed, which, content)


@pytest.mark.slow
@LONG
@given(st.integers(0, 1000), st.integers(0, 1), st.data())
def test_table_mutated_files_long(seed, which, data):
    _check_table_mutation(seed, which, data)


@pytest.mark.parametrize(
    "content",
    [b"\xff\xfe\x00garbage", b"", b"\n\n\n", b"0#0,0,0#;#;#;#0,0\n0#0,0,0#;#;#;#0,0\n"],
    ids=["binary", "empty", "blank", "duplicate-t"],
)
def test_vr_walking_known_bad_files(content):
    _check_vr_bytes(content)


def test_vr_walking_huge_coordinate_is_an_error_naming_the_line(tmp_path):
    """A finite coordinate of 1e308 m overflowed the objects' millimetre keys (an
    OverflowError found by the mutation test); it is refused with the file and line."""
    (file,) = write_vr_walking([_vr_trial(3)], tmp_path)
    lines = file.read_text().splitlines()
    fields = lines[2].split("#")
    fields[2] = "1e308,0.5;" + fields[2]  # a target at x = 1e308
    lines[2] = "#".join(fields)
    file.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=rf"{file}:3: '1e308' in targets is beyond 1e\+12 m"):
        read_trials(file, **NO_CUT)
