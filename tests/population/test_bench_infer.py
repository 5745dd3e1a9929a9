"""The NUTS benchmark's options (benchmarks/bench_infer.py): a generated study, and the refusal
without data. Untimed: the benchmark's numbers are not asserted."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from pmirl.data.io import read_trials

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_infer.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_infer", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_simulate_writes_a_study_of_the_requested_size(tmp_path):
    folder = _bench().simulated_study(3, 1, 4, 0, str(tmp_path))
    trials, _ = read_trials(folder, tasks=[4])
    assert len({t.subject for t in trials}) == 3
    assert len(trials) == 3 and {t.task for t in trials} == {4}


def test_without_data_or_simulate_the_benchmark_refuses():
    done = subprocess.run([sys.executable, str(BENCH)], capture_output=True, text=True)
    assert done.returncode == 2 and "--data DIR or --simulate N" in done.stderr


@pytest.mark.parametrize("option", ["--simulate", "--ref-src", "--trials"])
def test_the_options_are_documented_in_the_help(option):
    done = subprocess.run([sys.executable, str(BENCH), "--help"], capture_output=True, text=True)
    assert done.returncode == 0 and option in done.stdout
