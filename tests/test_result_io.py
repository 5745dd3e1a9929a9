"""FitResult as a tidy DataFrame and as JSON: save, load, and the loaded result predicts alike."""

import dataclasses
import json

import numpy as np
import pytest
from _navigation_synth import synthetic_decisions

from pmirl.fitting import FitResult, fit
from pmirl.fitting.result import FRAME_COLUMNS, model_from_dict, model_to_dict
from pmirl.model import ModularModel
from pmirl.modules import Module

MODULES = (
    Module("target", discount_bounds=(0.1, 0.9)),
    Module("obstacle", discount_bounds=(0.1, 0.9), radius_bounds=(0.0, 0.5)),
    Module("path", discount_bounds=(0.1, 0.9), fixed_reward=0.4),
)


@pytest.fixture(scope="module")
def data():
    return synthetic_decisions(n_subjects=1, trials_per_subject=4, per_trial=60, seed=2).demos


@pytest.fixture(scope="module")
def result(data) -> FitResult:
    model = ModularModel(MODULES, estimate_eta=True, eta_max=500.0)
    return fit(model, data, method="lbfgs", n_starts=2, intervals="hessian")


def test_frame_has_one_row_per_module_and_parameter(result):
    frame = result.to_frame()
    assert tuple(frame.columns) == FRAME_COLUMNS
    assert list(zip(frame["module"], frame["parameter"], strict=True)) == [
        ("target", "reward"),
        ("target", "discount"),
        ("target", "radius"),
        ("obstacle", "reward"),
        ("obstacle", "discount"),
        ("obstacle", "radius"),
        ("path", "reward"),
        ("path", "discount"),
        ("path", "radius"),
        ("", "eta"),
    ]
    rows = frame.set_index(["module", "parameter"])
    np.testing.assert_array_equal(
        rows.xs("reward", level=1)["normalized"], result.normalized_rewards
    )
    np.testing.assert_array_equal(rows.xs("discount", level=1)["value"], result.discounts)
    assert rows.loc[("", "eta"), "value"] == result.eta
    fitted = rows["fitted"]
    assert not fitted[("path", "reward")] and not fitted[("target", "radius")]
    assert fitted[("obstacle", "radius")] and fitted[("", "eta")]
    for name, (low, high) in result.intervals.items():
        module, parameter = name.split(".")
        assert rows.loc[(module, parameter), "low"] == low
        assert rows.loc[(module, parameter), "high"] == high
    assert (
        rows.loc[("target", "discount"), "normalized_low"]
        == rows.loc[("target", "discount"), "low"]
    )
    # fixed parameters have no interval
    assert np.isnan(rows.loc[("path", "reward"), "low"])
    assert np.isnan(rows.loc[("target", "reward"), "normalized_low"])


def test_frame_keeps_intervals_without_a_row(result):
    other = FitResult(
        **{**vars(result), "intervals": {"target.normalized_reward": (0.1, 0.3), "x.y": (1.0, 2.0)}}
    )
    rows = other.to_frame().set_index(["module", "parameter"])
    assert rows.loc[("target", "reward"), "normalized_low"] == 0.1
    assert rows.loc[("x", "y"), "high"] == 2.0 and np.isnan(rows.loc[("x", "y"), "value"])


def test_save_load_round_trip_predicts_alike(tmp_path, result, data):
    path = result.save(tmp_path / "fit.json")
    loaded = FitResult.load(path)
    assert loaded.model == result.model
    np.testing.assert_array_equal(loaded.params, result.params)
    assert loaded.intervals == result.intervals
    assert loaded.to_dict() == result.to_dict()
    np.testing.assert_array_equal(loaded.policy(data.features), result.policy(data.features))
    np.testing.assert_array_equal(loaded.q_values(data.features), result.q_values(data.features))
    per_decision = loaded.decision_log_likelihoods(data)
    np.testing.assert_array_equal(per_decision, result.decision_log_likelihoods(data))
    assert per_decision.shape == (len(data),)
    assert per_decision.sum() == pytest.approx(result.log_likelihood, rel=1e-9)
    assert loaded.to_frame().equals(result.to_frame())


def test_saved_file_is_plain_json(tmp_path, result):
    path = result.save(tmp_path / "fit.json")
    raw = path.read_bytes()
    assert not raw.startswith(b"\x80")  # a pickle stream starts with the PROTO opcode
    saved = json.loads(raw.decode("utf-8"))
    assert saved["format"] == "pmirl.FitResult"
    assert saved["parameter_names"] == list(result.model.parameter_names)

    def plain(value) -> bool:
        if isinstance(value, dict):
            return all(isinstance(k, str) and plain(v) for k, v in value.items())
        if isinstance(value, list):
            return all(plain(v) for v in value)
        return value is None or isinstance(value, bool | int | float | str)

    assert plain(saved)
    assert "pickle" not in raw.decode() and "__class__" not in raw.decode()


def test_model_dict_round_trip():
    model = ModularModel(MODULES, estimate_eta=False, eta=2.5)
    again = model_from_dict(json.loads(json.dumps(model_to_dict(model))))
    assert again == model and isinstance(again.modules[1].radius_bounds, tuple)
    saved = model_to_dict(model)
    assert set(saved) == {f.name for f in dataclasses.fields(ModularModel)}
    del saved["eta_max"]  # a field a file lacks keeps its default
    assert model_from_dict(saved).eta_max == ModularModel(MODULES).eta_max
    with pytest.raises(ValueError, match=r"model: unknown field\(s\) \['colour'\]"):
        model_from_dict({**saved, "colour": "red"})


def test_load_errors_name_the_file(tmp_path, result):
    with pytest.raises(ValueError, match="nothing.json: no such file"):
        FitResult.load(tmp_path / "nothing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "pmirl.FitResult",\n  "version": ')
    with pytest.raises(ValueError, match=r"bad.json:2: not valid JSON"):
        FitResult.load(bad)
    bad.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ValueError, match="bad.json: not a saved pmirl.FitResult"):
        FitResult.load(bad)
    saved = result.to_json_dict()
    bad.write_text(json.dumps({**saved, "version": 99}))
    with pytest.raises(ValueError, match="bad.json: pmirl.FitResult format version 99"):
        FitResult.load(bad)
    bad.write_text(json.dumps({k: v for k, v in saved.items() if k != "params"}))
    with pytest.raises(ValueError, match="bad.json: missing entry 'params'"):
        FitResult.load(bad)
    bad.write_text(json.dumps({**saved, "params": saved["params"][:-1]}))
    with pytest.raises(ValueError, match="bad.json: theta must have 6 entries"):
        FitResult.load(bad)
    module = {**saved["model"]["modules"][0], "colour": "red"}
    bad.write_text(json.dumps({**saved, "model": {**saved["model"], "modules": [module]}}))
    with pytest.raises(ValueError, match=r"module 'target': unknown field\(s\) \['colour'\]"):
        FitResult.load(bad)


def test_model_with_a_combination_rule_round_trips():
    from pmirl.arbitration import Rule

    model = ModularModel(MODULES, estimate_eta=True, rule=Rule("schedule", urgency_bounds=(-2, 2)))
    again = model_from_dict(json.loads(json.dumps(model_to_dict(model))))
    assert again == model and again.parameter_names == model.parameter_names


def test_frame_has_a_row_per_rule_parameter_and_round_trips(tmp_path, data):
    from pmirl.arbitration import Rule

    model = ModularModel(MODULES, estimate_eta=True, eta_max=500.0, rule=Rule("state-weights"))
    result = fit(model, data, method="lbfgs", n_starts=1, intervals="hessian")
    frame = result.to_frame()
    rule_names = model.parameter_names[-6:]
    assert rule_names[0] == "target.midpoint" and rule_names[-1] == "path.slope"
    tail = frame.iloc[-6:]
    assert [f"{m}.{p}" for m, p in zip(tail["module"], tail["parameter"], strict=True)] == list(
        rule_names
    )
    np.testing.assert_array_equal(tail["value"], model.rule_parameters(result.params))
    np.testing.assert_array_equal(tail["normalized"], tail["value"])
    assert tail["fitted"].all()
    rows = frame.set_index(["module", "parameter"])
    for name in rule_names:  # the Hessian intervals land on the rule rows
        module, _, parameter = name.rpartition(".")
        low, high = result.intervals[name]
        assert rows.loc[(module, parameter), "low"] == low
        assert rows.loc[(module, parameter), "high"] == high
    assert len(frame) == 10 + 6  # no interval made a row of its own
    loaded = FitResult.load(result.save(tmp_path / "rule-fit.json"))
    assert loaded.to_frame().equals(frame)


def test_schedule_rows_are_named_by_the_rule():
    from pmirl.arbitration import Rule

    model = ModularModel(MODULES, rule=Rule("schedule"))
    theta = model.pack((1.0, -1.0, 0.4), (0.5, 0.5, 0.5), rule_params=(2.0, -0.5, 0.25))
    result = FitResult(model, theta, -1.0, -1.0, 1, True, "", 0.0, "lbfgs", 1)
    rows = result.to_frame().set_index(["module", "parameter"])
    assert rows.loc[("schedule", "temperature"), "value"] == 2.0
    assert rows.loc[("obstacle", "urgency"), "value"] == -0.5
    assert rows.loc[("path", "urgency"), "value"] == 0.25
    hidden = FitResult(**{**vars(result), "not_identified": ("obstacle",)}).to_frame()
    assert np.isnan(hidden.set_index(["module", "parameter"]).loc[("obstacle", "urgency"), "value"])
