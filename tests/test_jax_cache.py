"""The persistent JAX compilation cache (pmirl._jax): where it lives, how to switch it off."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pmirl._jax import CACHE_ENV, cache_dir_setting, default_cache_dir

PROBE = """
import numpy as np
import pmirl._jax as j
from pmirl.features import Demonstrations, Features
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective

print("CACHE", j.CACHE_DIR, j.jax.config.jax_compilation_cache_dir)
rng = np.random.default_rng(0)
f = Features(rng.uniform(0, 3, (50, 4, 2)), np.ones((50, 2), bool), np.arange(2), ("a", "b"))
model = ModularModel((Module("a"), Module("b")))
print("VALUE", Objective(model, Demonstrations(f, rng.integers(0, 4, 50))).value_and_grad(
    model.bounds.mean(axis=1))[0])
"""


def _probe(env_value: str | None, tmp_path: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in (CACHE_ENV, "JAX_COMPILATION_CACHE_DIR")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    if env_value is not None:
        env[CACHE_ENV] = env_value
    return subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=300
    )


def test_setting_default_off_and_path(tmp_path):
    home = {"XDG_CACHE_HOME": str(tmp_path)}
    assert cache_dir_setting(home) == tmp_path / "pmirl" / "jax"
    assert cache_dir_setting({CACHE_ENV: str(tmp_path / "c")}) == tmp_path / "c"
    for off in ("off", "OFF", "0", "", "no", "false", " none "):
        assert cache_dir_setting({CACHE_ENV: off}) is None
    assert default_cache_dir().parts[-2:] == ("pmirl", "jax")


@pytest.mark.parametrize("value", ["off", "0"])
def test_cache_can_be_switched_off(tmp_path, value):
    done = _probe(value, tmp_path)
    assert done.returncode == 0, done.stderr
    assert "CACHE None None" in done.stdout
    assert not (tmp_path / "xdg" / "pmirl").exists()  # nothing written to the default folder


def test_cache_folder_receives_compilations(tmp_path):
    folder = tmp_path / "cache"
    cold = _probe(str(folder), tmp_path)
    assert cold.returncode == 0, cold.stderr
    assert f"CACHE {folder} {folder}" in cold.stdout
    entries = set(os.listdir(folder))
    assert entries, "no compiled objective was written to the cache"
    warm = _probe(str(folder), tmp_path)  # a second process reads them: the same value
    assert warm.returncode == 0, warm.stderr
    value = [line for line in cold.stdout.splitlines() if line.startswith("VALUE")]
    assert value and value == [line for line in warm.stdout.splitlines() if "VALUE" in line]


def test_default_folder_under_xdg_cache_home(tmp_path):
    done = _probe(None, tmp_path)
    assert done.returncode == 0, done.stderr
    folder = tmp_path / "xdg" / "pmirl" / "jax"
    assert f"CACHE {folder}" in done.stdout
    assert any(folder.iterdir())


def test_unwritable_folder_warns_and_runs_without_cache(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    done = _probe(str(blocker / "cache"), tmp_path)
    assert done.returncode == 0, done.stderr
    assert "no JAX compilation cache" in done.stderr
    assert "CACHE None None" in done.stdout
