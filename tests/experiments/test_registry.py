"""Tests of pmirl.experiments.registry and the commands generated from it."""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from pmirl.cli import app
from pmirl.experiments import registry
from pmirl.experiments.registry import (
    EXPERIMENTS,
    Experiment,
    ExperimentResult,
    Option,
    parse_floats,
)

THESIS = ("table-4.1", "figure-4.1", "figure-4.2", "table-4.2") + tuple(
    f"figure-4.{n}" for n in (4, 5, 6, 7)
)


def test_every_thesis_table_and_figure_is_registered():
    assert set(THESIS) | {"recovery"} <= set(EXPERIMENTS)


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_each_entry_has_a_config_and_a_run(name):
    experiment = registry.get(name)
    module = experiment.load()
    assert dataclasses.is_dataclass(module.Config)
    params = list(inspect.signature(module.run).parameters)
    assert params[:3] == ["config", "out", "progress"]
    fields = {f.name for f in dataclasses.fields(module.Config)}
    assert ("data" in fields) or not experiment.needs_data
    for option in experiment.options:
        if option.fields is None:
            assert _has_field(module.Config, option.field or option.name), (name, option.name)


def _has_field(cls: type, dotted: str) -> bool:
    """Whether ``cls`` has the field ``dotted`` (``"fits.folds"``: in the default of ``fits``)."""
    name, _, rest = dotted.partition(".")
    field = {f.name: f for f in dataclasses.fields(cls)}.get(name)
    if field is None or not rest:
        return field is not None
    default = field.default_factory() if callable(field.default_factory) else field.default
    return dataclasses.is_dataclass(default) and _has_field(type(default), rest)


def test_dotted_fields_set_nested_settings():
    entry = registry.get("arbitration-recovery")
    config = entry.config_from_options(datasets=2, trials=12, seed=4)
    assert (config.n_datasets, config.size.n_trials, config.seed) == (2, 12, 4)
    assert config.size.max_steps == 400 and config.fits.folds == 4  # the other defaults stay
    quick = entry.config_from_options(quick=True, trials=32)
    assert (quick.size.n_trials, quick.fits.folds, quick.fits.n_starts) == (8, 2, 1)
    given = registry.nested_fields(
        entry.load().Config, {"fits": config.fits, "fits.folds": 3, "size.n_subjects": 2}
    )
    assert given["fits"].cmaes_evaluations == config.fits.cmaes_evaluations
    assert given["fits"].folds == 3 and given["size"].n_subjects == 2
    with pytest.raises(ValueError, match="has no field 'sizes'"):
        registry.nested_fields(entry.load().Config, {"sizes.n_trials": 2})
    with pytest.raises(ValueError, match="n_trials must be >= 1"):
        entry.config_from_options(trials=0)
    arbitration = registry.get("arbitration").config_from_options(
        data=Path("x"), folds=3, rules=["schedule"]
    )
    assert arbitration.fits.folds == 3 and arbitration.rules == ("sum", "schedule")


def test_unknown_names_and_duplicates_are_refused():
    with pytest.raises(ValueError, match="no experiment 'figure-9.9'"):
        registry.get("figure-9.9")
    with pytest.raises(ValueError, match="already registered"):
        registry.register(EXPERIMENTS["recovery"])


def test_options_map_to_config_fields():
    table = registry.get("table-4.1")
    config = table.config_from_options(layouts=3, method="lbfgs", objects="sum", seed=7)
    assert (config.n_layouts, config.method, config.objects, config.seed) == (3, "lbfgs", "sum", 7)
    quick = registry.get("figure-4.2").config_from_options(quick=True, repetitions=9)
    assert quick.n_repetitions == 2 and quick.sample_sizes == (10, 100, 400)
    params = registry.get("figure-4.1").config_from_options(params=["1,1,0.9,0.5"])
    assert params.param_sets == ((1.0, 1.0, 0.9, 0.5),)
    with pytest.raises(ValueError, match="expected 4 numbers"):
        parse_floats("1,2", 4, "--params")
    cut = registry.get("figure-4.4").config_from_options(
        data=Path("x"), cutoff_start=0, cutoff_end=3
    )
    assert (cut.drop_first, cut.drop_last) == (0, 3)
    assert Option("n", int, "h").config_fields(None) == {}


def test_result_reads_its_summary_and_holds_paths():
    result = ExperimentResult("x", {"table": "t"}, {"png": "a/b.png"})
    assert result["table"] == "t" and "table" in result and result.get("nope", 1) == 1
    assert result.files == {"png": Path("a/b.png")}


def test_run_insists_on_the_result_type(tmp_path, monkeypatch):
    fake = Experiment("fake", "pmirl.experiments.figure_4_1", "a fake")
    module = fake.load()
    monkeypatch.setattr(module, "run", lambda config, out, progress=True: {"files": {}})
    with pytest.raises(TypeError, match="returned dict"):
        fake.run(None, tmp_path)


def _options(command) -> set[str]:
    return {o for p in command.params for o in p.opts}


def test_reproduce_commands_are_generated_from_the_registry():
    group = typer.main.get_command(app).commands["reproduce"]
    assert set(group.commands) == set(EXPERIMENTS)
    for name, experiment in EXPERIMENTS.items():
        options = _options(group.commands[name])
        assert {"--out", "--quiet", "--force"} <= options, name
        assert ("--data" in options) == experiment.needs_data, name
        assert ("--seed" in options) == experiment.seeded, name
        for option in experiment.options:
            assert "--" + option.name.replace("_", "-") in options, (name, option.name)


def test_a_generated_command_runs_its_experiment(tmp_path):
    out = tmp_path / "f41"
    args = ["reproduce", "figure-4.1", "--out", str(out), "--size", "6", "--quiet"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert (out / "figure-4.1.png").stat().st_size > 0
