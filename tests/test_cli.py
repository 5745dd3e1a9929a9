"""The ``pmirl`` command: each command runs end to end on tiny inputs and fails clearly."""

import csv
import json

import pytest
from _cli import commands
from _cluster import local_cluster
from typer.testing import CliRunner

from pmirl.cli import app

runner = CliRunner()


def test_help_lists_every_command():
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    for command in ("demo", "reproduce", "fit", "evaluate", "simulate"):
        assert command in result.output
    result = runner.invoke(app, ["reproduce", "--help"])
    for name in (
        "table-4.1",
        "figure-4.1",
        "figure-4.2",
        "table-4.2",
        "figure-4.4",
        "figure-4.5",
        "figure-4.6",
        "figure-4.7",
        "recovery",
    ):
        assert name in result.output


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "study"
    result = runner.invoke(
        app,
        [
            "simulate",
            "--task",
            "4",
            "--subjects",
            "1",
            "--trials",
            "2",
            "--seed",
            "3",
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    return out


def test_simulate_writes_both_formats_and_refuses_a_used_folder(study):
    assert (study / "truth.json").exists()
    assert sorted(p.name for p in (study / "vr-walking" / "subj1").iterdir()) == [
        "1_1_4.data",
        "1_2_4.data",
    ]
    assert (study / "table" / "samples.csv").exists()
    again = runner.invoke(app, ["simulate", "--task", "4", "--out", str(study)])
    assert again.exit_code == 2
    assert "not empty" in " ".join(again.output.replace("│", " ").split())


def _fit_with_intervals(study, out, intervals):
    result = runner.invoke(
        app,
        ["fit", str(study / "vr-walking"), "--method", "lbfgs", "--out", str(out), "--quiet"]
        + ["--intervals", intervals],
    )
    assert result.exit_code == 0, result.output
    return result


def test_fit_writes_json_with_every_fit(study, tmp_path):
    out = tmp_path / "fit.json"
    result = _fit_with_intervals(study, out, "hessian")
    fits = json.loads(out.read_text())["fits"]
    assert len(fits) == 1 and fits[0]["task"] == 4
    assert abs(sum(abs(v) for v in fits[0]["normalized_rewards"].values()) - 1) < 1e-9
    assert "r target" in result.stdout  # the readable table, on stdout
    assert "wrote" not in result.stdout and "wrote" in result.stderr
    assert fits[0]["intervals"]["target.discount"][0] <= fits[0]["discounts"]["target"]
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    discount = next(r for r in rows if r["parameter"] == "target.discount")
    assert float(discount["low"]) <= float(discount["value"]) <= float(discount["high"])
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"


def test_fit_with_profile_intervals(study, tmp_path):
    out = tmp_path / "fit.json"
    _fit_with_intervals(study, out, "profile")
    fit = json.loads(out.read_text())["fits"][0]
    assert fit["interval_method"].startswith("profile likelihood")
    for name, (low, high) in fit["intervals"].items():
        module, _, parameter = name.partition(".")
        if parameter == "discount":
            assert low <= fit["discounts"][module] <= high


def test_evaluate_on_table_format(study, tmp_path):
    out = tmp_path / "ev.json"
    result = runner.invoke(
        app,
        [
            "evaluate",
            str(study / "table"),
            "--format",
            "table",
            "--folds",
            "2",
            "--no-importance",
            "--out",
            str(out),
            "--quiet",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "modular" in result.stdout and out.exists()
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    assert {r["agent"] for r in rows} >= {"modular", "random"}
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"


def test_bad_data_path_is_a_clear_error(tmp_path):
    result = runner.invoke(app, ["fit", str(tmp_path / "missing"), "--out", str(tmp_path / "x")])
    assert result.exit_code == 2
    assert "missing" in result.output


def test_reproduce_figure_4_1_with_params(tmp_path):
    result = runner.invoke(
        app,
        [
            "reproduce",
            "figure-4.1",
            "--out",
            str(tmp_path),
            "--size",
            "8",
            "--params",
            "1,1,0.9,0.5",
            "--quiet",
        ],
    )
    assert result.exit_code == 0, result.output
    assert (tmp_path / "figure-4.1.png").stat().st_size > 0
    bad = runner.invoke(
        app, ["reproduce", "figure-4.1", "--out", str(tmp_path), "--params", "1,1,0.9"]
    )
    assert bad.exit_code != 0


def test_experiment_on_a_missing_folder_is_a_clear_error(tmp_path):
    for args in (["reproduce", "table-4.2"], ["reproduce", "figure-4.5"], ["demo"]):
        result = runner.invoke(
            app, [*args, "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")]
        )
        assert result.exit_code == 2, (args, result.output)
        assert "error" in result.output and "nowhere" in result.output


def _fits_many() -> list[tuple[str, ...]]:
    """Every command that fits more than one model: fit, evaluate, demo, infer, compare and each
    registry experiment marked ``many_fits``."""
    from pmirl.experiments.registry import experiments

    return [("fit",), ("evaluate",), ("demo",), ("infer",), ("compare",)] + [
        ("reproduce", e.name) for e in experiments() if e.many_fits
    ]


@pytest.mark.parametrize("path", _fits_many(), ids=" ".join)
def test_every_command_that_fits_more_than_one_model_takes_a_dask_cluster(path):
    options = {o for p in dict(commands())[path].params for o in p.opts}
    assert {"--scheduler", "--workers"} <= options


def test_fit_on_a_dask_scheduler_equals_in_process(study, tmp_path):
    args = ["fit", str(study / "vr-walking"), "--by", "trial", "--method", "lbfgs", "--quiet"]
    here = runner.invoke(app, [*args, "--out", str(tmp_path / "here.json")])
    assert here.exit_code == 0, here.output
    with local_cluster() as cluster:
        there = runner.invoke(
            app,
            [
                *args,
                "--out",
                str(tmp_path / "there.json"),
                "--scheduler",
                cluster.scheduler_address,
            ],
        )
    assert there.exit_code == 0, there.output
    fits = [json.loads((tmp_path / f"{n}.json").read_text())["fits"] for n in ("here", "there")]
    assert len(fits[0]) == 2
    untimed = [[{k: v for k, v in f.items() if "time" not in k} for f in run] for run in fits]
    assert untimed[0] == untimed[1]


def test_reproduce_options_keep_their_names_and_reach_the_nested_settings(tmp_path, monkeypatch):
    pytest.importorskip("numpyro")
    pytest.importorskip("arviz")
    from pmirl.experiments.registry import Experiment, ExperimentResult

    seen = {}

    def capture(self, config=None, out=None, progress=True, **inputs):
        seen[self.name] = config
        return ExperimentResult(self.name, {}, {})

    monkeypatch.setattr(Experiment, "run", capture)
    commands = {
        "arbitration": ["--data", str(tmp_path), "--folds", "3", "--rules", "schedule"],
        "arbitration-recovery": ["--trials", "12", "--datasets", "2"],
        "calibration": ["--replicates", "9"],
    }
    for name, args in commands.items():
        out = str(tmp_path / name)
        result = runner.invoke(app, ["reproduce", name, *args, "--seed", "3", "--out", out])
        assert result.exit_code == 0, (name, result.output)
    arbitration = seen["arbitration"]
    assert arbitration.fits.folds == 3 and arbitration.rules == ("sum", "schedule")
    assert arbitration.loo is None and arbitration.seed == 3
    recovery = seen["arbitration-recovery"]
    assert (recovery.size.n_trials, recovery.n_datasets) == (12, 2)
    assert seen["calibration"].sbc.replicates == 9 and seen["calibration"].sbc.seed == 3
    loo = ["--data", str(tmp_path), "--loo", "--loo-draws", "40", "--out", str(tmp_path / "loo")]
    assert runner.invoke(app, ["reproduce", "arbitration", *loo]).exit_code == 0
    assert (seen["arbitration"].loo.chains, seen["arbitration"].loo.draws) == (2, 40)
    alone = ["--data", str(tmp_path), "--loo-draws", "40", "--out", str(tmp_path / "alone")]
    result = runner.invoke(app, ["reproduce", "arbitration", *alone])
    assert result.exit_code != 0 and "give loo before setting loo.draws" in result.output
