"""Tests for pmirl.experiments.figure_4_1 (thesis Figure 4.1)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from pmirl.experiments.figure_4_1 import CSV_COLUMNS, DEFAULT_PARAMS, Config, run, value_grids


def test_tiny_run_writes_png_csv_json(tmp_path):
    config = Config(size=8, param_sets=((1.0, 1.0, 0.9, 0.9), (1.0, -1.0, 0.5, 0.8)))
    result = run(config, tmp_path, progress=False)
    png = (tmp_path / "figure-4.1.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
    with (tmp_path / "figure-4.1.csv").open() as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert tuple(reader.fieldnames) == CSV_COLUMNS
    assert len(rows) == 2 * 64
    data = json.loads((tmp_path / "figure-4.1.json").read_text())
    assert np.array(data["values"]).shape == (2, 8, 8)
    np.testing.assert_allclose(np.array(data["values"]), result["values"])
    by_cell = {(int(r["panel"]), int(r["row"]), int(r["col"])): float(r["value"]) for r in rows}
    assert by_cell[(2, 3, 5)] == pytest.approx(result["values"][1, 3, 5])


def test_objects_default_to_upper_left_and_lower_right():
    config = Config(size=20)
    assert config.object1 == (5, 5) and config.object2 == (14, 14)


def test_values_are_the_closed_form():
    config = Config(size=8, param_sets=((1.0, -0.5, 0.9, 0.6),))
    v = value_grids(config)[0]
    (r1, c1), (r2, c2) = config.object1, config.object2
    for row in range(8):
        for col in range(8):
            d1 = abs(row - r1) + abs(col - c1)
            d2 = abs(row - r2) + abs(col - c2)
            assert v[row, col] == pytest.approx(0.9**d1 - 0.5 * 0.6**d2)


def test_positive_rewards_peak_at_the_objects():
    v = value_grids(Config(size=10, param_sets=DEFAULT_PARAMS[:1]))[0]
    config = Config(size=10)
    assert np.unravel_index(v.argmax(), v.shape) in (config.object1, config.object2)
    v3 = value_grids(Config(size=10, param_sets=(DEFAULT_PARAMS[2],)))[0]
    assert np.unravel_index(v3.argmin(), v3.shape) == config.object2  # the avoided object


def test_config_rejects_bad_input():
    with pytest.raises(ValueError, match="r1, r2, gamma1, gamma2"):
        Config(param_sets=((1.0, 1.0, 0.9),))
    with pytest.raises(ValueError, match="discounts"):
        Config(param_sets=((1.0, 1.0, 0.9, 1.2),))
    with pytest.raises(ValueError, match="share cell"):
        Config(size=6, object1=(2, 2), object2=(2, 2))
    with pytest.raises(ValueError, match="param_sets is empty"):
        Config(param_sets=())
