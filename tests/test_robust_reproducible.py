"""Reproducibility (issue 12): two runs with the same seed write byte-identical results, timings
aside, for ``simulate``, ``fit``, ``evaluate`` and ``reproduce`` commands."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pmirl.cli import app

runner = CliRunner()
TIMING_KEYS = ("wall_time", "wall_time_s", "seconds", "elapsed_s")


def _without_timings(value):
    if isinstance(value, dict):
        return {
            k: _without_timings(v)
            for k, v in value.items()
            if not any(k == t or k.endswith(f"_{t}") for t in TIMING_KEYS)
        }
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def _contents(folder: Path) -> dict[str, bytes | object]:
    """Every file under ``folder`` by relative path: bytes, or JSON without timings; the
    output folder's own name (written into some results) reads ``<out>``."""
    out = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        key = str(path.relative_to(folder))
        data = path.read_bytes().replace(str(folder).encode(), b"<out>")
        if path.suffix == ".md":  # a report's own wall time (Table 4.1: "Wall time 3.4 s.")
            data = re.sub(rb"Wall time [0-9.]+ s", b"Wall time <t> s", data)
        out[key] = _without_timings(json.loads(data)) if path.suffix == ".json" else data
    return out


def _run(args: list[str]) -> None:
    result = runner.invoke(app, [*args, "--quiet"])
    assert result.exit_code == 0, result.output


def _twice(tmp_path: Path, args) -> tuple[dict, dict]:
    for name in ("a", "b"):
        _run(args(tmp_path / name))
    return _contents(tmp_path / "a"), _contents(tmp_path / "b")


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("repro") / "study"
    _run(
        ["simulate", "--task", "2", "--subjects", "1", "--trials", "2", "--seed", "5"]
        + ["--out", str(out)]
    )
    return out


def test_simulate_is_byte_identical(tmp_path):
    first, second = _twice(
        tmp_path,
        lambda out: (
            ["simulate", "--task", "3", "--subjects", "2", "--trials", "1", "--seed", "9"]
            + ["--out", str(out)]
        ),
    )
    assert first == second and any(k.endswith(".data") for k in first)
    other = tmp_path / "c"
    _run(
        ["simulate", "--task", "3", "--subjects", "2", "--trials", "1", "--seed", "10"]
        + ["--out", str(other)]
    )
    assert _contents(other) != first  # the seed matters


def test_fit_is_byte_identical(tmp_path, study):
    first, second = _twice(
        tmp_path,
        lambda out: (
            ["fit", str(study / "table"), "--method", "cmaes", "--seed", "3"]
            + ["--out", str(out / "fit.json")]
        ),
    )
    assert first == second
    assert set(first) == {"fit.json", "fit.csv", "fit.png"}


def test_evaluate_is_byte_identical(tmp_path, study):
    first, second = _twice(
        tmp_path,
        lambda out: (
            ["evaluate", str(study / "vr-walking"), "--folds", "2", "--no-importance"]
            + ["--method", "lbfgs", "--seed", "4", "--out", str(out / "ev.json")]
        ),
    )
    assert first == second
    assert set(first) == {"ev.json", "ev.csv", "ev.png"}


def test_reproduce_figure_4_1_is_byte_identical(tmp_path):
    first, second = _twice(
        tmp_path, lambda out: ["reproduce", "figure-4.1", "--size", "8", "--out", str(out)]
    )
    assert first == second and any(k.endswith(".png") for k in first)


@pytest.mark.slow
def test_reproduce_table_4_1_is_byte_identical(tmp_path):
    first, second = _twice(
        tmp_path,
        lambda out: (
            ["reproduce", "table-4.1", "--layouts", "1", "--method", "lbfgs"]
            + ["--seed", "2", "--out", str(out)]
        ),
    )
    assert first == second
