"""Issue 12: the commands on slightly wrong data and mistyped options (no tracebacks, one
overwrite policy, choices checked at parse time, outputs checked first, stdout/stderr)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _cli import commands
from typer.testing import CliRunner

from pmirl.cli import app
from pmirl.data.trial import Trial
from pmirl.data.vr_walking import write_vr_walking

runner = CliRunner()
DETERMINISTIC = {"figure-4.1"}
"""Commands with no random step (everything else must take --seed)."""


def text(result) -> str:
    """Output with rich's panel borders and line wrapping removed."""
    return " ".join(result.output.replace("│", " ").replace("╭", " ").replace("╰", " ").split())


ALL = list(commands())


@pytest.mark.parametrize("path", [p for p, _ in ALL], ids=" ".join)
def test_every_command_has_help_and_rejects_a_bad_option(path):
    result = runner.invoke(app, [*path, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output
    bad = runner.invoke(app, [*path, "--no-such-option"])
    assert bad.exit_code == 2
    assert "No such option" in text(bad) and "Traceback" not in bad.output


@pytest.mark.parametrize("path", [p for p, c in ALL if p[-1] not in DETERMINISTIC], ids=" ".join)
def test_every_random_command_takes_a_seed(path):
    options = {o for c in [dict(ALL)[path]] for p in c.params for o in p.opts}
    assert "--seed" in options


@pytest.mark.parametrize("path", [p for p, _ in ALL], ids=" ".join)
def test_every_command_has_one_overwrite_policy(path):
    options = {o for p in dict(ALL)[path].params for o in p.opts}
    if "--out" in options:
        assert "--force" in options


@pytest.mark.parametrize("path", [p for p, _ in ALL], ids=" ".join)
def test_every_command_that_reads_data_takes_the_cutoffs(path):
    params = dict(ALL)[path].params
    options = {o for p in params for o in p.opts}
    if "--data" in options or "data" in {p.name for p in params}:
        assert {"--cutoff-start", "--cutoff-end"} <= options


def test_version():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and result.stdout.startswith("pmirl 0.")


@pytest.mark.parametrize(
    ("args", "allowed"),
    [
        (["fit", "DATA", "--by", "foo"], "pooled"),
        (["fit", "DATA", "--method", "foo"], "lbfgs"),
        (["fit", "DATA", "--format", "foo"], "vr-walking"),
        (["fit", "DATA", "--intervals", "foo"], "hessian"),
        (["evaluate", "DATA", "--method", "foo"], "cmaes"),
        (["reproduce", "table-4.1", "--objects", "foo"], "nearest"),
        (["reproduce", "table-4.1", "--method", "foo"], "lbfgs"),
    ],
)
def test_choices_are_checked_when_parsing(args, allowed, tmp_path):
    args = [str(tmp_path / "nowhere") if a == "DATA" else a for a in args]
    result = runner.invoke(app, [*args, "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    message = text(result)
    assert "'foo' is not one of" in message and allowed in message
    assert "nowhere" not in message  # rejected before the data were looked at
    assert not (tmp_path / "out").exists()


def _walk(n: int, subject: str, trial: int, task: int, step=0.3, path=True, still=False):
    """A walk along +z past a target and an obstacle; ``still``: the subject never moves."""
    z = np.full(n, -3.0) if still else -3.0 + step * np.arange(n)
    x = 0.2 * np.sin(np.arange(n) / 3.0) if not still else np.zeros(n)
    waypoints = np.array([[0.0, -3.0], [0.0, 0.0], [0.0, 3.0 + step * n]])
    return Trial(
        subject=subject,
        trial=trial,
        task=task,
        t=np.arange(n),
        position=np.stack([x, z], axis=1),
        heading_deg=None,
        targets=np.array([[0.5, 0.0], [-0.6, 2.0]]),
        target_removed_at=np.array([-1, -1]),
        obstacles=np.array([[-0.4, 1.0]]),
        obstacle_removed_at=np.array([-1]),
        path=waypoints if path else np.zeros((0, 2)),
        end=waypoints[-1],
    )


def _fit(data: Path, out: Path, *extra: str):
    return runner.invoke(
        app, ["fit", str(data), "--out", str(out), "--method", "lbfgs", "--quiet", *extra]
    )


def test_never_moving_trial_is_a_clear_error(tmp_path):
    write_vr_walking([_walk(40, "1", 1, 1, still=True)], tmp_path / "data")
    result = _fit(tmp_path / "data", tmp_path / "fit.json")
    assert result.exit_code == 2, result.output
    assert "usable decision" in result.stderr and "Traceback" not in result.output
    assert "1_1_1.data" in result.stderr and "does the subject move" in result.stderr
    assert isinstance(result.exception, SystemExit)


def test_module_without_objects_gets_no_number(tmp_path):
    trials = [_walk(40, "1", k, 3, path=False) for k in (1, 2)]
    write_vr_walking(trials, tmp_path / "data")
    result = _fit(tmp_path / "data", tmp_path / "fit.json")
    assert result.exit_code == 0, result.output
    (fit,) = json.loads((tmp_path / "fit.json").read_text())["fits"]
    assert fit["not_identified"] == ["path"]
    assert fit["normalized_rewards"]["path"] is None and fit["discounts"]["path"] is None
    assert "path" in result.stderr and "not identified" in result.stderr
    rewards = [v for v in fit["normalized_rewards"].values() if v is not None]
    assert abs(sum(abs(v) for v in rewards) - 1) < 1e-9


def test_short_trial_is_excluded_and_the_run_goes_on(tmp_path):
    trials = [_walk(40, "1", 1, 2), _walk(12, "1", 2, 2)]  # 12 < 5 + 15 + 2
    write_vr_walking(trials, tmp_path / "data")
    result = runner.invoke(
        app, ["fit", str(tmp_path / "data"), "--out", str(tmp_path / "f.json"), "--method", "lbfgs"]
    )
    assert result.exit_code == 0, result.output
    assert "excluded 1 trials" in " ".join(result.stderr.split())
    saved = json.loads((tmp_path / "f.json").read_text())
    assert saved["fits"][0]["n_trials"] == 1
    assert list(saved["read_report"]["trials_excluded"].values()) == [1]


def test_cutoffs_are_one_setting_for_both_formats_and_recorded(tmp_path):
    from pmirl.data.table import write_table

    trials = [_walk(45, "1", k, 1) for k in (1, 2)]
    write_vr_walking(trials, tmp_path / "vr")
    write_table(trials, tmp_path / "tab" / "samples.csv", tmp_path / "tab" / "objects.csv")
    fits = {}
    for name in ("vr", "tab"):
        result = _fit(tmp_path / name, tmp_path / f"{name}.json", "--cutoff-start", "3")
        assert result.exit_code == 0, result.output
        saved = json.loads((tmp_path / f"{name}.json").read_text())
        assert saved["settings"]["cutoffs"] == {"drop_first": 3, "drop_last": 15}
        assert saved["data"] == str((tmp_path / name).resolve())
        fits[name] = saved["fits"][0]
    assert fits["vr"]["n_decisions"] == fits["tab"]["n_decisions"]
    assert fits["vr"]["parameters"] == pytest.approx(fits["tab"]["parameters"], rel=1e-9)


def test_outputs_are_checked_before_any_work(tmp_path):
    (tmp_path / "folder").mkdir()
    result = _fit(tmp_path / "nowhere", tmp_path / "folder")  # data missing too
    assert result.exit_code == 2
    assert "is a folder" in text(result) and "nowhere" not in text(result)
    (tmp_path / "file").write_text("x")
    result = runner.invoke(app, ["simulate", "--out", str(tmp_path / "file")])
    assert result.exit_code == 2 and "is a file" in text(result)
    result = runner.invoke(app, ["demo", "--out", str(tmp_path / "file" / "sub")])
    assert result.exit_code == 2 and "is a file" in text(result)


def test_one_overwrite_policy(tmp_path):
    out = tmp_path / "sim"
    args = ["simulate", "--task", "1", "--subjects", "1", "--trials", "1", "--out", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    refused = runner.invoke(app, args)
    assert refused.exit_code == 2 and "--force" in text(refused)
    forced = runner.invoke(app, [*args, "--force", "--quiet"])
    assert forced.exit_code == 0 and forced.output == ""  # --quiet: nothing on the terminal
    fit = tmp_path / "fit.json"
    fit.write_text("{}")
    refused = _fit(out / "vr-walking", fit)
    assert refused.exit_code == 2 and "exists" in text(refused) and fit.read_text() == "{}"
    demo_out = tmp_path / "demo"
    demo_out.mkdir()
    (demo_out / "old.txt").write_text("x")
    refused = runner.invoke(app, ["demo", "--quick", "--out", str(demo_out)])
    assert refused.exit_code == 2 and "not empty" in text(refused)
    refused = runner.invoke(app, ["reproduce", "figure-4.1", "--out", str(demo_out)])
    assert refused.exit_code == 2 and "not empty" in text(refused)


def test_read_report_on_stderr_and_quiet_silences_it(tmp_path):
    write_vr_walking([_walk(40, "1", 1, 4)], tmp_path / "data")
    loud = runner.invoke(
        app, ["fit", str(tmp_path / "data"), "--out", str(tmp_path / "a.json"), "--method", "lbfgs"]
    )
    assert loud.exit_code == 0, loud.output
    assert "cut-offs" in loud.stderr and "cut-offs" not in loud.stdout
    assert "fitting" not in loud.stdout  # the progress bar is not in the results
    quiet = _fit(tmp_path / "data", tmp_path / "b.json")
    assert "cut-offs" not in quiet.output and "r target" in quiet.stdout


def test_internal_error_is_one_line_and_debug_shows_it(tmp_path, monkeypatch):
    import pmirl.navigation.fit as nav_fit

    write_vr_walking([_walk(40, "1", 1, 4)], tmp_path / "data")

    def broken(*args, **kwargs):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(nav_fit, "fit_study", broken)
    result = _fit(tmp_path / "data", tmp_path / "x.json")
    assert result.exit_code == 1
    assert "internal error" in result.stderr and "--debug" in result.stderr
    assert "Traceback" not in result.output and len(result.stderr.strip().splitlines()) <= 3
    debug = runner.invoke(
        app, ["--debug", "fit", str(tmp_path / "data"), "--out", str(tmp_path / "y.json")]
    )
    assert isinstance(debug.exception, ZeroDivisionError)
    anywhere = _fit(tmp_path / "data", tmp_path / "z.json", "--debug")
    assert isinstance(anywhere.exception, ZeroDivisionError)


def test_parquet_without_pyarrow_is_a_clear_error(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a)
    )
    (tmp_path / "samples.parquet").write_bytes(b"PAR1")
    (tmp_path / "objects.parquet").write_bytes(b"PAR1")
    result = _fit(tmp_path, tmp_path / "fit.json")
    assert result.exit_code == 2
    assert "pmirl[parquet]" in text(result) and "samples.parquet" in text(result)
