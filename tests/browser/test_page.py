"""The page file: self-contained, safe embedding of the data, the report command."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from pmirl.browser.page import SIZE_LIMIT_BYTES, _dumps, json_for_html, render
from pmirl.cli import app


def _embedded(text: str) -> dict:
    match = re.search(r'<script type="application/json" id="pmirl-data">(.*?)</script>', text, re.S)
    return json.loads(match.group(1))


def test_data_cannot_end_its_script_block():
    hostile = {"title": "</script><script>alert(1)</script>", "x": "a & b > c\u2028"}
    text = json_for_html(hostile)
    assert "</" not in text and "<" not in text
    assert json.loads(text) == hostile


def test_the_page_is_self_contained(study):
    text = study["page"].read_text()
    assert len(text.encode()) < SIZE_LIMIT_BYTES
    # nothing is fetched: no external scripts, styles, images or fonts
    assert not re.search(r'(src|href)\s*=\s*"(https?:)?//', text)
    assert "<script src" not in text and "@import" not in text
    assert _embedded(text)["trials"][0]["id"] == study["content"]["trials"][0]["id"]


def test_non_finite_numbers_become_null():
    text = render({"title": "t", "value": float("nan"), "nested": [float("inf"), 1.5]})
    assert _embedded(text)["value"] is None and _embedded(text)["nested"] == [None, 1.5]


def _slow_finite(value):
    """Every non-finite float as None, visiting every number (the reference)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _slow_finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_slow_finite(v) for v in value]
    return value


def test_json_takes_apart_only_what_holds_a_nan():
    """The page's JSON is that of the data with every NaN and infinity replaced by None,
    wherever they sit: at the top, deep in lists and tuples, beside strings that spell them,
    under keys that are not strings."""
    nan, inf = float("nan"), float("inf")
    value = {
        "clean": [[0.1, 2.0], [3.5, -1e-300]] * 50,
        "deep": {"a": [[1.0, [2.0, (nan, 3.0)]], {"b": -inf}], "c": "NaN, Infinity"},
        1: nan,
        2.5: (1.0, inf),
        None: [True, None, "x"],
        "np": np.array([1.0, np.nan, 2.0]).tolist() + [np.float64("inf"), np.float64(4.0)],
        "empty": [[], {}, ()],
    }
    expected = json.dumps(_slow_finite(value), separators=(",", ":"), allow_nan=False)
    assert _dumps(value) == expected
    assert _dumps(nan) == "null" and _dumps([1.0, 2.0]) == "[1.0,2.0]"
    with pytest.raises(TypeError):
        _dumps({"x": [nan, object()]})


def test_report_command(tmp_path, study):
    out = tmp_path / "out"
    out.mkdir()
    (out / "fit.json").write_text((study["out"] / "fit.json").read_text())
    runner = CliRunner()
    missing = runner.invoke(app, ["report", str(out), "--quiet"])
    assert missing.exit_code == 2 and "--data" in missing.output
    assert not (out / "report.html").exists()
    args = ["report", str(out), "--data", str(study["data"]), "--no-intervals", "--quiet"]
    done = runner.invoke(app, args)
    assert done.exit_code == 0, done.output
    content = _embedded((out / "report.html").read_text())
    assert len(content["trials"]) == len(study["trials"])
    assert content["interval_level"] is None and content["parameters"][0]["intervals"] == {}
    again = runner.invoke(app, args)
    assert again.exit_code == 2 and "--force" in again.output
    assert runner.invoke(app, [*args, "--force"]).exit_code == 0
