"""Tests for pmirl.experiments.table_4_1 (thesis Table 4.1) on tiny and realistic configurations."""

from __future__ import annotations

import csv
import itertools
import json

import numpy as np
import pytest

from pmirl.experiments.table_4_1 import (
    CSV_COLUMNS,
    THESIS_RECOVERED,
    THESIS_TASKS,
    Config,
    run,
)


def test_tiny_run_writes_the_three_files(tmp_path):
    config = Config(
        size=6, n_objects=1, n_layouts=2, tasks=(THESIS_TASKS[2],), n_grid=5, equivalence_grid=5
    )
    result = run(config, tmp_path, progress=False)
    for name in ("table-4.1.md", "table-4.1.csv", "table-4.1.json"):
        assert (tmp_path / name).stat().st_size > 0
    with (tmp_path / "table-4.1.csv").open() as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert tuple(reader.fieldnames) == CSV_COLUMNS
    assert len(rows) == 2 * 4  # settings x parameters
    assert {r["setting"] for r in rows} == {"eta-estimated", "eta-fixed"}
    for r in rows:
        assert 0.0 <= float(r["agreement_min"]) <= float(r["agreement_mean"]) <= 1.0
        assert float(r["min"]) <= float(r["mean"]) <= float(r["max"])
        assert r["n_layouts"] == "2"
    thesis = [float(r["thesis"]) for r in rows if r["setting"] == "eta-fixed"]
    assert thesis == list(THESIS_RECOVERED[2])
    # Every discount got a profile interval (layout 0) in both settings; rewards only with eta=1.
    by_key = {(r["setting"], r["parameter"]): r for r in rows}
    assert by_key[("eta-estimated", "r1")]["interval_low"] == ""
    for setting, label in itertools.product(("eta-estimated", "eta-fixed"), ("gamma1", "gamma2")):
        lo, hi = (float(by_key[(setting, label)][k]) for k in ("interval_low", "interval_high"))
        assert 0.0 <= lo <= hi <= 1.0
    md = (tmp_path / "table-4.1.md").read_text()
    assert "thesis, recovered" in md and "same policy as the truth" in md
    data = json.loads((tmp_path / "table-4.1.json").read_text())
    assert data["config"]["size"] == 6
    assert len(data["tasks"]["task1"]["eta-fixed"]) == 2
    assert result["rows"][0]["task"] == 1


def test_sum_objects_single_setting_without_intervals(tmp_path):
    config = Config(
        size=5,
        n_objects=2,
        n_layouts=1,
        tasks=((1.0, 0.5, 0.8, 0.6),),
        objects="sum",
        settings=("eta-fixed",),
        intervals=None,
        equivalence_grid=0,
    )
    result = run(config, tmp_path, progress=False)
    assert {r["setting"] for r in result["rows"]} == {"eta-fixed"}
    assert all(r["thesis"] is None and r["interval_low"] is None for r in result["rows"])
    assert "thesis, recovered" not in (tmp_path / "table-4.1.md").read_text()


def test_on_a_dask_cluster_every_job_is_a_work_unit_with_the_same_records(tmp_path):
    """Layouts x settings (and the policy-equivalent set) as units on a real 2-worker cluster
    (through ``parallel.cluster``): the records equal the thread pool's in this process."""
    distributed = pytest.importorskip("distributed")
    from _cluster import on_local_cluster, untimed

    from pmirl.report import to_jsonable

    config = Config(
        size=5,
        n_objects=1,
        n_layouts=2,
        tasks=(THESIS_TASKS[2],),
        intervals=None,
        equivalence_grid=5,
        interval_layouts=1,
    )
    here = run(config, tmp_path / "here", progress=False)
    with on_local_cluster() as client, distributed.get_task_stream(client) as stream:
        there = run(config, tmp_path / "there", progress=False)
    # a batch per setting, one equivalent set, then a record per layout and setting
    assert len(stream.data) == 2 + 1 + 2 * 2

    def same(result):
        fits = untimed(to_jsonable(result["tasks"]))
        for task in fits.values():
            for setting in config.settings:
                for record in task[setting]:
                    record.pop("fit_seconds")
        return fits, to_jsonable(result["rows"])

    assert same(there) == same(here)


def test_batched_fits_agree_with_pycmas_one_at_a_time(tmp_path):
    """The default (each setting's fits at once, compiled) against pycma fit by fit."""
    config = Config(
        size=6, n_objects=2, n_layouts=3, tasks=(THESIS_TASKS[0],), intervals=None,
        equivalence_grid=0,
    )  # fmt: skip
    assert config.fits_batched and not Config(restarts=1).fits_batched
    batched = run(config, tmp_path / "batched", progress=False)["tasks"]["task1"]
    serial = run(Config(**{**config.__dict__, "batched": False}), tmp_path / "serial", False)
    for setting in config.settings:
        for a, b in zip(batched[setting], serial["tasks"]["task1"][setting], strict=True):
            assert a["ll_fit"] == pytest.approx(b["ll_fit"], abs=1e-4)
            assert a["message"].split()[0] == b["message"].split("=")[0]  # the same stop test


def test_config_rejects_bad_input():
    with pytest.raises(ValueError, match="r_1..r_M"):
        Config(tasks=((1.0, 1.0, 0.9),))
    with pytest.raises(ValueError, match="discounts"):
        Config(tasks=((1.0, 1.0, 0.9, 1.5),))
    with pytest.raises(ValueError, match="objects"):
        Config(objects="all")
    with pytest.raises(ValueError, match="settings"):
        Config(settings=("eta-free",))
    with pytest.raises(ValueError, match="ties"):
        Config(ties="first")
    with pytest.raises(ValueError, match="method"):
        Config(method="adam")
    assert Config(tasks=((1.0, 0.5, -0.5, 0.9, 0.8, 0.7),)).thesis_values(0) is None


@pytest.mark.slow
def test_thesis_config_recovers_the_policy_with_eta_estimated(tmp_path):
    """The full thesis configuration (20x20, 5 objects per module, 10 layouts, 3 tasks)."""
    result = run(Config(), tmp_path, progress=False)
    for row in result["rows"]:
        if row["setting"] == "eta-estimated":
            assert row["agreement_min"] >= 0.99, row
            if row["parameter"].startswith("r"):
                assert np.sign(row["mean"]) == np.sign(row["truth"])
