"""The generic table's optional ``group`` column: read into ``Trial.meta['group']``, written
back, validated, and used by ``pmirl infer`` to group subjects without ``--groups``."""

import dataclasses
import json

import pytest
from typer.testing import CliRunner

from pmirl.cli import app
from pmirl.data.table import read_table, write_table
from pmirl.navigation.simulate import simulate_study
from pmirl.population.study import task_data

SAMPLES = """subject,trial,task,t,x,y,group
s1,1,4,0,0.0,-2.0,patient
s1,1,4,1,0.0,-1.8,patient
s2,1,4,0,0.0,-2.0,
s2,1,4,1,0.1,-1.8,
"""
OBJECTS = """subject,trial,kind,x,y,order
s1,1,path,0.0,2.0,0
s2,1,path,0.0,2.0,0
"""
NO_CUT = {"drop_first": 0, "drop_last": 0}


def _write(folder, samples):
    (folder / "samples.csv").write_text(samples)
    (folder / "objects.csv").write_text(OBJECTS)
    return folder / "samples.csv", folder / "objects.csv"


def test_group_column_reaches_meta_and_round_trips(tmp_path):
    trials, _ = read_table(*_write(tmp_path, SAMPLES), **NO_CUT)
    assert trials[0].meta["group"] == "patient"
    assert "group" not in trials[1].meta  # an empty cell: no group
    out = tmp_path / "out"
    out.mkdir()
    write_table(trials, out / "samples.csv", out / "objects.csv")
    again, _ = read_table(out / "samples.csv", out / "objects.csv", **NO_CUT)
    assert [t.meta.get("group") for t in again] == ["patient", None]


def test_a_group_that_changes_within_a_trial_is_named(tmp_path):
    bad = SAMPLES.replace("s1,1,4,1,0.0,-1.8,patient", "s1,1,4,1,0.0,-1.8,control")
    with pytest.raises(ValueError, match=r"samples.csv:3: group 'control' differs"):
        read_table(*_write(tmp_path, bad), **NO_CUT)


@pytest.fixture(scope="module")
def grouped_study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("grouped")
    trials, _ = simulate_study(tasks=4, n_subjects=2, n_trials=2, seed=5)
    labels = {"1": "control", "2": "patient"}
    trials = [dataclasses.replace(t, meta={**t.meta, "group": labels[t.subject]}) for t in trials]
    write_table(trials, folder / "samples.csv", folder / "objects.csv")
    return folder


def test_task_data_groups_subjects_by_the_column(grouped_study):
    trials, _ = read_table(grouped_study / "samples.csv", grouped_study / "objects.csv")
    data, _ = task_data(trials, 4)
    assert data.groups == ("control", "patient")
    assert dict(zip(data.subjects, data.group_of_subject.tolist(), strict=True)) == {
        "1": 0,
        "2": 1,
    }


@pytest.mark.slow
def test_infer_groups_by_the_column_without_groups_file(grouped_study, tmp_path):
    out = tmp_path / "out"
    args = ["infer", str(grouped_study), "--task", "4", "--out", str(out), "--chains", "2"]
    args += ["--warmup", "20", "--draws", "20", "--ppc-draws", "0", "--quiet"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["groups"]) == {"control", "patient"}
    assert (out / "group_contrasts.csv").is_file()
