"""Issue 12: atomic writes, safe loading (no pickle, no eval), the forest plot at 50 subjects,
the process-wide JAX 64-bit mode."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pmirl.atomic import atomic_path, atomic_write_text
from pmirl.report import write_csv, write_json

SRC = Path(__file__).resolve().parents[1] / "src" / "pmirl"


def test_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "result.json"
    write_json(target, {"old": 1})
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
        tmp.write_text('{"new": ')  # half written
        raise KeyboardInterrupt
    assert target.read_text().strip() == '{\n  "old": 1\n}'
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_writers_are_atomic(tmp_path, monkeypatch):
    import csv as csv_module

    def broken(*args, **kwargs):
        raise OSError("disk full")

    write_csv(tmp_path / "t.csv", [{"a": 1}])
    monkeypatch.setattr(csv_module.DictWriter, "writerow", broken)
    with pytest.raises(OSError, match="disk full"):
        write_csv(tmp_path / "t.csv", [{"a": 2}])
    assert (tmp_path / "t.csv").read_text().splitlines() == ["a", "1"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]
    assert atomic_write_text(tmp_path / "x.txt", "hi").stat().st_mode & 0o044  # readable


def _calls(tree: ast.AST) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            names.add(f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", ""))
            for kw in node.keywords:
                if kw.arg == "allow_pickle" and getattr(kw.value, "value", False) is True:
                    names.add("allow_pickle=True")
        if isinstance(node, ast.Import | ast.ImportFrom):
            for alias in node.names:
                names.add(f"import {alias.name}")
            if isinstance(node, ast.ImportFrom) and node.module:
                names.add(f"import {node.module}")
    return names


def test_no_loader_unpickles_or_evaluates():
    unsafe = {
        "eval",
        "exec",
        "read_pickle",
        "allow_pickle=True",
        "import pickle",
        "import cloudpickle",
        "import dill",
        "import joblib",
        "unsafe_load",
    }
    # not a loader: pmirl._spawn pickles a call to its own child process and back through
    # private pipes (what Dask does between its workers); it never reads a file
    allowed = {"_spawn.py": {"import pickle"}}
    found = {}
    for path in SRC.rglob("*.py"):
        name = str(path.relative_to(SRC))
        hits = _calls(ast.parse(path.read_text())) & unsafe - allowed.get(name, set())
        if hits:
            found[name] = sorted(hits)
    assert found == {}


def test_saved_result_loads_without_pickle(tmp_path, monkeypatch):
    import pickle

    from pmirl.features import Demonstrations, Features
    from pmirl.fitting import fit
    from pmirl.fitting.result import FitResult
    from pmirl.model import ModularModel
    from pmirl.modules import Module

    rng = np.random.default_rng(1)
    distance = rng.uniform(0, 3, (40, 3, 1))
    demos = Demonstrations(
        Features(distance, np.ones((40, 1), bool), [0], ("a",)), distance[:, :, 0].argmin(1)
    )
    model = ModularModel((Module("a", discount_bounds=(0.1, 0.9)),), estimate_eta=True)
    result = fit(model, demos, method="lbfgs", n_starts=1)
    path = result.save(tmp_path / "r.json")

    def refuse(*args, **kwargs):
        raise AssertionError("loading must not unpickle")

    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    loaded = FitResult.load(path)
    np.testing.assert_array_equal(loaded.params, result.params)
    path.write_text('{"format": "pmirl.FitResult", "version": 1, "model": "__import__(\'os\')"}')
    with pytest.raises(ValueError, match="r.json"):
        FitResult.load(path)


def test_forest_plot_is_readable_at_50_subjects(tmp_path):
    from pmirl.plots import ROW_HEIGHT_IN, forest_plot, save_figure

    rng = np.random.default_rng(0)
    rows = []
    for subject in range(50):
        for name in ("target.normalized_reward", "target.discount", "eta"):
            v = rng.uniform(0.1, 0.9)
            rows.append(
                {"label": f"subject {subject}", "parameter": name, "value": v}
                | {"low": v - 0.1, "high": v + 0.1, "task": 1 + subject % 2}
            )
    rows.append({"label": "subject 50", "parameter": "eta", "value": None, "task": 1})
    fig = forest_plot(rows, color="task")
    width, height = fig.get_size_inches()
    assert height >= 51 * ROW_HEIGHT_IN and len(fig.axes) == 3  # one panel per parameter
    assert [ax.get_title() for ax in fig.axes] == [
        "target.normalized_reward",
        "target.discount",
        "eta",
    ]
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels == [f"subject {s}" for s in range(51)]
    assert min(t.get_fontsize() for t in fig.axes[0].get_yticklabels()) >= 7
    path = save_figure(fig, tmp_path / "forest.png")
    assert path.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="no rows"):
        forest_plot([])


def test_import_enables_x64_for_the_process_and_fits_refuse_without_it():
    code = (
        "import jax; before = jax.config.jax_enable_x64; import pmirl; "
        "print(before, jax.config.jax_enable_x64, jax.numpy.zeros(1).dtype)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True", "float64"]
    code = (
        "import jax, pmirl, numpy as np; from pmirl.fitting import fit; "
        "jax.config.update('jax_enable_x64', False)\n"
        "try:\n    fit(None, None)\n"
        "except RuntimeError as e:\n    print('refused', 'float64' in str(e))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["refused", "True"]
