"""Starting XLA and BLAS on one thread (pmirl._affinity)."""

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="no CPU affinity here")

_CHILD = """
import json, os
import pmirl
from pmirl._affinity import jax_started, start_jax_on_one_thread
before = sorted(os.sched_getaffinity(0))
started_before = jax_started()
if {compute_first}:
    import jax.numpy as jnp
    jnp.ones(3).sum().block_until_ready()
done = start_jax_on_one_thread()
again = start_jax_on_one_thread()
threads = [sorted(os.sched_getaffinity(int(t))) for t in os.listdir("/proc/self/task")]
print(json.dumps({{"before": before, "started_before": started_before, "done": done,
                  "again": again, "threads": threads, "started": jax_started()}}))
"""


def _child(compute_first: bool) -> dict:
    code = _CHILD.format(compute_first=compute_first)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_jax_starts_on_one_thread_and_every_thread_runs_on_every_core_after():
    """In a process whose JAX has not computed (``import pmirl`` does not), the CPU client is
    started while bound to one core; afterwards every thread may use the process's cores
    again, and a second call does nothing."""
    result = _child(compute_first=False)
    assert result["started_before"] is False
    assert result["done"] is True and result["again"] is False and result["started"] is True
    assert result["threads"] and all(t == result["before"] for t in result["threads"])


def test_a_process_whose_jax_has_computed_keeps_its_threads():
    result = _child(compute_first=True)
    assert result["done"] is False
    assert all(t == result["before"] for t in result["threads"])


@pytest.mark.parametrize("cores", [2, 3, 16])
def test_the_demo_command_starts_jax_on_one_thread_first_on_few_cores(monkeypatch, tmp_path, cores):
    """``pmirl demo`` starts JAX on one thread before the demo runs where its lanes keep
    every core busy (``demo.LANES`` cores or fewer); on more cores XLA keeps its threads."""
    from typer.testing import CliRunner

    from pmirl import _affinity
    from pmirl.cli import app
    from pmirl.experiments import demo
    from pmirl.fitting import pool

    monkeypatch.setattr(pool, "usable_cores", lambda: cores)
    calls = []
    monkeypatch.setattr(_affinity, "start_jax_on_one_thread", lambda: calls.append("one"))

    def stop(*args, **kwargs):
        calls.append("run")
        raise RuntimeError("stopped here")

    monkeypatch.setattr(demo, "run", stop)
    result = CliRunner().invoke(app, ["demo", "--quick", "--out", str(tmp_path / "out")])
    assert result.exit_code != 0 and "stopped here" in result.output
    assert calls == (["one", "run"] if cores <= demo.LANES else ["run"])
